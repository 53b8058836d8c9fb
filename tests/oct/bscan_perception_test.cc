// Perception of the tool and the retina beneath its tip in single B-scans and B5 clusters: a
// known tool in the default phantom's B-scan, the outcomes that are no tip, the options, the
// independence of the storage, no allocation; and on randomized B-scans (randomized_bscan.h)
// detection, tip depth and 3-D error, tip→ILM and tip→RPE error per condition, and no false tools
// in tool-free B-scans. The ordinary program runs a seeded subset; built with SCLERA_FULL_SWEEP
// (the `sweep` label) it runs the acceptance set instead.

#include "geometry/oct/bscan_perception.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <numbers>
#include <regex>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "geometry/oct/eye_phantom.h"
#include "tests/support/allocation_counter.h"
#include "tests/support/randomized_bscan.h"

namespace sclera {
namespace {

using test::BScanConditions;
using test::RandomizedBScan;
using test::ToolMode;

constexpr double kUm = 1e-6;
constexpr double kMm = 1e-3;
constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

BScanPerceptionOptions OptionsFor(double shaft_radius, VoxelType type, double dynamic_range_db) {
  BScanPerceptionOptions o;
  o.tool.shaft_radius = shaft_radius;
  // The scanner's displayed range is a setting its user knows; the gamma, offset and saturation
  // of the display, and the scanner's resolutions, are not told.
  if (type == VoxelType::kUInt8) o.tool.decibels_per_unit = dynamic_range_db / 255.0;
  if (type == VoxelType::kUInt16) o.tool.decibels_per_unit = dynamic_range_db / 65535.0;
  return o;
}

// ---------------------------------------------------------------------------------------------
// Randomized B-scans.

constexpr double kMaxTipDepthRms = 10 * kUm;  // the per-case report's miss line: 2 × this

// What a sweep must reach.
struct Bars {
  double min_detection;         // of the tool cases (tip in the field, ≥ 0.5 mm of shaft)
  double max_tip_depth_rms;     // [m], over the detected tips
  double max_tip_depth_median;  // [m], of the magnitudes
  double max_tip_rms;           // 3-D [m]
  double max_ilm_rms;           // tip→ILM error [m]
  double max_rpe_rms;           // tip→RPE error [m]
  double max_surface_median;    // of the tip→ILM and tip→RPE errors' magnitudes [m]
  double min_surfaces_found;    // of the detected tips, with both surfaces measured (the truth
                                // exists beneath every tip: a NaN would escape the RMS bars)
  double min_tool_free_clean;   // of the tool-free cases, no tool reported
};
// The acceptance bars. The 3-D tip error is reported, not barred: from one B-scan the offset of
// the centerline from the plane (up to 25 µm here) is not observable. The medians are reported
// (and barred in the subset's characterization, where a few wild cases rule the RMS).
constexpr double kNoBar = std::numeric_limits<double>::infinity();
constexpr Bars kAcceptance = {.min_detection = 0.98,
                              .max_tip_depth_rms = 10 * kUm,
                              .max_tip_depth_median = kNoBar,
                              .max_tip_rms = kNoBar,
                              .max_ilm_rms = 10 * kUm,
                              .max_rpe_rms = 10 * kUm,
                              .max_surface_median = kNoBar,
                              .min_surfaces_found = 0.98,
                              .min_tool_free_clean = 0.99};

struct Outcome {
  BScanConditions conditions;
  bool detected = false;
  double tip_depth_error = kNaN, tip_error = kNaN, ilm_error = kNaN, rpe_error = kNaN,
         fraction_error = kNaN;
  bool false_tool = false;
  std::string line;
  double render_seconds = 0.0, perceive_seconds = 0.0;
};

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// Renders and perceives one case. With a tool (its tip in the field, ≥ 0.5 mm of shaft in view,
// by construction) it is detected when the status is kOk; tool-free, a false tool is kOk or
// kTipNotVisible (a shaft reported).
Outcome PerceiveRandomized(const BScanConditions& c) {
  Outcome out;
  out.conditions = c;
  auto start = std::chrono::steady_clock::now();
  const RandomizedBScan scan = test::MakeRandomizedBScan(c);
  out.render_seconds = SecondsSince(start);
  BScanPerceiver perceiver(OptionsFor(c.has_tool ? c.tool.shaft_radius : 0.15 * kMm,
                                      c.image.voxel_type, c.image.dynamic_range_db));
  start = std::chrono::steady_clock::now();
  const BScanPerception& r = perceiver.Perceive(scan.phantom.volume);
  out.perceive_seconds = SecondsSince(start);
  out.line = scan.description + " -> " + std::string(ToString(r.status)) + " (" + r.reason + ")";
  if (!c.has_tool) {
    out.false_tool =
        r.status == BScanToolStatus::kOk || r.status == BScanToolStatus::kTipNotVisible;
    return out;
  }
  out.detected = r.status == BScanToolStatus::kOk;
  if (!out.detected) return out;
  const test::BScanTruth& t = scan.truth;
  out.tip_depth_error = r.tip_depth - t.tip_depth;
  out.tip_error = (r.p_M_tip - c.tool.tip).norm();
  out.ilm_error = r.tip_to_ilm - t.tip_to_ilm;
  out.rpe_error = r.tip_to_rpe - t.tip_to_rpe;
  out.fraction_error = r.depth_fraction - t.depth_fraction;
  char buffer[256];
  std::snprintf(buffer, sizeof buffer,
                ": tip depth %+.1f um, tip %.1f um (column %+.1f), tip-ILM %+.1f um, tip-RPE "
                "%+.1f um, fraction %+.3f",
                out.tip_depth_error / kUm, out.tip_error / kUm, r.tip_column - t.rim_column,
                out.ilm_error / kUm, out.rpe_error / kUm, out.fraction_error);
  out.line += buffer;
  return out;
}

// Root mean square, median and worst of a set of errors (their magnitudes).
struct Spread {
  std::vector<double> magnitudes;
  void Add(double e) {
    if (!std::isnan(e)) magnitudes.push_back(std::abs(e));
  }
  [[nodiscard]] double rms() const {
    double sq = 0.0;
    for (const double m : magnitudes) sq += m * m;
    return magnitudes.empty() ? 0.0 : std::sqrt(sq / static_cast<double>(magnitudes.size()));
  }
  [[nodiscard]] double median() const {
    if (magnitudes.empty()) return 0.0;
    std::vector<double> sorted = magnitudes;
    std::sort(sorted.begin(), sorted.end());
    const std::size_t n = sorted.size();
    return n % 2 ? sorted[n / 2] : 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]);
  }
  [[nodiscard]] double worst() const {
    return magnitudes.empty() ? 0.0 : *std::max_element(magnitudes.begin(), magnitudes.end());
  }
};

