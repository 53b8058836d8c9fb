#pragma once

#include <string_view>

#include <Eigen/Core>

#include "geometry/robot/robot_description.h"

namespace sclera {

/// Outcome of an inverse-kinematics query. Expected outcomes are values, never exceptions.
enum class IkStatus {
  kConverged,     ///< the tip reaches the target within tolerance, every joint inside its limits
  kAtLimit,       ///< the target is reached, but with a joint on its limit (no margin left)
  kUnreachable,   ///< no in-limits configuration reaches the target; q has the nearest tip
  kNotConverged,  ///< the solver stopped before reaching the target or a nearest point
};

/// "converged", "at_limit", "unreachable", "not_converged".
[[nodiscard]] std::string_view ToString(IkStatus status);

/// True for kConverged and kAtLimit: the target is reached.
[[nodiscard]] inline bool Reached(IkStatus status) {
  return status == IkStatus::kConverged || status == IkStatus::kAtLimit;
}

/// Result of an inverse-kinematics query on the tip position.
struct IkResult {
  IkStatus status = IkStatus::kNotConverged;
  JointVector q = JointVector::Zero();  ///< the solution, or the in-limits q nearest the target
  Eigen::Vector3d p_tip = Eigen::Vector3d::Zero();  ///< tip at q, in the target's frame [m]
  double error = 0.0;                               ///< |p_tip − target| [m]
  int iterations = 0;  ///< solver iterations used (0 for a closed form)
};

/// Options of the numeric tip-position solver.
struct IkOptions {
  double tolerance = 1e-10;  ///< tip position tolerance [m] (0.1 nm)
  int max_iterations = 60;
  /// A joint within this distance of a limit counts as on it [rad or m].
  double limit_tolerance = 1e-12;
};

}  // namespace sclera
