#include "geometry/anatomy/height_slab.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace sclera {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr float kInfF = std::numeric_limits<float>::infinity();

// A cell's bilinear patch z = h(x, y) through its four corner depths.
struct Patch {
  double x0, y0, dx, dy;
  double h00, h10, h01, h11;

  [[nodiscard]] double At(double x, double y, Eigen::Vector2d* g = nullptr) const {
    const double u = (x - x0) / dx, v = (y - y0) / dy;
    const double a = h10 - h00, b = h01 - h00, c = h11 - h10 - h01 + h00;
    if (g != nullptr) *g = Eigen::Vector2d((a + c * v) / dx, (b + c * u) / dy);
    return h00 + a * u + b * v + c * u * v;
  }
};

// An axis-aligned rectangle of the x–y plane.
struct Rect {
  double x0, x1, y0, y1;
};

// Squared distance from p to the segment a–b, and its nearest point.
double SegmentDistance2(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                        const Eigen::Vector3d& b, Eigen::Vector3d* nearest) {
  const Eigen::Vector3d d = b - a;
  const double length2 = d.squaredNorm();
  const double t = length2 > 0.0 ? std::clamp((p - a).dot(d) / length2, 0.0, 1.0) : 0.0;
  *nearest = a + t * d;
  return (p - *nearest).squaredNorm();
}

// Squared distance along z from p_z to the depth range [lo, hi]: +∞ for an empty range.
double VerticalGap2(double p_z, float lo, float hi) {
  const double gap = std::max({static_cast<double>(lo) - p_z, p_z - static_cast<double>(hi), 0.0});
  return gap * gap;
}

// The nearest point to p of the patch over the rectangle r (within its cell), by branch and
// bound over quarters of r: a quarter is searched when its box (its extent × its corners' depth
// range, which bounds a bilinear patch) is nearer than reach2(), split while its twist (how far
// it departs from a plane: a quarter of its uv coefficient) exceeds allowed(), and otherwise
// searched along its four edges exactly (the patch is linear along them) and inside by
// Gauss–Newton on |q − p_xy|² + (h(q) − p_z)² from its centre: on a planar patch that is a
// convex quadratic, its minimum either inside (where the first step lands) or on an edge. Each
// candidate goes to consider(squared distance, point).
template <class Reach, class Allowed, class Consider>
void SearchFace(const Patch& patch, const Rect& rect, const Eigen::Vector3d& p, Reach&& reach2,
                Allowed&& allowed, Consider&& consider) {
  constexpr int kMaxDepth = 16, kMaxIterations = 4;
  const double uv = std::abs(patch.h11 - patch.h10 - patch.h01 + patch.h00);
  struct Entry {
    Rect r;
    int depth;
  };
  std::array<Entry, 3 * kMaxDepth + 1> stack;
  int size = 0;
  stack[size++] = Entry{rect, 0};
  const Eigen::Vector2d p_xy = p.head<2>();
  while (size > 0) {
    const auto [r, depth] = stack[--size];
    const double z00 = patch.At(r.x0, r.y0), z10 = patch.At(r.x1, r.y0), z01 = patch.At(r.x0, r.y1),
                 z11 = patch.At(r.x1, r.y1);
    const auto [lo, hi] = std::minmax({z00, z10, z01, z11});
    const double gx = std::max({r.x0 - p.x(), p.x() - r.x1, 0.0});
    const double gy = std::max({r.y0 - p.y(), p.y() - r.y1, 0.0});
    const double gz = std::max({lo - p.z(), p.z() - hi, 0.0});
    if (gx * gx + gy * gy + gz * gz >= reach2()) continue;
    const double twist = 0.25 * uv * ((r.x1 - r.x0) / patch.dx) * ((r.y1 - r.y0) / patch.dy);
    // The patch over r lies within `twist` (vertically) of the plane through its corners'
    // mean with its mean slopes: no nearer than that band.
    {
      const double sx = 0.5 * ((z10 - z00) + (z11 - z01)) / (r.x1 - r.x0);
      const double sy = 0.5 * ((z01 - z00) + (z11 - z10)) / (r.y1 - r.y0);
      const double offset = p.z() - 0.25 * (z00 + z10 + z01 + z11) -
                            sx * (p.x() - 0.5 * (r.x0 + r.x1)) - sy * (p.y() - 0.5 * (r.y0 + r.y1));
      const double band = std::max(std::abs(offset) - twist, 0.0);
      if (band * band >= reach2() * (1.0 + sx * sx + sy * sy)) continue;
    }
    if (twist > allowed() && depth < kMaxDepth) {
      const double xm = 0.5 * (r.x0 + r.x1), ym = 0.5 * (r.y0 + r.y1);
      // The quarter holding p's lateral nearest point last, so it is searched first.
      const int a_near = std::clamp(p.x(), r.x0, r.x1) > xm ? 1 : 0;
      const int b_near = std::clamp(p.y(), r.y0, r.y1) > ym ? 1 : 0;
      for (int k = 3; k >= 0; --k) {
        const int a = (k & 1) ^ a_near, b = (k >> 1) ^ b_near;
        stack[size++] =
            Entry{Rect{a ? xm : r.x0, a ? r.x1 : xm, b ? ym : r.y0, b ? r.y1 : ym}, depth + 1};
      }
      continue;
    }
    const Eigen::Vector3d c00(r.x0, r.y0, z00), c10(r.x1, r.y0, z10), c01(r.x0, r.y1, z01),
        c11(r.x1, r.y1, z11);
    Eigen::Vector3d f;
    consider(SegmentDistance2(p, c00, c10, &f), f);
    consider(SegmentDistance2(p, c00, c01, &f), f);
    consider(SegmentDistance2(p, c10, c11, &f), f);
    consider(SegmentDistance2(p, c01, c11, &f), f);
    Eigen::Vector2d q(0.5 * (r.x0 + r.x1), 0.5 * (r.y0 + r.y1)), g;
    double h = patch.At(q.x(), q.y(), &g);
    for (int iteration = 0; iteration < kMaxIterations; ++iteration) {
      const Eigen::Vector2d grad = (q - p_xy) + g * (h - p.z());
      // (I + g gᵀ)⁻¹ = I − g gᵀ / (1 + |g|²).
      q -= grad - g * (g.dot(grad) / (1.0 + g.squaredNorm()));
      h = patch.At(q.x(), q.y(), &g);
    }
    if (q.x() >= r.x0 && q.x() <= r.x1 && q.y() >= r.y0 && q.y() <= r.y1) {
      consider((q - p_xy).squaredNorm() + (h - p.z()) * (h - p.z()),
               Eigen::Vector3d(q.x(), q.y(), h));
    }
  }
}

