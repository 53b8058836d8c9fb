#pragma once

#include <algorithm>
#include <random>

#include "geometry/kinematics/joint_limits.h"
#include "geometry/kinematics/spm_arm.h"
#include "geometry/math/rigid_transform.h"

namespace sclera::test {

/// Joint values drawn uniformly inside the robot file's limits.
inline JointVector RandomJoints(const RobotDescription& robot, std::mt19937_64& rng) {
  JointVector q;
  for (int j = 0; j < kNumArmJoints; ++j) {
    q[j] = std::uniform_real_distribution<double>(robot.joints[j].min, robot.joints[j].max)(rng);
  }
  return q;
}

/// Central-difference Jacobian of tip position (rows 0–2) and tool axis z (rows 3–5) of
/// `pose(q)` with respect to the joints (steps 1e-6 rad, 1e-7 m).
template <typename PoseFunction>
ArmJacobian FiniteDifferenceJacobian(const PoseFunction& pose, const JointVector& q) {
  ArmJacobian J;
  for (int j = 0; j < kNumArmJoints; ++j) {
    const double h = j == kD3 ? 1e-7 : 1e-6;
    JointVector qp = q, qm = q;
    qp[j] += h;
    qm[j] -= h;
    const RigidTransform Xp = pose(qp), Xm = pose(qm);
    J.block<3, 1>(0, j) = (Xp.translation() - Xm.translation()) / (2 * h);
    J.block<3, 1>(3, j) = (Xp.rotation().col(2) - Xm.rotation().col(2)) / (2 * h);
  }
  return J;
}

/// The smallest distance from `target` to `tip(q)` over a grid of (θ1, θ2, d3) inside `limits`
/// with n + 1 values per joint (θ4 = 0): an independent upper bound on the nearest reachable tip.
template <typename TipFunction>
double GridNearestTipDistance(const TipFunction& tip, const JointLimits& limits,
                              const Eigen::Vector3d& target, int n1, int n2, int n3) {
  const JointLimits& L = limits;
  double best = 1e300;
  for (int a = 0; a <= n1; ++a) {
    for (int b = 0; b <= n2; ++b) {
      for (int c = 0; c <= n3; ++c) {
        const JointVector q(L.lower[0] + a * (L.upper[0] - L.lower[0]) / n1,
                            L.lower[1] + b * (L.upper[1] - L.lower[1]) / n2,
                            L.lower[2] + c * (L.upper[2] - L.lower[2]) / n3, 0.0);
        best = std::min(best, (tip(q) - target).norm());
      }
    }
  }
  return best;
}

}  // namespace sclera::test
