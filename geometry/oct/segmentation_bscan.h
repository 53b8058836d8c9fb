#pragma once

#include <algorithm>
#include <array>
#include <atomic>
#include <cstdint>
#include <thread>
#include <vector>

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
};

/// Fills `out` (rows × columns, resized) with B-scan `index` through `map`.
void ReadBScan(const Volume& volume, const BScanLayout& layout, std::int64_t index,
               const IntensityMap& map, Eigen::MatrixXf* out);

/// The value below which `fraction` of the voxels lie (from an even subsample of ≤ 1e6 voxels).
[[nodiscard]] double VoxelQuantile(const Volume& volume, double fraction);

/// Voxels → display dB above the black level: integer voxels span [0, range_db] over their
/// type's range; float voxels are dB, taken from their 10th percentile up.
[[nodiscard]] IntensityMap DecibelMap(const Volume& volume, double range_db);

/// A NaN-filled HeightMap over the volume's lateral grid (origin: the volume's origin).
[[nodiscard]] HeightMap EmptyHeightMap(const Volume& volume, const BScanLayout& layout);

/// Runs body(i) for i in [0, n) on `threads` threads (0: the machine's cores), each index
/// exactly once; body must write only what belongs to index i.
template <typename Body>
void ParallelFor(std::int64_t n, int threads, const Body& body) {
  std::int64_t count = threads > 0 ? threads : std::thread::hardware_concurrency();
  count =
      std::clamp<std::int64_t>(count, 1, std::max<std::int64_t>(1, std::min<std::int64_t>(n, 64)));
  if (count == 1) {
    for (std::int64_t i = 0; i < n; ++i) body(i);
    return;
  }
  std::atomic<std::int64_t> next{0};
  std::vector<std::thread> pool;
  pool.reserve(static_cast<std::size_t>(count));
  for (std::int64_t t = 0; t < count; ++t) {
    pool.emplace_back([&] {
      for (std::int64_t i = next++; i < n; i = next++) body(i);
    });
  }
  for (std::thread& t : pool) t.join();
}

}  // namespace sclera::internal