// Squared distance from p to a side wall: over the lateral segment a–b (axis-aligned), between
// the depths lo and hi (each linear along it, from its value at a to its value at b; absent: ∓∞).
double WallDistance2(const Eigen::Vector3d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b,
                     bool has_lo, double lo_a, double lo_b, bool has_hi, double hi_a, double hi_b,
                     Eigen::Vector3d* nearest) {
  const double length = (b - a).norm();
  const Eigen::Vector2d e = (b - a) / length;
  const Eigen::Vector2d r = p.head<2>() - a;
  const double s = r.dot(e);
  const double across2 = (r - s * e).squaredNorm();
  const auto lo = [&](double t) { return has_lo ? lo_a + (lo_b - lo_a) * t : -kInf; };
  const auto hi = [&](double t) { return has_hi ? hi_a + (hi_b - hi_a) * t : kInf; };
  // In the wall's plane (s along it, z): the trapezoid 0 ≤ s ≤ length, lo ≤ z ≤ hi, convex.
  double best2 = kInf, best_s = 0.0, best_z = 0.0;
  const auto candidate = [&](double cs, double cz) {
    const double d2 = (s - cs) * (s - cs) + (p.z() - cz) * (p.z() - cz);
    if (d2 < best2) {
      best2 = d2;
      best_s = cs;
      best_z = cz;
    }
  };
  if (s >= 0.0 && s <= length && p.z() >= lo(s / length) && p.z() <= hi(s / length)) {
    candidate(s, p.z());
  } else {
    candidate(0.0, std::clamp(p.z(), lo(0.0), hi(0.0)));
    candidate(length, std::clamp(p.z(), lo(1.0), hi(1.0)));
    const auto edge = [&](double z0, double z1) {
      const Eigen::Vector2d d(length, z1 - z0);
      const double t =
          std::clamp((Eigen::Vector2d(s, p.z() - z0)).dot(d) / d.squaredNorm(), 0.0, 1.0);
      candidate(t * length, z0 + t * (z1 - z0));
    };
    if (has_lo) edge(lo_a, lo_b);
    if (has_hi) edge(hi_a, hi_b);
  }
  const Eigen::Vector2d at = a + best_s * e;
  *nearest = Eigen::Vector3d(at.x(), at.y(), best_z);
  return across2 + best2;
}

