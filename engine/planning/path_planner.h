#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "engine/planning/planning_problem.h"

namespace sclera {

/// Outcome of path planning: a value, never an exception (STYLE.md).
enum class PlanStatus {
  kSolved,           ///< a valid path from the start to a goal configuration
  kInvalidStart,     ///< the start breaks the safety contract (limits, RCM, clearance)
  kGoalUnreachable,  ///< no in-limits configuration puts the tip on the goal
  kGoalInvalid,      ///< the goal is reachable, but every configuration reaching it is invalid
  kTimeout,          ///< no path within the time budget
  kUnknownPlanner,   ///< the planner name is not one of PlannerNames()
  kOptimizerFailed,  ///< the trajectory optimizer found no feasible trajectory
  kValidationFailed  ///< the sampled trajectory broke the safety contract
};
/// "solved", "invalid_start", "goal_unreachable", "goal_invalid", "timeout", "unknown_planner",
/// "optimizer_failed", "validation_failed".
[[nodiscard]] std::string_view ToString(PlanStatus status);

/// How to plan a path.
struct PathPlannerOptions {
  /// An OMPL geometric planner by name (PlannerNames()); RRTConnect by default.
  std::string planner = "RRTConnect";
  double time_budget = 1.0;       ///< [s] for the planner
  double simplify_budget = 0.05;  ///< [s] for path simplification (shortcutting)
  /// The planner's range (longest edge) as a fraction of the configuration space's extent;
  /// 0: OMPL's default.
  double range = 0.0;
  std::uint64_t seed = 1;  ///< OMPL's random seed: the same seed gives the same path
  /// Collision checking resolution of OMPL's discrete motion check, as a fraction of the space's
  /// extent; the final path is checked continuously (PlanningProblem::CheckMotion) anyway.
  double check_resolution = 0.002;
};

/// A path: configurations from the start to a goal configuration, each edge valid by
/// PlanningProblem::CheckMotion.
struct PathResult {
  PlanStatus status = PlanStatus::kTimeout;
  std::string message;                   ///< why, when not solved
  std::vector<Configuration> waypoints;  ///< start first, goal last
  std::string planner;                   ///< the planner that ran
  double plan_time = 0.0;                ///< [s] planning
  double simplify_time = 0.0;            ///< [s] simplification
};

/// The OMPL geometric planners sclera can run by name.
[[nodiscard]] const std::vector<std::string>& PlannerNames();

/// Plans a path for `problem` with OMPL (the types stay inside this adapter). Joint space
/// (RealVectorStateSpace over the problem's DOFs and position limits) with the problem's
/// validity check (Check) and continuous motion check (CheckMotion); with the stage planned,
/// the RCM as an equality — the tool line through the incision — on OMPL's ProjectedStateSpace
/// (a constraint of co-dimension 2 with its exact Jacobian). Goal: the problem's goal
/// configurations (IK). The solution is simplified (shortcuts, then reduced vertices) and
/// every edge re-checked continuously.
[[nodiscard]] PathResult PlanPath(const PlanningProblem& problem,
                                  const PathPlannerOptions& options = {});

}  // namespace sclera
