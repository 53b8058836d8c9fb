#include "geometry/oct/tool_localization.h"

#include "geometry/oct/specular_surface.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>
#include <type_traits>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

namespace sclera {
namespace {

using internal::SpecularLevels;
using internal::SurfaceSample;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// Least angle below horizontal at which a shaft is taken to descend toward its tip [rad].
constexpr double kDescendingAngle = 5.0 * std::numbers::pi / 180.0;
// How far above the median of a matched filter's search, in robust deviations, the shaft's
// return summed along the cylinder must stand.
constexpr double kShadowSignificance = 8.0;

// The volume's axes as the localizer walks them: A-scans along `depth` (toward +z_M, deeper),
// over the lateral grid (a, b).
struct Grid {
  int depth = 0;
  std::array<int, 2> lateral = {1, 2};
  std::int64_t nd = 0, na = 0, nb = 0;
  std::ptrdiff_t sd = 0, sa = 0, sb = 0;  // strides in voxels
  double dd = 0.0;                        // depth spacing [m]
};

Grid MakeGrid(const Volume& volume) {
  Grid g;
  g.depth = volume.depth_axis();
  g.lateral = volume.lateral_axes();
  const std::array<std::ptrdiff_t, 3> stride = {
      1, static_cast<std::ptrdiff_t>(volume.size(0)),
      static_cast<std::ptrdiff_t>(volume.size(0) * volume.size(1))};
  g.nd = volume.size(g.depth);
  g.na = volume.size(g.lateral[0]);
  g.nb = volume.size(g.lateral[1]);
  g.sd = stride[g.depth];
  g.sa = stride[g.lateral[0]];
  g.sb = stride[g.lateral[1]];
  g.dd = volume.spacing(g.depth);
  return g;
}

// Index of sample k of A-scan (ia, ib) as a volume index.
Eigen::Vector3d VolumeIndex(const Grid& g, double ia, double ib, double k) {
  Eigen::Vector3d index;
  index[g.depth] = k;
  index[g.lateral[0]] = ia;
  index[g.lateral[1]] = ib;
  return index;
}

// Hands every `row_step`-th lateral row ib of A-scans to `body(ib, base, column_stride)`:
// A-scan ia of the row is base[ia * column_stride + k], k = 0 … nd − 1. A-scans stored with
// depth fastest are read in place; other layouts are gathered row by row, in memory order.
template <typename T, typename Body>
void ForEachRow(const Volume& volume, const Grid& g, const Body& body, std::int64_t row_step = 1) {
  const T* data = volume.voxels<T>().data();
  if (g.sd == 1) {
    for (std::int64_t ib = 0; ib < g.nb; ib += row_step) body(ib, data + ib * g.sb, g.sa);
    return;
  }
  std::vector<T> row(static_cast<std::size_t>(g.na * g.nd));
  for (std::int64_t ib = 0; ib < g.nb; ib += row_step) {
    const T* base = data + ib * g.sb;
    const auto put = [&](std::int64_t ia, std::int64_t k) {
      row[static_cast<std::size_t>(ia * g.nd + k)] = base[ia * g.sa + k * g.sd];
    };
    if (std::abs(g.sa) < std::abs(g.sd)) {
      for (std::int64_t k = 0; k < g.nd; ++k) {
        for (std::int64_t ia = 0; ia < g.na; ++ia) put(ia, k);
      }
    } else {
      for (std::int64_t ia = 0; ia < g.na; ++ia) {
        for (std::int64_t k = 0; k < g.nd; ++k) put(ia, k);
      }
    }
    body(ib, row.data(), static_cast<std::ptrdiff_t>(g.nd));
  }
}

double Quantile(std::vector<double>* values, double q) {
  if (values->empty()) return kNaN;
  const auto n = static_cast<std::ptrdiff_t>(values->size());
  const auto k = std::clamp<std::ptrdiff_t>(static_cast<std::ptrdiff_t>(q * (n - 1)), 0, n - 1);
  std::nth_element(values->begin(), values->begin() + k, values->end());
  return (*values)[static_cast<std::size_t>(k)];
}

// The `qs` percentiles of the noise among `samples`, whole A-scans of g.nd samples each: the
// samples of the blocks of 40 µm (at least 8 samples) whose medians are in the lowest fifth.
std::vector<double> NoiseQuantiles(const std::vector<double>& samples, const Grid& g,
                                   const std::vector<double>& qs) {
  const auto block =
      static_cast<std::size_t>(std::max<std::int64_t>(8, std::llround(40e-6 / g.dd)));
  const auto nd = static_cast<std::size_t>(g.nd);
  std::vector<std::size_t> begins;
  std::vector<double> medians, scratch;
  for (std::size_t scan = 0; scan + nd <= samples.size(); scan += nd) {
    for (std::size_t begin = scan; begin + block <= scan + nd; begin += block) {
      scratch.assign(samples.begin() + static_cast<std::ptrdiff_t>(begin),
                     samples.begin() + static_cast<std::ptrdiff_t>(begin + block));
      begins.push_back(begin);
      medians.push_back(Quantile(&scratch, 0.5));
    }
  }
  if (medians.empty()) return std::vector<double>(qs.size(), kNaN);
  scratch = medians;
  const double darkest = Quantile(&scratch, 0.2);
  std::vector<double> noise;
  for (std::size_t i = 0; i < begins.size(); ++i) {
    if (medians[i] > darkest) continue;
    noise.insert(noise.end(), samples.begin() + static_cast<std::ptrdiff_t>(begins[i]),
                 samples.begin() + static_cast<std::ptrdiff_t>(begins[i] + block));
  }
  std::vector<double> out;
  for (const double q : qs) out.push_back(Quantile(&noise, q));
  return out;
}

// The noise's median and the spread from it to its 84th percentile (one standard deviation of
// a Gaussian), in voxel units.
struct NoiseLevels {
  double median = kNaN, spread = kNaN;
};

// What a scan's levels are made of, measured once per volume: the background (the samples'
// 25th percentile), the bright level (the 99th percentile of the A-scans' maxima) and the
// noise's own quantiles.
struct ScanStatistics {
  double background = kNaN, bright = kNaN;
  NoiseLevels noise;
  double noise_high = kNaN;  // the noise's 97th percentile
};

template <typename T>
ScanStatistics MeasureScan(const Volume& volume) {
  const Grid g = MakeGrid(volume);
  // The statistics of 32 rows or more, spread over the grid: about a million voxels for the
  // background (whole A-scans), all their A-scans' maxima for the bright level.
  const std::int64_t row_step = std::max<std::int64_t>(1, g.nb / 32);
  const std::int64_t rows = (g.nb + row_step - 1) / row_step;
  std::vector<double> maxima;
  maxima.reserve(static_cast<std::size_t>(g.na * rows));
  std::vector<double> sample;
  const std::int64_t every = std::max<std::int64_t>(1, g.na * rows * g.nd / 1'000'000);
  std::int64_t column = 0;
  ForEachRow<T>(
      volume, g,
      [&](std::int64_t, const T* base, std::ptrdiff_t column_stride) {
        for (std::int64_t ia = 0; ia < g.na; ++ia, ++column) {
          const T* a = base + ia * column_stride;
          T m = a[0];
          for (std::int64_t k = 1; k < g.nd; ++k) m = std::max(m, a[k]);
          maxima.push_back(static_cast<double>(m));
          if (column % every == 0) {
            for (std::int64_t k = 0; k < g.nd; ++k) sample.push_back(static_cast<double>(a[k]));
          }
        }
      },
      row_step);
  ScanStatistics stats;
  // Before Quantile reorders the sample.
  const std::vector<double> noise_q = NoiseQuantiles(sample, g, {0.5, 0.84, 0.97});
  stats.noise = {noise_q[0], noise_q[1] - noise_q[0]};
  stats.noise_high = noise_q[2];
  stats.background = Quantile(&sample, 0.25);
  stats.bright = Quantile(&maxima, 0.99);
  return stats;
}

template <typename T>
SpecularLevels LevelsFor(const ScanStatistics& stats, const ToolLocalizationOptions& options) {
  SpecularLevels levels = internal::MakeSpecularLevels<T>(
      stats.background, stats.bright, options.threshold_fraction, options.low_threshold_fraction);
  // A sample beneath a surface is lit only where the noise seldom reaches: at least the 97th
  // percentile of the noise itself, whatever the display does to it (its range, gamma, offset
  // and black level). The noise is what the darkest fifth of the sampled A-scans' 40 µm blocks
  // hold (fluid, shadows, beyond the tissue); a fifth of the way from the background to the
  // threshold lies within the noise's own spread on a display that does not clip it at black.
  levels.lit = std::max(levels.lit, std::min(stats.noise_high, levels.threshold));
  return levels;
}

// The lateral grid's surface samples and their connected components.
struct SurfaceMap {
  std::int64_t na = 0, nb = 0;
  std::vector<SurfaceSample> samples;  // ia fastest; k NaN where none
  [[nodiscard]] const SurfaceSample& at(std::int64_t ia, std::int64_t ib) const {
    return samples[static_cast<std::size_t>(ia + na * ib)];
  }
};

template <typename T>
SurfaceMap MapSurfaces(const Volume& volume, const Grid& g, const SpecularLevels& levels,
                       const ToolLocalizationOptions& options) {
  SurfaceMap map;
  map.na = g.na;
  map.nb = g.nb;
  map.samples.resize(static_cast<std::size_t>(g.na * g.nb));
  const auto samples_of = [&](double length) {
    return std::max<std::int64_t>(1, std::llround(length / g.dd));
  };
  const std::int64_t gap = samples_of(options.shadow_gap);
  const std::int64_t length = samples_of(options.shadow_length);
  const std::int64_t half_window = std::max<std::int64_t>(2, samples_of(20e-6));
  const std::int64_t max_extent = samples_of(options.max_surface_extent);
  ForEachRow<T>(volume, g, [&](std::int64_t ib, const T* base, std::ptrdiff_t column_stride) {
    for (std::int64_t ia = 0; ia < g.na; ++ia) {
      map.samples[static_cast<std::size_t>(ia + g.na * ib)] =
          internal::FindSurface(base + ia * column_stride, g.nd, levels, gap, length, max_extent,
                                options.max_lit_fraction, half_window);
    }
  });
  return map;
}

// Grows the 8-connected set of lateral grid indices from (ia, ib) over the neighbours within the
// na × nb grid, not yet labelled, that `joins(from_a, from_b, a, b)` admits, labelling them `id`
// (label is na × nb, a fastest; −1 unlabelled); the set into *members (cleared first).
template <typename Joins>
void Grow8(std::int64_t na, std::int64_t nb, std::int64_t ia, std::int64_t ib, int id,
           std::vector<int>* label, const Joins& joins,
           std::vector<std::array<std::int64_t, 2>>* members,
           std::vector<std::array<std::int64_t, 2>>* stack) {
  const auto index = [&](std::int64_t a, std::int64_t b) {
    return static_cast<std::size_t>(a + na * b);
  };
  members->clear();
  stack->assign(1, {ia, ib});
  (*label)[index(ia, ib)] = id;
  while (!stack->empty()) {
    const auto [ca, cb] = stack->back();
    stack->pop_back();
    members->push_back({ca, cb});
    for (std::int64_t db = -1; db <= 1; ++db) {
      for (std::int64_t da = -1; da <= 1; ++da) {
        const std::int64_t a = ca + da, b = cb + db;
        if (a < 0 || b < 0 || a >= na || b >= nb || (*label)[index(a, b)] >= 0) continue;
        if (!joins(ca, cb, a, b)) continue;
        (*label)[index(a, b)] = id;
        stack->push_back({a, b});
      }
    }
  }
}

// The tool's A-scans: the largest 8-connected set of A-scans whose surface is in total shadow
// (neighbours differing in depth by at most `max_step` samples), grown from a seed at least
// `seed_level` bright (hysteresis: the grazing sides of the shaft and peaks that fall between
// two depth samples are fainter than its top), and that is `narrow` (no wider
// than the tool: a tissue layer over fluid is in total shadow where nothing lies beneath it in
// range, over a wide area), grown by `rim` rings of neighbouring A-scans with any surface (the
// edges, where the point-spread function brings in the tissue beside the shadow). Returns the
// lateral indices (ia, ib).
template <typename Narrow>
std::vector<std::array<std::int64_t, 2>> ToolComponent(const SurfaceMap& map, double max_step,
                                                       int rim, double seed_level,
                                                       const Narrow& narrow) {
  std::vector<int> label(map.samples.size(), -1);
  std::vector<std::array<std::int64_t, 2>> best, current, stack;
  const auto has = [&](std::int64_t a, std::int64_t b) {
    return a >= 0 && b >= 0 && a < map.na && b < map.nb && !std::isnan(map.at(a, b).k);
  };
  const auto index = [&](std::int64_t a, std::int64_t b) {
    return static_cast<std::size_t>(a + map.na * b);
  };
  const auto core = [&](std::int64_t a, std::int64_t b) {
    return has(a, b) && map.at(a, b).total_shadow;
  };
  int next = 0;
  for (std::int64_t ib = 0; ib < map.nb; ++ib) {
    for (std::int64_t ia = 0; ia < map.na; ++ia) {
      if (label[index(ia, ib)] >= 0 || !core(ia, ib) || map.at(ia, ib).amplitude < seed_level) {
        continue;
      }
      Grow8(
          map.na, map.nb, ia, ib, next++, &label,
          [&](std::int64_t ca, std::int64_t cb, std::int64_t a, std::int64_t b) {
            return core(a, b) && std::abs(map.at(a, b).k - map.at(ca, cb).k) <= max_step;
          },
          &current, &stack);
      if (current.size() > best.size() && narrow(current)) best.swap(current);
    }
  }
  // Grow the rim; `label` −2 marks members.
  for (const auto& [a, b] : best) label[index(a, b)] = -2;
  std::vector<std::array<std::int64_t, 2>> ring = best, grown;
  for (int step = 0; step < rim; ++step) {
    grown.clear();
    for (const auto& [ca, cb] : ring) {
      for (std::int64_t db = -1; db <= 1; ++db) {
        for (std::int64_t da = -1; da <= 1; ++da) {
          const std::int64_t na = ca + da, nb = cb + db;
          if (!has(na, nb) || label[index(na, nb)] == -2) continue;
          if (std::abs(map.at(na, nb).k - map.at(ca, cb).k) > max_step) continue;
          label[index(na, nb)] = -2;
          grown.push_back({na, nb});
        }
      }
    }
    best.insert(best.end(), grown.begin(), grown.end());
    ring.swap(grown);
  }
  return best;
}

// Unit vectors e1, e2 completing z to a right-handed orthonormal basis.
void Complete(const Eigen::Vector3d& z, Eigen::Vector3d* e1, Eigen::Vector3d* e2) {
  const Eigen::Vector3d helper =
      std::abs(z.x()) < 0.6 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  *e1 = (helper - helper.dot(z) * z).normalized();
  *e2 = z.cross(*e1);
}

double CylinderCost(const std::vector<Eigen::Vector3d>& p, const Eigen::Vector3d& c,
                    const Eigen::Vector3d& a, double radius) {
  double cost = 0.0;
  for (const Eigen::Vector3d& q : p) {
    const Eigen::Vector3d w = q - c;
    const double r = (w - w.dot(a) * a).norm() - radius;
    cost += r * r;
  }
  return cost;
}

struct Cylinder {
  Eigen::Vector3d c, a;
};

// Distance of p from the cylinder's surface (signed: outside positive) [m].
double Residual(const Cylinder& cyl, const Eigen::Vector3d& p, double radius) {
  const Eigen::Vector3d w = p - cyl.c;
  return (w - w.dot(cyl.a) * cyl.a).norm() - radius;
}

// Where the line p + t·dir (the A-scan through p) first meets the cylinder coming from −dir.
bool IntersectCylinder(const Cylinder& cyl, double radius, const Eigen::Vector3d& p,
                       const Eigen::Vector3d& dir, Eigen::Vector3d* q) {
  const Eigen::Vector3d w = p - cyl.c;
  const Eigen::Vector3d d_perp = dir - dir.dot(cyl.a) * cyl.a;
  const Eigen::Vector3d w_perp = w - w.dot(cyl.a) * cyl.a;
  const double A = d_perp.squaredNorm(), B = 2.0 * d_perp.dot(w_perp),
               C = w_perp.squaredNorm() - radius * radius;
  const double disc = B * B - 4.0 * A * C;
  if (!(A > 0.0) || disc < 0.0) return false;
  *q = p + (-B - std::sqrt(disc)) / (2.0 * A) * dir;
  return true;
}

// Angle of p about the axis from the beam-facing generator (the one toward −z_M), signed by
// the side [rad].
double SignedArcAngle(const Cylinder& cyl, const Eigen::Vector3d& p) {
  Eigen::Vector3d up = -Eigen::Vector3d::UnitZ();
  up -= up.dot(cyl.a) * cyl.a;
  const Eigen::Vector3d w = p - cyl.c;
  const Eigen::Vector3d radial = w - w.dot(cyl.a) * cyl.a;
  if (up.norm() < 1e-9 || radial.norm() == 0.0) return 0.0;
  up.normalize();
  return std::atan2(up.cross(radial).dot(cyl.a), up.dot(radial));
}

// Weights of the points near the end: 1 where the specular amplitude is at least half of the
// shaft's at the same angle about the axis and axial position (a model quadratic in the angle —
// the facing — and linear along the axis — the roll-off — fitted on the points behind the rim's
// blur), 0 elsewhere. The lateral point-spread function spreads the rim's return over A-scans
// beyond the tip; the half-amplitude contour of a blurred edge is the edge, whether the
// neighbouring A-scans' returns merge (shallow shaft) or stay apart in depth (steep shaft).
// False when too few points support the model.
bool AmplitudeWeights(const std::vector<double>& s, const std::vector<double>& arc,
                      const std::vector<double>& amplitude, double end, double window,
                      double db_per_unit, std::vector<double>* weights) {
  constexpr double kRimBlur = 40e-6;  // a few lateral point-spread widths [m]
  constexpr double kHalfAmplitudeDb = -6.02;
  Eigen::Matrix4d ata = Eigen::Matrix4d::Zero();
  Eigen::Vector4d atb = Eigen::Vector4d::Zero();
  int used = 0;
  const auto row = [&](std::size_t i) {
    return Eigen::Vector4d(1.0, arc[i], arc[i] * arc[i], (s[i] - end) / window);
  };
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] < end - 2.0 * window || s[i] > end - kRimBlur || !std::isfinite(amplitude[i])) {
      continue;
    }
    const Eigen::Vector4d x = row(i);
    ata += x * x.transpose();
    atb += x * amplitude[i];
    ++used;
  }
  if (used < 20) return false;
  const Eigen::Vector4d c = ata.ldlt().solve(atb);
  if (!c.allFinite()) return false;
  weights->resize(s.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    const double excess_db = (amplitude[i] - row(i).dot(c)) * db_per_unit;
    (*weights)[i] = excess_db >= kHalfAmplitudeDb ? 1.0 : 0.0;
  }
  return true;
}

}  // namespace

