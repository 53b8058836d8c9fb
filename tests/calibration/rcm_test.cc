#include "geometry/calibration/rcm.h"

#include <gtest/gtest.h>

#include "geometry/calibration/calibrate.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

constexpr double kUm = 1e-6, kMm = 1e-3;

TEST(Rcm, TheRcmOfAKnownArmIsFoundWithinTenMicrometres) {
  const RobotDescription robot = LoadRobotDescription(test::Iriss2RobotFile());
  // The nominal arm's RCM is B's origin: at the stage's home, X_MB's translation.
  const Calibration arm = Calibration::Nominal(
      robot, "left",
      RigidTransform(RotX(M_PI) * RotZ(0.4), Eigen::Vector3d(1 * kMm, -2 * kMm, 10 * kMm)));
  SimulationOptions o;  // the paper's OCT noise: 15 µm, 0.035°
  o.seed = 6;
  const std::vector<PoseMeasurement> m = SimulatePoses(robot, arm, o, 6);
  const RcmEstimate r = EstimateRcm(MeasuredToolLines(m));
  EXPECT_LT((r.p_M_rcm - arm.X_MB.translation()).norm(), 10 * kUm);
  EXPECT_EQ(r.lines, 60);
  // The RCM error is what the noise makes of it: tens of µm, not millimetres.
  EXPECT_LT(r.rms, 0.05 * kMm);
  EXPECT_GT(r.rms, 1 * kUm);
  // The model's own lines meet exactly at its RCM.
  const RcmEstimate model = EstimateRcm(ModelToolLines(CalibratedArm(robot, arm), m));
  EXPECT_LT((model.p_M_rcm - arm.X_MB.translation()).norm(), 1e-9);
  EXPECT_LT(model.max, 1e-9);
}

// The nominal arm docked 10 mm below the OCT, and options for `poses` precision poses.
class Repeatability : public ::testing::Test {
 protected:
  static SimulationOptions Poses(int poses) {
    SimulationOptions o;
    o.calibration_poses = poses;
    o.validation_poses = 0;
    return o;
  }
  const RobotDescription robot = LoadRobotDescription(test::Iriss2RobotFile());
  const Calibration arm = Calibration::Nominal(
      robot, "left", RigidTransform(RotX(M_PI), Eigen::Vector3d(0, 0, 10 * kMm)));
};

TEST_F(Repeatability, RepeatedPosesShowTheNoiseTheyWereMadeWith) {
  SimulationOptions one = Poses(10);
  one.noise_position = 15 * kUm;
  one.noise_axis = 0.035 * M_PI / 180.0;
  // Every pose measured 32 times (the paper's precision test), the noise drawn anew each time.
  const std::vector<PoseMeasurement> m = SimulatePrecision(robot, arm, one, 32, false, 3);
  const sclera::Repeatability r = EstimateRepeatability(m);
  EXPECT_EQ(r.poses, 10);
  EXPECT_EQ(r.measurements, 320);
  // The spread about the mean is the noise's RMS (×√(31/32) for the fitted mean).
  EXPECT_NEAR(r.position_rms, 15 * kUm, 2 * kUm);
  EXPECT_NEAR(r.orientation_rms, 0.035 * M_PI / 180.0, 0.005 * M_PI / 180.0);
  std::vector<PoseMeasurement> single(m.begin(), m.begin() + 10);
  EXPECT_THROW((void)EstimateRepeatability(single), std::invalid_argument);
}

TEST_F(Repeatability, ToolExchangesSpreadTheTipAsTheMountErrorsPredict) {
  // The paper's tool-exchange test: the tool removed and mounted again at fixed poses. The
  // expected spread is computed independently of the simulator's draws: by finite differences,
  // each link-4 parameter's displacement of the tip and tilt of the axis at each pose, weighed
  // by its mount error, plus the OCT noise.
  SimulationOptions o = Poses(5);
  o.errors.mount_offset = 0.06 * kMm;
  o.errors.mount_tilt = 0.15 * M_PI / 180.0;
  constexpr int kExchanges = 40;
  const std::vector<PoseMeasurement> m = SimulatePrecision(robot, arm, o, kExchanges, true, 8);
  ASSERT_EQ(m.size(), 5u * kExchanges);
  const sclera::Repeatability r = EstimateRepeatability(m);
  EXPECT_EQ(r.poses, 5);
  double expected_p2 = 0.0, expected_a2 = 0.0;
  const int l4 = DhParameters::kLinkStart[3];
  for (int k = 0; k < 5; ++k) {
    const PoseMeasurement& pose = m[static_cast<std::size_t>(k)];
    const RigidTransform X0 = CalibratedArm(robot, arm).ToolPoseInM(pose.q, pose.stage);
    for (int i = 0; i < 6; ++i) {
      const bool length = i % 2 == 0;  // d4 θ4 b4 β4 a4 α4
      const double sigma = length ? o.errors.mount_offset : o.errors.mount_tilt;
      const double h = length ? 1e-7 : 1e-6;
      Calibration moved = arm;
      moved.eta.eta[l4 + i] += h;
      const RigidTransform X = CalibratedArm(robot, moved).ToolPoseInM(pose.q, pose.stage);
      expected_p2 += sigma * sigma * ((X.translation() - X0.translation()) / h).squaredNorm();
      expected_a2 +=
          sigma * sigma * ((X.rotation().col(2) - X0.rotation().col(2)) / h).squaredNorm();
    }
  }
  expected_p2 = expected_p2 / 5.0 + o.noise_position * o.noise_position;
  expected_a2 = expected_a2 / 5.0 + o.noise_axis * o.noise_axis;
  const double shrink = std::sqrt((kExchanges - 1.0) / kExchanges);  // about the fitted mean
  EXPECT_NEAR(r.position_rms, shrink * std::sqrt(expected_p2), 0.12 * std::sqrt(expected_p2));
  EXPECT_NEAR(r.orientation_rms, shrink * std::sqrt(expected_a2), 0.12 * std::sqrt(expected_a2));
  // Without exchanges only the noise is left.
  const sclera::Repeatability still =
      EstimateRepeatability(SimulatePrecision(robot, arm, o, 40, false, 8));
  EXPECT_NEAR(still.position_rms, o.noise_position, 0.12 * o.noise_position);
  EXPECT_LT(still.position_rms, 0.5 * r.position_rms);
}

TEST(Rcm, ParallelOrTooFewLinesAreRefused) {
  EXPECT_THROW((void)EstimateRcm({{Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ()}}),
               std::invalid_argument);
  EXPECT_THROW((void)EstimateRcm({{Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ()},
                                  {Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitZ()}}),
               std::invalid_argument);
}

}  // namespace
}  // namespace sclera
