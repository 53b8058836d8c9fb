#pragma once

#include <array>
#include <cstdint>

#include <Eigen/Core>

#include "geometry/oct/height_map.h"
#include "geometry/oct/volume.h"

namespace sclera::internal {

/// How a volume splits into B-scans: rows = samples along the depth axis, columns = A-scans
/// along the first lateral axis, one B-scan per sample of the second lateral axis.
struct BScanLayout {
  int depth_axis = 0;
  std::array<int, 2> lateral_axes = {1, 2};
  std::int64_t rows = 0, columns = 0, count = 0;
  std::int64_t row_stride = 0, column_stride = 0, bscan_stride = 0;  ///< in voxels
  double row_spacing = 0.0;                                          ///< [m] along the A-scan
  double column_spacing = 0.0;  ///< [m] between A-scans of one B-scan

  /// @throws std::invalid_argument for an empty volume.
  [[nodiscard]] static BScanLayout Of(const Volume& volume);
};

/// Maps voxel values v to intensities (v · scale − offset) clamped to [0, ceiling].
struct IntensityMap {
  float scale = 1.0f;
  float offset = 0.0f;
  float ceiling = 1e30f;
  /// The speckle noise' median on the mapped scale [dB]: 0 where black is at the noise (or the
  /// display clips it there), else how far above black the display shows it.
  float noise = 0.0f;
};

/// Fills `out` (rows × columns, resized) with B-scan `index` through `map`.
void ReadBScan(const Volume& volume, const BScanLayout& layout, std::int64_t index,
               const IntensityMap& map, Eigen::MatrixXf* out);

/// The value below which `fraction` of the voxels lie (from an even subsample of ≤ 1e6 voxels).
[[nodiscard]] double VoxelQuantile(const Volume& volume, double fraction);

/// Voxels → display dB above the black level: integer voxels span [0, range_db] over their
/// type's range; float voxels are dB, black at the noise's median (from their 10th and 25th
/// percentiles: speckle noise' own spread).
[[nodiscard]] IntensityMap DecibelMap(const Volume& volume, double range_db);

/// A NaN-filled HeightMap over the volume's lateral grid (origin: the volume's origin).
[[nodiscard]] HeightMap EmptyHeightMap(const Volume& volume, const BScanLayout& layout);

}  // namespace sclera::internal