std::string_view ToString(ToolLocalizationStatus status) {
  switch (status) {
    case ToolLocalizationStatus::kOk:
      return "ok";
    case ToolLocalizationStatus::kNoTool:
      return "no_tool";
    case ToolLocalizationStatus::kTooFewPoints:
      return "too_few_points";
    case ToolLocalizationStatus::kDegenerateFit:
      return "degenerate_fit";
    case ToolLocalizationStatus::kTipNotVisible:
      return "tip_not_visible";
  }
  return "unknown";
}

LineFit FitLineByPca(const std::vector<Eigen::Vector3d>& p_M_points) {
  if (p_M_points.size() < 2) {
    throw std::invalid_argument("FitLineByPca: " + std::to_string(p_M_points.size()) +
                                " points given, expected at least 2");
  }
  LineFit fit;
  for (const Eigen::Vector3d& p : p_M_points) fit.p_M_centroid += p;
  fit.p_M_centroid /= static_cast<double>(p_M_points.size());
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& p : p_M_points) {
    const Eigen::Vector3d d = p - fit.p_M_centroid;
    covariance += d * d.transpose();
  }
  covariance /= static_cast<double>(p_M_points.size());
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(covariance);
  // Eigen sorts eigenvalues in increasing order.
  fit.direction_M = eigen.eigenvectors().col(2).normalized();
  fit.variances = eigen.eigenvalues().reverse();
  return fit;
}

CylinderFit FitCylinderOfKnownRadius(const std::vector<Eigen::Vector3d>& p_M_points,
                                     const Eigen::Vector3d& p_M_start,
                                     const Eigen::Vector3d& z_M_start, double radius,
                                     int max_iterations) {
  if (!(radius > 0.0) || !std::isfinite(radius)) {
    throw std::invalid_argument("FitCylinderOfKnownRadius: radius " + std::to_string(radius) +
                                " m, expected a positive finite value");
  }
  if (p_M_points.size() < 5) {
    throw std::invalid_argument("FitCylinderOfKnownRadius: " + std::to_string(p_M_points.size()) +
                                " points given, expected at least 5");
  }
  if (!(z_M_start.norm() > 0.0)) {
    throw std::invalid_argument("FitCylinderOfKnownRadius: zero start direction");
  }
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : p_M_points) centroid += p;
  centroid /= static_cast<double>(p_M_points.size());

  CylinderFit fit;
  Eigen::Vector3d a = z_M_start.normalized();
  // Keep the line's reference point at the cloud's centroid's foot: the axial coordinates of
  // the points are then centred and the normal equations well conditioned.
  const auto foot = [&](const Eigen::Vector3d& c, const Eigen::Vector3d& dir) {
    return Eigen::Vector3d(c + (centroid - c).dot(dir) * dir);
  };
  Eigen::Vector3d c = foot(p_M_start, a);
  double cost = CylinderCost(p_M_points, c, a, radius);
  double lambda = 1e-4;
  Eigen::Vector3d e1, e2;
  for (fit.iterations = 0; fit.iterations < max_iterations; ++fit.iterations) {
    Complete(a, &e1, &e2);
    // Parameters: direction a + α e1 + β e2 (normalized), centre c + u e1 + v e2.
    Eigen::Matrix4d jtj = Eigen::Matrix4d::Zero();
    Eigen::Vector4d jtr = Eigen::Vector4d::Zero();
    for (const Eigen::Vector3d& p : p_M_points) {
      const Eigen::Vector3d w = p - c;
      const double s = w.dot(a);
      const Eigen::Vector3d d = w - s * a;
      const double rho = d.norm();
      if (rho == 0.0) continue;
      const Eigen::Vector3d n = d / rho;
      const double n1 = n.dot(e1), n2 = n.dot(e2);
      const Eigen::Vector4d j(-s * n1, -s * n2, -n1, -n2);
      jtj += j * j.transpose();
      jtr += j * (rho - radius);
    }
    bool accepted = false;
    Eigen::Vector4d step = Eigen::Vector4d::Zero();
    for (int attempt = 0; attempt < 30 && !accepted; ++attempt) {
      Eigen::Matrix4d damped = jtj;
      damped.diagonal() *= 1.0 + lambda;
      damped.diagonal().array() += 1e-300;
      step = -damped.ldlt().solve(jtr);
      if (!step.allFinite()) break;
      const Eigen::Vector3d a_new = (a + step[0] * e1 + step[1] * e2).normalized();
      const Eigen::Vector3d c_new = foot(c + step[2] * e1 + step[3] * e2, a_new);
      const double cost_new = CylinderCost(p_M_points, c_new, a_new, radius);
      if (cost_new <= cost) {
        a = a_new;
        c = c_new;
        const double decrease = cost - cost_new;
        cost = cost_new;
        lambda = std::max(lambda * 0.1, 1e-12);
        accepted = true;
        if (decrease <= 1e-14 * cost + 1e-40) fit.converged = true;
      } else {
        lambda *= 10.0;
      }
    }
    const double angle_step = std::hypot(step[0], step[1]);
    const double position_step = std::hypot(step[2], step[3]);
    if (!accepted) {
      // No decrease possible: at the minimum to machine precision (or stuck).
      fit.converged = angle_step < 1e-9 && position_step < 1e-9 * radius;
      if (!fit.converged) fit.converged = cost <= 1e-24 * static_cast<double>(p_M_points.size());
      break;
    }
    if (fit.converged || (angle_step < 1e-13 && position_step < 1e-13 * radius)) {
      fit.converged = true;
      break;
    }
  }
  fit.p_M_axis = c;
  fit.z_M_axis = a;
  fit.rms_residual = std::sqrt(cost / static_cast<double>(p_M_points.size()));
  return fit;
}

