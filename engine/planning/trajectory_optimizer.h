#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "engine/planning/planning_problem.h"
#include "engine/planning/trajectory.h"

namespace sclera {

/// How the trajectory optimizer weighs and stops.
struct OptimizerOptions {
  /// N: the spline's control points ("knots"), ≥ 8; 0: AutomaticControlPoints of the path.
  int control_points = 0;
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
  /// Ipopt's limited-memory (L-BFGS) Hessian instead of the exact Hessian of the objective
  /// (Gauss–Newton for the RCM rows): far slower on the jerk term (planning_optimizer_bench).
  bool limited_memory = false;
  /// A straight path (two configurations) timed on its line without Ipopt: the same objective
  /// restricted to the line, a linear least-squares problem (OptimizeTrajectory).
  bool straight_lines = true;
};

/// The control points a path needs: a straight one (two waypoints) 16 — its shape is fixed, the
/// control points only time it; one with corners 6 fixed (the ends at rest) and one per 0.25 mm
/// of its tool-point motion bound (ToolMotionBound along its waypoints), at least two per
/// waypoint interval, within [16, 100].
[[nodiscard]] int AutomaticControlPoints(const std::vector<Configuration>& path);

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
/// (SplineTrajectory), solved by Ipopt (TNLP; exact first derivatives; MUMPS). Variables: the
/// free control points (the first three fixed at the start, the last three at the path's end, so
/// the motion starts and ends at rest), within a trust region about the warm start (0.1 rad,
/// 1 mm) and the position limits. Minimizes Σ (Δ³c / jerk limit)² (the squared jerk at the
/// spacing, a constant factor) + path_weight · deviation from the path. Constraints at every
/// knot point: RCM error ≤ rcm_fraction · bound, clearance ≥ margin + clearance_buffer (or half
/// the warm start's margin distance there where that is less), with exact gradients through the
/// distance field. The Hessian: exact for the objective, Gauss–Newton for the RCM rows
/// (`limited_memory`: Ipopt's L-BFGS instead).
///
/// Time is then set exactly rather than optimized inside the NLP: the least knot spacing at which
/// the control points' differences keep every velocity, acceleration and jerk limit, which by the
/// convex hull holds everywhere on the curve. (With the spacing a variable, a time term only
/// moves the spacing, which the limits fix anyway; and the NLP converges far more slowly.) A
/// result slower than the warm start — the spline through the path, timed the same way — gives
/// way to the warm start when that meets the constraints; so does a failed solve. Warm-started
/// from `path` (SplineTrajectory::Through). Ipopt's output stays quiet unless `verbose`.
///
/// A straight path (two configurations, `straight_lines`) is timed on its line instead: its
/// control points kept on the segment, the same objective over their positions along it is a
/// quadratic whose normal equations give the optimum exactly; the curve then stays on the
/// segment the planner checked (convex hull), so no constraint row is needed. Status
/// "timed_on_the_line"; Ipopt solves it when a control point would leave the segment or a knot
/// breaks the contract.
/// @throws std::invalid_argument for a path of fewer than 2 configurations or of the wrong size,
///         fewer than 8 control points, or options out of range.
[[nodiscard]] OptimizerResult OptimizeTrajectory(const PlanningProblem& problem,
                                                 const std::vector<Configuration>& path,
                                                 const OptimizerOptions& options = {});

}  // namespace sclera
