#pragma once

#include <span>
#include <string>

#include <Eigen/Core>

#include "geometry/kinematics/calibrated_arm.h"
#include "geometry/math/rigid_transform.h"

namespace sclera {

/// The joints the docking aims the tool with (d3 0): the middle of θ1's range and of θ2's
/// positive half, θ4 0. Not θ2's middle when that is 0: there the tool lies on joint 1's axis, a
/// singularity, where the smallest error in direction needs any θ1 (whose range is 70°).
[[nodiscard]] JointVector DockingJoints(const RobotDescription& robot);

/// Where to dock an arm for a task: its base frame B (the RCM, at stage home) on the incision.
/// Centred first: turned so that the tool axis at DockingJoints (d3 and θ4 do not turn it)
/// points at the targets' mean direction from the incision, and rolled about that direction so
/// that joint 1's drive (on its axis, −z_B from the RCM, out of the eye) stands as high as it
/// can (toward −z_M, the microscope's side). When that does not reach every target (a region,
/// such as a lens, wider than the mechanism's cone about one direction), the orientation that
/// reaches the most of them with the nominal arm, then with the most room to θ1's and θ2's
/// limits: joint 1's axis within 45° of the mean direction and pointing down into the eye, any
/// turn about it (searched on a grid of 7.5°, refined to 0.6°). X_MB.
[[nodiscard]] RigidTransform DockingPose(const RobotDescription& robot, const std::string& arm,
                                         const Eigen::Vector3d& p_M_incision,
                                         std::span<const Eigen::Vector3d> targets_M);

/// Which targets the docked arm's tip reaches within its joint limits (README "Docking and
/// reach").
struct ReachReport {
  int targets = 0;
  int reachable = 0;
  double worst_miss = 0.0;  ///< the largest distance from a target to the nearest tip [m]
  Eigen::Vector3d worst_M = Eigen::Vector3d::Zero();  ///< that target
  [[nodiscard]] bool all() const { return reachable == targets; }
  [[nodiscard]] double fraction() const {
    return targets > 0 ? static_cast<double>(reachable) / targets : 1.0;
  }
  /// "all 240 targets within reach" or "12 of 240 targets out of reach; the worst 0.84 mm
  /// beyond the tip's reach at [x, y, z] mm".
  [[nodiscard]] std::string Summary() const;
};

/// The tip-position IK for every target at the stage's home reading; a target is reached when
/// the IK converges (or reaches it at a limit).
[[nodiscard]] ReachReport CheckReach(const CalibratedArm& arm,
                                     std::span<const Eigen::Vector3d> targets_M);

}  // namespace sclera