double CumulativePercentageEnd(std::vector<double> s, double window,
                               const std::vector<double>& weights) {
  if (!(window > 0.0)) {
    throw std::invalid_argument("CumulativePercentageEnd: window " + std::to_string(window) +
                                " m, expected a positive length");
  }
  if (!weights.empty() && weights.size() != s.size()) {
    throw std::invalid_argument("CumulativePercentageEnd: " + std::to_string(weights.size()) +
                                " weights for " + std::to_string(s.size()) + " coordinates");
  }
  std::vector<std::pair<double, double>> points;  // (coordinate, weight), sorted
  points.reserve(s.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    const double w = weights.empty() ? 1.0 : weights[i];
    if (!(w >= 0.0) || !std::isfinite(w)) {
      throw std::invalid_argument("CumulativePercentageEnd: weight " + std::to_string(w) + " at " +
                                  std::to_string(i) + ", expected finite and ≥ 0");
    }
    if (std::isfinite(s[i]) && w > 0.0) points.emplace_back(s[i], w);
  }
  if (points.size() < 3) return kNaN;
  std::sort(points.begin(), points.end());
  double end = points.back().first;
  for (int iteration = 0; iteration < 50; ++iteration) {
    const auto first =
        std::lower_bound(points.begin(), points.end(), std::make_pair(end - window, -1.0));
    const auto count = static_cast<std::ptrdiff_t>(points.end() - first);
    if (count < 3) return kNaN;
    double total = 0.0;
    for (auto it = first; it != points.end(); ++it) total += it->second;
    // Cumulative percentage of each point at the middle of its own share, (Σ before + w/2)/Σ:
    // for equal weights the mid-rank plotting position (j + ½)/n, exact for points spread
    // evenly over the window. Fit the coordinate as a line in the percentage (weighted by the
    // points' shares) and read it at 100 %.
    double sw = 0.0, sp = 0.0, spp = 0.0, ss = 0.0, sps = 0.0, before = 0.0;
    for (auto it = first; it != points.end(); ++it) {
      const double w = it->second;
      const double p = (before + 0.5 * w) / total;
      before += w;
      sw += w;
      sp += w * p;
      spp += w * p * p;
      ss += w * it->first;
      sps += w * p * it->first;
    }
    const double slope = (sw * sps - sp * ss) / (sw * spp - sp * sp);
    const double intercept = (ss - slope * sp) / sw;
    const double next = intercept + slope;
    if (!std::isfinite(next)) return kNaN;
    const bool settled = std::abs(next - end) <= 1e-12 * window;
    end = next;
    if (settled) break;
  }
  return end;
}

int OrientTowardTip(const std::vector<Eigen::Vector3d>& p_M_points,
                    const std::vector<bool>& at_boundary, const Eigen::Vector3d& p_M_axis,
                    const Eigen::Vector3d& z_M_axis) {
  if (p_M_points.empty() || at_boundary.size() != p_M_points.size()) return 0;
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  std::vector<double> s(p_M_points.size());
  for (std::size_t i = 0; i < p_M_points.size(); ++i) {
    s[i] = (p_M_points[i] - p_M_axis).dot(z_M_axis);
    lo = std::min(lo, s[i]);
    hi = std::max(hi, s[i]);
  }
  // Boundary points in the first and last fifth of the cloud's extent along the axis.
  const double fifth = 0.2 * (hi - lo);
  int near_lo = 0, near_hi = 0;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (!at_boundary[i]) continue;
    near_lo += s[i] <= lo + fifth;
    near_hi += s[i] >= hi - fifth;
  }
  if (near_lo > 0 && near_hi == 0) return +1;
  if (near_hi > 0 && near_lo == 0) return -1;
  return 0;
}