// A damped Gauss–Newton descent on |q − p_xy|² + (h(q) − p_z)² over a whole field (across its
// cells), each step halved until the value falls. Returns the value at the foot q it reaches
// (with h and its gradient there).
double DescendOnField(const LateralField& field, const Eigen::Vector3d& p, Eigen::Vector2d* q,
                      double* h, Eigen::Vector2d* g, int max_iterations) {
  constexpr int kMaxHalvings = 12;
  const Eigen::Vector2d p_xy = p.head<2>();
  double value = (*q - p_xy).squaredNorm() + (*h - p.z()) * (*h - p.z());
  for (int iteration = 0; iteration < max_iterations && value > 0.0; ++iteration) {
    const Eigen::Vector2d grad = (*q - p_xy) + *g * (*h - p.z());
    // (I + g gᵀ)⁻¹ = I − g gᵀ / (1 + |g|²).
    Eigen::Vector2d step = -(grad - *g * (g->dot(grad) / (1.0 + g->squaredNorm())));
    // Settled: the step is below 1 nm or 10⁻³ of the distance (the distance's error is second
    // order in the foot's).
    const double settle = std::max(1e-9, 1e-3 * std::sqrt(value));
    if (step.squaredNorm() < settle * settle) break;
    bool accepted = false;
    for (int halving = 0; halving < kMaxHalvings && !accepted; ++halving) {
      const Eigen::Vector2d trial = *q + step;
      Eigen::Vector2d g_trial;
      const double h_trial = field.Sample(trial.x(), trial.y(), &g_trial);
      const double v_trial = (trial - p_xy).squaredNorm() + (h_trial - p.z()) * (h_trial - p.z());
      if (v_trial < value) {
        *q = trial;
        *h = h_trial;
        *g = g_trial;
        value = v_trial;
        accepted = true;
      } else {
        step *= 0.5;
      }
    }
    if (!accepted) break;
  }
  return value;
}

}  // namespace

