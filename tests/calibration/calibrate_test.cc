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

TEST_F(CalibrateTest, ObservableParametersAreRecoveredWithinThreeSigma) {
  // Truth with assembly errors of the paper's scale in every parameter the campaign can
  // identify, and none in those it fixes (which an identifiable one would otherwise absorb, so
  // that only the model, not each parameter, could match the truth). Each estimate's error
  // against the truth, in units of its reported standard deviation, must behave like a
  // standard normal draw: within 3σ nearly always, and of RMS near 1 (the σ is neither
  // optimistic nor needlessly pessimistic).
  std::vector<double> z;
  int outside = 0;
  for (std::uint64_t seed = 21; seed < 33; ++seed) {
    SimulationOptions o;
    o.seed = seed;
    const Simulation all = SimulateMeasurements(robot_, nominal_, o);
    const CalibrationReport first =
        Calibrate(robot_, nominal_, all.measurements, CalibrationOptions{});
    std::vector<double> truth_gamma(kNumCalibrationParameters);
    Calibration truth = all.truth;
    CtParameters t = CtFromTransform(truth.X_MB);
    const CtParameters t_nominal = CtFromTransform(nominal_.X_MB);
    for (const ParameterEstimate& p : first.parameters) {
      if (p.estimated) continue;
      for (int i = 0; i < kNumCalibrationParameters; ++i) {
        if (CalibrationParameterName(i) != p.name) continue;
        if (i < DhParameters::kSize) {
          truth.eta.eta[i] = nominal_.eta.eta[i];
        } else {
          t[i - DhParameters::kSize] = t_nominal[i - DhParameters::kSize];
        }
      }
    }
    truth.X_MB = TransformFromCt(t);
    for (int i = 0; i < kNumCalibrationParameters; ++i) {
      truth_gamma[i] = i < DhParameters::kSize ? truth.eta.eta[i] : t[i - DhParameters::kSize];
    }
    const std::vector<PoseMeasurement> m = SimulatePoses(robot_, truth, o, seed * 7 + 1);
    const CalibrationReport r = Calibrate(robot_, nominal_, m, CalibrationOptions{});
    ASSERT_EQ(r.parameters.size(), static_cast<std::size_t>(kNumCalibrationParameters));
    // A redundant group always gives up the same member, whatever the errors.
    EXPECT_EQ(r.fixed_parameters, first.fixed_parameters) << seed;
    // The noise the fit sees is the noise the simulation made.
    EXPECT_NEAR(r.noise_factor, 1.0, 0.35) << seed;
    for (int i = 0; i < kNumCalibrationParameters; ++i) {
      const ParameterEstimate& p = r.parameters[i];
      EXPECT_EQ(p.name, CalibrationParameterName(i));
      if (!p.estimated) {
        EXPECT_EQ(p.std, 0.0);
        EXPECT_NEAR(p.value, truth_gamma[i], 1e-12) << p.name;
        continue;
      }
      ASSERT_GT(p.std, 0.0) << p.name;
      const double zi = (p.value - truth_gamma[i]) / p.std;
      z.push_back(zi);
      if (std::abs(zi) > 3.0) ++outside;
    }
  }
  ASSERT_GT(z.size(), 150u);
  double sum2 = 0.0;
  for (const double v : z) sum2 += v * v;
  const double rms = std::sqrt(sum2 / static_cast<double>(z.size()));
  // A standard normal leaves 0.27 % beyond 3σ; allow 2 %.
  EXPECT_LE(outside, static_cast<int>(0.02 * static_cast<double>(z.size()))) << outside;
  EXPECT_GT(rms, 0.75);
  EXPECT_LT(rms, 1.25);
  RecordProperty("normalized_error_rms", std::to_string(rms));
  RecordProperty("beyond_3_sigma", std::to_string(outside) + " of " + std::to_string(z.size()));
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