namespace {

// The tool cloud with what each point knows of its A-scan.
struct Cloud {
  std::vector<Eigen::Vector3d> p_M;
  std::vector<bool> at_boundary;  // A-scan at a lateral side, or surface at the top or bottom
  std::vector<bool> usable;       // may enter the fit (not clipped by the depth range)
  std::vector<bool> core;         // in total shadow (not an edge): the first fit's points
  std::vector<double> amplitude;  // fitted peak value [voxel units]
};

// Outcome of the shaft fit: the cylinder and which points it used.
struct ShaftFit {
  ToolLocalizationStatus status = ToolLocalizationStatus::kOk;
  std::string message;
  Cylinder cyl;
  std::vector<bool> keep;
  int count = 0;
  double rms = 0.0;
};

// Gauss–Newton cylinder fits from `start` over a tightening selection of the usable points
// with axial coordinate (along start's axis, from start's point) at most `s_max`: first the
// `initial` ones, then those near the fitted surface (non-cylindrical features and clutter out) and
// within the arc about the beam-facing generator (the grazing sides out).
ShaftFit FitShaft(const Cloud& cloud, const std::vector<bool>& initial, const Cylinder& start,
                  double s_max, const ToolLocalizationOptions& options) {
  const double r = options.shaft_radius;
  ShaftFit out;
  out.cyl = start;
  out.keep.assign(cloud.p_M.size(), false);
  const std::array<double, 5> distances = {
      std::numeric_limits<double>::infinity(), 8.0 * options.feature_distance,
      4.0 * options.feature_distance, 2.0 * options.feature_distance, options.feature_distance};
  std::vector<Eigen::Vector3d> selected;
  for (std::size_t round = 0; round < distances.size(); ++round) {
    selected.clear();
    for (std::size_t i = 0; i < cloud.p_M.size(); ++i) {
      const Eigen::Vector3d& p = cloud.p_M[i];
      out.keep[i] =
          cloud.usable[i] && (p - start.c).dot(start.a) <= s_max &&
          (round == 0 ? initial[i]
                      : std::abs(Residual(out.cyl, p, r)) <= distances[round] &&
                            std::abs(SignedArcAngle(out.cyl, p)) <= options.max_arc_angle);
      if (out.keep[i]) selected.push_back(p);
    }
    if (static_cast<int>(selected.size()) < options.min_points) {
      out.status = ToolLocalizationStatus::kTooFewPoints;
      out.count = static_cast<int>(selected.size());
      out.message = "only " + std::to_string(selected.size()) +
                    " points lie on the fitted cylinder, fewer than min_points = " +
                    std::to_string(options.min_points);
      return out;
    }
    const CylinderFit fit =
        FitCylinderOfKnownRadius(selected, out.cyl.c, out.cyl.a, r, options.max_iterations);
    // Before the last round the selection still holds clutter, whose large residuals make
    // Gauss–Newton converge slowly; only the last fit must converge.
    const bool last = round + 1 == distances.size();
    if ((last && !fit.converged) || !fit.z_M_axis.allFinite() || !fit.p_M_axis.allFinite()) {
      out.status = ToolLocalizationStatus::kDegenerateFit;
      out.message = "the cylinder fit did not converge in " +
                    std::to_string(options.max_iterations) + " iterations";
      return out;
    }
    // Keep the axis' sense and the axial origin of `start`.
    const Eigen::Vector3d a = fit.z_M_axis.dot(start.a) >= 0.0 ? fit.z_M_axis : -fit.z_M_axis;
    out.cyl = {fit.p_M_axis + (start.c - fit.p_M_axis).dot(a) * a, a};
    out.rms = fit.rms_residual;
  }
  out.count = static_cast<int>(selected.size());
  return out;
}

// Axial coordinate of the tip from cyl.c along cyl.a by the cumulative-percentage method over
// the points of the arc near the cylinder, first all, then those at half the shaft's amplitude
// or more (see AmplitudeWeights). NaN when too few points.
double EstimateTip(const Cloud& cloud, const Cylinder& cyl, const Eigen::Vector3d& beam,
                   double db_per_unit, const ToolLocalizationOptions& options) {
  // Each point is taken where its A-scan meets the fitted cylinder: free of the depth noise,
  // and the rim of a flat end projects onto the axis at the tip.
  std::vector<double> s_all, arc_all, amplitude_all;
  for (std::size_t i = 0; i < cloud.p_M.size(); ++i) {
    if (!cloud.usable[i]) continue;
    Eigen::Vector3d q;
    if (!IntersectCylinder(cyl, options.shaft_radius, cloud.p_M[i], beam, &q)) continue;
    // Within the feature distance of the cylinder along the A-scan: on a steep shaft the A-scans
    // beyond the rim show a neighbour's side lobe at the neighbour's depth, not part of the rim.
    if ((q - cloud.p_M[i]).norm() > options.feature_distance) continue;
    const double arc = SignedArcAngle(cyl, q);
    if (std::abs(arc) > options.max_arc_angle) continue;
    s_all.push_back((q - cyl.c).dot(cyl.a));
    arc_all.push_back(arc);
    amplitude_all.push_back(cloud.amplitude[i]);
  }
  const double first_end = CumulativePercentageEnd(s_all, options.tip_window);
  if (!std::isfinite(first_end)) return kNaN;
  std::vector<double> weights;
  if (!AmplitudeWeights(s_all, arc_all, amplitude_all, first_end, options.tip_window, db_per_unit,
                        &weights)) {
    return first_end;
  }
  return CumulativePercentageEnd(s_all, options.tip_window, weights);
}

// Where the tip lies along the fitted cylinder's axis by the A-scans near the end: an A-scan
// whose beam enters the (infinite) cylinder at axial coordinate s meets the shaft if and only if
// s ≤ s_tip (for a tip deeper than the shaft, the beam enters at its chord's least s, and the
// flat end faces away from it). Each A-scan whose beam enters the cylinder on its beam-facing
// side within the depth range is a hit when its surface lies where the cylinder predicts, a miss
// otherwise; the split along s that the fewest of them contradict brackets the tip. However
// coarse the lateral grid, the tip lies in that bracket.
struct TipBracket {
  bool valid = false;
  double lo = kNaN, hi = kNaN;  // last hit, first miss beyond it [m, along the axis from cyl.c]
  int bent = 0;  // A-scans beyond the end showing the shaft going on at another depth
};

template <typename T>
TipBracket BracketTip(const Volume& volume, const Grid& g, const SurfaceMap& map,
                      const SpecularLevels& levels, const Cylinder& cyl, double s_end,
                      double window, double half_amplitude,
                      const ToolLocalizationOptions& options) {
  TipBracket out;
  if (!(cyl.a.z() > 0.0)) return out;  // the end faces the beam: the chord rule does not hold
  const double r = options.shaft_radius;
  const Eigen::Vector3d beam = volume.directions().col(g.depth).normalized();
  const double depth_margin = std::max(3.0, 20e-6 / g.dd);
  const double tolerance = std::max(3.0 * g.dd, 2.0 * options.feature_distance);
  constexpr double kTopArc = 0.6;  // [rad]: cos³ of it, the return's fall, is −4.9 dB
  const std::int64_t shadow_samples =
      std::max<std::int64_t>(1, std::llround(options.shadow_length / g.dd));
  const std::int64_t gap_samples =
      std::max<std::int64_t>(1, std::llround(options.shadow_gap / g.dd));
  const T* data = volume.voxels<T>().data();
  std::vector<std::pair<double, bool>> samples;  // (s, hit)
  for (std::int64_t ib = 0; ib < g.nb; ++ib) {
    for (std::int64_t ia = 0; ia < g.na; ++ia) {
      const Eigen::Vector3d p0 =
          volume.IndexToM(VolumeIndex(g, static_cast<double>(ia), static_cast<double>(ib), 0.0));
      Eigen::Vector3d q;
      if (!IntersectCylinder(cyl, r, p0, beam, &q)) continue;
      const double s = (q - cyl.c).dot(cyl.a);
      if (std::abs(s - s_end) > window) continue;
      const double k = (q - p0).dot(beam) / g.dd;
      if (k < depth_margin || k > static_cast<double>(g.nd - 1) - depth_margin) continue;
      // Near the top of the shaft only: toward its grazing sides the return fades.
      if (std::abs(SignedArcAngle(cyl, q)) > kTopArc) continue;
      const SurfaceSample& found = map.at(ia, ib);
      const bool hit = std::isfinite(found.k) && std::abs(found.k - k) * g.dd <= tolerance &&
                       found.amplitude >= std::max(levels.low, half_amplitude);
      if (!hit && std::isfinite(found.k) && found.total_shadow &&
          found.amplitude >= levels.threshold && found.k > k + tolerance / g.dd &&
          found.k <= k + 4.0 * r / g.dd) {
        // A shaft-like surface (bright, all dark beneath) a little deeper than the cylinder
        // predicts: the shaft goes on, bent in the image (seen through the cornea, its depth
        // stretched by the aqueous' group index) — neither a hit nor a miss.
        ++out.bent;
        continue;
      }
      if (!hit) {
        // A miss only where the beam is seen to pass the place of the shaft: something lit
        // beneath it. A shaft hidden under the iris, or beneath the range's fluid, is no miss.
        const T* column = data + ia * g.sa + ib * g.sb;
        const auto first = static_cast<std::int64_t>(std::ceil(k + tolerance / g.dd));
        // Not in total shadow: more than the two outliers the tool's shadow may hold.
        int lit = 0;
        for (std::int64_t j = std::max<std::int64_t>(first, 0); j < g.nd && lit < 3; ++j) {
          lit += static_cast<double>(column[j * g.sd]) >= levels.faint;
        }
        // Or a thin tissue surface just above where the shaft would be: a shaft that went on
        // would lie inside that tissue or against it (the tip resting on the lens, near the
        // retina, just under the cornea) — if the beam is seen to pass the surface: lit beyond
        // it where the shaft would be (the lens' cortex, the retina go on; dark as FindSurface
        // judges a shadow), or the surface is the back of a tissue lit above it (the corneal
        // endothelium under the stroma, over the aqueous). Not the front of an opaque tissue,
        // fluid above and its own shadow beneath, in which a shaft would be hidden (the
        // pigmented iris).
        bool tissue_above = std::isfinite(found.k) && found.k < k - tolerance / g.dd &&
                            found.k >= k - (2.0 * r + tolerance) / g.dd;
        if (tissue_above) {
          const auto lit_share = [&](std::int64_t begin, std::int64_t end) {
            begin = std::max<std::int64_t>(begin, 0);
            end = std::min(end, g.nd);
            if (end <= begin) return 0.0;
            std::int64_t n = 0;
            for (std::int64_t j = begin; j < end; ++j) {
              n += static_cast<double>(column[j * g.sd]) > levels.lit;
            }
            return static_cast<double>(n) / static_cast<double>(end - begin);
          };
          const auto surface = static_cast<std::int64_t>(std::floor(found.k));
          tissue_above = lit_share(first, first + shadow_samples) > options.max_lit_fraction ||
                         lit_share(surface - gap_samples - shadow_samples, surface - gap_samples) >
                             options.max_lit_fraction;
        }
        if (lit < 3 && !tissue_above) continue;
      }
      samples.emplace_back(s, hit);
    }
  }
  if (samples.size() < 2) return out;
  std::sort(samples.begin(), samples.end());
  // errors(j): hits at or after j plus misses before j; the split j has hits before, misses after.
  int hits_after = 0;
  for (const auto& [s, hit] : samples) hits_after += hit;
  int misses_before = 0, best = std::numeric_limits<int>::max();
  std::size_t best_j = 0;
  for (std::size_t j = 0; j <= samples.size(); ++j) {
    const int errors = hits_after + misses_before;
    if (errors < best) {
      best = errors;
      best_j = j;
    }
    if (j == samples.size()) break;
    if (samples[j].second) {
      --hits_after;
    } else {
      ++misses_before;
    }
  }
  if (best_j == 0 || best_j == samples.size()) return out;  // no hit, or no miss beyond the hits
  // Where the shaft is seen going on as often as it is seen ending, its end is not in view.
  if (out.bent > 0 && out.bent >= static_cast<int>(samples.size() - best_j)) return out;
  out.valid = true;
  out.lo = samples[best_j - 1].first;
  out.hi = samples[best_j].first;
  return out;
}

template <typename T>
ToolLocalization TipAlong(const Volume& volume, const Grid& g, const SurfaceMap& map,
                          const SpecularLevels& levels, const Cloud& cloud, ShaftFit shaft,
                          int orientation, bool require_bracket, const std::string& note,
                          ToolLocalization out, const ToolLocalizationOptions& options);

template <typename T>
ToolLocalization Localize(const Volume& volume, const ToolLocalizationOptions& options,
                          const ScanStatistics& stats) {
  ToolLocalization out;
  out.shaft_radius = options.shaft_radius;
  const Grid g = MakeGrid(volume);
  const SpecularLevels levels = LevelsFor<T>(stats, options);
  out.threshold = levels.threshold;
  if (!(levels.bright > levels.background)) {
    out.status = ToolLocalizationStatus::kNoTool;
    out.message = "the volume has no bright structure (bright level " +
                  std::to_string(levels.bright) + " ≤ background " +
                  std::to_string(levels.background) + ")";
    return out;
  }

  // The tool cloud: the largest connected set of A-scans with a shadowed specular surface.
  const SurfaceMap map = MapSurfaces<T>(volume, g, levels, options);
  const double max_step = std::max(
      5.0, 5.0 * std::max(volume.spacing(g.lateral[0]), volume.spacing(g.lateral[1])) / g.dd);
  // No wider than the tool: the spread across the cloud's principal direction of a strip of
  // the shaft's width 2r is 2r/√12 ≈ 0.58 r.
  const auto narrow = [&](const std::vector<std::array<std::int64_t, 2>>& set) {
    if (set.size() < 3) return true;
    std::vector<Eigen::Vector3d> p;
    p.reserve(set.size());
    for (const auto& [ia, ib] : set) {
      p.push_back(volume.IndexToM(
          VolumeIndex(g, static_cast<double>(ia), static_cast<double>(ib), map.at(ia, ib).k)));
    }
    return std::sqrt(FitLineByPca(p).variances[1]) <= options.shaft_radius;
  };
  // Metal is opaque: beneath it is noise, no brighter than the fluid above it (or darker, where
  // it is seen through a tissue). A tissue surface has its tissue beneath, however faint (the
  // lens' cortex under its capsule) and fluid above. Judged from the samples 2–7 shadow gaps
  // beneath and above the set's surfaces in total shadow: the chance that a sample beneath is
  // the brighter of a pair (the area under the ROC curve, ½ for one distribution) above ½ by
  // more than 0.05 and three standard errors (neighbouring samples share a speckle grain: a
  // third of them count).
  const T* voxels = volume.voxels<T>().data();
  const std::int64_t gap = std::max<std::int64_t>(1, std::llround(options.shadow_gap / g.dd));
  const std::int64_t beneath =
      std::max<std::int64_t>(1, std::llround(options.shadow_length / g.dd));
  const auto lit_beneath = [&](const std::vector<std::array<std::int64_t, 2>>& set) {
    std::vector<double> above, below;
    for (const auto& [ia, ib] : set) {
      const SurfaceSample& s = map.at(ia, ib);
      const std::int64_t k = std::llround(s.k);
      if (!s.total_shadow || k - 2 * gap - beneath < 0 || k + 2 * gap + beneath > g.nd) continue;
      const T* column = voxels + ia * g.sa + ib * g.sb;
      for (std::int64_t j = 0; j < beneath; ++j) {
        below.push_back(static_cast<double>(column[(k + 2 * gap + j) * g.sd]));
        above.push_back(static_cast<double>(column[(k - 2 * gap - j) * g.sd]));
      }
    }
    if (below.empty()) return false;
    std::sort(above.begin(), above.end());
    double brighter = 0.0;
    for (const double b : below) {
      const auto lo = std::lower_bound(above.begin(), above.end(), b);
      const auto hi = std::upper_bound(lo, above.end(), b);
      brighter += static_cast<double>(lo - above.begin()) + 0.5 * static_cast<double>(hi - lo);
    }
    const auto n = static_cast<double>(below.size());
    const double auc = brighter / (n * n);
    return auc > 0.5 + std::max(0.05, 3.0 * std::sqrt(1.0 / (2.0 * n)));
  };
  // A tool is a ridge: beside it, at its surface's depth, is fluid. A tissue surface goes on
  // sideways at about its depth (a layer of the retina, the lens' capsule, the corneal
  // endothelium), however its patch in total shadow is cut. Looked for at 1.5 r plus the lateral
  // resolution to either side, across the set's principal direction, within ±(that offset ·
  // tan 30° + 2 samples) of each A-scan's surface depth: the mean of those windows, aligned on
  // the surfaces, shows a layer as a peak, while the noise (however bright the display makes
  // it) averages flat. A set is tissue when every side in the grid has a peak a third of the
  // set's own mean amplitude above the profile's median.
  const double pa = volume.spacing(g.lateral[0]), pb = volume.spacing(g.lateral[1]);
  const auto layer_beside = [&](const std::vector<std::array<std::int64_t, 2>>& set) {
    if (set.size() < 3) return false;
    std::vector<Eigen::Vector3d> lateral;
    double own = 0.0;
    for (const auto& [ia, ib] : set) {
      lateral.emplace_back(static_cast<double>(ia) * pa, static_cast<double>(ib) * pb, 0.0);
      own += map.at(ia, ib).amplitude;
    }
    own /= static_cast<double>(set.size());
    const Eigen::Vector3d along = FitLineByPca(lateral).direction_M;
    const Eigen::Vector2d across(-along.y(), along.x());
    const double offset = 1.5 * options.shaft_radius + options.lateral_resolution;
    const std::int64_t da = std::llround(offset * across.x() / pa);
    const std::int64_t db = std::llround(offset * across.y() / pb);
    if (da == 0 && db == 0) return false;
    const double reach = std::hypot(static_cast<double>(da) * pa, static_cast<double>(db) * pb);
    const std::int64_t tolerance =
        static_cast<std::int64_t>(std::ceil(reach * std::tan(std::numbers::pi / 6.0) / g.dd)) + 2;
    const auto width = static_cast<std::size_t>(2 * tolerance + 1);
    std::vector<double> sum, profile;
    std::vector<int> count;
    int sides = 0;
    for (const std::int64_t sign : {-1, 1}) {
      sum.assign(width, 0.0);
      count.assign(width, 0);
      for (const auto& [ia, ib] : set) {
        const std::int64_t a = ia + sign * da, b = ib + sign * db;
        if (a < 0 || b < 0 || a >= g.na || b >= g.nb) continue;
        const std::int64_t k = std::llround(map.at(ia, ib).k);
        const T* column = voxels + a * g.sa + b * g.sb;
        for (std::int64_t d = std::max(-tolerance, -k); d <= tolerance && k + d < g.nd; ++d) {
          sum[static_cast<std::size_t>(d + tolerance)] +=
              static_cast<double>(column[(k + d) * g.sd]);
          ++count[static_cast<std::size_t>(d + tolerance)];
        }
      }
      profile.clear();
      for (std::size_t d = 0; d < width; ++d) {
        if (count[d] >= 3) profile.push_back(sum[d] / count[d]);
      }
      if (profile.size() < 3) continue;
      ++sides;
      const double peak = *std::max_element(profile.begin(), profile.end());
      const double base = Quantile(&profile, 0.5);
      if (peak - base < (own - base) / 3.0) return false;
    }
    return sides > 0;
  };
  const auto members = ToolComponent(
      map, max_step, 2, levels.threshold, [&](const std::vector<std::array<std::int64_t, 2>>& set) {
        return narrow(set) && !lit_beneath(set) && !layer_beside(set);
      });
  if (members.size() < 5) {
    out.status = ToolLocalizationStatus::kNoTool;
    out.message = "no connected specular surface in total shadow beneath (threshold " +
                  std::to_string(levels.threshold) + ")";
    return out;
  }
  // A surface this close to the top or bottom of the depth range is clipped by it: the shaft
  // leaving the volume upward. It marks the boundary and stays out of the fit.
  const double depth_margin = std::max(3.0, 20e-6 / g.dd);
  Cloud cloud;
  for (const auto& [ia, ib] : members) {
    const SurfaceSample& s = map.at(ia, ib);
    cloud.p_M.push_back(
        volume.IndexToM(VolumeIndex(g, static_cast<double>(ia), static_cast<double>(ib), s.k)));
    const bool clipped = s.k <= depth_margin || s.k >= static_cast<double>(g.nd - 1) - depth_margin;
    cloud.at_boundary.push_back(clipped || ia <= 1 || ib <= 1 || ia >= g.na - 2 || ib >= g.nb - 2);
    cloud.usable.push_back(!clipped);
    cloud.core.push_back(s.total_shadow);
    cloud.amplitude.push_back(s.amplitude);
  }
  out.p_M_cloud = cloud.p_M;
  out.fitted.assign(cloud.p_M.size(), false);
  out.point_count = static_cast<int>(cloud.p_M.size());
  if (static_cast<int>(cloud.p_M.size()) < options.min_points) {
    out.status = ToolLocalizationStatus::kTooFewPoints;
    out.message = "the tool cloud has " + std::to_string(cloud.p_M.size()) +
                  " points, fewer than min_points = " + std::to_string(options.min_points);
    return out;
  }

  // Initial line by PCA; the points lie on the beam-facing side, so the centerline starts a
  // fraction of the radius deeper (+z_M), perpendicular to the axis.
  std::vector<Eigen::Vector3d> interior;
  for (std::size_t i = 0; i < cloud.p_M.size(); ++i) {
    if (cloud.core[i] && cloud.usable[i]) interior.push_back(cloud.p_M[i]);
  }
  if (static_cast<int>(interior.size()) < options.min_points) {
    out.status = ToolLocalizationStatus::kTooFewPoints;
    out.message =
        "the tool cloud has " + std::to_string(interior.size()) +
        " points in total shadow, fewer than min_points = " + std::to_string(options.min_points);
    return out;
  }
  // The interior may hold a strip of tissue the shaft touched on its way (the corneal
  // endothelium, in total shadow where the lens lies beyond the range): the line is fitted to
  // the closest 60 % of the points, a few times over, which settles on the shaft.
  LineFit pca = FitLineByPca(interior);
  {
    std::vector<double> distance(interior.size());
    std::vector<Eigen::Vector3d> closest;
    for (int iteration = 0; iteration < 4; ++iteration) {
      for (std::size_t i = 0; i < interior.size(); ++i) {
        const Eigen::Vector3d w = interior[i] - pca.p_M_centroid;
        distance[i] = (w - w.dot(pca.direction_M) * pca.direction_M).norm();
      }
      std::vector<double> sorted = distance;
      const std::size_t keep = std::max<std::size_t>(static_cast<std::size_t>(options.min_points),
                                                     interior.size() * 6 / 10);
      std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(keep - 1),
                       sorted.end());
      const double limit = sorted[keep - 1];
      closest.clear();
      for (std::size_t i = 0; i < interior.size(); ++i) {
        if (distance[i] <= limit) closest.push_back(interior[i]);
      }
      pca = FitLineByPca(closest);
    }
  }
  if (!(pca.variances[0] > 1.5 * pca.variances[1])) {
    out.status = ToolLocalizationStatus::kDegenerateFit;
    out.message = "the tool cloud is not elongated (principal standard deviations " +
                  std::to_string(std::sqrt(pca.variances[0]) * 1e3) + " and " +
                  std::to_string(std::sqrt(pca.variances[1]) * 1e3) + " mm)";
    return out;
  }
  const double r = options.shaft_radius;
  const Eigen::Vector3d down = Eigen::Vector3d::UnitZ() - pca.direction_M.z() * pca.direction_M;
  Eigen::Vector3d start = pca.p_M_centroid;
  if (down.norm() > 1e-6) start += 0.7 * r * down.normalized();

