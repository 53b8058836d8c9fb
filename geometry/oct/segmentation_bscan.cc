#include "geometry/oct/segmentation_bscan.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

namespace sclera::internal {

BScanLayout BScanLayout::Of(const Volume& volume) {
  if (volume.voxel_count() <= 0) {
    throw std::invalid_argument("segmentation: the volume is empty");
  }
  BScanLayout l;
  l.depth_axis = volume.depth_axis();
  l.lateral_axes = volume.lateral_axes();
  const std::array<std::int64_t, 3> stride = {1, volume.size(0), volume.size(0) * volume.size(1)};
  l.rows = volume.size(l.depth_axis);
  l.columns = volume.size(l.lateral_axes[0]);
  l.count = volume.size(l.lateral_axes[1]);
  l.row_stride = stride[l.depth_axis];
  l.column_stride = stride[l.lateral_axes[0]];
  l.bscan_stride = stride[l.lateral_axes[1]];
  l.row_spacing = volume.spacing(l.depth_axis);
  l.column_spacing = volume.spacing(l.lateral_axes[0]);
  return l;
}

namespace {

template <typename T, typename Convert>
void Gather(const std::vector<T>& voxels, const BScanLayout& l, std::int64_t index,
            const Convert& convert, Eigen::MatrixXf* out) {
  const std::int64_t base = index * l.bscan_stride;
  const auto rows = static_cast<int>(l.rows);
  const auto columns = static_cast<int>(l.columns);
  if (l.row_stride <= l.column_stride) {
    for (int x = 0; x < columns; ++x) {
      const T* src = voxels.data() + base + x * l.column_stride;
      float* dst = out->data() + static_cast<std::int64_t>(x) * rows;
      for (int z = 0; z < rows; ++z) dst[z] = convert(src[z * l.row_stride]);
    }
  } else {
    for (int z = 0; z < rows; ++z) {
      const T* src = voxels.data() + base + z * l.row_stride;
      for (int x = 0; x < columns; ++x) (*out)(z, x) = convert(src[x * l.column_stride]);
    }
  }
}

}  // namespace

void ReadBScan(const Volume& volume, const BScanLayout& layout, std::int64_t index,
               const IntensityMap& map, Eigen::MatrixXf* out) {
  out->resize(layout.rows, layout.columns);
  const auto clamp = [&map](float v) { return std::clamp(v, 0.0f, map.ceiling); };
  switch (volume.type()) {
    case VoxelType::kUInt8: {
      std::array<float, 256> table{};
      for (int v = 0; v < 256; ++v)
        table[v] = clamp(static_cast<float>(v) * map.scale - map.offset);
      Gather(
          volume.voxels<std::uint8_t>(), layout, index,
          [&table](std::uint8_t v) { return table[v]; }, out);
      break;
    }
    case VoxelType::kUInt16:
      Gather(
          volume.voxels<std::uint16_t>(), layout, index,
          [&](std::uint16_t v) { return clamp(static_cast<float>(v) * map.scale - map.offset); },
          out);
      break;
    case VoxelType::kFloat32:
      Gather(
          volume.voxels<float>(), layout, index,
          [&](float v) { return std::isfinite(v) ? clamp(v * map.scale - map.offset) : 0.0f; },
          out);
      break;
  }
}

namespace {

// The finite voxels of an even subsample of ≤ 1e6.
std::vector<double> VoxelSample(const Volume& volume) {
  const std::int64_t n = volume.voxel_count();
  // An odd stride so that a subsample does not alias with the axes' periodicity.
  std::int64_t step = std::max<std::int64_t>(1, n / 1000000) | 1;
  std::vector<double> sample;
  sample.reserve(static_cast<std::size_t>(n / step + 1));
  for (std::int64_t i = 0; i < n; i += step) {
    const double v = volume.ValueAt(i);
    if (std::isfinite(v)) sample.push_back(v);
  }
  return sample;
}

// The value below which `fraction` of the sample lies (reorders it; 0 when empty).
double QuantileOf(std::vector<double>& sample, double fraction) {
  if (sample.empty()) return 0.0;
  const auto k = static_cast<std::size_t>(std::clamp(fraction, 0.0, 1.0) *
                                          static_cast<double>(sample.size() - 1));
  std::nth_element(sample.begin(), sample.begin() + static_cast<std::ptrdiff_t>(k), sample.end());
  return sample[k];
}

}  // namespace

double VoxelQuantile(const Volume& volume, double fraction) {
  std::vector<double> sample = VoxelSample(volume);
  return QuantileOf(sample, fraction);
}

// Speckle noise' intensity is exponentially distributed: in dB its median lies
// 10·log10(ln 2 / −ln 0.9) = 8.18 dB above its 10th percentile, and its 25th percentile
// 10·log10(ln 0.75 / ln 0.9) = 4.36 dB above it.
constexpr double kNoiseMedianOver10thDb = 8.1815;
constexpr double kNoise25thOver10thDb = 4.3624;

// The noise' median from the 10th and 25th percentiles of the voxels: 8.18 dB above the 10th
// where they show the noise whole (their spread is then the noise' own 4.36 dB), at the 10th
// where they clip it (the two coincide), in between as far as the spread shows.
namespace {
double NoiseMedian(const Volume& volume) {
  std::vector<double> sample = VoxelSample(volume);
  const double q25 = QuantileOf(sample, 0.25), q10 = QuantileOf(sample, 0.1);
  const double shown = std::clamp((q25 - q10) / kNoise25thOver10thDb, 0.0, 1.0);
  return q10 + shown * kNoiseMedianOver10thDb;
}
}  // namespace

IntensityMap DecibelMap(const Volume& volume, double range_db) {
  IntensityMap map;
  switch (volume.type()) {
    case VoxelType::kUInt8:
    case VoxelType::kUInt16:
      map.scale =
          static_cast<float>(range_db / (volume.type() == VoxelType::kUInt8 ? 255.0 : 65535.0));
      map.noise = std::max(0.0f, static_cast<float>(NoiseMedian(volume)) * map.scale);
      break;
    case VoxelType::kFloat32: {
      map.scale = 1.0f;
      map.ceiling = static_cast<float>(range_db);
      // Black at the noise's median, as an integer display whose black level is the noise (the
      // 10th and 25th percentiles lie in the noise: most of a scan is fluid, air or shadow).
      map.offset = static_cast<float>(NoiseMedian(volume));
      break;
    }
  }
  return map;
}

HeightMap EmptyHeightMap(const Volume& volume, const BScanLayout& layout) {
  HeightMap h;
  h.sizes = {layout.columns, layout.count};
  h.origin = volume.origin();
  h.directions.col(0) = volume.directions().col(layout.lateral_axes[0]);
  h.directions.col(1) = volume.directions().col(layout.lateral_axes[1]);
  h.values.assign(static_cast<std::size_t>(layout.columns * layout.count),
                  std::numeric_limits<float>::quiet_NaN());
  return h;
}

}  // namespace sclera::internal
