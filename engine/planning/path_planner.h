#pragma once

#include <cstdint>
#include <filesystem>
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
  /// Try the straight motion to each goal configuration before any search: when it keeps the
  /// contract it is the path (no OMPL planner runs).
  bool straight_first = true;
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
///
/// Search space: OMPL's coordinates are each DOF in seconds of travel at its speed limit, so its
/// Euclidean metric weighs a DOF by how long it takes to move; d3 is searched from
/// min(0, start, goals) up (the tip does not leave the eye through the incision unless the
/// start or goal is outside), and θ4 within π of the start's and the goal's roll. With the
/// stage planned, the goal configurations are the IK solutions moved onto the RCM (tip held,
/// stage and joints compensating), and each returned edge is a chord of OMPL's manifold
/// traversal (every chord checked by CheckMotion). OMPL's random seed and log are
/// process-global: calls are serialized.
/// @throws std::invalid_argument for a time budget ≤ 0, a negative simplification budget or
///         range, or a check resolution outside (0, 1].
[[nodiscard]] PathResult PlanPath(const PlanningProblem& problem,
                                  const PathPlannerOptions& options = {});

/// How to benchmark OMPL planners on one problem.
struct PlannerBenchmarkOptions {
  std::vector<std::string> planners;  ///< names from PlannerNames()
  int runs = 20;                      ///< runs per planner
  double time_budget = 1.0;           ///< [s] per run
  std::string experiment;             ///< the experiment's name in the log
};

/// Runs each planner `options.runs` times on `problem` with OMPL's Benchmark (the spaces, checks
/// and goal configurations of PlanPath; simplification on) and writes its log to `log_file`, the
/// format Planner Arena reads (ompl_benchmark_statistics.py turns it into a database). Writes no
/// console files (OMPL's saveConsoleOutput is off) and nothing else.
/// @throws std::invalid_argument for no or unknown planner names, runs < 1, a time budget ≤ 0,
///         or a problem PlanPath would not plan (its status and message);
///         std::runtime_error when the log cannot be written.
void WriteOmplBenchmark(const PlanningProblem& problem, const PlannerBenchmarkOptions& options,
                        const std::filesystem::path& log_file);

}  // namespace sclera