  const auto fail = [&](const ShaftFit& fit) {
    out.status = fit.status;
    out.message = fit.message;
    out.point_count = fit.count;
    return out;
  };
  // The first fit: the interior points within two radii of that line.
  std::vector<bool> initial(cloud.p_M.size());
  for (std::size_t i = 0; i < cloud.p_M.size(); ++i) {
    const Eigen::Vector3d w = cloud.p_M[i] - pca.p_M_centroid;
    initial[i] = cloud.core[i] && cloud.usable[i] &&
                 (w - w.dot(pca.direction_M) * pca.direction_M).norm() <= 2.0 * r;
  }
  ShaftFit shaft = FitShaft(cloud, initial, {start, pca.direction_M},
                            std::numeric_limits<double>::infinity(), options);
  if (shaft.status != ToolLocalizationStatus::kOk) return fail(shaft);

  // From the shaft toward the tip: away from the end of the cloud at the volume's boundary.
  // Only the points on the cylinder count (not tissue the cloud picked up at its edges).
  std::vector<Eigen::Vector3d> on_shaft;
  std::vector<bool> on_shaft_at_boundary;
  for (std::size_t i = 0; i < cloud.p_M.size(); ++i) {
    if (std::abs(Residual(shaft.cyl, cloud.p_M[i], r)) > 3.0 * options.feature_distance) continue;
    on_shaft.push_back(cloud.p_M[i]);
    on_shaft_at_boundary.push_back(cloud.at_boundary[i]);
  }
  // A cylinder explaining a small part of the cloud has settled on something else. The cloud's
  // core — its A-scans in total shadow, whose surface is the top of whatever casts the shadow —
  // is the shaft's top where the cloud is a shaft: most of it lies on the cylinder (the
  // grazing sides beyond the arc and the tip's blur are the rest), while on a tissue patch or a
  // wrong axis the cylinder meets a minority of it.
  int core_usable = 0, core_fitted = 0;
  for (std::size_t i = 0; i < cloud.p_M.size(); ++i) {
    if (!cloud.core[i] || !cloud.usable[i]) continue;
    ++core_usable;
    core_fitted += shaft.keep[i];
  }
  if (4 * static_cast<std::size_t>(shaft.count) < cloud.p_M.size() ||
      2 * core_fitted < core_usable) {
    out.status = ToolLocalizationStatus::kDegenerateFit;
    out.point_count = shaft.count;
    out.message = "the fitted cylinder holds only " + std::to_string(shaft.count) + " of the " +
                  std::to_string(cloud.p_M.size()) + " points (" + std::to_string(core_fitted) +
                  " of the " + std::to_string(core_usable) + " in total shadow)";
    return out;
  }
  // Where the lateral grid resolves the shaft's width (four A-scans across it or more), the
  // fitted points must show its curvature: some beyond 0.5 rad of the beam-facing generator
  // (the surface there 12 % of the radius deeper than the top; one side may lie beyond the range
  // or against tissue). A tissue surface of large radius touches a small cylinder along a band
  // about one generator only.
  const double finest = std::min(volume.spacing(g.lateral[0]), volume.spacing(g.lateral[1]));
  if (2.0 * r >= 4.0 * finest) {
    int left = 0, right = 0;
    for (std::size_t i = 0; i < cloud.p_M.size(); ++i) {
      if (!shaft.keep[i]) continue;
      const double arc = SignedArcAngle(shaft.cyl, cloud.p_M[i]);
      left += arc < -0.5;
      right += arc > 0.5;
    }
    const int needed = std::max(3, shaft.count / 20);
    if (left + right < needed) {
      out.status = ToolLocalizationStatus::kNoTool;
      out.point_count = shaft.count;
      out.message = "the surface found is not curved as the shaft is (" + std::to_string(left) +
                    " and " + std::to_string(right) +
                    " of its points beyond 0.5 rad either side of the top, at least " +
                    std::to_string(needed) + " in all expected): tissue, not a tool";
      return out;
    }
  }
  int orientation = OrientTowardTip(on_shaft, on_shaft_at_boundary, shaft.cyl.c, shaft.cyl.a);
  std::string note;
  bool both_ends_at_boundary = false;
  if (orientation == 0) {
    if (std::find(on_shaft_at_boundary.begin(), on_shaft_at_boundary.end(), true) !=
        on_shaft_at_boundary.end()) {
      // Both ends touch the boundary, or a shaft as wide as the field touches its sides all
      // along: the tip is the end beyond which the beam is seen passing, if one end shows it.
      both_ends_at_boundary = true;
    } else {
      // No end at the boundary: instruments reach into the eye from above, so the tip is deeper.
      orientation = shaft.cyl.a.z() >= 0.0 ? +1 : -1;
      note = "; no end at the boundary, axis oriented toward depth";
    }
  }
  // Instruments reach the work from an incision above it (the pars plana, the limbus), so a
  // shaft that descends is deepest at its tip: where the cloud's one end at the boundary is the
  // deeper end, that is where the shaft leaves toward its tip, beyond the volume (its other
  // end, not at the boundary, is where the shaft comes into view: through the cornea, from
  // under the iris).
  const int toward_depth = shaft.cyl.a.z() >= 0.0 ? +1 : -1;
  if (!both_ends_at_boundary && std::abs(shaft.cyl.a.z()) >= std::sin(kDescendingAngle) &&
      orientation == -toward_depth) {
    out.status = ToolLocalizationStatus::kTipNotVisible;
    out.message =
        "the tool cloud reaches the volume boundary at its deeper end: the tip lies "
        "beyond the volume";
    out.z_M_tool = toward_depth * shaft.cyl.a;
    out.p_M_axis = shaft.cyl.c;
    out.point_count = shaft.count;
    return out;
  }
  if (both_ends_at_boundary) {
    ToolLocalization ends[2] = {
        TipAlong<T>(volume, g, map, levels, cloud, shaft, +1, true, note, out, options),
        TipAlong<T>(volume, g, map, levels, cloud, shaft, -1, true, note, out, options)};
    // A tip found so near a side that its end face would cross it may be where the shaft
    // leaves the field: only an end face wholly inside the lateral grid counts.
    const auto inside = [&](const ToolLocalization& r) {
      if (r.status != ToolLocalizationStatus::kOk) return false;
      const Eigen::Vector3d tip = volume.MToIndex(r.p_M_tip);
      for (int i = 0; i < 2; ++i) {
        const int axis = g.lateral[static_cast<std::size_t>(i)];
        const Eigen::Vector3d step = volume.directions().col(axis).normalized();
        const double along = r.z_M_tool.dot(step);
        const double extent = options.shaft_radius * std::sqrt(std::max(0.0, 1.0 - along * along)) /
                              volume.spacing(axis);
        if (tip[axis] - extent < 0.0 ||
            tip[axis] + extent > static_cast<double>(volume.size(axis) - 1)) {
          return false;
        }
      }
      return true;
    };
    const bool plus = inside(ends[0]);
    const bool minus = inside(ends[1]);
    if (plus != minus) {
      ToolLocalization found = std::move(ends[plus ? 0 : 1]);
      found.message +=
          "; both ends of the cloud at the boundary, the tip where the beam is seen "
          "passing beyond one";
      return found;
    }
    out.status = ToolLocalizationStatus::kTipNotVisible;
    out.message = "the tool cloud touches the volume boundary at both ends";
    out.z_M_tool = shaft.cyl.a.z() >= 0.0 ? shaft.cyl.a : Eigen::Vector3d(-shaft.cyl.a);
    out.p_M_axis = shaft.cyl.c;
    out.point_count = shaft.count;
    return out;
  }
  return TipAlong<T>(volume, g, map, levels, cloud, shaft, orientation, false, note, out, options);
}

// The tip along the fitted shaft oriented by `orientation` (±1): the cumulative percentage
// over the points near the end, checked by the A-scans' bracket (`require_bracket`: only a
// bracket, the beam seen passing beyond the end, makes the tip).
template <typename T>
ToolLocalization TipAlong(const Volume& volume, const Grid& g, const SurfaceMap& map,
                          const SpecularLevels& levels, const Cloud& cloud, ShaftFit shaft,
                          int orientation, bool require_bracket, const std::string& note,
                          ToolLocalization out, const ToolLocalizationOptions& options) {
  const auto fail = [&](const ShaftFit& fit) {
    out.status = fit.status;
    out.message = fit.message;
    out.point_count = fit.count;
    return out;
  };
  shaft.cyl.a *= orientation;

  const Eigen::Vector3d beam = volume.directions().col(g.depth).normalized();
  const double db_per_unit = internal::DecibelsPerUnit(volume.type(), options.decibels_per_unit);
  double end = EstimateTip(cloud, shaft.cyl, beam, db_per_unit, options);
  if (std::isfinite(end)) {
    // Refit without the points near the tip (the rim's blur, non-cylindrical features), then
    // find the tip again on the refined axis.
    ShaftFit refined = FitShaft(cloud, shaft.keep, shaft.cyl, end - options.tip_margin, options);
    if (refined.status != ToolLocalizationStatus::kOk) return fail(refined);
    shaft = std::move(refined);
    end = EstimateTip(cloud, shaft.cyl, beam, db_per_unit, options);
  }
  // The A-scans beyond the last point bracket the tip: a check on the cumulative-percentage
  // estimate (which extrapolates from few points on a coarse grid), and the estimate where that
  // has too few points.
  double s_last = -std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < cloud.p_M.size(); ++i) {
    if (shaft.keep[i]) s_last = std::max(s_last, (cloud.p_M[i] - shaft.cyl.c).dot(shaft.cyl.a));
  }
  const double horizontal = std::sqrt(std::max(0.0, 1.0 - shaft.cyl.a.z() * shaft.cyl.a.z()));
  const double spacing = std::max(volume.spacing(g.lateral[0]), volume.spacing(g.lateral[1]));
  const double window = options.tip_window + 3.0 * spacing / std::max(horizontal, 0.2);
  // Half the shaft's specular amplitude near its top, away from the tip: the half-amplitude
  // contour of the rim blurred by the lateral point-spread function is the rim.
  double half_amplitude = levels.low;
  {
    std::vector<double> top;
    for (std::size_t i = 0; i < cloud.p_M.size(); ++i) {
      if (!shaft.keep[i] || !std::isfinite(cloud.amplitude[i])) continue;
      if ((cloud.p_M[i] - shaft.cyl.c).dot(shaft.cyl.a) > s_last - 2.0 * options.lateral_resolution)
        continue;
      if (std::abs(SignedArcAngle(shaft.cyl, cloud.p_M[i])) > 0.6) continue;
      top.push_back(cloud.amplitude[i]);
    }
    if (!top.empty()) half_amplitude = Quantile(&top, 0.5) - 6.02 / db_per_unit;
  }
  const TipBracket bracket =
      BracketTip<T>(volume, g, map, levels, shaft.cyl, std::isfinite(end) ? end : s_last, window,
                    half_amplitude, options);
  std::string tip_note;
  if (bracket.valid) {
    // The lateral point-spread function carries the rim's return into A-scans just beyond it.
    // Where the A-scans near the tip lie farther apart than the lateral resolution, the points
    // in the tip window are too few and too uneven for the cumulative percentage (it assumes them
    // spread evenly), and the bracket's middle is the better estimate; finer, the cumulative
    // percentage is, unless it falls outside the bracket by more than the blur of the rim.
    const double blur = 1.7 * options.lateral_resolution;
    const bool coarse = bracket.hi - bracket.lo > options.lateral_resolution;
    if (!std::isfinite(end) || coarse || end < bracket.lo - blur || end > bracket.hi + blur) {
      tip_note = std::isfinite(end) && !coarse
                     ? "; tip from the A-scans' bracket (the cumulative percentage fell outside it)"
                     : "; tip from the A-scans' bracket";
      end = 0.5 * (bracket.lo + bracket.hi);
    }
    out.tip_uncertainty = (bracket.hi - bracket.lo) / std::sqrt(12.0);
  }
  out.z_M_tool = shaft.cyl.a;
  out.p_M_axis = shaft.cyl.c;
  if (!bracket.valid && (require_bracket || shaft.cyl.a.z() > 0.0 || !std::isfinite(end))) {
    // Nothing beyond the cloud's end shows the beam passing where the shaft would continue:
    // the shaft may go on hidden (under the iris, or over fluid to the bottom of the range).
    out.status = ToolLocalizationStatus::kTipNotVisible;
    out.point_count = shaft.count;
    out.message = bracket.bent > 0
                      ? "beyond the fitted shaft's end it goes on at another depth (" +
                            std::to_string(bracket.bent) +
                            " A-scans; seen through the cornea?): its end is not in view"
                      : "no A-scan beyond the shaft's end shows the beam passing where the shaft "
                        "would go on: the tip may be hidden (under the iris, or with nothing "
                        "beneath in range)";
    return out;
  }
  out.status = ToolLocalizationStatus::kOk;
  out.p_M_tip = shaft.cyl.c + end * shaft.cyl.a;
  out.z_M_tool = shaft.cyl.a;
  out.fitted = shaft.keep;
  out.point_count = shaft.count;
  out.rms_residual = shaft.rms;
  out.message = std::to_string(shaft.count) + " of " + std::to_string(cloud.p_M.size()) +
                " points fitted, rms " + std::to_string(shaft.rms * 1e6) + " µm" + note + tip_note;
  return out;
}