HeightSlab::HeightSlab(const LateralGrid& grid, const std::vector<bool>& present,
                       const std::vector<float>& top, const std::vector<float>& bottom,
                       const Options& options)
    : has_top_(!top.empty()), has_bottom_(!bottom.empty()), options_(options) {
  if (grid.nx < 1 || grid.ny < 1 || !(grid.dx > 0.0) || !(grid.dy > 0.0)) {
    throw std::invalid_argument("HeightSlab: empty grid or non-positive spacing");
  }
  const std::int64_t n = grid.size();
  if (static_cast<std::int64_t>(present.size()) != n ||
      (has_top_ && static_cast<std::int64_t>(top.size()) != n) ||
      (has_bottom_ && static_cast<std::int64_t>(bottom.size()) != n)) {
    throw std::invalid_argument("HeightSlab: flags or depths do not match the grid");
  }
  if (options.beyond_present && (has_top_ || has_bottom_)) {
    throw std::invalid_argument(
        "HeightSlab: a solid present beyond the grid has no faces (it is lateral only)");
  }
  bool any = options.beyond_present;
  for (std::int64_t k = 0; k < n; ++k) {
    if (!present[k]) continue;
    any = true;
    if ((has_top_ && !std::isfinite(top[k])) || (has_bottom_ && !std::isfinite(bottom[k]))) {
      throw std::invalid_argument("HeightSlab: a present node's depth is not finite");
    }
    if (has_top_ && has_bottom_ && top[k] > bottom[k]) {
      throw std::invalid_argument("HeightSlab: a present node's top lies below its bottom");
    }
  }
  if (!any) throw std::invalid_argument("HeightSlab: no node is present");

  // Padded by one node on every side: its walls at the grid's edge then lie in the pyramid's
  // cells, and its depths there hold the edge's (as LateralField::Sample does).
  grid_ =
      LateralGrid{grid.nx + 2, grid.ny + 2, grid.x0 - grid.dx, grid.y0 - grid.dy, grid.dx, grid.dy};
  present_.assign(grid_.size(), options.beyond_present ? 1 : 0);
  for (std::int64_t j = 0; j < grid.ny; ++j) {
    for (std::int64_t i = 0; i < grid.nx; ++i) {
      present_[grid_.Index(i + 1, j + 1)] = present[grid.Index(i, j)] ? 1 : 0;
    }
  }
  {
    std::vector<bool> site(grid_.size());
    std::vector<float> unused;
    std::vector<std::int64_t> nearest;
    for (int state = 0; state < 2; ++state) {
      for (std::int64_t k = 0; k < grid_.size(); ++k) site[k] = (present_[k] != 0) == (state == 0);
      DistanceTransform(grid_, site, &unused, &nearest);
      std::vector<std::int32_t>& out = state == 0 ? nearest_present_ : nearest_absent_;
      out.assign(nearest.begin(), nearest.end());
    }
  }
  const auto padded_field = [&](const std::vector<float>& depth) {
    std::vector<float> v(depth);
    for (std::int64_t k = 0; k < n; ++k) {
      if (!present[k]) v[k] = std::numeric_limits<float>::quiet_NaN();
    }
    v = FillAbsent(grid, std::move(v));
    std::vector<float> out(grid_.size());
    for (std::int64_t j = 0; j < grid_.ny; ++j) {
      const std::int64_t jj = std::clamp<std::int64_t>(j - 1, 0, grid.ny - 1);
      for (std::int64_t i = 0; i < grid_.nx; ++i) {
        const std::int64_t ii = std::clamp<std::int64_t>(i - 1, 0, grid.nx - 1);
        out[grid_.Index(i, j)] = v[grid.Index(ii, jj)];
      }
    }
    return LateralField(grid_, std::move(out));
  };
  if (has_top_) top_ = padded_field(top);
  if (has_bottom_) bottom_ = padded_field(bottom);

  // The cells' ranges: a face over a cell's present squares lies within its corners' depths, and
  // so do the walls between them (between the top's least and the bottom's greatest).
  Level cells;
  cells.nx = grid_.nx - 1;
  cells.ny = grid_.ny - 1;
  cells.node.resize(cells.nx * cells.ny);
  cells.wall_box.assign(cells.nx * cells.ny, {kInfF, -kInfF, kInfF, -kInfF});
  for (std::int64_t j = 0; j < cells.ny; ++j) {
    for (std::int64_t i = 0; i < cells.nx; ++i) {
      Range r{kInfF, -kInfF, kInfF, -kInfF, kInfF, -kInfF};
      const bool p00 = PresentAt(i, j), p10 = PresentAt(i + 1, j), p01 = PresentAt(i, j + 1),
                 p11 = PresentAt(i + 1, j + 1);
      const auto corners = [&](const LateralField& f) {
        return std::minmax({f.at(i, j), f.at(i + 1, j), f.at(i, j + 1), f.at(i + 1, j + 1)});
      };
      if (p00 || p10 || p01 || p11) {
        if (has_top_) std::tie(r.top_lo, r.top_hi) = corners(top_);
        if (has_bottom_) std::tie(r.bottom_lo, r.bottom_hi) = corners(bottom_);
      }
      if (p00 != p10 || p01 != p11 || p00 != p01 || p10 != p11) {
        r.wall_lo = has_top_ ? r.top_lo : -kInfF;
        r.wall_hi = has_bottom_ ? r.bottom_hi : kInfF;
        // The walls lie on the cross through the cell's centre.
        const float xm = static_cast<float>(0.5 * (grid_.X(i) + grid_.X(i + 1)));
        const float ym = static_cast<float>(0.5 * (grid_.Y(j) + grid_.Y(j + 1)));
        std::array<float, 4>& box = cells.wall_box[i + cells.nx * j];
        box = {xm, xm, ym, ym};
        if (p00 != p01 || p10 != p11) {  // along x, at y = ym
          if (p00 != p01) box[0] = static_cast<float>(grid_.X(i));
          if (p10 != p11) box[1] = static_cast<float>(grid_.X(i + 1));
        }
        if (p00 != p10) box[2] = static_cast<float>(grid_.Y(j));
        if (p01 != p11) box[3] = static_cast<float>(grid_.Y(j + 1));
      }
      cells.node[i + cells.nx * j].range = r;
    }
  }
  levels_.push_back(std::move(cells));
  while (levels_.back().nx > 1 || levels_.back().ny > 1) {
    const Level& below = levels_.back();
    Level up;
    up.nx = (below.nx + 1) / 2;
    up.ny = (below.ny + 1) / 2;
    up.node.resize(up.nx * up.ny);
    for (Node& n : up.node) n.range = Range{kInfF, -kInfF, kInfF, -kInfF, kInfF, -kInfF};
    up.wall_box.assign(up.nx * up.ny, {kInfF, -kInfF, kInfF, -kInfF});
    for (std::int64_t j = 0; j < below.ny; ++j) {
      for (std::int64_t i = 0; i < below.nx; ++i) {
        Range& u = up.node[i / 2 + up.nx * (j / 2)].range;
        const Range& b = below.node[i + below.nx * j].range;
        u.top_lo = std::min(u.top_lo, b.top_lo);
        u.top_hi = std::max(u.top_hi, b.top_hi);
        u.bottom_lo = std::min(u.bottom_lo, b.bottom_lo);
        u.bottom_hi = std::max(u.bottom_hi, b.bottom_hi);
        u.wall_lo = std::min(u.wall_lo, b.wall_lo);
        u.wall_hi = std::max(u.wall_hi, b.wall_hi);
        std::array<float, 4>& ub = up.wall_box[i / 2 + up.nx * (j / 2)];
        const std::array<float, 4>& bb = below.wall_box[i + below.nx * j];
        ub = {std::min(ub[0], bb[0]), std::max(ub[1], bb[1]), std::min(ub[2], bb[2]),
              std::max(ub[3], bb[3])};
      }
    }
    levels_.push_back(std::move(up));
  }
  for (int level = 0; level < static_cast<int>(levels_.size()); ++level) BuildPlanes(level);
  if (!options.beyond_present) {
    const Range& r = levels_.back().node[0].range;
    double xmin = kInf, xmax = -kInf, ymin = kInf, ymax = -kInf;
    for (std::int64_t j = 0; j < grid_.ny; ++j) {
      for (std::int64_t i = 0; i < grid_.nx; ++i) {
        if (!PresentAt(i, j)) continue;
        xmin = std::min(xmin, grid_.X(i));
        xmax = std::max(xmax, grid_.X(i));
        ymin = std::min(ymin, grid_.Y(j));
        ymax = std::max(ymax, grid_.Y(j));
      }
    }
    box_min_ = Eigen::Vector3d(xmin - 0.5 * grid_.dx, ymin - 0.5 * grid_.dy,
                               std::min({r.top_lo, r.bottom_lo, r.wall_lo}));
    box_max_ = Eigen::Vector3d(xmax + 0.5 * grid_.dx, ymax + 0.5 * grid_.dy,
                               std::max({r.top_hi, r.bottom_hi, r.wall_hi}));
  }
}

