#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace sclera {

/// A surface sampled over a volume's two lateral axes: one value per A-scan, NaN where the
/// surface is absent or hidden. What the value means is said where a HeightMap is made (e.g.
/// "depth along the A-scan from sample 0, optical path" for segmentation). Units: m in memory;
/// files store mm.
struct HeightMap {
  std::array<std::int64_t, 2> sizes = {0, 0};        ///< samples along the two lateral axes
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();  ///< position in M of sample (0, 0) [m]
  Eigen::Matrix<double, 3, 2> directions = Eigen::Matrix<double, 3, 2>::Zero();  ///< steps in M [m]
  std::vector<float> values;  ///< axis 0 fastest; NaN where absent [m]

  [[nodiscard]] float at(std::int64_t i0, std::int64_t i1) const {
    return values[i0 + sizes[0] * i1];
  }
  float& at(std::int64_t i0, std::int64_t i1) { return values[i0 + sizes[0] * i1]; }
};

}  // namespace sclera
