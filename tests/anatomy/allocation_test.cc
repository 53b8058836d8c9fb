// The queries a planner calls millions of times allocate nothing: counted by the allocation
// counter (tests/support/allocation_counter.h) linked into this test program only.
#include <string>

#include <gtest/gtest.h>

#include "geometry/anatomy/collision.h"
#include "geometry/robot/robot_description.h"
#include "tests/support/allocation_counter.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3, kUm = 1e-6;

TEST(NoAllocation, DistanceAndClearanceQueries) {
  const LateralGrid grid{81, 61, -1.0 * kMm, -0.75 * kMm, 25 * kUm, 25 * kUm};
  GeometricScan scan;
  scan.grid = grid;
  scan.in_view.assign(grid.size(), true);
  scan.bottom.assign(grid.size(), static_cast<float>(2.4 * kMm));
  scan.surfaces.push_back({"ilm", std::vector<float>(grid.size(), static_cast<float>(1.0 * kMm))});
  scan.surfaces.push_back({"rpe", std::vector<float>(grid.size(), static_cast<float>(1.25 * kMm))});
  AnatomyOptions options;
  options.resolution = 40 * kUm;
  const AnatomyModel model(scan, EyeKind::kPosterior, options);
  ToolDescription tool;
  ToolPrimitive shaft;
  shaft.name = "shaft";
  shaft.shape = PrimitiveShape::kCylinder;
  shaft.from_T = Eigen::Vector3d(0, 0, -5 * kMm);
  shaft.radius = shaft.radius_to = 0.1 * kMm;
  tool.parts = {shaft};
  const ToolCollisionChecker checker(model, tool, std::nullopt,
                                     {Tissue::kRetina, Tissue::kChoroid});
  const RobotDescription robot = LoadRobotDescription(test::Iriss2RobotFile());
  const CalibratedArm arm(
      robot, Calibration::Nominal(robot, "left", RigidTransform(Eigen::Vector3d(0, 0, -5 * kMm))));
  const JointVector q0(0, 0, 5.3 * kMm, 0), q1(0, 0, 5.6 * kMm, 0);
  const RigidTransform X = arm.ToolPoseInM(q0, arm.stage_home());
  std::array<RigidTransform, 4> poses;
  for (std::size_t k = 0; k < poses.size(); ++k) {
    poses[k] = arm.ToolPoseInM(q0 + 0.05 * kMm * static_cast<double>(k) * JointVector::UnitZ(),
                               arm.stage_home());
  }
  std::array<bool, 4> valid{};
  std::array<double, 4> distance{};
  std::array<LabelClearance, kNumTissues> clearance;
  std::array<LabelDistance, kNumTissues> distances;

  const long before = test::Allocations();
  double sink = 0.0;
  for (int k = 0; k < 100; ++k) {
    sink += checker.IsValid(X) ? 1.0 : 0.0;
    sink += checker.MarginDistance(X);
    checker.Clearance(X, &clearance);
    checker.AreValid(poses, valid);
    checker.MarginDistances(poses, distance);
    model.SignedDistances(X.translation(), &distances);
    sink += model.MarginDistance(X.translation(), TissueSet::Obstacles());
    sink += static_cast<double>(model.LabelAt(X.translation()));
    sink += checker.CheckMotion(arm, q0, q1, arm.stage_home()).s;
  }
  EXPECT_EQ(test::Allocations() - before, 0);
  // FCL's yes/no collision allocates inside FCL (its traversal nodes); it is not for inner loops.
  const long before_fcl = test::Allocations();
  sink += checker.InCollision(X) ? 1.0 : 0.0;
  RecordProperty("fcl_allocations_per_call", std::to_string(test::Allocations() - before_fcl));
  EXPECT_TRUE(std::isfinite(sink));
  EXPECT_TRUE(valid[0]);
  EXPECT_NEAR(distance[0], 1.0 * kMm - 0.3 * kMm - 0.1 * kMm, 1 * kUm);
}

}  // namespace
}  // namespace sclera
