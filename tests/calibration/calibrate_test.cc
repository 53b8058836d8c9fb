#include "geometry/calibration/calibrate.h"

#include <cmath>

#include <gtest/gtest.h>

#include "tests/support/test_data.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3, kDeg = M_PI / 180.0;

class CalibrateTest : public ::testing::Test {
 protected:
  RobotDescription robot_ = LoadRobotDescription(test::Iriss2RobotFile());
  // The OCT frame 10 mm above the RCM, looking down the tool axis at rest (a docking pose).
  Calibration nominal_ = Calibration::Nominal(
      robot_, "left",
      RigidTransform(RotX(M_PI) * RotZ(0.3), Eigen::Vector3d(0.5 * kMm, -0.3 * kMm, 10 * kMm)));
};

TEST_F(CalibrateTest, CtPlusFkReachesThePapersAccuracyAndCtAloneDoesNot) {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    SimulationOptions o;
    o.seed = seed;
    const Simulation sim = SimulateMeasurements(robot_, nominal_, o);
    CalibrationOptions ct;
    ct.mode = CalibrationMode::kCt;
    const CalibrationReport r_ct = Calibrate(robot_, nominal_, sim.measurements, ct);
    const CalibrationReport r_fk =
        Calibrate(robot_, nominal_, sim.measurements, CalibrationOptions{});
    // Before: the assembly errors show in full.
    EXPECT_GT(r_ct.nominal_validation_set.position_rms, 0.25 * kMm) << seed;
    // CT only absorbs the base pose, not the links' errors.
    EXPECT_GE(r_ct.validation_set.position_rms, 0.25 * kMm) << seed;
    // CT+FK: the noise floor (15 µm, 0.035°) with 30 poses (paper: 0.056 mm).
    EXPECT_LT(r_fk.validation_set.position_rms, 0.03 * kMm) << seed;
    EXPECT_LT(r_fk.validation_set.orientation_rms, 0.1 * kDeg) << seed;
    EXPECT_FALSE(r_fk.fixed_parameters.empty());  // the chain has redundant directions
    EXPECT_EQ(r_fk.estimated_parameters.size() + r_fk.fixed_parameters.size(),
              static_cast<std::size_t>(kNumCalibrationParameters));
    RecordProperty("seed" + std::to_string(seed) + "_ct_validation_rms_um",
                   std::to_string(r_ct.validation_set.position_rms * 1e6));
    RecordProperty("seed" + std::to_string(seed) + "_ctfk_validation_rms_um",
                   std::to_string(r_fk.validation_set.position_rms * 1e6));
  }
}

TEST_F(CalibrateTest, NoiselessMeasurementsAreFitExactly) {
  SimulationOptions o;
  o.noise_position = 0.0;
  o.noise_axis = 0.0;
  const Simulation sim = SimulateMeasurements(robot_, nominal_, o);
  const CalibrationReport r = Calibrate(robot_, nominal_, sim.measurements, CalibrationOptions{});
  EXPECT_LT(r.validation_set.position_rms, 0.1e-6);
  EXPECT_LT(r.validation_set.orientation_rms, 1e-6);
  // The calibrated arm predicts the true arm anywhere, not only at the measured poses.
  const CalibratedArm truth(robot_, sim.truth), found(robot_, r.calibration);
  for (const JointVector& q :
       {JointVector(-0.3, 0.4, 5e-3, 0.2), JointVector(-1.0, -0.5, 3e-3, 2.0)}) {
    EXPECT_LT((truth.ToolPoseInM(q, truth.stage_home()).translation() -
               found.ToolPoseInM(q, found.stage_home()).translation())
                  .norm(),
              1e-6);
  }
}

TEST_F(CalibrateTest, NeedsNoGuessOfTheCtPose) {
  SimulationOptions o;
  o.seed = 9;
  const Simulation sim = SimulateMeasurements(robot_, nominal_, o);
  // Start from X_MB = identity: 180° and 10 mm away from the docking pose.
  const Calibration blind = Calibration::Nominal(robot_, "left");
  const CalibrationReport r = Calibrate(robot_, blind, sim.measurements, CalibrationOptions{});
  EXPECT_LT(r.validation_set.position_rms, 0.03 * kMm);
}

TEST_F(CalibrateTest, AToolExchangeIsRecalibratedFromFivePoses) {
  SimulationOptions o;
  o.seed = 4;
  const Simulation sim = SimulateMeasurements(robot_, nominal_, o);
  const CalibrationReport before =
      Calibrate(robot_, nominal_, sim.measurements, CalibrationOptions{});
  // The new tool sits differently in its holder: link 4's offsets and tilt change.
  Calibration exchanged = sim.truth;
  DhParameters::Vector& eta = exchanged.eta.eta;
  const int l4 = DhParameters::kLinkStart[3];
  eta[l4 + 0] += 0.4 * kMm;    // d4
  eta[l4 + 2] += -0.3 * kMm;   // b4
  eta[l4 + 3] += 0.4 * kDeg;   // β4
  eta[l4 + 4] += 0.25 * kMm;   // a4
  eta[l4 + 5] += -0.3 * kDeg;  // α4
  SimulationOptions five = o;
  five.calibration_poses = 5;
  five.validation_poses = 30;
  const std::vector<PoseMeasurement> after = SimulatePoses(robot_, exchanged, five, 77);
  const CalibratedArm stale(robot_, before.calibration);
  EXPECT_GT(EvaluateCalibration(stale, after, true).position_rms, 0.2 * kMm);
  CalibrationOptions tool;
  tool.mode = CalibrationMode::kTool;
  const CalibrationReport r = Calibrate(robot_, before.calibration, after, tool);
  EXPECT_LT(r.validation_set.position_rms, 0.03 * kMm);
  RecordProperty("tool_validation_rms_um", std::to_string(r.validation_set.position_rms * 1e6));
}

TEST_F(CalibrateTest, ToolRecalibrationNeedsFivePoses) {
  SimulationOptions o;
  o.calibration_poses = 4;
  o.validation_poses = 5;
  const Simulation sim = SimulateMeasurements(robot_, nominal_, o);
  CalibrationOptions tool;
  tool.mode = CalibrationMode::kTool;
  try {
    (void)Calibrate(robot_, nominal_, sim.measurements, tool);
    FAIL() << "4 poses accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("at least 5"), std::string::npos) << e.what();
  }
}

TEST(CalibrationMode, NamesRoundTrip) {
  for (CalibrationMode m : {CalibrationMode::kCt, CalibrationMode::kCtFk, CalibrationMode::kTool}) {
    EXPECT_EQ(CalibrationModeFromString(ToString(m)), m);
  }
  EXPECT_THROW((void)CalibrationModeFromString("fk"), std::invalid_argument);
}

}  // namespace
}  // namespace sclera
