#include "geometry/anatomy/collision.h"

#include <cmath>

#include <gtest/gtest.h>

#include "geometry/robot/robot_description.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3, kUm = 1e-6;

const LateralGrid kGrid{121, 101, -1.5 * kMm, -1.25 * kMm, 25 * kUm, 25 * kUm};

GeometricScan FlatScan(EyeKind kind, const std::vector<std::pair<std::string, double>>& surfaces) {
  GeometricScan scan;
  scan.grid = kGrid;
  scan.in_view.assign(kGrid.size(), true);
  scan.bottom.assign(kGrid.size(), static_cast<float>(2.4 * kMm));
  for (const auto& [label, z] : surfaces) {
    scan.surfaces.push_back({label, std::vector<float>(kGrid.size(), static_cast<float>(z))});
  }
  (void)kind;
  return scan;
}

// A plain shaft: a cylinder of `radius` from 10 mm behind the tip to the tip.
ToolDescription Shaft(double radius, double length = 10 * kMm) {
  ToolDescription t;
  t.name = "shaft";
  t.shaft_radius = radius;
  t.shaft_length = length;
  ToolPrimitive p;
  p.name = "shaft";
  p.shape = PrimitiveShape::kCylinder;
  p.from_T = Eigen::Vector3d(0, 0, -length);
  p.to_T = Eigen::Vector3d::Zero();
  p.radius = p.radius_to = radius;
  t.parts.push_back(p);
  return t;
}

// The tool pose with its tip at p_M and its axis (shaft → tip) along z_M_tool.
RigidTransform Pose(const Eigen::Vector3d& p_M, const Eigen::Vector3d& z_M_tool) {
  const Eigen::Matrix3d R =
      Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), z_M_tool.normalized())
          .toRotationMatrix();
  return RigidTransform(R, p_M);
}

TEST(ToolCollision, ClearanceToAFlatRetinaIsExact) {
  AnatomyOptions options;
  options.resolution = 20 * kUm;
  options.margins[static_cast<int>(Tissue::kRetina)] = 0.2 * kMm;
  options.occupied = {Tissue::kRetina};  // FCL's tree: the retina only, as the checker's obstacles
  const AnatomyModel model(FlatScan(EyeKind::kPosterior, {{"ilm", 1.0 * kMm}, {"rpe", 1.25 * kMm}}),
                           EyeKind::kPosterior, options);
  const ToolCollisionChecker checker(model, Shaft(0.1 * kMm), std::nullopt, {Tissue::kRetina});
  // Tip 0.5 mm above the ILM, pointing down: the capsule's end reaches 0.1 mm beyond the tip.
  const RigidTransform X = Pose({0.1 * kMm, 0, 0.5 * kMm}, {0, 0, 1});
  std::array<LabelClearance, kNumTissues> c;
  checker.Clearance(X, &c);
  const LabelClearance& retina = c[static_cast<int>(Tissue::kRetina)];
  EXPECT_NEAR(retina.clearance, 0.4 * kMm, 0.5 * kUm);
  EXPECT_NEAR((retina.tool_point_M - Eigen::Vector3d(0.1 * kMm, 0, 0.5 * kMm)).norm(), 0.0,
              1 * kUm);
  EXPECT_NEAR(retina.gradient_M.z(), -1.0, 1e-6);
  EXPECT_NEAR(retina.tissue_point_M.z(), 1.0 * kMm, 1 * kUm);
  EXPECT_TRUE(checker.IsValid(X));
  EXPECT_NEAR(checker.MarginDistance(X), 0.2 * kMm, 0.5 * kUm);
  // 0.25 mm lower it breaks the 0.2 mm margin but touches nothing.
  const RigidTransform lower = Pose({0.1 * kMm, 0, 0.75 * kMm}, {0, 0, 1});
  Tissue violated = Tissue::kUnknown;
  EXPECT_FALSE(checker.IsValid(lower, &violated));
  EXPECT_EQ(violated, Tissue::kRetina);
  EXPECT_FALSE(checker.InCollision(lower));
  // Into the retina: FCL sees the contact and names the label.
  Tissue hit = Tissue::kUnknown;
  EXPECT_TRUE(checker.InCollision(Pose({0.1 * kMm, 0, 1.1 * kMm}, {0, 0, 1}), &hit));
  EXPECT_EQ(hit, Tissue::kRetina);
}

