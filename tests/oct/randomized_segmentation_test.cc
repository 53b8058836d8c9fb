// Segmentation on domain-randomized scans: per label, the mean absolute error against
// the phantom's image truth and the share of the A-scans showing the surface where it was
// found, per condition; surfaces a scan does not show reported absent. The ordinary program runs
// a seeded subset; built with SCLERA_FULL_SWEEP (the `sweep` label) it runs the acceptance set.

#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "geometry/oct/segmentation.h"
#include "tests/support/randomized_scan.h"

namespace sclera {
namespace {

using test::RandomizedScan;
using test::ScanConditions;
using test::ToolMode;

// Acceptance bars.
constexpr double kMaxMae = 2.0;          // [axial samples]
constexpr double kMinFound = 0.95;       // of the A-scans where the surface is visible
constexpr double kMinAbsentRight = 1.0;  // of the scans that do not show a surface

// What a sweep must reach for one label.
struct Bars {
  double max_mae = kMaxMae;
  double min_found = kMinFound;  // 0: not asserted (see the subsets)
  double min_absent_right = kMinAbsentRight;
  double max_found_hidden = 1.0;  // of the A-scans where the surface is absent or hidden
};
using BarsOf = std::map<std::string, Bars>;  // labels not listed: the acceptance bars

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// One label's counts, over one scan or many.
struct Tally {
  std::int64_t visible = 0;   // A-scans whose truth is present (in range, not hidden)
  std::int64_t found = 0;     // of those, where the segmentation gave a depth
  double error = 0.0;         // Σ |found − truth| over them [axial samples]
  std::int64_t hidden = 0;    // A-scans whose truth is absent, out of range or hidden
  std::int64_t invented = 0;  // of those, where the segmentation gave a depth
  int absent_scans = 0;       // scans not showing the surface at all
  int absent_reported = 0;    // of those, where the segmentation found it nowhere

