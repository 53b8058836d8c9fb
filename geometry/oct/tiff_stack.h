#pragma once

#include <filesystem>

#include <Eigen/Core>

#include "geometry/oct/nrrd.h"
#include "geometry/oct/volume.h"

namespace sclera {

/// Which page dimension of a TIFF stack runs along the A-scan (depth).
enum class TiffDepthAxis {
  kRows,     ///< each page is a B-scan, depth down its rows (the usual layout)
  kColumns,  ///< each page is a transposed B-scan, depth along its columns
  kPages,    ///< each page is an en-face (C-scan) image, one page per depth
};

/// The geometry a TIFF stack does not carry. The volume's axes are always, in this order:
/// axis 0 = page columns, axis 1 = page rows, axis 2 = page index (so a page is one contiguous
/// slab of the volume). The depth axis (`depth`) steps along +z_M; of the two others, the
/// first in that order steps along +x_M and the second along +y_M. For the usual B-scan stack
/// (depth = kRows): columns → +x_M (lateral axis 1), rows → +z_M (depth, row 0 first), pages →
/// +y_M (lateral axis 2).
struct TiffStackGeometry {
  double column_spacing = 0.0;  ///< step between page columns [m], > 0
  double row_spacing = 0.0;     ///< step between page rows [m], > 0
  double page_spacing = 0.0;    ///< step between pages [m], > 0
  TiffDepthAxis depth = TiffDepthAxis::kRows;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();  ///< centre of voxel (0, 0, 0) in M [m]
};

/// The volume axes' steps in M (columns of the result) for `geometry`, as described at
/// TiffStackGeometry [m].
/// @throws std::invalid_argument for a spacing that is not finite and positive.
[[nodiscard]] Eigen::Matrix3d TiffStackDirections(const TiffStackGeometry& geometry);

/// Reads a multi-page TIFF of 8-bit or 16-bit single-channel pages, all of one size and depth,
/// into a uint8 or uint16 volume laid out and posed as TiffStackGeometry describes (M, m).
/// @throws std::invalid_argument for a bad geometry.
/// @throws VolumeFileError naming the file (and page) for a missing or unreadable file, colour
///         or other-depth pages, or pages that differ in size or depth.
[[nodiscard]] Volume ReadTiffStack(const std::filesystem::path& file,
                                   const TiffStackGeometry& geometry);

/// Writes a uint8 or uint16 volume as a multi-page TIFF: page k is the slab i2 = k, with
/// columns along axis 0 and rows along axis 1 (the inverse of ReadTiffStack's layout). TIFF
/// keeps no geometry: read it back with the TiffStackGeometry that matches the volume. Written
/// to a temporary name and renamed into place.
/// @throws std::invalid_argument for a float or empty volume.
/// @throws VolumeFileError when the file cannot be written.
void WriteTiffStack(const Volume& volume, const std::filesystem::path& file);

}  // namespace sclera
