#include "geometry/kinematics/calibrated_arm.h"

#include <fstream>
#include <numbers>
#include <random>
#include <regex>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "geometry/io/yaml_reader.h"
#include "tests/support/kinematics_fixtures.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

using ::testing::ContainsRegex;

constexpr double kDeg = std::numbers::pi / 180.0;

class CalibratedArmTest : public ::testing::Test {
 protected:
  CalibratedArmTest() : robot_(LoadRobotDescription(test::Iriss2RobotFile())) {}

  JointVector RandomInLimits() {
    JointVector q;
    for (int j = 0; j < kNumArmJoints; ++j) {
      q[j] =
          std::uniform_real_distribution<double>(robot_.joints[j].min, robot_.joints[j].max)(rng_);
    }
    return q;
  }
  // Assembly errors of the paper's scale (its uncalibrated error is 0.45 mm RMS): joint
  // offsets and axis misalignments up to 0.5°, link offsets and the tool offset up to 0.5 mm.
  Calibration PerturbedCalibration() {
    Calibration c = Calibration::Nominal(robot_, "left", RandomPose());
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int i = 0; i < DhParameters::kSize; ++i) {
      c.eta.eta[i] += DhParameters::IsAngle(i) ? 0.5 * kDeg * u(rng_) : 0.5e-3 * u(rng_);
    }
    c.mode = "ct+fk";
    return c;
  }
  RigidTransform RandomPose() {
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    return {RotationFromZyx({3.0 * u(rng_), 1.5 * u(rng_), 3.0 * u(rng_)}),
            Eigen::Vector3d(u(rng_), u(rng_), u(rng_)) * 0.02};
  }

  RobotDescription robot_;
  std::mt19937_64 rng_{11};
};

TEST_F(CalibratedArmTest, NominalCalibrationIsTheClosedFormSeenFromM) {
  const RigidTransform X_MB = RandomPose();
  const CalibratedArm arm(robot_, Calibration::Nominal(robot_, "left", X_MB));
  const SpmArm closed = SpmArm::FromRobot(robot_);
  for (int i = 0; i < 500; ++i) {
    const JointVector q = RandomInLimits();
    const RigidTransform X_MT = arm.ToolPoseInM(q, arm.stage_home());
    ASSERT_TRUE(X_MT.IsNearlyEqualTo(X_MB * closed.ToolPose(q), 1e-12));
    // The nominal tool line passes through the RCM, the origin of B, at X_MB's translation.
    ASSERT_LT(arm.RcmError(q, arm.stage_home(), X_MB.translation()), 1e-15);
  }
}

TEST_F(CalibratedArmTest, StageMovesTheToolAlongTheStageAxes) {
  const RigidTransform X_MB = RandomPose();
  const CalibratedArm arm(robot_, Calibration::Nominal(robot_, "left", X_MB));
  const JointVector q(-0.3, 0.2, 0.01, 0.0);
  const Eigen::Vector3d ds(2e-3, -1e-3, 0.5e-3);
  const Eigen::Vector3d moved = arm.ToolPoseInM(q, arm.stage_home() + ds).translation();
  const Eigen::Vector3d expected =
      arm.ToolPoseInM(q, arm.stage_home()).translation() + X_MB.rotation() * arm.arm().R_BS() * ds;
  EXPECT_LT((moved - expected).norm(), 1e-15);
}

TEST_F(CalibratedArmTest, RcmErrorOfAToolLineOffsetSideways) {
  // a3 shifts the tool line perpendicular to itself by a3: it then misses the RCM by |a3| in
  // every configuration.
  Calibration c = Calibration::Nominal(robot_, "left");
  c.eta.eta[10] = 0.12e-3;  // a3
  const CalibratedArm arm(robot_, c);
  for (int i = 0; i < 200; ++i) {
    ASSERT_NEAR(arm.RcmError(RandomInLimits(), arm.stage_home(), Eigen::Vector3d::Zero()), 0.12e-3,
                1e-15);
  }
}

