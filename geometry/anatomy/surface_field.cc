#include "geometry/anatomy/surface_field.h"

#include <algorithm>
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

std::vector<float> SignedRegionDistance(const LateralGrid& grid, const std::vector<bool>& inside) {
  // Pad by one node of "outside" so that the grid's edge bounds every region.
  LateralGrid padded{grid.nx + 2,       grid.ny + 2, grid.x0 - grid.dx,
                     grid.y0 - grid.dy, grid.dx,     grid.dy};
  std::vector<bool> in_p(padded.size(), false), out_p(padded.size(), true);
  bool any_in = false, any_out = false;
  for (std::int64_t j = 0; j < grid.ny; ++j) {
    for (std::int64_t i = 0; i < grid.nx; ++i) {
      const bool in = inside[grid.Index(i, j)];
      in_p[padded.Index(i + 1, j + 1)] = in;
      out_p[padded.Index(i + 1, j + 1)] = !in;
      any_in = any_in || in;
      any_out = any_out || !in;
    }
  }
  if (!any_in) return std::vector<float>(grid.size(), kInf);
  std::vector<float> to_in, to_out;
  DistanceTransform(padded, in_p, &to_in);
  DistanceTransform(padded, out_p, &to_out);
  const float half = static_cast<float>(0.5 * std::min(grid.dx, grid.dy));
  std::vector<float> result(grid.size());
  for (std::int64_t j = 0; j < grid.ny; ++j) {
    for (std::int64_t i = 0; i < grid.nx; ++i) {
      const std::int64_t k = padded.Index(i + 1, j + 1);
      result[grid.Index(i, j)] = inside[grid.Index(i, j)] ? -(to_out[k] - half) : to_in[k] - half;
    }
  }
  (void)any_out;
  return result;
}

namespace {

// The damped descent SignedDistanceToSurface falls back on: Gauss–Newton on the residual
// (q − p_xy, h(q) − p_z) of f(q) = |q − p_xy|² + (h(q) − p_z)², each step halved until f
// decreases. Returns f at the foot q it reaches (with h and its gradient there).
double DescendToFoot(const LateralField& h, const Eigen::Vector3d& p_A, Eigen::Vector2d* q,
                     double* hq, Eigen::Vector2d* g) {
  constexpr int kMaxIterations = 4, kMaxHalvings = 12;
  const Eigen::Vector2d p_xy = p_A.head<2>();
  double f = (*q - p_xy).squaredNorm() + (*hq - p_A.z()) * (*hq - p_A.z());
  for (int iteration = 0; iteration < kMaxIterations && f > 0.0; ++iteration) {
    const Eigen::Vector2d grad = (*q - p_xy) + *g * (*hq - p_A.z());
    // (I + g gᵀ)⁻¹ = I − g gᵀ / (1 + |g|²).
    Eigen::Vector2d step = -(grad - *g * (g->dot(grad) / (1.0 + g->squaredNorm())));
    // Settled: the step is below 1 nm or 10⁻³ of the distance (the distance's error is second
    // order in the foot's).
    const double settle = std::max(1e-9, 1e-3 * std::sqrt(f));
    if (step.squaredNorm() < settle * settle) break;
    bool accepted = false;
    for (int halving = 0; halving < kMaxHalvings && !accepted; ++halving) {
      const Eigen::Vector2d trial = *q + step;
      Eigen::Vector2d g_trial;
      const double h_trial = h.Sample(trial.x(), trial.y(), &g_trial);
      const double f_trial =
          (trial - p_xy).squaredNorm() + (h_trial - p_A.z()) * (h_trial - p_A.z());
      if (f_trial < f) {
        *q = trial;
        *hq = h_trial;
        *g = g_trial;
        f = f_trial;
        accepted = true;
      } else {
        step *= 0.5;
      }
    }
    if (!accepted) break;
  }
  return f;
}

}  // namespace

double SignedDistanceToSurface(const LateralField& h, const Eigen::Vector3d& p_A,
                               Eigen::Vector3d* gradient) {
  Eigen::Vector2d q = p_A.head<2>();
  Eigen::Vector2d g;
  double hq = h.Sample(q.x(), q.y(), &g);
  // The sign comes from the vertical offset at p (which never lies).
  const double vertical = p_A.z() - hq;
  const double sign = vertical > 0.0 ? -1.0 : 1.0;  // below → negative
  // From the vertical foot, the damped descent (its first step is the projection along the
  // normal; undamped, that projection overshoots from foot to foot far from a curved surface,
  // such as the eye's bowl seen from the vitreous).
  const double distance = vertical == 0.0 ? 0.0 : std::sqrt(DescendToFoot(h, p_A, &q, &hq, &g));
  if (gradient != nullptr) {
    const Eigen::Vector3d offset = p_A - Eigen::Vector3d(q.x(), q.y(), hq);
    const double length = offset.norm();
    const Eigen::Vector3d n = Eigen::Vector3d(-g.x(), -g.y(), 1.0).normalized();
    *gradient = length > 1e-12 ? Eigen::Vector3d(sign * offset / length) : Eigen::Vector3d(-n);
  }
  return sign * distance;
}

}  // namespace sclera
