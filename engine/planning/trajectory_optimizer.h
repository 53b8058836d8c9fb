#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "engine/planning/planning_problem.h"
#include "engine/planning/trajectory.h"

namespace sclera {

/// How the trajectory optimizer weighs and stops.
struct OptimizerOptions {
  int control_points = 100;  ///< N: the spline's control points ("knots"), ≥ 8
  /// Weight of the squared deviation of the control points from the initial path (each DOF
  /// scaled by its range), against the jerk term.
  double path_weight = 1e-2;
  /// Clearance the optimizer keeps above each label's margin at the knots [m]: room for the
  /// curve between knots (validation checks every 1 ms sample and continuously).
  double clearance_buffer = 20e-6;
  /// The RCM error the optimizer keeps below the bound, as a fraction of it.
  double rcm_fraction = 0.9;
  int max_iterations = 100;
  double tolerance = 1e-6;  ///< Ipopt's tol (scaled problem)
  double max_time = 5.0;    ///< [s] Ipopt's max_cpu_time
  bool verbose = false;     ///< Ipopt's output (print_level 5); quiet otherwise
  /// Ipopt's limited-memory (L-BFGS) Hessian instead of the exact Hessian of the objective and
  /// the limit rows (Gauss–Newton for the RCM rows): converges far more slowly on the jerk term.
  bool limited_memory = false;
};

/// What the optimizer returned.
struct OptimizerResult {
  bool success = false;
  std::string status;   ///< Ipopt's return status in words ("solve_succeeded", …)
  std::string message;  ///< why it failed, in words a user can act on
  SplineTrajectory trajectory;
  int iterations = 0;
  double objective = 0.0;
  double time = 0.0;  ///< [s]
};

/// Direct transcription of the motion over a uniform cubic B-spline of N control points
/// (SplineTrajectory), solved by Ipopt (TNLP; exact first derivatives, limited-memory Hessian,
/// MUMPS). Variables: the free control points (the first three fixed at the start, the last three
/// at the path's end, so the motion starts and ends at rest) and the knot spacing h. Minimizes
/// ∫ jerk² (each DOF scaled by its jerk limit) + time_weight · T + path_weight · deviation from
/// the initial path. Constraints: position limits (bounds on the control points), velocity,
/// acceleration and jerk limits on the control points' differences (so, by the convex hull,
/// everywhere on the curve), RCM error ≤ rcm_fraction · bound and clearance ≥ margin +
/// clearance_buffer at every knot point (exact gradients through the distance field). Warm-started
/// from `path` (SplineTrajectory::Through, with h from the slowest DOF's limits). Ipopt's output
/// stays quiet unless `verbose`.
[[nodiscard]] OptimizerResult OptimizeTrajectory(const PlanningProblem& problem,
                                                 const std::vector<Configuration>& path,
                                                 const OptimizerOptions& options = {});

}  // namespace sclera
