// The `sclera` command's contract: JSON keys, exit codes and one-line error messages, checked
// by running the built binary as a user would.
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <fstream>
#include <iomanip>
#include <map>
#include <numbers>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "engine/execution/run_record.h"
#include "geometry/kinematics/calibrated_arm.h"
#include "geometry/oct/eye_phantom.h"
#include "geometry/oct/nrrd.h"
#include "geometry/oct/recorded_eye.h"
#include "geometry/oct/volume_io.h"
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

// A recorded eye's truth: each surface's geometric and image height maps, and the unit A-scan
// direction z_M of its volume. Geometric truth is depth below sample 0's centre along z_M
// (SurfaceTruth), over the volume's lateral grid, so column (i, j) at depth h lies at
// p_M = origin + directions·(i, j) + h·z_M.
struct EyeTruth {
  Eigen::Vector3d z_M = Eigen::Vector3d::UnitZ();
  std::map<std::string, HeightMap> geometric, image;
};

std::filesystem::path EyeDir(const std::string& name) { return test::DataDir() / "eyes" / name; }

EyeTruth LoadEyeTruth(const std::string& name) {
  const RecordedEye eye = LoadRecordedEye(EyeDir(name));
  const Volume volume = LoadVolume(eye.volumes.at(0).file);
  EyeTruth t;
  t.z_M = volume.directions().col(volume.depth_axis()).normalized();
  for (const SurfaceTruthFiles& f : eye.volumes[0].surface_truth) {
    t.geometric[f.label] = ReadHeightMapNrrd(f.geometric);
    t.image[f.label] = ReadHeightMapNrrd(f.image);
    EXPECT_LT((t.geometric[f.label].origin - volume.origin()).norm(), 1e-12) << f.label;
  }
  return t;
}

// The point `offset` below (negative: above) surface `label` at column (i, j), in M [m].
Eigen::Vector3d OnTruth(const EyeTruth& t, const std::string& label, int i, int j, double offset) {
  const HeightMap& g = t.geometric.at(label);
  return g.origin + g.directions * Eigen::Vector2d(i, j) + (g.at(i, j) + offset) * t.z_M;
}

// Unsigned distance from p_M to a truth surface (bilinear between its columns), from samples
// 1/16 of a column apart within 0.4 mm of p laterally: the nearest point of the surface lies
// no farther laterally than the distance itself, which is below 0.4 mm for every use here.
// Sampling error < (step/2)²/(2·distance), well under 1 µm. [m]
double DistanceToTruth(const EyeTruth& t, const std::string& label, const Eigen::Vector3d& p_M) {
  const HeightMap& g = t.geometric.at(label);
  constexpr double kReach = 0.4e-3;
  constexpr int kUp = 16;
  const Eigen::Vector2d at = g.directions.colPivHouseholderQr().solve(p_M - g.origin);
  const auto range = [&](int axis) {
    const double r = kReach / g.directions.col(axis).norm();
    const auto lo = static_cast<std::int64_t>(std::floor(at[axis] - r));
    const auto hi = static_cast<std::int64_t>(std::ceil(at[axis] + r));
    return std::pair<std::int64_t, std::int64_t>{std::max<std::int64_t>(lo, 0),
                                                 std::min<std::int64_t>(hi, g.sizes[axis] - 2)};
  };
  const auto [i0, i1] = range(0);
  const auto [j0, j1] = range(1);
  double best = INFINITY;
  for (std::int64_t j = j0; j <= j1; ++j) {
    for (std::int64_t i = i0; i <= i1; ++i) {
      const double z00 = g.at(i, j), z10 = g.at(i + 1, j), z01 = g.at(i, j + 1),
                   z11 = g.at(i + 1, j + 1);
      if (!std::isfinite(z00 + z10 + z01 + z11)) continue;
      for (int b = 0; b <= kUp; ++b) {
        for (int a = 0; a <= kUp; ++a) {
          const double u = static_cast<double>(a) / kUp, v = static_cast<double>(b) / kUp;
          const double z =
              (1 - u) * (1 - v) * z00 + u * (1 - v) * z10 + (1 - u) * v * z01 + u * v * z11;
          const Eigen::Vector3d q =
              g.origin + g.directions * Eigen::Vector2d(i + u, j + v) + z * t.z_M;
          best = std::min(best, (q - p_M).squaredNorm());
        }
      }
    }
  }
  return std::sqrt(best);
}

// Whether every surface is seen (finite image truth) at every column within `di` columns and
// `dj` rows of (i, j): away from the tool's shadow, the field of view's edges and the iris.
bool SeenAround(const EyeTruth& t, int i, int j, int di, int dj) {
  for (const auto& [label, image] : t.image) {
    for (int b = j - dj; b <= j + dj; ++b) {
      for (int a = i - di; a <= i + di; ++a) {
        if (a < 0 || b < 0 || a >= image.sizes[0] || b >= image.sizes[1]) return false;
        if (!std::isfinite(image.at(a, b)) || !std::isfinite(t.geometric.at(label).at(a, b))) {
          return false;
        }
      }
    }
  }
  return true;
}

