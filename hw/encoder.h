#pragma once

#include <array>
#include <cstdint>

#include "geometry/robot/robot_description.h"
#include "hw/drives.h"

namespace sclera {

/// Joint position ↔ encoder counts for the arm's drives, at the robot file's printed
/// resolutions (θ1, θ2: 0.0054°/count; d3: 0.255 µm/count on the rail; θ4: 0.023°/count; the
/// tool drive d5: 0.023°/count at its output shaft). Counts are zero at joint value zero.
/// Single-joint calls take a DriveIndex (0…4: θ1, θ2, d3, θ4, d5); the vector calls cover the
/// four arm joints of a JointVector.
class EncoderModel {
 public:
  explicit EncoderModel(const RobotDescription& robot);

  /// Resolution of drive j per count [rad | m].
  [[nodiscard]] double resolution(int drive) const { return resolution_[drive]; }

  /// The count an ideal encoder reads at joint value `value` (rounded to the nearest count).
  [[nodiscard]] std::int64_t ToCounts(int drive, double value) const;
  /// Joint value [rad | m] at `counts`.
  [[nodiscard]] double FromCounts(int drive, std::int64_t counts) const;
  /// `value` rounded to drive j's count grid [rad | m].
  [[nodiscard]] double Quantize(int drive, double value) const {
    return FromCounts(drive, ToCounts(drive, value));
  }
  /// All four arm joints at once.
  [[nodiscard]] Eigen::Matrix<std::int64_t, kNumArmJoints, 1> ToCounts(const JointVector& q) const;
  [[nodiscard]] JointVector FromCounts(
      const Eigen::Matrix<std::int64_t, kNumArmJoints, 1>& counts) const;
  /// q as the encoders see it: each joint rounded to its count grid.
  [[nodiscard]] JointVector Quantize(const JointVector& q) const;

 private:
  std::array<double, kNumDrives> resolution_{};
};

}  // namespace sclera
