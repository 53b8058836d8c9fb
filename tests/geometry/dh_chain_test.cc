#include "geometry/kinematics/dh_chain.h"

#include <numbers>
#include <random>

#include <gtest/gtest.h>

#include "tests/support/kinematics_fixtures.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

Eigen::Matrix4d Tz(double d) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T(2, 3) = d;
  return T;
}
Eigen::Matrix4d Tx(double a) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T(0, 3) = a;
  return T;
}
Eigen::Matrix4d Ty(double b) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T(1, 3) = b;
  return T;
}
Eigen::Matrix4d R(double angle, const Eigen::Vector3d& axis) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = Eigen::AngleAxisd(angle, axis).toRotationMatrix();
  return T;
}

// The paper's chain written literally, one elementary 4×4 factor at a time.
Eigen::Matrix4d ReferenceChain(const DhChain& chain, const JointVector& q) {
  const auto& e = chain.parameters().eta;
  const Eigen::Vector3d x = Eigen::Vector3d::UnitX(), y = Eigen::Vector3d::UnitY(),
                        z = Eigen::Vector3d::UnitZ();
  const Eigen::Matrix4d T1 = Tz(e[0]) * R(e[1] + q[0], z) * Tx(e[2]) * R(e[3], x);
  const Eigen::Matrix4d T2 = Tz(e[4]) * R(e[5] + q[1], z) * Tx(e[6]) * R(e[7], x);
  const Eigen::Matrix4d T3 = Tz(e[8] + q[2]) * R(e[9], z) * Tx(e[10]) * R(e[11], x);
  const Eigen::Matrix4d T4 =
      Tz(e[12]) * R(e[13] + q[3], z) * Ty(e[14]) * R(e[15], y) * Tx(e[16]) * R(e[17], x);
  return chain.X_B0().GetAsMatrix4() * T1 * T2 * T3 * T4 * chain.X_4T().GetAsMatrix4();
}

class DhChainTest : public ::testing::Test {
 protected:
  DhChainTest() : robot_(LoadRobotDescription(test::Iriss2RobotFile())) {}

  JointVector RandomQ() {
    JointVector q;
    for (int j = 0; j < kNumArmJoints; ++j) {
      q[j] =
          std::uniform_real_distribution<double>(robot_.joints[j].min, robot_.joints[j].max)(rng_);
    }
    return q;
  }
  // Nominal parameters plus assembly errors up to 1° and 1 mm, and a tool offset.
  DhChain PerturbedChain() {
    DhParameters p = DhParameters::Nominal(robot_.link_angle);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int i = 0; i < DhParameters::kSize; ++i) {
      p.eta[i] += DhParameters::IsAngle(i) ? u(rng_) * kDeg : u(rng_) * 1e-3;
    }
    const RigidTransform X_4T(RotationFromZyx({0.01, -0.02, 0.03}), {1e-4, -2e-4, 3e-3});
    return DhChain(p, DhChain::Nominal(robot_.link_angle).X_B0(), X_4T);
  }

  RobotDescription robot_;
  std::mt19937_64 rng_{7};
};

TEST_F(DhChainTest, NominalChainEqualsTheClosedForm) {
  const SpmArm closed = SpmArm::FromRobot(robot_);
  const DhChain chain = DhChain::Nominal(robot_.link_angle);
  double worst = 0.0;
  for (int i = 0; i < 10000; ++i) {
    const JointVector q = RandomQ();
    worst = std::max(worst, (chain.ToolPose(q).GetAsMatrix4() - closed.ToolPose(q).GetAsMatrix4())
                                .cwiseAbs()
                                .maxCoeff());
  }
  EXPECT_LT(worst, 1e-12);
}

TEST_F(DhChainTest, MatchesTheLiteralProductOfElementaryTransforms) {
  for (int i = 0; i < 200; ++i) {
    const DhChain chain = PerturbedChain();
    const JointVector q = RandomQ();
    ASSERT_LT((chain.ToolPose(q).GetAsMatrix4() - ReferenceChain(chain, q)).cwiseAbs().maxCoeff(),
              1e-14);
  }
}

TEST_F(DhChainTest, JointJacobianMatchesFiniteDifferences) {
  for (int i = 0; i < 300; ++i) {
    const DhChain chain = PerturbedChain();
    const JointVector q = RandomQ();
    DhFrames frames;
    chain.ComputeFrames(q, &frames);
    const ArmJacobian J = chain.JointJacobian(frames);
    Eigen::Vector3d p;
    Eigen::Matrix3d J3;
    chain.TipAndJacobian(q, &p, &J3);
    ASSERT_LT((J3 - J.block<3, 3>(0, 0)).cwiseAbs().maxCoeff(), 1e-15);
    ASSERT_LT((p - frames.X_BT.translation()).norm(), 1e-18);
    const ArmJacobian fd = test::FiniteDifferenceJacobian(
        [&chain](const JointVector& x) { return chain.ToolPose(x); }, q);
    ASSERT_LT((J.topRows<3>() - fd.topRows<3>()).cwiseAbs().maxCoeff(), 1e-9);
    ASSERT_LT((J.bottomRows<3>() - fd.bottomRows<3>()).cwiseAbs().maxCoeff(), 1e-8);
  }
}

TEST_F(DhChainTest, ParameterJacobianMatchesFiniteDifferences) {
  for (int i = 0; i < 200; ++i) {
    const DhChain chain = PerturbedChain();
    const JointVector q = RandomQ();
    DhFrames frames;
    chain.ComputeFrames(q, &frames);
    const DhParameterJacobian J = chain.ParameterJacobian(frames);
    for (int k = 0; k < DhParameters::kSize; ++k) {
      const double h = DhParameters::IsAngle(k) ? 1e-6 : 1e-7;
      DhParameters pp = chain.parameters(), pm = chain.parameters();
      pp.eta[k] += h;
      pm.eta[k] -= h;
      const RigidTransform Xp = DhChain(pp, chain.X_B0(), chain.X_4T()).ToolPose(q);
      const RigidTransform Xm = DhChain(pm, chain.X_B0(), chain.X_4T()).ToolPose(q);
      const Eigen::Vector3d dp = (Xp.translation() - Xm.translation()) / (2 * h);
      const Eigen::Vector3d du = (Xp.rotation().col(2) - Xm.rotation().col(2)) / (2 * h);
      ASSERT_LT((J.block<3, 1>(0, k) - dp).norm(), 1e-9) << DhParameters::Name(k);
      ASSERT_LT((J.block<3, 1>(3, k) - du).norm(), 1e-8) << DhParameters::Name(k);
    }
  }
}

TEST(DhParameters, NamesAndKinds) {
  EXPECT_EQ(DhParameters::Name(0), "d1");
  EXPECT_EQ(DhParameters::Name(15), "beta4");
  EXPECT_TRUE(DhParameters::IsAngle(3));
  EXPECT_FALSE(DhParameters::IsAngle(14));  // b4
  const DhParameters nominal = DhParameters::Nominal(60 * kDeg);
  EXPECT_DOUBLE_EQ(nominal.eta[3], 120 * kDeg);
  EXPECT_DOUBLE_EQ(nominal.eta[7], 60 * kDeg);
}

}  // namespace
}  // namespace sclera
