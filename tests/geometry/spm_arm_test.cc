#include "geometry/kinematics/spm_arm.h"

#include <cmath>
#include <numbers>
#include <random>

#include <gtest/gtest.h>

#include "geometry/kinematics/calibrated_arm.h"
#include "tests/support/kinematics_fixtures.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
const double kSqrt3 = std::sqrt(3.0);

class SpmArmTest : public ::testing::Test {
 protected:
  SpmArmTest()
      : robot_(LoadRobotDescription(test::Iriss2RobotFile())), arm_(SpmArm::FromRobot(robot_)) {}

  JointVector RandomInLimits() { return test::RandomJoints(robot_, rng_); }

  RobotDescription robot_;
  SpmArm arm_;
  std::mt19937_64 rng_{42};
};

// The rotation built independently from Eigen's angle-axis: about −z_B by θ1, about
// a2 = (0, √3/2, 1/2) by θ2, about the tool axis by θ4.
Eigen::Matrix3d ReferenceRotation(const JointVector& q) {
  const Eigen::Vector3d a2(0.0, kSqrt3 / 2.0, 0.5);
  return (Eigen::AngleAxisd(q[kTheta1], -Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(q[kTheta2], a2) *
          Eigen::AngleAxisd(q[kTheta4], Eigen::Vector3d::UnitZ()))
      .toRotationMatrix();
}

TEST_F(SpmArmTest, ToolPoseIsARotationMatchingTheMechanism) {
  for (int i = 0; i < 2000; ++i) {
    const JointVector q = RandomInLimits();
    const RigidTransform X_BT = arm_.ToolPose(q);
    const Eigen::Matrix3d& R = X_BT.rotation();
    ASSERT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-15);
    ASSERT_NEAR(R.determinant(), 1.0, 1e-15);
    ASSERT_LT((R - ReferenceRotation(q)).cwiseAbs().maxCoeff(), 4e-15);
    ASSERT_LT((X_BT.translation() - q[kD3] * R.col(2)).norm(), 1e-17);
    ASSERT_LT((arm_.ToolAxis(q) - R.col(2)).norm(), 1e-15);
    ASSERT_LT((arm_.TipPosition(q) - X_BT.translation()).norm(), 1e-17);
  }
}

TEST_F(SpmArmTest, ToolAxisAlwaysPassesThroughTheRcm) {
  for (int i = 0; i < 2000; ++i) {
    const JointVector q = RandomInLimits();
    const RigidTransform X_BT = arm_.ToolPose(q);
    ASSERT_LT(DistanceToLine(X_BT.translation(), X_BT.rotation().col(2), Eigen::Vector3d::Zero()),
              5e-17);  // 25 mm × a few ulps
  }
}

TEST_F(SpmArmTest, AgreesWithThePapersSelfConsistentComponents) {
  for (int i = 0; i < 2000; ++i) {
    JointVector q = RandomInLimits();
    const double c2 = std::cos(q[kTheta2]), s2 = std::sin(q[kTheta2]);
    // η3 = (3 cos θ2 + 1)/4 for every θ1.
    ASSERT_NEAR(arm_.ToolAxis(q).z(), (3.0 * c2 + 1.0) / 4.0, 1e-15);
    // The θ1 = 0 slice: ((√3/2) sin θ2, √3 (1 − cos θ2)/4, (3 cos θ2 + 1)/4).
    q[kTheta1] = 0.0;
    const Eigen::Vector3d expected(kSqrt3 / 2.0 * s2, kSqrt3 * (1.0 - c2) / 4.0,
                                   (3.0 * c2 + 1.0) / 4.0);
    ASSERT_LT((arm_.ToolAxis(q) - expected).norm(), 1e-15);
  }
  // The tool lies on joint 1's axis at θ2 = 0, and joint 2's axis is 60° from z_B.
  EXPECT_LT((arm_.ToolAxis(JointVector(-0.5, 0.0, 0.01, 0.3)) - Eigen::Vector3d::UnitZ()).norm(),
            1e-16);
  EXPECT_NEAR(std::acos(arm_.joint2_axis_at_zero().z()), 60 * kDeg, 1e-15);
}

TEST_F(SpmArmTest, InverseKinematicsRoundTripOnTenThousandConfigurations) {
  double worst_tip = 0.0, worst_joint = 0.0;
  for (int i = 0; i < 10000; ++i) {
    const JointVector q = RandomInLimits();
    const Eigen::Vector3d p = arm_.TipPosition(q);
    const IkResult r = arm_.InverseKinematics(p, q);
    ASSERT_TRUE(Reached(r.status)) << q.transpose();
    worst_tip = std::max(worst_tip, (arm_.TipPosition(r.q) - p).norm());
    // Nearest to itself: the same branch comes back.
    worst_joint = std::max(worst_joint, (r.q - q).cwiseAbs().maxCoeff());
    ASSERT_TRUE(arm_.limits().Contains(r.q));
  }
  EXPECT_LT(worst_tip, 1e-9);    // < 1 nm
  EXPECT_LT(worst_joint, 1e-7);  // rad or m
}

