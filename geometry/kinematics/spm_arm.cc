#include "geometry/kinematics/spm_arm.h"

#include <cmath>
#include <numbers>

#include "geometry/common/demand.h"
#include "geometry/kinematics/bounded_tip_solver.h"

namespace sclera {
namespace {

double WrapNear(double angle, double reference) {
  constexpr double kTwoPi = 2.0 * std::numbers::pi;
  return angle + kTwoPi * std::round((reference - angle) / kTwoPi);
}

}  // namespace

SpmArm::SpmArm(double link_angle, const JointLimits& limits)
    : alpha_(link_angle),
      sin_alpha_(std::sin(link_angle)),
      cos_alpha_(std::cos(link_angle)),
      a2_(0.0, std::sin(link_angle), std::cos(link_angle)),
      limits_(limits) {
  SCLERA_DEMAND(link_angle > 0.0 && link_angle <= std::numbers::pi / 2.0 + 1e-12);
}

SpmArm SpmArm::FromRobot(const RobotDescription& robot) {
  return SpmArm(robot.link_angle, JointLimits::FromRobot(robot));
}

Eigen::Vector3d SpmArm::ToolAxis(const JointVector& q) const {
  // v = Rot(a2, θ2)·ẑ by Rodrigues' formula, then u = Rz(−θ1)·v.
  const double c2 = std::cos(q[kTheta2]), s2 = std::sin(q[kTheta2]);
  const double vx = sin_alpha_ * s2;
  const double vy = sin_alpha_ * cos_alpha_ * (1.0 - c2);
  const double vz = c2 + cos_alpha_ * cos_alpha_ * (1.0 - c2);
  const double c1 = std::cos(q[kTheta1]), s1 = std::sin(q[kTheta1]);
  return {c1 * vx + s1 * vy, -s1 * vx + c1 * vy, vz};
}

Eigen::Vector3d SpmArm::TipPosition(const JointVector& q) const { return q[kD3] * ToolAxis(q); }

RigidTransform SpmArm::ToolPose(const JointVector& q) const {
  // Rot(a2, θ2) = Rx(−α)·Rz(θ2)·Rx(α), since a2 = Rx(−α)·ẑ.
  const Eigen::Matrix3d R_BT =
      RotZ(-q[kTheta1]) * RotX(-alpha_) * RotZ(q[kTheta2]) * RotX(alpha_) * RotZ(q[kTheta4]);
  return {R_BT, q[kD3] * R_BT.col(2)};
}

ArmJacobian SpmArm::Jacobian(const JointVector& q) const {
  const Eigen::Vector3d u = ToolAxis(q);
  const double c1 = std::cos(q[kTheta1]), s1 = std::sin(q[kTheta1]);
  // Joint 1 turns about −z_B; joint 2 about Rz(−θ1)·a2, both through the RCM.
  const Eigen::Vector3d w1(0.0, 0.0, -1.0);
  const Eigen::Vector3d w2(s1 * a2_.y(), c1 * a2_.y(), a2_.z());
  const Eigen::Vector3d du1 = w1.cross(u);
  const Eigen::Vector3d du2 = w2.cross(u);
  ArmJacobian J = ArmJacobian::Zero();
  J.block<3, 1>(0, kTheta1) = q[kD3] * du1;
  J.block<3, 1>(0, kTheta2) = q[kD3] * du2;
  J.block<3, 1>(0, kD3) = u;
  J.block<3, 1>(3, kTheta1) = du1;
  J.block<3, 1>(3, kTheta2) = du2;
  return J;
}

SpmIkCandidates SpmArm::InverseKinematicsCandidates(const Eigen::Vector3d& p,
                                                    const JointVector& q_reference) const {
  SpmIkCandidates out;
  const double norm = p.norm();
  JointVector q = q_reference;
  if (!(norm > 0.0)) {
    // At the RCM every direction reaches the tip with d3 = 0.
    q[kD3] = 0.0;
    out.count = 1;
    out.q[0] = q;
    out.singular = true;
    return out;
  }
  // The tool axis always has z ≥ cos 2α > −1 for α < π/2, so the sign of d3 follows p_z;
  // d3 < 0 (tool behind the RCM) when the tip lies on the −z side.
  const double d3 = p.z() >= 0.0 ? norm : -norm;
  const Eigen::Vector3d u = p / d3;
  const double rho2 = u.x() * u.x() + u.y() * u.y();
  // u_z = cos²α + sin²α·cos θ2, so 1 − u_z = 2 sin²α · sin²(θ2/2), and
  // 1 − u_z = |u_xy|² / (1 + u_z) keeps full precision near θ2 = 0 (an acos would not).
  const double one_minus_uz = u.z() > -1.0 ? rho2 / (1.0 + u.z()) : 2.0;
  const double half_sin = std::sqrt(one_minus_uz / (2.0 * sin_alpha_ * sin_alpha_));
  if (half_sin > 1.0 + 1e-12) {
    // Outside the mechanism's cone (|θ2| would exceed π): no solution at all.
    out.count = 0;
    return out;
  }
  const double theta2 = 2.0 * std::asin(std::min(half_sin, 1.0));
  q[kD3] = d3;
  if (rho2 == 0.0 || theta2 == 0.0) {
    q[kTheta2] = 0.0;
    out.count = 1;
    out.q[0] = q;
    out.singular = true;
    return out;
  }
  out.count = 2;
  for (int branch = 0; branch < 2; ++branch) {
    const double t2 = branch == 0 ? theta2 : -theta2;
    // u_xy = Rz(−θ1)·v_xy with v = Rot(a2, θ2)·ẑ, so θ1 = angle(v_xy) − angle(u_xy).
    const double vx = sin_alpha_ * std::sin(t2);
    const double vy = sin_alpha_ * cos_alpha_ * (1.0 - std::cos(t2));
    const double t1 = std::atan2(vy * u.x() - vx * u.y(), vx * u.x() + vy * u.y());
    JointVector candidate = q;
    candidate[kTheta1] = WrapNear(t1, q_reference[kTheta1]);
    candidate[kTheta2] = t2;
    out.q[branch] = candidate;
  }
  return out;
}

IkResult SpmArm::InverseKinematics(const Eigen::Vector3d& p_B_tip, const JointVector& q_reference,
                                   const IkOptions& options) const {
  IkResult best;
  best.error = std::numeric_limits<double>::infinity();
  if (!p_B_tip.allFinite()) {
    best.status = IkStatus::kUnreachable;
    best.q = limits_.Clamp(q_reference);
    best.p_tip = TipPosition(best.q);
    return best;
  }
  const SpmIkCandidates candidates = InverseKinematicsCandidates(p_B_tip, q_reference);
  double best_distance = std::numeric_limits<double>::infinity();
  for (int i = 0; i < candidates.count; ++i) {
    JointVector q = candidates.q[i];
    // Rounding can put a solution on a limit a few ulps outside it.
    if (!limits_.Contains(q, 1e-12)) continue;
    q = limits_.Clamp(q);
    const double distance = (q - q_reference).head<2>().squaredNorm();
    if (distance < best_distance) {
      best_distance = distance;
      best.q = q;
    }
  }
  if (std::isfinite(best_distance)) {
    best.p_tip = TipPosition(best.q);
    best.error = (best.p_tip - p_B_tip).norm();
    const bool on_limit =
        (best.q - limits_.lower).head<3>().minCoeff() <= options.limit_tolerance ||
        (limits_.upper - best.q).head<3>().minCoeff() <= options.limit_tolerance;
    best.status = on_limit ? IkStatus::kAtLimit : IkStatus::kConverged;
    return best;
  }
  // No in-limits solution: the nearest reachable tip, by bounded least squares from each
  // candidate (and the reference) pushed into the limits.
  const auto tip = [this](const JointVector& q, Eigen::Vector3d* p, Eigen::Matrix3d* J) {
    const ArmJacobian full = Jacobian(q);
    *p = TipPosition(q);
    *J = full.block<3, 3>(0, 0);
  };
  std::array<JointVector, 3> starts;
  int n = 0;
  for (int i = 0; i < candidates.count; ++i) starts[n++] = candidates.q[i];
  starts[n++] = q_reference;
  for (int i = 0; i < n; ++i) {
    IkResult r = internal::SolveTipPositionBounded(tip, p_B_tip, starts[i], limits_, options);
    if (r.error < best.error) best = r;
  }
  // With no in-limits closed-form solution the target is not reached, whatever the solver's
  // local verdict.
  if (Reached(best.status) || best.status == IkStatus::kNotConverged) {
    best.status = IkStatus::kUnreachable;
  }
  return best;
}

}  // namespace sclera
