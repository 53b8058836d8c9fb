#pragma once

#include <span>
#include <string>
#include <vector>

#include "engine/planning/path_planner.h"
#include "engine/planning/planning_problem.h"
#include "engine/planning/trajectory.h"
#include "engine/planning/trajectory_optimizer.h"
#include "engine/planning/validation.h"

namespace sclera {

/// How a motion is planned: the path planner's and the optimizer's options, and the rate the
/// trajectory is sampled and validated at.
struct MotionPlannerOptions {
  PathPlannerOptions path;
  OptimizerOptions optimizer;
  double sample_rate = 1000.0;  ///< [Hz] the drives' rate
  /// When validation finds a clearance breach between knots, the optimizer runs again with its
  /// clearance buffer doubled, at most this many times.
  int attempts = 3;
  /// The tool tip's speed limit [m/s] (a task's approach, work or retract speed); 0: only the
  /// joints' limits. The optimized trajectory is slowed uniformly (LimitTipSpeed) to keep it.
  double max_tip_speed = 0.0;
};

/// The trajectory slowed uniformly in time (its knot spacing scaled, which scales velocities
/// by 1/k, accelerations by 1/k², jerks by 1/k³, so every joint limit it kept still holds) until
/// the tip's speed |J_tip(q) q̇| at its samples at `rate` (what the drives are sent), with 0.1 %
/// to spare, stays within `max_tip_speed` (> 0). Unchanged when it already does. Returns the
/// factor k ≥ 1 applied.
double LimitTipSpeed(const PlanningProblem& problem, SplineTrajectory* trajectory,
                     double max_tip_speed, double rate = 1000.0);

/// A straight motion from a to b in configuration space, at rest at both ends, as fast as the
/// problem's limits allow: 12 control points on the segment in order (so the curve stays on it),
/// at the least knot spacing whose control-point differences keep every velocity, acceleration
/// and jerk limit (they scale as 1/h, 1/h², 1/h³; the convex hull then bounds the whole curve).
[[nodiscard]] SplineTrajectory StraightMotion(const PlanningProblem& problem,
                                              const Configuration& a, const Configuration& b);

/// The largest tip speed |J_tip(q) q̇| over the samples [m/s].
[[nodiscard]] double MaxTipSpeed(const PlanningProblem& problem, const TrajectorySamples& samples);

/// One validated trajectory segment: its problem's start to its end.
struct MotionSegment {
  std::string name;  ///< "move", or "recentre" (re-planning: the stage back onto the incision)
  SplineTrajectory trajectory;
  TrajectorySamples samples;
  ValidationResult validation;
  double rcm_bound = 0.0;  ///< [m] the bound this segment was validated against
};

/// A planned, optimized and validated motion (DESIGN.md: Trajectory), or why there is none.
struct MotionPlan {
  PlanStatus status = PlanStatus::kTimeout;
  std::string message;                  ///< why, when not solved
  std::string planner;                  ///< the OMPL planner used
  std::vector<Configuration> path;      ///< the planner's simplified path
  std::vector<MotionSegment> segments;  ///< in order; the samples' times restart in each
  int optimizer_iterations = 0;
  double plan_time = 0.0, optimize_time = 0.0, validate_time = 0.0, total_time = 0.0;  ///< [s]

  [[nodiscard]] bool ok() const { return status == PlanStatus::kSolved; }
  /// Duration of all segments [s].
  [[nodiscard]] double duration() const;
  /// All segments' samples in one, times running on.
  [[nodiscard]] TrajectorySamples Samples() const;
};

/// The samples of consecutive segments in one, times running on: each later segment's first
/// sample, which repeats the one before (both at rest there), is left out. Segments whose
/// durations are whole sample periods (RoundUpToPeriods, as PlanMotion and Replan make them)
/// join on one grid: every step one period, from 0 to the end.
[[nodiscard]] TrajectorySamples JoinSamples(std::span<const MotionSegment* const> segments);

/// Plan (OMPL), optimize (Ipopt) and validate at the sample rate; each segment lasts a whole
/// number of sample periods (RoundUpToPeriods), and the samples validated are the ones
/// Samples() joins. Expected failures are
/// statuses with a message: an invalid start or goal, no path in time, an optimizer that finds
/// no feasible trajectory, a trajectory that breaks the safety contract.
[[nodiscard]] MotionPlan PlanMotion(const PlanningProblem& problem,
                                    const MotionPlannerOptions& options = {});

/// The problem after the eye moved rigidly by X_M'M (from the frame the problem was posed in to
/// the current one): the incision and the goal move with it; the start becomes `current` (the
/// tool at rest where it was stopped). The anatomy model itself is re-posed by its owner
/// (AnatomyModel::Repose); the checker sees it.
[[nodiscard]] PlanningProblem MovedProblem(const PlanningProblem& problem,
                                           const RigidTransform& X_MnewM,
                                           const Configuration& current);

/// Re-planning from `problem.start()` (the tool at rest) to the same goal, for a problem whose
/// anatomy changed (MovedProblem). When the tool line no longer passes within the bound of the
/// incision — the eye moved under it — and the stage is planned, a "recentre" segment first
/// moves the stage alone so that the tool line passes through the incision again (its RCM error
/// only decreases on the way; it is validated against the error it starts from); then the
/// remainder is planned as usual. Without stage DOFs such a start is kInvalidStart.
[[nodiscard]] MotionPlan Replan(const PlanningProblem& problem,
                                const MotionPlannerOptions& options = {});

}  // namespace sclera