void HeightSlab::BuildPlanes(int level) {
  Level& l = levels_[level];
  const Level& cells = levels_[0];
  const std::int64_t span = std::int64_t{1} << level;
  const auto extent = [&](std::int64_t i, std::int64_t j) {
    return std::array<std::int64_t, 4>{i * span, std::min((i + 1) * span, cells.nx), j * span,
                                       std::min((j + 1) * span, cells.ny)};
  };
  for (int f = 0; f < 2; ++f) {
    if (!(f == 0 ? has_top_ : has_bottom_)) continue;
    const LateralField& h = f == 0 ? top_ : bottom_;
    // The plane through the node's corners' mean with their mean slopes.
    for (std::int64_t j = 0; j < l.ny; ++j) {
      for (std::int64_t i = 0; i < l.nx; ++i) {
        const auto [i0, i1, j0, j1] = extent(i, j);
        const double z00 = h.at(i0, j0), z10 = h.at(i1, j0), z01 = h.at(i0, j1), z11 = h.at(i1, j1);
        Plane& plane = l.node[i + l.nx * j].plane[f];
        plane.depth = static_cast<float>(0.25 * (z00 + z10 + z01 + z11));
        plane.slope_x =
            static_cast<float>(0.5 * ((z10 - z00) + (z11 - z01)) / (grid_.X(i1) - grid_.X(i0)));
        plane.slope_y =
            static_cast<float>(0.5 * ((z01 - z00) + (z11 - z10)) / (grid_.Y(j1) - grid_.Y(j0)));
        // Rounded down, so the band's distance stays a lower bound.
        plane.inv_norm2 = static_cast<float>(
            (1.0 - 1e-6) / (1.0 + static_cast<double>(plane.slope_x) * plane.slope_x +
                            static_cast<double>(plane.slope_y) * plane.slope_y));
      }
    }
    // Its deviation: a bilinear patch less a plane is bilinear, extreme at the cell's corners;
    // over the cells the face covers (a present corner).
    for (std::int64_t cj = 0; cj < cells.ny; ++cj) {
      for (std::int64_t ci = 0; ci < cells.nx; ++ci) {
        const Range& r = cells.node[ci + cells.nx * cj].range;
        if (!((f == 0 ? r.top_lo : r.bottom_lo) <= (f == 0 ? r.top_hi : r.bottom_hi))) continue;
        const std::int64_t i = ci >> level, j = cj >> level;
        const auto [i0, i1, j0, j1] = extent(i, j);
        Plane& plane = l.node[i + l.nx * j].plane[f];
        const double xc = 0.5 * (grid_.X(i0) + grid_.X(i1)), yc = 0.5 * (grid_.Y(j0) + grid_.Y(j1));
        for (std::int64_t b = cj; b <= cj + 1; ++b) {
          for (std::int64_t a = ci; a <= ci + 1; ++a) {
            const double e = h.at(a, b) - (plane.depth + plane.slope_x * (grid_.X(a) - xc) +
                                           plane.slope_y * (grid_.Y(b) - yc));
            // Rounded up past the float's rounding of the plane.
            plane.deviation =
                std::max(plane.deviation, static_cast<float>(std::abs(e) * (1 + 1e-6) + 1e-9));
          }
        }
      }
    }
  }
}

bool HeightSlab::PresentAt(std::int64_t i, std::int64_t j) const {
  return present_[grid_.Index(i, j)] != 0;
}

double HeightSlab::Top(double x, double y, Eigen::Vector2d* gradient) const {
  if (!has_top_) {
    if (gradient != nullptr) gradient->setZero();
    return -kInf;
  }
  return top_.Sample(x, y, gradient);
}

double HeightSlab::Bottom(double x, double y, Eigen::Vector2d* gradient) const {
  if (!has_bottom_) {
    if (gradient != nullptr) gradient->setZero();
    return kInf;
  }
  return bottom_.Sample(x, y, gradient);
}

bool HeightSlab::ColumnPresent(double x, double y) const {
  const double u = (x - grid_.x0) / grid_.dx, v = (y - grid_.y0) / grid_.dy;
  if (!(u > -0.5 && v > -0.5 && u < static_cast<double>(grid_.nx) - 0.5 &&
        v < static_cast<double>(grid_.ny) - 0.5)) {
    return options_.beyond_present;
  }
  return PresentAt(std::llround(u), std::llround(v));
}

bool HeightSlab::Contains(const Eigen::Vector3d& p_A) const {
  return ColumnPresent(p_A.x(), p_A.y()) && p_A.z() >= Top(p_A.x(), p_A.y()) &&
         p_A.z() <= Bottom(p_A.x(), p_A.y());
}

