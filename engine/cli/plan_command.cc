#include "engine/cli/plan_command.h"

#include <cmath>
#include <filesystem>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/cli/cli.h"
#include "engine/cli/parse.h"
#include "engine/planning/path_planner.h"
#include "engine/procedures/procedure_plan.h"
#include "tasks/task_file.h"

namespace sclera::cli {

void CheckEyeAndMakeOutput(const std::string& eye, const std::string& out) {
  if (out.empty()) throw UsageError("--out: an output folder is needed");
  if (!eye.empty() && !std::filesystem::exists(eye)) {
    throw UsageError(fmt::format("--eye: {}: no such recorded eye", eye));
  }
  std::error_code made;
  std::filesystem::create_directories(out, made);
  if (made || !std::filesystem::is_directory(out)) {
    throw UsageError(fmt::format("--out: {}: cannot make this folder{}", out,
                                 made ? " (" + made.message() + ")" : ""));
  }
}

int RunPlan(const PlanCliOptions& o, std::ostream& out, std::ostream& err) {
  if (o.out.empty()) throw UsageError("--out: an output folder is needed");
  // The task is read (and every problem in it reported) before anything is made.
  const TaskSpec task = LoadTaskFile(o.task, PlannerNames());
  CheckEyeAndMakeOutput(o.eye, o.out);
  DryRunOptions options;
  if (!o.eye.empty()) options.eye = o.eye;
  options.progress = [&err](std::string_view step, double fraction) {
    err << fmt::format("sclera plan: [{:3.0f}%] {}\n", 100.0 * fraction, step);
    err.flush();
  };
  const std::unique_ptr<ProcedurePlan> plan = PlanProcedure(task, options);
  err << "sclera plan: writing the trajectory, the report and the pictures\n";
  const std::vector<std::filesystem::path> files = WriteProcedureFiles(*plan, o.out);

  if (o.json) {
    nlohmann::ordered_json j = ProcedureReport(*plan, "trajectory.csv");
    nlohmann::ordered_json list = nlohmann::ordered_json::array();
    for (const auto& f : files) list.push_back(f.string());
    j["files"] = list;
    out << j.dump() << "\n";
  } else {
    out << fmt::format("{} on {}: {}{}\n", ToString(task.procedure),
                       options.eye.value_or(task.eye).filename().string(), ToString(plan->status),
                       plan->message.empty() ? "" : " — " + plan->message);
    double duration = 0.0;
    for (const ProcedurePhase& p : plan->phases) {
      duration += p.plan.duration();
      const std::string motion = p.max_tip_speed > 0.0
                                     ? fmt::format("tip up to {:.3f} mm/s (limit {:.3f})",
                                                   p.tip_speed * 1e3, p.max_tip_speed * 1e3)
                                     : std::string("arm held");
      const std::string d5 =
          !p.d5.empty() && p.d5.back() != p.d5.front()
              ? fmt::format(", d5 {:.3f} → {:.3f} mm", p.d5.front() * 1e3, p.d5.back() * 1e3)
              : std::string();
      out << fmt::format("  {:<11} {:>8.2f} s  {}  {}{}\n", p.name, p.plan.duration(),
                         ToString(p.plan.status), motion, d5);
    }
    if (plan->subretinal_criteria) {
      const SubretinalCriteria& c = *plan->subretinal_criteria;
      out << fmt::format(
          "  criteria: depth error {:+.2f} um (within 5 um: {}), lateral {:.2f} um, in the "
          "retina: {}, end face {:.1f} um above the RPE\n",
          c.depth_error * 1e6, c.depth_error <= c.depth_tolerance ? "yes" : "no",
          c.lateral_error * 1e6, c.in_retina ? "yes" : "no", c.end_face_rpe.distance * 1e6);
    }
    if (plan->lens && plan->lens->swept.samples > 0) {
      const ProcedurePlan::LensGeometry& l = *plan->lens;
      out << fmt::format(
          "  criteria: {:.1f} % of the lens the tool can reach swept (95 % asked), its least "
          "clearance to the posterior capsule {:.3f} mm (margin {:.3f} mm); {:.1f} % of the lens "
          "within the tool's reach from this incision\n",
          100.0 * l.swept.fraction(), l.capsule_clearance * 1e3, l.capsule_margin * 1e3,
          100.0 * l.reachable_fraction());
    }
    out << fmt::format("  {:.1f} s of motion, planned in {:.2f} s; written to {}\n", duration,
                       plan->timing.total, o.out);
  }
  switch (plan->status) {
    case ProcedureStatus::kPlanned:
      return kExitOk;
    case ProcedureStatus::kUnreachable:
      return kExitUnreachable;
    default:
      return kExitNotPlanned;
  }
}

}  // namespace sclera::cli
