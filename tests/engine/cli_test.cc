// The `sclera` command's contract: JSON keys, exit codes and one-line error messages, checked
// by running the built binary as a user would.
#include <sys/wait.h>

#include <cmath>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "geometry/kinematics/calibrated_arm.h"
#include "geometry/oct/eye_phantom.h"
#include "geometry/oct/nrrd.h"
#include "geometry/oct/recorded_eye.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

using ::testing::ContainsRegex;
using ::testing::HasSubstr;
using ::testing::MatchesRegex;
using Json = nlohmann::json;

constexpr double kDeg = std::numbers::pi / 180.0;

struct Outcome {
  int exit_code = -1;
  std::string out;
  std::string err;
};

std::string Slurp(const std::filesystem::path& file) {
  std::ifstream in(file);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

Outcome RunSclera(const std::string& args) {
  static int counter = 0;
  const std::filesystem::path dir = test::TempDir("cli" + std::to_string(counter++));
  const std::string command = std::string(SCLERA_BINARY) + " " + args + " >" +
                              (dir / "out").string() + " 2>" + (dir / "err").string() +
                              " </dev/null";
  const int status = std::system(command.c_str());
  Outcome o;
  o.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  o.out = Slurp(dir / "out");
  o.err = Slurp(dir / "err");
  return o;
}

Eigen::Vector3d Vec(const Json& j) {
  return {j[0].get<double>(), j[1].get<double>(), j[2].get<double>()};
}

TEST(Cli, FkJsonFollowsThePapersThetaOneZeroSlice) {
  const double t2 = 25 * kDeg, d3 = 12.0;  // mm
  const Outcome o = RunSclera("fk --joints 0,25,12,30 --json");
  ASSERT_EQ(o.exit_code, 0) << o.err;
  const Json j = Json::parse(o.out);
  EXPECT_EQ(j["frame"], "B");
  const Eigen::Vector3d axis(std::sqrt(3.0) / 2 * std::sin(t2),
                             std::sqrt(3.0) * (1 - std::cos(t2)) / 4, (3 * std::cos(t2) + 1) / 4);
  EXPECT_LT((Vec(j["axis"]) - axis).norm(), 1e-12);
  EXPECT_LT((Vec(j["tip_mm"]) - d3 * axis).norm(), 1e-10);
  EXPECT_FALSE(j.contains("tip_M_mm"));
}

TEST(Cli, FkWithCalibrationAddsTheOctFrame) {
  const RobotDescription robot = LoadRobotDescription(test::Iriss2RobotFile());
  const RigidTransform X_MB(RotationFromZyx({0.3, -0.2, 0.1}), {5e-3, -2e-3, 10e-3});
  const std::filesystem::path file = test::TempDir("cli_calib") / "calib.yaml";
  SaveCalibration(Calibration::Nominal(robot, "left", X_MB), file);
  const Outcome o = RunSclera("fk --joints=-20,10,8,0 --calibration " + file.string() + " --json");
  ASSERT_EQ(o.exit_code, 0) << o.err;
  const Json j = Json::parse(o.out);
  const Eigen::Vector3d tip_B = Vec(j["tip_mm"]) * 1e-3;
  EXPECT_LT((Vec(j["tip_M_mm"]) * 1e-3 - X_MB * tip_B).norm(), 1e-12);
  EXPECT_LT((Vec(j["axis_M"]) - X_MB.rotation() * Vec(j["axis"])).norm(), 1e-12);
  // IK in M of that tip gives the same joints back.
  const Eigen::Vector3d p = Vec(j["tip_M_mm"]);
  const Outcome ik = RunSclera("ik --frame M --calibration " + file.string() + " --tip " +
                               std::to_string(p.x()) + "," + std::to_string(p.y()) + "," +
                               std::to_string(p.z()) + " --near=-20,10,8,0 --json");
  ASSERT_EQ(ik.exit_code, 0) << ik.err;
  const Json k = Json::parse(ik.out);
  EXPECT_NEAR(k["joints"]["theta1_deg"].get<double>(), -20.0, 1e-4);
  EXPECT_NEAR(k["joints"]["theta2_deg"].get<double>(), 10.0, 1e-4);
  EXPECT_NEAR(k["joints"]["d3_mm"].get<double>(), 8.0, 1e-5);
}

TEST(Cli, IkJsonReturnsJointsThatReachTheTip) {
  // Target from an independent construction: θ1 = −30°, θ2 = −15°, d3 = 10 mm.
  const Eigen::Vector3d a2(0, std::sqrt(3.0) / 2, 0.5);
  const Eigen::Vector3d u = Eigen::AngleAxisd(-30 * kDeg, -Eigen::Vector3d::UnitZ()) *
                            (Eigen::AngleAxisd(-15 * kDeg, a2) * Eigen::Vector3d::UnitZ());
  const Eigen::Vector3d p = 10.0 * u;
  const Outcome o = RunSclera("ik --tip " + std::to_string(p.x()) + "," + std::to_string(p.y()) +
                              "," + std::to_string(p.z()) + " --json");
  ASSERT_EQ(o.exit_code, 0) << o.err;
  const Json j = Json::parse(o.out);
  EXPECT_EQ(j["status"], "ok");
  EXPECT_NEAR(j["joints"]["theta1_deg"].get<double>(), -30.0, 1e-4);
  EXPECT_NEAR(j["joints"]["theta2_deg"].get<double>(), -15.0, 1e-4);
  EXPECT_NEAR(j["joints"]["d3_mm"].get<double>(), 10.0, 1e-5);
  EXPECT_DOUBLE_EQ(j["joints"]["theta4_deg"].get<double>(), 0.0);
}

TEST(Cli, UnreachableTargetExitsThreeWithTheNearestTip) {
  const Outcome o = RunSclera("ik --tip 0,0,60 --json");
  EXPECT_EQ(o.exit_code, 3);
  const Json j = Json::parse(o.out);
  EXPECT_EQ(j["status"], "unreachable");
  // d3 ends at its 25 mm limit on the way to a target 60 mm along z.
  EXPECT_NEAR(Vec(j["nearest_tip_mm"]).norm(), 25.0, 1e-6);
  const Outcome human = RunSclera("ik --tip 0,0,60");
  EXPECT_EQ(human.exit_code, 3);
  EXPECT_THAT(human.out, HasSubstr("unreachable"));
}

TEST(Cli, BadValuesGiveOneClearLineAndExitTwo) {
  struct Case {
    std::string args;
    std::string pattern;
  };
  const Case cases[] = {
      {"fk --joints nan,0,0,0",
       "--joints: 'nan' is not a finite number; expected 4 numbers "
       "theta1_deg,theta2_deg,d3_mm,theta4_deg"},
      {"fk --joints 5,0,0,0", "--joints: theta1 = 5 deg is outside its limits \\[-70, 0\\] deg"},
      {"fk --joints=-10,0,30,0", "--joints: d3 = 30 mm is outside its limits \\[-40, 25\\] mm"},
      {"fk --joints 1,2,x,4", "--joints: 'x' is not a finite number.*"},
      {"fk --joints 1,2", "--joints: got 2 values in '1,2'; expected 4 numbers.*"},
      {"ik --tip 1,2", "--tip: got 2 values in '1,2'; expected 3 numbers x_mm,y_mm,z_mm"},
      {"ik --tip 1,2,inf", "--tip: 'inf' is not a finite number.*"},
      {"ik --tip 1,2,3 --frame M", "--frame M: a target in the OCT frame needs --calibration"},
      {"ik --tip 1,2,3 --frame Q", ".*--frame.*Q.*"},
      {"fk", ".*--joints is required.*"},
      {"fk --joints 0,0,0,0 --robot /nonexistent.yaml", ".*/nonexistent.yaml.*"},
      {"fk --joints 0,0,0,0 --stage 50,50,150",
       "--stage: '50,50,150' lies outside the stage travel.*"},
      {"frobnicate", ".*frobnicate.*"},
  };
  for (const Case& c : cases) {
    const Outcome o = RunSclera(c.args);
    EXPECT_EQ(o.exit_code, 2) << c.args << "\n" << o.err;
    EXPECT_THAT(o.err, MatchesRegex("sclera: " + c.pattern + "\n")) << c.args;
    EXPECT_TRUE(o.out.empty()) << c.args;
  }
}

TEST(Cli, BrokenRobotFileIsNamedWithItsLine) {
  const std::filesystem::path dir = test::TempDir("cli_robot");
  std::string text = Slurp(test::Iriss2RobotFile());
  text.replace(text.find("max_speed: 15.36 mm/s"), 21, "max_speed: 15.36");
  std::ofstream(dir / "robot.yaml") << text;
  const Outcome o = RunSclera("fk --joints 0,0,0,0 --robot " + (dir / "robot.yaml").string());
  EXPECT_EQ(o.exit_code, 2);
  EXPECT_THAT(
      o.err, ContainsRegex(
                 "robot\\.yaml:[0-9]+:[0-9]+: joints\\.d3\\.max_speed: .*expected a linear speed"));
}

TEST(Cli, HumanReadableAnswers) {
  const Outcome fk = RunSclera("fk --joints=-10,-10,5,0");
  ASSERT_EQ(fk.exit_code, 0);
  EXPECT_THAT(fk.out, MatchesRegex("tip \\(.*\\) mm in B, tool axis \\(.*\\)\n"));
  const Outcome ik = RunSclera("ik --tip=-0.746207,-0.098177,4.943029");
  ASSERT_EQ(ik.exit_code, 0) << ik.err;
  EXPECT_THAT(ik.out, ContainsRegex("ok: theta1 -10.000. deg, theta2 -10.000. deg, d3 5.000. mm"));
}

TEST(Cli, DefaultJobRunsTheKinematicsDemonstration) {
  const Outcome o = RunSclera("");
  ASSERT_EQ(o.exit_code, 0) << o.err;
  EXPECT_THAT(o.out, HasSubstr("kinematics demonstration"));
  const Outcome j = RunSclera("demo --json");
  ASSERT_EQ(j.exit_code, 0) << j.err;
  const Json summary = Json::parse(j.out);
  EXPECT_EQ(summary["calibrated_ik"]["reached"], summary["calibrated_ik"]["targets"]);
  EXPECT_LT(summary["calibrated_ik"]["max_error_nm"].get<double>(), 100.0);
  const Outcome help = RunSclera("--help");
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_THAT(help.out, HasSubstr("fk"));
}

TEST(Cli, PhantomWritesARecordedEyeThatMatchesTheLibrary) {
  const std::filesystem::path dir = test::TempDir("cli_phantom") / "eye";
  const Outcome o =
      RunSclera("phantom --kind posterior --seed 5 --size 40x6x100 --tool random --json --out " +
                dir.string());
  ASSERT_EQ(o.exit_code, 0) << o.err;
  const Json j = Json::parse(o.out);
  EXPECT_EQ(j["kind"], "posterior");
  EXPECT_EQ(j["sizes"], Json::parse("[100, 40, 6]"));  // depth first, as scanners write
  EXPECT_EQ(j["depth_axis"], 0);
  EXPECT_EQ(j["surfaces"], Json::parse(R"(["ilm", "rpe"])"));
  // The same scan as the library makes for the same options.
  PhantomOptions options;
  options.kind = EyeKind::kPosterior;
  options.seed = 5;
  options.size = {40, 6, 100};
  options.random_tool = true;
  const Phantom expected = MakePhantom(options);
  const RecordedEye eye = LoadRecordedEye(dir);
  const Volume v = ReadNrrd(eye.volumes[0].file);
  ASSERT_EQ(v.byte_count(), expected.volume.byte_count());
  EXPECT_TRUE(std::equal(v.bytes(), v.bytes() + v.byte_count(), expected.volume.bytes()));
  EXPECT_LT((Vec(j["tool"]["tip_mm"]) * 1e-3 - expected.tool->tip).norm(), 1e-12);
}

TEST(Cli, OctSegmentWritesOneHeightMapPerLabel) {
  const std::filesystem::path dir = test::TempDir("cli_segment");
  ASSERT_EQ(
      RunSclera("phantom --kind posterior --seed 3 --size 64x8x256 --out " + (dir / "eye").string())
          .exit_code,
      0);
  const Outcome o = RunSclera("oct segment " + (dir / "eye").string() + " --out " +
                              (dir / "seg").string() + " --json");
  ASSERT_EQ(o.exit_code, 0) << o.err;
  const Json j = Json::parse(o.out);
  ASSERT_EQ(j["surfaces"].size(), 2u);
  for (const Json& s : j["surfaces"]) {
    // No tool: every column of this fundus shows both surfaces.
    EXPECT_GT(s["found_fraction"].get<double>(), 0.9) << s;
    const HeightMap map = ReadHeightMapNrrd(s["file"].get<std::string>());
    EXPECT_EQ(map.sizes[0], 64);
    EXPECT_EQ(map.sizes[1], 8);
  }
  // A bare volume needs its kind.
  const Outcome bare = RunSclera("oct segment " + (dir / "eye" / "volume.nrrd").string() +
                                 " --out " + (dir / "seg2").string());
  EXPECT_EQ(bare.exit_code, 2);
  EXPECT_THAT(bare.err, HasSubstr("a single volume needs --kind anterior|posterior"));
}

TEST(Cli, OctLocalizeReportsAVolumeWithoutATool) {
  const std::filesystem::path dir = test::TempDir("cli_localize");
  ASSERT_EQ(
      RunSclera("phantom --kind posterior --seed 4 --size 64x8x256 --out " + (dir / "eye").string())
          .exit_code,
      0);
  const Outcome o =
      RunSclera("oct localize " + (dir / "eye").string() + " --shaft-diameter 0.3 --json");
  EXPECT_EQ(o.exit_code, 3) << o.err;
  const Json j = Json::parse(o.out);
  EXPECT_NE(j["status"], "ok");
  EXPECT_EQ(j["frame"], "M");
  const Outcome bad = RunSclera("oct localize " + (dir / "eye").string() + " --shaft-diameter -1");
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_THAT(bad.err, HasSubstr("--shaft-diameter: -1 mm is not a positive diameter"));
}

TEST(Cli, PhantomRejectsBadOptions) {
  const std::string out = " --out " + (test::TempDir("cli_phantom_bad") / "eye").string();
  const std::pair<std::string, std::string> cases[] = {
      {"phantom --kind sideways" + out,
       "--kind: 'sideways' is not an eye kind; expected anterior or posterior"},
      {"phantom --kind anterior --size 12x3" + out,
       "--size: '12x3' is not NXxNYxND \\(e.g. 128x32x384\\)"},
      {"phantom --kind anterior --size 1x3x9" + out,
       "--size: '1x3x9': each count must lie in \\[2, 8192\\]"},
      {"phantom --kind anterior --fov 1,2,-3" + out,
       "--fov: each extent must lie in \\(0, 50\\] mm"},
      {"phantom --kind anterior --type double" + out,
       "--type: 'double' is not one of uint8, uint16, float"},
      {"phantom --kind anterior --tool 1,2,3,0,0,0,0.3" + out, "--tool: the axis must not be zero"},
  };
  for (const auto& [args, pattern] : cases) {
    const Outcome o = RunSclera(args);
    EXPECT_EQ(o.exit_code, 2) << args;
    EXPECT_THAT(o.err, MatchesRegex("sclera: " + pattern + "\n")) << args << "\n" << o.err;
  }
}

}  // namespace
}  // namespace sclera