// Running maximum (`max`) or minimum of in[i·stride], i = 0 … n − 1, over the windows [i − h,
// i + h] clipped to the range, into out (the same layout; not aliasing in).
void RunningExtreme(const double* in, double* out, std::int64_t n, std::ptrdiff_t stride,
                    std::int64_t h, bool max, std::vector<std::int64_t>* queue) {
  const auto better = [&](double x, double y) { return max ? x >= y : x <= y; };
  queue->clear();
  std::size_t front = 0;
  std::int64_t next = 0;
  for (std::int64_t c = 0; c < n; ++c) {
    const std::int64_t hi = std::min(n - 1, c + h);
    for (; next <= hi; ++next) {
      while (queue->size() > front && better(in[next * stride], in[queue->back() * stride])) {
        queue->pop_back();
      }
      queue->push_back(next);
    }
    while ((*queue)[front] < c - h) ++front;
    out[c * stride] = in[(*queue)[front] * stride];
  }
}

// The shaft seen by its shadow. A metal shaft is opaque: the A-scans that meet it show nothing
// beneath it, while those beside it show the tissue — a hole in the map of how much of each
// A-scan is lit, as wide as the shaft (a vertical beam projects a cylinder of radius r onto a strip
// 2r wide, whatever its elevation). Where the specular return is too faint to stand out in any one
// A-scan (it falls as cos³ of the elevation: −35 dB at 75°), it still adds up along the
// cylinder: the matched filter over the strip's A-scans, for each slope and depth of the axis,
// sums their samples where the cylinder of radius r would put its surface. The tip is where the
// strip ends: a beam meets the shaft if and only if it enters the cylinder at s ≤ s_tip.
template <typename T>
ToolLocalization LocalizeFromShadow(const Volume& volume, const ToolLocalizationOptions& options,
                                    const ScanStatistics& stats) {
  ToolLocalization out;
  out.shaft_radius = options.shaft_radius;
  const Grid g = MakeGrid(volume);
  const NoiseLevels& noise = stats.noise;
  const SpecularLevels levels = LevelsFor<T>(stats, options);
  out.threshold = levels.threshold;
  out.status = ToolLocalizationStatus::kNoTool;
  const double r = options.shaft_radius;
  const std::int64_t na = g.na, nb = g.nb, nd = g.nd;
  const double pa = volume.spacing(g.lateral[0]), pb = volume.spacing(g.lateral[1]);
  const Eigen::Vector3d beam = volume.directions().col(g.depth).normalized();
  const T* voxels = volume.voxels<T>().data();
  const auto column_of = [&](std::int64_t ia, std::int64_t ib) {
    return voxels + ia * g.sa + ib * g.sb;
  };
  const auto index = [&](std::int64_t ia, std::int64_t ib) {
    return static_cast<std::size_t>(ia + na * ib);
  };

  // Tissue is where the window of ±20 µm about a sample is more than half lit (a thin specular
  // peak is not; a tissue's speckle is). Of A-scan (ia, ib) from sample `from` on: the first
  // such sample (nd where none) when `first`, else the last (−1 where none). Asked of the few
  // A-scans at the strip.
  const std::int64_t w = std::max<std::int64_t>(2, std::llround(20e-6 / g.dd));
  const auto tissue_sample = [&](std::int64_t ia, std::int64_t ib, std::int64_t from, bool first) {
    const T* col = column_of(ia, ib);
    const auto is_lit = [&](std::int64_t k) {
      return k >= 0 && k<nd&& static_cast<double>(col[k * g.sd])> levels.lit;
    };
    std::int64_t lit = 0;  // lit samples in [k − w, k + w]
    for (std::int64_t k = from - w; k <= from + w; ++k) lit += is_lit(k);
    std::int64_t found = first ? nd : -1;
    for (std::int64_t k = from; k < nd; ++k) {
      if (2 * lit > 2 * w + 1) {
        found = k;
        if (first) break;
      }
      lit += is_lit(k + w + 1) - is_lit(k - w);
    }
    return found;
  };
  const auto deepest_tissue = [&](std::int64_t ia, std::int64_t ib) {
    return static_cast<double>(tissue_sample(ia, ib, 0, false));
  };
  // How many samples of each A-scan are lit, in one pass over the volume: a tissue's speckle
  // mostly is, the noise in 3 % of the samples wherever they lie.
  const double lit_level = levels.lit;
  std::vector<double> lit_length(static_cast<std::size_t>(na * nb), 0.0);
  ForEachRow<T>(volume, g, [&](std::int64_t ib, const T* base, std::ptrdiff_t column_stride) {
    for (std::int64_t ia = 0; ia < na; ++ia) {
      const T* a = base + ia * column_stride;
      std::int64_t count = 0;
      for (std::int64_t k = 0; k < nd; ++k) count += static_cast<double>(a[k]) > lit_level;
      lit_length[index(ia, ib)] = static_cast<double>(count);
    }
  });

  // Holes no wider than the shaft with its blur: the closing of the map of lit lengths (a
  // running maximum, then a minimum, over a rectangle of half-sides r plus the blur and a pixel)
  // lies well above the map there. The lit length, not the deepest tissue: where a faint
  // tissue ends (the lens' cortex) varies by millimetres from one A-scan to the next, how much
  // of it is lit far less. A lone A-scan lit long (a speckle run) would raise the closing about
  // it: a 3×3 median first.
  std::vector<double> feature(lit_length.size());
  {
    std::vector<double> window;
    for (std::int64_t ib = 0; ib < nb; ++ib) {
      for (std::int64_t ia = 0; ia < na; ++ia) {
        window.clear();
        for (std::int64_t db = -1; db <= 1; ++db) {
          for (std::int64_t da = -1; da <= 1; ++da) {
            const std::int64_t a = ia + da, b = ib + db;
            if (a >= 0 && b >= 0 && a < na && b < nb) window.push_back(lit_length[index(a, b)]);
          }
        }
        feature[index(ia, ib)] = Quantile(&window, 0.5);
      }
    }
  }
  const double reach = r + options.lateral_resolution + std::max(pa, pb);
  const std::int64_t ha = std::max<std::int64_t>(1, std::llround(reach / pa));
  const std::int64_t hb = std::max<std::int64_t>(1, std::llround(reach / pb));
  std::vector<double> t1(lit_length.size()), t2(lit_length.size());
  std::vector<std::int64_t> queue;
  for (std::int64_t ib = 0; ib < nb; ++ib) {
    RunningExtreme(&feature[index(0, ib)], &t1[index(0, ib)], na, 1, ha, true, &queue);
  }
  for (std::int64_t ia = 0; ia < na; ++ia) {
    RunningExtreme(&t1[index(ia, 0)], &t2[index(ia, 0)], nb, na, hb, true, &queue);
  }
  for (std::int64_t ib = 0; ib < nb; ++ib) {
    RunningExtreme(&t2[index(0, ib)], &t1[index(0, ib)], na, 1, ha, false, &queue);
  }
  for (std::int64_t ia = 0; ia < na; ++ia) {
    RunningExtreme(&t1[index(ia, 0)], &t2[index(ia, 0)], nb, na, hb, false, &queue);
  }
  // How much less lit than the closing an A-scan is by chance (with the speckle and the
  // attenuation): a hole lies at least 100 µm and six robust deviations of that below it.
  double margin = std::max(4.0, 100e-6 / g.dd);
  {
    std::vector<double> d(lit_length.size());
    for (std::size_t i = 0; i < lit_length.size(); ++i) d[i] = t2[i] - feature[i];
    const double q25 = Quantile(&d, 0.25), q50 = Quantile(&d, 0.5);
    margin = std::max(margin, q50 + 6.0 * (q50 - q25) / 0.674);
  }
  std::vector<char> hole(lit_length.size());
  for (std::size_t i = 0; i < lit_length.size(); ++i) hole[i] = t2[i] - feature[i] >= margin;

  const auto lateral_M = [&](std::int64_t ia, std::int64_t ib) {
    return volume.IndexToM(VolumeIndex(g, static_cast<double>(ia), static_cast<double>(ib), 0.0));
  };
  // The holes' 8-connected components; the largest shaped as the strip is the shaft's.
  std::vector<int> label(lit_length.size(), -1);
  std::vector<std::array<std::int64_t, 2>> best, current, stack;
  LineFit best_line;
  int next = 0;
  for (std::int64_t ib = 0; ib < nb; ++ib) {
    for (std::int64_t ia = 0; ia < na; ++ia) {
      if (!hole[index(ia, ib)] || label[index(ia, ib)] >= 0) continue;
      Grow8(
          na, nb, ia, ib, next++, &label,
          [&](std::int64_t, std::int64_t, std::int64_t a, std::int64_t b) {
            return hole[index(a, b)] != 0;
          },
          &current, &stack);
      if (current.size() < 10 || current.size() <= best.size()) continue;
      std::vector<Eigen::Vector3d> p;
      for (const auto& [a, b] : current) p.push_back(lateral_M(a, b));
      const LineFit line = FitLineByPca(p);
      const double across = std::sqrt(line.variances[1]);
      // A strip 2r wide spreads 2r/√12 across its direction; its edges are blurred by the lateral
      // resolution and cut at the field's sides and the tip.
      const double strip = 2.0 * r / std::sqrt(12.0);
      const bool shaped = across >= 0.6 * strip && across <= 1.3 * strip + std::max(pa, pb);
      if (!shaped) continue;
      best.swap(current);
      best_line = line;
    }
  }
  if (best.size() < 10) {
    out.message = "no shadow shaped as the shaft";
    return out;
  }
  // The strip's frame: u along it, v across, both ⊥ the beam; the origin at its centroid.
  Eigen::Vector3d e_u = best_line.direction_M - best_line.direction_M.dot(beam) * beam;
  if (e_u.norm() < 1e-9) {
    out.message = "shadow strip along the beam";
    return out;
  }
  e_u.normalize();
  // The strip's direction and centre line: the band 2r wide that holds the most of its
  // A-scans (a short strip cut by the field's corner misleads its principal direction by
  // degrees; its straight edges 2r apart do not), over directions 0.2° apart within 30° of
  // the principal one, centres a quarter pixel apart.
  Eigen::Vector3d e_v = beam.cross(e_u);
  Eigen::Vector3d origin = best_line.p_M_centroid;
  {
    std::vector<Eigen::Vector3d> w0;
    for (const auto& [ia, ib] : best) w0.push_back(lateral_M(ia, ib) - origin);
    const double step = 0.25 * std::min(pa, pb);
    const auto bins =
        static_cast<std::int64_t>(std::ceil(
            2.0 * (3.0 * r + 2.0 * std::max(pa, pb) + std::sqrt(best_line.variances[0]) * 4.0) /
            step)) +
        1;
    const std::int64_t band = std::max<std::int64_t>(1, std::llround(2.0 * r / step));
    std::vector<int> histogram;
    int best_count = -1;
    double best_angle = 0.0, best_v = 0.0;
    for (double angle = -30.0; angle <= 30.0; angle += 0.2) {
      const double phi = angle * std::numbers::pi / 180.0;
      const Eigen::Vector3d n = std::cos(phi) * e_v - std::sin(phi) * e_u;
      histogram.assign(static_cast<std::size_t>(bins), 0);
      for (const Eigen::Vector3d& q : w0) {
        const std::int64_t j = std::llround(q.dot(n) / step) + bins / 2;
        if (j >= 0 && j < bins) ++histogram[static_cast<std::size_t>(j)];
      }
      int in_band = 0;
      for (std::int64_t j = 0; j < std::min(band, bins); ++j)
        in_band += histogram[static_cast<std::size_t>(j)];
      for (std::int64_t j = band; j <= bins; ++j) {
        if (in_band > best_count) {
          best_count = in_band;
          best_angle = phi;
          best_v = (static_cast<double>(j - bins / 2) - 0.5 * static_cast<double>(band + 1)) * step;
        }
        if (j == bins) break;
        in_band +=
            histogram[static_cast<std::size_t>(j)] - histogram[static_cast<std::size_t>(j - band)];
      }
    }
    const Eigen::Vector3d n = std::cos(best_angle) * e_v - std::sin(best_angle) * e_u;
    e_u = beam.cross(n).normalized() * -1.0;
    if (e_u.dot(best_line.direction_M) < 0.0) e_u = -e_u;
    e_v = beam.cross(e_u);
    origin += best_v * n;
    // Put the origin on the line nearest the strip's centroid.
    origin -= (origin - best_line.p_M_centroid).dot(e_u) * e_u;
  }
  struct Scan {
    std::int64_t ia, ib;
    double u, v, d0;       // lateral coordinates and the depth of sample 0 along the beam [m]
    std::int64_t first;    // the first sample the shaft may lie at (beneath the A-scan's tissue)
    std::int64_t ceiling;  // and the one it lies above (the tissue it shadows, seen beside it)
  };
  // The shallowest tissue beside the strip at least `from` deep: what the shaft shadows, so
  // the shaft lies above it. The first sample at or after `from` whose ±w window is more than
  // half lit, in the A-scans at r plus the blur and a pixel and a half to either side; nd where
  // neither shows one.
  const double side = r + options.lateral_resolution + 1.5 * std::max(pa, pb);
  const auto shadowed_top = [&](const Eigen::Vector3d& p_M, std::int64_t from) {
    std::int64_t top = nd;
    for (const double sign : {-1.0, 1.0}) {
      const Eigen::Vector3d q = volume.MToIndex(p_M + sign * side * e_v);
      const std::int64_t a = std::llround(q[g.lateral[0]]), b = std::llround(q[g.lateral[1]]);
      if (a < 0 || b < 0 || a >= na || b >= nb || hole[index(a, b)]) continue;
      top = std::min(top, tissue_sample(a, b, from, true));
    }
    return top;
  };
  std::vector<Scan> strip_scans;
  double u_min = std::numeric_limits<double>::infinity(), u_max = -u_min;
  for (const auto& [ia, ib] : best) {
    const Eigen::Vector3d w0 = lateral_M(ia, ib) - origin;
    const double u = w0.dot(e_u);
    u_min = std::min(u_min, u);
    u_max = std::max(u_max, u);
  }
  for (const auto& [ia, ib] : best) {
    const Eigen::Vector3d w0 = lateral_M(ia, ib) - origin;
    const double u = w0.dot(e_u), v = w0.dot(e_v);
    if (std::abs(v) > 0.9 * r) continue;
    const std::int64_t first =
        std::max<std::int64_t>(0, static_cast<std::int64_t>(deepest_tissue(ia, ib)) + w + 1);
    strip_scans.push_back(
        {ia, ib, u, v, w0.dot(beam), first, shadowed_top(lateral_M(ia, ib), first)});
  }
  // Longer than wide, or its direction is not the strip's but any (a patch of a narrow field).
  if (u_max - u_min < 3.0 * r) {
    out.message = "the shadow is " + std::to_string((u_max - u_min) * 1e3) +
                  " mm long, not longer than the shaft is wide";
    return out;
  }
  if (strip_scans.size() < 10) {
    out.message = "the shadow strip holds " + std::to_string(strip_scans.size()) +
                  " A-scans within 0.9 r of its centre line";
    return out;
  }
  // The samples standardized by the noise (its median and spread), bounded so that no lone
  // bright sample rules a sum.
  const double spread = noise.spread > 0.0 ? noise.spread : 1.0;
  const auto standard = [&](double x) {
    return std::clamp((x - noise.median) / spread, -3.0, 5.0);
  };
  // Coarse: bins of about 10 µm (each its maximum less the mean of the bins two away: a thin
  // return stands out, a uniform haze does not), over every slope to ±85° whose depth change
  // along the strip differs by a bin, on at most 400 of its A-scans; the scores (sums over
  // √count) of every slope and depth are the null against which the best must stand out.
  const std::int64_t bin = std::max<std::int64_t>(1, std::llround(10e-6 / g.dd));
  const std::int64_t nbins = (nd + bin - 1) / bin;
  const std::size_t stride = std::max<std::size_t>(1, strip_scans.size() / 400);
  std::vector<std::vector<float>> binned;
  std::vector<const Scan*> coarse_scans;
  for (std::size_t i = 0; i < strip_scans.size(); i += stride) {
    const Scan& sc = strip_scans[i];
    const T* col = column_of(sc.ia, sc.ib);
    std::vector<float> top(static_cast<std::size_t>(nbins),
                           std::numeric_limits<float>::quiet_NaN());
    for (std::int64_t j = 0; j < nbins; ++j) {
      double m = -std::numeric_limits<double>::infinity();
      for (std::int64_t k = std::max(j * bin, sc.first); k < std::min(sc.ceiling, (j + 1) * bin);
           ++k) {
        m = std::max(m, standard(static_cast<double>(col[k * g.sd])));
      }
      if (std::isfinite(m)) top[static_cast<std::size_t>(j)] = static_cast<float>(m);
    }
    std::vector<float> contrast(top.size(), std::numeric_limits<float>::quiet_NaN());
    for (std::int64_t j = 2; j + 2 < nbins; ++j) {
      const float c = top[static_cast<std::size_t>(j)], lo = top[static_cast<std::size_t>(j - 2)],
                  hi = top[static_cast<std::size_t>(j + 2)];
      if (std::isnan(c) || std::isnan(hi)) continue;
      contrast[static_cast<std::size_t>(j)] = std::isnan(lo) ? c - hi : c - 0.5f * (lo + hi);
    }
    binned.push_back(std::move(contrast));
    coarse_scans.push_back(&sc);
  }
  const double length = std::max(u_max - u_min, static_cast<double>(bin) * g.dd);
  const double t_max = std::tan(85.0 * std::numbers::pi / 180.0);
  const double t_step = static_cast<double>(bin) * g.dd / length;
  const auto hit_depth = [&](const Scan& sc, double t, double z0) {
    // Depth along the beam, from the strip's origin, of the cylinder's top over the A-scan.
    return z0 + sc.u * t - std::sqrt(std::max(0.0, r * r - sc.v * sc.v)) * std::sqrt(1.0 + t * t);
  };
  std::vector<double> all_scores;
  double best_score = -std::numeric_limits<double>::infinity(), best_t = 0.0, best_z0 = 0.0;
  std::vector<double> acc;
  std::vector<int> cnt;
  const std::int64_t span =
      2 * nbins +
      static_cast<std::int64_t>(std::ceil((length + 2.0 * r) * (t_max + 1.0) / (bin * g.dd)));
  const std::int64_t min_count = 8;
  for (double t = -t_max; t <= t_max; t += t_step) {
    acc.assign(static_cast<std::size_t>(2 * span + 1), 0.0);
    cnt.assign(acc.size(), 0);
    for (std::size_t i = 0; i < coarse_scans.size(); ++i) {
      const Scan& sc = *coarse_scans[i];
      // Sample k lies at depth d0 + k·dd: bin j holds the surface when
      // z0 = d0 + (j + ½)·bin·dd − hit_depth(z0 = 0).
      const double offset = (hit_depth(sc, t, 0.0) - sc.d0) / (bin * g.dd);
      const auto shift = static_cast<std::int64_t>(std::llround(offset));
      const std::vector<float>& c = binned[i];
      for (std::int64_t j = 0; j < nbins; ++j) {
        const float value = c[static_cast<std::size_t>(j)];
        if (std::isnan(value)) continue;
        const std::int64_t z = j - shift + span;
        if (z < 0 || z >= static_cast<std::int64_t>(acc.size())) continue;
        acc[static_cast<std::size_t>(z)] += value;
        ++cnt[static_cast<std::size_t>(z)];
      }
    }
    for (std::size_t z = 0; z < acc.size(); ++z) {
      if (cnt[z] < min_count) continue;
      const double score = acc[z] / std::sqrt(static_cast<double>(cnt[z]));
      all_scores.push_back(score);
      if (score > best_score) {
        best_score = score;
        best_t = t;
        best_z0 = (static_cast<double>(static_cast<std::int64_t>(z) - span) + 0.5) * bin * g.dd;
      }
    }
  }
  if (all_scores.size() < 10) {
    out.message = "the shadow strip's A-scans leave no depth to search";
    return out;
  }
  const double s50 = Quantile(&all_scores, 0.5), s84 = Quantile(&all_scores, 0.84);
  const double significance = (best_score - s50) / std::max(1e-9, s84 - s50);
  if (!(significance >= kShadowSignificance)) {
    out.message =
        "a shadow strip as wide as the shaft, but its return does not add up along any "
        "cylinder (best " +
        std::to_string(significance) + " robust deviations, " +
        std::to_string(kShadowSignificance) + " needed)";
    return out;
  }

  // Fine: every A-scan of the strip, sample by sample (the largest of the three samples nearest
  // the surface less the mean of those two fine bins away), over slope, depth, direction and
  // centre line about the coarse optimum.
  const std::int64_t fine_gap = 2 * std::max<std::int64_t>(1, std::llround(10e-6 / g.dd));
  struct Pose {
    double t, z0, phi, dv;
  };
  const auto frame = [&](const Pose& pose, Eigen::Vector3d* fu, Eigen::Vector3d* fv,
                         Eigen::Vector3d* fo) {
    *fu = std::cos(pose.phi) * e_u + std::sin(pose.phi) * e_v;
    *fv = beam.cross(*fu);
    *fo = origin + pose.dv * e_v;
  };
  const auto fine_score = [&](const Pose& pose) {
    Eigen::Vector3d fu, fv, fo;
    frame(pose, &fu, &fv, &fo);
    double sum = 0.0;
    int n = 0;
    for (const Scan& sc : strip_scans) {
      const Eigen::Vector3d w0 = lateral_M(sc.ia, sc.ib) - fo;
      const double u = w0.dot(fu), v = w0.dot(fv);
      if (std::abs(v) > 0.9 * r) continue;
      const double z = pose.z0 + u * pose.t -
                       std::sqrt(std::max(0.0, r * r - v * v)) * std::sqrt(1.0 + pose.t * pose.t);
      const std::int64_t k = std::llround((z - sc.d0) / g.dd);
      if (k - 1 < sc.first || k + 1 >= sc.ceiling || k - fine_gap < 0 || k + fine_gap >= nd) {
        continue;
      }
      const T* col = column_of(sc.ia, sc.ib);
      const auto at = [&](std::int64_t j) { return standard(static_cast<double>(col[j * g.sd])); };
      sum += std::max({at(k - 1), at(k), at(k + 1)}) - 0.5 * (at(k - fine_gap) + at(k + fine_gap));
      ++n;
    }
    return n >= 8 ? sum / std::sqrt(static_cast<double>(n))
                  : -std::numeric_limits<double>::infinity();
  };
  Pose pose{best_t, best_z0, 0.0, 0.0};
  double score = fine_score(pose);
  const double finest_pixel = std::min(pa, pb);
  for (int round = 0; round < 2; ++round) {
    const double scale = round == 0 ? 1.0 : 0.25;
    for (int dt = -16; dt <= 16; ++dt) {
      for (int dz = -8; dz <= 8; ++dz) {
        const Pose trial{best_t + scale * dt * t_step / 8.0,
                         pose.z0 + scale * dz * static_cast<double>(bin) * g.dd / 4.0, pose.phi,
                         pose.dv};
        const double value = fine_score(trial);
        if (value > score) {
          score = value;
          pose = trial;
        }
      }
    }
    best_t = pose.t;
    // The band's direction can be off by degrees where the strip is short.
    const double phi_step = (round == 0 ? 0.4 : 0.05) * std::numbers::pi / 180.0;
    for (int dp = -30; dp <= 30; ++dp) {
      for (int dv = -8; dv <= 8; ++dv) {
        const Pose trial{pose.t, pose.z0, pose.phi + dp * phi_step,
                         pose.dv + scale * dv * finest_pixel / 4.0};
        const double value = fine_score(trial);
        if (value > score) {
          score = value;
          pose = trial;
        }
      }
    }
  }
  Eigen::Vector3d fu, fv, fo;
  frame(pose, &fu, &fv, &fo);
  Cylinder cyl{fo + pose.z0 * beam, (fu + pose.t * beam).normalized()};

  // Toward the tip: away from the strip's end at the field's side (the shaft comes in from
  // there, or from above, and its shadow with it); where neither end is at a side, toward the
  // deeper end (instruments reach the work from above); where both are, the tip is not in view.
  double u_lo = std::numeric_limits<double>::infinity(), u_hi = -u_lo;
  for (const auto& [ia, ib] : best) {
    const double u = (lateral_M(ia, ib) - fo).dot(fu);
    u_lo = std::min(u_lo, u);
    u_hi = std::max(u_hi, u);
  }
  bool side_lo = false, side_hi = false;
  const double end_band = 2.0 * std::max(pa, pb);
  for (const auto& [ia, ib] : best) {
    if (ia > 0 && ib > 0 && ia < na - 1 && ib < nb - 1) continue;
    const double u = (lateral_M(ia, ib) - fo).dot(fu);
    side_lo = side_lo || u <= u_lo + end_band;
    side_hi = side_hi || u >= u_hi - end_band;
  }
  out.p_M_axis = cyl.c;
  out.point_count = static_cast<int>(strip_scans.size());
  for (const Scan& sc : strip_scans) {
    Eigen::Vector3d q;
    if (IntersectCylinder(cyl, r, lateral_M(sc.ia, sc.ib), beam, &q)) out.p_M_cloud.push_back(q);
  }
  out.fitted.assign(out.p_M_cloud.size(), true);
  const std::string found =
      "from the shaft's shadow: " + std::to_string(best.size()) +
      " A-scans dark beneath in a strip 2r wide, the return summed along the cylinder " +
      std::to_string(significance) + " robust deviations above the search's median";
  if (side_lo && side_hi) {
    out.status = ToolLocalizationStatus::kTipNotVisible;
    out.z_M_tool = cyl.a.dot(beam) >= 0.0 ? cyl.a : Eigen::Vector3d(-cyl.a);
    out.message = found + "; the strip reaches the field's sides at both ends";
    return out;
  }
  const int toward = side_lo ? +1 : side_hi ? -1 : (pose.t >= 0.0 ? +1 : -1);
  cyl.a *= toward;
  out.z_M_tool = cyl.a;
  if (cyl.a.dot(beam) <= -std::sin(kDescendingAngle)) {
    out.status = ToolLocalizationStatus::kTipNotVisible;
    out.z_M_tool = -cyl.a;
    out.message = found +
                  "; the strip reaches the field's side at its deeper end: the tip lies "
                  "beyond the volume";
    return out;
  }
  // The tip: A-scans near the strip's free end whose beam enters the cylinder at axial
  // coordinate s meet the shaft (dark beneath: in the hole) if and only if s ≤ s_tip; those
  // that show tissue beneath the shaft's place (lit deeper than it) are misses.
  const double u_end = toward > 0 ? u_hi : u_lo;
  const double reach_end = 2.0 * r + 3.0 * std::max(pa, pb) + options.lateral_resolution;
  std::vector<std::pair<double, bool>> beams;
  for (std::int64_t ib = 0; ib < nb; ++ib) {
    for (std::int64_t ia = 0; ia < na; ++ia) {
      const Eigen::Vector3d p0 = lateral_M(ia, ib);
      const Eigen::Vector3d w0 = p0 - fo;
      const double u = w0.dot(fu), v = w0.dot(fv);
      if (std::abs(v) > 0.9 * r || std::abs(u - u_end) > reach_end) continue;
      Eigen::Vector3d q;
      if (!IntersectCylinder(cyl, r, p0, beam, &q)) continue;
      const double kq = (q - p0).dot(beam) / g.dd;
      const double sq = (q - cyl.c).dot(cyl.a);
      if (kq < 0.0 || kq >= static_cast<double>(nd)) continue;
      // Lit beneath the shaft's place: the beam passed it. Dark beneath where the tissue beside
      // is lit deeper: the shaft stopped it. Neither: nothing tells.
      if (deepest_tissue(ia, ib) > kq + static_cast<double>(w)) {
        beams.emplace_back(sq, false);
        continue;
      }
      bool beneath_beside = false;
      for (const double sign : {-1.0, 1.0}) {
        const Eigen::Vector3d q2 = volume.MToIndex(p0 + sign * (side + std::abs(v)) * fv);
        const std::int64_t a = std::llround(q2[g.lateral[0]]), b = std::llround(q2[g.lateral[1]]);
        if (a < 0 || b < 0 || a >= na || b >= nb) continue;
        beneath_beside = beneath_beside || deepest_tissue(a, b) > kq + static_cast<double>(w);
      }
      if (beneath_beside) beams.emplace_back(sq, true);
    }
  }
  std::sort(beams.begin(), beams.end());
  const auto misses = static_cast<int>(
      std::count_if(beams.begin(), beams.end(), [](const auto& b) { return !b.second; }));
  if (misses == 0 || misses == static_cast<int>(beams.size())) {
    out.status = ToolLocalizationStatus::kTipNotVisible;
    out.message = found +
                  "; no A-scan beyond the strip's end shows the beam passing where the "
                  "shaft would go on";
    return out;
  }
  // errors(j): misses before j plus hits at or after j.
  int errors = static_cast<int>(beams.size()) - misses,
      best_errors = std::numeric_limits<int>::max();
  std::size_t split = 0;
  for (std::size_t j = 0; j <= beams.size(); ++j) {
    if (errors < best_errors) {
      best_errors = errors;
      split = j;
    }
    if (j < beams.size()) errors += beams[j].second ? -1 : +1;
  }
  double lo = -std::numeric_limits<double>::infinity(),
         hi = std::numeric_limits<double>::infinity();
  for (std::size_t j = 0; j < split; ++j) {
    if (beams[j].second) lo = std::max(lo, beams[j].first);
  }
  for (std::size_t j = split; j < beams.size(); ++j) {
    if (!beams[j].second) hi = std::min(hi, beams[j].first);
  }
  // A beam beyond the tip cannot meet the shaft: where those past the split are not mostly seen
  // passing (at least three, and three for each that meets it), the split is a stretch the
  // shadow cannot show (the shaft over fluid with nothing beneath in range), not its end.
  int hits_after = 0, misses_after = 0;
  for (std::size_t j = split; j < beams.size(); ++j)
    (beams[j].second ? hits_after : misses_after)++;
  if (!std::isfinite(lo) || !std::isfinite(hi) || misses_after < 3 ||
      3 * hits_after > misses_after) {
    out.status = ToolLocalizationStatus::kTipNotVisible;
    out.message = found + "; the A-scans at the strip's end do not bracket the tip (" +
                  std::to_string(misses_after) + " seen passing beyond it, " +
                  std::to_string(hits_after) + " meeting the shaft)";
    return out;
  }
  const double s_tip = 0.5 * (lo + hi);
  out.status = ToolLocalizationStatus::kOk;
  out.p_M_tip = cyl.c + s_tip * cyl.a;
  out.tip_uncertainty = (hi - lo) / std::sqrt(12.0);
  out.message = found + "; tip from the strip's end (" + std::to_string(best_errors) + " of " +
                std::to_string(beams.size()) + " A-scans contradict it)";
  return out;
}

}  // namespace