double HeightSlab::Bound2(int level, std::int64_t i, std::int64_t j, const Eigen::Vector3d& p,
                          double reach2) const {
  const Level& l = levels_[level];
  const Node& node = l.node[i + l.nx * j];
  const Range& r = node.range;
  const std::int64_t span = std::int64_t{1} << level;
  const std::int64_t cells_x = levels_[0].nx, cells_y = levels_[0].ny;
  const double x0 = grid_.X(i * span), x1 = grid_.X(std::min((i + 1) * span, cells_x));
  const double y0 = grid_.Y(j * span), y1 = grid_.Y(std::min((j + 1) * span, cells_y));
  const double gx = std::max({x0 - p.x(), p.x() - x1, 0.0});
  const double gy = std::max({y0 - p.y(), p.y() - y1, 0.0});
  const double lateral2 = gx * gx + gy * gy;
  if (lateral2 >= reach2) return lateral2;  // nothing here can be nearer
  // A face: no nearer than its box, nor than the band about its plane (only worth its cost
  // where the box does not already rule the node out).
  const double xc = 0.5 * (x0 + x1), yc = 0.5 * (y0 + y1);
  const auto face = [&](const Plane& plane, float lo, float hi) {
    const double box2 = lateral2 + VerticalGap2(p.z(), lo, hi);
    if (box2 >= reach2) return box2;
    const double offset =
        p.z() - (plane.depth + plane.slope_x * (p.x() - xc) + plane.slope_y * (p.y() - yc));
    const double band = std::max(std::abs(offset) - plane.deviation, 0.0);
    return std::max(box2, band * band * plane.inv_norm2);
  };
  double bound2 = kInf;
  if (r.wall_lo <= r.wall_hi) {  // walls: within their own box
    const std::array<float, 4>& box = l.wall_box[i + l.nx * j];
    const double wx = std::max({box[0] - p.x(), p.x() - box[1], 0.0});
    const double wy = std::max({box[2] - p.y(), p.y() - box[3], 0.0});
    bound2 = wx * wx + wy * wy + VerticalGap2(p.z(), r.wall_lo, r.wall_hi);
  }
  if (has_top_ && bound2 > lateral2) {
    bound2 = std::min(bound2, face(node.plane[0], r.top_lo, r.top_hi));
  }
  if (has_bottom_ && bound2 > lateral2) {
    bound2 = std::min(bound2, face(node.plane[1], r.bottom_lo, r.bottom_hi));
  }
  return bound2;
}

