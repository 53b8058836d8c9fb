#include "geometry/anatomy/optical_correction.h"
#include "geometry/math/refraction.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <memory>
#include <stdexcept>

#include <fmt/format.h>

namespace sclera {

const GeometricSurface* GeometricScan::Find(const std::string& label) const {
  for (const GeometricSurface& s : surfaces) {
    if (s.label == label) return &s;
  }
  return nullptr;
}

double GroupIndexBelow(EyeKind kind, const std::string& label, const OcularMedia& m) {
  if (kind == EyeKind::kAnterior) {
    if (label.empty()) return m.air;
    if (label == "cornea_anterior") return m.cornea;
    if (label == "cornea_posterior") return m.aqueous;
    if (label == "iris_anterior") return m.iris;
    if (label == "iris_posterior") return m.aqueous;
    if (label == "lens_anterior") return m.lens;
    if (label == "lens_posterior") return m.vitreous;
  } else {
    if (label.empty()) return m.vitreous;
    if (label == "ilm") return m.retina;
    if (label == "rpe") return m.choroid;
  }
  throw std::invalid_argument(fmt::format("a {} eye has no surface '{}'", ToString(kind), label));
}

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// Points per column (axis-0 fastest over the volume's two lateral axes), NaN where absent.
using ColumnPoints = std::vector<Eigen::Vector3d>;

bool Finite(const Eigen::Vector3d& p) { return std::isfinite(p.x()); }

// Normal of the surface through the column points at column (a, b).
Eigen::Vector3d NormalAt(const ColumnPoints& pts, std::int64_t na, std::int64_t nb, std::int64_t a,
                         std::int64_t b, const Eigen::Vector3d& fallback_b) {
  const auto point = [&](std::int64_t i, std::int64_t j) -> const Eigen::Vector3d* {
    if (i < 0 || j < 0 || i >= na || j >= nb) return nullptr;
    const Eigen::Vector3d& p = pts[i + na * j];
    return Finite(p) ? &p : nullptr;
  };
  // Derivative of the point grid along (di, dj): the five-point stencil (error O(h⁴), which
  // matters on the steep corneal periphery), else central, else one-sided differences.
  const auto tangent = [&](std::int64_t di, std::int64_t dj) -> Eigen::Vector3d {
    const Eigen::Vector3d* plus2 = point(a + 2 * di, b + 2 * dj);
    const Eigen::Vector3d* minus2 = point(a - 2 * di, b - 2 * dj);
    const Eigen::Vector3d* plus = point(a + di, b + dj);
    const Eigen::Vector3d* minus = point(a - di, b - dj);
    const Eigen::Vector3d* centre = point(a, b);
    if (plus2 && plus && minus && minus2)
      return (8.0 * (*plus - *minus) - (*plus2 - *minus2)) / 6.0;
    if (plus && minus) return *plus - *minus;
    if (plus) return *plus - *centre;
    if (minus) return *centre - *minus;
    return Eigen::Vector3d::Zero();
  };
  Eigen::Vector3d ta = tangent(1, 0), tb = tangent(0, 1);
  if (tb.squaredNorm() == 0.0) tb = fallback_b;
  if (ta.squaredNorm() == 0.0) ta = fallback_b.cross(Eigen::Vector3d::UnitZ()).cross(tb);
  Eigen::Vector3d n = ta.cross(tb);
  if (n.squaredNorm() == 0.0) return Eigen::Vector3d::UnitZ();
  n.normalize();
  return n.z() < 0.0 ? Eigen::Vector3d(-n) : n;
}

// Resamples column points onto the grid: linear interpolation over the two triangles of each
// quad of neighbouring columns, in x–y.
std::vector<float> Rasterize(const ColumnPoints& pts, std::int64_t na, std::int64_t nb,
                             const LateralGrid& grid, const Eigen::Vector3d& step_a,
                             const Eigen::Vector3d& step_b) {
  std::vector<float> z(grid.size(), kNaN);
  // A refracted triangle that folded over or stretched beyond 4× its straight area is a
  // caustic, not a surface: its nodes stay NaN.
  const double straight_det = std::abs(step_a.x() * step_b.y() - step_a.y() * step_b.x());
  const double orientation = step_a.x() * step_b.y() - step_a.y() * step_b.x() >= 0.0 ? 1.0 : -1.0;
  const auto raster_triangle = [&](const Eigen::Vector3d& p0, const Eigen::Vector3d& p1,
                                   const Eigen::Vector3d& p2) {
    const double xmin = std::min({p0.x(), p1.x(), p2.x()}),
                 xmax = std::max({p0.x(), p1.x(), p2.x()});
    const double ymin = std::min({p0.y(), p1.y(), p2.y()}),
                 ymax = std::max({p0.y(), p1.y(), p2.y()});
    const double det =
        (p1.x() - p0.x()) * (p2.y() - p0.y()) - (p2.x() - p0.x()) * (p1.y() - p0.y());
    if (std::abs(det) < 1e-30 || std::abs(det) < 0.25 * straight_det ||
        std::abs(det) > 4.0 * straight_det || det * orientation < 0.0) {
      return;
    }
    const double tol = 1e-9;
    const std::int64_t i0 = std::max<std::int64_t>(
        0, static_cast<std::int64_t>(std::ceil((xmin - grid.x0) / grid.dx - tol)));
    const std::int64_t i1 = std::min<std::int64_t>(
        grid.nx - 1, static_cast<std::int64_t>(std::floor((xmax - grid.x0) / grid.dx + tol)));
    const std::int64_t j0 = std::max<std::int64_t>(
        0, static_cast<std::int64_t>(std::ceil((ymin - grid.y0) / grid.dy - tol)));
    const std::int64_t j1 = std::min<std::int64_t>(
        grid.ny - 1, static_cast<std::int64_t>(std::floor((ymax - grid.y0) / grid.dy + tol)));
    for (std::int64_t j = j0; j <= j1; ++j) {
      for (std::int64_t i = i0; i <= i1; ++i) {
        const double x = grid.X(i), y = grid.Y(j);
        const double l1 =
            ((x - p0.x()) * (p2.y() - p0.y()) - (p2.x() - p0.x()) * (y - p0.y())) / det;
        const double l2 =
            ((p1.x() - p0.x()) * (y - p0.y()) - (x - p0.x()) * (p1.y() - p0.y())) / det;
        const double l0 = 1.0 - l1 - l2;
        if (l0 < -tol || l1 < -tol || l2 < -tol) continue;
        float& cell = z[grid.Index(i, j)];
        if (std::isnan(cell)) cell = static_cast<float>(l0 * p0.z() + l1 * p1.z() + l2 * p2.z());
      }
    }
  };
  if (nb == 1 || na == 1) {
    // A single B-scan (or a single column per B-scan): linear along the line of columns.
    const std::int64_t n = std::max(na, nb);
    for (std::int64_t k = 0; k < n; ++k) {
      const Eigen::Vector3d& p = pts[k];
      if (!Finite(p)) continue;
      const std::int64_t i = std::llround((p.x() - grid.x0) / grid.dx);
      const std::int64_t j = std::llround((p.y() - grid.y0) / grid.dy);
      if (i >= 0 && j >= 0 && i < grid.nx && j < grid.ny)
        z[grid.Index(i, j)] = static_cast<float>(p.z());
    }
    return z;
  }
  for (std::int64_t b = 0; b + 1 < nb; ++b) {
    for (std::int64_t a = 0; a + 1 < na; ++a) {
      const Eigen::Vector3d& p00 = pts[a + na * b];
      const Eigen::Vector3d& p10 = pts[a + 1 + na * b];
      const Eigen::Vector3d& p01 = pts[a + na * (b + 1)];
      const Eigen::Vector3d& p11 = pts[a + 1 + na * (b + 1)];
      if (Finite(p00) && Finite(p10) && Finite(p11)) raster_triangle(p00, p10, p11);
      if (Finite(p00) && Finite(p11) && Finite(p01)) raster_triangle(p00, p11, p01);
      // Where one corner is missing, the other diagonal may still hold a triangle.
      if (!Finite(p11) && Finite(p00) && Finite(p10) && Finite(p01)) raster_triangle(p00, p10, p01);
      if (!Finite(p00) && Finite(p10) && Finite(p11) && Finite(p01)) raster_triangle(p10, p11, p01);
    }
  }
  return z;
}

}  // namespace

