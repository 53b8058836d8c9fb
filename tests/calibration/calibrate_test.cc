#include "geometry/calibration/calibrate.h"

#include <algorithm>
#include <cmath>
#include <fstream>

#include <gtest/gtest.h>

#include "geometry/io/yaml_reader.h"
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

TEST_F(CalibrateTest, DirectionsTheCampaignCannotSeeAreFoundAndFixed) {
  // Without tool roll (θ4 the same at every pose), the tool link's lateral offsets and tilt
  // cannot be told from the other links': a campaign that never rolls the tool must say so.
  SimulationOptions o;
  o.seed = 12;
  o.noise_position = 0.0;
  o.noise_axis = 0.0;
  const Simulation sim = SimulateMeasurements(robot_, nominal_, o);
  const CalibrationReport rolling =
      Calibrate(robot_, nominal_, sim.measurements, CalibrationOptions{});
  std::vector<PoseMeasurement> no_roll = SimulatePoses(robot_, sim.truth, o, 13);
  const CalibratedArm truth(robot_, sim.truth);
  for (PoseMeasurement& m : no_roll) {
    m.q[kTheta4] = 0.7;
    const RigidTransform X = truth.ToolPoseInM(m.q, m.stage);
    m.p_M_tip = X.translation();
    m.z_M_tool = X.rotation().col(2);
  }
  const CalibrationReport fixed = Calibrate(robot_, nominal_, no_roll, CalibrationOptions{});
  EXPECT_GT(fixed.fixed_parameters.size(), rolling.fixed_parameters.size() + 1);
  const auto has = [&](const std::string& name) {
    return std::find(fixed.fixed_parameters.begin(), fixed.fixed_parameters.end(), name) !=
           fixed.fixed_parameters.end();
  };
  EXPECT_TRUE(has("b4") || has("a4") || has("alpha4") || has("beta4"));
  // Fixing them loses nothing the campaign can see: its poses are still fit exactly.
  EXPECT_LT(fixed.validation_set.position_rms, 0.1e-6);
  // The singular values say why: the smallest are (numerically) zero.
  EXPECT_LT(fixed.singular_values.back(), 1e-6 * fixed.singular_values.front());
}

TEST_F(CalibrateTest, AssemblyErrorFileKeepsDefaultsAndChecksUnits) {
  const std::filesystem::path dir = test::TempDir("assembly_errors");
  {
    std::ofstream(dir / "ok.yaml") << "joint_offset: 1 deg\nct_position: 2 mm\n";
    std::ofstream(dir / "bad.yaml") << "joint_offset: 1 mm\nlink_offset: -1 mm\nwobble: 3 deg\n";
  }
  const AssemblyErrors e = LoadAssemblyErrors(dir / "ok.yaml");
  EXPECT_NEAR(e.joint_offset, 1 * kDeg, 1e-15);
  EXPECT_NEAR(e.ct_position, 2 * kMm, 1e-15);
  EXPECT_EQ(e.tool_offset, AssemblyErrors{}.tool_offset);
  try {
    (void)LoadAssemblyErrors(dir / "bad.yaml");
    FAIL() << "accepted";
  } catch (const SchemaError& err) {
    EXPECT_EQ(err.problems().size(), 3u) << err.what();
    const std::string text = err.what();
    EXPECT_NE(text.find("bad.yaml:1:"), std::string::npos) << text;
    EXPECT_NE(text.find("link_offset"), std::string::npos) << text;
    EXPECT_NE(text.find("wobble"), std::string::npos) << text;
  }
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
