#include "tasks/docking.h"

#include <numbers>
#include <random>
#include <regex>

#include <gtest/gtest.h>

#include "geometry/robot/robot_description.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3;

RobotDescription Robot() { return LoadRobotDescription(test::Iriss2RobotFile()); }

TEST(Docking, TheMiddleOfTheJointsPointsAtTheTargets) {
  const RobotDescription robot = Robot();
  const Eigen::Vector3d incision(-4 * kMm, 1 * kMm, 0.5 * kMm);
  const std::vector<Eigen::Vector3d> targets = {{0.5 * kMm, 0.0, 3 * kMm},
                                                {-0.5 * kMm, 0.4 * kMm, 3.2 * kMm}};
  const RigidTransform X_MB = DockingPose(robot, "right", incision, targets);
  EXPECT_NEAR((X_MB.translation() - incision).norm(), 0.0, 1e-15);
  const CalibratedArm arm(robot, Calibration::Nominal(robot, "right", X_MB));
  // Aimed away from θ2 = 0 (the tool on joint 1's axis): the middle of θ1's range, of θ2's
  // positive half.
  const JointVector q = DockingJoints(robot);
  EXPECT_NEAR(q(0), 0.5 * (robot.lower_limits()(0) + robot.upper_limits()(0)), 1e-15);
  EXPECT_NEAR(q(1), 0.5 * robot.upper_limits()(1), 1e-15);
  EXPECT_GT(q(1), 0.0);
  const Eigen::Vector3d u =
      ((targets[0] - incision).normalized() + (targets[1] - incision).normalized()).normalized();
  const RigidTransform X_MT = arm.ToolPoseInM(q, arm.stage_home());
  EXPECT_NEAR(X_MT.rotation().col(2).dot(u), 1.0, 1e-12);
  // The tool line passes the incision (the RCM).
  EXPECT_LT(arm.RcmError(q, arm.stage_home(), incision), 1e-12);
  // Joint 1's drive above: z_B as near +z_M as the roll about u allows (no roll does better).
  const double z = X_MB.rotation().col(2).z();
  for (double roll = -3.1; roll <= 3.1; roll += 0.1) {
    const Eigen::Matrix3d R = Eigen::AngleAxisd(roll, u).toRotationMatrix() * X_MB.rotation();
    EXPECT_LE(R.col(2).z(), z + 1e-12);
  }
}

TEST(Docking, ReachIsTheJointLimitedWorkspace) {
  const RobotDescription robot = Robot();
  const Eigen::Vector3d incision(-4 * kMm, 0.0, 0.5 * kMm);
  const std::vector<Eigen::Vector3d> aim = {{0.0, 0.0, 3 * kMm}};
  const CalibratedArm arm(
      robot, Calibration::Nominal(robot, "right", DockingPose(robot, "right", incision, aim)));
  // Tips of random in-limits joints: reachable by construction. The same tips carried 1 mm
  // further along the tool axis at full insertion: 1 mm beyond reach.
  std::mt19937 rng(5);
  const JointVector lo = robot.lower_limits(), hi = robot.upper_limits();
  std::vector<Eigen::Vector3d> inside, beyond;
  for (int k = 0; k < 60; ++k) {
    JointVector q;
    for (int j = 0; j < 4; ++j) q(j) = std::uniform_real_distribution<double>(lo(j), hi(j))(rng);
    // Away from the limits, where the IK reaches them with margin.
    q.head<3>() = lo.head<3>() + 0.05 * (hi - lo).head<3>() + 0.9 * (q - lo).head<3>();
    q(3) = 0.0;
    inside.push_back(arm.ToolPoseInM(q, arm.stage_home()).translation());
    q(2) = hi(2);
    const RigidTransform X = arm.ToolPoseInM(q, arm.stage_home());
    beyond.push_back(X.translation() + 1 * kMm * X.rotation().col(2));
  }
  const ReachReport a = CheckReach(arm, inside);
  EXPECT_TRUE(a.all()) << a.Summary();
  EXPECT_EQ(a.Summary(), "all 60 targets within reach");
  const ReachReport b = CheckReach(arm, beyond);
  EXPECT_EQ(b.reachable, 0) << b.Summary();
  // The nearest tip to a point 1 mm past full insertion on the tool's own line is that line's
  // end: 1 mm away.
  EXPECT_NEAR(b.worst_miss, 1 * kMm, 1e-6);
  EXPECT_TRUE(std::regex_search(
      b.Summary(),
      std::regex(R"(^60 of 60 targets out of reach; the worst 1 mm beyond the tip's reach at \[)")))
      << b.Summary();
}

// A region as wide as the mechanism's whole cone (tips of random joints, 2° inside θ1's and θ2's
// limits, of an arm docked at a known pose, so every one is reachable from there): the centred
// docking reaches part of it; the searched one finds an orientation that reaches nearly all.
TEST(Docking, ARegionWiderThanTheCentredConeIsReachedBySearchingTheOrientation) {
  const RobotDescription robot = Robot();
  const Eigen::Vector3d incision(-5 * kMm, 0.0, 2 * kMm);
  // Joint 1's axis tilted 40° from +z_M (its drive above the eye), turned 25° about it.
  const Eigen::Matrix3d R_true =
      (Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitY()) *
       Eigen::AngleAxisd(25.0 * std::numbers::pi / 180.0, Eigen::Vector3d::UnitZ()))
          .toRotationMatrix();
  const CalibratedArm truth(robot,
                            Calibration::Nominal(robot, "left", RigidTransform(R_true, incision)));
  std::mt19937 rng(11);
  const JointVector lo = robot.lower_limits(), hi = robot.upper_limits();
  const double room = 2.0 * std::numbers::pi / 180.0;
  std::vector<Eigen::Vector3d> region;
  for (int k = 0; k < 400; ++k) {
    JointVector q = JointVector::Zero();
    for (int j = 0; j < 2; ++j) {
      q(j) = std::uniform_real_distribution<double>(lo(j) + room, hi(j) - room)(rng);
    }
    q(2) = std::uniform_real_distribution<double>(5 * kMm, 10 * kMm)(rng);
    region.push_back(truth.ToolPoseInM(q, truth.stage_home()).translation());
  }
  ASSERT_TRUE(CheckReach(truth, region).all());
  const RigidTransform X_MB = DockingPose(robot, "left", incision, region);
  EXPECT_NEAR((X_MB.translation() - incision).norm(), 0.0, 1e-15);
  EXPECT_GE(X_MB.rotation().col(2).z(), 0.0);  // joint 1's drive not below the incision
  const ReachReport searched =
      CheckReach(CalibratedArm(robot, Calibration::Nominal(robot, "left", X_MB)), region);
  EXPECT_GE(searched.fraction(), 0.95) << searched.Summary();
  // The centred docking alone (what two nearby targets get) reaches less of it.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& t : region) mean += (t - incision).normalized();
  const std::vector<Eigen::Vector3d> aim = {incision + 8 * kMm * mean.normalized()};
  const ReachReport centred = CheckReach(
      CalibratedArm(robot,
                    Calibration::Nominal(robot, "left", DockingPose(robot, "left", incision, aim))),
      region);
  EXPECT_LT(centred.reachable, searched.reachable) << centred.Summary();
}

}  // namespace
}  // namespace sclera
