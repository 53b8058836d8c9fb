#include "tasks/docking.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <Eigen/Geometry>

namespace sclera {

JointVector DockingJoints(const RobotDescription& robot) {
  const JointVector lo = robot.lower_limits(), hi = robot.upper_limits();
  JointVector q = JointVector::Zero();
  q(0) = 0.5 * (lo(0) + hi(0));
  q(1) = 0.5 * (std::max(lo(1), 0.0) + hi(1));
  if (!(hi(1) > 0.0)) q(1) = 0.5 * (lo(1) + std::min(hi(1), 0.0));  // only a negative half
  return q;
}

RigidTransform DockingPose(const RobotDescription& robot, const std::string& arm,
                           const Eigen::Vector3d& p_M_incision,
                           std::span<const Eigen::Vector3d> targets_M) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& t : targets_M) mean += (t - p_M_incision).normalized();
  const Eigen::Vector3d u =
      mean.norm() > 1e-12 ? Eigen::Vector3d(mean.normalized()) : Eigen::Vector3d::UnitZ();
  // The tool axis in B at the docking's joints (the nominal chain).
  const CalibratedArm nominal(robot, Calibration::Nominal(robot, arm));
  const Eigen::Vector3d axis_B = nominal.ToolPoseInB(DockingJoints(robot)).rotation().col(2);
  const Eigen::Matrix3d R_align = Eigen::Quaterniond::FromTwoVectors(axis_B, u).toRotationMatrix();
  // Roll about u: joint 1's axis turned so that its drive, on −z_B out of the eye (z_B runs
  // along the tool at θ2 = 0, into the eye), stands as high as it can: z_B as near +z_M.
  const Eigen::Vector3d a = R_align * Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d w = Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d a_perp = a - a.dot(u) * u, w_perp = w - w.dot(u) * u;
  double phi = 0.0;
  if (a_perp.norm() > 1e-9 && w_perp.norm() > 1e-9) {
    phi = std::atan2(u.dot(a_perp.cross(w_perp)), a_perp.dot(w_perp));
  }
  const Eigen::Matrix3d R_MB = Eigen::AngleAxisd(phi, u).toRotationMatrix() * R_align;
  return RigidTransform(R_MB, p_M_incision);
}

std::string ReachReport::Summary() const {
  std::ostringstream out;
  out.precision(3);
  if (all()) {
    out << "all " << targets << " targets within reach";
  } else {
    out << targets - reachable << " of " << targets << " targets out of reach; the worst "
        << worst_miss * 1e3 << " mm beyond the tip's reach at [" << worst_M.x() * 1e3 << ", "
        << worst_M.y() * 1e3 << ", " << worst_M.z() * 1e3 << "] mm";
  }
  return out.str();
}

ReachReport CheckReach(const CalibratedArm& arm, std::span<const Eigen::Vector3d> targets_M) {
  ReachReport report;
  report.targets = static_cast<int>(targets_M.size());
  std::optional<JointVector> seed;
  for (const Eigen::Vector3d& t : targets_M) {
    // Warm-started from the previous target's solution: the targets of a sweep run in order.
    IkResult ik = arm.InverseKinematicsInM(t, 0.0, arm.stage_home(), seed);
    if (!Reached(ik.status) && seed) ik = arm.InverseKinematicsInM(t, 0.0, arm.stage_home());
    if (Reached(ik.status)) {
      ++report.reachable;
      seed = ik.q;
    } else if (ik.error > report.worst_miss) {
      report.worst_miss = ik.error;
      report.worst_M = t;
    }
  }
  return report;
}

}  // namespace sclera
