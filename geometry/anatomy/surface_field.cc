#include "geometry/anatomy/surface_field.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <utility>

namespace sclera {

LateralField::LateralField(LateralGrid grid, std::vector<float> values)
    : grid_(grid), values_(std::move(values)) {
  if (grid_.nx < 1 || grid_.ny < 1 || !(grid_.dx > 0.0) || !(grid_.dy > 0.0)) {
    throw std::invalid_argument("LateralField: empty grid or non-positive spacing");
  }
  if (static_cast<std::int64_t>(values_.size()) != grid_.size()) {
    throw std::invalid_argument("LateralField: value count does not match the grid");
  }
}

double LateralField::Sample(double x, double y, Eigen::Vector2d* gradient) const {
  const double u = (x - grid_.x0) / grid_.dx;
  const double v = (y - grid_.y0) / grid_.dy;
  const double umax = static_cast<double>(grid_.nx - 1);
  const double vmax = static_cast<double>(grid_.ny - 1);
  const bool u_in = u > 0.0 && u < umax;
  const bool v_in = v > 0.0 && v < vmax;
  const double uc = std::clamp(u, 0.0, umax);
  const double vc = std::clamp(v, 0.0, vmax);
  const std::int64_t i = std::min<std::int64_t>(static_cast<std::int64_t>(uc),
                                                std::max<std::int64_t>(grid_.nx - 2, 0));
  const std::int64_t j = std::min<std::int64_t>(static_cast<std::int64_t>(vc),
                                                std::max<std::int64_t>(grid_.ny - 2, 0));
  const std::int64_t i1 = std::min(i + 1, grid_.nx - 1);
  const std::int64_t j1 = std::min(j + 1, grid_.ny - 1);
  const double fu = uc - static_cast<double>(i);
  const double fv = vc - static_cast<double>(j);
  const double f00 = at(i, j), f10 = at(i1, j), f01 = at(i, j1), f11 = at(i1, j1);
  const double f0 = f00 + fu * (f10 - f00);
  const double f1 = f01 + fu * (f11 - f01);
  if (gradient != nullptr) {
    const double du = (f10 - f00) + fv * ((f11 - f01) - (f10 - f00));
    const double dv = f1 - f0;
    *gradient = Eigen::Vector2d(u_in ? du / grid_.dx : 0.0, v_in ? dv / grid_.dy : 0.0);
  }
  return f0 + fv * (f1 - f0);
}

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// One 1-D pass of the lower envelope of parabolas: d(p) = min_q (s²(p − q)² + f(q)).
// `arg` receives the minimizing q (−1 where f is +∞ everywhere).
void Envelope1D(const double* f, std::int64_t n, double s2, double* d, std::int64_t* arg,
                std::vector<std::int64_t>& v, std::vector<double>& z) {
  v.resize(n);
  z.resize(n + 1);
  std::int64_t k = -1;
  for (std::int64_t q = 0; q < n; ++q) {
    if (!std::isfinite(f[q])) continue;
    const double fq = f[q] + s2 * static_cast<double>(q * q);
    while (k >= 0) {
      const std::int64_t r = v[k];
      const double fr = f[r] + s2 * static_cast<double>(r * r);
      const double sx = (fq - fr) / (2.0 * s2 * static_cast<double>(q - r));
      if (sx <= z[k]) {
        --k;
      } else {
        ++k;
        v[k] = q;
        z[k] = sx;
        z[k + 1] = std::numeric_limits<double>::infinity();
        break;
      }
    }
    if (k < 0) {
      k = 0;
      v[0] = q;
      z[0] = -std::numeric_limits<double>::infinity();
      z[1] = std::numeric_limits<double>::infinity();
    }
  }
  if (k < 0) {
    for (std::int64_t p = 0; p < n; ++p) {
      d[p] = std::numeric_limits<double>::infinity();
      arg[p] = -1;
    }
    return;
  }
  std::int64_t j = 0;
  for (std::int64_t p = 0; p < n; ++p) {
    while (z[j + 1] < static_cast<double>(p)) ++j;
    const double dp = static_cast<double>(p - v[j]);
    d[p] = s2 * dp * dp + f[v[j]];
    arg[p] = v[j];
  }
}

}  // namespace

void DistanceTransform(const LateralGrid& grid, const std::vector<bool>& site,
                       std::vector<float>* distance, std::vector<std::int64_t>* nearest) {
  const std::int64_t nx = grid.nx, ny = grid.ny;
  if (static_cast<std::int64_t>(site.size()) != grid.size()) {
    throw std::invalid_argument("DistanceTransform: site count does not match the grid");
  }
  std::vector<double> row_d(nx * ny);
  std::vector<std::int64_t> row_arg(nx * ny);
  std::vector<std::int64_t> v;
  std::vector<double> z, f(std::max(nx, ny)), d(std::max(nx, ny));
  std::vector<std::int64_t> arg(std::max(nx, ny));
  const double inf = std::numeric_limits<double>::infinity();
  for (std::int64_t j = 0; j < ny; ++j) {
    for (std::int64_t i = 0; i < nx; ++i) f[i] = site[grid.Index(i, j)] ? 0.0 : inf;
    Envelope1D(f.data(), nx, grid.dx * grid.dx, &row_d[nx * j], &row_arg[nx * j], v, z);
  }
  distance->assign(nx * ny, kInf);
  if (nearest != nullptr) nearest->assign(nx * ny, -1);
  for (std::int64_t i = 0; i < nx; ++i) {
    for (std::int64_t j = 0; j < ny; ++j) f[j] = row_d[i + nx * j];
    Envelope1D(f.data(), ny, grid.dy * grid.dy, d.data(), arg.data(), v, z);
    for (std::int64_t j = 0; j < ny; ++j) {
      (*distance)[i + nx * j] = static_cast<float>(std::sqrt(d[j]));
      if (nearest != nullptr && arg[j] >= 0) {
        const std::int64_t jj = arg[j];
        (*nearest)[i + nx * j] = row_arg[i + nx * jj] + nx * jj;
      }
    }
  }
}

std::vector<float> FillAbsent(const LateralGrid& grid, std::vector<float> values) {
  std::vector<bool> site(values.size());
  bool any = false, all = true;
  for (std::size_t k = 0; k < values.size(); ++k) {
    site[k] = std::isfinite(values[k]);
    any = any || site[k];
    all = all && site[k];
  }
  if (all) return values;
  if (!any) return std::vector<float>(values.size(), 0.0f);
  std::vector<float> distance;
  std::vector<std::int64_t> nearest;
  DistanceTransform(grid, site, &distance, &nearest);
  for (std::size_t k = 0; k < values.size(); ++k) {
    if (!site[k]) values[k] = values[nearest[k]];
  }
  return values;
}

}  // namespace sclera