TEST_F(SpmArmTest, BothBranchesReachTheTarget) {
  const SpmArm unlimited(robot_.link_angle, JointLimits{});
  for (int i = 0; i < 2000; ++i) {
    const JointVector q = RandomInLimits();
    const Eigen::Vector3d p = arm_.TipPosition(q);
    const SpmIkCandidates c = arm_.InverseKinematicsCandidates(p, q);
    ASSERT_EQ(c.count, 2);
    EXPECT_NEAR(c.q[0][kTheta2], -c.q[1][kTheta2], 1e-15);
    for (int b = 0; b < 2; ++b) ASSERT_LT((arm_.TipPosition(c.q[b]) - p).norm(), 1e-12);
    // Flipping θ2 turns θ1 by 180° − 2·atan2(cos α (1 − cos θ2), sin θ2) ≥ 159° for |θ2| ≤ 40°,
    // more than θ1's 70° range: on this arm at most one branch is inside the limits.
    EXPECT_FALSE(arm_.limits().Contains(c.q[0]) && arm_.limits().Contains(c.q[1]));
    // Without limits both are valid, and IK returns the branch nearest the reference.
    for (int b = 0; b < 2; ++b) {
      const IkResult r = unlimited.InverseKinematics(p, c.q[b]);
      ASSERT_TRUE(Reached(r.status));
      EXPECT_LT((r.q - c.q[b]).head<3>().norm(), 1e-9);
    }
  }
}

TEST_F(SpmArmTest, SingularityOnJointOneAxisKeepsTheReferenceTheta1) {
  const JointVector reference(-0.4, 0.1, 0.0, 0.7);
  for (const double d3 : {10e-3, -15e-3}) {
    const Eigen::Vector3d p(0.0, 0.0, d3);
    const SpmIkCandidates c = arm_.InverseKinematicsCandidates(p, reference);
    EXPECT_TRUE(c.singular);
    const IkResult r = arm_.InverseKinematics(p, reference);
    ASSERT_TRUE(Reached(r.status));
    EXPECT_DOUBLE_EQ(r.q[kTheta1], reference[kTheta1]);
    EXPECT_DOUBLE_EQ(r.q[kTheta2], 0.0);
    EXPECT_DOUBLE_EQ(r.q[kD3], d3);
    EXPECT_DOUBLE_EQ(r.q[kTheta4], reference[kTheta4]);
  }
  // Near the singularity the solution stays accurate (no acos precision loss).
  const JointVector q(-0.3, 1e-9, 20e-3, 0.0);
  const IkResult r = arm_.InverseKinematics(arm_.TipPosition(q), q);
  EXPECT_NEAR(r.q[kTheta2], 1e-9, 1e-15);
  EXPECT_NEAR(r.q[kTheta1], -0.3, 1e-6);
  // The RCM itself.
  const IkResult at_rcm = arm_.InverseKinematics(Eigen::Vector3d::Zero(), reference);
  ASSERT_TRUE(Reached(at_rcm.status));
  EXPECT_EQ(at_rcm.q[kD3], 0.0);
}

TEST_F(SpmArmTest, ToolWithdrawnBehindTheRcm) {
  const JointVector q(-20 * kDeg, 15 * kDeg, -30e-3, 0.0);
  const Eigen::Vector3d p = arm_.TipPosition(q);
  EXPECT_LT(p.z(), 0.0);
  const IkResult r = arm_.InverseKinematics(p, q);
  ASSERT_TRUE(Reached(r.status));
  EXPECT_LT((r.q - q).norm(), 1e-12);
}

TEST_F(SpmArmTest, OutOfLimitTargetsAreUnreachableWithTheNearestTip) {
  // θ1 = +20° lies outside [−70°, 0]: the target exists for the mechanism, not for the limits.
  const SpmArm unlimited(robot_.link_angle, JointLimits{});
  const std::vector<JointVector> outside = {JointVector(20 * kDeg, 20 * kDeg, 15e-3, 0.0),
                                            JointVector(-30 * kDeg, 55 * kDeg, 10e-3, 0.0),
                                            JointVector(-30 * kDeg, 10 * kDeg, 30e-3, 0.0)};
  for (const JointVector& q_out : outside) {
    const Eigen::Vector3d p = unlimited.TipPosition(q_out);
    IkResult r;
    ASSERT_NO_THROW(r = arm_.InverseKinematics(p, JointVector::Zero()));
    EXPECT_EQ(r.status, IkStatus::kUnreachable);
    EXPECT_TRUE(arm_.limits().Contains(r.q, 1e-15));
    EXPECT_LT((arm_.TipPosition(r.q) - r.p_tip).norm(), 1e-15);
    EXPECT_NEAR(r.error, (r.p_tip - p).norm(), 1e-15);
    // Independent truth: no in-limits configuration on a fine grid comes closer.
    const double grid_best =
        test::GridNearestTipDistance([this](const JointVector& q) { return arm_.TipPosition(q); },
                                     arm_.limits(), p, 70, 80, 130);
    EXPECT_LE(r.error, grid_best + 1e-9) << q_out.transpose();
  }
  // Non-finite targets are reported, not thrown.
  const IkResult nan = arm_.InverseKinematics(Eigen::Vector3d(NAN, 0, 0), JointVector::Zero());
  EXPECT_EQ(nan.status, IkStatus::kUnreachable);
}

TEST_F(SpmArmTest, JointOnItsLimitIsReported) {
  const JointVector q(0.0, 20 * kDeg, 10e-3, 0.0);  // θ1 at its upper limit 0
  const IkResult r = arm_.InverseKinematics(arm_.TipPosition(q), q);
  EXPECT_EQ(r.status, IkStatus::kAtLimit);
  EXPECT_LT(r.error, 1e-12);
}

TEST_F(SpmArmTest, JacobianMatchesFiniteDifferences) {
  for (int i = 0; i < 500; ++i) {
    const JointVector q = RandomInLimits();
    const ArmJacobian J = arm_.Jacobian(q);
    const ArmJacobian fd = test::FiniteDifferenceJacobian(
        [this](const JointVector& x) { return arm_.ToolPose(x); }, q);
    ASSERT_LT((J.topRows<3>() - fd.topRows<3>()).cwiseAbs().maxCoeff(), 1e-9);
    ASSERT_LT((J.bottomRows<3>() - fd.bottomRows<3>()).cwiseAbs().maxCoeff(), 1e-8);
  }
}

}  // namespace
}  // namespace sclera
