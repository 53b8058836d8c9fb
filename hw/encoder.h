#pragma once

#include <cstdint>

#include "geometry/robot/robot_description.h"

namespace sclera {

/// Joint position ↔ encoder counts for the arm's drives, at the robot file's printed
/// resolutions (θ1, θ2: 0.0054°/count; d3: 0.255 µm/count on the rail; θ4: 0.023°/count).
/// Counts are zero at joint value zero.
class EncoderModel {
 public:
  explicit EncoderModel(const RobotDescription& robot);

  /// Resolution of joint j per count [rad | m].
  [[nodiscard]] double resolution(int joint) const { return resolution_[joint]; }

  /// The count an ideal encoder reads at joint value `value` (rounded to the nearest count).
  [[nodiscard]] std::int64_t ToCounts(int joint, double value) const;
  /// Joint value [rad | m] at `counts`.
  [[nodiscard]] double FromCounts(int joint, std::int64_t counts) const;
  /// All four joints at once.
  [[nodiscard]] Eigen::Matrix<std::int64_t, kNumArmJoints, 1> ToCounts(const JointVector& q) const;
  [[nodiscard]] JointVector FromCounts(
      const Eigen::Matrix<std::int64_t, kNumArmJoints, 1>& counts) const;
  /// q as the encoders see it: each joint rounded to its count grid.
  [[nodiscard]] JointVector Quantize(const JointVector& q) const;

 private:
  JointVector resolution_;
};

}  // namespace sclera