TEST(ToolCollision, ReposedModelMovesBothTheDistancesAndTheTree) {
  AnatomyOptions options;
  options.resolution = 20 * kUm;
  options.occupied = {Tissue::kRetina};
  AnatomyModel model(FlatScan(EyeKind::kPosterior, {{"ilm", 1.0 * kMm}, {"rpe", 1.25 * kMm}}),
                     EyeKind::kPosterior, options);
  const ToolCollisionChecker checker(model, Shaft(0.1 * kMm), std::nullopt, {Tissue::kRetina});
  const RigidTransform touching = Pose({0, 0, 1.0 * kMm}, {0, 0, 1});
  EXPECT_TRUE(checker.InCollision(touching));
  EXPECT_LT(checker.MarginDistance(touching), 0.0);
  // The eye sinks 0.5 mm (and turns a little about z, which a flat retina does not notice).
  model.Repose(RigidTransform(RotZ(0.2), Eigen::Vector3d(0, 0, 0.5 * kMm)));
  EXPECT_FALSE(checker.InCollision(touching));
  EXPECT_NEAR(checker.MarginDistance(touching), 0.4 * kMm, 0.5 * kUm);
  EXPECT_TRUE(checker.InCollision(Pose({0, 0, 1.5 * kMm}, {0, 0, 1})));
}

TEST(ToolCollision, TheShaftMayCrossTheWallOnlyThroughThePort) {
  AnatomyOptions options;
  options.resolution = 20 * kUm;
  options.occupied = {Tissue::kRetina};
  const AnatomyModel model(FlatScan(EyeKind::kPosterior, {{"ilm", 1.0 * kMm}, {"rpe", 1.25 * kMm}}),
                           EyeKind::kPosterior, options);
  // A shaft coming up through the wall from below, tip 0.5 mm into the vitreous side.
  const RigidTransform through = Pose({0, 0, 0.5 * kMm}, {0, 0, -1});
  const IncisionPort port{Eigen::Vector3d(0, 0, 1.125 * kMm), 0.3 * kMm};
  const ToolCollisionChecker with_port(model, Shaft(0.1 * kMm), port, {Tissue::kRetina});
  const ToolCollisionChecker without(model, Shaft(0.1 * kMm), std::nullopt, {Tissue::kRetina});
  EXPECT_TRUE(with_port.IsValid(through));
  EXPECT_FALSE(with_port.InCollision(through));
  EXPECT_FALSE(without.IsValid(through));
  EXPECT_TRUE(without.InCollision(through));
  // The same shaft 0.5 mm to the side grazes the wall away from the port: not allowed.
  const RigidTransform beside = Pose({0.5 * kMm, 0, 0.5 * kMm}, {0, 0, -1});
  EXPECT_FALSE(with_port.IsValid(beside));
  EXPECT_TRUE(with_port.InCollision(beside));
}

TEST(ToolCollision, AMotionThroughAThinCapsuleIsCaught) {
  // Anterior: a flat posterior capsule (12 µm) between the lens and the vitreous. The lens
  // itself is allowed (as during extraction); only the capsule is an obstacle.
  AnatomyOptions options;
  options.resolution = 20 * kUm;
  options.build_octree = false;
  const AnatomyModel model(FlatScan(EyeKind::kAnterior, {{"cornea_anterior", 0.1 * kMm},
                                                         {"cornea_posterior", 0.6 * kMm},
                                                         {"lens_anterior", 1.0 * kMm},
                                                         {"lens_posterior", 2.0 * kMm}}),
                           EyeKind::kAnterior, options);
  ToolDescription probe = Shaft(10 * kUm, 50 * kUm);
  const ToolCollisionChecker checker(model, probe, std::nullopt, {Tissue::kCapsule});
  const RobotDescription robot = LoadRobotDescription(test::Iriss2RobotFile());
  // The RCM 5 mm above M's origin, the tool along +z_M at θ1 = θ2 = 0.
  const CalibratedArm arm(
      robot, Calibration::Nominal(robot, "left", RigidTransform(Eigen::Vector3d(0, 0, -5 * kMm))));
  const Eigen::Vector3d home = arm.stage_home();
  const JointVector q0(0, 0, 6.7 * kMm, 0), q1(0, 0, 7.5 * kMm, 0);  // tip z: 1.7 → 2.5 mm
  ASSERT_NEAR(arm.ToolPoseInM(q0, home).translation().z(), 1.7 * kMm, 1e-9);
  EXPECT_TRUE(checker.IsValid(arm.ToolPoseInM(q0, home)));
  EXPECT_TRUE(checker.IsValid(arm.ToolPoseInM(q1, home)));
  const MotionCheck m = checker.CheckMotion(arm, q0, q1, home);
  EXPECT_FALSE(m.valid);
  EXPECT_EQ(m.label, Tissue::kCapsule);
  // It stops within a few µm of the capsule: at tip z ≈ 2.0 mm − 12 µm − 10 µm.
  EXPECT_NEAR(1.7 * kMm + m.s * 0.8 * kMm, 2.0 * kMm - 22 * kUm, 5 * kUm);
  // A motion that stays in the lens passes.
  const MotionCheck inside = checker.CheckMotion(arm, q0, JointVector(0, 0, 6.2 * kMm, 0), home);
  EXPECT_TRUE(inside.valid);
  EXPECT_GT(inside.evaluations, 1);
}

}  // namespace
}  // namespace sclera
