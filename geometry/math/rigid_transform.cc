#include "geometry/math/rigid_transform.h"

#include <algorithm>
#include <cmath>

namespace sclera {

Eigen::Matrix3d RotX(double angle) {
  const double c = std::cos(angle), s = std::sin(angle);
  Eigen::Matrix3d R;
  R << 1, 0, 0, 0, c, -s, 0, s, c;
  return R;
}

Eigen::Matrix3d RotY(double angle) {
  const double c = std::cos(angle), s = std::sin(angle);
  Eigen::Matrix3d R;
  R << c, 0, s, 0, 1, 0, -s, 0, c;
  return R;
}

Eigen::Matrix3d RotZ(double angle) {
  const double c = std::cos(angle), s = std::sin(angle);
  Eigen::Matrix3d R;
  R << c, -s, 0, s, c, 0, 0, 0, 1;
  return R;
}

Eigen::Matrix3d RotationFromZyx(const Eigen::Vector3d& zyx) {
  return RotZ(zyx[0]) * RotY(zyx[1]) * RotX(zyx[2]);
}

Eigen::Vector3d ZyxFromRotation(const Eigen::Matrix3d& R) {
  // R = Rz(a)Ry(b)Rx(c): R(2,0) = -sin b, R(2,1) = cos b sin c, R(2,2) = cos b cos c,
  // R(1,0) = sin a cos b, R(0,0) = cos a cos b.
  const double sb = std::clamp(-R(2, 0), -1.0, 1.0);
  const double cb = std::hypot(R(0, 0), R(1, 0));
  const double b = std::atan2(sb, cb);
  if (cb > 1e-12) {
    return {std::atan2(R(1, 0), R(0, 0)), b, std::atan2(R(2, 1), R(2, 2))};
  }
  // Gimbal lock: only rz ∓ rx is determined; put it all in rz.
  // With sb = ±1: R(0,1) = sin(c)sin(b)cos(a) - cos(c)sin(a), R(1,1) = sin(c)sin(b)sin(a) +
  // cos(c)cos(a); with c = 0 these are -sin(a) and cos(a).
  return {std::atan2(-R(0, 1), R(1, 1)), b, 0.0};
}

Eigen::Matrix4d RigidTransform::GetAsMatrix4() const {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = R_;
  T.topRightCorner<3, 1>() = p_;
  return T;
}

bool RigidTransform::IsValid(double tolerance) const {
  if (!R_.allFinite() || !p_.allFinite()) return false;
  const double orthonormality =
      (R_.transpose() * R_ - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  return orthonormality <= tolerance && std::abs(R_.determinant() - 1.0) <= tolerance;
}

bool RigidTransform::IsNearlyEqualTo(const RigidTransform& other, double tolerance) const {
  return (R_ - other.R_).cwiseAbs().maxCoeff() <= tolerance &&
         (p_ - other.p_).cwiseAbs().maxCoeff() <= tolerance;
}

}  // namespace sclera
