#include "engine/planning/planning_problem.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

#include <fmt/format.h>
#include <Eigen/QR>

#include "geometry/kinematics/joint_limits.h"

namespace sclera {

PlanningProblem::PlanningProblem(const CalibratedArm& arm, const ToolCollisionChecker& checker,
                                 const Eigen::Vector3d& p_M_incision, double rcm_bound,
                                 Configuration start, GoalSpec goal, bool stage_dofs,
                                 const StageMotionLimits& stage_limits)
    : arm_(&arm),
      checker_(&checker),
      p_M_incision_(p_M_incision),
      rcm_bound_(rcm_bound),
      start_(std::move(start)),
      goal_(std::move(goal)),
      stage_dofs_(stage_dofs),
      stage_limits_(stage_limits) {
  const int n = stage_dofs_ ? kArmDofs + kStageDofs : kArmDofs;
  if (start_.size() == kArmDofs && stage_dofs_) {
    throw std::invalid_argument(
        "planning problem: with the stage planned, the start needs 7 values (4 joints, 3 stage)");
  }
  if (start_.size() != n && start_.size() != kArmDofs + kStageDofs) {
    throw std::invalid_argument(fmt::format(
        "planning problem: the start has {} values; 4 joints (+ 3 stage values) expected",
        start_.size()));
  }
  // A 7-value start without stage planning: the stage is held at its reading.
  start_stage_ = start_.size() == kArmDofs + kStageDofs ? Eigen::Vector3d(start_.tail<kStageDofs>())
                                                        : arm.stage_home();
  if (!stage_dofs_) start_.conservativeResize(kArmDofs);
  if (!(rcm_bound_ > 0.0) || !std::isfinite(rcm_bound_)) {
    throw std::invalid_argument(
        fmt::format("planning problem: RCM bound {} m must be > 0", rcm_bound_));
  }
  if (!(goal_.tolerance > 0.0)) {
    throw std::invalid_argument("planning problem: the goal tolerance must be > 0");
  }
  const RobotDescription& robot = arm.robot();
  limits_.lower.resize(n);
  limits_.upper.resize(n);
  limits_.velocity.resize(n);
  limits_.acceleration.resize(n);
  limits_.jerk.resize(n);
  limits_.lower.head<kArmDofs>() = arm.limits().lower;
  limits_.upper.head<kArmDofs>() = arm.limits().upper;
  limits_.velocity.head<kArmDofs>() = robot.max_speeds();
  limits_.acceleration.head<kArmDofs>() = robot.max_accelerations();
  limits_.jerk.head<kArmDofs>() = robot.max_jerks();
  if (stage_dofs_) {
    for (int k = 0; k < kStageDofs; ++k) {
      const double travel = arm.arm().stage.travel[k];
      limits_.lower[kArmDofs + k] = std::max(0.0, start_stage_[k] - stage_limits_.range);
      limits_.upper[kArmDofs + k] = std::min(travel, start_stage_[k] + stage_limits_.range);
      limits_.velocity[kArmDofs + k] = stage_limits_.velocity;
      limits_.acceleration[kArmDofs + k] = stage_limits_.acceleration;
      limits_.jerk[kArmDofs + k] = stage_limits_.jerk;
    }
  }
  for (int i = 0; i < n; ++i) {
    if (!(limits_.velocity[i] > 0.0) || !(limits_.acceleration[i] > 0.0) ||
        !(limits_.jerk[i] > 0.0)) {
      throw std::invalid_argument(
          fmt::format("planning problem: {} needs positive speed, acceleration and jerk limits",
                      DofFileName(i)));
    }
  }
}

PlanningProblem PlanningProblem::WithStart(Configuration start) const {
  PlanningProblem p = *this;
  if (start.size() != dofs()) {
    throw std::invalid_argument(
        fmt::format("re-planning: the start has {} values; {} expected", start.size(), dofs()));
  }
  p.start_ = std::move(start);
  if (stage_dofs_) p.start_stage_ = p.start_.tail<kStageDofs>();
  return p;
}

PlanningProblem PlanningProblem::WithRcmBound(double rcm_bound) const {
  if (!(rcm_bound > 0.0) || !std::isfinite(rcm_bound)) {
    throw std::invalid_argument(
        fmt::format("planning problem: RCM bound {} m must be > 0", rcm_bound));
  }
  PlanningProblem p = *this;
  p.rcm_bound_ = rcm_bound;
  return p;
}

PlanningProblem PlanningProblem::Moved(const RigidTransform& X_MnewM) const {
  PlanningProblem p = *this;
  p.p_M_incision_ = X_MnewM * p_M_incision_;
  p.goal_.p_M_tip = X_MnewM * goal_.p_M_tip;
  return p;
}

JointVector PlanningProblem::Joints(const Configuration& x) const {
  return JointVector(x.head<kArmDofs>());
}

Eigen::Vector3d PlanningProblem::Stage(const Configuration& x) const {
  return stage_dofs_ ? Eigen::Vector3d(x.segment<kStageDofs>(kArmDofs)) : start_stage_;
}

RigidTransform PlanningProblem::ToolPose(const Configuration& x) const {
  return arm_->ToolPoseInM(Joints(x), Stage(x));
}

double PlanningProblem::RcmError(const Configuration& x) const {
  const RigidTransform X = ToolPose(x);
  return DistanceToLine(X.translation(), X.rotation().col(2), p_M_incision_);
}

Eigen::Matrix<double, 3, Eigen::Dynamic> PlanningProblem::TipJacobian(
    const Configuration& x) const {
  Eigen::Matrix<double, 3, Eigen::Dynamic> J(3, dofs());
  const ArmJacobian Ja = arm_->JointJacobianInM(Joints(x));
  J.leftCols<kArmDofs>() = Ja.topRows<3>();
  if (stage_dofs_) {
    // The stage translates the base: p_M = X_MB (R_BS (s − home) + p_B).
    J.rightCols<kStageDofs>() = arm_->X_MB().rotation() * arm_->arm().R_BS();
  }
  return J;
}

Eigen::Matrix<double, 3, Eigen::Dynamic> PlanningProblem::PointJacobian(
    const Configuration& x, const Eigen::Vector3d& p_T) const {
  if (p_T.head<2>().norm() < 1e-12) {
    // On the axis: p = p_tip + ℓ z_tool.
    Eigen::Matrix<double, 3, Eigen::Dynamic> J = TipJacobian(x);
    const ArmJacobian Ja = arm_->JointJacobianInM(Joints(x));
    J.leftCols<kArmDofs>() += p_T.z() * Ja.bottomRows<3>();
    return J;
  }
  Eigen::Matrix<double, 3, Eigen::Dynamic> J(3, dofs());
  constexpr double h = 1e-7;
  for (int i = 0; i < dofs(); ++i) {
    Configuration a = x, b = x;
    a[i] += h;
    b[i] -= h;
    J.col(i) = (ToolPose(a) * p_T - ToolPose(b) * p_T) / (2.0 * h);
  }
  return J;
}

Eigen::Vector3d PlanningProblem::RcmResidual(const Configuration& x,
                                             Eigen::Matrix<double, 3, Eigen::Dynamic>* J) const {
  const RigidTransform X = ToolPose(x);
  const Eigen::Vector3d p = X.translation(), u = X.rotation().col(2);
  const Eigen::Vector3d d = p_M_incision_ - p;
  const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - u * u.transpose();
  const Eigen::Vector3d r = P * d;
  if (J != nullptr) {
    // dr = −P dp − (u·d) du − u (d·du).
    const Eigen::Matrix<double, 3, Eigen::Dynamic> Jp = TipJacobian(x);
    Eigen::Matrix<double, 3, Eigen::Dynamic> Ju = Eigen::MatrixXd::Zero(3, dofs());
    Ju.leftCols<kArmDofs>() = arm_->JointJacobianInM(Joints(x)).bottomRows<3>();
    *J = -P * Jp - u.dot(d) * Ju - u * (d.transpose() * Ju);
  }
  return r;
}

double PlanningProblem::MarginDistance(const Configuration& x, Tissue* label,
                                       Eigen::VectorXd* gradient) const {
  const RigidTransform X = ToolPose(x);
  if (gradient == nullptr) return checker_->MarginDistance(X, label);
  LabelClearance least;
  const double value = checker_->MarginDistance(X, label, &least);
  gradient->setZero(dofs());
  if (std::isfinite(value) && least.part >= 0) {
    const Eigen::Vector3d p_T = X.inverse() * least.tool_point_M;
    const std::optional<IncisionPort>& port = checker_->port();
    const double reach =
        port ? port->radius + checker_->tool().parts[least.part].BoundingRadius() : 0.0;
    const Eigen::Vector3d q = least.tool_point_M - (port ? port->p_M : Eigen::Vector3d::Zero());
    const Eigen::Vector3d u = X.rotation().col(2);
    if (port && std::abs(q.norm() - reach) < 1e-9 + 1e-7 * reach && std::abs(q.dot(u)) > 1e-9) {
      // The least point is where the port's exemption ends: not a point of the tool but the
      // axis' crossing of the port's sphere, p = p_tip + s u with |p − c| = R. It slides along
      // the axis as the tool moves: dp = (I − u qᵀ / (q·u)) (dp_tip + s du).
      const Eigen::Matrix3d slide = Eigen::Matrix3d::Identity() - u * q.transpose() / q.dot(u);
      *gradient =
          (slide * PointJacobian(x, Eigen::Vector3d(0, 0, p_T.z()))).transpose() * least.gradient_M;
    } else {
      *gradient = PointJacobian(x, p_T).transpose() * least.gradient_M;
    }
  }
  return value;
}

PlanningProblem::Violation PlanningProblem::Check(const Configuration& x, Tissue* label,
                                                  int* joint) const {
  if (x.size() != dofs() || !x.allFinite()) return Violation::kNotFinite;
  for (int i = 0; i < dofs(); ++i) {
    if (x[i] < limits_.lower[i] || x[i] > limits_.upper[i]) {
      if (joint != nullptr) *joint = i;
      return Violation::kJointLimit;
    }
  }
  if (RcmError(x) > rcm_bound_) return Violation::kRcm;
  Tissue violated = Tissue::kUnknown;
  if (!checker_->IsValid(ToolPose(x), &violated)) {
    if (label != nullptr) *label = violated;
    return Violation::kClearance;
  }
  return Violation::kNone;
}

double ToolMotionBound(const Eigen::VectorXd& delta) {
  constexpr double kLever = 0.05;  // [m]
  double bound = 0.0;
  for (int i = 0; i < delta.size(); ++i) {
    const bool length = i == kD3 || i >= kArmDofs;
    bound += std::abs(delta[i]) * (length ? 1.0 : kLever);
  }
  return bound;
}

MotionCheck PlanningProblem::CheckMotion(const Configuration& a, const Configuration& b) const {
  MotionCheck result;
  // The RCM error along the segment, by bisection on its Lipschitz bound: an interval is proven
  // when the larger end value plus half the line's possible motion stays within the bound.
  const Eigen::VectorXd delta = b - a;
  struct Interval {
    double s0, s1, e0, e1;
  };
  Interval stack[64];
  int top = 0;
  stack[top++] = {0.0, 1.0, RcmError(a), RcmError(b)};
  result.evaluations += 2;
  const double full = ToolMotionBound(delta);
  while (top > 0) {
    const Interval iv = stack[--top];
    if (iv.e0 > rcm_bound_ || iv.e1 > rcm_bound_) {
      result.valid = false;
      result.s = iv.e0 > rcm_bound_ ? iv.s0 : iv.s1;
      return result;
    }
    if (std::max(iv.e0, iv.e1) + 0.5 * full * (iv.s1 - iv.s0) <= rcm_bound_) continue;
    const double sm = 0.5 * (iv.s0 + iv.s1);
    const double em = RcmError(a + sm * delta);
    ++result.evaluations;
    if (top + 2 > 64 || full * (iv.s1 - iv.s0) < 1e-9) {
      // Too fine to resolve further: within a nanometre of the bound counts as on it.
      if (em > rcm_bound_) {
        result.valid = false;
        result.s = sm;
        return result;
      }
      continue;
    }
    stack[top++] = {iv.s0, sm, iv.e0, em};
    stack[top++] = {sm, iv.s1, em, iv.e1};
  }
  if (!stage_dofs_ || (delta.tail<kStageDofs>().norm() == 0.0)) {
    MotionCheck out = checker_->CheckMotion(*arm_, Joints(a), Joints(b), Stage(a));
    out.evaluations += result.evaluations;
    return out;
  }
  // The stage moves too: pieces short enough that the stage is nearly constant on each; the
  // checker's advancement runs on the joints with the piece's start stage, and the piece's stage
  // motion is taken off the clearance at its end by checking with a tolerance of that motion.
  const double stage_motion = delta.tail<kStageDofs>().norm();
  const int pieces = std::max(1, static_cast<int>(std::ceil(stage_motion / 2e-6)));
  MotionCheck out;
  out.evaluations = result.evaluations;
  for (int k = 0; k < pieces; ++k) {
    const Configuration xa = a + (static_cast<double>(k) / pieces) * delta;
    const Configuration xb = a + (static_cast<double>(k + 1) / pieces) * delta;
    const double piece_stage = (xb - xa).tail<kStageDofs>().norm();
    const MotionCheck m =
        checker_->CheckMotion(*arm_, Joints(xa), Joints(xb), Stage(xa), 0.5e-6 + piece_stage);
    out.evaluations += m.evaluations;
    if (!m.valid) {
      out.valid = false;
      out.s = (k + m.s) / pieces;
      out.label = m.label;
      out.margin_distance = m.margin_distance;
      return out;
    }
  }
  // The pieces' ends, with the real stage readings.
  if (!IsValid(b)) {
    out.valid = false;
    out.s = 1.0;
  }
  return out;
}

std::vector<Configuration> PlanningProblem::GoalConfigurations() const {
  const JointVector q0 = Joints(start_);
  const double roll = goal_.theta4.value_or(q0[kTheta4]);
  const Eigen::Vector3d stage = Stage(start_);
  std::vector<Configuration> reached;
  const auto add = [&](const std::optional<JointVector>& seed) {
    const IkResult ik = arm_->InverseKinematicsInM(goal_.p_M_tip, roll, stage, seed);
    if (!Reached(ik.status)) return;
    Configuration x = start_;
    x.head<kArmDofs>() = ik.q;
    for (const Configuration& y : reached) {
      if ((y - x).norm() < 1e-6) return;
    }
    reached.push_back(x);
  };
  add(std::nullopt);  // from the nominal closed-form solutions
  add(q0);            // from the start
  // The other θ2 branch of each: its mirror as a seed.
  for (std::size_t k = 0, n = reached.size(); k < n; ++k) {
    JointVector mirror = Joints(reached[k]);
    mirror[kTheta2] = -mirror[kTheta2];
    add(mirror);
  }
  std::vector<Configuration> out;
  for (const Configuration& x : reached) {
    if (IsValid(x)) out.push_back(x);
  }
  std::sort(out.begin(), out.end(), [&](const Configuration& a, const Configuration& b) {
    return (a - start_).norm() < (b - start_).norm();
  });
  return out;
}

bool PlanningProblem::SatisfiesGoal(const Configuration& x) const {
  if ((ToolPose(x).translation() - goal_.p_M_tip).norm() > goal_.tolerance) return false;
  return !goal_.theta4 || std::abs(x[kTheta4] - *goal_.theta4) <= 1e-4;
}

std::string PlanningProblem::DofFileName(int i) {
  static const char* kNames[] = {"theta1_deg", "theta2_deg", "d3_mm",     "theta4_deg",
                                 "stage_x_mm", "stage_y_mm", "stage_z_mm"};
  return kNames[i];
}

double PlanningProblem::DofToFileUnits(int i, double value) {
  if (i < kArmDofs) return JointToFileUnits(i, value);
  return value * 1e3;
}

std::string_view ToString(PlanningProblem::Violation v) {
  switch (v) {
    case PlanningProblem::Violation::kNone:
      return "none";
    case PlanningProblem::Violation::kJointLimit:
      return "joint_limit";
    case PlanningProblem::Violation::kRcm:
      return "rcm";
    case PlanningProblem::Violation::kClearance:
      return "clearance";
    case PlanningProblem::Violation::kNotFinite:
      return "not_finite";
  }
  return "none";
}

Configuration Recentred(const PlanningProblem& problem, Configuration x) {
  if (!problem.stage_dofs() || x.size() != problem.dofs()) {
    throw std::invalid_argument("recentring: the problem must plan the stage and x hold it");
  }
  const DofLimits& limits = problem.limits();
  for (int iteration = 0; iteration < 3; ++iteration) {
    Eigen::Matrix<double, 3, Eigen::Dynamic> J;
    const Eigen::Vector3d r = problem.RcmResidual(x, &J);
    if (r.norm() < 1e-10) break;
    const Eigen::Matrix3d Js = J.rightCols<kStageDofs>();
    const Eigen::Vector3d s = x.segment<kStageDofs>(kArmDofs);
    // A reading already beyond a limit counts as on it: it may stay, not go further out.
    const Eigen::Vector3d lo = (limits.lower.segment<kStageDofs>(kArmDofs) - s).cwiseMin(0.0);
    const Eigen::Vector3d hi = (limits.upper.segment<kStageDofs>(kArmDofs) - s).cwiseMax(0.0);
    // min |r + J_s δ|² over the box lo ≤ δ ≤ hi, exactly: for each of the 27 choices of each axis
    // free, on its lower or on its upper limit, the least-squares (minimum-norm) step over the
    // free axes; the best of those inside the box (δ = 0 is, so there is one).
    Eigen::Vector3d best = Eigen::Vector3d::Zero();
    double best_cost = r.squaredNorm();
    for (int choice = 0; choice < 27; ++choice) {
      Eigen::Vector3d delta = Eigen::Vector3d::Zero();
      std::vector<int> free;
      for (int k = 0, c = choice; k < 3; ++k, c /= 3) {
        if (c % 3 == 0)
          free.push_back(k);
        else
          delta[k] = c % 3 == 1 ? lo[k] : hi[k];
      }
      const Eigen::Vector3d rest = r + Js * delta;
      if (!free.empty()) {
        Eigen::MatrixXd A(3, free.size());
        for (std::size_t f = 0; f < free.size(); ++f) A.col(f) = Js.col(free[f]);
        // J_s has rank 2 only up to rounding: a relative threshold keeps the tool axis out.
        Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod;
        cod.setThreshold(1e-9);
        cod.compute(A);
        const Eigen::VectorXd step = cod.solve(-rest);
        for (std::size_t f = 0; f < free.size(); ++f) delta[free[f]] = step[f];
      }
      if (((delta - lo).array() < -1e-15).any() || ((delta - hi).array() > 1e-15).any()) continue;
      delta = delta.cwiseMax(lo).cwiseMin(hi);
      const double cost = (r + Js * delta).squaredNorm();
      // Among equally good steps (the tool axis moves nothing) the shortest.
      const double tie = 1e-12 * r.squaredNorm();
      if (cost < best_cost - tie || (cost <= best_cost + tie && delta.norm() < best.norm())) {
        best = delta;
        best_cost = std::min(best_cost, cost);
      }
    }
    x.segment<kStageDofs>(kArmDofs) = s + best;
  }
  return x;
}

}  // namespace sclera