namespace {

// One straight piece of a column's ray: from image depth `s` (at point `p`, in A) on, along `d`,
// with path index `n` (geometric length = image length / n).
struct RayLeg {
  double s;
  Eigen::Vector3d p, d;
  double n;
};

GeometricScan Trace(const std::vector<LabelledSurface>& surfaces, const Volume& volume,
                    EyeKind kind, const EyeMediaDescription& media,
                    std::vector<std::vector<RayLeg>>* legs) {
  const int k_axis = volume.depth_axis();
  const std::array<int, 2> lat = volume.lateral_axes();
  const std::int64_t na = volume.size(lat[0]), nb = volume.size(lat[1]), nd = volume.size(k_axis);
  const Eigen::Vector3d D_a = volume.directions().col(lat[0]);
  const Eigen::Vector3d D_b = volume.directions().col(lat[1]);
  const Eigen::Vector3d D_k = volume.directions().col(k_axis);

  // Grid frame A.
  const Eigen::Vector3d z_A = D_k.normalized();
  Eigen::Vector3d x_A = D_a - D_a.dot(z_A) * z_A;
  if (x_A.squaredNorm() < 1e-30) x_A = z_A.unitOrthogonal();
  x_A.normalize();
  const Eigen::Vector3d y_A = z_A.cross(x_A);
  Eigen::Matrix3d R_MA;
  R_MA << x_A, y_A, z_A;
  GeometricScan scan;
  scan.X_MA = RigidTransform(R_MA, volume.origin());
  const Eigen::Matrix3d R_AM = R_MA.transpose();
  const Eigen::Vector3d step_a = R_AM * D_a, step_b = R_AM * D_b, step_k = R_AM * D_k;

  // The grid: the columns' footprint at their lateral sampling.
  {
    const double xs[4] = {0.0, step_a.x() * (na - 1), step_b.x() * (nb - 1),
                          step_a.x() * (na - 1) + step_b.x() * (nb - 1)};
    const double ys[4] = {0.0, step_a.y() * (na - 1), step_b.y() * (nb - 1),
                          step_a.y() * (na - 1) + step_b.y() * (nb - 1)};
    const double xmin = *std::min_element(xs, xs + 4), xmax = *std::max_element(xs, xs + 4);
    const double ymin = *std::min_element(ys, ys + 4), ymax = *std::max_element(ys, ys + 4);
    const double dx = std::max(std::abs(step_a.x()), std::abs(step_b.x()));
    const double dy = std::max(std::abs(step_a.y()), std::abs(step_b.y()));
    scan.grid.dx = dx > 0.0 ? dx : std::max(step_a.norm(), step_b.norm());
    scan.grid.dy = dy > 0.0 ? dy : scan.grid.dx;
    scan.grid.x0 = xmin;
    scan.grid.y0 = ymin;
    scan.grid.nx = std::max<std::int64_t>(1, std::llround((xmax - xmin) / scan.grid.dx) + 1);
    scan.grid.ny = std::max<std::int64_t>(1, std::llround((ymax - ymin) / scan.grid.dy) + 1);
  }

  // Check the surfaces: on the volume's lateral grid, labels of `kind` in depth order.
  const std::vector<std::string>& order = SurfaceLabels(kind);
  std::size_t next_rank = 0;
  for (const LabelledSurface& s : surfaces) {
    if (s.depth.sizes[0] != na || s.depth.sizes[1] != nb ||
        static_cast<std::int64_t>(s.depth.values.size()) != na * nb) {
      throw std::invalid_argument(
          fmt::format("surface '{}' is {}×{}, not on the volume's lateral grid ({}×{})", s.label,
                      s.depth.sizes[0], s.depth.sizes[1], na, nb));
    }
    const auto it =
        std::find(order.begin() + static_cast<std::ptrdiff_t>(next_rank), order.end(), s.label);
    if (it == order.end()) {
      throw std::invalid_argument(
          fmt::format("surface '{}' is not a surface of a {} eye, or comes out of depth order",
                      s.label, ToString(kind)));
    }
    next_rank = static_cast<std::size_t>(it - order.begin()) + 1;
  }

  const OcularMedia& g = media.group_index;
  const auto path_index = [&](double n) { return media.depth_is_optical_path ? n : 1.0; };
  const double depth_step = step_k.norm();

  // Ray state per column.
  const std::int64_t columns = na * nb;
  std::vector<Eigen::Vector3d> position(columns), direction(columns, Eigen::Vector3d::UnitZ());
  std::vector<double> image_depth(columns, 0.0), index(columns, GroupIndexBelow(kind, "", g));
  for (std::int64_t b = 0; b < nb; ++b) {
    for (std::int64_t a = 0; a < na; ++a) {
      position[a + na * b] = static_cast<double>(a) * step_a + static_cast<double>(b) * step_b;
    }
  }
  // The straight footprint: where the scan looks.
  {
    if (legs != nullptr) {
      legs->assign(columns, {});
      for (std::int64_t c = 0; c < columns; ++c) {
        (*legs)[c].push_back({0.0, position[c], direction[c], path_index(index[c])});
      }
    }
    const std::vector<float> top = Rasterize(position, na, nb, scan.grid, step_a, step_b);
    scan.in_view.resize(top.size());
    for (std::size_t k = 0; k < top.size(); ++k) scan.in_view[k] = std::isfinite(top[k]);
  }

  // A surface's depth is corrected only where the surface above it that sets its medium (and
  // the ray's direction) was seen in the same column; where that one is hidden the path
  // cannot be traced, and the deeper surface is left NaN (unknown), not guessed.
  const auto prerequisite = [&](const std::string& label) -> std::string {
    if (kind == EyeKind::kAnterior) {
      if (label == "cornea_posterior") return "cornea_anterior";
      if (label == "iris_anterior" || label == "lens_anterior") return "cornea_posterior";
      if (label == "iris_posterior") return "iris_anterior";
      if (label == "lens_posterior") return "lens_anterior";
    } else if (label == "rpe") {
      return "ilm";
    }
    return {};
  };
  const bool traced = media.depth_is_optical_path || media.corneal_refraction;
  std::vector<std::pair<std::string, std::vector<bool>>> seen;  // per label, per column
  ColumnPoints points(columns);
  const Eigen::Vector3d fallback_b =
      step_b.norm() > 0.0 ? Eigen::Vector3d(step_b.normalized()) : Eigen::Vector3d::UnitY();
  for (const LabelledSurface& s : surfaces) {
    const double below = GroupIndexBelow(kind, s.label, g);
    const bool refracting = media.corneal_refraction && kind == EyeKind::kAnterior &&
                            (s.label == "cornea_anterior" || s.label == "cornea_posterior");
    const std::vector<bool>* needed = nullptr;
    if (traced) {
      const std::string before = prerequisite(s.label);
      for (const auto& [label, mask] : seen) {
        if (label == before) needed = &mask;
      }
      if (!before.empty() && needed == nullptr) {
        throw std::invalid_argument(
            fmt::format("surface '{}' cannot be corrected for the media without '{}' above it",
                        s.label, before));
      }
    }
    std::vector<bool> seen_here(columns, false);
    for (std::int64_t c = 0; c < columns; ++c) {
      const float depth = s.depth.values[c];
      if (!std::isfinite(depth) || (needed != nullptr && !(*needed)[c])) {
        points[c] = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
        continue;
      }
      const double travelled = (static_cast<double>(depth) - image_depth[c]) / path_index(index[c]);
      points[c] = position[c] + std::max(0.0, travelled) * direction[c];
    }
    for (std::int64_t c = 0; c < columns; ++c) {
      if (!Finite(points[c])) continue;
      seen_here[c] = true;
      if (refracting) {
        const Eigen::Vector3d n = NormalAt(points, na, nb, c % na, c / na, fallback_b);
        direction[c] = Refract(direction[c], n, index[c], below);
      }
      position[c] = points[c];
      image_depth[c] = std::max(image_depth[c], static_cast<double>(s.depth.values[c]));
      index[c] = below;
      if (legs != nullptr) {
        (*legs)[c].push_back({image_depth[c], position[c], direction[c], path_index(index[c])});
      }
    }
    seen.emplace_back(s.label, std::move(seen_here));
    scan.surfaces.push_back({s.label, Rasterize(points, na, nb, scan.grid, step_a, step_b)});
  }
  // The deepest sample along each ray.
  const double last_depth = static_cast<double>(nd - 1) * depth_step;
  for (std::int64_t c = 0; c < columns; ++c) {
    points[c] = position[c] +
                std::max(0.0, (last_depth - image_depth[c]) / path_index(index[c])) * direction[c];
  }
  scan.bottom = Rasterize(points, na, nb, scan.grid, step_a, step_b);
  return scan;
}

}  // namespace

