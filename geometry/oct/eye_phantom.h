#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <limits>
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
  /// Sensitivity: the return of the reference reflector (0 dB backscatter) at the top of the
  /// range, above the noise rms [dB]. Lower means a noisier scan (the noise rms stays
  /// `noise_floor`, the signal drops).
  double sensitivity_db = 52.0;
  /// Detector saturation: detected magnitudes are clipped at this level above the noise rms
  /// [dB] before log compression, flattening the brightest returns (the tool's specular line).
  /// Applies to every voxel type; infinity: no saturation.
  double saturation_db = std::numeric_limits<double>::infinity();
  /// Display mapping of integer voxels: with n = clamp((dB − floor_db) / dynamic_range_db, 0, 1)
  /// the level is full_scale · clamp(display_offset + n^display_gamma, 0, 1) (255 or 65535,
  /// rounded). Gamma 1 and offset 0 are linear in dB. Float voxels hold dB and ignore both.
  double display_gamma = 1.0;   ///< > 0
  double display_offset = 0.0;  ///< fraction of full scale added after the gamma, in [−1, 1]
  /// Correlation size of the speckle relative to the point-spread function's, ≥ 1 (1: the
  /// speckle of a single acquisition, as large as the PSF). Above 1 the scatterers' complex
  /// field is correlated before the PSF blur by a Gaussian of σ_PSF·√(grain² − 1) per axis, so
  /// the speckle's intensity correlation has σ = grain · σ_PSF, while the mean intensity and the
  /// PSF's blur of the anatomy stay as they are.
  double speckle_grain = 1.0;
};

/// A straight instrument shaft in the scan: a metal cylinder of radius `shaft_radius` from the
/// volume boundary to a flat distal end. Truth: `tip` is the centre of the distal end (the end
/// of the centerline), `axis` the unit vector from shaft toward tip, both in M [m].
struct PhantomTool {
  Eigen::Vector3d tip = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis = Eigen::Vector3d::UnitX();
  double shaft_radius = 0.25e-3;
};

/// Diffuse and discrete scatter in the ocular fluid (aqueous and vitreous): haze, and floaters
/// (small, weakly scattering blobs that attenuate only partly). Defaults: clear fluid.
struct FluidScatter {
  /// Backscatter added uniformly to the fluid, in dB relative to the reference reflector (the
  /// clear vitreous is −55 dB, aqueous −60 dB); −infinity: none.
  double haze_db = -std::numeric_limits<double>::infinity();
  /// Intensity attenuation added to the fluid by the haze [1/m].
  double haze_attenuation = 0.0;
  /// Number of floaters, placed at seeded random positions in the fluid with 2.5 radii of fluid
  /// above and below the centre, inside the depth range (a floater whose place cannot be found
  /// after many tries is left out).
  int floater_count = 0;
  /// Floater radius range [m]: each floater's density is exp(−(|p − centre| / radius)²), drawn
  /// uniformly from [min, max]; only where the medium is fluid.
  double floater_radius_min = 40e-6;
  double floater_radius_max = 120e-6;
  /// Backscatter at a floater's centre, dB relative to the reference reflector.
  double floater_db = -32.0;
  /// Signal loss beneath a floater's centre (round trip, as the image shows it) [dB], > 0: its
  /// peak attenuation is floater_shadow_db / (10·log10(e)·radius·√π).
  double floater_shadow_db = 3.0;
};

/// A floater the phantom placed, in the scene frame (M at zero motion) [m].
struct PhantomFloater {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double radius = 0.0;          ///< density exp(−(|p − centre| / radius)²)
  double backscatter_db = 0.0;  ///< at the centre, relative to the reference reflector
  double shadow_db = 0.0;       ///< signal loss beneath the centre (round trip)
};

/// Motion of the eye between B-scans: the whole scene (anatomy, floaters and tool alike) is
/// translated by one displacement per B-scan (rows along the second lateral axis y), in M [m].
/// Within a B-scan nothing moves.
struct BScanMotion {
  /// Explicit displacement of each B-scan (size: the number of B-scans, size[1]); when given,
  /// the rms values are not used.
  std::vector<Eigen::Vector3d> displacement;
  /// Otherwise seeded independent Gaussian jitter per B-scan with these rms values: lateral
  /// (x and y each) and axial (z) [m]; the mean over the B-scans is removed, so the scene frame
  /// is the average position. Zero: no motion.
  double lateral_rms = 0.0;
  double axial_rms = 0.0;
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
  /// Samples along x, y and depth: 2–8192 along x and depth, 1–8192 along y (1: a single
  /// B-scan, the plane y = 0).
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
  /// Multiplies every tissue's attenuation coefficient (1: the values of eye_phantom.cc), ≥ 0.
  double attenuation_scale = 1.0;
  FluidScatter fluid;
  BScanMotion motion;
  /// Called with the fraction done (0…1) as rows complete, from one thread at a time.
  std::function<void(double)> progress;
};

/// A labelled surface's truth over the volume's lateral grid.
struct SurfaceTruth {
  std::string label;
  /// Geometric depth below the plane of sample 0 along +z_M [m]; NaN where the surface does not
  /// exist at that column. With motion: where the surface was under that A-scan when it was
  /// taken (its B-scan's displacement included).
  HeightMap geometric;
  /// Where the surface appears in the image: depth along the A-scan from sample 0 in image units
  /// [m] (optical path when optics are on); NaN where absent, out of range or hidden (under the
  /// tool's shadow, behind the iris). With motion: where it appears in that A-scan (its
  /// B-scan's displacement included). Floaters and haze dim it but hide nothing.
  HeightMap image;
};

/// A synthetic scan with its truth.
struct Phantom {
  Volume volume;
  std::vector<SurfaceTruth> surfaces;
  /// The tool's pose in the scene frame: in M at zero displacement. Without motion that is
  /// where every B-scan shows it; with motion B-scan j shows it translated by motion[j].
  std::optional<PhantomTool> tool;
  /// Floaters in the scene frame (B-scan j shows them translated by motion[j]).
  std::vector<PhantomFloater> floaters;
  /// Displacement of the scene in each B-scan (index along the second lateral axis) in M [m]:
  /// a point p of the scene appears at p + motion[j] in B-scan j. All zero without motion.
  std::vector<Eigen::Vector3d> motion;
  PhantomOptions options;  ///< as used (defaults filled in)
};

/// Makes a synthetic pig-eye OCT volume: the anatomy of `options.kind` with dimensions from the
/// literature (see eye_phantom.cc), imaged by the scanner model — per-tissue backscatter and
/// attenuation, a complex field with multiplicative speckle blurred by the point-spread
/// function, sensitivity roll-off, complex Gaussian noise (a Rician floor after the magnitude)
/// and log compression — with an optional metal tool seen only on its beam-facing surface and
/// shadowing everything beneath. Optional variations of the image formation (ScannerModel's
/// sensitivity, saturation, display gamma and offset, speckle grain; attenuation_scale; haze
/// and floaters; motion between B-scans) all default to none, which renders exactly what the
/// phantom rendered before they existed. Deterministic per seed.
/// @throws std::invalid_argument for non-positive sizes, a field of view out of range, or a
///         variation out of range (the message names the field and its value).
[[nodiscard]] Phantom MakePhantom(const PhantomOptions& options);

/// Labels of the surfaces each kind of eye has, in depth order.
[[nodiscard]] const std::vector<std::string>& SurfaceLabels(EyeKind kind);

}  // namespace sclera
