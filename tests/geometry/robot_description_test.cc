#include "geometry/robot/robot_description.h"

#include <fstream>
#include <numbers>
#include <sstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "geometry/io/yaml_reader.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

using ::testing::ContainsRegex;
using ::testing::HasSubstr;

constexpr double kDeg = std::numbers::pi / 180.0;

std::string RobotText() {
  std::ifstream in(test::Iriss2RobotFile());
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// The robot file's text with the first occurrence of `from` replaced by `to`.
std::string Edited(const std::string& from, const std::string& to) {
  std::string text = RobotText();
  const auto at = text.find(from);
  EXPECT_NE(at, std::string::npos) << "fixture text not found: " << from;
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

// Line number (1-based) of the first line of `text` containing `needle`.
int LineOf(const std::string& text, const std::string& needle) {
  std::istringstream in(text);
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (line.find(needle) != std::string::npos) return n;
  }
  return -1;
}

std::string ErrorOf(const std::string& text) {
  try {
    (void)ParseRobotDescription(text, "robot.yaml");
  } catch (const SchemaError& e) {
    return e.what();
  }
  return "";
}

TEST(RobotDescription, HoldsThePapersNumbers) {
  const RobotDescription r = LoadRobotDescription(test::Iriss2RobotFile());
  EXPECT_EQ(r.name, "iriss2");
  EXPECT_DOUBLE_EQ(r.control_rate, 1000.0);
  EXPECT_DOUBLE_EQ(r.bus_latency_max, 1e-3);
  EXPECT_DOUBLE_EQ(r.tip_incremental_resolution, 1e-6);
  EXPECT_DOUBLE_EQ(r.backlash_at_link, 1e-6);
  EXPECT_DOUBLE_EQ(r.backlash_at_tip, 0.2e-6);
  EXPECT_DOUBLE_EQ(r.link_angle, 60 * kDeg);
  // Joint limits table.
  EXPECT_DOUBLE_EQ(r.joints[kTheta1].min, -70 * kDeg);
  EXPECT_DOUBLE_EQ(r.joints[kTheta1].max, 0.0);
  EXPECT_DOUBLE_EQ(r.joints[kTheta2].min, -40 * kDeg);
  EXPECT_DOUBLE_EQ(r.joints[kTheta2].max, 40 * kDeg);
  EXPECT_DOUBLE_EQ(r.joints[kD3].min, -40e-3);
  EXPECT_DOUBLE_EQ(r.joints[kD3].max, 25e-3);
  EXPECT_DOUBLE_EQ(r.joints[kTheta4].min, -720 * kDeg);
  EXPECT_DOUBLE_EQ(r.joints[kTheta4].max, 720 * kDeg);
  EXPECT_EQ(r.joints[kD3].kind, JointKind::kPrismatic);
  // Motor resolution table (printed values).
  EXPECT_EQ(r.joints[kTheta1].encoder_counts_per_rev, 8000);
  EXPECT_DOUBLE_EQ(r.joints[kTheta1].gear_ratio, 100.0);
  EXPECT_DOUBLE_EQ(r.joints[kTheta1].resolution, 0.0054 * kDeg);
  EXPECT_DOUBLE_EQ(r.joints[kTheta2].resolution, 0.0054 * kDeg);
  EXPECT_EQ(r.joints[kD3].encoder_counts_per_rev, 1024);
  EXPECT_DOUBLE_EQ(r.joints[kD3].gear_ratio, 16.0);
  EXPECT_DOUBLE_EQ(r.joints[kD3].resolution, 0.255e-6);
  EXPECT_EQ(r.joints[kTheta4].encoder_counts_per_rev, 256);
  EXPECT_DOUBLE_EQ(r.joints[kTheta4].gear_ratio, 15.0);
  EXPECT_DOUBLE_EQ(r.joints[kTheta4].resolution, 0.023 * kDeg);
  EXPECT_DOUBLE_EQ(r.tool_drive.resolution, 0.023 * kDeg);
  EXPECT_EQ(r.tool_drive.encoder_counts_per_rev, 256);
  // Bandwidth table (first row is θ1), lead, load, speed.
  EXPECT_DOUBLE_EQ(*r.joints[kTheta1].bandwidth, 37.5);
  EXPECT_DOUBLE_EQ(*r.joints[kTheta2].bandwidth, 18.0);
  EXPECT_DOUBLE_EQ(*r.joints[kD3].bandwidth, 13.0);
  EXPECT_DOUBLE_EQ(*r.joints[kD3].lead, 1.219e-3 / (2 * std::numbers::pi));
  EXPECT_DOUBLE_EQ(*r.joints[kD3].load, 0.9);
  EXPECT_DOUBLE_EQ(r.joints[kD3].max_speed, 15.36e-3);
  // Two arms, each on a 100 mm × 3 stage with 1 µm precision and 5 µm accuracy.
  ASSERT_EQ(r.arms.size(), 2u);
  for (const ArmDescription& arm : r.arms) {
    EXPECT_TRUE(arm.stage.travel.isApprox(Eigen::Vector3d::Constant(0.1)));
    EXPECT_DOUBLE_EQ(arm.stage.precision, 1e-6);
    EXPECT_DOUBLE_EQ(arm.stage.accuracy, 5e-6);
    EXPECT_TRUE(arm.X_WB.IsValid(1e-12));
  }
  EXPECT_EQ(&r.arm("right"), &r.arms[1]);
  EXPECT_THROW((void)r.arm("middle"), std::invalid_argument);
}

TEST(RobotDescription, StageOffsetMovesTheBaseAlongTheStageAxes) {
  const RobotDescription r = LoadRobotDescription(test::Iriss2RobotFile());
  const ArmDescription& arm = r.arms[0];
  EXPECT_LT(StageOffset(arm, arm.stage.home).norm(), 1e-18);
  // +1 mm on stage x moves the base by 1 mm along the stage's x axis, which in B is R_BS·x̂.
  const Eigen::Vector3d s = arm.stage.home + Eigen::Vector3d(1e-3, 0, 0);
  const Eigen::Vector3d expected =
      arm.X_WB.rotation().transpose() * arm.stage.R_WS * Eigen::Vector3d(1e-3, 0, 0);
  EXPECT_LT((StageOffset(arm, s) - expected).norm(), 1e-15);
  EXPECT_NEAR(StageOffset(arm, s).norm(), 1e-3, 1e-15);
  EXPECT_TRUE(StageReadingInTravel(arm, arm.stage.home));
  EXPECT_FALSE(StageReadingInTravel(arm, Eigen::Vector3d(0.05, 0.101, 0.05)));
}

TEST(RobotDescription, UnknownFieldIsNamedWithItsLine) {
  const std::string text = Edited("    gear_ratio: 16\n", "    gear_ratio: 16\n    colour: red\n");
  const int line = LineOf(text, "colour: red");
  EXPECT_THAT(ErrorOf(text), ContainsRegex("robot\\.yaml:" + std::to_string(line) +
                                           ":[0-9]+: joints\\.d3\\.colour: unknown field"));
}

TEST(RobotDescription, MissingFieldIsNamed) {
  const std::string text =
      Edited("    bandwidth: 18 Hz\n    max_speed: 30 deg/s", "    bandwidth: 18 Hz");
  EXPECT_THAT(
      ErrorOf(text),
      ContainsRegex("robot\\.yaml:[0-9]+:[0-9]+: joints\\.theta2\\.max_speed: missing field"));
}

TEST(RobotDescription, WrongOrMissingUnitsAreErrors) {
  {
    const std::string text = Edited("max_speed: 15.36 mm/s", "max_speed: 15.36 deg/s");
    const int line = LineOf(text, "15.36 deg/s");
    EXPECT_THAT(ErrorOf(text),
                ContainsRegex("robot\\.yaml:" + std::to_string(line) +
                              ":[0-9]+: joints\\.d3\\.max_speed: .*expected a linear speed"));
  }
  {
    const std::string text = Edited("min: -70 deg", "min: -70");
    EXPECT_THAT(ErrorOf(text),
                ContainsRegex("joints\\.theta1\\.min: .*a plain number, expected an angle"));
  }
  {
    const std::string text = Edited("min: -40 mm", "min: -40 deg");
    EXPECT_THAT(ErrorOf(text), ContainsRegex("joints\\.d3\\.min: .*expected a length"));
  }
}

TEST(RobotDescription, WrongTypesAndInconsistentValuesAreErrors) {
  EXPECT_THAT(
      ErrorOf(Edited("encoder_counts_per_rev: 8000", "encoder_counts_per_rev: many")),
      ContainsRegex("joints\\.theta1\\.encoder_counts_per_rev: 'many' is not a whole number"));
  EXPECT_THAT(ErrorOf(Edited("max: 40 deg", "max: -50 deg")),
              ContainsRegex("joints\\.theta2\\.max: must be greater than min"));
  EXPECT_THAT(ErrorOf(Edited("kind: prismatic", "kind: revolute")),
              ContainsRegex("joints\\.d3\\.kind: joint d3 must be prismatic"));
  EXPECT_THAT(ErrorOf(Edited("link_angle: 60 deg", "link_angle: [60 deg]")),
              ContainsRegex("spherical_mechanism\\.link_angle: expected a single value"));
  EXPECT_THAT(ErrorOf(Edited("travel: [100 mm, 100 mm, 100 mm]", "travel: [100 mm, 100 mm]")),
              ContainsRegex("arms\\[0\\]\\.stage\\.travel: expected a list of 3 values, got 2"));
  EXPECT_THAT(ErrorOf(Edited("resolution: 0.255 um/count", "resolution: 0 um/count")),
              ContainsRegex("joints\\.d3\\.resolution: must be greater than zero"));
  EXPECT_THAT(ErrorOf(Edited("name: right", "name: left")),
              ContainsRegex("arms\\[1\\]\\.name: arm name 'left' given twice"));
}

TEST(RobotDescription, ReportsEveryProblemAtOnce) {
  std::string text = Edited("max_speed: 15.36 mm/s", "max_speed: fast");
  const auto at = text.find("bandwidth: 18 Hz");
  text.replace(at, 16, "bandwidth: 18 deg");
  try {
    (void)ParseRobotDescription(text, "robot.yaml");
    FAIL() << "accepted a broken robot file";
  } catch (const SchemaError& e) {
    ASSERT_EQ(e.problems().size(), 2u) << e.what();
    EXPECT_THAT(e.what(), HasSubstr("joints.theta2.bandwidth"));
    EXPECT_THAT(e.what(), HasSubstr("joints.d3.max_speed"));
  }
}

TEST(RobotDescription, SyntaxErrorsAndMissingFilesNameTheFile) {
  EXPECT_THAT(ErrorOf("name: [unclosed\n"),
              ContainsRegex("robot\\.yaml:[0-9]+:[0-9]+: not valid YAML"));
  try {
    (void)LoadRobotDescription("/nonexistent/robot.yaml");
    FAIL();
  } catch (const SchemaError& e) {
    EXPECT_THAT(e.what(), HasSubstr("/nonexistent/robot.yaml: cannot open file"));
  }
  EXPECT_THAT(ErrorOf("[]\n"), HasSubstr("expected a map of fields"));
}

}  // namespace
}  // namespace sclera
