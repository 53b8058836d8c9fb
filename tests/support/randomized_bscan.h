#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "geometry/oct/eye_phantom.h"
#include "tests/support/randomized_scan.h"

namespace sclera::test {

/// Where a randomized B-scan's tip is put relative to the retina beneath it. Above the ILM, by
/// the gap between the tool's lowest point at its distal end and the ILM; or inserted, the tip's
/// centre between the ILM and the RPE (the subretinal approach).
enum class TipPlacement {
  kTouching,  ///< above, gap 0–10 µm
  kNear,      ///< above, gap 10–100 µm
  kFree,      ///< above, gap 100–300 µm
  kInserted,  ///< the tip's centre at a drawn fraction 0.1–0.9 of the way from the ILM to the RPE
};
[[nodiscard]] std::string_view ToString(TipPlacement placement);

/// Every quantity a randomized posterior B-scan (or cluster of parallel B-scans) varies, as drawn
/// from a seed by SampleBScanConditions. SI units: m, rad.
///
/// The B-scans run along the phantom's x axis (the volume's first lateral axis); a cluster's
/// planes lie at y = (j − (n − 1)/2) · bscan_spacing, the middle one at y = 0. Depth is geometric
/// (no optics: the tool's truth is geometric) and nothing moves between B-scans.
struct BScanConditions {
  std::uint64_t seed = 0;
  /// The image formation as SampleScanConditions(seed, kPosterior, kTool) draws it (sensitivity,
  /// range, floor, gamma, offset, saturation, speckle grain, roll-off, attenuation, haze,
  /// floaters, voxel type, axis order, PSF), with this B-scan's geometry written over it: size,
  /// field of view, pixels; no optics, no motion, no tool (the tool is `tool` below).
  ScanConditions image;

  // Sampling.
  std::int64_t columns = 0;    ///< A-scans per B-scan, 256–1024 (a B-scan at most 12 mm wide)
  double lateral_pixel = 0.0;  ///< between A-scans [m], 5–40 µm
  std::int64_t rows = 0;       ///< samples per A-scan, 512–1024
  double axial_pixel = 0.0;    ///< [m], 3–12 µm
  /// Depth range drawn (1.5–3.5 mm) and used (rows · axial_pixel: as close to the drawn one as
  /// 512–1024 rows allow, and longer where the tool did not fit above the retina in it) [m].
  double drawn_depth_range = 0.0;
  double depth_range = 0.0;
  bool range_grown = false;    ///< whether the rows were raised for the tool to fit
  int bscan_count = 1;         ///< 1 (half the cases) or 5 (a "B5" cluster)
  double bscan_spacing = 0.0;  ///< between a cluster's planes [m], 5–30 µm; 0 for one B-scan

  // Tool.
  bool has_tool = false;
  /// Pose in M (PhantomTool's conventions: tip = centre of the distal end, axis from the shaft
  /// toward the tip); diameter 0.1–0.6 mm.
  PhantomTool tool;
  double elevation = 0.0;  ///< axis below horizontal [rad], 10–60°
  int heading = 1;         ///< the axis' lateral part along +x (1) or −x (−1)
  double aim_error = 0.0;  ///< azimuth of the axis from ±x [rad], ±5°
  /// The tip's y: its offset from the (middle) B-scan plane [m], up to min(r/4, 25 µm) for one
  /// B-scan and min(r/2, 50 µm) for a cluster (see SampleBScanConditions).
  double plane_offset = 0.0;
  TipPlacement placement = TipPlacement::kFree;
  double gap = 0.0;       ///< above: drawn gap [m]; NaN when inserted
  double fraction = 0.0;  ///< inserted: drawn depth fraction; NaN above
  /// How far back from the tip the shaft is in view of the B-scans [m] (ShaftInBScans), ≥ 0.5 mm.
  double shaft_in_view = 0.0;
  /// Whether the drawn diameter and elevation were redrawn because no tip position fitted them
  /// in the depth range (rare; see SampleBScanConditions).
  bool tool_redrawn = false;
};

/// Draws the conditions of one posterior B-scan (half the seeds) or B5 cluster as a supervising
/// scanner would take it, with the tool (ToolMode::kTool) or without it (kNoTool: the same
/// conditions, the same scene and speckle, the tool left out). Deterministic per seed. The tool
/// is placed against the phantom's own truth surfaces for this seed and depth range.
/// @throws std::runtime_error when no placement is found (not expected).
[[nodiscard]] BScanConditions SampleBScanConditions(std::uint64_t seed, ToolMode mode);

/// The phantom options of `conditions` (size (columns, bscan_count, rows)).
[[nodiscard]] PhantomOptions ToPhantomOptions(const BScanConditions& conditions);

/// Geometric z in M of the phantom's labelled surface `index` (SurfaceLabels order: 0 ILM,
/// 1 RPE) at lateral (x, y) for this anatomy (phantom seed and depth range), evaluated at that
/// very point (not interpolated) [m]; NaN where the surface is absent.
[[nodiscard]] double SurfaceZAt(const BScanConditions& conditions, int index, double x, double y);

/// The length of the tool's centerline, from the tip back, that the B-scans show [m]: while the
/// centerline lies over the A-scans (x within the first and last A-scan), the shaft's beam-facing
/// top at or below the top of the depth range, and a B-scan plane within r/2 of the centerline
/// (measured perpendicular to the axis), so that the plane cuts the shaft near its top.
[[nodiscard]] double ShaftInBScans(const PhantomTool& tool, const BScanConditions& conditions);

/// What the randomized B-scan shows, by construction. Depths are along the A-scan from sample
/// 0's centre [m] (geometric: no optics); distances and the fraction as BScanPerception defines
/// them. NaN without a tool.
struct BScanTruth {
  int tip_bscan = -1;  ///< the B-scan nearest the tip
  /// Fractional A-scan index of the top of the distal end's rim (where the shaft's top ends).
  double rim_column = 0.0;
  double tip_depth = 0.0;
  double ilm_depth = 0.0;  ///< at the tip's lateral (x, y)
  double rpe_depth = 0.0;
  double tip_to_ilm = 0.0;      ///< ilm_depth − tip_depth
  double tip_to_rpe = 0.0;      ///< rpe_depth − tip_depth
  double depth_fraction = 0.0;  ///< (tip_depth − ilm_depth) / (rpe_depth − ilm_depth)
};

/// A randomized B-scan or cluster with its truth.
struct RandomizedBScan {
  BScanConditions conditions;
  Phantom phantom;  ///< volume, surface truth (geometric and image), tool
  BScanTruth truth;
  std::string description;
};

/// Renders `conditions`.
[[nodiscard]] RandomizedBScan MakeRandomizedBScan(const BScanConditions& conditions);

/// One line for people: the seed, the B-scans' geometry, the image formation, the tool and its
/// placement.
[[nodiscard]] std::string Describe(const BScanConditions& conditions);

/// The bins `conditions` falls in, one per condition (see ConditionBin; `order` places each
/// condition in one fixed row of a table, whichever conditions a case has): B-scans (one or a
/// cluster); the volume generator's lateral pixel, axial pixel, voxel type, axis order, haze,
/// floaters, saturation, noise, speckle grain, display gamma and tool (present or none) bins;
/// with a tool its diameter and elevation (the volume generator's bins), the tip above the ILM
/// or inserted, and the placement.
[[nodiscard]] std::vector<ConditionBin> BScanConditionBins(const BScanConditions& conditions);

}  // namespace sclera::test