// " --point=x,y,z" in mm (the '=' keeps a leading minus from reading as an option).
std::string PointArg(const Eigen::Vector3d& p_M) {
  std::ostringstream s;
  s << std::setprecision(10) << " --point=" << p_M.x() * 1e3 << "," << p_M.y() * 1e3 << ","
    << p_M.z() * 1e3;
  return s.str();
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

TEST(Cli, OctLocalizeOfAnOpticalPathScanReportsTheToolInGeometry) {
  // A posterior scan with depth as optical path, seed 41 (its tool lies in view), found by its
  // tool file's name too: the pose is corrected through the segmented media.
  const std::filesystem::path dir = test::TempDir("cli_localize_optics");
  ASSERT_EQ(RunSclera("phantom --kind posterior --seed 41 --size 256x64x512 --optics --tool random "
                      "--out " +
                      (dir / "eye").string())
                .exit_code,
            0);
  const RecordedEye eye = LoadRecordedEye(dir / "eye");
  ASSERT_TRUE(eye.volumes[0].tool_truth.has_value());
  const PhantomTool& truth = *eye.volumes[0].tool_truth;
  const Outcome o = RunSclera("oct localize " + (dir / "eye").string() + " --shaft-diameter " +
                              std::to_string(2e3 * truth.shaft_radius) + " --json");
  ASSERT_EQ(o.exit_code, 0) << o.err;
  const Json j = Json::parse(o.out);
  EXPECT_EQ(j["media_corrected"], true);
  const Eigen::Vector3d tip(j["tip_mm"][0].get<double>(), j["tip_mm"][1].get<double>(),
                            j["tip_mm"][2].get<double>());
  const Eigen::Vector3d axis(j["axis"][0].get<double>(), j["axis"][1].get<double>(),
                             j["axis"][2].get<double>());
  // Uncorrected, the vitreous' index tilts the axis by ≈ 7° and moves the tip ≈ 0.16 mm.
  EXPECT_LT(std::acos(std::clamp(axis.dot(truth.axis), -1.0, 1.0)) * 180.0 / M_PI, 1.0);
  EXPECT_LT((tip * 1e-3 - truth.tip).norm(), 0.1e-3);
}

TEST(Cli, CalibrateFromSimulatedMeasurementsReportsThePapersTables) {
  const std::filesystem::path dir = test::TempDir("cli_calibrate");
  const std::string csv = (dir / "m.csv").string();
  ASSERT_EQ(RunSclera("calibrate simulate --poses 30 --seed 5 --out " + csv + " --truth " +
                      (dir / "truth.yaml").string())
                .exit_code,
            0);
  const Outcome o = RunSclera("calibrate --measurements " + csv + " --mode ct+fk --out " +
                              (dir / "calib.yaml").string() + " --json");
  ASSERT_EQ(o.exit_code, 0) << o.err;
  const Json j = Json::parse(o.out);
  EXPECT_EQ(j["mode"], "ct+fk");
  for (const char* set : {"calibration", "validation"}) {
    for (const char* key : {"position_rms_mm", "position_max_mm", "position_std_mm",
                            "orientation_rms_deg", "orientation_max_deg", "orientation_std_deg"}) {
      EXPECT_TRUE(j[set].contains(key)) << set << " " << key;
      EXPECT_TRUE(j["nominal"][set].contains(key)) << set << " " << key;
    }
  }
  EXPECT_LT(j["validation"]["position_rms_mm"].get<double>(), 0.03);
  EXPECT_GT(j["nominal"]["validation"]["position_rms_mm"].get<double>(), 0.25);
  EXPECT_FALSE(j["fixed_parameters"].empty());
  EXPECT_EQ(j["singular_values"].size(), 24u);
  // Every parameter with its uncertainty; the fixed ones kept at the start.
  ASSERT_EQ(j["parameters"].size(), 24u);
  int estimated = 0;
  for (const Json& p : j["parameters"]) {
    if (p["estimated"].get<bool>()) {
      ++estimated;
      EXPECT_GT(p["std"].get<double>(), 0.0) << p["name"];
    } else {
      EXPECT_EQ(p["value"].get<double>(), p["start"].get<double>()) << p["name"];
    }
  }
  EXPECT_EQ(estimated + static_cast<int>(j["fixed_parameters"].size()), 24);
  EXPECT_NEAR(j["noise_factor"].get<double>(), 1.0, 0.4);
  // The file written is a calibration every command accepts.
  const Outcome fk = RunSclera("fk --joints -20,15,5,0 --calibration " +
                               (dir / "calib.yaml").string() + " --json");
  EXPECT_EQ(fk.exit_code, 0) << fk.err;
  // The RCM of the measured lines, and of the calibrated model's lines, near each other.
  const Outcome rcm = RunSclera("rcm --measurements " + csv + " --calibration " +
                                (dir / "calib.yaml").string() + " --json");
  ASSERT_EQ(rcm.exit_code, 0) << rcm.err;
  const Json r = Json::parse(rcm.out);
  ASSERT_EQ(r["rcm_M_mm"].size(), 3u);
  ASSERT_EQ(r["estimated"]["rcm_M_mm"].size(), 3u);
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(r["rcm_M_mm"][k].get<double>(), r["estimated"]["rcm_M_mm"][k].get<double>(), 0.03);
  }
  // The simulated assembly errors make the tool lines miss a single point (a real RCM error of
  // tenths of a mm); the calibrated model reproduces it to within the OCT noise.
  EXPECT_NEAR(r["rms_mm"].get<double>(), r["estimated"]["rms_mm"].get<double>(), 0.03);
  // Bad input.
  const Outcome mode = RunSclera("calibrate --measurements " + csv + " --mode fk --out x.yaml");
  EXPECT_EQ(mode.exit_code, 2);
  EXPECT_THAT(mode.err, HasSubstr("--mode: 'fk' is not a calibration mode"));
  const Outcome tool = RunSclera("calibrate --measurements " + csv + " --mode tool --out x.yaml");
  EXPECT_EQ(tool.exit_code, 2);
  EXPECT_THAT(tool.err, HasSubstr("--base"));
}