double HeightSlab::SignedDistance(const Eigen::Vector3d& p_A, Eigen::Vector3d* gradient,
                                  double exact_within) const {
  const bool inside = Contains(p_A);
  enum class Part { kTop, kBottom, kWall };
  double best2 = kInf;
  Eigen::Vector3d foot = p_A;
  Part part = Part::kTop;
  Eigen::Vector2d wall_normal = Eigen::Vector2d::Zero();
  // A box at squared distance b2 can hold a nearer point only if it is nearer than the best so
  // far by more than the tolerance: b2 < reach2.
  double reach2 = kInf;
  // Stopping within k/(1 + k) of the best so far's excess keeps the result within k of the
  // true distance's excess.
  exact_within = std::max(exact_within, 0.0);
  const auto tolerance = [&] {
    return std::max(kAbsoluteTolerance, kRelativeTolerance / (1.0 + kRelativeTolerance) *
                                            (std::sqrt(best2) - exact_within));
  };
  const auto consider = [&](double d2, const Eigen::Vector3d& f, Part kind) {
    if (!(d2 < best2)) return false;
    best2 = d2;
    foot = f;
    part = kind;
    const double reach = std::sqrt(best2) - tolerance();
    reach2 = reach > 0.0 ? reach * reach : -1.0;
    return true;
  };

  // A cell: the faces over its present quarters (each quarter is its corner node's square),
  // whole where all four are present; the walls between present and absent quarters.
  const auto search_cell = [&](std::int64_t i, std::int64_t j) {
    const double xa = grid_.X(i), xb = grid_.X(i + 1), ya = grid_.Y(j), yb = grid_.Y(j + 1);
    const double xm = 0.5 * (xa + xb), ym = 0.5 * (ya + yb);
    const std::array<std::array<bool, 2>, 2> in{
        {{PresentAt(i, j), PresentAt(i, j + 1)}, {PresentAt(i + 1, j), PresentAt(i + 1, j + 1)}}};
    const auto patch = [&](const LateralField& f) {
      return Patch{xa,
                   ya,
                   grid_.dx,
                   grid_.dy,
                   f.at(i, j),
                   f.at(i + 1, j),
                   f.at(i, j + 1),
                   f.at(i + 1, j + 1)};
    };
    const Patch top = has_top_ ? patch(top_) : Patch{};
    const Patch bottom = has_bottom_ ? patch(bottom_) : Patch{};
    const auto faces = [&](const Rect& r) {
      for (const Part kind : {Part::kTop, Part::kBottom}) {
        if (!(kind == Part::kTop ? has_top_ : has_bottom_)) continue;
        const Patch& h = kind == Part::kTop ? top : bottom;
        SearchFace(
            h, r, p_A, [&] { return reach2; }, [&] { return 0.25 * tolerance(); },
            [&](double d2, const Eigen::Vector3d& f) { consider(d2, f, kind); });
      }
    };
    if (in[0][0] && in[1][0] && in[0][1] && in[1][1]) {
      faces(Rect{xa, xb, ya, yb});
    } else {
      for (int a = 0; a < 2; ++a) {
        for (int b = 0; b < 2; ++b) {
          if (in[a][b]) faces(Rect{a ? xm : xa, a ? xb : xm, b ? ym : ya, b ? yb : ym});
        }
      }
    }
    // A wall between the quarters of corners c0 and c1 (one present), along the lateral
    // segment from s0 to s1; `normal` points from c0's quarter to c1's.
    const auto wall = [&](bool in0, bool in1, const Eigen::Vector2d& s0, const Eigen::Vector2d& s1,
                          const Eigen::Vector2d& normal) {
      if (in0 == in1) return;
      Eigen::Vector3d f;
      const double d2 =
          WallDistance2(p_A, s0, s1, has_top_, has_top_ ? top.At(s0.x(), s0.y()) : 0.0,
                        has_top_ ? top.At(s1.x(), s1.y()) : 0.0, has_bottom_,
                        has_bottom_ ? bottom.At(s0.x(), s0.y()) : 0.0,
                        has_bottom_ ? bottom.At(s1.x(), s1.y()) : 0.0, &f);
      if (consider(d2, f, Part::kWall)) wall_normal = in0 ? normal : Eigen::Vector2d(-normal);
    };
    wall(in[0][0], in[1][0], {xm, ya}, {xm, ym}, {1.0, 0.0});
    wall(in[0][1], in[1][1], {xm, ym}, {xm, yb}, {1.0, 0.0});
    wall(in[0][0], in[0][1], {xa, ym}, {xm, ym}, {0.0, 1.0});
    wall(in[1][0], in[1][1], {xm, ym}, {xb, ym}, {0.0, 1.0});
  };

  // A descent over a face's field from `start`: its foot is a candidate where it lies over the
  // present squares (elsewhere the field is fill, nothing of the solid).
  const auto descend = [&](Part kind, const Eigen::Vector2d& start, int iterations) {
    const LateralField& field = kind == Part::kTop ? top_ : bottom_;
    Eigen::Vector2d q = start, g;
    double h = field.Sample(q.x(), q.y(), &g);
    const double d2 = DescendOnField(field, p_A, &q, &h, &g, iterations);
    if (ColumnPresent(q.x(), q.y())) consider(d2, Eigen::Vector3d(q.x(), q.y(), h), kind);
  };
  // The first candidates. Outside, the nearest point of the nearest present node's column;
  // inside, the nearest absent node's square at p's depth (a point of the complement: the
  // boundary is no farther).
  {
    const auto node = [](double v, std::int64_t n) {
      return std::clamp<std::int64_t>(std::llround(v), 0, n - 1);
    };
    const std::int64_t k = grid_.Index(node((p_A.x() - grid_.x0) / grid_.dx, grid_.nx),
                                       node((p_A.y() - grid_.y0) / grid_.dy, grid_.ny));
    const std::int64_t m = inside ? nearest_absent_[k] : nearest_present_[k];
    if (m >= 0) {
      const double cx = grid_.X(m % grid_.nx), cy = grid_.Y(m / grid_.nx);
      const double hx = 0.5 * grid_.dx, hy = 0.5 * grid_.dy;
      const double qx = std::clamp(p_A.x(), cx - hx, cx + hx);
      const double qy = std::clamp(p_A.y(), cy - hy, cy + hy);
      const double qz = inside ? p_A.z() : std::clamp(p_A.z(), Top(qx, qy), Bottom(qx, qy));
      if (consider((Eigen::Vector3d(qx, qy, qz) - p_A).squaredNorm(), Eigen::Vector3d(qx, qy, qz),
                   Part::kWall)) {
        // Its normal, should p lie on it: across the square's side p is nearest.
        const double ox = (p_A.x() - cx) / hx, oy = (p_A.y() - cy) / hy;
        wall_normal = std::abs(ox) >= std::abs(oy) ? Eigen::Vector2d(ox >= 0 ? 1.0 : -1.0, 0.0)
                                                   : Eigen::Vector2d(0.0, oy >= 0 ? 1.0 : -1.0);
        if (inside) wall_normal = -wall_normal;
      }
    }
  }
  // The descents from the vertical feet, where p's column is present (on a smooth face they end
  // at the nearest point, which the search then only confirms).
  if (ColumnPresent(p_A.x(), p_A.y())) {
    // The vertically nearer face only: the search rules out the other.
    const double to_top = has_top_ ? std::abs(p_A.z() - Top(p_A.x(), p_A.y())) : kInf;
    const double to_bottom = has_bottom_ ? std::abs(p_A.z() - Bottom(p_A.x(), p_A.y())) : kInf;
    if (to_top <= to_bottom && has_top_) descend(Part::kTop, p_A.head<2>(), 4);
    if (to_bottom < to_top) descend(Part::kBottom, p_A.head<2>(), 4);
  }

  // Depth-first over the pyramid, nearer children first. Each pop pushes at most four, so the
  // stack never holds more than three per level plus one.
  struct Entry {
    int level;
    std::int64_t i, j;
    double bound2;
  };
  std::array<Entry, 256> stack;
  int size = 0;
  const int levels = static_cast<int>(levels_.size());
  if (std::isinf(reach2)) {
    stack[size++] = Entry{levels - 1, 0, 0, Bound2(levels - 1, 0, 0, p_A, reach2)};
  } else if (reach2 > 0.0) {
    // Anything nearer lies within `reach` of p laterally: start from the nodes of the finest
    // level at least that size which meet the square about p (at most 3 × 3).
    const double reach = std::sqrt(reach2);
    int level = 0;
    while (level + 1 < levels &&
           static_cast<double>(std::int64_t{1} << level) * std::min(grid_.dx, grid_.dy) < reach) {
      ++level;
    }
    const Level& l = levels_[level];
    const double sx = static_cast<double>(std::int64_t{1} << level) * grid_.dx;
    const double sy = static_cast<double>(std::int64_t{1} << level) * grid_.dy;
    const auto first = [](double v, std::int64_t n) {
      return std::clamp<std::int64_t>(static_cast<std::int64_t>(std::floor(v)), 0, n - 1);
    };
    const std::int64_t i0 = first((p_A.x() - reach - grid_.x0) / sx, l.nx);
    const std::int64_t i1 = first((p_A.x() + reach - grid_.x0) / sx, l.nx);
    const std::int64_t j0 = first((p_A.y() - reach - grid_.y0) / sy, l.ny);
    const std::int64_t j1 = first((p_A.y() + reach - grid_.y0) / sy, l.ny);
    for (std::int64_t j = j0; j <= j1; ++j) {
      for (std::int64_t i = i0; i <= i1; ++i) {
        stack[size++] = Entry{level, i, j, Bound2(level, i, j, p_A, reach2)};
      }
    }
  }
  while (size > 0) {
    const Entry e = stack[--size];
    if (e.bound2 >= reach2) continue;
    if (e.level == 0) {
      search_cell(e.i, e.j);
      continue;
    }
    const Level& below = levels_[e.level - 1];
    std::array<Entry, 4> children;
    int n = 0;
    for (std::int64_t cj = 2 * e.j; cj <= 2 * e.j + 1 && cj < below.ny; ++cj) {
      for (std::int64_t ci = 2 * e.i; ci <= 2 * e.i + 1 && ci < below.nx; ++ci) {
        const double b2 = Bound2(e.level - 1, ci, cj, p_A, reach2);
        if (b2 < reach2) children[n++] = Entry{e.level - 1, ci, cj, b2};
      }
    }
    // Farthest first onto the stack, so the nearest is searched first (insertion sort of ≤ 4).
    for (int a = 1; a < n; ++a) {
      for (int b = a; b > 0 && children[b - 1].bound2 < children[b].bound2; --b) {
        std::swap(children[b - 1], children[b]);
      }
    }
    for (int c = 0; c < n; ++c) stack[size++] = children[c];
  }

  // The search stops within its tolerance of the nearest point, which leaves the direction to
  // it loose (by √(2·tolerance / distance)); where the gradient is asked for, a descent from the
  // foot settles it. It only ever brings the foot nearer.
  if (gradient != nullptr && part != Part::kWall && best2 > 0.0 && std::isfinite(best2)) {
    descend(part, foot.head<2>(), 8);
  }

  const double distance = std::sqrt(best2);
  const double sign = inside ? -1.0 : 1.0;
  if (gradient != nullptr) {
    const Eigen::Vector3d offset = p_A - foot;
    const double length = offset.norm();
    if (length > 1e-12) {
      *gradient = sign * offset / length;
    } else {  // on the boundary: its outward normal
      Eigen::Vector2d g = Eigen::Vector2d::Zero();
      switch (part) {
        case Part::kTop:
          (void)Top(foot.x(), foot.y(), &g);
          *gradient = Eigen::Vector3d(g.x(), g.y(), -1.0).normalized();
          break;
        case Part::kBottom:
          (void)Bottom(foot.x(), foot.y(), &g);
          *gradient = Eigen::Vector3d(-g.x(), -g.y(), 1.0).normalized();
          break;
        case Part::kWall:
          *gradient = Eigen::Vector3d(wall_normal.x(), wall_normal.y(), 0.0);
          break;
      }
    }
  }
  return sign * distance;
}

}  // namespace sclera
