#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "geometry/oct/eye_phantom.h"
#include "geometry/oct/volume.h"

namespace sclera::test {

/// Whether a randomized scan holds an instrument.
enum class ToolMode { kTool, kNoTool };

/// Where the tool's tip is put relative to the tissue beneath it (the iris or lens capsule in
/// the anterior segment, the ILM in the posterior): the gap between the tool's lowest point at
/// its distal end and that surface, or anywhere in the fluid.
enum class ToolPlacement {
  kTouching,  ///< gap 0–10 µm
  kNear,      ///< gap 10–250 µm
  kFree,      ///< anywhere in the fluid column above the tissue
};
[[nodiscard]] std::string_view ToString(ToolPlacement placement);

/// Bounds the generator keeps each volume within (for CI).
struct GeneratorLimits {
  /// Most voxels of a volume; when the sampled pixel sizes and field of view would exceed it,
  /// the lateral field of view is shrunk (pixel sizes kept).
  std::int64_t max_voxels = 6'000'000;
  /// Most samples per A-scan (a spectrometer's line camera): a depth range longer than this
  /// many axial pixels is shortened.
  std::int64_t max_depth_samples = 2048;
};

/// Every quantity a randomized scan varies, as drawn from a seed (SampleScanConditions) and as
/// used. SI units: m, rad, dB where named. The phantom draws the anatomy (randomize_anatomy),
/// the speckle, the noise, the floaters' places and the motion from `phantom_seed`.
struct ScanConditions {
  std::uint64_t seed = 0;          ///< the seed SampleScanConditions drew this from
  std::uint64_t phantom_seed = 0;  ///< PhantomOptions::seed
  EyeKind kind = EyeKind::kPosterior;

  // Sampling.
  double lateral_pixel = 0.0;  ///< along the B-scan (x) [m], 5–60 µm
  double bscan_spacing = 0.0;  ///< between B-scans (y) [m], 10–250 µm
  double axial_pixel = 0.0;    ///< along the A-scan [m], 3–12 µm
  /// Field of view (x, y, depth) as drawn [m]: lateral 1.5–16 mm each; depth 1.2–3.5 mm
  /// (posterior) or 3–13 mm (anterior).
  Eigen::Vector3d drawn_field_of_view = Eigen::Vector3d::Zero();
  /// Field of view as used: the drawn one shrunk to the limits (size × pixel sizes) [m].
  Eigen::Vector3d field_of_view = Eigen::Vector3d::Zero();
  std::array<std::int64_t, 3> size = {0, 0, 0};  ///< samples (x, y, depth)
  bool shrunk = false;  ///< whether the limits shrank the drawn field of view
  VoxelType voxel_type = VoxelType::kUInt8;
  bool depth_fastest = true;
  /// Depth as optical path with refraction; only in scans without a tool (the tool's truth is
  /// geometric, so a localization could not be compared with it).
  bool optics = false;

  // Scanner and image formation (ScannerModel, PhantomOptions).
  double axial_resolution = 0.0;    ///< PSF FWHM [m], 4–12 µm
  double lateral_resolution = 0.0;  ///< PSF FWHM [m], 10–40 µm
  double sensitivity_db = 0.0;      ///< reference reflector above the noise, 40–60 dB
  double dynamic_range_db = 0.0;    ///< displayed range, 35–60 dB
  double floor_db = 0.0;            ///< black level above the noise, 0–8 dB
  double display_gamma = 1.0;       ///< 0.6–1.6
  double display_offset = 0.0;      ///< 0 (half the scans) or 0–0.15 of full scale
  double saturation_db = 0.0;       ///< infinity (half the scans) or 48–58 dB above the noise
  double speckle_grain = 1.0;       ///< 1–2.5
  double rolloff_db = 0.0;          ///< 2–12 dB
  double attenuation_scale = 1.0;   ///< 0.6–1.6

  // Fluid (FluidScatter): each on in half the scans.
  double haze_db = 0.0;           ///< −infinity or −50…−30 dB
  double haze_attenuation = 0.0;  ///< 0–300 /m with haze
  int floater_count = 0;          ///< 0 or 1–6
  double floater_radius_min = 30e-6, floater_radius_max = 150e-6;  ///< [m]
  double floater_db = 0.0;                                         ///< −42…−28 dB
  double floater_shadow_db = 0.0;                                  ///< 1–6 dB