GeometricScan CorrectOptics(const std::vector<LabelledSurface>& surfaces, const Volume& volume,
                            EyeKind kind, const EyeMediaDescription& media) {
  return Trace(surfaces, volume, kind, media, nullptr);
}

struct ImageToGeometry::Rays {
  std::vector<std::vector<RayLeg>> legs;  // per column (first lateral axis fastest)
};

ImageToGeometry::ImageToGeometry(const std::vector<LabelledSurface>& surfaces, const Volume& volume,
                                 EyeKind kind, const EyeMediaDescription& media)
    : origin_M_(volume.origin()),
      index_from_M_(volume.directions().inverse()),
      sizes_(volume.sizes()),
      depth_axis_(volume.depth_axis()),
      lateral_axes_(volume.lateral_axes()),
      depth_step_(volume.spacing(volume.depth_axis())) {
  auto rays = std::make_shared<Rays>();
  X_MA_ = Trace(surfaces, volume, kind, media, &rays->legs).X_MA;
  rays_ = std::move(rays);
}

Eigen::Vector3d ImageToGeometry::operator()(const Eigen::Vector3d& p_M_image) const {
  const std::array<int, 2>& lat = lateral_axes_;
  const Eigen::Vector3d index = index_from_M_ * (p_M_image - origin_M_);
  const std::int64_t na = sizes_[lat[0]], nb = sizes_[lat[1]];
  const double a = std::clamp(index[lat[0]], 0.0, static_cast<double>(na - 1));
  const double b = std::clamp(index[lat[1]], 0.0, static_cast<double>(nb - 1));
  const double s = index[depth_axis_] * depth_step_;  // image depth below sample 0
  const std::int64_t a0 =
      std::min<std::int64_t>(static_cast<std::int64_t>(a), std::max<std::int64_t>(na - 2, 0));
  const std::int64_t b0 =
      std::min<std::int64_t>(static_cast<std::int64_t>(b), std::max<std::int64_t>(nb - 2, 0));
  const double fa = na > 1 ? a - static_cast<double>(a0) : 0.0;
  const double fb = nb > 1 ? b - static_cast<double>(b0) : 0.0;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double weight = 0.0;
  for (int db = 0; db <= 1; ++db) {
    for (int da = 0; da <= 1; ++da) {
      const std::int64_t ia = std::min(a0 + da, na - 1), ib = std::min(b0 + db, nb - 1);
      const double w = (da ? fa : 1.0 - fa) * (db ? fb : 1.0 - fb);
      if (w <= 0.0) continue;
      const std::vector<RayLeg>& legs = rays_->legs[ia + na * ib];
      const RayLeg* leg = &legs.front();
      for (const RayLeg& l : legs) {
        if (l.s <= s) leg = &l;
      }
      // The column's point at image depth s, shifted by the lateral offset within the column
      // neighbourhood (the straight footprint's part of p is the same for all four).
      sum += w * (leg->p + ((s - leg->s) / leg->n) * leg->d);
      weight += w;
    }
  }
  const Eigen::Vector3d p_A = sum / weight;
  return X_MA_ * p_A;
}

