#pragma once

#include <string>

#include "geometry/robot/robot_description.h"

namespace sclera {

/// Position limits of the arm joints (θ1, θ2, d3, θ4). Units: rad, rad, m, rad.
struct JointLimits {
  JointVector lower = JointVector::Constant(-1e300);
  JointVector upper = JointVector::Constant(1e300);

  /// The robot file's limits.
  [[nodiscard]] static JointLimits FromRobot(const RobotDescription& robot) {
    return {robot.lower_limits(), robot.upper_limits()};
  }
  /// True when every joint lies within its limits, widened by `tolerance` (rad or m).
  [[nodiscard]] bool Contains(const JointVector& q, double tolerance = 0.0) const {
    return ((q - lower).array() >= -tolerance).all() && ((upper - q).array() >= -tolerance).all();
  }
  /// q moved into the limits joint by joint.
  [[nodiscard]] JointVector Clamp(const JointVector& q) const {
    return q.cwiseMax(lower).cwiseMin(upper);
  }
};

/// Human name of a joint with the unit files use for it ("theta1 [deg]").
[[nodiscard]] std::string JointName(int joint);

/// Converts a joint value from SI to the file unit (deg for revolute, mm for d3).
[[nodiscard]] double JointToFileUnits(int joint, double value);
/// Converts a joint value from the file unit (deg, or mm for d3) to SI.
[[nodiscard]] double JointFromFileUnits(int joint, double value);

}  // namespace sclera
