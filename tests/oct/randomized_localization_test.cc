// Tool localization on domain-randomized scans: detection, tip and axis accuracy per
// condition, and no false tools in tool-free scans. The ordinary program runs a seeded subset;
// built with SCLERA_FULL_SWEEP (the `sweep` label) it runs the acceptance set instead.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <map>
#include <numbers>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "geometry/oct/tool_localization.h"
#include "tests/support/randomized_scan.h"

namespace sclera {
namespace {

using test::RandomizedScan;
using test::ScanConditions;
using test::ToolMode;

constexpr double kUm = 1e-6;
constexpr double kMm = 1e-3;
constexpr double kDeg = std::numbers::pi / 180.0;

// Acceptance bars.
constexpr double kMinShaftInView = 0.5 * kMm;
constexpr double kMaxTipRms = 10 * kUm;  // the miss lines' threshold (2 × this)
constexpr double kMaxAxisRms = 0.05 * kDeg;

// What a sweep must reach over its volumes.
struct Bars {
  double min_detection;        // of the tool volumes with the shaft in view
  double max_tip_rms;          // [m], over the detected tips in the field
  double max_axis_rms;         // [rad]
  double min_tool_free_clean;  // of the tool-free volumes, no tool reported
};
// The acceptance bars (the paper's figures: 15 µm, 0.035°).
constexpr Bars kAcceptance = {0.98, 10 * kUm, 0.05 * kDeg, 0.99};

double AngleBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

// What one volume gave.
struct Outcome {
  ScanConditions conditions;
  bool judged = false;               // a tool with ≥ 0.5 mm of shaft in view
  bool detected = false;             // the right outcome (see LocalizeRandomized)
  double tip_error = std::nan("");   // [m], tip in the field and detected
  double axis_error = std::nan("");  // [rad]
  bool false_tool = false;           // a tool reported in a tool-free scan
  std::string line;                  // description and result, for failures
  double render_seconds = 0.0, localize_seconds = 0.0;
};

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

ToolLocalizationOptions OptionsFor(const ScanConditions& c) {
  ToolLocalizationOptions o;
  o.shaft_radius = c.tool.shaft_radius > 0 ? c.tool.shaft_radius : 0.15 * kMm;
  // The scanner's displayed range is a setting its user knows; the gamma, offset and
  // saturation of the display are not told.
  if (c.voxel_type == VoxelType::kUInt8) o.decibels_per_unit = c.dynamic_range_db / 255.0;
  if (c.voxel_type == VoxelType::kUInt16) o.decibels_per_unit = c.dynamic_range_db / 65535.0;
  return o;
}

// Renders and localizes one scan. With a tool in view: a tip inside the field is detected when
// LocalizeTool returns kOk (then the tip is compared with the truth moved by the motion of the
// B-scan it lies in, the axis with the truth's); a tip outside the field when it returns
// kTipNotVisible (a tip reported there would be invented). Tool-free: a false tool is kOk or
// kTipNotVisible.
Outcome LocalizeRandomized(const ScanConditions& c) {
  Outcome out;
  out.conditions = c;
  auto start = std::chrono::steady_clock::now();
  const RandomizedScan scan = test::MakeRandomizedScan(c);
  out.render_seconds = SecondsSince(start);
  start = std::chrono::steady_clock::now();
  const ToolLocalization r = LocalizeTool(scan.phantom.volume, OptionsFor(c));
  out.localize_seconds = SecondsSince(start);
  out.line = scan.description + " -> " + std::string(ToString(r.status)) + ": " + r.message;
  if (!c.has_tool) {
    out.false_tool = r.status == ToolLocalizationStatus::kOk ||
                     r.status == ToolLocalizationStatus::kTipNotVisible;
    return out;
  }
  out.judged = scan.shaft.length >= kMinShaftInView;
  if (!c.tip_in_field) {
    out.detected = r.status == ToolLocalizationStatus::kTipNotVisible;
    return out;
  }
  out.detected = r.status == ToolLocalizationStatus::kOk;
  if (out.detected) {
    const Volume& v = scan.phantom.volume;
    const int y_axis = v.lateral_axes()[1];
    const double j = v.MToIndex(c.tool.tip)[y_axis];
    const auto bscan = std::clamp<std::int64_t>(std::lround(j), 0, v.size(y_axis) - 1);
    const Eigen::Vector3d tip = c.tool.tip + scan.phantom.motion[static_cast<std::size_t>(bscan)];
    out.tip_error = (r.p_M_tip - tip).norm();
    out.axis_error = AngleBetween(r.z_M_tool, c.tool.axis);
    char buffer[128];
    std::snprintf(buffer, sizeof buffer, " [tip %.1f um, axis %.3f deg]", out.tip_error / kUm,
                  out.axis_error / kDeg);
    out.line += buffer;
  }
  return out;
}

struct Figures {
  int tool_volumes = 0, detected = 0, with_tip = 0, tool_free = 0, false_tools = 0;
  double tip_sq = 0, tip_worst = 0, axis_sq = 0, axis_worst = 0;
  void Add(const Outcome& o) {
    if (!o.conditions.has_tool) {
      ++tool_free;
      false_tools += o.false_tool;
      return;
    }
    if (!o.judged) return;
    ++tool_volumes;
    detected += o.detected;
    if (!std::isnan(o.tip_error)) {
      ++with_tip;
      tip_sq += o.tip_error * o.tip_error;
      axis_sq += o.axis_error * o.axis_error;
      tip_worst = std::max(tip_worst, o.tip_error);
      axis_worst = std::max(axis_worst, o.axis_error);
    }
  }
  [[nodiscard]] double detection() const {
    return tool_volumes ? static_cast<double>(detected) / tool_volumes : 1.0;
  }
  [[nodiscard]] double tip_rms() const { return with_tip ? std::sqrt(tip_sq / with_tip) : 0.0; }
  [[nodiscard]] double axis_rms() const { return with_tip ? std::sqrt(axis_sq / with_tip) : 0.0; }
  [[nodiscard]] double clean() const {
    return tool_free ? 1.0 - static_cast<double>(false_tools) / tool_free : 1.0;
  }
  [[nodiscard]] std::string Row(const std::string& label) const {
    char buffer[256];
    if (tool_volumes == 0 && tool_free == 0) return "";
    std::string tool = "| – | – | – | – | – | – ";
    if (tool_volumes > 0) {
      if (with_tip > 0) {
        std::snprintf(buffer, sizeof buffer, "| %d | %.1f | %.2f | %.2f | %.4f | %.4f ",
                      tool_volumes, 100.0 * detection(), tip_rms() / kUm, tip_worst / kUm,
                      axis_rms() / kDeg, axis_worst / kDeg);
      } else {
        std::snprintf(buffer, sizeof buffer, "| %d | %.1f | – | – | – | – ", tool_volumes,
                      100.0 * detection());
      }
      tool = buffer;
    }
    std::string free = "| – | – |";
    if (tool_free > 0) {
      std::snprintf(buffer, sizeof buffer, "| %d | %.1f |", tool_free,
                    100.0 * false_tools / tool_free);
      free = buffer;
    }
    return "| " + label + " " + tool + free;
  }
};

void PrintTable(const std::vector<Outcome>& outcomes, const Figures& overall) {
  std::printf(
      "\n| condition | tool volumes | detected %% | tip RMS µm | tip worst µm | axis RMS ° | "
      "axis worst ° | tool-free volumes | false tool %% |\n"
      "|---|---|---|---|---|---|---|---|---|\n");
  std::map<std::array<int, 2>, std::pair<std::string, Figures>> rows;
  for (const Outcome& o : outcomes) {
    for (const test::ConditionBin& b : test::ConditionBins(o.conditions)) {
      auto& row = rows[b.order];
      row.first = b.condition + ": " + b.bin;
      row.second.Add(o);
    }
  }
  // ConditionBins lists the conditions in one order for every scan (the tool's last).
  for (const auto& [order, row] : rows) {
    const std::string line = row.second.Row(row.first);
    if (!line.empty()) std::printf("%s\n", line.c_str());
  }
  std::printf("%s\n\n", overall.Row("**overall**").c_str());
}

// Localizes `tool_volumes` scans whose shaft is ≥ 0.5 mm in view (others are drawn and skipped
// without rendering) and `tool_free` scans without a tool, seeds from `first_seed`, alternating
// the eye, then prints the table and checks the bars.
void Sweep(int tool_volumes, int tool_free, std::uint64_t first_seed,
           const test::GeneratorLimits& limits, const Bars& bars) {
  const auto start = std::chrono::steady_clock::now();
  std::vector<Outcome> outcomes;
  Figures overall;
  int drawn = 0;
  for (std::uint64_t seed = first_seed; overall.tool_volumes < tool_volumes; ++seed) {
    const EyeKind kind = seed % 2 ? EyeKind::kAnterior : EyeKind::kPosterior;
    const ScanConditions c = test::SampleScanConditions(seed, kind, ToolMode::kTool, limits);
    ++drawn;
    if (test::ShaftInView(c.tool, c.field_of_view).length < kMinShaftInView) continue;
    outcomes.push_back(LocalizeRandomized(c));
    overall.Add(outcomes.back());
    if (!outcomes.back().detected || outcomes.back().tip_error > 2 * kMaxTipRms ||
        outcomes.back().axis_error > 2 * kMaxAxisRms) {
      std::printf("  miss: %s\n", outcomes.back().line.c_str());
    }
  }
  for (std::uint64_t seed = first_seed; overall.tool_free < tool_free; ++seed) {
    const EyeKind kind = seed % 2 ? EyeKind::kAnterior : EyeKind::kPosterior;
    outcomes.push_back(
        LocalizeRandomized(test::SampleScanConditions(seed, kind, ToolMode::kNoTool, limits)));
    overall.Add(outcomes.back());
    if (outcomes.back().false_tool) std::printf("  false tool: %s\n", outcomes.back().line.c_str());
  }
  double render = 0.0, localize = 0.0;
  for (const Outcome& o : outcomes) {
    render += o.render_seconds;
    localize += o.localize_seconds;
  }
  std::printf(
      "[ info ] %d tool scans drawn, %d with >= %.1f mm of shaft in view localized; %d "
      "tool-free; %.0f s (rendering %.0f s, localizing %.0f s)\n",
      drawn, overall.tool_volumes, kMinShaftInView / kMm, overall.tool_free, SecondsSince(start),
      render, localize);
  PrintTable(outcomes, overall);
  EXPECT_GE(overall.detection(), bars.min_detection);
  EXPECT_LE(overall.tip_rms(), bars.max_tip_rms);
  EXPECT_LE(overall.axis_rms(), bars.max_axis_rms);
  EXPECT_GE(overall.clean(), bars.min_tool_free_clean);
}

#ifdef SCLERA_FULL_SWEEP

TEST(RandomizedLocalizationSweep, AcceptanceSet) { Sweep(300, 200, 100'000, {}, kAcceptance); }

#else

// The subset keeps volumes under 4 M voxels (the acceptance set: 6 M) to stay within CI's time.
// It guards what the localization reaches today on these seeded volumes (a characterization:
// measured at the commit that set them, each a little short of the figure, so that a
// regression fails here); the acceptance bars are the acceptance set's, which it does not meet
// yet (see the README's "Perception on randomized scans").
TEST(RandomizedLocalization, SeededSubset) {
  // Measured: 85.0 % detected (34 of 40), tip RMS 242 µm (steep shafts whose deeper part is too
  // faint to show, their tip put up to 1.2 mm short along the axis), axis RMS 1.00° (a shaft
  // at 21° found by its shadow, seed 44, 2.3° off), all 20 tool-free volumes clean; one volume
  // less each (tip and axis: a little above the figure).
  constexpr Bars kToday = {0.825, 250 * kUm, 1.05 * kDeg, 0.95};
  Sweep(40, 20, 1, {.max_voxels = 4'000'000}, kToday);
}

// The tool volume of `seed` at the acceptance set's size (6 M voxels), of the kind its parity
// gives (odd: anterior).
ScanConditions ToolScan(std::uint64_t seed) {
  const EyeKind kind = seed % 2 ? EyeKind::kAnterior : EyeKind::kPosterior;
  return test::SampleScanConditions(seed, kind, ToolMode::kTool);
}

// Expects the tool of `c` (with the shaft in view) detected, and a tip in the field within the
// given distance and the axis within the given angle of the truth.
void ExpectDetected(const ScanConditions& c, double max_tip_error, double max_axis_error) {
  ASSERT_GE(test::ShaftInView(c.tool, c.field_of_view).length, kMinShaftInView) << c.seed;
  const Outcome o = LocalizeRandomized(c);
  EXPECT_TRUE(o.detected) << o.line;
  if (o.detected && c.tip_in_field) {
    EXPECT_LE(o.tip_error, max_tip_error) << o.line;
    EXPECT_LE(o.axis_error, max_axis_error) << o.line;
  }
}

// Seeded volumes on which a tip was once invented, each a case whose truth the generator knows.
// The tip lies outside the field in the first three: a shaft seen to run into the boundary at
// its deeper end leaves toward its tip there (seeds 51 and 73: the end where it came into view,
// through the cornea, had been taken for the tip, 2–4 mm away), and a shaft that goes on under
// the pigmented iris is hidden there, not ended (seed 75: the iris over it had been taken for
// the tissue it rests on). The last two are tool-free: a cylinder that meets fewer than half of
// a cloud's A-scans in total shadow has settled on tissue (seeds 3 and 9: tissue patches of the
// anterior segment had been reported as tools).
TEST(RandomizedLocalization, InventsNoTipWhereTheScanShowsNone) {
  const test::GeneratorLimits limits{.max_voxels = 4'000'000};
  for (const std::uint64_t seed : {51, 73, 75}) {
    const ScanConditions c =
        test::SampleScanConditions(seed, EyeKind::kAnterior, ToolMode::kTool, limits);
    ASSERT_FALSE(c.tip_in_field) << "seed " << seed;
    const Outcome o = LocalizeRandomized(c);
    EXPECT_TRUE(o.judged) << o.line;
    EXPECT_TRUE(o.detected) << "expected tip_not_visible: " << o.line;
  }
  for (const std::uint64_t seed : {3, 9}) {
    const ScanConditions c =
        test::SampleScanConditions(seed, EyeKind::kAnterior, ToolMode::kNoTool, limits);
    const Outcome o = LocalizeRandomized(c);
    EXPECT_FALSE(o.false_tool) << o.line;
  }
}

// Seeded volumes of the acceptance set's size (6 M voxels) on which a tissue surface in total
// shadow had passed for a tool, each tool-free by construction: the retina's deeper layers
// (100006, 700003) and, in the anterior segment, patches of the lens' capsule and the corneal
// endothelium (100043, 100079, 100193, 700063, 700081, 700083). A tissue has tissue beneath it
// (metal is opaque: 700003 is told by that alone) and goes on sideways at its depth (a tool is a
// ridge with fluid beside it: the first five are told by that alone).
TEST(RandomizedLocalization, TakesNoTissueSurfaceForATool) {
  for (const std::uint64_t seed :
       {100006, 100043, 100079, 100193, 700063, 700003, 700081, 700083}) {
    const EyeKind kind = seed % 2 ? EyeKind::kAnterior : EyeKind::kPosterior;
    const Outcome o = LocalizeRandomized(test::SampleScanConditions(seed, kind, ToolMode::kNoTool));
    EXPECT_FALSE(o.false_tool) << o.line;
  }
}

// Seeded tool volumes whose shaft had been lost because the samples beneath it counted as lit:
// displays that show the noise well above black (offset, gamma) put it above a fifth of the way
// from the background to the threshold, so no A-scan under the shaft was in total shadow. The
// noise' own 97th percentile is the least a lit sample must reach.
TEST(RandomizedLocalization, FindsTheShaftOnDisplaysThatShowTheNoiseBright) {
  for (const std::uint64_t seed : {700013, 700022, 700059}) {
    ExpectDetected(ToolScan(seed), std::numeric_limits<double>::infinity(),
                   std::numeric_limits<double>::infinity());
  }
}

// Seeded volumes of the acceptance set's size whose steep shaft (66–74° below horizontal)
// returns too faint a specular line for any one A-scan to show it (the return falls as cos³ of
// the elevation), while its shadow, a strip 2r wide dark beneath, is plain: the return summed
// along the cylinder over the strip's A-scans stands out, and the strip's end is the tip. The
// tips in the field (posterior eyes) must come out within 60 µm and 1° (lateral pixels of
// 13–36 µm, B-scans 16–200 µm apart; the figures measured are 5–17 µm and 0.1–0.5°); the
// anterior ones' tips lie beyond the field and must be reported `tip_not_visible`. Without the
// shadow, all six are `no_tool` or `too_few_points`.
TEST(RandomizedLocalization, FindsASteepShaftWhoseReturnOnlyItsShadowShows) {
  for (const std::uint64_t seed : {100034, 100110, 100182, 100350, 100003, 100019}) {
    const ScanConditions c = ToolScan(seed);
    ASSERT_GE(c.tool_elevation, 60 * kDeg) << seed;
    ASSERT_EQ(c.tip_in_field, c.kind == EyeKind::kPosterior) << seed;
    ExpectDetected(c, 60 * kUm, 1.0 * kDeg);
  }
}

// Seeded anterior volumes (of the set no rule was examined on before this one) whose shaft
// crosses the cornea steeply and goes on over the dark chamber with nothing beneath it in
// range: its shadow shows in the cornea only, and the strip ends where the cornea does, 0.6 and
// 2.2 mm short of the tip. Beyond that end no A-scan shows the beam passing (the two that seem
// to are where the shaft leaves the cornea's back, followed by two that meet it), so the tip is
// not in view — reported `tip_not_visible` with the axis, not a tip. Without the rule that the
// A-scans past the split be mostly seen passing, both give `ok` with those tips.
TEST(RandomizedLocalization, GivesNoTipWhereNothingBeyondTheShadowShowsTheBeamPassing) {
  for (const std::uint64_t seed : {900145, 900021}) {
    const ScanConditions c = ToolScan(seed);
    ASSERT_TRUE(c.tip_in_field) << seed;
    const RandomizedScan scan = test::MakeRandomizedScan(c);
    const ToolLocalization r = LocalizeTool(scan.phantom.volume, OptionsFor(c));
    EXPECT_EQ(r.status, ToolLocalizationStatus::kTipNotVisible) << seed << ": " << r.message;
    if (r.status == ToolLocalizationStatus::kTipNotVisible) {
      EXPECT_LE(AngleBetween(r.z_M_tool, c.tool.axis), 1.0 * kDeg) << seed << ": " << r.message;
    }
  }
}

// Tool-free seeded volumes of the acceptance set's size with a hole in the map of lit lengths
// shaped as a shaft's shadow strip (a run of A-scans lit less than those beside, 2r across):
// nothing adds up along any cylinder over it (the matched filter's best 3.6–6.9 robust
// deviations above the search's median, 8 needed). Without that bar all three report a tool.
TEST(RandomizedLocalization, TakesNoShadowAlongWhichNoReturnAddsUpForATool) {
  for (const std::uint64_t seed : {100175, 100011, 100147}) {
    const EyeKind kind = seed % 2 ? EyeKind::kAnterior : EyeKind::kPosterior;
    const Outcome o = LocalizeRandomized(test::SampleScanConditions(seed, kind, ToolMode::kNoTool));
    EXPECT_FALSE(o.false_tool) << o.line;
  }
}

// Seeded volumes whose shaft touches the volume's boundary at both ends of its cloud with the
// tip in the field: a shaft nearly as wide as the field (0.76 mm in 0.80 mm) touches its sides
// all along, or the rim of tissue it nears reaches a side. The tip is the end beyond which the
// A-scans show the beam passing where the shaft would go on; all four had been reported
// `tip_not_visible`. Two tips beyond the field stay `tip_not_visible`: a shaft that crosses the
// field shows that at neither end (100002), and an end so near a side that its end face would
// cross it is where the shaft leaves the field (100249, a cloud of the shaft seen partly through
// the cornea, had been given a tip there).
TEST(RandomizedLocalization, FindsTheTipOfACloudTouchingTheBoundaryAtBothEnds) {
  for (const std::uint64_t seed : {100219, 100282, 100335, 100340, 100002, 100249}) {
    const ScanConditions c = ToolScan(seed);
    ASSERT_EQ(c.tip_in_field, seed != 100002 && seed != 100249) << seed;
    ExpectDetected(c, 20 * kUm, 0.5 * kDeg);
  }
}

// The generator itself.

TEST(RandomizedScan, SameSeedSameScan) {
  for (const ToolMode mode : {ToolMode::kTool, ToolMode::kNoTool}) {
    test::GeneratorLimits small;
    small.max_voxels = 200'000;
    const ScanConditions a = test::SampleScanConditions(7, EyeKind::kPosterior, mode, small);
    const ScanConditions b = test::SampleScanConditions(7, EyeKind::kPosterior, mode, small);
    EXPECT_EQ(test::Describe(a), test::Describe(b));
    const RandomizedScan sa = test::MakeRandomizedScan(a), sb = test::MakeRandomizedScan(b);
    ASSERT_EQ(sa.phantom.volume.byte_count(), sb.phantom.volume.byte_count());
    EXPECT_TRUE(std::equal(sa.phantom.volume.bytes(),
                           sa.phantom.volume.bytes() + sa.phantom.volume.byte_count(),
                           sb.phantom.volume.bytes()));
    const ScanConditions other = test::SampleScanConditions(8, EyeKind::kPosterior, mode, small);
    EXPECT_NE(test::Describe(a), test::Describe(other));
  }
}

TEST(RandomizedScan, ConditionsCoverTheirRangesWithinTheVoxelCap) {
  double min_px = 1, max_px = 0, min_bs = 1, max_bs = 0, min_ax = 1, max_ax = 0;
  int types[3] = {0, 0, 0}, fastest = 0, haze = 0, floaters = 0, motion = 0, optics = 0;
  constexpr int kDraws = 400;
  for (std::uint64_t seed = 0; seed < kDraws; ++seed) {
    const EyeKind kind = seed % 2 ? EyeKind::kAnterior : EyeKind::kPosterior;
    const ScanConditions c = test::SampleScanConditions(seed, kind, ToolMode::kNoTool);
    ASSERT_LE(c.size[0] * c.size[1] * c.size[2], test::GeneratorLimits{}.max_voxels);
    ASSERT_LE(c.size[2], test::GeneratorLimits{}.max_depth_samples);
    // The sizes are what the pixels and the field say.
    ASSERT_NEAR(c.field_of_view.x(), c.size[0] * c.lateral_pixel, 1e-12);
    ASSERT_NEAR(c.field_of_view.y(), c.size[1] * c.bscan_spacing, 1e-12);
    ASSERT_NEAR(c.field_of_view.z(), c.size[2] * c.axial_pixel, 1e-12);
    ASSERT_LE(c.field_of_view.x(), c.drawn_field_of_view.x() + c.lateral_pixel);
    for (int a = 0; a < 2; ++a) {
      ASSERT_GE(c.drawn_field_of_view[a], 1.5 * kMm);
      ASSERT_LE(c.drawn_field_of_view[a], 16 * kMm);
    }
    min_px = std::min(min_px, c.lateral_pixel);
    max_px = std::max(max_px, c.lateral_pixel);
    min_bs = std::min(min_bs, c.bscan_spacing);
    max_bs = std::max(max_bs, c.bscan_spacing);
    min_ax = std::min(min_ax, c.axial_pixel);
    max_ax = std::max(max_ax, c.axial_pixel);
    ++types[static_cast<int>(c.voxel_type)];
    fastest += c.depth_fastest;
    haze += !std::isinf(c.haze_db);
    floaters += c.floater_count > 0;
    motion += c.motion_lateral_rms > 0;
    optics += c.optics;
    ASSERT_GE(c.speckle_grain, 1.0);
    ASSERT_LE(c.speckle_grain, 2.5);
  }
  // Near both ends of each range (log-uniform over 400 draws).
  EXPECT_LT(min_px, 6 * kUm);
  EXPECT_GT(max_px, 50 * kUm);
  EXPECT_LT(min_bs, 13 * kUm);
  EXPECT_GT(max_bs, 200 * kUm);
  EXPECT_LT(min_ax, 3.5 * kUm);
  EXPECT_GT(max_ax, 11.5 * kUm);
  for (const int n : types) EXPECT_GT(n, kDraws / 5);
  for (const int n : {fastest, haze, floaters, motion, optics}) {
    EXPECT_GT(n, kDraws / 3);
    EXPECT_LT(n, 2 * kDraws / 3);
  }
}

TEST(RandomizedScan, ToolsLieInTheFluidAtTheirStatedGap) {
  int outside = 0, in_view = 0;
  std::vector<double> touching_gaps;
  std::map<std::string, int> exits;
  for (std::uint64_t seed = 0; seed < 40; ++seed) {
    const EyeKind kind = seed % 2 ? EyeKind::kAnterior : EyeKind::kPosterior;
    const ScanConditions c = test::SampleScanConditions(seed, kind, ToolMode::kTool);
    const double r = c.tool.shaft_radius, e = c.tool_elevation;
    EXPECT_GE(2 * r, 0.1 * kMm);
    EXPECT_LE(2 * r, 0.9 * kMm);
    EXPECT_GE(e, 10 * kDeg);
    EXPECT_LE(e, 80 * kDeg);
    EXPECT_NEAR(c.tool.axis.norm(), 1.0, 1e-12);
    EXPECT_NEAR(std::asin(c.tool.axis.z()), e, 1e-12);
    // The distal end (radius r) wholly inside the lateral box, or wholly outside it.
    const double x = std::abs(c.tool.tip.x()), y = std::abs(c.tool.tip.y());
    const double hx = 0.5 * c.field_of_view.x(), hy = 0.5 * c.field_of_view.y();
    if (c.tip_in_field) {
      EXPECT_LT(x + r, hx) << test::Describe(c);
      EXPECT_LT(y + r, hy) << test::Describe(c);
      EXPECT_GE(c.tool.tip.z() - r * std::cos(e), 0.0) << test::Describe(c);
    } else {
      EXPECT_TRUE(x - r > hx || y - r > hy) << test::Describe(c);
      ++outside;
    }
    // Against the phantom's own truth at the tool's lowest point, read exactly (independently of
    // the generator's coarse map): a 3 × 3 scan of field 3|x| × 3|y| has a column at (x, y).
    const Eigen::Vector3d heading(std::cos(c.tool_azimuth), std::sin(c.tool_azimuth), 0.0);
    const Eigen::Vector3d low =
        c.tool.tip + r * (-std::sin(e) * heading + Eigen::Vector3d(0, 0, std::cos(e)));
    const auto truth_at = [&](const Eigen::Vector3d& q, int surface) {
      PhantomOptions o;
      o.kind = kind;
      o.seed = c.phantom_seed;
      o.size = {3, 3, 2};
      o.field_of_view = {std::max(3 * std::abs(q.x()), 1e-6), std::max(3 * std::abs(q.y()), 1e-6),
                         c.field_of_view.z()};
      const Phantom p = MakePhantom(o);
      const HeightMap& h = p.surfaces[static_cast<std::size_t>(surface)].geometric;
      return h.origin.z() + h.at(q.x() < 0 ? 0 : 2, q.y() < 0 ? 0 : 2);
    };
    double floor = truth_at(low, 0);
    if (kind == EyeKind::kAnterior) {
      const double iris = truth_at(low, 2), lens = truth_at(low, 4);
      floor = std::isnan(iris) ? lens : (std::isnan(lens) ? iris : std::min(iris, lens));
      // The tip is in the aqueous, below the cornea.
      EXPECT_GT(c.tool.tip.z(), truth_at(c.tool.tip, 1)) << test::Describe(c);
    }
    ASSERT_FALSE(std::isnan(floor)) << test::Describe(c);
    const double gap = floor - low.z();
    EXPECT_GE(gap, c.tool_gap - 1e-9) << test::Describe(c);  // never closer than stated
    if (c.placement == test::ToolPlacement::kTouching) touching_gaps.push_back(gap);
    const test::ShaftView view = test::ShaftInView(c.tool, c.field_of_view);
    if (view.length >= kMinShaftInView) {
      ++in_view;
      ++exits[std::string(test::ToString(view.exit))];
    }
  }
  // Touching: within the map's resolution of the tissue (its cells are ≤ 60 µm).
  ASSERT_GT(touching_gaps.size(), 5u);
  std::sort(touching_gaps.begin(), touching_gaps.end());
  EXPECT_LT(touching_gaps[touching_gaps.size() / 2], 40 * kUm);
  EXPECT_GT(outside, 3);
  EXPECT_GT(in_view, 15);
  EXPECT_GE(exits.size(), 4u);
}

TEST(RandomizedScan, ShaftInViewClipsTheCenterlineToTheBox) {
  // A tool along +x, 30° down, tip at the middle of a 2 × 1 × 1 mm box at depth 0.3 mm: the
  // centerline back from the tip rises by tan 30° per unit of x and leaves through the top at
  // x = −0.3 / tan 30° = −0.5196 mm, before the x− face at −1 mm: 0.3 / sin 30° = 0.6 mm in view.
  PhantomTool tool;
  const double e = 30 * kDeg;
  tool.axis = {std::cos(e), 0.0, std::sin(e)};
  tool.tip = {0.0, 0.0, 0.3 * kMm};
  const Eigen::Vector3d box(2 * kMm, 1 * kMm, 1 * kMm);
  test::ShaftView v = test::ShaftInView(tool, box);
  EXPECT_NEAR(v.length, 0.6 * kMm, 1e-12);
  EXPECT_EQ(v.exit, test::BoxFace::kTop);
  // Deeper (0.9 mm): it reaches the x− face first, 1 mm / cos 30° of shaft.
  tool.tip.z() = 0.9 * kMm;
  v = test::ShaftInView(tool, box);
  EXPECT_NEAR(v.length, 1 * kMm / std::cos(e), 1e-12);
  EXPECT_EQ(v.exit, test::BoxFace::kXMinus);
  // Tip 0.5 mm beyond the x+ face, horizontal-ish: the shaft crosses the whole box (2 mm of x).
  tool.axis = Eigen::Vector3d(1, 0, 1e-3).normalized();
  tool.tip = {1.5 * kMm, 0.1 * kMm, 0.5 * kMm};
  v = test::ShaftInView(tool, box);
  EXPECT_NEAR(v.length, 2 * kMm / tool.axis.x(), 1e-9);
  EXPECT_EQ(v.exit, test::BoxFace::kXMinus);
  // Pointing away from the box: nothing in view.
  tool.axis = -tool.axis;
  tool.axis.z() = -tool.axis.z();
  v = test::ShaftInView(tool, box);
  EXPECT_EQ(v.length, 0.0);
  EXPECT_EQ(v.exit, test::BoxFace::kNone);
}

#endif

}  // namespace
}  // namespace sclera