  void Add(const Tally& t) {
    visible += t.visible;
    found += t.found;
    error += t.error;
    hidden += t.hidden;
    invented += t.invented;
    absent_scans += t.absent_scans;
    absent_reported += t.absent_reported;
  }
  [[nodiscard]] double mae() const { return found ? error / found : 0.0; }
  [[nodiscard]] double found_fraction() const {
    return visible ? static_cast<double>(found) / visible : 1.0;
  }
  [[nodiscard]] double absent_right() const {
    return absent_scans ? static_cast<double>(absent_reported) / absent_scans : 1.0;
  }
  [[nodiscard]] double found_hidden() const {
    return hidden ? static_cast<double>(invented) / hidden : 0.0;
  }
};

struct Outcome {
  ScanConditions conditions;
  std::vector<Tally> labels;  // SurfaceLabels order
  std::string line;
  double render_seconds = 0.0, segment_seconds = 0.0;
};

Outcome SegmentRandomized(const ScanConditions& c) {
  Outcome out;
  out.conditions = c;
  auto start = std::chrono::steady_clock::now();
  const RandomizedScan scan = test::MakeRandomizedScan(c);
  out.render_seconds = SecondsSince(start);
  SegmentationOptions options;
  options.kind = c.kind;
  // The scanner's displayed range and axial resolution are settings its user knows; the
  // display's gamma, offset and saturation are not told.
  options.display_range_db = c.dynamic_range_db;
  options.axial_resolution = c.axial_resolution;
  start = std::chrono::steady_clock::now();
  const std::vector<LabelledSurface> found = SegmentSurfaces(scan.phantom.volume, options);
  out.segment_seconds = SecondsSince(start);
  const Volume& v = scan.phantom.volume;
  const double dd = v.spacing(v.depth_axis());
  out.line = scan.description;
  const std::vector<std::string>& labels = SurfaceLabels(c.kind);
  out.labels.resize(labels.size());
  for (std::size_t s = 0; s < labels.size(); ++s) {
    Tally& t = out.labels[s];
    const std::vector<float>& truth = scan.phantom.surfaces[s].image.values;
    if (s >= found.size() || found[s].label != labels[s] ||
        found[s].depth.values.size() != truth.size()) {
      ADD_FAILURE() << "no map of " << labels[s] << " on the lateral grid: " << out.line;
      continue;
    }
    const std::vector<float>& depth = found[s].depth.values;
    for (std::size_t k = 0; k < truth.size(); ++k) {
      if (std::isnan(truth[k])) {
        ++t.hidden;
        t.invented += !std::isnan(depth[k]);
      } else {
        ++t.visible;
        if (!std::isnan(depth[k])) {
          ++t.found;
          t.error += std::abs(depth[k] - truth[k]) / dd;
        }
      }
    }
    if (t.visible == 0) {
      t.absent_scans = 1;
      t.absent_reported = t.invented == 0;
    }
    char buffer[160];
    std::snprintf(buffer, sizeof buffer, " | %s %s", labels[s].c_str(),
                  t.visible == 0 ? (t.invented ? "absent, INVENTED" : "absent")
                                 : std::to_string(t.mae()).substr(0, 5).c_str());
    out.line += buffer;
    if (t.visible > 0) {
      std::snprintf(buffer, sizeof buffer, " px %.0f%%", 100.0 * t.found_fraction());
      out.line += buffer;
    }
  }
  return out;
}

std::string Cell(const Tally& t) {
  char buffer[64];
  if (t.visible == 0) return "–";
  std::snprintf(buffer, sizeof buffer, "%.2f / %.1f", t.mae(), 100.0 * t.found_fraction());
  return buffer;
}

void PrintTable(EyeKind kind, const std::vector<Outcome>& outcomes,
                const std::vector<Tally>& overall) {
  const std::vector<std::string>& labels = SurfaceLabels(kind);
  std::string header = "| condition (" + std::string(ToString(kind)) + ") | volumes |";
  std::string rule = "|---|---|";
  for (const std::string& l : labels) {
    header += " " + l + " MAE px / found % |";
    rule += "---|";
  }
  std::printf("\n%s\n%s\n", header.c_str(), rule.c_str());
  std::map<std::array<int, 2>, std::pair<std::string, std::pair<int, std::vector<Tally>>>> rows;
  for (const Outcome& o : outcomes) {
    for (const test::ConditionBin& b : test::ConditionBins(o.conditions)) {
      auto& row = rows[b.order];
      row.first = b.condition + ": " + b.bin;
      ++row.second.first;
      row.second.second.resize(labels.size());
      for (std::size_t s = 0; s < labels.size(); ++s) row.second.second[s].Add(o.labels[s]);
    }
  }
  const auto print = [&](const std::string& name, int volumes, const std::vector<Tally>& t) {
    std::string line = "| " + name + " | " + std::to_string(volumes) + " |";
    for (const Tally& x : t) line += " " + Cell(x) + " |";
    std::printf("%s\n", line.c_str());
  };
  for (const auto& [order, row] : rows) print(row.first, row.second.first, row.second.second);
  print("**overall**", static_cast<int>(outcomes.size()), overall);
  // Absence: scans that do not show a label at all must report it nowhere; elsewhere, depths
  // where the truth is absent or hidden (e.g. under the tool's shadow, behind the iris).
  std::printf(
      "\n| %s label | scans without it | reported absent | A-scans without it | found "
      "there %% |\n|---|---|---|---|---|\n",
      std::string(ToString(kind)).c_str());
  for (std::size_t s = 0; s < labels.size(); ++s) {
    const Tally& t = overall[s];
    std::printf("| %s | %d | %d | %lld | %.2f |\n", labels[s].c_str(), t.absent_scans,
                t.absent_reported, static_cast<long long>(t.hidden),
                t.hidden ? 100.0 * t.invented / t.hidden : 0.0);
  }
  std::printf("\n");
}

// Segments `count` scans of `kind`, seeds from `first_seed`, a tool in every other one; prints
// the tables and checks the bars per label.
void Sweep(EyeKind kind, int count, std::uint64_t first_seed, const test::GeneratorLimits& limits,
           const BarsOf& bars_of = {}) {
  const auto start = std::chrono::steady_clock::now();
  const std::vector<std::string>& labels = SurfaceLabels(kind);
  std::vector<Outcome> outcomes;
  std::vector<Tally> overall(labels.size());
  for (std::uint64_t seed = first_seed; static_cast<int>(outcomes.size()) < count; ++seed) {
    const ToolMode mode = seed % 2 ? ToolMode::kTool : ToolMode::kNoTool;
    outcomes.push_back(SegmentRandomized(test::SampleScanConditions(seed, kind, mode, limits)));
    const Outcome& o = outcomes.back();
    bool bad = false;
    for (std::size_t s = 0; s < labels.size(); ++s) {
      overall[s].Add(o.labels[s]);
      const Tally& t = o.labels[s];
      bad |= t.visible > 0 && (t.mae() > kMaxMae || t.found_fraction() < kMinFound);
      bad |= t.absent_scans > t.absent_reported;
    }
    if (bad) std::printf("  miss: %s\n", o.line.c_str());
  }
  double render = 0.0, segment = 0.0;
  for (const Outcome& o : outcomes) {
    render += o.render_seconds;
    segment += o.segment_seconds;
  }
  std::printf("[ info ] %d %s scans segmented; %.0f s (rendering %.0f s, segmenting %.0f s)\n",
              count, std::string(ToString(kind)).c_str(), SecondsSince(start), render, segment);
  PrintTable(kind, outcomes, overall);
  for (std::size_t s = 0; s < labels.size(); ++s) {
    const auto it = bars_of.find(labels[s]);
    const Bars bars = it == bars_of.end() ? Bars{} : it->second;
    if (overall[s].visible > 0) {
      EXPECT_LE(overall[s].mae(), bars.max_mae) << labels[s];
      if (bars.min_found > 0.0) {
        EXPECT_GE(overall[s].found_fraction(), bars.min_found) << labels[s];
      }
    }
    EXPECT_GE(overall[s].absent_right(), bars.min_absent_right)
        << labels[s] << ": invented in " << overall[s].absent_scans - overall[s].absent_reported
        << " of the " << overall[s].absent_scans << " scans without it";
    EXPECT_LE(overall[s].found_hidden(), bars.max_found_hidden)
        << labels[s] << ": found on " << overall[s].invented << " of the " << overall[s].hidden
        << " A-scans where it is absent or hidden";
  }
}

#ifdef SCLERA_FULL_SWEEP

TEST(RandomizedSegmentationSweep, PosteriorAcceptanceSet) {
  Sweep(EyeKind::kPosterior, 100, 200'000, test::GeneratorLimits{});
}

TEST(RandomizedSegmentationSweep, AnteriorAcceptanceSet) {
  Sweep(EyeKind::kAnterior, 100, 300'000, test::GeneratorLimits{});
}

#else

// The subsets keep volumes under 4 M voxels (the acceptance sets: 6 M) to stay within CI's time.
// They guard what the segmentation reaches today on these seeded volumes (a characterization:
// each figure as measured at the commit that set it, with 2 points of found fraction, a quarter
// of an axial sample of error and 2 points of A-scans found where the surface is hidden to spare,
// so that a regression fails here). The
// acceptance bars are the acceptance sets', which the segmentation does not meet yet (see the
// README's "Perception on randomized scans"). The posterior capsule is seen in one scan of the
// subset and not found there, so only its error where found and that it is not invented are
// asserted.
TEST(RandomizedSegmentation, PosteriorSeededSubset) {
  Sweep(EyeKind::kPosterior, 20, 1, {.max_voxels = 4'000'000},
        {{"ilm", {0.67, 0.78, 1.0}}, {"rpe", {0.94, 0.80, 1.0}}});
}

TEST(RandomizedSegmentation, AnteriorSeededSubset) {
  Sweep(EyeKind::kAnterior, 20, 1, {.max_voxels = 4'000'000},
        {{"cornea_anterior", {0.67, 0.96, 1.0}},
         {"cornea_posterior", {0.73, 0.97, 1.0}},
         {"iris_anterior", {0.76, 0.38, 1.0, 0.02}},
         {"iris_posterior", {kMaxMae, 0.0, 1.0}},
         {"lens_anterior", {0.80, 0.97, 1.0, 0.062}},
         {"lens_posterior", {kMaxMae, 0.0, 1.0}}});
}

// Faint displays: scanners of 42–44 dB sensitivity under a display floor of 6–7 dB (and a gamma
// up to 1.54) show the corneal stroma only 5–8 dB above black. The cornea's front and back must
// be found there all the same — an edge of 10 dB had lost both, and every surface below them
// (these three scans: the front on 3 %, 9 % and 8 % of their A-scans, the back on none).
TEST(RandomizedSegmentation, FindsTheCorneaOnFaintDisplays) {
  for (const std::uint64_t seed : {300'010u, 300'082u, 300'093u}) {
    const ToolMode mode = seed % 2 ? ToolMode::kTool : ToolMode::kNoTool;
    const Outcome o = SegmentRandomized(
        test::SampleScanConditions(seed, EyeKind::kAnterior, mode, test::GeneratorLimits{}));
    const Tally& front = o.labels[0];
    const Tally& back = o.labels[1];
    EXPECT_GE(front.found_fraction(), 0.95) << o.line;
    EXPECT_LE(front.mae(), 1.0) << o.line;
    EXPECT_GE(back.found_fraction(), 0.75) << o.line;
    EXPECT_LE(back.mae(), kMaxMae) << o.line;
  }
}

// The iris against the lens' capsule, and the capsule against a tool's surface over it, on scans
// that confused them:
// - 400001 (16-bit, its display showing the noise 4 dB above black): an absolute penalty on the
//   signal beneath took the noise under the iris for tissue and lost it everywhere, and the
//   lens' capsule took its place (on 77 % of the A-scans where the lens is hidden);
// - 400037: the same on an 8-bit display, the iris near the depth range's end, where the lens
//   stepped up from the capsule in the pupil onto it (on half of them);
// - 400005: a tool's upper surface over the capsule, in the tool's shadow, read as the lens
//   (25 %);
// - 300029: a scan without the lens (it lies past the depth range), where the rounded end of a
//   tool's shaft 0.8 mm below the cornea's back read as the lens (on 629 A-scans).
TEST(RandomizedSegmentation, TellsTheIrisFromTheLensAndTheLensFromATool) {
  struct Case {
    std::uint64_t seed;
    double min_iris_found;   // of the A-scans where the iris is visible
    double max_lens_hidden;  // of those where the lens is absent or hidden
  };
  for (const Case& c : {Case{400'001u, 0.80, 0.10}, Case{400'037u, 0.75, 0.10},
                        Case{400'005u, 0.0, 0.05}, Case{300'029u, 0.0, 0.0}}) {
    const ToolMode mode = c.seed % 2 ? ToolMode::kTool : ToolMode::kNoTool;
    const Outcome o = SegmentRandomized(
        test::SampleScanConditions(c.seed, EyeKind::kAnterior, mode, test::GeneratorLimits{}));
    const Tally& iris = o.labels[2];
    const Tally& lens = o.labels[4];
    if (c.min_iris_found > 0.0) {
      EXPECT_GE(iris.found_fraction(), c.min_iris_found) << o.line;
    }
    EXPECT_LE(lens.found_hidden(), c.max_lens_hidden)
        << lens.invented << " of " << lens.hidden << ": " << o.line;
  }
}

#endif

}  // namespace
}  // namespace sclera
