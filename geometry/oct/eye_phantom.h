#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "geometry/oct/height_map.h"
#include "geometry/oct/volume.h"

namespace sclera {

/// Which part of the eye a scan shows.
enum class EyeKind { kAnterior, kPosterior };
[[nodiscard]] std::string_view ToString(EyeKind kind);
/// @throws std::invalid_argument for anything but "anterior" or "posterior".
[[nodiscard]] EyeKind EyeKindFromString(std::string_view text);

/// A Telesto-class spectral-domain OCT scanner as an image formation model. Resolutions are
/// full widths at half maximum of the point-spread function (paper: 9.2 µm axial, 25 µm lateral).
struct ScannerModel {
  double axial_resolution = 9.2e-6;   ///< [m] FWHM along the A-scan (image depth)
  double lateral_resolution = 25e-6;  ///< [m] FWHM across
  double noise_floor = 1.0;        ///< rms of the complex noise, per quadrature (amplitude units)
  double dynamic_range_db = 48.0;  ///< displayed range above the noise floor
  double floor_db = 3.0;           ///< displayed black level above the noise rms [dB]
  /// Sensitivity roll-off of spectral-domain OCT: signal loss at the bottom of the depth range
  /// [dB].
  double rolloff_db = 6.0;
};

/// A straight instrument shaft in the scan: a metal cylinder of radius `shaft_radius` from the
/// volume boundary to a flat distal end. Truth: `tip` is the centre of the distal end (the end
/// of the centerline), `axis` the unit vector from shaft toward tip, both in M [m].
struct PhantomTool {
  Eigen::Vector3d tip = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis = Eigen::Vector3d::UnitX();
  double shaft_radius = 0.25e-3;
};

/// Group refractive indices of the ocular media (literature values used by the phantom and
/// written into the recorded eye's manifest).
struct OcularMedia {
  double air = 1.0;
  double cornea = 1.376;
  double aqueous = 1.336;
  double lens = 1.42;
  double vitreous = 1.336;
  double retina = 1.38;
  double iris = 1.40;
  double choroid = 1.40;  ///< choroid and sclera
};

/// Options of a synthetic eye scan. Sizes and field of view are (lateral x, lateral y, depth);
/// the depth field of view is in image units (optical path when `optics` is on).
struct PhantomOptions {
  EyeKind kind = EyeKind::kPosterior;
  std::uint64_t seed = 1;
  std::array<std::int64_t, 3> size = {128, 32, 384};
  /// Lateral x, lateral y and depth extents [m]; zero picks the kind's default.
  Eigen::Vector3d field_of_view = Eigen::Vector3d::Zero();
  /// Depth as optical path length (group index per tissue) and refraction at the corneal
  /// surfaces, as in a real scan. Off: depth is geometric and rays stay straight.
  bool optics = false;
  /// Store the A-scan (depth) axis first, as scanners write; otherwise (x, y, depth).
  bool depth_fastest = true;
  /// An instrument in the scan; `random_tool` places one at a seeded random pose in the fluid.
  std::optional<PhantomTool> tool;
  bool random_tool = false;
  /// Randomize the anatomy's dimensions and placement within the literature's spread.
  bool randomize_anatomy = true;
  VoxelType voxel_type = VoxelType::kUInt8;
  ScannerModel scanner;
  OcularMedia media;
  /// Called with the fraction done (0…1) as rows complete, from one thread at a time.
  std::function<void(double)> progress;
};

/// A labelled surface's truth over the volume's lateral grid.
struct SurfaceTruth {
  std::string label;
  /// Geometric depth below the plane of sample 0 along +z_M [m]; NaN where the surface does not
  /// exist at that column.
  HeightMap geometric;
  /// Where the surface appears in the image: depth along the A-scan from sample 0 in image units
  /// [m] (optical path when optics are on); NaN where absent, out of range or hidden (under the
  /// tool's shadow, behind the iris).
  HeightMap image;
};

/// A synthetic scan with its truth.
struct Phantom {
  Volume volume;
  std::vector<SurfaceTruth> surfaces;
  std::optional<PhantomTool> tool;
  PhantomOptions options;  ///< as used (defaults filled in)
};

/// Makes a synthetic pig-eye OCT volume: the anatomy of `options.kind` with dimensions from the
/// literature (see eye_phantom.cc), imaged by the scanner model — per-tissue backscatter and
/// attenuation, a complex field with multiplicative speckle blurred by the point-spread
/// function, sensitivity roll-off, complex Gaussian noise (a Rician floor after the magnitude)
/// and log compression — with an optional metal tool seen only on its beam-facing surface and
/// shadowing everything beneath. Deterministic per seed.
/// @throws std::invalid_argument for non-positive sizes or a field of view out of range.
[[nodiscard]] Phantom MakePhantom(const PhantomOptions& options);

/// Labels of the surfaces each kind of eye has, in depth order.
[[nodiscard]] const std::vector<std::string>& SurfaceLabels(EyeKind kind);

}  // namespace sclera
