#include "tasks/task_file.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iterator>
#include <numbers>
#include <regex>
#include <string>

#include <gtest/gtest.h>

#include "geometry/io/yaml_reader.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3, kUm = 1e-6, kDeg = std::numbers::pi / 180.0;
const std::filesystem::path kTasks = test::DataDir() / "tasks";

std::string Read(const std::filesystem::path& file) {
  std::ifstream in(file);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// The shipped subretinal example with `from` replaced by `to` (which must occur).
std::string Edited(const std::string& from, const std::string& to,
                   const std::string& example = "subretinal_injection.yaml") {
  std::string text = Read(kTasks / example);
  const std::size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

// The problems a task text gives (empty when it is valid).
std::vector<std::string> Problems(const std::string& text,
                                  std::span<const std::string> planners = {}) {
  try {
    (void)ParseTaskFile(text, "bad.yaml", kTasks, planners);
  } catch (const SchemaError& e) {
    return e.problems();
  }
  return {};
}

// Exactly one problem, matching `pattern`.
void ExpectOne(const std::string& text, const std::string& pattern) {
  const std::vector<std::string> problems = Problems(text);
  ASSERT_EQ(problems.size(), 1u) << (problems.empty() ? "no problem" : problems[0]);
  EXPECT_TRUE(std::regex_search(problems[0], std::regex(pattern))) << problems[0];
}

TEST(TaskFile, ReadsTheShippedSubretinalInjection) {
  const TaskSpec t = LoadTaskFile(kTasks / "subretinal_injection.yaml");
  EXPECT_EQ(t.procedure, Procedure::kSubretinalInjection);
  EXPECT_TRUE(std::filesystem::exists(t.eye / "eye.yaml"));
  EXPECT_EQ(t.robot.filename(), "iriss2.yaml");
  EXPECT_EQ(t.arm, "right");
  EXPECT_FALSE(t.calibration.has_value());  // nominal
  EXPECT_EQ(t.incision.site, IncisionSite::kParsPlana);
  EXPECT_DOUBLE_EQ(t.incision.azimuth, 180 * kDeg);
  EXPECT_DOUBLE_EQ(t.incision.from_limbus, 3.5 * kMm);
  EXPECT_DOUBLE_EQ(t.margins[static_cast<int>(Tissue::kLens)], 0.5 * kMm);
  // Not in the file: the procedure's default.
  EXPECT_DOUBLE_EQ(
      t.margins[static_cast<int>(Tissue::kIris)],
      DefaultMargins(Procedure::kSubretinalInjection)[static_cast<int>(Tissue::kIris)]);
  EXPECT_DOUBLE_EQ(t.speeds.work, 20 * kUm);
  EXPECT_DOUBLE_EQ(t.planner.rcm_bound, 0.1 * kMm);
  ASSERT_TRUE(t.subretinal_injection.has_value());
  const SubretinalInjectionSpec& s = *t.subretinal_injection;
  ASSERT_TRUE(s.target_en_face.has_value());
  EXPECT_FALSE(s.target_M.has_value());
  EXPECT_DOUBLE_EQ(s.target_en_face->x(), 0.2 * kMm);
  EXPECT_DOUBLE_EQ(s.target_en_face->y(), -0.1 * kMm);
  EXPECT_DOUBLE_EQ(s.above_rpe, 10 * kUm);
  EXPECT_DOUBLE_EQ(s.step, 1 * kUm);
  EXPECT_DOUBLE_EQ(s.stroke, 0.2 * kMm);
  EXPECT_DOUBLE_EQ(s.injection_speed, 0.05 * kMm);
  EXPECT_DOUBLE_EQ(s.hold, 10.0);
  EXPECT_FALSE(t.lens_extraction.has_value());
}

TEST(TaskFile, ReadsTheShippedLensExtraction) {
  const TaskSpec t = LoadTaskFile(kTasks / "lens_extraction.yaml");
  EXPECT_EQ(t.procedure, Procedure::kLensExtraction);
  EXPECT_EQ(t.incision.site, IncisionSite::kLimbus);
  EXPECT_DOUBLE_EQ(t.margins[static_cast<int>(Tissue::kCapsule)], 0.2 * kMm);
  EXPECT_DOUBLE_EQ(t.margins[static_cast<int>(Tissue::kLens)], 0.0);  // what is swept
  ASSERT_TRUE(t.lens_extraction.has_value());
  const LensExtractionSpec& l = *t.lens_extraction;
  EXPECT_DOUBLE_EQ(l.capsulorhexis_radius, 2.5 * kMm);
  EXPECT_EQ(l.pattern, SweepPattern::kSpiral);
  EXPECT_DOUBLE_EQ(l.layer_thickness, 0.5 * kMm);
  EXPECT_DOUBLE_EQ(l.track_spacing, 1 * kMm);
  EXPECT_DOUBLE_EQ(l.aspiration_idle, 0.0);
  EXPECT_DOUBLE_EQ(l.aspiration_sweep, 25e-6 / 60.0);  // 25 mL/min in m³/s
}

TEST(TaskFile, AnUnknownKeyIsNamedAtItsLine) {
  // Line 15 of the example is "  from_limbus: 3.5 mm"; a misspelt key after it.
  ExpectOne(
      Edited("  from_limbus: 3.5 mm\n", "  from_limbus: 3.5 mm\n  form_limbus: 3 mm\n"),
      R"(^bad\.yaml:17:3: incision\.form_limbus: unknown field \(expected one of: site, azimuth, from_limbus\))");
}

TEST(TaskFile, AMissingFieldIsNamed) {
  ExpectOne(Edited("arm: right\n", ""), R"(^bad\.yaml:\d+:\d+: arm: missing field)");
  // `calibration: nominal` must be said, not assumed.
  ExpectOne(
      Edited(
          "calibration: nominal            # or a calibration file from `sclera calibrate --out`\n",
          ""),
      R"(calibration: missing field)");
}

TEST(TaskFile, AMissingOrWrongUnitSaysWhatWasExpected) {
  ExpectOne(Edited("from_limbus: 3.5 mm", "from_limbus: 3.5"),
            R"(^bad\.yaml:16:16: incision\.from_limbus: .*expected a length \(m, mm, um, nm\))");
  ExpectOne(Edited("azimuth: 180 deg", "azimuth: 180 mm"), R"(incision\.azimuth: .*an angle)");
  ExpectOne(Edited("work: 20 um/s", "work: 20 um"), R"(speeds\.work: .*a linear speed)");
  ExpectOne(Edited("hold: 10 s", "hold: 10 Hz"),
            R"(subretinal_injection\.injection\.hold: .*a time)");
}

TEST(TaskFile, AValueOutOfRangeSaysTheRange) {
  ExpectOne(Edited("from_limbus: 3.5 mm", "from_limbus: 9 mm"),
            R"(incision\.from_limbus: is 9 mm, expected 2 mm to 6 mm)");
  ExpectOne(Edited("step: 1 um", "step: 0 um"),
            R"(subretinal_injection\.step: is 0 um, expected 0\.1 um to 50 um)");
  ExpectOne(Edited("lens: 0.5 mm", "lens: -0.5 mm"),
            R"(margins\.lens: is -0\.5 mm, expected 0 mm to 2 mm)");
  // Faster than the insertion joint can go (the robot file's d3 limit, 15.36 mm/s).
  ExpectOne(
      Edited("approach: 1 mm/s", "approach: 20 mm/s"),
      R"(speeds\.approach: is 20 mm/s, expected more than 0 and at most 15\.36 mm/s \(the insertion joint.s speed limit\))");
  // More than the tool's d5 travel (5 mm).
  ExpectOne(
      Edited("stroke: 0.2 mm", "stroke: 6 mm"),
      R"(injection\.stroke: is 6 mm, expected more than 0 and at most 5 mm \(the tool's d5 travel\))");
  ExpectOne(
      Edited("capsulorhexis_radius: 2.5 mm", "capsulorhexis_radius: 6 mm", "lens_extraction.yaml"),
      R"(capsulorhexis_radius: is 6 mm, expected 1 mm to 4\.5 mm)");
}

TEST(TaskFile, AFileThatDoesNotExistOrDoesNotFitIsNamed) {
  ExpectOne(Edited("tool: ../tools/nanocannula_48g.yaml", "tool: ../tools/nanocannula_49g.yaml"),
            R"(^bad\.yaml:12:7: tool: '\.\./tools/nanocannula_49g\.yaml' does not exist)");
  ExpectOne(Edited("eye: ../eyes/posterior", "eye: ../eyes/no_such_eye"),
            R"(eye: .* does not exist)");
  ExpectOne(Edited("arm: right", "arm: middle"),
            R"(arm: 'middle' is not an arm of iriss2\.yaml \(it has: left, right\))");
  // The I/A handpiece aspirates; it cannot inject.
  ExpectOne(Edited("tool: ../tools/nanocannula_48g.yaml", "tool: ../tools/ia_handpiece.yaml"),
            R"(tool: 'ia_handpiece' does not inject)");
  ExpectOne(Edited("eye: ../eyes/posterior", "eye: ../eyes/anterior_tool"),
            R"(eye: is an anterior eye; subretinal_injection needs a posterior one)");
  ExpectOne(Edited("calibration: nominal", "calibration: ../robots/iriss2.yaml"),
            R"(calibration: is not a valid calibration file)");
}

TEST(TaskFile, TheProceduresOwnFieldsAndChoicesAreChecked) {
  // The other procedure's block: not allowed here, and this one's is then missing.
  const std::vector<std::string> swapped =
      Problems(Edited("subretinal_injection:\n", "lens_extraction:\n"));
  ASSERT_EQ(swapped.size(), 2u);
  EXPECT_TRUE(std::regex_search(swapped[0], std::regex(R"(lens_extraction: unknown field)")))
      << swapped[0];
  EXPECT_TRUE(std::regex_search(swapped[1], std::regex(R"(subretinal_injection: missing field)")))
      << swapped[1];
  ExpectOne(Edited("target: {en_face: [0.2 mm, -0.1 mm]}",
                   "target: {en_face: [0.2 mm, -0.1 mm], point: [0 mm, 0 mm, 1 mm]}"),
            R"(subretinal_injection\.target: needs exactly one of en_face)");
  ExpectOne(Edited("  site: pars_plana\n  azimuth: 180 deg              # about the optical axis, "
                   "from +x_M toward +y_M\n  from_limbus: 3.5 mm",
                   "  site: limbus\n  azimuth: 180 deg\n  from_limbus: 0.5 mm"),
            R"(incision\.site: is limbus; subretinal injection enters through the sclera)");
  ExpectOne(Edited("pattern: spiral ", "pattern: zigzag ", "lens_extraction.yaml"),
            R"(lens_extraction\.pattern: .*spiral, raster)");
  ExpectOne(Edited("procedure: subretinal_injection", "procedure: vitrectomy"),
            R"(procedure: .*lens_extraction, subretinal_injection)");
  const std::vector<std::string> planners = {"RRTConnect", "KPIECE1"};
  const std::vector<std::string> p =
      Problems(Edited("name: RRTConnect", "name: RRTConect"), planners);
  ASSERT_EQ(p.size(), 1u);
  EXPECT_TRUE(std::regex_search(
      p[0],
      std::regex(
          R"(planner\.name: 'RRTConect' is not an OMPL geometric planner \(one of: RRTConnect, KPIECE1\))")))
      << p[0];
}

TEST(TaskFile, EveryProblemIsReportedAtOnceInFileOrder) {
  std::string text = Edited("arm: right", "arm: middle");
  text.replace(text.find("from_limbus: 3.5 mm"), 19, "from_limbus: 3.5");
  text.replace(text.find("step: 1 um"), 10, "step: 1 um\n  stpe: 2 um");
  const std::vector<std::string> problems = Problems(text);
  ASSERT_EQ(problems.size(), 3u);
  EXPECT_TRUE(std::regex_search(problems[0], std::regex(R"(arm: 'middle')"))) << problems[0];
  EXPECT_TRUE(std::regex_search(problems[1], std::regex(R"(incision\.from_limbus)")))
      << problems[1];
  EXPECT_TRUE(
      std::regex_search(problems[2], std::regex(R"(subretinal_injection\.stpe: unknown field)")))
      << problems[2];
}

TEST(TaskFile, TheShippedTasksInjectNoFault) {
  EXPECT_TRUE(LoadTaskFile(kTasks / "subretinal_injection.yaml").faults.empty());
  EXPECT_TRUE(LoadTaskFile(kTasks / "lens_extraction.yaml").faults.empty());
}

TEST(TaskFile, ReadsTheFaultsToInject) {
  const TaskSpec t = ParseTaskFile(Read(kTasks / "subretinal_injection.yaml") +
                                       "faults:\n"
                                       "  - {kind: drive_loss, joint: theta2, at: 2.5 s}\n"
                                       "  - kind: encoder_jump\n"
                                       "    joint: d3\n"
                                       "    at: 1500 ms\n"
                                       "    magnitude: 0.05 mm\n"
                                       "  - {kind: encoder_jump, joint: theta1, at: 0 s, "
                                       "magnitude: -2 deg}\n"
                                       "  - {kind: latency_spike, joint: bus, at: 2 s, magnitude: "
                                       "8 ms}\n"
                                       "  - {kind: latency_spike, joint: bus, at: 2 s}\n"
                                       "  - {kind: stage_fault, joint: stage, at: 3 s}\n"
                                       "  - {kind: heartbeat_stop, joint: d5, at: 1 min}\n",
                                   "faults.yaml", kTasks);
  ASSERT_EQ(t.faults.size(), 7u);  // in file order, not sorted
  EXPECT_EQ(t.faults[0], (FaultSpec{FaultKind::kDriveLoss, 1, 2.5, std::nullopt}));
  EXPECT_EQ(t.faults[1].kind, FaultKind::kEncoderJump);
  EXPECT_EQ(t.faults[1].target, 2);
  EXPECT_DOUBLE_EQ(t.faults[1].t, 1.5);
  ASSERT_TRUE(t.faults[1].magnitude.has_value());
  EXPECT_DOUBLE_EQ(*t.faults[1].magnitude, 0.05 * kMm);
  EXPECT_EQ(t.faults[2].target, 0);
  EXPECT_DOUBLE_EQ(*t.faults[2].magnitude, -2 * kDeg);
  EXPECT_EQ(t.faults[3].target, FaultSpec::kBusTarget);
  EXPECT_DOUBLE_EQ(*t.faults[3].magnitude, 8e-3);
  EXPECT_FALSE(t.faults[4].magnitude.has_value());  // the simulator's default
  EXPECT_EQ(t.faults[5],
            (FaultSpec{FaultKind::kStageFault, FaultSpec::kStageTarget, 3.0, std::nullopt}));
  EXPECT_EQ(t.faults[6], (FaultSpec{FaultKind::kHeartbeatStop, 4, 60.0, std::nullopt}));
  // An empty list is no fault.
  EXPECT_TRUE(ParseTaskFile(Read(kTasks / "subretinal_injection.yaml") + "faults: []\n",
                            "faults.yaml", kTasks)
                  .faults.empty());
}

TEST(TaskFile, EachBadFaultIsNamedAtItsLineAndColumn) {
  const std::string base = Read(kTasks / "subretinal_injection.yaml");
  ASSERT_EQ(base.back(), '\n');
  const int first = static_cast<int>(std::count(base.begin(), base.end(), '\n')) + 2;
  // Each line, the text the problem points at (its column is where that text starts), and
  // what the problem says.
  struct Bad {
    std::string line, at, problem;
  };
  const std::vector<Bad> bad = {
      {"  - {kind: drive_loss, joint: elbow, at: 1 s}", "elbow",
       R"(faults\[0\]\.joint: 'elbow' is not a joint; expected theta1, theta2, d3, theta4 or d5$)"},
      {"  - {kind: stage_fault, joint: d3, at: 1 s}", "d3",
       R"(faults\[1\]\.joint: 'd3' is not the stage; stage_fault acts on the XYZ stage: )"
       R"(expected stage$)"},
      {"  - {kind: latency_spike, joint: theta1, at: 1 s}", "theta1",
       R"(faults\[2\]\.joint: 'theta1' is not the bus)"},
      {"  - {kind: heartbeat_stop, joint: theta1, at: -1 s}", "-1 s",
       R"(faults\[3\]\.at: is -1 s, expected a time from the start of execution, at least 0 s$)"},
      {"  - {kind: heartbeat_stop, joint: theta1, at: 2}", "2}",
       R"(faults\[4\]\.at: .*expected a time \(s, ms, us, min\))"},
      {"  - {kind: encoder_jump, joint: d3, at: 1 s, magnitude: 5 deg}", "5 deg",
       R"(faults\[5\]\.magnitude: .*is an angle .*expected a length \(m, mm, um, nm\)$)"},
      {"  - {kind: encoder_jump, joint: theta2, at: 1 s, magnitude: 0 deg}", "0 deg",
       R"(faults\[6\]\.magnitude: is 0 deg, expected a nonzero jump of at most 360 deg )"
       R"(either way$)"},
      {"  - {kind: drive_loss, joint: theta1, at: 1 s, magnitude: 1 mm}", "1 mm",
       R"(faults\[7\]\.magnitude: drive_loss takes no magnitude$)"},
      {"  - {kind: latency_spike, joint: bus, at: 1 s, magnitude: 20 s}", "20 s",
       R"(faults\[8\]\.magnitude: is 20000 ms, expected a duration above 0 and at most 10 s$)"},
      {"  - {kind: jam, joint: theta1, at: 1 s}", "jam",
       R"(faults\[9\]\.kind: 'jam' is not one of: drive_loss, heartbeat_stop, stale_data, )"
       R"(encoder_jump, tracking_error, stage_fault, latency_spike$)"},
      {"  - {kind: drive_loss, joint: theta1, at: 1 s, when: 2 s}", "when",
       R"(faults\[10\]\.when: unknown field \(expected one of: kind, joint, at, magnitude\)$)"},
      {"  - drive_loss:theta1@1", "drive_loss:", R"(faults\[11\]: expected a map of fields$)"},
  };
  std::string text = base + "faults:\n";
  for (const Bad& b : bad) text += b.line + "\n";
  const std::vector<std::string> problems = Problems(text);
  ASSERT_EQ(problems.size(), bad.size());
  for (std::size_t i = 0; i < bad.size(); ++i) {
    const std::string where = "^bad\\.yaml:" + std::to_string(first + static_cast<int>(i)) + ":" +
                              std::to_string(bad[i].line.find(bad[i].at) + 1) + ": ";
    EXPECT_TRUE(std::regex_search(problems[i], std::regex(where + bad[i].problem)))
        << problems[i] << "\nexpected " << where << bad[i].problem;
  }
  // A missing field, and a section that is not a list.
  ExpectOne(base + "faults:\n  - {kind: tracking_error, at: 1 s}\n",
            R"(^bad\.yaml:\d+:\d+: faults\[0\]\.joint: missing field)");
  ExpectOne(base + "faults: {kind: drive_loss, joint: theta1, at: 1 s}\n",
            R"(^bad\.yaml:\d+:\d+: faults: expected a list$)");
  ExpectOne(base + "faults:\n", R"(faults: expected a list$)");
}

TEST(TaskFile, NotValidYamlIsNamedAtItsLine) {
  const std::vector<std::string> p = Problems("procedure: [lens_extraction\n");
  ASSERT_EQ(p.size(), 1u);
  EXPECT_TRUE(std::regex_search(p[0], std::regex(R"(^bad\.yaml:\d+:\d+: not valid YAML)"))) << p[0];
}

}  // namespace
}  // namespace sclera
