#pragma once

#include <array>

#include <Eigen/Core>

#include "geometry/kinematics/ik_result.h"
#include "geometry/kinematics/joint_limits.h"
#include "geometry/math/rigid_transform.h"

namespace sclera {

/// Derivatives of the tip position p_B_tip (rows 0–2) and the unit tool axis z_B_tool
/// (rows 3–5) with respect to the joints (θ1, θ2, d3, θ4). Units: m/rad, m/m, 1/rad.
using ArmJacobian = Eigen::Matrix<double, 6, 4>;

/// Up to two closed-form solutions of the nominal inverse kinematics for a tip position,
/// ignoring joint limits: the two signs of θ2 (one when θ2 = 0).
struct SpmIkCandidates {
  int count = 0;
  std::array<JointVector, 2> q;
  /// True when the target lies on joint 1's axis (θ2 = 0) or at the RCM (d3 = 0): θ1 (and at
  /// the RCM also θ2) is then free and taken from the reference configuration.
  bool singular = false;
};

/// The nominal (ideal) kinematics of one IRISS-class arm in closed form: a spherical mechanism
/// whose joint axes and tool axis meet at the RCM, the origin of the base frame B.
///
/// Base frame B at the RCM, z_B along the tool at θ1 = θ2 = 0. Joint 1 turns about −z_B by θ1;
/// joint 2's axis at θ1 = 0 is a2 = (0, sin α, cos α) (α the link angle, 60° on the IRISS arm);
/// the tool axis is α from a2. Then
///   R_BT = Rz(−θ1) · Rot(a2, θ2) · Rz(θ4),   p_B_tip = d3 · R_BT · ẑ.
/// This departs from the paper's printed g_st(θ) (Sec. "Manipulator Kinematics"), which is not
/// a rotation; it agrees with the paper's self-consistent parts: for α = 60° the axis' z
/// component is (3 cos θ2 + 1)/4, and at θ1 = 0 the axis is
/// ((√3/2) sin θ2, √3 (1 − cos θ2)/4, (3 cos θ2 + 1)/4). The printed inverse uses asin for θ2;
/// the correct relation is cos θ2 = (4 p_z/d3 − 1)/3 (here in a form that stays accurate near
/// θ2 = 0). d3 < 0 is the tool withdrawn behind the RCM.
class SpmArm {
 public:
  /// @param link_angle α [rad], in (0, π/2].
  SpmArm(double link_angle, const JointLimits& limits);
  /// The arm of a robot file.
  [[nodiscard]] static SpmArm FromRobot(const RobotDescription& robot);

  [[nodiscard]] double link_angle() const { return alpha_; }
  [[nodiscard]] const JointLimits& limits() const { return limits_; }
  /// Joint 2's axis at θ1 = 0, in B.
  [[nodiscard]] const Eigen::Vector3d& joint2_axis_at_zero() const { return a2_; }

  /// X_BT: the tool-tip frame T in B (z_T along the tool, from shaft toward tip). Units: m.
  [[nodiscard]] RigidTransform ToolPose(const JointVector& q) const;
  /// The unit tool axis z_B_tool (shaft toward tip); it depends on θ1 and θ2 only.
  [[nodiscard]] Eigen::Vector3d ToolAxis(const JointVector& q) const;
  /// p_B_tip = d3 · z_B_tool [m].
  [[nodiscard]] Eigen::Vector3d TipPosition(const JointVector& q) const;
  /// Analytic Jacobian of tip position and tool axis with respect to q.
  [[nodiscard]] ArmJacobian Jacobian(const JointVector& q) const;

  /// All closed-form solutions for the tip position p_B_tip, ignoring limits. θ4 is copied from
  /// q_reference (the tip does not depend on it); at singular targets the free angles come from
  /// q_reference as well.
  [[nodiscard]] SpmIkCandidates InverseKinematicsCandidates(const Eigen::Vector3d& p_B_tip,
                                                            const JointVector& q_reference) const;

  /// The in-limits solution for p_B_tip nearest q_reference (in θ1, θ2); when none is inside
  /// the limits, kUnreachable with the in-limits configuration whose tip is nearest the target.
  /// Never throws.
  [[nodiscard]] IkResult InverseKinematics(const Eigen::Vector3d& p_B_tip,
                                           const JointVector& q_reference,
                                           const IkOptions& options = {}) const;

 private:
  double alpha_;
  double sin_alpha_;
  double cos_alpha_;
  Eigen::Vector3d a2_;
  JointLimits limits_;
};

}  // namespace sclera