TEST_F(CalibratedArmTest, CalibrationJacobianMatchesFiniteDifferences) {
  for (int trial = 0; trial < 50; ++trial) {
    const Calibration c = PerturbedCalibration();
    const CalibratedArm arm(robot_, c);
    const JointVector q = RandomInLimits();
    const Eigen::Vector3d s = arm.stage_home() + Eigen::Vector3d(3e-3, -2e-3, 1e-3);
    const CalibrationJacobian J = arm.ParameterJacobian(q, s);
    for (int k = 0; k < kNumCalibrationParameters; ++k) {
      const bool angle =
          k < DhParameters::kSize ? DhParameters::IsAngle(k) : k >= DhParameters::kSize + 3;
      const double h = angle ? 1e-6 : 1e-7;
      const auto evaluate = [&](double delta) {
        Calibration ck = c;
        if (k < DhParameters::kSize) {
          ck.eta.eta[k] += delta;
        } else {
          CtParameters t = CtFromTransform(c.X_MB);
          t[k - DhParameters::kSize] += delta;
          ck.X_MB = TransformFromCt(t);
        }
        return CalibratedArm(robot_, ck).ToolPoseInM(q, s);
      };
      const RigidTransform Xp = evaluate(h), Xm = evaluate(-h);
      const Eigen::Vector3d dp = (Xp.translation() - Xm.translation()) / (2 * h);
      const Eigen::Vector3d du = (Xp.rotation().col(2) - Xm.rotation().col(2)) / (2 * h);
      ASSERT_LT((J.block<3, 1>(0, k) - dp).norm(), 1e-8) << "parameter " << k;
      ASSERT_LT((J.block<3, 1>(3, k) - du).norm(), 1e-8) << "parameter " << k;
    }
    // Joint Jacobian in M against finite differences too.
    const ArmJacobian Jq = arm.JointJacobianInM(q);
    const ArmJacobian fd = test::FiniteDifferenceJacobian(
        [&arm, &s](const JointVector& x) { return arm.ToolPoseInM(x, s); }, q);
    ASSERT_LT((Jq.topRows<3>() - fd.topRows<3>()).cwiseAbs().maxCoeff(), 1e-9);
    ASSERT_LT((Jq.bottomRows<3>() - fd.bottomRows<3>()).cwiseAbs().maxCoeff(), 1e-8);
  }
}

TEST_F(CalibratedArmTest, NumericIkConvergesOnAPerturbedModel) {
  constexpr int kArms = 20, kTargetsPerArm = 500, kTargets = kArms * kTargetsPerArm;
  int reached_cold = 0, reached_warm = 0;
  for (int a = 0; a < kArms; ++a) {
    const CalibratedArm arm(robot_, PerturbedCalibration());
    for (int i = 0; i < kTargetsPerArm; ++i) {
      const JointVector q = RandomInLimits();
      // Reachable by construction: the calibrated tip of an in-limits configuration.
      const Eigen::Vector3d p_M = arm.ToolPoseInM(q, arm.stage_home()).translation();
      const IkResult cold = arm.InverseKinematicsInM(p_M, q[kTheta4], arm.stage_home());
      if (Reached(cold.status) && cold.error < 1e-7 &&
          (arm.ToolPoseInM(cold.q, arm.stage_home()).translation() - p_M).norm() < 1e-7 &&
          arm.limits().Contains(cold.q)) {
        ++reached_cold;
      }
      // Warm start from a nearby configuration (0.01 rad, 0.1 mm away).
      const JointVector seed = arm.limits().Clamp(q + JointVector(0.01, -0.01, 1e-4, 0.0));
      const IkResult warm = arm.InverseKinematicsInM(p_M, q[kTheta4], arm.stage_home(), seed);
      if (Reached(warm.status) && warm.error < 1e-7 && arm.limits().Contains(warm.q)) {
        ++reached_warm;
      }
    }
  }
  EXPECT_GE(reached_cold, static_cast<int>(0.999 * kTargets));
  EXPECT_GE(reached_warm, static_cast<int>(0.999 * kTargets));
}