void CorrectToolPose(const ImageToGeometry& map, Eigen::Vector3d* p_M_tip,
                     Eigen::Vector3d* z_M_tool) {
  const Eigen::Vector3d back = map(*p_M_tip - 1e-3 * *z_M_tool);
  *p_M_tip = map(*p_M_tip);
  *z_M_tool = (*p_M_tip - back).normalized();
}

std::int64_t BridgeGaps(GeometricScan* scan, const std::string& label, double max_gap,
                        std::vector<bool>* bridged) {
  GeometricSurface* s = nullptr;
  for (GeometricSurface& candidate : scan->surfaces) {
    if (candidate.label == label) s = &candidate;
  }
  if (s == nullptr) return 0;
  const LateralGrid& g = scan->grid;
  std::int64_t filled = 0;
  const auto pass = [&](std::int64_t lines, std::int64_t length, double spacing, auto&& node) {
    const auto longest = static_cast<std::int64_t>(std::floor(max_gap / spacing));
    for (std::int64_t l = 0; l < lines; ++l) {
      std::int64_t last = -1;  // the last present node along the line
      for (std::int64_t k = 0; k < length; ++k) {
        const std::int64_t n = node(l, k);
        if (!scan->in_view[n]) {
          last = -1;
          continue;
        }
        if (!std::isfinite(s->z[n])) continue;
        if (last >= 0 && k - last > 1 && k - last - 1 <= longest) {
          const float a = s->z[node(l, last)], b = s->z[n];
          for (std::int64_t m = last + 1; m < k; ++m) {
            const float f = static_cast<float>(m - last) / static_cast<float>(k - last);
            s->z[node(l, m)] = a + f * (b - a);
            if (bridged != nullptr) (*bridged)[static_cast<std::size_t>(node(l, m))] = true;
            ++filled;
          }
        }
        last = k;
      }
    }
  };
  pass(g.ny, g.nx, g.dx, [&](std::int64_t j, std::int64_t i) { return g.Index(i, j); });
  pass(g.nx, g.ny, g.dy, [&](std::int64_t i, std::int64_t j) { return g.Index(i, j); });
  return filled;
}

}  // namespace sclera
