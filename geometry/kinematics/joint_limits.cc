#include "geometry/kinematics/joint_limits.h"

#include <array>
#include <numbers>

namespace sclera {

std::string JointName(int joint) {
  static const std::array<std::string, kNumArmJoints> kNames = {"theta1", "theta2", "d3", "theta4"};
  return kNames.at(static_cast<std::size_t>(joint));
}

double JointToFileUnits(int joint, double value) {
  return joint == kD3 ? value * 1e3 : value * 180.0 / std::numbers::pi;
}

double JointFromFileUnits(int joint, double value) {
  return joint == kD3 ? value * 1e-3 : value * std::numbers::pi / 180.0;
}

}  // namespace sclera
