#include "hw/encoder.h"

#include <cmath>

namespace sclera {

EncoderModel::EncoderModel(const RobotDescription& robot) {
  for (int j = 0; j < kNumArmJoints; ++j) resolution_[j] = robot.joints[j].resolution;
  resolution_[kDriveD5] = robot.tool_drive.resolution;
}

std::int64_t EncoderModel::ToCounts(int drive, double value) const {
  return static_cast<std::int64_t>(std::llround(value / resolution_[drive]));
}

double EncoderModel::FromCounts(int drive, std::int64_t counts) const {
  return static_cast<double>(counts) * resolution_[drive];
}

Eigen::Matrix<std::int64_t, kNumArmJoints, 1> EncoderModel::ToCounts(const JointVector& q) const {
  Eigen::Matrix<std::int64_t, kNumArmJoints, 1> c;
  for (int j = 0; j < kNumArmJoints; ++j) c[j] = ToCounts(j, q[j]);
  return c;
}

JointVector EncoderModel::FromCounts(
    const Eigen::Matrix<std::int64_t, kNumArmJoints, 1>& counts) const {
  JointVector q;
  for (int j = 0; j < kNumArmJoints; ++j) q[j] = FromCounts(j, counts[j]);
  return q;
}

JointVector EncoderModel::Quantize(const JointVector& q) const { return FromCounts(ToCounts(q)); }

}  // namespace sclera