struct Figures {
  int tool_cases = 0, detected = 0, surfaces_found = 0, tool_free = 0, false_tools = 0;
  Spread depth, tip, ilm, rpe;
  void Add(const Outcome& o) {
    if (!o.conditions.has_tool) {
      ++tool_free;
      false_tools += o.false_tool;
      return;
    }
    ++tool_cases;
    detected += o.detected;
    if (!o.detected) return;
    surfaces_found += !std::isnan(o.ilm_error) && !std::isnan(o.rpe_error);
    depth.Add(o.tip_depth_error);
    tip.Add(o.tip_error);
    ilm.Add(o.ilm_error);
    rpe.Add(o.rpe_error);
  }
  [[nodiscard]] double detection() const {
    return tool_cases ? static_cast<double>(detected) / tool_cases : 1.0;
  }
  [[nodiscard]] double found() const {
    return detected ? static_cast<double>(surfaces_found) / detected : 1.0;
  }
  [[nodiscard]] double clean() const {
    return tool_free ? 1.0 - static_cast<double>(false_tools) / tool_free : 1.0;
  }
  // The table's cells for these cases: "–" where there is nothing to say.
  [[nodiscard]] std::string Row(const std::string& label) const {
    const auto cell = [](double value, int decimals) {
      if (std::isnan(value)) return std::string(" – |");
      char buffer[32];
      std::snprintf(buffer, sizeof buffer, " %.*f |", decimals, value);
      return std::string(buffer);
    };
    const bool tools = tool_cases > 0, detections = detected > 0;
    const auto when = [](bool some, double value) { return some ? value : kNaN; };
    return "| " + label + " |" + cell(when(tools, tool_cases), 0) +
           cell(when(tools, 100.0 * detection()), 1) +
           cell(when(detections, depth.rms() / kUm), 2) +
           cell(when(detections, depth.median() / kUm), 2) +
           cell(when(detections, depth.worst() / kUm), 1) +
           cell(when(detections, tip.rms() / kUm), 2) + cell(when(detections, ilm.rms() / kUm), 2) +
           cell(when(detections, ilm.median() / kUm), 2) +
           cell(when(detections, rpe.rms() / kUm), 2) +
           cell(when(detections, rpe.median() / kUm), 2) +
           cell(when(detections, 100.0 * found()), 1) + cell(when(tool_free > 0, tool_free), 0) +
           cell(when(tool_free > 0, 100.0 * (1.0 - clean())), 1);
  }
};

