#include "hw/encoder.h"

#include <cmath>

namespace sclera {

EncoderModel::EncoderModel(const RobotDescription& robot) {
  for (int j = 0; j < kNumArmJoints; ++j) resolution_[j] = robot.joints[j].resolution;
}

std::int64_t EncoderModel::ToCounts(int joint, double value) const {
  return static_cast<std::int64_t>(std::llround(value / resolution_[joint]));
}

double EncoderModel::FromCounts(int joint, std::int64_t counts) const {
  return static_cast<double>(counts) * resolution_[joint];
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
