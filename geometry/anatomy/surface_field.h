#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace sclera {

/// A regular grid over the x–y plane of the anatomy's grid frame A: node (i, j) lies at
/// (x0 + i·dx, y0 + j·dy). Units: m.
struct LateralGrid {
  std::int64_t nx = 0, ny = 0;
  double x0 = 0.0, y0 = 0.0, dx = 1.0, dy = 1.0;

  [[nodiscard]] std::int64_t size() const { return nx * ny; }
  [[nodiscard]] std::int64_t Index(std::int64_t i, std::int64_t j) const { return i + nx * j; }
  [[nodiscard]] double X(std::int64_t i) const { return x0 + static_cast<double>(i) * dx; }
  [[nodiscard]] double Y(std::int64_t j) const { return y0 + static_cast<double>(j) * dy; }
  [[nodiscard]] bool operator==(const LateralGrid&) const = default;
};

/// A scalar field over a LateralGrid, sampled bilinearly with its gradient. Outside the grid
/// the value of the nearest edge is held (zero gradient across the edge). Values must be finite
/// (see FillAbsent).
class LateralField {
 public:
  LateralField() = default;
  LateralField(LateralGrid grid, std::vector<float> values);

  [[nodiscard]] const LateralGrid& grid() const { return grid_; }
  [[nodiscard]] const std::vector<float>& values() const { return values_; }
  [[nodiscard]] float at(std::int64_t i, std::int64_t j) const {
    return values_[grid_.Index(i, j)];
  }

  /// Bilinear value at (x, y); `gradient` (∂/∂x, ∂/∂y) when non-null.
  [[nodiscard]] double Sample(double x, double y, Eigen::Vector2d* gradient = nullptr) const;

 private:
  LateralGrid grid_;
  std::vector<float> values_;
};

/// Exact Euclidean distance transform on an anisotropic grid (Felzenszwalb & Huttenlocher,
/// "Distance transforms of sampled functions", Theory of Computing 8, 2012): for each node the
/// distance [m] to the nearest node where `site` is true, and (when `nearest` is non-null) that
/// node's index. No site: +∞ and −1 everywhere.
void DistanceTransform(const LateralGrid& grid, const std::vector<bool>& site,
                       std::vector<float>* distance, std::vector<std::int64_t>* nearest = nullptr);

/// `values` with every NaN replaced by the value of the nearest finite node; all NaN: zeros.
[[nodiscard]] std::vector<float> FillAbsent(const LateralGrid& grid, std::vector<float> values);

}  // namespace sclera
