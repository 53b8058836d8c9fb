#pragma once

#include <filesystem>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "geometry/oct/volume.h"

namespace sclera {

/// Outcome of a tool localization. Expected outcomes, not errors: a scan without a tool is a
/// result, as is a cloud too small or too degenerate for the cylinder fit.
enum class ToolLocalizationStatus {
  kOk,             ///< tip and axis found
  kNoTool,         ///< no bright, shadow-casting specular surface in the volume
  kTooFewPoints,   ///< a candidate surface, but fewer than `min_points` usable points
  kDegenerateFit,  ///< the cylinder fit did not converge or the cloud has no length
  kTipNotVisible,  ///< the shaft leaves the volume at both ends, or nothing beyond its end shows
                   ///< that it ends there (hidden under the iris, beyond the depth range)
};

/// "ok", "no_tool", "too_few_points", "degenerate_fit", "tip_not_visible".
[[nodiscard]] std::string_view ToString(ToolLocalizationStatus status);

/// Options of LocalizeTool. Lengths in m, angles in rad. Defaults suit a Telesto-class scanner
/// (≈ 9 µm axial, 25 µm lateral resolution) imaging a metal instrument in the ocular fluid.
struct ToolLocalizationOptions {
  /// Radius of the instrument's cylindrical shaft [m]; known from the instrument. Must be > 0.
  double shaft_radius = 0.0;
  /// Only points within this distance of the distal end along the fitted axis enter the
  /// cumulative-percentage tip estimate [m] (paper: 0.15 mm).
  double tip_window = 0.15e-3;
  /// Intensity threshold as a fraction between the background level (the volume's 25th
  /// percentile: the noise floor of the fluid) and the bright level (the 99th percentile of
  /// the A-scans' maxima). In (0, 1).
  double threshold_fraction = 0.6;
  /// The tool's surface grows from samples above the threshold through connected A-scans in total
  /// shadow whose surface is at least this bright, as the same kind of fraction (hysteresis):
  /// the shaft's grazing sides return less (the specular return falls with the facing), and a peak
  /// that falls between two depth samples of a coarse axial grid shows below its height. In
  /// (0, threshold_fraction].
  double low_threshold_fraction = 0.35;
  /// A candidate surface point must be dark beneath it (the tool's shadow) from `shadow_gap`
  /// to `shadow_gap + shadow_length` below it [m]: at most `max_lit_fraction` of those samples
  /// brighter than the background by a fifth of the threshold's height. Points without that
  /// window inside the depth range are not judged (dropped).
  double shadow_gap = 30e-6;
  double shadow_length = 150e-6;
  double max_lit_fraction = 0.15;
  /// Longest run of bright samples (with gaps under `shadow_gap`) that can be the tool's
  /// surface along an A-scan: longer runs are tissue layers [m].
  double max_surface_extent = 100e-6;
  /// Points farther than this from the fitted cylinder's surface are non-cylindrical features
  /// (e.g. at the tip) or clutter and are discarded [m] (paper: "empirical distance threshold").
  double feature_distance = 12e-6;
  /// Points closer than this to the estimated tip along the axis stay out of the refined axis
  /// fit: there the lateral point-spread function blurs the rim, and tools may have
  /// non-cylindrical features [m].
  double tip_margin = 40e-6;
  /// Only points whose fitted surface normal lies within this angle (about the axis) of the
  /// shaft's beam-facing generator enter the refined fit and the tip: toward the grazing sides
  /// the specular return weakens and the lateral point-spread function biases the depth [rad].
  double max_arc_angle = 1.2;
  /// Decibels per voxel unit of the log-compressed display, for the amplitude weights of the
  /// tip estimate; 0 picks 48 dB over the voxel type's full scale for integer volumes (the
  /// Telesto display range) and 1 dB per unit for float volumes.
  double decibels_per_unit = 0.0;
  /// Lateral resolution of the scanner (FWHM of the point-spread function) [m]: how far beyond
  /// the tip's rim its return still shows.
  double lateral_resolution = 25e-6;
  /// Fewest points of the tool cloud for a fit. A cylinder of known radius has four degrees of
  /// freedom; the points must also span two B-scans and two A-scans of each (else the axis' tilt
  /// out of a single B-scan is not observable: status kDegenerateFit).
  int min_points = 10;
  /// Gauss–Newton (Levenberg–Marquardt) iterations per fit, at most.
  int max_iterations = 100;
};

/// The tool found in a volume, in the OCT frame M.
struct ToolLocalization {
  ToolLocalizationStatus status = ToolLocalizationStatus::kNoTool;
  /// Distal end of the tool's centerline [m] (valid when status is kOk).
  Eigen::Vector3d p_M_tip = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  /// Unit axis from the shaft toward the tip (valid when status is kOk, and when it is
  /// kTipNotVisible: then oriented toward depth, as instruments reach in from above).
  Eigen::Vector3d z_M_tool = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  /// A point of the fitted centerline [m] (valid when z_M_tool is).
  Eigen::Vector3d p_M_axis = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  /// Standard uncertainty of the tip along the axis from the lateral sampling [m]: the tip lies
  /// between the last A-scan that meets the shaft and the first beyond it that does not; the
  /// gap between them over √12 (a uniform distribution). Valid when status is kOk.
  double tip_uncertainty = std::numeric_limits<double>::quiet_NaN();
  /// The shaft radius the cylinder was fitted with (ToolLocalizationOptions::shaft_radius) [m].
  double shaft_radius = std::numeric_limits<double>::quiet_NaN();
  /// RMS distance of the fitted points from the cylinder's surface [m].
  double rms_residual = std::numeric_limits<double>::quiet_NaN();
  /// Points of the fitted cloud (after the feature and arc selections).
  int point_count = 0;
  /// The intensity threshold used, in the volume's voxel units.
  double threshold = std::numeric_limits<double>::quiet_NaN();
  /// The tool cloud: one sub-voxel surface point per A-scan of the tool's connected surface [m].
  std::vector<Eigen::Vector3d> p_M_cloud;
  /// For each point of p_M_cloud, whether it entered the refined fit.
  std::vector<bool> fitted;
  /// Why, when status is not kOk; a summary otherwise.
  std::string message;
};

/// Finds a cylindrical metal instrument of known shaft radius in an OCT volume (paper, Sec.
/// "Tooltip Localization"), made robust:
///  1. threshold from the data (ToolLocalizationOptions::threshold_fraction) → per A-scan the
///     deepest bright, thin cluster with a shadow beneath (tissue layers have tissue beneath or
///     are thick); the tool's A-scans are those in total shadow (nothing bright down to the
///     bottom of the range), connected across A-scans, no wider than the shaft, with two rings
///     of edge A-scans around them;
///  2. sub-voxel surface depth per A-scan: a parabola through the unclipped samples of the
///     peak's main lobe (exact for a Gaussian point-spread function in a log display);
///  3. points in M through Volume::IndexToM; a PCA line (on the closest 60 % of the points,
///     iterated) offset by 0.7 r away from the beam starts a Gauss–Newton fit of a cylinder of
///     the known radius, refitted on the points within a tightening distance of its surface
///     (non-cylindrical features and clutter out) and within `max_arc_angle` of the beam-facing
///     generator; a second fit leaves out the `tip_margin` at the tip;
///  4. the axis from the shaft (the end of the cloud at the volume's boundary, lateral or the top
///     of the range; failing that, the shallower end) toward the tip; instruments reach the work
///     from an incision above it, so where that boundary end is the deeper end of a descending
///     shaft (more than 5° below horizontal), the shaft leaves the volume toward its tip there:
///     kTipNotVisible;
///  5. the tip by the cumulative-percentage method (CumulativePercentageEnd) over the points'
///     axial coordinates where their A-scans meet the fitted cylinder, counting the A-scans with
///     at least half the shaft's specular amplitude (the half-amplitude contour of the rim blurred
///     by the lateral point-spread function is the rim); the tip is the end of the centerline.
///     Where the cloud touches the boundary at both ends, the tip is at the one end beyond which
///     A-scans show the beam passing where the shaft would go on, if its end face lies wholly
///     inside the field (else kTipNotVisible);
///  6. where no surface is found (a steep shaft's return falls as cos³ of its elevation), the
///     shaft's shadow: a hole 2r wide in the map of each A-scan's lit length, its direction and
///     centre line from the band 2r wide that holds most of it, the slope and depth of the axis
///     from a matched filter summing the strip's samples where the cylinder would put its
///     surface (it must stand 8 robust deviations above the search's median), the tip where the
///     strip ends (A-scans dark beneath where the tissue beside is lit, against those lit beneath
///     the shaft's place), where the A-scans past it are mostly seen passing (else
///     kTipNotVisible).
/// Honours any axis order of the volume (through depth_axis(), lateral_axes(), IndexToM).
/// Results in M [m]. Allocates; not for the real-time path.
/// @throws std::invalid_argument for an empty volume or out-of-range options (the message names
///         the field and its value).
[[nodiscard]] ToolLocalization LocalizeTool(const Volume& volume,
                                            const ToolLocalizationOptions& options);

/// Pictures of a tool localization for people: PNGs of the B-scan through the tip and of an
/// en-face maximum-intensity view, both at their physical aspect ratio, with the tool cloud
/// (green: fitted, orange: not), the fitted centerline (cyan; bold within a radius of the
/// B-scan, thinner where projected into it), the fitted surface in the B-scan (yellow), the tip
/// (red) and a legend with the numbers (tip in mm, axis, pitch and heading, rms, points, status).
/// Without a tip (status not kOk) the B-scan goes through the cloud, or the middle of the
/// volume, and the legend gives the reason. Creates `dir` if needed. Returns the files written:
/// "<dir>/tool_b_scan.png" and "<dir>/tool_en_face.png" (implemented with OpenCV, in
/// localization_pictures.cc).
/// @throws std::invalid_argument for an empty volume; std::runtime_error when the folder or a
///         file cannot be written (the message names it).
std::vector<std::filesystem::path> WriteLocalizationPictures(const Volume& volume,
                                                             const ToolLocalization& localization,
                                                             const std::filesystem::path& dir);

/// A straight line fitted by principal component analysis, in M.
struct LineFit {
  Eigen::Vector3d p_M_centroid = Eigen::Vector3d::Zero();  ///< mean of the points [m]
  Eigen::Vector3d direction_M = Eigen::Vector3d::UnitX();  ///< unit principal direction
  /// Variances along the principal directions, largest first [m²].
  Eigen::Vector3d variances = Eigen::Vector3d::Zero();
};

/// PCA of a point cloud: centroid and the direction of largest variance (sign arbitrary).
/// @throws std::invalid_argument for fewer than two points.
[[nodiscard]] LineFit FitLineByPca(const std::vector<Eigen::Vector3d>& p_M_points);

/// A cylinder of known radius fitted to surface points.
struct CylinderFit {
  bool converged = false;
  Eigen::Vector3d p_M_axis = Eigen::Vector3d::Zero();   ///< a point of the centerline [m]
  Eigen::Vector3d z_M_axis = Eigen::Vector3d::UnitX();  ///< unit centerline direction
  double rms_residual = 0.0;  ///< RMS of |distance to the centerline| − radius [m]
  int iterations = 0;
};

/// Levenberg–Marquardt (Gauss–Newton with damping) fit of a cylinder of the known `radius` to
/// points on its surface, minimizing Σ (distance to the centerline − radius)², starting from the
/// line (p_M_start, z_M_start). Frames: M; units: m. The direction's sign follows z_M_start.
/// @throws std::invalid_argument for a non-positive radius or fewer than five points.
[[nodiscard]] CylinderFit FitCylinderOfKnownRadius(const std::vector<Eigen::Vector3d>& p_M_points,
                                                   const Eigen::Vector3d& p_M_start,
                                                   const Eigen::Vector3d& z_M_start, double radius,
                                                   int max_iterations = 50);

/// The distal end of a set of axial coordinates by the cumulative-percentage method (paper,
/// Sec. "Tooltip Localization"): of the coordinates within `window` of the end, sorted, the
/// cumulative percentage (mid-rank plotting positions) is fitted by a line in the coordinate,
/// and the end is where that line reaches 100 %; the window follows the estimate until it
/// settles. Exact for coordinates spread evenly up to the end; for the surface points of a
/// flat-ended cylinder sampled on a lateral grid (its rim projects onto the axis at the tip) the
/// estimate scatters by ~0.1 of the grid spacing about the tip, bias under 0.02 of it.
/// `weights` (empty: all 1) let each coordinate count for a share of a point, 0 dropping it
/// (LocalizeTool keeps the A-scans with at least half the shaft's specular amplitude).
/// Units: those of `s` (m). Returns NaN for fewer than three coordinates in the window.
/// @throws std::invalid_argument for a non-positive window, weights of another size than `s`,
///         or a negative or non-finite weight.
[[nodiscard]] double CumulativePercentageEnd(std::vector<double> s, double window,
                                             const std::vector<double>& weights = {});

/// Orients an axis from the shaft toward the tip: the shaft enters through the volume's lateral
/// boundary, so the end of the cloud whose points touch the boundary (`at_boundary`) is the
/// shaft. Returns +1 to keep z_M_axis, −1 to flip it, 0 when both ends or neither touch it.
[[nodiscard]] int OrientTowardTip(const std::vector<Eigen::Vector3d>& p_M_points,
                                  const std::vector<bool>& at_boundary,
                                  const Eigen::Vector3d& p_M_axis, const Eigen::Vector3d& z_M_axis);

}  // namespace sclera