ToolLocalization LocalizeTool(const Volume& volume, const ToolLocalizationOptions& options) {
  const auto require = [](bool ok, const char* field, double value, const char* expected) {
    if (!ok) {
      char text[200];
      std::snprintf(text, sizeof text, "ToolLocalizationOptions.%s = %.6g, expected %s", field,
                    value, expected);
      throw std::invalid_argument(text);
    }
  };
  require(options.shaft_radius > 0.0 && std::isfinite(options.shaft_radius), "shaft_radius",
          options.shaft_radius, "a positive radius [m]");
  require(options.tip_window > 0.0 && std::isfinite(options.tip_window), "tip_window",
          options.tip_window, "a positive length [m]");
  require(options.threshold_fraction > 0.0 && options.threshold_fraction < 1.0,
          "threshold_fraction", options.threshold_fraction, "a fraction in (0, 1)");
  require(options.low_threshold_fraction > 0.0 &&
              options.low_threshold_fraction <= options.threshold_fraction,
          "low_threshold_fraction", options.low_threshold_fraction,
          "a fraction in (0, threshold_fraction]");
  require(options.lateral_resolution > 0.0 && std::isfinite(options.lateral_resolution),
          "lateral_resolution", options.lateral_resolution, "a positive length [m]");
  require(options.shadow_gap >= 0.0 && std::isfinite(options.shadow_gap), "shadow_gap",
          options.shadow_gap, "a non-negative length [m]");
  require(options.shadow_length > 0.0 && std::isfinite(options.shadow_length), "shadow_length",
          options.shadow_length, "a positive length [m]");
  require(options.max_lit_fraction >= 0.0 && options.max_lit_fraction < 1.0, "max_lit_fraction",
          options.max_lit_fraction, "a fraction in [0, 1)");
  require(options.feature_distance > 0.0 && std::isfinite(options.feature_distance),
          "feature_distance", options.feature_distance, "a positive length [m]");
  require(options.max_surface_extent > 0.0 && std::isfinite(options.max_surface_extent),
          "max_surface_extent", options.max_surface_extent, "a positive length [m]");
  require(options.tip_margin >= 0.0 && options.tip_margin < options.tip_window, "tip_margin",
          options.tip_margin, "a length in [0, tip_window) [m]");
  require(options.max_arc_angle > 0.0 && options.max_arc_angle <= std::numbers::pi, "max_arc_angle",
          options.max_arc_angle, "an angle in (0, π] [rad]");
  require(options.decibels_per_unit >= 0.0 && std::isfinite(options.decibels_per_unit),
          "decibels_per_unit", options.decibels_per_unit, "0 (automatic) or a positive scale");
  require(options.min_points >= 5, "min_points", options.min_points, "at least 5");
  require(options.max_iterations >= 1, "max_iterations", options.max_iterations, "at least 1");
  if (volume.voxel_count() == 0) {
    throw std::invalid_argument("LocalizeTool: the volume is empty");
  }
  // The voxel type's instantiation of `run` (a generic lambda given a value of that type).
  const auto by_type = [&](const auto& run) {
    switch (volume.type()) {
      case VoxelType::kUInt8:
        return run(std::uint8_t{});
      case VoxelType::kUInt16:
        return run(std::uint16_t{});
      case VoxelType::kFloat32:
        return run(float{});
    }
    return decltype(run(std::uint8_t{})){};
  };
  const ScanStatistics stats =
      by_type([&](auto voxel) { return MeasureScan<decltype(voxel)>(volume); });
  const auto found = [](const ToolLocalization& r) {
    return r.status == ToolLocalizationStatus::kOk ||
           r.status == ToolLocalizationStatus::kTipNotVisible;
  };
  // First the surface above the threshold alone; where that finds no tool, or too little of
  // one, the surface grown down to the low threshold (a coarse axial grid, a faint shaft); where
  // neither does, the shaft's shadow (a return too faint for any one A-scan).
  ToolLocalizationOptions strict = options;
  strict.low_threshold_fraction = options.threshold_fraction;
  ToolLocalization first =
      by_type([&](auto voxel) { return Localize<decltype(voxel)>(volume, strict, stats); });
  if (found(first)) return first;
  if (options.low_threshold_fraction != options.threshold_fraction) {
    ToolLocalization second =
        by_type([&](auto voxel) { return Localize<decltype(voxel)>(volume, options, stats); });
    if (found(second)) {
      second.message += "; surface grown to the low threshold";
      return second;
    }
  }
  ToolLocalization third = by_type(
      [&](auto voxel) { return LocalizeFromShadow<decltype(voxel)>(volume, options, stats); });
  if (found(third)) return third;
  return first;
}

}  // namespace sclera