  // Motion between B-scans (BScanMotion), on in half the scans.
  double motion_lateral_rms = 0.0;  ///< 0 or 1–5 µm
  double motion_axial_rms = 0.0;    ///< 0 or 1–5 µm

  // Tool.
  bool has_tool = false;
  /// Pose in the scene frame (PhantomTool's conventions); shaft diameter 0.1–0.9 mm (thinner
  /// than drawn where the scan cannot hold the drawn one between the top of the range and the
  /// tissue).
  PhantomTool tool;
  double tool_elevation = 0.0;  ///< axis below horizontal [rad], 10–80°
  double tool_azimuth = 0.0;    ///< heading of the axis' lateral part from +x [rad], any
  /// Drawn for ¾ of the tools (unless the field is too narrow for the tool's end): the distal
  /// end wholly inside the volume's box (one lateral pixel clear of its sides); otherwise
  /// wholly outside its sides, 0.05–0.8 mm clear, with the shaft crossing the field.
  bool tip_in_field = false;
  ToolPlacement placement = ToolPlacement::kFree;
  /// Gap between the tool's lowest point at its distal end and the tissue beneath [m] (NaN
  /// where there is no tissue beneath).
  double tool_gap = 0.0;
};

/// Draws the conditions of one scan of `kind` from `seed` (the same seed, kind and mode give the
/// same conditions). The tool is placed against the truth surfaces of the phantom's anatomy for
/// this seed (rendered cheaply over the field of view and a margin around it), so that it lies
/// in the fluid all along (through the cornea's incision in the anterior segment) and touches or
/// nears the tissue as drawn.
/// @throws std::runtime_error when no placement is found (not expected).
[[nodiscard]] ScanConditions SampleScanConditions(std::uint64_t seed, EyeKind kind, ToolMode mode,
                                                  const GeneratorLimits& limits = {});

/// The phantom options of `conditions`.
[[nodiscard]] PhantomOptions ToPhantomOptions(const ScanConditions& conditions);

/// Which face of the volume's box the shaft crosses on its way out of the scan (from the tip
/// back along −axis).
enum class BoxFace { kNone, kXMinus, kXPlus, kYMinus, kYPlus, kTop, kBottom };
[[nodiscard]] std::string_view ToString(BoxFace face);

/// The part of a tool's centerline inside the volume's box: x ∈ ±fov.x/2, y ∈ ±fov.y/2,
/// z ∈ [0, fov.z] in M [m], computed by clipping the ray tip − s·axis, s ≥ 0, against it.
struct ShaftView {
  double length = 0.0;            ///< [m]
  BoxFace exit = BoxFace::kNone;  ///< where the shaft leaves the box toward its handle
};
[[nodiscard]] ShaftView ShaftInView(const PhantomTool& tool, const Eigen::Vector3d& field_of_view);

/// A randomized scan with its truth.
struct RandomizedScan {
  ScanConditions conditions;
  Phantom phantom;
  ShaftView shaft;  ///< of conditions.tool (length 0 without a tool)
  std::string description;
};

/// Renders `conditions`.
[[nodiscard]] RandomizedScan MakeRandomizedScan(const ScanConditions& conditions);

/// One line for people: the seed, sizes, pixels, voxel type and order, every varied quantity.
[[nodiscard]] std::string Describe(const ScanConditions& conditions);

/// A row of a per-condition table: the condition (e.g. "lateral pixel") and the bin a scan's
/// value falls in (e.g. "10–20 µm"); `order` sorts conditions, then bins, as listed.
struct ConditionBin {
  std::array<int, 2> order = {0, 0};
  std::string condition, bin;
};
/// The bins `conditions` falls in, one per condition: eye; lateral pixel, B-scan spacing, axial
/// pixel; field shrunk or not; voxel type; axis order; optics; haze, floaters, motion,
/// saturation on or off; sensitivity (noise), speckle grain and display gamma bins; with a tool
/// also its diameter, elevation, tip in or out of the field, placement and the face the shaft
/// leaves the box by.
[[nodiscard]] std::vector<ConditionBin> ConditionBins(const ScanConditions& conditions);

}  // namespace sclera::test