TEST(Cli, PrecisionReportsRepeatabilityAndToolExchangeError) {
  const std::filesystem::path dir = test::TempDir("cli_precision");
  const std::string rep = (dir / "repeat.csv").string(), ex = (dir / "exchange.csv").string();
  ASSERT_EQ(RunSclera("calibrate simulate --poses 5 --repeat 15 --seed 2 --out " + rep).exit_code,
            0);
  ASSERT_EQ(
      RunSclera("calibrate simulate --poses 5 --repeat 17 --tool-exchange --seed 2 --out " + ex)
          .exit_code,
      0);
  const Outcome r = RunSclera("precision --measurements " + rep + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Json jr = Json::parse(r.out);
  EXPECT_EQ(jr["kind"], "repeatability");
  EXPECT_EQ(jr["poses"], 5);
  EXPECT_EQ(jr["measurements"], 75);
  // Repeated commands: only the OCT noise (15 um, 0.035 deg by default).
  EXPECT_NEAR(jr["position_rms_mm"].get<double>(), 0.015, 0.004);
  const Outcome e = RunSclera("precision --measurements " + ex + " --kind tool-exchange --json");
  ASSERT_EQ(e.exit_code, 0) << e.err;
  const Json je = Json::parse(e.out);
  EXPECT_EQ(je["kind"], "tool-exchange");
  EXPECT_EQ(je["measurements"], 85);
  // Remounting moves the tip by the mount errors (0.05 mm per offset, 0.1 deg per tilt by
  // default): several times the noise.
  EXPECT_GT(je["position_rms_mm"].get<double>(), 3.0 * jr["position_rms_mm"].get<double>());
  for (const char* key : {"position_max_mm", "position_std_mm", "orientation_rms_deg",
                          "orientation_max_deg", "orientation_std_deg"}) {
    EXPECT_TRUE(je.contains(key)) << key;
  }
  const Outcome kind = RunSclera("precision --measurements " + ex + " --kind drift");
  EXPECT_EQ(kind.exit_code, 2);
  EXPECT_THAT(kind.err, HasSubstr("--kind: 'drift' is not repeatability or tool-exchange"));
  const Outcome single = RunSclera("calibrate simulate --poses 5 --tool-exchange --out " + ex);
  EXPECT_EQ(single.exit_code, 2);
  EXPECT_THAT(single.err, HasSubstr("--repeat"));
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

// Points placed from the posterior eye's truth surfaces, in columns the scan sees clearly.
TEST(Cli, AnatomyQueryLabelsPointsAroundTheTruthRetina) {
  const EyeTruth truth = LoadEyeTruth("posterior_tool");
  ASSERT_EQ(truth.geometric.count("ilm"), 1u);
  ASSERT_EQ(truth.geometric.count("rpe"), 1u);
  // Candidates spread over the field of view; those near the tool's shadow (image truth NaN)
  // or an edge are left out. ±12 columns × ±3 rows is ±0.56 mm: every distance checked below
  // is decided inside that neighbourhood. The ILM must lie ≥ 0.4 mm deep so that 0.3 mm above
  // it is still inside the depth window.
  const std::pair<int, int> candidates[] = {{64, 16}, {96, 8}, {32, 24}, {96, 24}, {20, 28}};
  std::vector<std::pair<int, int>> columns;
  for (const auto& [i, j] : candidates) {
    if (SeenAround(truth, i, j, 12, 3) && truth.geometric.at("ilm").at(i, j) >= 0.4e-3) {
      columns.emplace_back(i, j);
    }
  }
  ASSERT_GE(columns.size(), 3u);
  std::string args = "anatomy query " + EyeDir("posterior_tool").string() + " --json";
  std::vector<Eigen::Vector3d> points;
  for (const auto& [i, j] : columns) {
    const double retina = truth.geometric.at("rpe").at(i, j) - truth.geometric.at("ilm").at(i, j);
    ASSERT_GT(retina, 0.1e-3) << i << "," << j;
    points.push_back(OnTruth(truth, "ilm", i, j, -0.3e-3));       // in the vitreous
    points.push_back(OnTruth(truth, "ilm", i, j, 0.5 * retina));  // mid-retina
    // 0.1 mm above sample 0: above the scan's window, which the scan did not see.
    const HeightMap& g = truth.geometric.at("ilm");
    points.push_back(g.origin + g.directions * Eigen::Vector2d(i, j) - 0.1e-3 * truth.z_M);
  }
  for (const Eigen::Vector3d& p : points) args += PointArg(p);
  const Outcome o = RunSclera(args);
  ASSERT_EQ(o.exit_code, 0) << o.err;
  const Json j = Json::parse(o.out);
  ASSERT_EQ(j["points"].size(), points.size());
  // The expected distances come from the truth surfaces themselves, so the ILM's tilt (the
  // distance along its normal is below the 0.3 mm vertical gap) is accounted for. Tolerance:
  // the graph search's error on the surfaces (a few 6.5 µm axial samples; up to 5 µm seen here)
  // and one 20 µm voxel.
  constexpr double kTolMm = 0.03;
  const std::set<std::string> posterior_labels = {"unknown", "vitreous", "retina", "choroid"};
  for (std::size_t k = 0; k < points.size(); ++k) {
    const Json& q = j["points"][k];
    const Eigen::Vector3d& p = points[k];
    const auto [ci, cj] = columns[k / 3];
    SCOPED_TRACE("column " + std::to_string(ci) + "," + std::to_string(cj) + ":" + PointArg(p));
    EXPECT_LT((Vec(q["point_mm"]) - p * 1e3).norm(), 1e-6);
    const Json& sd = q["signed_distance_mm"];
    for (const auto& item : sd.items()) {
      EXPECT_EQ(posterior_labels.count(item.key()), 1u) << item.key();  // labels of the model
    }
    ASSERT_TRUE(sd.contains("retina") && sd.contains("vitreous")) << sd;
    const double to_retina = sd["retina"].get<double>();
    switch (k % 3) {
      case 0: {
        const double expected = DistanceToTruth(truth, "ilm", p) * 1e3;
        EXPECT_GT(expected, 0.25);  // a tilt below 34°
        EXPECT_LE(expected, 0.3 + 1e-6);
        EXPECT_EQ(q["label"], "vitreous");
        EXPECT_NEAR(to_retina, expected, kTolMm);
        EXPECT_LT(sd["vitreous"].get<double>(), 0.0);
        break;
      }
      case 1: {
        const double expected =
            -std::min(DistanceToTruth(truth, "ilm", p), DistanceToTruth(truth, "rpe", p)) * 1e3;
        EXPECT_EQ(q["label"], "retina");
        EXPECT_LT(to_retina, 0.0);
        EXPECT_NEAR(to_retina, expected, kTolMm);
        break;
      }
      default:
        EXPECT_EQ(q["label"], "unknown");
        ASSERT_TRUE(sd.contains("unknown")) << sd;
        EXPECT_LT(sd["unknown"].get<double>(), 0.0);
        EXPECT_GT(to_retina, 0.0);
    }
  }
  // The one-line answer per point.
  const Outcome human =
      RunSclera("anatomy query " + EyeDir("posterior_tool").string() +
                PointArg(OnTruth(truth, "ilm", columns[0].first, columns[0].second, -0.3e-3)));
  ASSERT_EQ(human.exit_code, 0) << human.err;
  EXPECT_THAT(
      human.out,
      MatchesRegex("\\(.*\\) mm: vitreous; signed distance \\[mm\\]: .*retina \\+0\\.[23].*\n"));
}

// The anterior eye was recorded with optical-path depth and refraction at the cornea; its
// manifest says so, and the model must put the surfaces where the geometric truth has them.
// Below the cornea the image is stretched by the group indices (at this column the cornea's
// back appears 0.3 mm and the lens' front 1.1 mm deeper than they are): uncorrected, the point
// in the anterior chamber would read cornea and the capsule would be 1.2 mm too far.
TEST(Cli, AnatomyQueryCorrectsTheAnteriorEyesOptics) {
  const EyeTruth truth = LoadEyeTruth("anterior_tool");
  const HeightMap& cornea = truth.geometric.at("cornea_anterior");
  const int i = static_cast<int>(cornea.sizes[0] / 2), j = static_cast<int>(cornea.sizes[1] / 2);
  for (const char* label : {"cornea_anterior", "cornea_posterior", "lens_anterior"}) {
    ASSERT_TRUE(std::isfinite(truth.image.at(label).at(i, j))) << label;  // seen: no shadow
  }
  // Image depth beyond geometric depth at the lens' front: what an uncorrected model gets wrong.
  ASSERT_GT(truth.image.at("lens_anterior").at(i, j) - truth.geometric.at("lens_anterior").at(i, j),
            0.5e-3);
  const Eigen::Vector3d points[] = {
      OnTruth(truth, "cornea_anterior", i, j, -0.2e-3),  // air above the cornea
      OnTruth(truth, "cornea_anterior", i, j, 0.2e-3),   // in the cornea
      OnTruth(truth, "cornea_posterior", i, j, 0.1e-3),  // in the anterior chamber
      OnTruth(truth, "lens_anterior", i, j, -0.1e-3),    // just above the lens capsule
  };
  std::string args = "anatomy query " + EyeDir("anterior_tool").string() + " --json";
  for (const Eigen::Vector3d& p : points) args += PointArg(p);
  const Outcome o = RunSclera(args);
  ASSERT_EQ(o.exit_code, 0) << o.err;
  const Json q = Json::parse(o.out)["points"];
  ASSERT_EQ(q.size(), 4u);
  // Tolerance: a little more than one axial sample (23 µm of optical path) for the segmented
  // surfaces after the correction (up to 3 µm seen here).
  constexpr double kTolMm = 0.03;
  EXPECT_EQ(q[0]["label"], "air");
  EXPECT_EQ(q[1]["label"], "cornea");
  const double in_cornea = -std::min(DistanceToTruth(truth, "cornea_anterior", points[1]),
                                     DistanceToTruth(truth, "cornea_posterior", points[1]));
  EXPECT_NEAR(q[1]["signed_distance_mm"]["cornea"].get<double>(), in_cornea * 1e3, kTolMm);
  EXPECT_EQ(q[2]["label"], "aqueous");
  EXPECT_NEAR(q[2]["signed_distance_mm"]["cornea"].get<double>(),
              DistanceToTruth(truth, "cornea_posterior", points[2]) * 1e3, kTolMm);
  EXPECT_EQ(q[3]["label"], "aqueous");
  EXPECT_NEAR(q[3]["signed_distance_mm"]["capsule"].get<double>(),
              DistanceToTruth(truth, "lens_anterior", points[3]) * 1e3, kTolMm);
}

TEST(Cli, AnatomyQueryRejectsBadPoints) {
  const std::string eye = "anatomy query " + EyeDir("posterior_tool").string();
  const std::pair<std::string, std::string> cases[] = {
      {eye + " --point 1,2", "--point: got 2 values in '1,2'; expected 3 numbers x_mm,y_mm,z_mm"},
      {eye + " --point 1,2,x", "--point: 'x' is not a finite number; expected 3 numbers.*"},
      {eye + " --point 1,2,3,4", "--point: got 4 values in '1,2,3,4'; expected 3 numbers.*"},
      {eye + " --point nan,0,1", "--point: 'nan' is not a finite number.*"},
      {eye + " --point 0,0,1 --point 0,0", "--point: got 2 values in '0,0'.*"},
      {eye + " --json", ".*--point is required.*"},
      {eye + " --point 0,0,1 --tool nosuch", "--tool: tool 'nosuch': no such file.*forceps.*"},
      {eye + " --point 0,0,1 --tool forceps --shaft-diameter 0.3",
       "--tool and --shaft-diameter: give one of them, not both"},
  };
  for (const auto& [args, pattern] : cases) {
    const Outcome o = RunSclera(args);
    EXPECT_EQ(o.exit_code, 2) << args;
    EXPECT_THAT(o.err, MatchesRegex("sclera: " + pattern + "\n")) << args << "\n" << o.err;
    EXPECT_TRUE(o.out.empty()) << args;
  }
}

TEST(Cli, AnatomyBuildWritesTheModelFiles) {
  const std::filesystem::path dir = test::TempDir("cli_anatomy") / "model";
  const Outcome o = RunSclera("anatomy build " + EyeDir("posterior_tool").string() + " --out " +
                              dir.string() + " --json");
  ASSERT_EQ(o.exit_code, 0) << o.err;
  const Json j = Json::parse(o.out);
  EXPECT_EQ(j["kind"], "posterior");
  EXPECT_DOUBLE_EQ(j["resolution_um"].get<double>(), 20.0);  // the default
  const std::vector<std::string> labels = j["labels"].get<std::vector<std::string>>();
  for (const char* label : {"vitreous", "retina"}) {
    EXPECT_NE(std::find(labels.begin(), labels.end(), label), labels.end()) << label;
  }
  EXPECT_GT(j["leaves"].get<double>(), 0);
  EXPECT_GT(j["memory_bytes"].get<double>(), 0);
  EXPECT_GE(j["build_s"].get<double>(), 0);
  EXPECT_EQ(j["tool_occluder"], false);  // no --shaft-diameter: no tool looked for
  std::set<std::string> names;
  for (const Json& f : j["files"]) {
    const std::filesystem::path file = f.get<std::string>();
    EXPECT_EQ(file.parent_path(), dir) << file;
    EXPECT_TRUE(std::filesystem::is_regular_file(file)) << file;
    EXPECT_GT(std::filesystem::file_size(file), 0u) << file;
    names.insert(file.filename().string());
    const std::string head = Slurp(file).substr(0, 8);
    if (file.extension() == ".png") {
      EXPECT_EQ(head.substr(1, 3), "PNG") << file;
    }
    if (file.extension() == ".ply") {
      EXPECT_EQ(head.substr(0, 4), "ply\n") << file;
    }
  }
  for (const char* name : {"anatomy.bt", "anatomy.ot", "anatomy.ply", "labels_enface.png"}) {
    EXPECT_EQ(names.count(name), 1u) << name;
  }
  EXPECT_TRUE(std::any_of(names.begin(), names.end(), [](const std::string& n) {
    return n.starts_with("labels_bscan_") && n.ends_with(".png");
  }));
  const std::string ply = Slurp(dir / "anatomy.ply");
  EXPECT_THAT(ply.substr(0, ply.find("end_header")), HasSubstr("binary_little_endian"));
  // The one-line summary.
  const Outcome human = RunSclera("anatomy build " + EyeDir("posterior_tool").string() +
                                  " --resolution 40 --out " + (dir / "coarse").string());
  ASSERT_EQ(human.exit_code, 0) << human.err;
  EXPECT_THAT(human.out, MatchesRegex("posterior anatomy model \\(.*retina.*\\) at 40 um: [0-9]+ "
                                      "leaves, .* MB, built in .* s; written to .*\n"));
}

TEST(Cli, AnatomyBuildRejectsBadResolutions) {
  const std::filesystem::path out = test::TempDir("cli_anatomy_bad") / "model";
  const std::string build =
      "anatomy build " + EyeDir("posterior_tool").string() + " --out " + out.string();
  const std::pair<std::string, std::string> cases[] = {
      {build + " --resolution 0", "--resolution: 0 um is not in \\[5, 1000\\]"},
      {build + " --resolution=-1", "--resolution: -1 um is not in \\[5, 1000\\]"},
      {build + " --resolution 5000", "--resolution: 5000 um is not in \\[5, 1000\\]"},
      {build + " --resolution nan", "--resolution: nan um is not in \\[5, 1000\\]"},
      {build + " --resolution 1", "--resolution: 1 um is not in \\[5, 1000\\]"},
      {"anatomy build " + EyeDir("posterior_tool").string() + " --out /dev/null/x",
       "--out: /dev/null/x: cannot make this folder.*"},
      {build + " --shaft-diameter=-1", "--shaft-diameter: -1 mm is not a positive diameter"},
      {"anatomy build " + EyeDir("posterior_tool").string(), ".*--out is required.*"},
  };
  for (const auto& [args, pattern] : cases) {
    const Outcome o = RunSclera(args);
    EXPECT_EQ(o.exit_code, 2) << args;
    EXPECT_THAT(o.err, MatchesRegex("sclera: " + pattern + "\n")) << args << "\n" << o.err;
    EXPECT_TRUE(o.out.empty()) << args;
  }
  EXPECT_FALSE(std::filesystem::exists(out));  // nothing written
}

// The main job: the shipped subretinal task planned on the shipped posterior eye. The report's
// criteria hold; its trajectory ends back where it began, at rest, the plunger through its
// stroke; its times run on at 1 kHz.
TEST(Cli, PlanDryRunsTheShippedSubretinalTask) {
  const std::filesystem::path dir = test::TempDir("cli_plan") / "plan";
  const std::filesystem::path task = test::DataDir() / "tasks" / "subretinal_injection.yaml";
  const Outcome o = RunSclera("plan " + task.string() + " --out " + dir.string() + " --json");
  ASSERT_EQ(o.exit_code, 0) << o.err << o.out;
  EXPECT_THAT(o.err, HasSubstr("near field"));  // progress on stderr
  const Json j = Json::parse(o.out);
  EXPECT_EQ(j["status"], "planned");
  EXPECT_EQ(j["procedure"], "subretinal_injection");
  EXPECT_EQ(j["criteria"]["met"], true);
  EXPECT_LE(std::abs(j["criteria"]["depth_error_um"].get<double>()), 5.0);
  EXPECT_EQ(j["criteria"]["in_retina"], true);
  EXPECT_GT(j["criteria"]["end_face_rpe_clearance_um"].get<double>(), 0.0);
  EXPECT_EQ(j["reach"]["reachable"], j["reach"]["targets"]);
  std::vector<std::string> phases;
  for (const Json& p : j["phases"]) {
    phases.push_back(p["name"]);
    EXPECT_EQ(p["status"], "solved") << p["name"];
  }
  EXPECT_EQ(phases, (std::vector<std::string>{"approach", "near_field", "inject", "retract"}));
  EXPECT_EQ(j["plan"]["violations"].size(), 0u);
  // The near field's steps: at most 1 µm each at no more than 20 µm/s.
  EXPECT_LE(j["phases"][1]["max_tip_speed_mm_s"].get<double>(), 0.020 * (1 + 1e-6));
  std::set<std::string> names;
  for (const Json& f : j["files"])
    names.insert(std::filesystem::path(f.get<std::string>()).filename());
  // The final tip's close-up (the end face over the RPE) among them, and written.
  for (const char* name :
       {"trajectory.csv", "report.json", "plan_enface.png", "plan_tip.png", "anatomy.bt"}) {
    EXPECT_EQ(names.count(name), 1u) << name;
    EXPECT_GT(std::filesystem::file_size(dir / name), 0u) << name;
  }
  // B-scans through the target on the scan and through the target and incision on the globe.
  for (const std::string prefix : {"plan_bscan_", "globe_bscan_"}) {
    EXPECT_TRUE(std::any_of(names.begin(), names.end(), [&](const std::string& n) {
      return n.starts_with(prefix);
    })) << prefix;
  }
  // The CSV: one row per millisecond, d5 from 0 to the 0.2 mm stroke, d3 back where it began.
  std::string header;
  const std::vector<std::vector<double>> rows = test::ReadCsv(dir / "trajectory.csv", &header);
  EXPECT_EQ(header.substr(0, 48), "t_s,theta1_deg,theta2_deg,d3_mm,theta4_deg,d5_mm");
  ASSERT_GT(rows.size(), 1000u);
  EXPECT_EQ(static_cast<int>(rows.size()),
            j["plan"]["samples"].get<int>() - static_cast<int>(j["plan"]["segments"].size()) + 1);
  for (std::size_t k = 1; k < rows.size(); k += 997) {
    EXPECT_NEAR(rows[k][0] - rows[k - 1][0], 1e-3, 1e-6) << k;
  }
  EXPECT_DOUBLE_EQ(rows.front()[5], 0.0);
  EXPECT_NEAR(rows.back()[5], 0.2, 1e-9);
  EXPECT_NEAR(rows.back()[3], rows.front()[3], 1e-6);
  // The human summary names every phase and the criteria.
  const Outcome human = RunSclera("plan " + task.string() + " --out " + (dir / "again").string());
  ASSERT_EQ(human.exit_code, 0) << human.err;
  EXPECT_THAT(human.out, ContainsRegex("subretinal_injection on posterior: planned"));
  EXPECT_THAT(human.out, ContainsRegex("near_field .* solved"));
  EXPECT_THAT(human.out, ContainsRegex("criteria: depth error"));
}

// The shipped lens example on the shipped deep anterior eye: planned, every phase solved in
// order (insert, the layers, retract), the criteria in the report and met, the reach below the
// whole lens and the swept part of it ≥ 95 %, the CSV at 1 kHz back where it began.
TEST(Cli, PlanDryRunsTheShippedLensTask) {
  const std::filesystem::path dir = test::TempDir("cli_plan_lens") / "plan";
  const std::filesystem::path task = test::DataDir() / "tasks" / "lens_extraction.yaml";
  const Outcome o = RunSclera("plan " + task.string() + " --out " + dir.string() + " --json");
  ASSERT_EQ(o.exit_code, 0) << o.err << o.out;
  EXPECT_THAT(o.err, HasSubstr("layer"));  // progress on stderr
  const Json j = Json::parse(o.out);
  EXPECT_EQ(j["status"], "planned") << j["message"];
  EXPECT_EQ(j["procedure"], "lens_extraction");
  EXPECT_EQ(j["criteria"]["met"], true);
  EXPECT_GE(j["criteria"]["swept_fraction_of_reachable"].get<double>(), 0.95);
  EXPECT_GE(j["criteria"]["capsule_clearance_mm"].get<double>(),
            j["criteria"]["capsule_margin_mm"].get<double>());
  EXPECT_GT(j["lens"]["reachable_fraction"].get<double>(), 0.0);
  EXPECT_LT(j["lens"]["reachable_fraction"].get<double>(), 1.0);
  EXPECT_GE(j["lens"]["coverage"].get<double>(), 0.95);
  ASSERT_GE(j["phases"].size(), 3u);
  EXPECT_EQ(j["phases"].front()["name"], "insert");
  EXPECT_EQ(j["phases"].back()["name"], "retract");
  for (const Json& p : j["phases"]) {
    EXPECT_EQ(p["status"], "solved") << p["name"];
    const bool layer = p["name"].get<std::string>().starts_with("layer_");
    EXPECT_DOUBLE_EQ(p["aspiration_ml_min"].get<double>(), layer ? 25.0 : 0.0) << p["name"];
  }
  EXPECT_EQ(j["plan"]["violations"].size(), 0u);
  // The CSV: a row every millisecond (each segment's last sample at its end, at rest, at most a
  // microsecond beyond; the times printed to the microsecond), the arm back where it began.
  std::string header;
  const std::vector<std::vector<double>> rows = test::ReadCsv(dir / "trajectory.csv", &header);
  EXPECT_EQ(header.substr(0, 42), "t_s,theta1_deg,theta2_deg,d3_mm,theta4_deg");
  ASSERT_GT(rows.size(), 1000u);
  for (std::size_t k = 1; k < rows.size(); ++k) {
    const double dt = rows[k][0] - rows[k - 1][0];
    ASSERT_TRUE(dt > 0.0 && dt <= 1e-3 + 1e-5) << "row " << k << ": " << dt;
  }
  for (int c = 1; c <= 4; ++c) EXPECT_NEAR(rows.back()[c], rows.front()[c], 1e-6) << c;
}

TEST(Cli, PlanRejectsBadTasksAndEyes) {
  const std::filesystem::path dir = test::TempDir("cli_plan_bad");
  const std::filesystem::path task = test::DataDir() / "tasks" / "subretinal_injection.yaml";
  // A task file with an unknown key: its file, line and column.
  std::string text = Slurp(task);
  text.replace(text.find("margins:"), 8, "margin:");
  std::ofstream(dir / "bad.yaml") << std::regex_replace(text, std::regex(R"(\.\./)"),
                                                        (test::DataDir() / "").string());
  const Outcome a =
      RunSclera("plan " + (dir / "bad.yaml").string() + " --out " + (dir / "out").string());
  EXPECT_EQ(a.exit_code, 2);
  EXPECT_THAT(a.err, ContainsRegex(R"(bad\.yaml:[0-9]+:[0-9]+: margin: unknown)")) << a.err;
  // An anterior eye for a posterior procedure.
  const Outcome b =
      RunSclera("plan " + task.string() + " --eye " + EyeDir("anterior_tool").string() + " --out " +
                (dir / "out2").string());
  EXPECT_EQ(b.exit_code, 2);
  EXPECT_THAT(b.err, HasSubstr("subretinal_injection needs a posterior eye; this one is anterior"));
  const Outcome c = RunSclera("plan " + task.string() + " --out");
  EXPECT_EQ(c.exit_code, 2);
}

// `sclera hw step`: the simulated robot's step response at 1 kHz, as the paper recorded it.
TEST(Cli, HwStepRecordsAStepAt1kHz) {
  const std::filesystem::path dir = test::TempDir("cli_hw_step");
  const std::filesystem::path csv = dir / "theta1.csv";
  const Outcome o =
      RunSclera("hw step --joint theta1 --amplitude '0.1 deg' --out " + csv.string() + " --json");
  ASSERT_EQ(o.exit_code, 0) << o.err;
  const Json j = Json::parse(o.out);
  EXPECT_EQ(j["joint"], "theta1");
  EXPECT_EQ(j["unit"], "deg");
  EXPECT_EQ(j["rows"], 1000);
  EXPECT_FALSE(j["saturated"].get<bool>());
  // The paper's 37.5 Hz, within 10 %.
  EXPECT_NEAR(j["bandwidth_hz"].get<double>(), 37.5, 3.75);

  std::ifstream in(csv);
  std::string header;
  std::getline(in, header);
  EXPECT_EQ(header, "t_s,command,measured");
  std::vector<std::array<double, 3>> rows;
  for (std::string line; std::getline(in, line);) {
    std::array<double, 3> r{};
    char c1 = 0, c2 = 0;
    std::istringstream(line) >> r[0] >> c1 >> r[1] >> c2 >> r[2];
    ASSERT_EQ(c1, ',');
    ASSERT_EQ(c2, ',');
    rows.push_back(r);
  }
  ASSERT_EQ(rows.size(), 1000u);
  const double count = 0.0054;  // θ1's printed resolution [deg]
  for (std::size_t k = 0; k < rows.size(); ++k) {
    ASSERT_NEAR(rows[k][0], 1e-3 * static_cast<double>(k), 1e-9);  // 1 kHz
    // Readings sit on the encoder's count grid.
    ASSERT_NEAR(rows[k][2] / count, std::round(rows[k][2] / count), 1e-3) << k;
  }
  // The command steps once by 0.1° (to the count); the measurement starts with it and follows
  // it without overshoot, settling within a count.
  const double before = rows.front()[1], after = rows.back()[1];
  EXPECT_NEAR(after - before, 0.1, count);
  int steps = 0;
  for (std::size_t k = 1; k < rows.size(); ++k) steps += rows[k][1] != rows[k - 1][1];
  EXPECT_EQ(steps, 1);
  EXPECT_EQ(rows.front()[2], before);
  for (std::size_t k = 1; k < rows.size(); ++k) {
    ASSERT_GE(rows[k][2], rows[k - 1][2] - 1e-9) << k;
    ASSERT_LE(rows[k][2], after + count) << k;
  }
  EXPECT_NEAR(rows.back()[2], after, count);
  // 63 % of the way after a few tens of milliseconds (a 37.5 Hz loop), not at once.
  const std::size_t step_row = static_cast<std::size_t>(
      std::find_if(rows.begin(), rows.end(), [&](const auto& r) { return r[1] != before; }) -
      rows.begin());
  EXPECT_EQ(rows[step_row][2], before);
  const double at_5ms = (rows[step_row + 5][2] - before) / (after - before);
  EXPECT_GT(at_5ms, 0.2);
  EXPECT_LT(at_5ms, 0.9);

  // The human summary is one line naming the joint and the bandwidth.
  const Outcome h = RunSclera(
      "hw step --joint d3 --amplitude '0.05 mm' --duration '500 ms' "
      "--seed 3 --out " +
      (dir / "d3.csv").string());
  ASSERT_EQ(h.exit_code, 0) << h.err;
  EXPECT_THAT(h.out,
              ContainsRegex(R"(^d3: 0\.0[45][0-9]* mm step .*500 rows at 1 kHz .*)"
                            R"(closed-loop bandwidth 1[2-4]\.[0-9] Hz \(robot file 13 Hz\))"));
  EXPECT_EQ(std::count(h.out.begin(), h.out.end(), '\n'), 1);
  EXPECT_EQ(h.out.back(), '\n');
  EXPECT_EQ(Slurp(dir / "d3.csv").substr(0, 21), "t_s,command,measured\n");
}

TEST(Cli, HwStepRejectsBadJointsAndAmplitudes) {
  const std::string out = " --out " + (test::TempDir("cli_hw_bad") / "x.csv").string();
  const Outcome joint = RunSclera("hw step --joint elbow --amplitude '1 deg'" + out);
  EXPECT_EQ(joint.exit_code, 2);
  EXPECT_THAT(joint.err, HasSubstr("--joint: 'elbow' is not a joint that can be stepped; "
                                   "expected theta1, theta2, d3 or theta4"));
  const Outcome unit = RunSclera("hw step --joint d3 --amplitude '1 deg'" + out);
  EXPECT_EQ(unit.exit_code, 2);
  EXPECT_THAT(unit.err, HasSubstr("--amplitude: '1 deg' is an angle"));
  EXPECT_THAT(unit.err, HasSubstr("expected a length"));
  const Outcome bare = RunSclera("hw step --joint theta2 --amplitude 1" + out);
  EXPECT_EQ(bare.exit_code, 2);
  EXPECT_THAT(bare.err, HasSubstr("expected an angle"));
  const Outcome range = RunSclera("hw step --joint theta1 --amplitude '40 deg'" + out);
  EXPECT_EQ(range.exit_code, 2);
  EXPECT_THAT(range.err, HasSubstr("outside its limits [-70, 0] deg"));
  const Outcome tiny = RunSclera("hw step --joint theta1 --amplitude '0.001 deg'" + out);
  EXPECT_EQ(tiny.exit_code, 2);
  EXPECT_THAT(tiny.err, HasSubstr("less than one encoder count"));
  const Outcome missing = RunSclera("hw step --amplitude '1 deg'" + out);
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_THAT(missing.err, HasSubstr("--joint"));
}

// A record written as a run writes it (known samples: d3 commanded at 1 mm/s, measured 2 µm
// behind), read back through the command: its summary, its JSON and its export.
TEST(Cli, RecordShowAndExportReadARunRecord) {
  const std::filesystem::path dir = test::TempDir("cli_record");
  const std::filesystem::path file = dir / "run.sqlite";
  {
    RunInfo info;
    info.task = "data/tasks/subretinal_injection.yaml";
    info.calibration = "nominal";
    RunRecorder recorder(file, info);
    for (int k = 0; k < 1500; ++k) {
      RecordSample s;
      s.t = 1e-3 * k;
      s.command[2] = 1e-3 * s.t;
      s.measured[2] = s.command[2] - 2e-6;
      recorder.Push(s);
    }
    recorder.PushEvent(1.2, "fault", "tracking error 61 um on d3");
    recorder.Finish("aborted", "tracking error");
  }
  const Outcome show = RunSclera("record show " + file.string());
  EXPECT_EQ(show.exit_code, 0) << show.err;
  EXPECT_THAT(show.out, HasSubstr("aborted (tracking error)"));
  EXPECT_THAT(show.out, HasSubstr("1500 samples over 1.499 s"));
  EXPECT_THAT(show.out, HasSubstr("integrity ok"));
  EXPECT_THAT(show.out, HasSubstr("fault  tracking error 61 um on d3"));

  const Outcome json = RunSclera("record show " + file.string() + " --json");
  ASSERT_EQ(json.exit_code, 0) << json.err;
  const Json j = Json::parse(json.out);
  EXPECT_EQ(j["outcome"], "aborted");
  EXPECT_EQ(j["samples"], 1500);
  EXPECT_NEAR(j["largest_step_ms"].get<double>(), 1.0, 1e-9);
  EXPECT_NEAR(j["max_tracking_error"]["d3_mm"].get<double>(), 2e-3, 1e-12);
  ASSERT_EQ(j["events"].size(), 1u);
  EXPECT_EQ(j["events"][0]["kind"], "fault");

  const Outcome exported =
      RunSclera("record export " + file.string() + " --csv " + (dir / "csv").string());
  EXPECT_EQ(exported.exit_code, 0) << exported.err;
  std::istringstream csv(Slurp(dir / "csv" / "samples.csv"));
  std::string header, row;
  std::getline(csv, header);
  EXPECT_THAT(header, HasSubstr("d3_cmd_mm,d3_meas_mm"));
  int rows = 0;
  while (std::getline(csv, row)) ++rows;
  EXPECT_EQ(rows, 1500);
  EXPECT_THAT(Slurp(dir / "csv" / "run.csv"), HasSubstr("outcome,aborted"));

  const Outcome missing = RunSclera("record show " + (dir / "none.sqlite").string());
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_THAT(missing.err, HasSubstr("no such run record"));
  std::ofstream(dir / "bad.sqlite") << "not a database\n";
  const Outcome bad = RunSclera("record show " + (dir / "bad.sqlite").string());
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_THAT(bad.err, HasSubstr("bad.sqlite"));
  const Outcome no_dir = RunSclera("record export " + file.string());
  EXPECT_EQ(no_dir.exit_code, 2);
  EXPECT_THAT(no_dir.err, HasSubstr("--csv"));
}

// The README's main job: the shipped subretinal task planned and run on the simulated robot, as
// fast as it goes; then with faults; then killed with SIGKILL in the middle of a real-time run.
TEST(Cli, RunExecutesTheShippedSubretinalTaskOnTheSimulatedRobot) {
  const std::filesystem::path dir = test::TempDir("cli_run");
  const std::string task = (test::DataDir() / "tasks" / "subretinal_injection.yaml").string();
  const Outcome run =
      RunSclera("run " + task + " --pace fast --json --out " + (dir / "ok").string());
  ASSERT_EQ(run.exit_code, 0) << run.err;
  const Json j = Json::parse(run.out);
  EXPECT_EQ(j["status"], "completed");
  EXPECT_EQ(j["record"], "run.sqlite");
  EXPECT_TRUE(j["reason"].is_null());
  EXPECT_LE(j["max_tracking_error_um"].get<double>(), 50.0);
  EXPECT_TRUE(j["faults"].empty());
  EXPECT_NEAR(j["duration_s"].get<double>(), j["planned_duration_s"].get<double>(), 0.5);
  EXPECT_THAT(run.err, HasSubstr("executing"));
  const RunRecordSummary record = ReadRunRecord(dir / "ok" / "run.sqlite");
  EXPECT_EQ(record.integrity, "ok");
  EXPECT_EQ(record.run.outcome, "completed");
  EXPECT_EQ(record.samples, j["cycles"].get<std::int64_t>());
  EXPECT_NEAR(record.largest_step, 1e-3, 1e-9);
  for (const char* f :
       {"joints.png", "tip_error.png", "run.json", "trajectory.csv", "report.json"}) {
    EXPECT_TRUE(std::filesystem::exists(dir / "ok" / f)) << f;
  }

  const Outcome faulty =
      RunSclera("run " + task + " --pace fast --json --inject encoder_jump:theta1@30 --out " +
                (dir / "fault").string());
  EXPECT_EQ(faulty.exit_code, 6) << faulty.err;
  const Json f = Json::parse(faulty.out);
  EXPECT_EQ(f["status"], "aborted");
  ASSERT_EQ(f["faults"].size(), 1u);
  EXPECT_EQ(f["faults"][0]["kind"], "encoder_jump");
  EXPECT_EQ(f["faults"][0]["joint"], "theta1");
  EXPECT_LE(f["faults"][0]["detected_after_ms"].get<double>(), 3.0);
  EXPECT_THAT(f["faults"][0]["reaction"].get<std::string>(), HasSubstr("retracted"));
  EXPECT_TRUE(f["retracted"].get<bool>());
  EXPECT_TRUE(f["undetected_faults"].empty());

  // Bad options and values, each its own message and exit 2.
  const std::string out = " --out " + (dir / "bad").string();
  const Outcome inject = RunSclera("run " + task + " --inject heartbeat_stop:elbow@1" + out);
  EXPECT_EQ(inject.exit_code, 2);
  EXPECT_THAT(inject.err, HasSubstr("'elbow' is not a joint"));
  const Outcome hw = RunSclera("run " + task + " --hw ethercat" + out);
  EXPECT_EQ(hw.exit_code, 2);
  EXPECT_THAT(hw.err, HasSubstr("--hw: 'ethercat'"));
  const Outcome pace = RunSclera("run " + task + " --pace slow" + out);
  EXPECT_EQ(pace.exit_code, 2);
  EXPECT_THAT(pace.err, HasSubstr("expected realtime or fast"));
  const Outcome again = RunSclera("run " + task + " --pace fast --out " + (dir / "ok").string());
  EXPECT_EQ(again.exit_code, 2);
  EXPECT_THAT(again.err, HasSubstr("never overwritten"));
}

// Starts `sclera run` of the shipped subretinal task in real time as a child process, its
// output in `out_dir`, its standard output into `stdout_file`; then waits until its record
// holds `samples` samples (planning comes first). Returns the child, or -1 when the run did
// not get going within 30 s.
pid_t StartRealTimeRun(const std::filesystem::path& out_dir,
                       const std::filesystem::path& stdout_file, std::int64_t samples,
                       std::int64_t* seen) {
  const std::string task = (test::DataDir() / "tasks" / "subretinal_injection.yaml").string();
  const pid_t child = ::fork();
  if (child < 0) return -1;
  if (child == 0) {
    ::freopen(stdout_file.c_str(), "w", stdout);
    ::freopen("/dev/null", "w", stderr);
    ::execl(SCLERA_BINARY, SCLERA_BINARY, "run", task.c_str(), "--json", "--out", out_dir.c_str(),
            static_cast<char*>(nullptr));
    ::_exit(127);
  }
  const std::filesystem::path file = out_dir / "run.sqlite";
  *seen = 0;
  for (int i = 0; i < 300 && *seen < samples; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    if (!std::filesystem::exists(file)) continue;
    try {
      *seen = ReadRunRecord(file).samples;
    } catch (const std::exception&) {
      // created but not yet written: try again
    }
  }
  return child;
}

TEST(Cli, ARunKilledWithSigkillLeavesASoundRecord) {
  const std::filesystem::path dir = test::TempDir("cli_run_kill");
  const std::filesystem::path file = dir / "run" / "run.sqlite";
  std::int64_t seen = 0;
  const pid_t child = StartRealTimeRun(dir / "run", "/dev/null", 1500, &seen);
  ASSERT_GE(child, 0);
  ASSERT_EQ(::kill(child, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFSIGNALED(status));
  ASSERT_GE(seen, 1500) << "the run did not get going";
  const RunRecordSummary r = ReadRunRecord(file);
  EXPECT_EQ(r.integrity, "ok");
  EXPECT_EQ(r.run.outcome, "running");  // it never ended
  EXPECT_GE(r.samples, seen);           // every batch committed before the kill is there
  EXPECT_NEAR(r.first_t, 0.0, 1e-12);
  EXPECT_NEAR(r.largest_step, 1e-3, 1e-9);  // no gap
  EXPECT_NEAR(r.last_t - r.first_t, 1e-3 * static_cast<double>(r.samples - 1), 1e-9);
  const Outcome show = RunSclera("record show " + file.string() + " --json");
  EXPECT_EQ(show.exit_code, 0);
}

// The operator's signals reach a real-time run: SIGUSR1 pauses it, SIGUSR2 resumes it, SIGTERM
// aborts it, which stops and retracts along the tool axis (exit 6, the abort in run.json and the
// pause and resume among the record's events).
TEST(Cli, TheOperatorPausesResumesAndAbortsARunBySignals) {
  const std::filesystem::path dir = test::TempDir("cli_run_signals");
  const std::filesystem::path file = dir / "run" / "run.sqlite";
  std::int64_t seen = 0;
  const pid_t child = StartRealTimeRun(dir / "run", dir / "out.json", 500, &seen);
  ASSERT_GE(child, 0);
  ASSERT_GE(seen, 500) << "the run did not get going";
  ASSERT_EQ(::kill(child, SIGUSR1), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  ASSERT_EQ(::kill(child, SIGUSR2), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  ASSERT_EQ(::kill(child, SIGTERM), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 6);
  const Json j = Json::parse(Slurp(dir / "out.json"));
  EXPECT_EQ(j["status"], "aborted");
  ASSERT_EQ(j["faults"].size(), 1u);
  EXPECT_EQ(j["faults"][0]["kind"], "operator_abort");
  EXPECT_TRUE(j["retracted"].get<bool>());
  const RunRecordSummary r = ReadRunRecord(file);
  EXPECT_EQ(r.integrity, "ok");
  EXPECT_EQ(r.run.outcome, "aborted");
  std::vector<std::string> kinds;
  for (const RecordEvent& e : r.events) kinds.push_back(e.kind);
  EXPECT_THAT(kinds, ::testing::IsSupersetOf({"pause", "resume", "fault", "stop", "retracted"}));
}

}  // namespace
}  // namespace sclera