void PrintTable(const std::vector<Outcome>& outcomes, const Figures& overall) {
  std::printf(
      "\n| condition | tool cases | detected %% | tip depth RMS µm | median µm | worst µm | tip "
      "3-D RMS µm | tip→ILM RMS µm | median µm | tip→RPE RMS µm | median µm | surfaces found %% | "
      "tool-free cases | false tool %% |\n"
      "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  // One row per bin, in the bins' order; each case counts in every bin it falls in.
  std::map<std::array<int, 2>, Figures> rows;
  std::map<std::array<int, 2>, std::string> labels;
  for (const Outcome& o : outcomes) {
    for (const test::ConditionBin& b : test::BScanConditionBins(o.conditions)) {
      rows[b.order].Add(o);
      labels[b.order] = b.condition + ": " + b.bin;
    }
  }
  for (const auto& [order, figures] : rows) {
    std::printf("%s\n", figures.Row(labels[order]).c_str());
  }
  std::printf("%s\n\n", overall.Row("**overall**").c_str());
}

// Perceives `tool_cases` randomized B-scans with the tool and `tool_free` without, seeds from
// `first_seed` (the tool-free ones are the same seeds' scenes without the tool), prints a line
// per case and the table, and checks the bars.
void Sweep(int tool_cases, int tool_free, std::uint64_t first_seed, const Bars& bars) {
  const auto start = std::chrono::steady_clock::now();
  std::vector<Outcome> outcomes;
  Figures overall;
  const Outcome* worst = nullptr;
  for (int i = 0; i < tool_cases + tool_free; ++i) {
    const bool with_tool = i < tool_cases;
    const std::uint64_t seed =
        first_seed + static_cast<std::uint64_t>(with_tool ? i : i - tool_cases);
    outcomes.push_back(PerceiveRandomized(
        test::SampleBScanConditions(seed, with_tool ? ToolMode::kTool : ToolMode::kNoTool)));
    overall.Add(outcomes.back());
    const Outcome& o = outcomes.back();
    const bool miss =
        with_tool ? !o.detected || std::abs(o.tip_depth_error) > 2 * kMaxTipDepthRms : o.false_tool;
    std::printf("  %s%s\n", miss ? "MISS " : "", o.line.c_str());
  }
  double render = 0.0, perceive = 0.0;
  for (const Outcome& o : outcomes) {
    render += o.render_seconds;
    perceive += o.perceive_seconds;
    if (o.detected && (!worst || std::abs(o.tip_depth_error) > std::abs(worst->tip_depth_error))) {
      worst = &o;
    }
  }
  std::printf(
      "[ info ] %d tool cases, %d tool-free; %.0f s (rendering %.1f s, perceiving %.2f s)\n",
      overall.tool_cases, overall.tool_free, SecondsSince(start), render, perceive);
  if (worst) std::printf("[ info ] worst tip depth: %s\n", worst->line.c_str());
  PrintTable(outcomes, overall);
  EXPECT_GE(overall.detection(), bars.min_detection);
  EXPECT_LE(overall.depth.rms(), bars.max_tip_depth_rms);
  EXPECT_LE(overall.depth.median(), bars.max_tip_depth_median);
  EXPECT_LE(overall.tip.rms(), bars.max_tip_rms);
  EXPECT_LE(overall.ilm.rms(), bars.max_ilm_rms);
  EXPECT_LE(overall.rpe.rms(), bars.max_rpe_rms);
  EXPECT_LE(overall.ilm.median(), bars.max_surface_median);
  EXPECT_LE(overall.rpe.median(), bars.max_surface_median);
  EXPECT_GE(overall.found(), bars.min_surfaces_found);
  EXPECT_GE(overall.clean(), bars.min_tool_free_clean);
}

#ifdef SCLERA_FULL_SWEEP

TEST(RandomizedBScanPerceptionSweep, AcceptanceSet) { Sweep(300, 200, 100'000, kAcceptance); }

#else

double AngleBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

// Depth of p_M along the volume's A-scans from sample 0's centre [m].
double DepthOf(const Volume& v, const Eigen::Vector3d& p_M) {
  return (p_M - v.origin()).dot(v.directions().col(v.depth_axis()).normalized());
}

// Geometric z in M of the phantom's surface `index` at (x, y), read at that very point: a 2 × 2
// scan of field 4|x| × 4|y| has its columns at (±|x|, ±|y|), and the anatomy depends on the seed
// and the depth range only.
double SurfaceZ(const PhantomOptions& scan, int index, double x, double y) {
  PhantomOptions o;
  o.kind = scan.kind;
  o.seed = scan.seed;
  o.randomize_anatomy = scan.randomize_anatomy;
  o.size = {2, 2, 2};
  o.field_of_view = {std::max(4 * std::abs(x), 1e-7), std::max(4 * std::abs(y), 1e-7),
                     scan.field_of_view.z()};
  const Phantom p = MakePhantom(o);
  const HeightMap& h = p.surfaces[static_cast<std::size_t>(index)].geometric;
  return h.origin.z() + h.at(x < 0 ? 0 : 1, y < 0 ? 0 : 1);
}

// The lowest point of a tool's distal end (a disk of radius r about the tip, perpendicular to the
// axis), found by walking its rim.
Eigen::Vector3d LowestRimPoint(const PhantomTool& tool) {
  const Eigen::Vector3d u = tool.axis.unitOrthogonal(), w = tool.axis.cross(u);
  Eigen::Vector3d lowest = tool.tip;
  for (int k = 0; k < 7200; ++k) {
    const double phi = 2 * std::numbers::pi * k / 7200;
    const Eigen::Vector3d q =
        tool.tip + tool.shaft_radius * (std::cos(phi) * u + std::sin(phi) * w);
    if (q.z() > lowest.z()) lowest = q;
  }
  return lowest;
}

std::string Describe(const BScanPerception& r) {
  char buffer[256];
  std::snprintf(buffer, sizeof buffer,
                "%s (%s): tip (%.4f, %.4f, %.4f) mm, depth %.1f um, B-scan %d column %.2f, %d "
                "columns, ILM %.1f um RPE %.1f um",
                std::string(ToString(r.status)).c_str(), r.reason, r.p_M_tip.x() / kMm,
                r.p_M_tip.y() / kMm, r.p_M_tip.z() / kMm, r.tip_depth / kUm, r.tip_bscan,
                r.tip_column, r.tool_columns, r.ilm_depth / kUm, r.rpe_depth / kUm);
  return buffer;
}

// The seeded subset guards what the perception reaches today on these B-scans (a
// characterization, not the acceptance: the figures measured at the commit that set them, each
// bar a stated margin short of its figure, so that a regression fails here); the acceptance bars
// are the acceptance set's (the `sweep` label), which it does not reach yet.
TEST(RandomizedBScanPerception, SeededSubset) {
  // Measured: 21 of 24 detected (87.5 %); tip depth RMS 31.9 µm (steep shafts on coarse lateral
  // pixels rule it: the rim's gap along the axis projects onto depth by the tangent of the
  // elevation), median 5.0 µm; 3-D RMS 41.3 µm; tip→ILM RMS 39.5 µm (median 11.0), tip→RPE RMS
  // 32.4 µm (median 14.1); both surfaces measured under 20 of the 21 tips; all 12 tool-free
  // B-scans clean. Margins: one case on each rate, 10 % on each RMS, 3 µm on each median.
  constexpr Bars kToday = {.min_detection = 20.0 / 24,
                           .max_tip_depth_rms = 35 * kUm,
                           .max_tip_depth_median = 8.0 * kUm,
                           .max_tip_rms = 45.5 * kUm,
                           .max_ilm_rms = 43.5 * kUm,
                           .max_rpe_rms = 35.7 * kUm,
                           .max_surface_median = 17.1 * kUm,
                           .min_surfaces_found = 19.0 / 21,
                           .min_tool_free_clean = 11.0 / 12};
  Sweep(24, 12, 1, kToday);
}

// Acceptance-set B-scans on which one measurement position took something else for the ILM (a
// floater, the haze) and the line through five positions was thrown 0.36–0.87 mm off (seeds
// 100052, 100078, 100119): a line that a gross outlier cannot move keeps the surfaces to their
// truth. The bounds catch such failures, not the acceptance's 10 µm (today 4–16 µm for the ILM,
// 24–36 µm for the RPE).
TEST(RandomizedBScanPerception, AnOutlierAmongThePositionsDoesNotMoveTheSurfaces) {
  for (const std::uint64_t seed : {100052, 100078, 100119}) {
    const BScanConditions c = test::SampleBScanConditions(seed, ToolMode::kTool);
    const RandomizedBScan scan = test::MakeRandomizedBScan(c);
    BScanPerceiver perceiver(
        OptionsFor(c.tool.shaft_radius, c.image.voxel_type, c.image.dynamic_range_db));
    const BScanPerception& r = perceiver.Perceive(scan.phantom.volume);
    ASSERT_EQ(r.status, BScanToolStatus::kOk) << scan.description;
    EXPECT_NEAR(r.ilm_depth, scan.truth.ilm_depth, 30 * kUm) << scan.description;
    EXPECT_NEAR(r.rpe_depth, scan.truth.rpe_depth, 50 * kUm) << scan.description;
  }
}

// ---------------------------------------------------------------------------------------------
// A known tool in the default phantom's B-scans (truth by construction).

// The default posterior phantom (seed 1, its anatomy and scanner: 25 µm lateral and 9.2 µm axial
// resolution, 8-bit voxels) as B-scans along x: 6 mm × 2.5 mm over 512 × 640 samples (11.7 µm
// and 3.9 µm pixels), one B-scan through y = 0 or a B5 cluster 15 µm apart, with a 0.25 mm tool
// heading +x at `elevation`, its tip 0.5 mm right of centre, `offset` off the middle plane, and
// its end's lowest point 100 µm above the ILM, or (`fraction` given) its tip that fraction of the
// way from the ILM to the RPE.
struct KnownScan {
  PhantomOptions options;
  PhantomTool tool;
  Phantom phantom;
  double ilm_depth = kNaN, rpe_depth = kNaN;  // at the tip's (x, y)
};

KnownScan MakeKnownScan(int bscans, double offset, double elevation = 30 * kDeg,
                        bool with_tool = true, double fraction = kNaN) {
  KnownScan k;
  PhantomOptions& o = k.options;
  o.size = {512, bscans, 640};
  o.field_of_view = {6 * kMm, bscans > 1 ? bscans * 15 * kUm : 11.7 * kUm, 2.5 * kMm};
  k.tool.shaft_radius = 0.125 * kMm;
  k.tool.axis = {std::cos(elevation), 0.0, std::sin(elevation)};
  k.tool.tip = {0.5 * kMm, offset, 0.0};
  const Eigen::Vector3d low = LowestRimPoint(k.tool);
  k.tool.tip.z() = SurfaceZ(o, 0, low.x(), low.y()) - 100 * kUm - low.z();
  if (!std::isnan(fraction)) {
    const double ilm = SurfaceZ(o, 0, k.tool.tip.x(), offset);
    k.tool.tip.z() = ilm + fraction * (SurfaceZ(o, 1, k.tool.tip.x(), offset) - ilm);
  }
  if (with_tool) o.tool = k.tool;
  k.phantom = MakePhantom(o);
  const Volume& v = k.phantom.volume;
  const Eigen::Vector3d& tip = k.tool.tip;
  k.ilm_depth = DepthOf(v, {tip.x(), tip.y(), SurfaceZ(o, 0, tip.x(), tip.y())});
  k.rpe_depth = DepthOf(v, {tip.x(), tip.y(), SurfaceZ(o, 1, tip.x(), tip.y())});
  return k;
}

BScanPerceptionOptions KnownOptions() {
  BScanPerceptionOptions o;
  o.tool.shaft_radius = 0.125 * kMm;
  return o;
}

TEST(BScanPerceiver, FindsAKnownToolAndTheRetinaBeneathItInOneBScan) {
  const KnownScan k = MakeKnownScan(1, 0.0);
  BScanPerceiver perceiver(KnownOptions());
  const BScanPerception& r = perceiver.Perceive(k.phantom.volume);
  ASSERT_EQ(r.status, BScanToolStatus::kOk) << Describe(r);
  const Volume& v = k.phantom.volume;
  const double tip_depth = DepthOf(v, k.tool.tip);
  // The acceptance's 10 µm in depth; in 3-D the rim is sampled every 11.7 µm and blurred by the
  // 25 µm lateral PSF: along the axis within a pixel and half the PSF's width, over cos 30°.
  EXPECT_NEAR(r.tip_depth, tip_depth, 10 * kUm) << Describe(r);
  const Eigen::Vector3d error = r.p_M_tip - k.tool.tip;
  const double along = error.dot(k.tool.axis);
  EXPECT_LE(std::abs(along), (11.7 * kUm + 12.5 * kUm) / std::cos(30 * kDeg)) << Describe(r);
  EXPECT_LE((error - along * k.tool.axis).norm(), 10 * kUm) << Describe(r);
  EXPECT_LE(AngleBetween(r.z_M_tool, k.tool.axis), 1 * kDeg);
  // From one B-scan the centerline lies in its plane, the axis too.
  EXPECT_NEAR(r.p_M_tip.y(), 0.0, 1e-9);
  EXPECT_NEAR(r.z_M_tool.y(), 0.0, 1e-9);
  EXPECT_NEAR(r.z_M_tool.norm(), 1.0, 1e-12);
  // The retina beneath the tip, and the distances as the header defines them. The acceptance's
  // 10 µm is the sweep's; here the surfaces are held to 15 µm, a characterization of today's
  // 10.4 µm (RPE): the shaft hides the retina under the tip, which is extrapolated from 0.13 mm
  // beyond it onward over a curving fundus.
  constexpr double kSurface = 15 * kUm;
  EXPECT_NEAR(r.ilm_depth, k.ilm_depth, kSurface) << Describe(r);
  EXPECT_NEAR(r.rpe_depth, k.rpe_depth, kSurface) << Describe(r);
  EXPECT_NEAR(r.tip_to_ilm, k.ilm_depth - tip_depth, kSurface) << Describe(r);
  EXPECT_NEAR(r.tip_to_rpe, k.rpe_depth - tip_depth, kSurface) << Describe(r);
  EXPECT_NEAR(r.tip_depth, DepthOf(v, r.p_M_tip), 1e-9);
  EXPECT_NEAR(r.tip_to_ilm, r.ilm_depth - r.tip_depth, 1e-12);
  EXPECT_NEAR(r.tip_to_rpe, r.rpe_depth - r.tip_depth, 1e-12);
  EXPECT_NEAR(r.depth_fraction, (r.tip_depth - r.ilm_depth) / (r.rpe_depth - r.ilm_depth), 1e-9);
  // The rim (where the shaft's top ends): r sin 30° beyond the tip along x, at A-scan
  // (x + 3 mm) / 11.72 µm − 0.5. Back from it the shaft's top (r / cos 30° above the axis) rises
  // by tan 30° per unit of x and leaves the range at z = 0: the A-scans between are on the tool.
  EXPECT_EQ(r.tip_bscan, 0);
  const double pixel = 6 * kMm / 512, e = 30 * kDeg, radius = k.tool.shaft_radius;
  const double rim_x = k.tool.tip.x() + radius * std::sin(e);
  const double rim = (rim_x + 3 * kMm) / pixel - 0.5;
  EXPECT_NEAR(r.tip_column, rim, 2.0 + 12.5 / 11.7) << Describe(r);
  const double exit_x = k.tool.tip.x() - (k.tool.tip.z() - radius / std::cos(e)) / std::tan(e);
  const double on_tool = (rim_x - exit_x) / pixel;
  EXPECT_NEAR(r.tool_columns, on_tool, 0.05 * on_tool + 3) << Describe(r);
  // The rim between two A-scans 11.7 µm apart, 11.7 µm / cos 30° along the axis: a uniform
  // spread over √12.
  EXPECT_NEAR(r.tip_uncertainty, pixel / std::cos(e) / std::sqrt(12.0), 0.2 * kUm) << Describe(r);
}

TEST(BScanPerceiver, MeasuresTheCenterlinesOffsetFromAClusterOfFiveBScans) {
  // The tip 30 µm off the middle plane (its B-scans at −30…30 µm): a cluster sees it; reporting
  // the tip in the middle plane would be 30 µm off.
  const KnownScan k = MakeKnownScan(5, 30 * kUm);
  BScanPerceiver perceiver(KnownOptions());
  const BScanPerception& r = perceiver.Perceive(k.phantom.volume);
  ASSERT_EQ(r.status, BScanToolStatus::kOk) << Describe(r);
  EXPECT_NEAR(r.p_M_tip.y(), 30 * kUm, 10 * kUm) << Describe(r);
  EXPECT_NEAR(r.tip_depth, DepthOf(k.phantom.volume, k.tool.tip), 10 * kUm) << Describe(r);
  const Eigen::Vector3d error = r.p_M_tip - k.tool.tip;
  const double along = error.dot(k.tool.axis);
  EXPECT_LE(std::abs(along), (11.7 * kUm + 12.5 * kUm) / std::cos(30 * kDeg)) << Describe(r);
  EXPECT_LE((error - along * k.tool.axis).norm(), 10 * kUm) << Describe(r);
  EXPECT_LE(AngleBetween(r.z_M_tool, k.tool.axis), 2 * kDeg) << Describe(r);
  // As in one B-scan: a characterization of today's 13.7 µm (ILM); the sweep holds the 10 µm.
  EXPECT_NEAR(r.ilm_depth, k.ilm_depth, 15 * kUm) << Describe(r);
  EXPECT_NEAR(r.rpe_depth, k.rpe_depth, 15 * kUm) << Describe(r);
  // The B-scan nearest the tip (y = 30 µm: the last).
  EXPECT_EQ(r.tip_bscan, 4) << Describe(r);
}

TEST(BScanPerceiver, FindsATipInsertedIntoTheRetina) {
  // The subretinal approach: the tip's centre halfway from the ILM to the RPE (about 120 µm
  // below the ILM), the shaft through the retina behind it.
  const KnownScan k = MakeKnownScan(1, 0.0, 30 * kDeg, true, 0.5);
  BScanPerceiver perceiver(KnownOptions());
  const BScanPerception& r = perceiver.Perceive(k.phantom.volume);
  ASSERT_EQ(r.status, BScanToolStatus::kOk) << Describe(r);
  const double tip_depth = DepthOf(k.phantom.volume, k.tool.tip);
  EXPECT_NEAR(r.tip_depth, tip_depth, 10 * kUm) << Describe(r);
  EXPECT_NEAR(r.tip_to_ilm, k.ilm_depth - tip_depth, 10 * kUm) << Describe(r);
  EXPECT_NEAR(r.tip_to_rpe, k.rpe_depth - tip_depth, 10 * kUm) << Describe(r);
  // 10 µm of tip and 10 µm of surface error over the retina's thickness.
  EXPECT_NEAR(r.depth_fraction, 0.5, 20 * kUm / (k.rpe_depth - k.ilm_depth)) << Describe(r);
}

TEST(BScanPerceiver, ReportsNoToolInTheSameBScanWithoutOne) {
  for (const int bscans : {1, 5}) {
    const KnownScan k = MakeKnownScan(bscans, 0.0, 30 * kDeg, false);
    BScanPerceiver perceiver(KnownOptions());
    const BScanPerception& r = perceiver.Perceive(k.phantom.volume);
    EXPECT_EQ(r.status, BScanToolStatus::kNoTool) << bscans << ": " << Describe(r);
    EXPECT_TRUE(r.p_M_tip.array().isNaN().all()) << Describe(r);
  }
}

TEST(BScanPerceiver, ReportsNoTipWhereThePlaneMissesTheToolsEnd) {
  BScanPerceiver perceiver(KnownOptions());
  KnownScan k = MakeKnownScan(1, 0.0, 30 * kDeg, false);
  PhantomOptions o = k.options;
  // Beside the plane (2 r off it), parallel: the B-scan shows no tool at all.
  PhantomTool beside = k.tool;
  beside.tip.y() = 2 * beside.shaft_radius;
  o.tool = beside;
  const Phantom p = MakePhantom(o);
  const BScanPerception& r = perceiver.Perceive(p.volume);
  EXPECT_NE(r.status, BScanToolStatus::kOk) << Describe(r);
  // Crossing the plane at 30° in azimuth, its tip 0.3 mm beside it: the plane cuts the shaft
  // 0.69 mm back from the tip (x ≈ 0, 0.35 mm above the tip), a run of about 0.6 mm of its
  // centerline that ends, at both ends, where the shaft leaves the plane.
  PhantomTool crossing = k.tool;
  const double e = 30 * kDeg, azimuth = 30 * kDeg;
  crossing.axis = {std::cos(e) * std::cos(azimuth), std::cos(e) * std::sin(azimuth), std::sin(e)};
  crossing.tip.y() = 0.3 * kMm;
  o.tool = crossing;
  const Phantom q = MakePhantom(o);
  // The shaft is in the B-scan: its shadow hides the ILM over 0.4 mm or more.
  int shadowed = 0;
  for (std::int64_t ix = 0; ix < 512; ++ix) shadowed += std::isnan(q.surfaces[0].image.at(ix, 0));
  ASSERT_GT(shadowed * 6 * kMm / 512, 0.4 * kMm);
  const BScanPerception& s = perceiver.Perceive(q.volume);
  EXPECT_NE(s.status, BScanToolStatus::kOk) << Describe(s);
}

TEST(BScanPerceiver, RejectsInvalidOptionsAndVolumesLargerThanReserved) {
  for (const double radius : {0.0, -1e-4, kNaN}) {
    BScanPerceptionOptions o;
    o.tool.shaft_radius = radius;
    try {
      BScanPerceiver perceiver(o);
      ADD_FAILURE() << "shaft_radius " << radius << " accepted";
    } catch (const std::invalid_argument& error) {
      EXPECT_TRUE(std::regex_search(error.what(), std::regex("shaft_radius"))) << error.what();
    }
  }
  const KnownScan one = MakeKnownScan(1, 0.0);
  const KnownScan five = MakeKnownScan(5, 0.0);
  const auto perceive = [](const Volume& v, std::int64_t rows, std::int64_t columns,
                           std::int64_t bscans) {
    BScanPerceptionOptions o = KnownOptions();
    o.max_rows = rows;
    o.max_columns = columns;
    o.max_bscans = bscans;
    BScanPerceiver perceiver(o);
    (void)perceiver.Perceive(v);
  };
  // Exactly the reserved sizes are accepted, one more of any is not.
  EXPECT_NO_THROW(perceive(five.phantom.volume, 640, 512, 5));
  EXPECT_THROW(perceive(one.phantom.volume, 639, 512, 5), std::invalid_argument);
  EXPECT_THROW(perceive(one.phantom.volume, 640, 511, 5), std::invalid_argument);
  EXPECT_THROW(perceive(five.phantom.volume, 640, 512, 4), std::invalid_argument);
}

// The same B-scans stored depth last instead of first: voxel (k, x, y) becomes (x, y, k).
Volume DepthLast(const Volume& v) {
  Eigen::Matrix3d d;
  d << v.directions().col(1), v.directions().col(2), v.directions().col(0);
  Volume out(v.type(), {v.size(1), v.size(2), v.size(0)}, v.origin(), d);
  for (std::int64_t y = 0; y < v.size(2); ++y) {
    for (std::int64_t x = 0; x < v.size(1); ++x) {
      for (std::int64_t k = 0; k < v.size(0); ++k) {
        out.SetValue(out.Offset(x, y, k), v.ValueAt(k, x, y));
      }
    }
  }
  return out;
}

TEST(BScanPerceiver, GivesTheSameResultWhateverTheAxisOrderAndVoxelType) {
  for (const int bscans : {1, 5}) {
    const KnownScan k = MakeKnownScan(bscans, 0.0);
    BScanPerceiver perceiver(KnownOptions());
    const BScanPerception reference = perceiver.Perceive(k.phantom.volume);
    ASSERT_EQ(reference.status, BScanToolStatus::kOk) << Describe(reference);
    // The same voxels in the other order: the same numbers.
    const BScanPerception reordered = perceiver.Perceive(DepthLast(k.phantom.volume));
    ASSERT_EQ(reordered.status, BScanToolStatus::kOk) << Describe(reordered);
    EXPECT_LT((reordered.p_M_tip - reference.p_M_tip).norm(), 1e-12) << Describe(reordered);
    EXPECT_LT(AngleBetween(reordered.z_M_tool, reference.z_M_tool), 1e-9);
    EXPECT_NEAR(reordered.tip_depth, reference.tip_depth, 1e-12);
    EXPECT_NEAR(reordered.ilm_depth, reference.ilm_depth, 1e-12);
    EXPECT_NEAR(reordered.rpe_depth, reference.rpe_depth, 1e-12);
    EXPECT_NEAR(reordered.tip_to_ilm, reference.tip_to_ilm, 1e-12);
    EXPECT_NEAR(reordered.tip_to_rpe, reference.tip_to_rpe, 1e-12);
    EXPECT_NEAR(reordered.tip_column, reference.tip_column, 1e-9);
    EXPECT_EQ(reordered.tip_bscan, reference.tip_bscan);
    EXPECT_EQ(reordered.tool_columns, reference.tool_columns);
    // The same scan rendered as 16-bit and as float (dB) voxels: 8-bit voxels step by 0.19 dB,
    // which moves an edge's sub-sample placement by a small part of the 3.9 µm sample; and the
    // surfaces' edges lie halfway between their dark and bright levels, and the 8-bit display
    // clips the vitreous' noise at its black level where float voxels keep it (up to a sample).
    for (const VoxelType type : {VoxelType::kUInt16, VoxelType::kFloat32}) {
      PhantomOptions o = k.options;
      o.voxel_type = type;
      const Phantom other = MakePhantom(o);
      BScanPerceiver typed(OptionsFor(0.125 * kMm, type, o.scanner.dynamic_range_db));
      const BScanPerception& r = typed.Perceive(other.volume);
      ASSERT_EQ(r.status, BScanToolStatus::kOk) << ToString(type) << ": " << Describe(r);
      EXPECT_NEAR(r.tip_depth, reference.tip_depth, 2 * kUm) << ToString(type) << Describe(r);
      EXPECT_LT((r.p_M_tip - reference.p_M_tip).norm(), 6 * kUm) << ToString(type) << Describe(r);
      EXPECT_NEAR(r.ilm_depth, reference.ilm_depth, 4 * kUm) << ToString(type) << Describe(r);
      EXPECT_NEAR(r.rpe_depth, reference.rpe_depth, 4 * kUm) << ToString(type) << Describe(r);
    }
  }
}

TEST(BScanPerceiver, DoesNotAllocateOnceBuilt) {
  const KnownScan k = MakeKnownScan(5, 0.0);
  const KnownScan free = MakeKnownScan(5, 0.0, 30 * kDeg, false);
  const KnownScan one = MakeKnownScan(1, 0.0, 40 * kDeg);
  const Volume last = DepthLast(k.phantom.volume);
  BScanPerceiver perceiver(KnownOptions());
  ASSERT_EQ(perceiver.Perceive(k.phantom.volume).status, BScanToolStatus::kOk);
  // Again, then other scans within the reserved sizes: a cluster without a tool, one B-scan, and
  // the cluster stored depth last (gathered per A-scan). The statuses are checked after the
  // counts are read (a failing expectation allocates its message).
  const long before = test::Allocations(), thread_before = test::ThreadAllocations();
  const std::array<BScanToolStatus, 4> statuses = {
      perceiver.Perceive(k.phantom.volume).status, perceiver.Perceive(free.phantom.volume).status,
      perceiver.Perceive(one.phantom.volume).status, perceiver.Perceive(last).status};
  const long made = test::Allocations() - before;
  const long thread_made = test::ThreadAllocations() - thread_before;
  EXPECT_EQ(thread_made, 0);
  EXPECT_EQ(made, 0);  // nor by threads of its own
  EXPECT_EQ(statuses,
            (std::array<BScanToolStatus, 4>{BScanToolStatus::kOk, BScanToolStatus::kNoTool,
                                            BScanToolStatus::kOk, BScanToolStatus::kOk}));
}

// The generator itself.

TEST(RandomizedBScan, SameSeedSameBScanAndWithoutTheToolTheSameScene) {
  const BScanConditions a = test::SampleBScanConditions(3, ToolMode::kTool);
  const BScanConditions b = test::SampleBScanConditions(3, ToolMode::kTool);
  EXPECT_EQ(test::Describe(a), test::Describe(b));
  EXPECT_NE(test::Describe(a), test::Describe(test::SampleBScanConditions(4, ToolMode::kTool)));
  const RandomizedBScan sa = test::MakeRandomizedBScan(a), sb = test::MakeRandomizedBScan(b);
  const Volume& va = sa.phantom.volume;
  ASSERT_EQ(va.byte_count(), sb.phantom.volume.byte_count());
  EXPECT_TRUE(std::equal(va.bytes(), va.bytes() + va.byte_count(), sb.phantom.volume.bytes()));
  // Without the tool: the same sizes and scene; A-scans well beyond the tip (the rim and 4 σ of
  // the lateral PSF's blur of its return) the very same voxels, and the tool's A-scans not.
  const BScanConditions c = test::SampleBScanConditions(3, ToolMode::kNoTool);
  EXPECT_FALSE(c.has_tool);
  const RandomizedBScan sc = test::MakeRandomizedBScan(c);
  const Volume& vc = sc.phantom.volume;
  ASSERT_EQ(vc.sizes(), va.sizes());
  const std::array<int, 2> lateral = va.lateral_axes();
  const int depth = va.depth_axis();
  const double beyond = sa.truth.rim_column +
                        a.heading * (1 + 4 * a.image.lateral_resolution / 2.3548 / a.lateral_pixel);
  int same = 0, differing = 0;
  for (std::int64_t ix = 0; ix < va.size(lateral[0]); ++ix) {
    const bool clear = a.heading > 0 ? ix > beyond : ix < beyond;
    bool equal = true;
    for (std::int64_t k = 0; k < va.size(depth); ++k) {
      std::array<std::int64_t, 3> i{};
      i[lateral[0]] = ix;
      i[lateral[1]] = sa.truth.tip_bscan;
      i[depth] = k;
      equal = equal && va.ValueAt(i[0], i[1], i[2]) == vc.ValueAt(i[0], i[1], i[2]);
    }
    if (clear) {
      EXPECT_TRUE(equal) << ix;
      ++same;
    } else {
      differing += !equal;
    }
  }
  EXPECT_GT(same, 20);
  EXPECT_GT(differing * a.lateral_pixel, 0.4 * kMm);
}

TEST(RandomizedBScan, ConditionsCoverTheirRanges) {
  constexpr int kDraws = 60;
  int clusters = 0, plus_x = 0, redrawn = 0;
  std::map<test::TipPlacement, int> placements;
  double min_px = 1, max_px = 0, min_ax = 1, max_ax = 0, min_d = 1, max_d = 0, min_e = 1, max_e = 0,
         max_aim = 0;
  for (std::uint64_t seed = 0; seed < kDraws; ++seed) {
    const BScanConditions c = test::SampleBScanConditions(seed, ToolMode::kTool);
    const std::string what = test::Describe(c);
    ASSERT_TRUE(c.has_tool);
    ASSERT_GE(c.columns, 256) << what;
    ASSERT_LE(c.columns, 1024) << what;
    ASSERT_GE(c.lateral_pixel, 5 * kUm) << what;
    ASSERT_LE(c.lateral_pixel, 40 * kUm) << what;
    ASSERT_LE(c.columns * c.lateral_pixel, 12 * kMm + 1e-12) << what;
    ASSERT_GE(c.rows, 512) << what;
    ASSERT_LE(c.rows, 1024) << what;
    ASSERT_GE(c.axial_pixel, 3 * kUm) << what;
    ASSERT_LE(c.axial_pixel, 12 * kUm) << what;
    ASSERT_NEAR(c.depth_range, c.rows * c.axial_pixel, 1e-12) << what;
    // As close to the drawn 1.5–3.5 mm range as 512–1024 rows allow, unless grown for the tool.
    if (!c.range_grown) {
      ASSERT_EQ(c.rows, std::clamp<std::int64_t>(std::lround(c.drawn_depth_range / c.axial_pixel),
                                                 512, 1024))
          << what;
    }
    ASSERT_TRUE(c.bscan_count == 1 || c.bscan_count == 5) << what;
    if (c.bscan_count == 5) {
      ASSERT_GE(c.bscan_spacing, 5 * kUm) << what;
      ASSERT_LE(c.bscan_spacing, 30 * kUm) << what;
    }
    // Posterior, geometric depth, no motion; the phantom is asked for these very B-scans.
    const PhantomOptions o = test::ToPhantomOptions(c);
    ASSERT_EQ(o.kind, EyeKind::kPosterior);
    ASSERT_FALSE(o.optics);
    ASSERT_EQ(o.motion.lateral_rms, 0.0);
    ASSERT_EQ(o.motion.axial_rms, 0.0);
    ASSERT_EQ(o.size, (std::array<std::int64_t, 3>{c.columns, c.bscan_count, c.rows})) << what;
    ASSERT_NEAR(o.field_of_view.x(), c.columns * c.lateral_pixel, 1e-12);
    ASSERT_NEAR(o.field_of_view.z(), c.depth_range, 1e-12);
    if (c.bscan_count == 5) {
      ASSERT_NEAR(o.field_of_view.y(), 5 * c.bscan_spacing, 1e-12);
    }
    ASSERT_TRUE(o.tool.has_value());
    // The tool.
    const double r = c.tool.shaft_radius;
    ASSERT_GE(2 * r, 0.1 * kMm) << what;
    ASSERT_LE(2 * r, 0.6 * kMm) << what;
    ASSERT_GE(c.elevation, 10 * kDeg) << what;
    ASSERT_LE(c.elevation, 60 * kDeg) << what;
    ASSERT_NEAR(c.tool.axis.norm(), 1.0, 1e-12);
    ASSERT_NEAR(std::asin(c.tool.axis.z()), c.elevation, 1e-12);
    // Heading ±x within the aiming error.
    const double aim = std::atan2(c.heading * c.tool.axis.y(), c.heading * c.tool.axis.x());
    ASSERT_GT(c.heading * c.tool.axis.x(), 0.0) << what;
    ASSERT_LE(std::abs(aim), 5 * kDeg + 1e-12) << what;
    ASSERT_NEAR(aim, c.aim_error, 1e-12) << what;
    const double max_offset =
        c.bscan_count == 5 ? std::min(0.5 * r, 50 * kUm) : std::min(0.25 * r, 25 * kUm);
    ASSERT_LE(std::abs(c.tool.tip.y()), max_offset + 1e-15) << what;
    ASSERT_EQ(c.tool.tip.y(), c.plane_offset);
    // The tip in the field, 0.3 mm from either end; ≥ 0.5 mm of shaft in view.
    ASSERT_LE(std::abs(c.tool.tip.x()), 0.5 * (c.columns - 1) * c.lateral_pixel - 0.3 * kMm)
        << what;
    ASSERT_GE(c.shaft_in_view, 0.5 * kMm) << what;
    ASSERT_NEAR(c.shaft_in_view, test::ShaftInBScans(c.tool, c), 1e-12);
    if (c.placement == test::TipPlacement::kInserted) {
      ASSERT_GE(c.fraction, 0.1) << what;
      ASSERT_LE(c.fraction, 0.9) << what;
    } else {
      const std::array<double, 4> edges = {0.0, 10 * kUm, 100 * kUm, 300 * kUm};
      const auto bin = static_cast<std::size_t>(c.placement);
      ASSERT_GE(c.gap, edges[bin]) << what;
      ASSERT_LE(c.gap, edges[bin + 1]) << what;
    }
    clusters += c.bscan_count == 5;
    plus_x += c.heading > 0;
    redrawn += c.tool_redrawn;
    ++placements[c.placement];
    min_px = std::min(min_px, c.lateral_pixel);
    max_px = std::max(max_px, c.lateral_pixel);
    min_ax = std::min(min_ax, c.axial_pixel);
    max_ax = std::max(max_ax, c.axial_pixel);
    min_d = std::min(min_d, 2 * r);
    max_d = std::max(max_d, 2 * r);
    min_e = std::min(min_e, c.elevation);
    max_e = std::max(max_e, c.elevation);
    max_aim = std::max(max_aim, std::abs(aim));
  }
  // Half clusters, half each heading, half inserted; the ranges' ends reached.
  for (const int n : {clusters, plus_x, placements[test::TipPlacement::kInserted]}) {
    EXPECT_GT(n, kDraws / 4);
    EXPECT_LT(n, 3 * kDraws / 4);
  }
  for (const test::TipPlacement p :
       {test::TipPlacement::kTouching, test::TipPlacement::kNear, test::TipPlacement::kFree}) {
    EXPECT_GT(placements[p], kDraws / 12) << test::ToString(p);
  }
  EXPECT_LE(redrawn, kDraws / 10);
  EXPECT_LT(min_px, 7 * kUm);
  EXPECT_GT(max_px, 30 * kUm);
  EXPECT_LT(min_ax, 4 * kUm);
  EXPECT_GT(max_ax, 11 * kUm);
  EXPECT_LT(min_d, 0.15 * kMm);
  EXPECT_GT(max_d, 0.55 * kMm);
  EXPECT_LT(min_e, 15 * kDeg);
  EXPECT_GT(max_e, 55 * kDeg);
  EXPECT_GT(max_aim, 4 * kDeg);
}

TEST(RandomizedBScan, TruthIsThePhantomsOwn) {
  int above = 0, inserted = 0;
  for (std::uint64_t seed = 20; seed < 32; ++seed) {
    const RandomizedBScan s =
        test::MakeRandomizedBScan(test::SampleBScanConditions(seed, ToolMode::kTool));
    const BScanConditions& c = s.conditions;
    const test::BScanTruth& t = s.truth;
    const Volume& v = s.phantom.volume;
    const PhantomOptions& o = s.phantom.options;
    const std::string what = s.description;
    const std::array<int, 2> lateral = v.lateral_axes();
    const Eigen::Vector3d& tip = c.tool.tip;
    // The tip inside the scan: over the A-scans, by the plane nearest to it, in the range.
    const Eigen::Vector3d index = v.MToIndex(tip);
    EXPECT_GE(index[lateral[0]], 0.3 * kMm / c.lateral_pixel - 0.5) << what;
    EXPECT_LE(index[lateral[0]], c.columns - 0.5 - 0.3 * kMm / c.lateral_pixel) << what;
    const double nearest = c.bscan_count > 1 ? std::round(tip.y() / c.bscan_spacing) + 2 : 0;
    EXPECT_EQ(t.tip_bscan, std::clamp(nearest, 0.0, c.bscan_count - 1.0)) << what;
    if (c.bscan_count > 1) {
      // (The tip may lie beyond a narrow cluster's outer plane: its offset is up to 50 µm.)
      EXPECT_NEAR(t.tip_bscan, std::clamp(index[lateral[1]], 0.0, 4.0), 0.5 + 1e-9) << what;
    }
    EXPECT_NEAR(t.tip_depth, index[v.depth_axis()] * c.axial_pixel, 1e-12) << what;
    EXPECT_GT(t.tip_depth, 0.0) << what;
    // The surfaces at the tip, as this test reads the phantom: the same anatomy.
    const double ilm = DepthOf(v, {tip.x(), tip.y(), SurfaceZ(o, 0, tip.x(), tip.y())});
    const double rpe = DepthOf(v, {tip.x(), tip.y(), SurfaceZ(o, 1, tip.x(), tip.y())});
    EXPECT_NEAR(t.ilm_depth, ilm, 1e-9) << what;
    EXPECT_NEAR(t.rpe_depth, rpe, 1e-9) << what;
    EXPECT_LT(t.rpe_depth, (c.rows - 1) * c.axial_pixel) << what;
    EXPECT_NEAR(t.tip_to_ilm, ilm - t.tip_depth, 1e-9);
    EXPECT_NEAR(t.tip_to_rpe, rpe - t.tip_depth, 1e-9);
    EXPECT_NEAR(t.depth_fraction, (t.tip_depth - ilm) / (rpe - ilm), 1e-9);
    // ... and the rendered B-scan's: its geometric ILM at the A-scans around the tip's x, in the
    // plane nearest the tip, is that read at those A-scans (depth convention, depth range and
    // seed the rendered ones); its image ILM just beyond the tool (unshadowed) is the geometric
    // one, within the fundus' slope times the distance of the tip.
    const HeightMap& geometric = s.phantom.surfaces[0].geometric;
    const HeightMap& image = s.phantom.surfaces[0].image;
    const auto column_x = [&](std::int64_t ix) {
      return (geometric.origin + geometric.directions.col(0) * static_cast<double>(ix)).x();
    };
    const double plane_y =
        (geometric.origin + geometric.directions.col(1) * static_cast<double>(t.tip_bscan)).y();
    const auto near = static_cast<std::int64_t>(std::floor(index[lateral[0]]));
    for (const std::int64_t ix : {near, near + 1}) {
      for (const int surface : {0, 1}) {
        const double read = SurfaceZ(o, surface, column_x(ix), plane_y) - v.origin().z();
        EXPECT_NEAR(
            s.phantom.surfaces[static_cast<std::size_t>(surface)].geometric.at(ix, t.tip_bscan),
            read, 1e-8)  // float maps
            << what;
      }
    }
    const double beyond =
        t.rim_column + c.heading * (1 + 2 * c.image.lateral_resolution / c.lateral_pixel);
    const auto first =
        static_cast<std::int64_t>(c.heading > 0 ? std::ceil(beyond) : std::floor(beyond));
    ASSERT_GE(first, 0) << what;
    ASSERT_LT(first, c.columns) << what;
    const double seen = image.at(first, t.tip_bscan);
    ASSERT_FALSE(std::isnan(seen)) << what;
    EXPECT_NEAR(seen, geometric.at(first, t.tip_bscan), 0.01 * kUm) << what;
    EXPECT_NEAR(seen, ilm, 0.5 * std::hypot(column_x(first) - tip.x(), plane_y - tip.y()) + 1 * kUm)
        << what;
    // The tool in the B-scan nearest it: its shadow covers the shaft in view (each A-scan the
    // shaft's top passes over, ≥ cos(elevation) · 0.5 mm of x), and it never enters the retina
    // where it lies above (the deepest point of the tool under each A-scan is above the ILM).
    int shadowed = 0;
    for (std::int64_t ix = 0; ix < c.columns; ++ix) {
      shadowed +=
          std::isnan(image.at(ix, t.tip_bscan)) && !std::isnan(geometric.at(ix, t.tip_bscan));
    }
    EXPECT_GE(shadowed * c.lateral_pixel,
              std::cos(c.elevation) * c.shaft_in_view - 2 * c.lateral_pixel)
        << what;
    if (c.placement == test::TipPlacement::kInserted) {
      ++inserted;
      EXPECT_NEAR(t.depth_fraction, c.fraction, 1e-6) << what;
      EXPECT_GT(t.tip_to_rpe, 0.0) << what;
      EXPECT_LT(t.tip_to_ilm, 0.0) << what;
      continue;
    }
    ++above;
    const Eigen::Vector3d low = LowestRimPoint(c.tool);
    const double gap = SurfaceZ(o, 0, low.x(), low.y()) - low.z();
    EXPECT_NEAR(gap, c.gap, 0.05 * kUm) << what;
    const Eigen::Vector3d& a = c.tool.axis;
    const double r = c.tool.shaft_radius;
    for (std::int64_t ix = 0; ix < c.columns; ++ix) {
      // The vertical line through A-scan ix meets the cylinder (r about the axis, behind the tip)
      // between its two roots; the deeper is the tool's bottom there.
      const Eigen::Vector3d q(column_x(ix), plane_y, 0.0);
      const Eigen::Vector3d w = q - c.tool.tip, d = Eigen::Vector3d::UnitZ();
      const Eigen::Vector3d dp = d - d.dot(a) * a, wp = w - w.dot(a) * a;
      const double A = dp.squaredNorm(), B = 2 * dp.dot(wp), C = wp.squaredNorm() - r * r;
      const double disc = B * B - 4 * A * C;
      if (disc < 0) continue;
      const double z_bottom = (-B + std::sqrt(disc)) / (2 * A);
      if ((q + z_bottom * d - c.tool.tip).dot(a) > 0.0) continue;  // beyond the end
      EXPECT_LE(z_bottom, v.origin().z() + geometric.at(ix, t.tip_bscan) + 1 * kUm)
          << what << " at A-scan " << ix;
    }
  }
  EXPECT_GT(above, 2);
  EXPECT_GT(inserted, 2);
}

TEST(RandomizedBScan, ShaftInBScansClipsTheCenterlineToTheView) {
  // 101 A-scans 10 µm apart (x from −0.5 to 0.5 mm), a 1 mm range; a tool of r = 0.1 mm heading
  // +x 30° down, its tip at (0.2, 0, 0.5) mm. Back from the tip the top of the shaft (r / cos 30°
  // above the axis) reaches the top of the range at s = (0.5 − 0.11547) / sin 30° = 0.76906 mm,
  // before the centerline reaches the first A-scan at s = 0.7 / cos 30° = 0.80829 mm.
  BScanConditions c;
  c.columns = 101;
  c.lateral_pixel = 10 * kUm;
  c.rows = 1000;
  c.axial_pixel = 1 * kUm;
  c.depth_range = 1 * kMm;
  PhantomTool tool;
  tool.shaft_radius = 0.1 * kMm;
  const double e = 30 * kDeg;
  tool.axis = {std::cos(e), 0.0, std::sin(e)};
  tool.tip = {0.2 * kMm, 0.0, 0.5 * kMm};
  EXPECT_NEAR(test::ShaftInBScans(tool, c), (0.5 * kMm - 0.1 * kMm / std::cos(e)) / std::sin(e),
              2 * kUm);
  // Deeper, the first A-scan ends it.
  tool.tip.z() = 0.9 * kMm;
  EXPECT_NEAR(test::ShaftInBScans(tool, c), 0.7 * kMm / std::cos(e), 2 * kUm);
  // 10° off in azimuth, the centerline drifts from the plane by sin 10° per unit of its
  // horizontal part: r / 2 away (perpendicular to the axis) at s = 0.05 mm / (cos 30° sin 10°
  // √(1 − a_y²)).
  const double az = 10 * kDeg;
  tool.axis = {std::cos(e) * std::cos(az), std::cos(e) * std::sin(az), std::sin(e)};
  const double ay = tool.axis.y();
  EXPECT_NEAR(test::ShaftInBScans(tool, c),
              0.05 * kMm / (std::cos(e) * std::sin(az) * std::sqrt(1 - ay * ay)), 2 * kUm);
  // A cluster of five planes 20 µm apart holds it 40 µm longer (its outer plane at y = −40 µm
  // takes over: the centerline drifts toward −y).
  c.bscan_count = 5;
  c.bscan_spacing = 20 * kUm;
  EXPECT_NEAR(test::ShaftInBScans(tool, c),
              (0.05 * kMm / std::sqrt(1 - ay * ay) + 40 * kUm) / (std::cos(e) * std::sin(az)),
              2 * kUm);
  // A plane beside the tip by more than r / 2: nothing in view.
  tool.tip.y() = 0.2 * kMm;
  EXPECT_EQ(test::ShaftInBScans(tool, c), 0.0);
}

#endif

}  // namespace
}  // namespace sclera
