#include "hw/encoder.h"

#include <numbers>
#include <random>

#include <gtest/gtest.h>

#include "tests/support/test_data.h"

namespace sclera {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

TEST(EncoderModel, CountsAtThePrintedResolutions) {
  const EncoderModel enc(LoadRobotDescription(test::Iriss2RobotFile()));
  // θ1: 0.0054°/count → −10° is −1851.85 counts, read as −1852.
  EXPECT_EQ(enc.ToCounts(kTheta1, -10 * kDeg), -1852);
  EXPECT_EQ(enc.ToCounts(kTheta2, 0.0054 * kDeg), 1);
  // d3: 0.255 µm/count → 1 mm is 3921.57 counts.
  EXPECT_EQ(enc.ToCounts(kD3, 1e-3), 3922);
  // θ4: 0.023°/count → 360° is 15652.17 counts.
  EXPECT_EQ(enc.ToCounts(kTheta4, 360 * kDeg), 15652);
  // The tool drive d5: 0.023°/count at its output shaft, as θ4.
  EXPECT_EQ(enc.ToCounts(kDriveD5, 360 * kDeg), 15652);
  EXPECT_DOUBLE_EQ(enc.Quantize(kDriveD5, 0.03 * kDeg), 0.023 * kDeg);
  EXPECT_DOUBLE_EQ(enc.FromCounts(kD3, 4), 4 * 0.255e-6);
  EXPECT_DOUBLE_EQ(enc.FromCounts(kTheta1, -1852), -1852 * 0.0054 * kDeg);
}

TEST(EncoderModel, QuantizationErrorIsAtMostHalfACount) {
  const RobotDescription robot = LoadRobotDescription(test::Iriss2RobotFile());
  const EncoderModel enc(robot);
  std::mt19937_64 rng(5);
  for (int i = 0; i < 10000; ++i) {
    JointVector q;
    for (int j = 0; j < kNumArmJoints; ++j) {
      q[j] = std::uniform_real_distribution<double>(robot.joints[j].min, robot.joints[j].max)(rng);
    }
    const JointVector back = enc.Quantize(q);
    for (int j = 0; j < kNumArmJoints; ++j) {
      ASSERT_LE(std::abs(back[j] - q[j]), 0.5 * robot.joints[j].resolution * (1 + 1e-12));
    }
    // Counts round-trip exactly.
    const auto counts = enc.ToCounts(q);
    ASSERT_EQ(enc.ToCounts(enc.FromCounts(counts)), counts);
  }
}

}  // namespace
}  // namespace sclera