TEST_F(CalibratedArmTest, UnreachableTargetsGiveTheNearestTipAndNeverThrow) {
  const Calibration c = PerturbedCalibration();
  const CalibratedArm arm(robot_, c);
  const std::vector<Eigen::Vector3d> targets = {{0.0, 0.0, 0.05},     // beyond d3's 25 mm
                                                {0.02, -0.02, 0.01},  // far outside the cone
                                                {0.0, 0.0, -0.2},     // far behind the RCM
                                                {NAN, 0.0, 0.0}};
  for (const Eigen::Vector3d& p_B : targets) {
    IkResult r;
    ASSERT_NO_THROW(r = arm.InverseKinematicsInB(p_B, 0.0));
    EXPECT_EQ(r.status, IkStatus::kUnreachable);
    EXPECT_TRUE(arm.limits().Contains(r.q));
    if (!p_B.allFinite()) continue;
    EXPECT_LT((arm.ToolPoseInB(r.q).translation() - r.p_tip).norm(), 1e-15);
    // No in-limits configuration on a grid comes closer (independent search).
    const double grid_best = test::GridNearestTipDistance(
        [&arm](const JointVector& q) { return arm.ToolPoseInB(q).translation(); }, arm.limits(),
        p_B, 35, 40, 65);
    EXPECT_LE(r.error, grid_best + 1e-9) << p_B.transpose();
  }
}

TEST_F(CalibratedArmTest, CalibrationFileRoundTrip) {
  const Calibration c = PerturbedCalibration();
  const std::filesystem::path file = test::TempDir("calibration") / "calib.yaml";
  SaveCalibration(c, file);
  const Calibration back = LoadCalibration(file);
  EXPECT_EQ(back.robot, c.robot);
  EXPECT_EQ(back.arm, c.arm);
  EXPECT_EQ(back.mode, c.mode);
  for (int i = 0; i < DhParameters::kSize; ++i) {
    EXPECT_NEAR(back.eta.eta[i], c.eta.eta[i], 1e-15) << DhParameters::Name(i);
  }
  EXPECT_TRUE(back.X_MB.IsNearlyEqualTo(c.X_MB, 1e-15));
}

TEST_F(CalibratedArmTest, CalibrationFileErrorsNameLineAndField) {
  const std::string good = FormatCalibration(Calibration::Nominal(robot_, "left"));
  const auto error_of = [](const std::string& text) -> std::string {
    try {
      (void)ParseCalibration(text, "calib.yaml");
    } catch (const SchemaError& e) {
      return e.what();
    }
    return "";
  };
  std::string unknown = good + "colour: red\n";
  EXPECT_THAT(error_of(unknown), ContainsRegex("calib\\.yaml:[0-9]+:1: colour: unknown field"));
  const std::string no_unit =
      std::regex_replace(good, std::regex("alpha: ([0-9.]+) deg"), "alpha: $1",
                         std::regex_constants::format_first_only);
  EXPECT_THAT(error_of(no_unit),
              ContainsRegex("calib\\.yaml:[0-9]+:[0-9]+: dh\\.link1\\.alpha: .*expected an angle"));
  std::string bad_mode = good;
  bad_mode.replace(bad_mode.find("mode: nominal"), 13, "mode: guess");
  EXPECT_THAT(error_of(bad_mode), ContainsRegex("mode: 'guess' is not one of"));
  // A calibration for another robot or arm is refused.
  Calibration other = Calibration::Nominal(robot_, "left");
  other.robot = "davinci";
  EXPECT_THROW(CalibratedArm(robot_, other), std::invalid_argument);
  other = Calibration::Nominal(robot_, "middle");
  EXPECT_THROW(CalibratedArm(robot_, other), std::invalid_argument);
}

}  // namespace
}  // namespace sclera
