#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "geometry/oct/eye_phantom.h"
#include "geometry/oct/height_map.h"
#include "geometry/oct/volume.h"

namespace sclera {

/// One anatomy surface found in a volume. `depth` is over the volume's two lateral axes in the
/// volume's order (origin: the volume's origin, i.e. the lateral grid at sample 0; directions:
/// the lateral axes' steps in M) and holds, per A-scan, the depth along the A-scan from sample
/// 0's centre in image units [m] (optical path when the scanner records it), NaN where the
/// surface is absent, hidden (under the tool's shadow, behind the iris) or not found.
struct LabelledSurface {
  std::string label;
  HeightMap depth;
};

/// Options of the classical segmentation. Physical sizes are in image units along the A-scan
/// (what the scanner's depth axis measures) [m].
struct SegmentationOptions {
  /// Which surfaces to look for: SurfaceLabels(kind), in that order.
  EyeKind kind = EyeKind::kPosterior;
  /// dB spanned by the full range of integer voxels (0…255 or 0…65535): log-compressed
  /// intensities are turned back into linear ones to place edges to a fraction of a sample.
  /// Float voxels are taken to be in dB already, black at the noise's median (estimated from
  /// their 10th and 25th percentiles, which lie in the noise), and clipped at this range above.
  double display_range_db = 48.0;
  /// Axial resolution of the scanner (FWHM) [m]: sets the sub-sample edge fit's window.
  double axial_resolution = 9.2e-6;
  /// Lateral half-width over which edge scores are averaged to beat speckle [m].
  double lateral_smoothing = 50e-6;
  /// A final 3-tap median along each B-scan (where all three are present) against outliers.
  bool smooth_result = true;
  /// Worker threads over B-scans; 0: the machine's cores. Results do not depend on it.
  int threads = 0;
};

/// Finds SurfaceLabels(options.kind) in `volume` by graph search (FindBestPath) per B-scan —
/// the planes spanned by the depth axis and the first lateral axis, one per sample of the
/// second — on edge-score images in dB (Chiu et al. 2010's shortest path, with a max-jump
/// constraint and an "absent" state), then places each edge to a fraction of a sample at the
/// step of the linear-intensity profile averaged along the found path. Surfaces are found in
/// order, each in a band relative to one found before (ordering by construction), on the
/// B-scan averaged to ≈ 10 µm (posterior) or 24 µm (anterior) samples first and then within
/// ±2 coarse samples at full resolution. A column without a convincing edge is left NaN, which
/// is what happens under a tool's shadow (only noise there) and behind the iris. Results do not
/// depend on the axis order or the thread count.
///
/// Posterior: ilm (dark vitreous → bright nerve-fibre layer; a thin specular tool line over
/// its shadow is no such edge); rpe (the RPE's inner boundary: first the brightest thin layer of
/// the outer retina with no dark layer beneath it — the RPE over the choroid, where the
/// ellipsoid zone lies over the dark outer segments — searched parallel to the ILM, then its
/// dark-to-bright step just above that layer's centre).
/// Anterior: cornea_anterior (air → epithelium, stroma beneath; 5 dB, which noise does not
/// reach, so that a faint display's cornea is found); cornea_posterior (endothelium → aqueous,
/// stroma above); iris_anterior (aqueous → iris, whose signal dies out within its thickness —
/// measured from the noise' level, wherever the display shows it; only under A-scans where the
/// cornea's back was found); lens_anterior (aqueous → capsule, from 1 mm below the cornea's back:
/// the pupil's chamber is deeper; where the iris claims a column the iris stays; where most of a
/// B-scan's capsule shows the cortex' signal beneath, columns without it are a tool's surface or
/// the iris and are dropped; of two runs meeting with a step it cannot make, the upper one is
/// dropped; a run of columns whose both ends lie in open fluid is no capsule); iris_posterior
/// (only where a clear step is seen, which the iris' own shadow usually prevents);
/// lens_posterior (capsule → vitreous, ≥ 3 mm below the anterior capsule, where the lens is
/// seen).
/// @returns one LabelledSurface per label, in SurfaceLabels order.
/// @throws std::invalid_argument for an empty volume, fewer than 8 samples along the depth
///         axis, or options out of range (display range, resolution ≤ 0; lateral smoothing
///         < 0 or not finite; threads < 0).
[[nodiscard]] std::vector<LabelledSurface> SegmentSurfaces(const Volume& volume,
                                                           const SegmentationOptions& options);

/// Options of the learned-model segmentation (see SegmentWithModel for the contract).
struct ModelSegmentationOptions {
  /// Surface label of each output channel, in depth order. Empty: SurfaceLabels(kind).
  std::vector<std::string> labels;
  EyeKind kind = EyeKind::kPosterior;
  /// A column's surface is kept where the path's probability there is at least this, in (0, 1).
  double min_probability = 0.5;
  /// Largest slope of a surface in image depth per lateral distance (sets the max jump).
  double max_slope = 2.0;
  /// B-scans per forward pass (the input's N).
  int batch = 4;
  /// dB spanned by the integer voxel range, to scale float (dB) voxels alike.
  double display_range_db = 48.0;
};

/// Segments `volume` with a learned model in ONNX format run through OpenCV's dnn module.
///
/// Contract. Input: one float32 tensor N × 1 × H × W — N B-scans (consecutive samples along
/// the second lateral axis), H = samples along the depth axis (row 0 = sample 0), W = A-scans
/// along the first lateral axis; intensities in [0, 1]: uint8 / 255, uint16 / 65535, float (dB)
/// as (v − p1) / display_range_db clamped to [0, 1], p1 the volume's 1st percentile. The model
/// must accept the N, H, W it is given (dynamic axes, or exactly the volume's H and W with
/// batch = 1). Output: one float32 tensor N × L × H × W, L = labels.size(), in depth order:
/// channel c holds the probability that surface c passes through row h of column w.
/// Decoding, per B-scan and channel in order: the best path (FindBestPath) through
/// p − min_probability (absent where no path beats it), max jump from max_slope, each channel
/// searched below the row of the previous channel in that column where that one was found;
/// the sub-row position is the centroid of the probability above the midpoint between the
/// path's peak and min_probability over the contiguous rows around it (an edge that falls
/// between two rows, equally probable in both, lands between them). Depths as SegmentSurfaces.
/// @throws std::invalid_argument for an empty volume or options out of range.
/// @throws std::runtime_error when the model cannot be read, fails on the input, or its output
///         is not N × L × H × W float (the message names the file and both shapes).
[[nodiscard]] std::vector<LabelledSurface> SegmentWithModel(
    const Volume& volume, const std::filesystem::path& model,
    const ModelSegmentationOptions& options);

/// Writes each surface to DIR/<label>.nrrd (a 2-D float NRRD in mm, via WriteHeightMapNrrd),
/// creating DIR. @returns the files written.
/// @throws std::invalid_argument for an empty label or one with characters other than
///         letters, digits, '_' or '-', or two surfaces with one label.
/// @throws VolumeFileError when a file cannot be written.
std::vector<std::filesystem::path> WriteSegmentation(const std::vector<LabelledSurface>& surfaces,
                                                     const std::filesystem::path& dir);

/// What WriteSegmentationPictures draws.
struct SegmentationPictureOptions {
  /// B-scans to draw (indices along the second lateral axis); empty: 3 evenly spaced.
  std::vector<std::int64_t> bscans;
  /// Reference surfaces (e.g. a phantom's truth) drawn as dotted lines in the colour of the
  /// found surface with the same label.
  std::vector<LabelledSurface> truth;
  /// Label of the surface whose depth is drawn en face; empty: the first found anywhere.
  std::string enface_label;
};

/// Pictures for people: DIR/bscan_<j>.png (B-scan j, each found surface drawn in its own
/// colour with a legend, the truth dotted when given), DIR/enface_depth.png (depth map of one
/// surface, colour-coded, NaN grey, range in mm written on it), DIR/enface_thickness.png (ILM →
/// RPE or corneal thickness, when both surfaces exist) and DIR/enface_mean.png (mean intensity
/// along each A-scan: a tool's shadow shows dark). Creates DIR. @returns the files written.
/// @throws std::invalid_argument for an empty volume, a B-scan index out of range, or surfaces
///         whose grid is not the volume's lateral grid.
/// @throws std::runtime_error when a file cannot be written.
std::vector<std::filesystem::path> WriteSegmentationPictures(
    const Volume& volume, const std::vector<LabelledSurface>& surfaces,
    const std::filesystem::path& dir, const SegmentationPictureOptions& options = {});

}  // namespace sclera
