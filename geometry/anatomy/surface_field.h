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

/// Signed lateral distance to the boundary of a region of nodes [m]: negative inside, positive
/// outside, the boundary taken half a node spacing beyond the region's outermost nodes; nodes
/// beyond the grid count as outside. All in: −∞; none in: +∞.
[[nodiscard]] std::vector<float> SignedRegionDistance(const LateralGrid& grid,
                                                      const std::vector<bool>& inside);

/// Signed distance from p_A to the surface z = h(x, y) [m] (z grows with depth): positive
/// above it (z < h), negative below. Found by a damped Gauss–Newton descent of the squared
/// distance to the bilinear surface from the vertical foot (at most four steps; the first is the
/// projection along the normal), so exact to the surface's interpolation wherever the nearest
/// point is unique and on the grid, which holds near the surface. Far from a strongly curved
/// surface (the eye's bowl seen from the vitreous, millimetres away) the descent stops short of
/// the nearest point and overstates the distance (up to 4 % seen 3–10 mm inside an 11 mm bowl;
/// the √3 Lipschitz constant the searches assume leaves 73 % for it). `gradient` (unit, in A) when
/// non-null.
[[nodiscard]] double SignedDistanceToSurface(const LateralField& h, const Eigen::Vector3d& p_A,
                                             Eigen::Vector3d* gradient = nullptr);

}  // namespace sclera
