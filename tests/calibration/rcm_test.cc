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

TEST(Rcm, ParallelOrTooFewLinesAreRefused) {
  EXPECT_THROW((void)EstimateRcm({{Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ()}}),
               std::invalid_argument);
  EXPECT_THROW((void)EstimateRcm({{Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ()},
                                  {Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitZ()}}),
               std::invalid_argument);
}

}  // namespace
}  // namespace sclera
