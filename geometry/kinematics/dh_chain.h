#pragma once

#include <array>
#include <string>

#include <Eigen/Core>

#include "geometry/kinematics/spm_arm.h"
#include "geometry/math/rigid_transform.h"

namespace sclera {

/// The forward-kinematics parameters η of one arm as the paper writes them for calibration
/// (Sec. "Accuracy Evaluation and Robot Calibration"): standard DH links
///   T_j = Trans_z(d_j) · Rot_z(θ_j) · Trans_x(a_j) · Rot_x(α_j),   j = 1, 2, 3,
/// and the six-parameter link for joint 4
///   T_4 = Trans_z(d_4) · Rot_z(θ_4) · Trans_y(b_4) · Rot_y(β_4) · Trans_x(a_4) · Rot_x(α_4).
/// The joint value adds to θ_j for the revolute joints 1, 2, 4 and to d_3 for the prismatic
/// joint 3; the stored θ_j, d_3 are offsets. Vector layout (18 entries, SI units):
///   [d1 θ1 a1 α1 | d2 θ2 a2 α2 | d3 θ3 a3 α3 | d4 θ4 b4 β4 a4 α4].
struct DhParameters {
  static constexpr int kSize = 18;
  using Vector = Eigen::Matrix<double, kSize, 1>;
  /// Start of each link's block in the vector.
  static constexpr std::array<int, 4> kLinkStart = {0, 4, 8, 12};

  Vector eta = Vector::Zero();

  /// The parameters at which the chain equals the closed-form SpmArm of link angle α:
  /// α1 = π − α, α2 = α, all else zero (with the base transform X_B0 = Rx(π)).
  [[nodiscard]] static DhParameters Nominal(double link_angle);

  /// Name of entry i ("d1", "theta1", "a1", "alpha1", …, "b4", "beta4", …).
  [[nodiscard]] static const std::string& Name(int i);
  /// True when entry i is an angle (rad), false when a length (m).
  [[nodiscard]] static bool IsAngle(int i);
};

/// Workspace of a DH forward-kinematics evaluation (Pinocchio's Data): the joint frames in B.
/// Preallocated; an evaluation writes it without allocating.
struct DhFrames {
  std::array<RigidTransform, 5> X_Bj;                ///< frames 0 … 4 in B (frame j after link j)
  Eigen::Vector3d y_B_4a = Eigen::Vector3d::Zero();  ///< link 4's Trans_y/Rot_y axis
  Eigen::Vector3d p_B_4b = Eigen::Vector3d::Zero();  ///< link 4's Rot_y centre
  Eigen::Vector3d x_B_4c = Eigen::Vector3d::Zero();  ///< link 4's Trans_x axis
  RigidTransform X_BT;                               ///< tool tip
};

/// Derivatives of the tip position (rows 0–2) and tool axis (rows 3–5) in B with respect to
/// the 18 DH parameters.
using DhParameterJacobian = Eigen::Matrix<double, 6, DhParameters::kSize>;

/// The arm as a DH chain: X_BT(q) = X_B0 · T1 · T2 · T3 · T4 · X_4T. This is the
/// parameterization calibration adjusts; at DhParameters::Nominal it equals SpmArm.
class DhChain {
 public:
  /// @param X_B0 the DH base frame 0 in B; @param X_4T the tool tip in frame 4 (tool offset).
  DhChain(const DhParameters& parameters, const RigidTransform& X_B0,
          const RigidTransform& X_4T = RigidTransform::Identity());
  /// The chain equal to the nominal spherical mechanism of link angle α.
  [[nodiscard]] static DhChain Nominal(double link_angle);

  [[nodiscard]] const DhParameters& parameters() const { return parameters_; }
  [[nodiscard]] const RigidTransform& X_B0() const { return X_B0_; }
  [[nodiscard]] const RigidTransform& X_4T() const { return X_4T_; }

  /// Fills `frames` for q (allocation-free).
  void ComputeFrames(const JointVector& q, DhFrames* frames) const;
  /// X_BT(q).
  [[nodiscard]] RigidTransform ToolPose(const JointVector& q) const;
  /// Tip position p_B_tip(q) [m].
  [[nodiscard]] Eigen::Vector3d TipPosition(const JointVector& q) const;

  /// Jacobian of tip position and tool axis with respect to q, from computed frames.
  [[nodiscard]] ArmJacobian JointJacobian(const DhFrames& frames) const;
  /// Jacobian of tip position and tool axis with respect to η, from computed frames.
  [[nodiscard]] DhParameterJacobian ParameterJacobian(const DhFrames& frames) const;

  /// Tip position and its 3×3 Jacobian with respect to (θ1, θ2, d3), in one pass — the
  /// numeric IK's inner evaluation.
  void TipAndJacobian(const JointVector& q, Eigen::Vector3d* p_B_tip, Eigen::Matrix3d* J) const;

 private:
  DhParameters parameters_;
  RigidTransform X_B0_;
  RigidTransform X_4T_;
  // cos/sin of the constant angles: α1 α2 α3, θ3 offset, β4, α4.
  double ca1_, sa1_, ca2_, sa2_, ca3_, sa3_, ct3_, st3_, cb4_, sb4_, ca4_, sa4_;
};

}  // namespace sclera
