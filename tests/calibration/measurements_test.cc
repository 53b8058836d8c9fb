#include "geometry/calibration/measurements.h"

#include <gtest/gtest.h>

#include "geometry/io/yaml_reader.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

constexpr const char* kHeader =
    "pose_id,set,theta1_deg,theta2_deg,d3_mm,theta4_deg,stage_x_mm,stage_y_mm,stage_z_mm,"
    "tip_x_mm,tip_y_mm,tip_z_mm,axis_x,axis_y,axis_z\n";

TEST(Measurements, ReadsUnitsCommentsAndRepeatedPoses) {
  const std::string text = std::string("# a campaign\n") + kHeader +
                           "\n"
                           "p1,calibration,-10,20,5,90,0,0,0,1,2,3,0,0,1\n"
                           "p1,calibration,-10,20,5,90,0,0,0,1.01,2,3,0,0.0006,1\n"
                           "# validation\n"
                           "p2,validation,-30,-15,4,0,1,2,3,0,0,4,0.6,0,0.8\n";
  const std::vector<PoseMeasurement> m = ParseMeasurements(text, "m.csv");
  ASSERT_EQ(m.size(), 3u);
  EXPECT_EQ(m[0].pose_id, m[1].pose_id);
  EXPECT_FALSE(m[0].validation);
  EXPECT_TRUE(m[2].validation);
  EXPECT_NEAR(m[0].q[0], -10 * M_PI / 180, 1e-15);
  EXPECT_NEAR(m[0].q[2], 5e-3, 1e-15);
  EXPECT_NEAR(m[2].stage.z(), 3e-3, 1e-15);
  EXPECT_NEAR(m[0].p_M_tip.y(), 2e-3, 1e-15);
  EXPECT_NEAR(m[1].z_M_tool.norm(), 1.0, 1e-15);  // normalized
  EXPECT_EQ(m[2].line, 7);
}

TEST(Measurements, ColumnsMayComeInAnyOrder) {
  const std::string text =
      "set,pose_id,axis_x,axis_y,axis_z,theta1_deg,theta2_deg,d3_mm,theta4_deg,stage_x_mm,"
      "stage_y_mm,stage_z_mm,tip_x_mm,tip_y_mm,tip_z_mm\n"
      "validation,a,0,1,0,-5,5,3,0,0,0,0,1,1,1\n";
  const std::vector<PoseMeasurement> m = ParseMeasurements(text, "m.csv");
  ASSERT_EQ(m.size(), 1u);
  EXPECT_EQ(m[0].pose_id, "a");
  EXPECT_NEAR(m[0].z_M_tool.y(), 1.0, 1e-15);
}

TEST(Measurements, EveryProblemIsNamedWithItsLineAndColumn) {
  const std::string text = std::string(kHeader) +
                           "p1,calibration,-10,20,5,90,0,0,0,1,2,3,0,0,1.01\n"  // axis length
                           "p2,training,-10,20,5,90,0,0,0,1,2,3,0,0,1\n"        // set
                           "p3,calibration,abc,20,5,90,0,0,0,1,2,3,0,0,1\n"     // number
                           "p4,calibration,-10,20,5,90,0,0,0,1,2,3,0,0\n"       // count
                           "p5,calibration,-10,20,5,90,0,0,0,inf,2,3,0,0,1\n";  // not finite
  try {
    (void)ParseMeasurements(text, "m.csv");
    FAIL() << "accepted";
  } catch (const SchemaError& e) {
    ASSERT_EQ(e.problems().size(), 5u) << e.what();
    EXPECT_NE(e.problems()[0].find("m.csv:2:"), std::string::npos);
    EXPECT_NE(e.problems()[0].find("axis"), std::string::npos);
    EXPECT_NE(e.problems()[1].find("m.csv:3:4: set: 'training'"), std::string::npos)
        << e.problems()[1];
    EXPECT_NE(e.problems()[2].find("m.csv:4:16: theta1_deg: 'abc'"), std::string::npos)
        << e.problems()[2];
    EXPECT_NE(e.problems()[3].find("m.csv:5:1: 14 fields, expected 15"), std::string::npos)
        << e.problems()[3];
    EXPECT_NE(e.problems()[4].find("m.csv:6:"), std::string::npos);
  }
}

TEST(Measurements, HeaderProblemsAreNamed) {
  EXPECT_THROW((void)ParseMeasurements("pose_id,set\n", "m.csv"), SchemaError);
  EXPECT_THROW((void)ParseMeasurements("", "m.csv"), SchemaError);
  EXPECT_THROW((void)ParseMeasurements(std::string(kHeader), "m.csv"), SchemaError);  // no rows
}

TEST(Measurements, SaveAndLoadRoundTrip) {
  PoseMeasurement a;
  a.pose_id = "x";
  a.validation = true;
  a.q = JointVector(-0.1, 0.2, 3e-3, 1.0);
  a.stage = Eigen::Vector3d(1e-3, 2e-3, 3e-3);
  a.p_M_tip = Eigen::Vector3d(-1e-3, 0.5e-3, 7e-3);
  a.z_M_tool = Eigen::Vector3d(0.6, 0.0, 0.8);
  const std::filesystem::path file = test::TempDir("measurements") / "m.csv";
  SaveMeasurements({a}, file);
  const std::vector<PoseMeasurement> b = LoadMeasurements(file);
  ASSERT_EQ(b.size(), 1u);
  EXPECT_EQ(b[0].pose_id, "x");
  EXPECT_TRUE(b[0].validation);
  EXPECT_LT((b[0].q - a.q).norm(), 1e-15);
  EXPECT_LT((b[0].p_M_tip - a.p_M_tip).norm(), 1e-18);
  EXPECT_LT((b[0].z_M_tool - a.z_M_tool).norm(), 1e-15);
}

}  // namespace
}  // namespace sclera
