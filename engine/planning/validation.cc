#include "engine/planning/validation.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <optional>
#include <vector>

#include <fmt/format.h>

namespace sclera {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// The unit a DOF's rate is written in: "deg/s" or "mm/s" with `suffix` ("", "^2").
std::string RateUnit(int i, const char* suffix) {
  const bool length = i == kD3 || i >= kArmDofs;
  return fmt::format("{}/s{}", length ? "mm" : "deg", suffix);
}

}  // namespace

std::string TrajectoryViolation::Describe() const {
  return fmt::format("at t = {:.3f} s: {} {} {:.6g} beyond its limit {:.6g}", t, what, kind, value,
                     limit);
}

ValidationResult ValidateTrajectory(const PlanningProblem& problem,
                                    const TrajectorySamples& samples) {
  ValidationResult r;
  const int n = problem.dofs();
  const DofLimits& l = problem.limits();
  r.samples = samples.size();
  r.max_velocity = Eigen::VectorXd::Zero(n);
  r.max_acceleration = Eigen::VectorXd::Zero(n);
  std::vector<std::string> seen;
  const auto report = [&](double t, const std::string& kind, const std::string& what, double value,
                          double limit) {
    r.valid = false;
    const std::string key = kind + "/" + what;
    if (std::find(seen.begin(), seen.end(), key) != seen.end()) return;
    seen.push_back(key);
    r.violations.push_back({t, kind, what, value, limit});
  };
  constexpr double kRel = 1e-9;
  std::vector<double> bound(samples.size(), -kInf), rcm_error(samples.size(), kInf);
  for (int k = 0; k < samples.size(); ++k) {
    const double t = samples.t[k];
    const Configuration x = samples.q.col(k);
    if (!x.allFinite() || !samples.v.col(k).allFinite() || !samples.a.col(k).allFinite()) {
      report(t, "not_finite", "sample", 0.0, 0.0);
      continue;
    }
    for (int i = 0; i < n; ++i) {
      const std::string name = PlanningProblem::DofFileName(i);
      const double q = x[i], v = std::abs(samples.v(i, k)), a = std::abs(samples.a(i, k));
      r.max_velocity[i] = std::max(r.max_velocity[i], v);
      r.max_acceleration[i] = std::max(r.max_acceleration[i], a);
      if (q < l.lower[i] - kRel * std::abs(l.lower[i])) {
        report(t, "position", name, PlanningProblem::DofToFileUnits(i, q),
               PlanningProblem::DofToFileUnits(i, l.lower[i]));
      }
      if (q > l.upper[i] + kRel * std::abs(l.upper[i])) {
        report(t, "position", name, PlanningProblem::DofToFileUnits(i, q),
               PlanningProblem::DofToFileUnits(i, l.upper[i]));
      }
      if (v > l.velocity[i] * (1.0 + kRel)) {
        report(t, "velocity", name + " [" + RateUnit(i, "") + "]",
               PlanningProblem::DofToFileUnits(i, v),
               PlanningProblem::DofToFileUnits(i, l.velocity[i]));
      }
      if (a > l.acceleration[i] * (1.0 + kRel)) {
        report(t, "acceleration", name + " [" + RateUnit(i, "^2") + "]",
               PlanningProblem::DofToFileUnits(i, a),
               PlanningProblem::DofToFileUnits(i, l.acceleration[i]));
      }
    }
    const double rcm = problem.RcmError(x);
    r.max_rcm_error = std::max(r.max_rcm_error, rcm);
    rcm_error[k] = rcm;
    if (rcm > problem.rcm_bound()) report(t, "rcm", "rcm_mm", rcm * 1e3, problem.rcm_bound() * 1e3);
    const RigidTransform X = problem.ToolPose(x);
    bound[k] = problem.checker().MarginDistanceBound(X);
    Tissue label = Tissue::kUnknown;
    // The certified bound is below the true margin distance: only where it is negative can the
    // sample break a margin, and the exact check decides.
    if (!(bound[k] >= 0.0) && !problem.checker().IsValid(X, &label)) {
      const double d = problem.MarginDistance(x, &label);
      report(t, "clearance", std::string(ToString(label)),
             (d + problem.checker().model().margin(label)) * 1e3,
             problem.checker().model().margin(label) * 1e3);
    }
  }
  // Between the samples: any tool point moves at most δ along the chord between two samples, so
  // the margin distance there stays above (b_k + b_{k+1} − L δ) / 2 (the distance field is
  // √3-Lipschitz) and the RCM error below max(e_k, e_{k+1}) + δ / 2. Only an interval those
  // bounds do not clear goes to the continuous check.
  constexpr double kLipschitz = 1.7320508075688772;
  for (int k = 0; k + 1 < samples.size() && r.valid; ++k) {
    const double delta = ToolMotionBound(samples.q.col(k + 1) - samples.q.col(k));
    const bool clear =
        0.5 * (bound[k] + bound[k + 1] - kLipschitz * delta) >= 0.0 &&
        std::max(rcm_error[k], rcm_error[k + 1]) + 0.5 * delta <= problem.rcm_bound();
    if (clear) continue;
    const MotionCheck m = problem.CheckMotion(samples.q.col(k), samples.q.col(k + 1));
    if (!m.valid) {
      const double t = samples.t[k] + m.s * (samples.t[k + 1] - samples.t[k]);
      report(t, "motion", std::string(ToString(m.label)), m.margin_distance * 1e3, 0.0);
    }
  }

  // Each obstacle label's least clearance over the samples: coarse samples every `stride`, then
  // every sample of an interval whose Lipschitz lower bound could beat the best found.
  const ToolCollisionChecker& checker = problem.checker();
  const int stride = 20;
  std::vector<int> coarse;
  for (int k = 0; k < samples.size(); k += stride) coarse.push_back(k);
  if (coarse.empty() || coarse.back() != samples.size() - 1) coarse.push_back(samples.size() - 1);
  std::vector<std::array<LabelClearance, kNumTissues>> at(coarse.size());
  for (std::size_t c = 0; c < coarse.size(); ++c) {
    checker.Clearance(problem.ToolPose(samples.q.col(coarse[c])), &at[c]);
  }
  // Every sample's clearances, computed once when some label's search needs them.
  std::vector<std::optional<std::array<LabelClearance, kNumTissues>>> fine(samples.size());
  for (const Tissue label : checker.model().labels()) {
    if (!checker.obstacles().contains(label)) continue;
    LabelClearanceSummary s;
    s.label = label;
    s.margin = checker.model().margin(label);
    s.min_clearance = kInf;
    const int li = static_cast<int>(label);
    for (std::size_t c = 0; c < coarse.size(); ++c) {
      if (at[c][li].clearance < s.min_clearance) {
        s.min_clearance = at[c][li].clearance;
        s.t = samples.t[coarse[c]];
      }
    }
    for (std::size_t c = 0; c + 1 < coarse.size(); ++c) {
      const double motion =
          ToolMotionBound(samples.q.col(coarse[c + 1]) - samples.q.col(coarse[c]));
      const double lower = std::min(at[c][li].clearance, at[c + 1][li].clearance) - 0.5 * motion;
      if (!(lower < s.min_clearance)) continue;
      for (int k = coarse[c] + 1; k < coarse[c + 1]; ++k) {
        std::optional<std::array<LabelClearance, kNumTissues>>& all = fine[k];
        if (!all) {
          all.emplace();
          checker.Clearance(problem.ToolPose(samples.q.col(k)), &*all);
        }
        if ((*all)[li].clearance < s.min_clearance) {
          s.min_clearance = (*all)[li].clearance;
          s.t = samples.t[k];
        }
      }
    }
    if (std::isfinite(s.min_clearance)) r.clearance.push_back(s);
  }
  return r;
}

}  // namespace sclera
