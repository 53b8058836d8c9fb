#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>

#include "geometry/anatomy/surface_field.h"

namespace sclera {

/// A solid of the grid frame A (z grows with depth) over a region of a LateralGrid's nodes: the
/// points over a present node's square (half a node spacing about it; the nodes beyond the grid
/// present when `beyond_present`) between its top z = t(x, y) and its bottom z = b(x, y), the
/// bilinear interpolants of the node depths. Either may be absent (t = −∞, b = +∞). Depths at
/// absent nodes are filled from the nearest present node (FillAbsent) so that t and b are defined
/// everywhere, held beyond the grid; they shape the faces over the present squares next to them.
///
/// Its boundary is the top and bottom faces over the present squares and the side walls over the
/// region's boundary, between the two faces. SignedDistance is the distance to that boundary,
/// found by branch and bound over a min–max pyramid of the grid's cells: so it is a true
/// distance, 1-Lipschitz everywhere, beside steep walls and across islands alike. (A maximum of
/// the lateral, top and bottom terms is not: where the fill's source changes from one island to
/// another it jumps.)
class HeightSlab {
 public:
  struct Options {
    /// Nodes beyond the grid count as present (the region beyond what a scan observed); only
    /// for a solid without faces (lateral only).
    bool beyond_present = false;
    /// Within this distance of the boundary [m] the distance is exact to kAbsoluteTolerance;
    /// beyond it the search may stop up to kRelativeTolerance of the excess short.
    double exact_within = 1e-3;
  };
  static constexpr double kAbsoluteTolerance = 2e-6;  ///< [m]
  static constexpr double kRelativeTolerance = 0.1;

  HeightSlab() = default;
  /// @param present one flag per node of `grid`.
  /// @param top, bottom node depths [m] (values at absent nodes are ignored); empty: absent.
  /// @throws std::invalid_argument on sizes that do not match the grid, no present node,
  ///         non-finite depths at present nodes, a top below its bottom, or faces with
  ///         `beyond_present`.
  HeightSlab(const LateralGrid& grid, const std::vector<bool>& present,
             const std::vector<float>& top, const std::vector<float>& bottom,
             const Options& options);

  [[nodiscard]] const Options& options() const { return options_; }
  [[nodiscard]] bool has_top() const { return has_top_; }
  [[nodiscard]] bool has_bottom() const { return has_bottom_; }
  /// The top and bottom depths at (x, y) (held beyond the grid); ∓∞ when absent.
  [[nodiscard]] double Top(double x, double y, Eigen::Vector2d* gradient = nullptr) const;
  [[nodiscard]] double Bottom(double x, double y, Eigen::Vector2d* gradient = nullptr) const;
  /// A box holding the solid (for quick lower bounds of its distance); unbounded when the
  /// nodes beyond the grid are present.
  [[nodiscard]] const Eigen::Vector3d& box_min() const { return box_min_; }
  [[nodiscard]] const Eigen::Vector3d& box_max() const { return box_max_; }
  /// Whether p lies in the solid (its column's nearest node present, between top and bottom).
  [[nodiscard]] bool Contains(const Eigen::Vector3d& p_A) const;

  /// Signed distance from p_A to the solid's boundary [m]: negative inside. Never understated;
  /// overstated by at most max(kAbsoluteTolerance, kRelativeTolerance × (d − exact_within)),
  /// exact_within from the options unless given (negative: 0). A solid without a boundary
  /// (every node present, within and beyond the grid, no faces) is −∞ away inside. `gradient`
  /// (unit, in A) when non-null: from the nearest boundary point to p, signed (the boundary's
  /// outward normal where p lies on it). No allocation.
  [[nodiscard]] double SignedDistance(const Eigen::Vector3d& p_A,
                                      Eigen::Vector3d* gradient = nullptr) const {
    return SignedDistance(p_A, gradient, options_.exact_within);
  }
  [[nodiscard]] double SignedDistance(const Eigen::Vector3d& p_A, Eigen::Vector3d* gradient,
                                      double exact_within) const;

 private:
  // The depth ranges within a pyramid node of its top face, bottom face and side walls (an
  // empty range, lo > hi, where there is none).
  struct Range {
    float top_lo, top_hi, bottom_lo, bottom_hi, wall_lo, wall_hi;
  };
  // A face within a pyramid node lies within `deviation` (along z) of the plane
  // z = depth + slope_x (x − x_c) + slope_y (y − y_c) about the node's centre (x_c, y_c);
  // inv_norm2 = 1 / (1 + slope_x² + slope_y²).
  struct Plane {
    float depth = 0.0f, slope_x = 0.0f, slope_y = 0.0f, deviation = 0.0f, inv_norm2 = 1.0f;
  };
  struct alignas(64) Node {  // one cache line
    Range range;
    std::array<Plane, 2> plane;  // top, bottom
  };
  struct Level {
    std::int64_t nx = 0, ny = 0;  // node (i, j) covers cells [i·2^l, (i+1)·2^l) of each axis
    std::vector<Node> node;
    // The lateral box of a node's walls (x0, x1, y0, y1), where it has any.
    std::vector<std::array<float, 4>> wall_box;
  };
  void BuildPlanes(int level);
  [[nodiscard]] bool PresentAt(std::int64_t i, std::int64_t j) const;
  // Whether the column at (x, y) is present: its nearest node's (beyond the grid,
  // options_.beyond_present).
  [[nodiscard]] bool ColumnPresent(double x, double y) const;
  // A lower bound of the squared distance from p to the boundary within a pyramid node; once
  // it is known to be at least reach2, possibly less than the full bound.
  [[nodiscard]] double Bound2(int level, std::int64_t i, std::int64_t j, const Eigen::Vector3d& p,
                              double reach2) const;

  LateralGrid grid_;  // padded by one node on every side
  std::vector<char> present_;
  // For each node the nearest present and the nearest absent node (−1: none), whose squares
  // give the search its first candidate where p's column is absent (or p lies inside).
  std::vector<std::int32_t> nearest_present_, nearest_absent_;
  LateralField top_, bottom_;
  bool has_top_ = false, has_bottom_ = false;
  Options options_;
  std::vector<Level> levels_;  // levels_[0]: the cells; the last: one node
  Eigen::Vector3d box_min_ = Eigen::Vector3d::Constant(-std::numeric_limits<double>::infinity());
  Eigen::Vector3d box_max_ = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
};

}  // namespace sclera
