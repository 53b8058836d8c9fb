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

TEST(Repeatability, RepeatedPosesShowTheNoiseTheyWereMadeWith) {
  const RobotDescription robot = LoadRobotDescription(test::Iriss2RobotFile());
  const Calibration arm = Calibration::Nominal(
      robot, "left", RigidTransform(RotX(M_PI), Eigen::Vector3d(0, 0, 10 * kMm)));
  SimulationOptions one;
  one.calibration_poses = 10;
  one.validation_poses = 0;
  one.noise_position = 15 * kUm;
  one.noise_axis = 0.035 * M_PI / 180.0;
  // Every pose measured 32 times (the paper's precision test), the noise drawn anew each time.
  std::vector<PoseMeasurement> m;
  for (std::uint64_t repeat = 0; repeat < 32; ++repeat) {
    SimulationOptions o = one;
    o.seed = 3;  // the same poses ...
    std::vector<PoseMeasurement> poses = SimulatePoses(robot, arm, o, 3);
    // ... with fresh noise: re-measure at the commanded pose.
    SimulationOptions noise = one;
    const std::vector<PoseMeasurement> fresh = SimulatePoses(robot, arm, noise, 1000 + repeat);
    for (std::size_t k = 0; k < poses.size(); ++k) {
      const RigidTransform X = CalibratedArm(robot, arm).ToolPoseInM(poses[k].q, poses[k].stage);
      // Keep the pose, take the noise of the other draw (its offset from its own truth).
      const RigidTransform Y = CalibratedArm(robot, arm).ToolPoseInM(fresh[k].q, fresh[k].stage);
      poses[k].p_M_tip = X.translation() + (fresh[k].p_M_tip - Y.translation());
      poses[k].z_M_tool =
          (X.rotation() * Y.rotation().transpose() * fresh[k].z_M_tool).normalized();
      m.push_back(poses[k]);
    }
  }
  const Repeatability r = EstimateRepeatability(m);
  EXPECT_EQ(r.poses, 10);
  EXPECT_EQ(r.measurements, 320);
  // The spread about the mean is the noise's RMS (×√(31/32) for the fitted mean).
  EXPECT_NEAR(r.position_rms, 15 * kUm, 2 * kUm);
  EXPECT_NEAR(r.orientation_rms, 0.035 * M_PI / 180.0, 0.005 * M_PI / 180.0);
  std::vector<PoseMeasurement> single(m.begin(), m.begin() + 10);
  EXPECT_THROW((void)EstimateRepeatability(single), std::invalid_argument);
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
