#include "geometry/math/rigid_transform.h"

#include <numbers>
#include <random>

#include <gtest/gtest.h>

namespace sclera {
namespace {

constexpr double kPi = std::numbers::pi;

TEST(RigidTransform, ElementaryRotationsMatchAngleAxis) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> angle(-kPi, kPi);
  for (int i = 0; i < 100; ++i) {
    const double a = angle(rng);
    EXPECT_TRUE(RotX(a).isApprox(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX()).matrix(), 1e-15));
    EXPECT_TRUE(RotY(a).isApprox(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).matrix(), 1e-15));
    EXPECT_TRUE(RotZ(a).isApprox(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).matrix(), 1e-15));
  }
}

TEST(RigidTransform, ZyxRoundTrip) {
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> yaw(-kPi, kPi), pitch(-kPi / 2 + 1e-6, kPi / 2 - 1e-6);
  for (int i = 0; i < 10000; ++i) {
    const Eigen::Vector3d zyx(yaw(rng), pitch(rng), yaw(rng));
    const Eigen::Matrix3d R = RotationFromZyx(zyx);
    // Independent construction of the same rotation.
    const Eigen::Matrix3d R_ref = (Eigen::AngleAxisd(zyx[0], Eigen::Vector3d::UnitZ()) *
                                   Eigen::AngleAxisd(zyx[1], Eigen::Vector3d::UnitY()) *
                                   Eigen::AngleAxisd(zyx[2], Eigen::Vector3d::UnitX()))
                                      .toRotationMatrix();
    ASSERT_LT((R - R_ref).cwiseAbs().maxCoeff(), 4e-15);  // a few ulps of three products
    const Eigen::Vector3d back = ZyxFromRotation(R);
    ASSERT_LT((back - zyx).cwiseAbs().maxCoeff(), 1e-9) << zyx.transpose();
  }
}

TEST(RigidTransform, ZyxAtGimbalLockStillReproducesTheRotation) {
  for (const double pitch : {kPi / 2, -kPi / 2}) {
    const Eigen::Matrix3d R = RotationFromZyx({0.3, pitch, -0.2});
    const Eigen::Vector3d zyx = ZyxFromRotation(R);
    EXPECT_LT((RotationFromZyx(zyx) - R).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(RigidTransform, CompositionAndInverseCancel) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < 100; ++i) {
    const RigidTransform X_AB(RotationFromZyx({3 * u(rng), 1.5 * u(rng), 3 * u(rng)}),
                              {u(rng), u(rng), u(rng)});
    const RigidTransform X_BC(RotationFromZyx({3 * u(rng), 1.5 * u(rng), 3 * u(rng)}),
                              {u(rng), u(rng), u(rng)});
    const Eigen::Vector3d p_C(u(rng), u(rng), u(rng));
    const RigidTransform X_AC = X_AB * X_BC;
    EXPECT_TRUE(X_AC.IsValid(1e-12));
    EXPECT_LT(((X_AC * p_C) - (X_AB * (X_BC * p_C))).norm(), 1e-15);
    EXPECT_TRUE((X_AB * X_AB.inverse()).IsNearlyEqualTo(RigidTransform::Identity(), 1e-15));
    // The 4×4 matrices multiply the same way.
    EXPECT_LT(
        (X_AC.GetAsMatrix4() - X_AB.GetAsMatrix4() * X_BC.GetAsMatrix4()).cwiseAbs().maxCoeff(),
        1e-15);
  }
  EXPECT_FALSE(
      RigidTransform(2.0 * Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero()).IsValid());
}

}  // namespace
}  // namespace sclera
