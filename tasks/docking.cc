#include "tasks/docking.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <sstream>

#include <Eigen/Geometry>

#include "geometry/kinematics/spm_arm.h"

namespace sclera {
namespace {
constexpr double kInfinity = std::numeric_limits<double>::infinity();
}  // namespace

JointVector DockingJoints(const RobotDescription& robot) {
  const JointVector lo = robot.lower_limits(), hi = robot.upper_limits();
  JointVector q = JointVector::Zero();
  q(0) = 0.5 * (lo(0) + hi(0));
  q(1) = 0.5 * (std::max(lo(1), 0.0) + hi(1));
  if (!(hi(1) > 0.0)) q(1) = 0.5 * (lo(1) + std::min(hi(1), 0.0));  // only a negative half
  return q;
}

namespace {

// The centred docking (DockingPose's first choice): the tool at DockingJoints along the targets'
// mean direction u, rolled about u so that joint 1's drive stands as high as it can.
Eigen::Matrix3d CentredDocking(const RobotDescription& robot, const std::string& arm,
                               const Eigen::Vector3d& u) {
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
  return Eigen::AngleAxisd(phi, u).toRotationMatrix() * R_align;
}

// How well a base orientation reaches the targets with the nominal arm (closed form): how many,
// then the least margin to θ1's and θ2's limits among those reached [rad].
struct DockingScore {
  int reached = 0;
  double margin = -kInfinity;
  [[nodiscard]] bool operator>(const DockingScore& o) const {
    return reached != o.reached ? reached > o.reached : margin > o.margin;
  }
};

DockingScore Score(const SpmArm& spm, const Eigen::Matrix3d& R_MB, const Eigen::Vector3d& p_M,
                   std::span<const Eigen::Vector3d> targets_M) {
  const JointLimits& l = spm.limits();
  DockingScore score;
  double least = kInfinity;
  JointVector reference = JointVector::Zero();
  for (const Eigen::Vector3d& t : targets_M) {
    const SpmIkCandidates c =
        spm.InverseKinematicsCandidates(R_MB.transpose() * (t - p_M), reference);
    double best = -kInfinity;
    for (int i = 0; i < c.count; ++i) {
      const JointVector& q = c.q[i];
      if (!l.Contains(q, 1e-12)) continue;
      best =
          std::max(best, std::min({q[kTheta1] - l.lower[kTheta1], l.upper[kTheta1] - q[kTheta1],
                                   q[kTheta2] - l.lower[kTheta2], l.upper[kTheta2] - q[kTheta2]}));
    }
    if (best > -kInfinity) {
      ++score.reached;
      least = std::min(least, best);
    }
  }
  score.margin = score.reached > 0 ? least : -kInfinity;
  return score;
}

// z_B tilted by `tilt` from u toward azimuth `azimuth` (about u, from e1), then the base turned
// by `spin` about it.
Eigen::Matrix3d BaseOrientation(const Eigen::Vector3d& u, const Eigen::Vector3d& e1,
                                const Eigen::Vector3d& e2, double tilt, double azimuth,
                                double spin) {
  const Eigen::Vector3d z =
      std::cos(tilt) * u + std::sin(tilt) * (std::cos(azimuth) * e1 + std::sin(azimuth) * e2);
  const Eigen::Matrix3d R_z =
      Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), z).toRotationMatrix();
  return Eigen::AngleAxisd(spin, z).toRotationMatrix() * R_z;
}

}  // namespace

RigidTransform DockingPose(const RobotDescription& robot, const std::string& arm,
                           const Eigen::Vector3d& p_M_incision,
                           std::span<const Eigen::Vector3d> targets_M) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& t : targets_M) mean += (t - p_M_incision).normalized();
  const Eigen::Vector3d u =
      mean.norm() > 1e-12 ? Eigen::Vector3d(mean.normalized()) : Eigen::Vector3d::UnitZ();
  const Eigen::Matrix3d centred = CentredDocking(robot, arm, u);
  const SpmArm spm = SpmArm::FromRobot(robot);
  // The targets the search scores: every one, or an even subsample of a large region.
  std::vector<Eigen::Vector3d> sample;
  const std::size_t stride = std::max<std::size_t>(1, targets_M.size() / 150);
  for (std::size_t i = 0; i < targets_M.size(); i += stride) sample.push_back(targets_M[i]);
  DockingScore best_score = Score(spm, centred, p_M_incision, sample);
  if (best_score.reached == static_cast<int>(sample.size())) {
    return RigidTransform(centred, p_M_incision);
  }
  // A region wider than the centred docking reaches: the orientation that reaches the most of
  // it, then with the most room to the limits. Joint 1's axis z_B within 45° of u and kept
  // pointing down into the eye (its drive on the microscope's side, not below the incision),
  // any turn about it; a grid of 7.5° (10° of turn), then a pattern search
  // about the best at 5°, 2.5°, 1.25° and 0.6°.
  Eigen::Vector3d e1 = u.unitOrthogonal(), e2 = u.cross(e1);
  Eigen::Matrix3d best = centred;
  double best_tilt = 0.0, best_azimuth = 0.0, best_spin = 0.0;
  const double deg = std::numbers::pi / 180.0;
  const auto consider = [&](double tilt, double azimuth, double spin) {
    const Eigen::Matrix3d R = BaseOrientation(u, e1, e2, tilt, azimuth, spin);
    if (R.col(2).z() < 0.0) return;
    const DockingScore s = Score(spm, R, p_M_incision, sample);
    if (s > best_score) {
      best_score = s;
      best = R;
      best_tilt = tilt;
      best_azimuth = azimuth;
      best_spin = spin;
    }
  };
  for (int k = 0; k <= 6; ++k) {
    const double tilt = 7.5 * k * deg;
    const int around = std::max(1, static_cast<int>(std::lround(48.0 * std::sin(tilt))));
    for (int a = 0; a < around; ++a) {
      for (int s = 0; s < 36; ++s)
        consider(tilt, 2.0 * std::numbers::pi * a / around, 10.0 * s * deg);
    }
  }
  // A pattern search about the best: each step size until none of the 26 neighbours improves.
  for (double step = 5.0 * deg; step > 0.5 * deg; step *= 0.5) {
    for (int round = 0; round < 20; ++round) {
      const double t0 = best_tilt, a0 = best_azimuth, s0 = best_spin;
      for (int i = -1; i <= 1; ++i) {
        for (int j = -1; j <= 1; ++j) {
          for (int k = -1; k <= 1; ++k) {
            const double tilt = std::max(0.0, t0 + i * step);
            const double azimuth = a0 + j * step / std::max(std::sin(std::max(tilt, step)), 0.1);
            consider(tilt, azimuth, s0 + k * step);
          }
        }
      }
      if (best_tilt == t0 && best_azimuth == a0 && best_spin == s0) break;
    }
  }
  return RigidTransform(best, p_M_incision);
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
