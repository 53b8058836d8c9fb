#include "engine/planning/trajectory_io.h"
#include "geometry/io/text_file.h"

#include <fstream>
#include <map>
#include <stdexcept>
#include <vector>

#include <fmt/format.h>

namespace sclera {

void WriteTrajectoryCsv(const PlanningProblem& problem, const TrajectorySamples& samples,
                        const std::filesystem::path& file, double d5) {
  WriteTrajectoryCsv(problem, samples, file,
                     std::vector<double>(static_cast<std::size_t>(samples.size()), d5));
}

void WriteTrajectoryCsv(const PlanningProblem& problem, const TrajectorySamples& samples,
                        const std::filesystem::path& file, std::span<const double> d5) {
  if (d5.size() != static_cast<std::size_t>(samples.size())) {
    throw std::invalid_argument(
        fmt::format("WriteTrajectoryCsv: {} d5 values for {} samples", d5.size(), samples.size()));
  }
  std::string text = "t_s,theta1_deg,theta2_deg,d3_mm,theta4_deg,d5_mm";
  if (problem.stage_dofs()) text += ",stage_x_mm,stage_y_mm,stage_z_mm";
  text += ",tip_x_mm,tip_y_mm,tip_z_mm,axis_x,axis_y,axis_z\n";
  for (int k = 0; k < samples.size(); ++k) {
    const Configuration x = samples.q.col(k);
    text += fmt::format("{:.6f}", samples.t[k]);
    for (int i = 0; i < kArmDofs; ++i) {
      text += fmt::format(",{:.9g}", PlanningProblem::DofToFileUnits(i, x[i]));
    }
    text += fmt::format(",{:.9g}", d5[static_cast<std::size_t>(k)] * 1e3);
    for (int i = kArmDofs; i < problem.dofs(); ++i) {
      text += fmt::format(",{:.9g}", PlanningProblem::DofToFileUnits(i, x[i]));
    }
    const RigidTransform X = problem.ToolPose(x);
    const Eigen::Vector3d p = X.translation() * 1e3, u = X.rotation().col(2);
    text += fmt::format(",{:.9g},{:.9g},{:.9g},{:.12g},{:.12g},{:.12g}\n", p.x(), p.y(), p.z(),
                        u.x(), u.y(), u.z());
  }
  WriteTextFileAtomically(file, text);
}

nlohmann::ordered_json PlanReport(const PlanningProblem& problem, const MotionPlan& plan,
                                  const std::string& trajectory_file) {
  using Json = nlohmann::ordered_json;
  Json j;
  j["status"] = std::string(ToString(plan.status));
  j["message"] = plan.message;
  j["trajectory"] = plan.ok() ? Json(trajectory_file) : Json(nullptr);
  j["duration_s"] = plan.duration();
  const Eigen::Vector3d c = problem.p_M_incision() * 1e3;
  j["incision_M_mm"] = {c.x(), c.y(), c.z()};
  j["rcm_bound_mm"] = problem.rcm_bound() * 1e3;
  double max_rcm = 0.0;
  std::map<std::string, Json> clearance;
  std::map<std::string, double> least;
  Json max_v = Json::object(), max_a = Json::object(), violations = Json::array(),
       segments = Json::array();
  int samples = 0;
  for (const MotionSegment& s : plan.segments) {
    const ValidationResult& v = s.validation;
    max_rcm = std::max(max_rcm, v.max_rcm_error);
    samples += v.samples;
    for (const LabelClearanceSummary& c : v.clearance) {
      const std::string name(ToString(c.label));
      if (least.count(name) == 0 || c.min_clearance < least[name]) {
        least[name] = c.min_clearance;
        clearance[name] = {{"min_mm", c.min_clearance * 1e3}, {"margin_mm", c.margin * 1e3}};
      }
    }
    for (int i = 0; i < v.max_velocity.size(); ++i) {
      const std::string name = PlanningProblem::DofFileName(i);
      const double vi = PlanningProblem::DofToFileUnits(i, v.max_velocity[i]);
      const double ai = PlanningProblem::DofToFileUnits(i, v.max_acceleration[i]);
      max_v[name] = max_v.contains(name) ? std::max(max_v[name].get<double>(), vi) : vi;
      max_a[name] = max_a.contains(name) ? std::max(max_a[name].get<double>(), ai) : ai;
    }
    for (const TrajectoryViolation& t : v.violations) violations.push_back(t.Describe());
    segments.push_back({{"name", s.name},
                        {"duration_s", s.trajectory.duration()},
                        {"rcm_bound_mm", s.rcm_bound * 1e3},
                        {"max_rcm_error_mm", v.max_rcm_error * 1e3},
                        {"valid", v.valid}});
  }
  j["max_rcm_error_mm"] = max_rcm * 1e3;
  Json cl = Json::object();
  for (const auto& [name, value] : clearance) cl[name] = value;
  j["clearance"] = cl;
  j["timing_s"] = {{"plan", plan.plan_time},
                   {"optimize", plan.optimize_time},
                   {"validate", plan.validate_time},
                   {"total", plan.total_time}};
  j["planner"] = plan.planner;
  j["optimizer_iterations"] = plan.optimizer_iterations;
  j["samples"] = samples;
  j["max_velocity"] = max_v;
  j["max_acceleration"] = max_a;
  j["violations"] = violations;
  j["segments"] = segments;
  return j;
}

}  // namespace sclera
