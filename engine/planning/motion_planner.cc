#include "engine/planning/motion_planner.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

namespace sclera {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

MotionPlan Failed(PlanStatus status, std::string message) {
  MotionPlan p;
  p.status = status;
  p.message = std::move(message);
  return p;
}

}  // namespace

SplineTrajectory StraightMotion(const PlanningProblem& problem, const Configuration& a,
                                const Configuration& b) {
  Eigen::MatrixXd waypoints(a.size(), 2);
  waypoints.col(0) = a;
  waypoints.col(1) = b;
  const DofLimits& l = problem.limits();
  SplineTrajectory s = SplineTrajectory::Through(waypoints, l.velocity, 12, 1.0);
  const Eigen::VectorXd v = s.VelocityBound(), acc = s.AccelerationBound(), j = s.JerkBound();
  double h = 1e-3;
  for (int i = 0; i < a.size(); ++i) {
    h = std::max({h, v[i] / l.velocity[i], std::sqrt(acc[i] / l.acceleration[i]),
                  std::cbrt(j[i] / l.jerk[i])});
  }
  s.h = h * (1.0 + 1e-9);
  return s;
}

double MaxTipSpeed(const PlanningProblem& problem, const TrajectorySamples& samples) {
  double fastest = 0.0;
  for (int k = 0; k < samples.size(); ++k) {
    const Eigen::VectorXd q = samples.q.col(k);
    fastest = std::max(fastest, (problem.TipJacobian(q) * samples.v.col(k)).norm());
  }
  return fastest;
}

double LimitTipSpeed(const PlanningProblem& problem, SplineTrajectory* trajectory,
                     double max_tip_speed, double rate) {
  if (!(max_tip_speed > 0.0)) {
    throw std::invalid_argument("LimitTipSpeed: the tip speed limit must be positive");
  }
  // The speed is taken at the samples (what the drives are sent), with 0.1 % to spare for the
  // peak between two of them.
  const double fastest = MaxTipSpeed(problem, Sample(*trajectory, rate)) * (1.0 + 1e-3);
  const double k = std::max(1.0, fastest / max_tip_speed);
  trajectory->h *= k;
  return k;
}

double MotionPlan::duration() const {
  double d = 0.0;
  for (const MotionSegment& s : segments) d += s.trajectory.duration();
  return d;
}

TrajectorySamples JoinSamples(std::span<const MotionSegment* const> segments) {
  TrajectorySamples out;
  if (segments.empty()) return out;
  int total = 0;
  for (const MotionSegment* s : segments) total += s->samples.size();
  const int dofs = static_cast<int>(segments.front()->samples.q.rows());
  out.q.resize(dofs, total);
  out.v.resize(dofs, total);
  out.a.resize(dofs, total);
  double offset = 0.0;
  int k = 0;
  for (std::size_t n = 0; n < segments.size(); ++n) {
    const TrajectorySamples& s = segments[n]->samples;
    const int first = n == 0 ? 0 : 1;
    for (int i = first; i < s.size(); ++i, ++k) {
      out.t.push_back(offset + s.t[i]);
      out.q.col(k) = s.q.col(i);
      out.v.col(k) = s.v.col(i);
      out.a.col(k) = s.a.col(i);
    }
    offset += segments[n]->trajectory.duration();
  }
  out.q.conservativeResize(dofs, k);
  out.v.conservativeResize(dofs, k);
  out.a.conservativeResize(dofs, k);
  return out;
}

TrajectorySamples MotionPlan::Samples() const {
  std::vector<const MotionSegment*> all;
  for (const MotionSegment& s : segments) all.push_back(&s);
  return JoinSamples(all);
}

