#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace sclera {

/// Rotation matrix Rx(angle) about the x axis. Units: rad.
[[nodiscard]] Eigen::Matrix3d RotX(double angle);
/// Rotation matrix Ry(angle) about the y axis. Units: rad.
[[nodiscard]] Eigen::Matrix3d RotY(double angle);
/// Rotation matrix Rz(angle) about the z axis. Units: rad.
[[nodiscard]] Eigen::Matrix3d RotZ(double angle);

/// Rotation from ZYX Euler angles r = (rz, ry, rx): R = Rz(rz)·Ry(ry)·Rx(rx), the
/// convention of the paper's r_mb (CT parameters, Sec. "Accuracy Evaluation"). Units: rad.
[[nodiscard]] Eigen::Matrix3d RotationFromZyx(const Eigen::Vector3d& zyx);

/// ZYX Euler angles (rz, ry, rx) of a rotation matrix, with ry in [-π/2, π/2] and rz, rx in
/// (-π, π]. At the gimbal lock (|ry| = π/2) rx is set to 0 and rz carries the whole rotation
/// about z. Inverse of RotationFromZyx wherever |ry| < π/2. Units: rad.
[[nodiscard]] Eigen::Vector3d ZyxFromRotation(const Eigen::Matrix3d& R);

/// A rigid transform X_AB: the pose of frame B in frame A. It maps coordinates in B to
/// coordinates in A (p_A_Q = X_AB * p_B_Q); products cancel subscripts (X_AC = X_AB * X_BC).
/// A copyable value type; translation in metres.
class RigidTransform {
 public:
  /// The identity.
  RigidTransform() : R_(Eigen::Matrix3d::Identity()), p_(Eigen::Vector3d::Zero()) {}
  /// From a rotation matrix (not checked for orthonormality; see IsValid) and a translation.
  RigidTransform(const Eigen::Matrix3d& R, const Eigen::Vector3d& p) : R_(R), p_(p) {}
  /// A pure translation.
  explicit RigidTransform(const Eigen::Vector3d& p) : R_(Eigen::Matrix3d::Identity()), p_(p) {}

  [[nodiscard]] static RigidTransform Identity() { return {}; }

  [[nodiscard]] const Eigen::Matrix3d& rotation() const { return R_; }
  [[nodiscard]] const Eigen::Vector3d& translation() const { return p_; }
  void set_rotation(const Eigen::Matrix3d& R) { R_ = R; }
  void set_translation(const Eigen::Vector3d& p) { p_ = p; }

  /// X_BA from X_AB.
  [[nodiscard]] RigidTransform inverse() const {
    const Eigen::Matrix3d R_t = R_.transpose();
    return {R_t, -(R_t * p_)};
  }

  /// The 4×4 homogeneous matrix.
  [[nodiscard]] Eigen::Matrix4d GetAsMatrix4() const;

  /// True when the rotation is orthonormal with determinant +1 to within `tolerance`.
  [[nodiscard]] bool IsValid(double tolerance = 1e-9) const;

  /// True when rotation and translation agree with `other` entrywise to within `tolerance`.
  [[nodiscard]] bool IsNearlyEqualTo(const RigidTransform& other, double tolerance) const;

  /// X_AC = X_AB * X_BC.
  [[nodiscard]] RigidTransform operator*(const RigidTransform& X_BC) const {
    return {R_ * X_BC.R_, R_ * X_BC.p_ + p_};
  }
  /// p_A_Q = X_AB * p_B_Q.
  [[nodiscard]] Eigen::Vector3d operator*(const Eigen::Vector3d& p_B_Q) const {
    return R_ * p_B_Q + p_;
  }

 private:
  Eigen::Matrix3d R_;
  Eigen::Vector3d p_;
};

}  // namespace sclera
