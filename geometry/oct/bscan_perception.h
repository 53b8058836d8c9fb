#pragma once

#include <cstdint>
#include <limits>
#include <memory>
#include <string_view>

#include <Eigen/Core>

#include "geometry/oct/tool_localization.h"
#include "geometry/oct/volume.h"

namespace sclera {
namespace internal {
struct BScanPerceptionContext;
}  // namespace internal

/// Outcome of perceiving the tool in one B-scan or a cluster of close, parallel B-scans.
enum class BScanToolStatus {
  kOk,             ///< tip found (and the tissue beneath it, where the fields say so)
  kNoTool,         ///< no bright, shadow-casting specular surface in the B-scans
  kTooFewPoints,   ///< a candidate surface over too few A-scans for a fit
  kTipNotVisible,  ///< the shaft runs out of the B-scans at both ends of its run (the plane
                   ///< misses the tool's end), or nothing beyond its end shows that it ends there
};

/// "ok", "no_tool", "too_few_points", "tip_not_visible".
[[nodiscard]] std::string_view ToString(BScanToolStatus status);

/// Options of BScanPerceiver. Lengths in m (image units along the A-scan).
struct BScanPerceptionOptions {
  /// The instrument and its specular surface as the volume localizer finds them: shaft_radius
  /// (required, > 0), threshold_fraction, low_threshold_fraction, shadow_gap, shadow_length,
  /// max_lit_fraction, max_surface_extent, lateral_resolution (also: how far beside the tool its
  /// return and shadow blur into the tissue's A-scans, kept out of the tissue measurement) and
  /// decibels_per_unit. The fit's fields (tip_window, feature_distance, tip_margin,
  /// max_arc_angle, min_points, max_iterations) are not used.
  ToolLocalizationOptions tool;
  /// Axial resolution (FWHM) [m]: the window of the sub-sample edge placement.
  double axial_resolution = 9.2e-6;
  /// Tissue surfaces are measured in the A-scans clear of the tool within this lateral
  /// distance of the tip (at most 12 groups of A-scans 50 µm wide, nearest first) and a line
  /// through them is evaluated at the tip's lateral position [m]. Along the shaft only the
  /// side beyond the tip is clear, and the end face's shadow reaches 2r·sin(elevation) past the
  /// rim: the window must hold a lever arm beyond that.
  double tissue_window = 500e-6;
  /// Largest B-scans (samples per A-scan, A-scans per B-scan, B-scans per cluster) the
  /// perceiver reserves memory for; larger input throws.
  std::int64_t max_rows = 2048;
  std::int64_t max_columns = 2048;
  std::int64_t max_bscans = 8;
};

/// What one B-scan (or cluster) shows of the tool and the retina beneath its tip, in M [m].
/// Depths are along the A-scan from sample 0's centre in image units, as LabelledSurface and
/// SurfaceTruth::image; distances are depth differences along the A-scan.
struct BScanPerception {
  BScanToolStatus status = BScanToolStatus::kNoTool;
  /// Why, when status is not kOk (a static string).
  const char* reason = "";
  /// Centre of the tool's distal end (the end of the centerline) [m]. From one B-scan the
  /// centerline is taken to lie in the B-scan's plane (its offset from the plane is not
  /// observable there); from a cluster of ≥ 3 B-scans the cylinder of the known radius is fitted
  /// across them and the offset is measured.
  Eigen::Vector3d p_M_tip = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  /// Unit axis from the shaft toward the tip (in the plane from one B-scan; 3-D from a
  /// cluster).
  Eigen::Vector3d z_M_tool = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  /// The B-scan (index along the volume's second lateral axis) and fractional A-scan index at
  /// which the top of the shaft ends (its rim), and the number of A-scans on the tool.
  int tip_bscan = -1;
  double tip_column = std::numeric_limits<double>::quiet_NaN();
  int tool_columns = 0;
  /// Standard uncertainty of the tip along the axis from the lateral sampling [m]: the rim lies
  /// between two neighbouring A-scans, its estimate in the middle (the gap along the axis over
  /// √12). From a cluster, that of the B-scan holding the tip.
  double tip_uncertainty = std::numeric_limits<double>::quiet_NaN();
  /// Depth of p_M_tip [m].
  double tip_depth = std::numeric_limits<double>::quiet_NaN();
  /// The ILM and RPE (inner boundary) at the tip's lateral position, measured beside the tool
  /// within tissue_window and extrapolated; NaN where not seen [m].
  double ilm_depth = std::numeric_limits<double>::quiet_NaN();
  double rpe_depth = std::numeric_limits<double>::quiet_NaN();
  /// Surface depth − tip depth: positive while the tip is above the surface [m].
  double tip_to_ilm = std::numeric_limits<double>::quiet_NaN();
  double tip_to_rpe = std::numeric_limits<double>::quiet_NaN();
  /// (tip_depth − ilm_depth) / (rpe_depth − ilm_depth): 0 at the ILM, 1 at the RPE.
  double depth_fraction = std::numeric_limits<double>::quiet_NaN();
};

/// Perception of the tool and the retina beneath its tip from single B-scans, for supervising a
/// running procedure: built once with its options (reserving all memory), then Perceive per
/// B-scan or cluster without allocating. Not thread-safe; one per thread.
class BScanPerceiver {
 public:
  /// @throws std::invalid_argument for out-of-range options (the message names the field).
  explicit BScanPerceiver(const BScanPerceptionOptions& options);
  ~BScanPerceiver();
  BScanPerceiver(BScanPerceiver&&) noexcept;
  BScanPerceiver& operator=(BScanPerceiver&&) noexcept;

  /// Perceives `bscans`: a Volume holding one B-scan or a cluster of parallel B-scans — rows
  /// along its depth axis, A-scans along its first lateral axis, one B-scan per sample of its
  /// second lateral axis (any axis order; depth fastest is read in place). The B-scans are
  /// posterior-segment scans (vitreous above the retina). Does not allocate.
  /// @throws std::invalid_argument when the volume is larger than the reserved sizes.
  const BScanPerception& Perceive(const Volume& bscans);

  [[nodiscard]] const BScanPerceptionOptions& options() const { return options_; }

 private:
  struct Workspace;
  template <typename T>
  void Run(const internal::BScanPerceptionContext& context);
  BScanPerceptionOptions options_;
  std::unique_ptr<Workspace> work_;
  BScanPerception result_;
};

}  // namespace sclera