MotionPlan PlanMotion(const PlanningProblem& problem, const MotionPlannerOptions& options) {
  const Clock::time_point start = Clock::now();
  MotionPlan plan;
  const PathResult path = PlanPath(problem, options.path);
  plan.plan_time = Seconds(start);
  plan.planner = path.planner;
  if (path.status != PlanStatus::kSolved) {
    plan.status = path.status;
    plan.message = path.message;
    plan.total_time = Seconds(start);
    return plan;
  }
  plan.path = path.waypoints;

  OptimizerOptions optimizer = options.optimizer;
  for (int attempt = 0; attempt < std::max(1, options.attempts); ++attempt) {
    const Clock::time_point t_opt = Clock::now();
    const OptimizerResult r = OptimizeTrajectory(problem, plan.path, optimizer);
    plan.optimize_time += Seconds(t_opt);
    plan.optimizer_iterations += r.iterations;
    if (!r.success) {
      plan.status = PlanStatus::kOptimizerFailed;
      plan.message = r.message.empty() ? "trajectory optimizer: " + r.status : r.message;
      break;
    }
    const Clock::time_point t_val = Clock::now();
    MotionSegment segment;
    segment.name = "move";
    segment.trajectory = r.trajectory;
    if (options.max_tip_speed > 0.0) {
      LimitTipSpeed(problem, &segment.trajectory, options.max_tip_speed, options.sample_rate);
    }
    // Whole periods: joined to the segments before and after it, its samples stay on one grid.
    RoundUpToPeriods(&segment.trajectory, options.sample_rate);
    segment.samples = Sample(segment.trajectory, options.sample_rate);
    segment.validation = ValidateTrajectory(problem, segment.samples);
    segment.rcm_bound = problem.rcm_bound();
    plan.validate_time += Seconds(t_val);
    if (segment.validation.valid) {
      plan.segments = {std::move(segment)};
      plan.status = PlanStatus::kSolved;
      plan.message.clear();
      break;
    }
    plan.status = PlanStatus::kValidationFailed;
    plan.message = "validation: " + segment.validation.violations.front().Describe();
    // Only a clearance lost between the knots is the optimizer's to fix, with more room.
    const bool clearance_only = std::all_of(
        segment.validation.violations.begin(), segment.validation.violations.end(),
        [](const TrajectoryViolation& v) { return v.kind == "clearance" || v.kind == "motion"; });
    if (!clearance_only) break;
    optimizer.clearance_buffer *= 2.0;
    // A straight path timed on its line stays on the checked segment; should that ever fail,
    // Ipopt, with room to bend, tries next.
    optimizer.straight_lines = false;
  }
  plan.total_time = Seconds(start);
  return plan;
}

PlanningProblem MovedProblem(const PlanningProblem& problem, const RigidTransform& X_MnewM,
                             const Configuration& current) {
  return problem.Moved(X_MnewM).WithStart(current);
}

MotionPlan Replan(const PlanningProblem& problem, const MotionPlannerOptions& options) {
  const Clock::time_point start = Clock::now();
  const double error = problem.RcmError(problem.start());
  if (error <= problem.rcm_bound()) return PlanMotion(problem, options);
  if (!problem.stage_dofs()) {
    return Failed(PlanStatus::kInvalidStart,
                  fmt::format("the tool line misses the incision by {:.4f} mm (bound {:.4f} mm) "
                              "and the stage is not planned: it cannot be brought back",
                              error * 1e3, problem.rcm_bound() * 1e3));
  }
  // Recentre: the stage alone, straight, until the tool line passes through the incision. The
  // residual is linear in the stage along a straight stage move with the joints held, so the
  // RCM error never exceeds the one it starts from.
  const Configuration target = Recentred(problem, problem.start());
  const PlanningProblem recentre = problem.WithRcmBound(error * (1.0 + 1e-6) + 1e-9);
  MotionSegment segment;
  segment.name = "recentre";
  segment.trajectory = StraightMotion(recentre, problem.start(), target);
  RoundUpToPeriods(&segment.trajectory, options.sample_rate);
  segment.samples = Sample(segment.trajectory, options.sample_rate);
  const Clock::time_point t_val = Clock::now();
  segment.validation = ValidateTrajectory(recentre, segment.samples);
  segment.rcm_bound = recentre.rcm_bound();
  const double recentre_validate = Seconds(t_val);
  if (!segment.validation.valid) {
    MotionPlan p = Failed(PlanStatus::kValidationFailed,
                          "re-planning: moving the stage back onto the incision: " +
                              segment.validation.violations.front().Describe());
    p.total_time = Seconds(start);
    return p;
  }
  if (problem.RcmError(target) > problem.rcm_bound()) {
    return Failed(PlanStatus::kInvalidStart,
                  fmt::format("re-planning: the stage cannot bring the tool line within {:.4f} "
                              "mm of the incision: its limits stop it {:.4f} mm from it",
                              problem.rcm_bound() * 1e3, problem.RcmError(target) * 1e3));
  }
  MotionPlan rest = PlanMotion(problem.WithStart(target), options);
  rest.validate_time += recentre_validate;
  rest.segments.insert(rest.segments.begin(), std::move(segment));
  rest.total_time = Seconds(start);
  return rest;
}

}  // namespace sclera
