#pragma once

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "geometry/anatomy/surface_field.h"
#include "geometry/math/rigid_transform.h"
#include "geometry/oct/recorded_eye.h"
#include "geometry/oct/segmentation.h"
#include "geometry/oct/volume.h"

namespace sclera {

/// One labelled surface in geometry: z_A (depth, m) over the grid of a GeometricScan, NaN where
/// the surface is absent or hidden.
struct GeometricSurface {
  std::string label;
  std::vector<float> z;
};

/// The segmented surfaces of one volume turned into geometry, in the scan's grid frame A:
/// origin at voxel (0, 0, 0)'s centre, z_A along the A-scan (depth) axis, x_A along the first
/// lateral axis (made orthogonal to z_A), y_A = z_A × x_A. Surfaces are height fields
/// z_A = h(x_A, y_A) over `grid`, which spans the scan's lateral footprint at its lateral
/// sampling.
struct GeometricScan {
  RigidTransform X_MA;  ///< the grid frame in M
  LateralGrid grid;
  std::vector<GeometricSurface> surfaces;  ///< in the order given
  std::vector<float> bottom;  ///< z_A of the deepest sample along each column's ray [m]
  std::vector<bool> in_view;  ///< grid nodes inside the scan's lateral footprint

  /// The surface with this label, or nullptr.
  [[nodiscard]] const GeometricSurface* Find(const std::string& label) const;
};

/// The group index of the medium just below a labelled surface of `kind` (anterior: cornea,
/// aqueous, iris, aqueous, lens, vitreous; posterior: retina, choroid), and above the first
/// surface (anterior: air; posterior: vitreous) for an empty label.
/// @throws std::invalid_argument for a label the kind does not have.
[[nodiscard]] double GroupIndexBelow(EyeKind kind, const std::string& label,
                                     const OcularMedia& media);

/// Optical to geometric (DESIGN.md "Frames, units, names"). Follows each A-scan's ray from
/// sample 0 down through the surfaces it crosses, in depth order: below each surface the image
/// depth (optical path) is divided by that medium's group index, and where
/// `media.corneal_refraction` is set the ray is bent at cornea_anterior and cornea_posterior by
/// Snell's law with the normals of the surfaces just found (so every refracted surface point is
/// where the bent ray meets it). Where `media.depth_is_optical_path` is false, depth is taken as
/// geometric (indices 1 along the path). The points found are resampled onto the grid (each
/// quad of neighbouring columns split into two triangles), so a surface's lateral drift under
/// refraction is accounted for; grid nodes no triangle covers are NaN.
/// @param surfaces as SegmentSurfaces returns them (image depth along the A-scan from sample
///        0 in m), on `volume`'s lateral grid; any subset of SurfaceLabels(kind) in that order.
/// @throws std::invalid_argument for surfaces not on the volume's lateral grid, or labels out
///         of order or unknown to `kind`.
[[nodiscard]] GeometricScan CorrectOptics(const std::vector<LabelledSurface>& surfaces,
                                          const Volume& volume, EyeKind kind,
                                          const EyeMediaDescription& media);

/// The same correction for any point of the image: where a point the volume's header places at
/// p_M (depth below sample 0 in image units, optical path when the scan records it) lies in
/// geometry, in M. Each column's ray is traced through the segmented surfaces as CorrectOptics
/// does; between columns the mapped points are interpolated bilinearly. What the tool
/// localization of an optical-path scan needs (its tip and axis are found in the image).
class ImageToGeometry {
 public:
  /// @throws as CorrectOptics.
  ImageToGeometry(const std::vector<LabelledSurface>& surfaces, const Volume& volume, EyeKind kind,
                  const EyeMediaDescription& media);
  [[nodiscard]] Eigen::Vector3d operator()(const Eigen::Vector3d& p_M_image) const;

 private:
  struct Rays;
  // The volume's grid (its voxels are not needed).
  Eigen::Vector3d origin_M_;
  Eigen::Matrix3d index_from_M_;
  Volume::Sizes sizes_;
  int depth_axis_;
  std::array<int, 2> lateral_axes_;
  double depth_step_;
  RigidTransform X_MA_;
  std::shared_ptr<const Rays> rays_;
};

/// A tool's tip and axis (shaft → tip, unit) found in the image, in geometry: the tip mapped,
/// the axis from a point 1 mm back along it mapped too. In place.
void CorrectToolPose(const ImageToGeometry& map, Eigen::Vector3d* p_M_tip,
                     Eigen::Vector3d* z_M_tool);

/// Bridges the short gaps the segmentation left in a surface of the scan (no convincing edge in
/// a few columns between columns where it found one): along each grid row, then each column, a
/// run of absent nodes at most `max_gap` long [m] between two present ones, every node of the run
/// in view, gets the straight line between them. A run that reaches the scan's edge or a node out
/// of view stays absent. Each node filled is marked in `bridged` (one flag per grid node) when
/// given. Returns the nodes filled; 0 when the scan has no surface of that label.
std::int64_t BridgeGaps(GeometricScan* scan, const std::string& label, double max_gap,
                        std::vector<bool>* bridged = nullptr);

}  // namespace sclera
