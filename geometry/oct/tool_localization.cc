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

// The `q` percentile of the noise among `samples`, whole A-scans of g.nd samples each: the
// samples of the blocks of 40 µm (at least 8 samples) whose medians are in the lowest fifth.
double NoisePercentile(const std::vector<double>& samples, const Grid& g, double q) {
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
  if (medians.empty()) return kNaN;
  scratch = medians;
  const double darkest = Quantile(&scratch, 0.2);
  std::vector<double> noise;
  for (std::size_t i = 0; i < begins.size(); ++i) {
    if (medians[i] > darkest) continue;
    noise.insert(noise.end(), samples.begin() + static_cast<std::ptrdiff_t>(begins[i]),
                 samples.begin() + static_cast<std::ptrdiff_t>(begins[i] + block));
  }
  return Quantile(&noise, q);
}

template <typename T>
SpecularLevels MeasureLevels(const Volume& volume, const Grid& g,
                             const ToolLocalizationOptions& options) {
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
  const double noise_high = NoisePercentile(sample, g, 0.97);  // before Quantile reorders it
  SpecularLevels levels =
      internal::MakeSpecularLevels<T>(Quantile(&sample, 0.25), Quantile(&maxima, 0.99),
                                      options.threshold_fraction, options.low_threshold_fraction);
  // A sample beneath a surface is lit only where the noise seldom reaches: at least the 97th
  // percentile of the noise itself, whatever the display does to it (its range, gamma, offset
  // and black level). The noise is what the darkest fifth of the sampled A-scans' 40 µm blocks
  // hold (fluid, shadows, beyond the tissue); a fifth of the way from the background to the
  // threshold lies within the noise's own spread on a display that does not clip it at black.
  levels.lit = std::max(levels.lit, std::min(noise_high, levels.threshold));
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
      current.clear();
      stack.assign(1, {ia, ib});
      label[index(ia, ib)] = next;
      while (!stack.empty()) {
        const auto [ca, cb] = stack.back();
        stack.pop_back();
        current.push_back({ca, cb});
        for (std::int64_t db = -1; db <= 1; ++db) {
          for (std::int64_t da = -1; da <= 1; ++da) {
            const std::int64_t na = ca + da, nb = cb + db;
            if (!core(na, nb) || label[index(na, nb)] >= 0) continue;
            if (std::abs(map.at(na, nb).k - map.at(ca, cb).k) > max_step) continue;
            label[index(na, nb)] = next;
            stack.push_back({na, nb});
          }
        }
      }
      ++next;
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
ToolLocalization Localize(const Volume& volume, const ToolLocalizationOptions& options) {
  ToolLocalization out;
  out.shaft_radius = options.shaft_radius;
  const Grid g = MakeGrid(volume);
  const SpecularLevels levels = MeasureLevels<T>(volume, g, options);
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
  if (orientation == 0) {
    if (std::find(on_shaft_at_boundary.begin(), on_shaft_at_boundary.end(), true) !=
        on_shaft_at_boundary.end()) {
      out.status = ToolLocalizationStatus::kTipNotVisible;
      out.message = "the tool cloud touches the volume boundary at both ends";
      out.z_M_tool = shaft.cyl.a.z() >= 0.0 ? shaft.cyl.a : Eigen::Vector3d(-shaft.cyl.a);
      out.p_M_axis = shaft.cyl.c;
      out.point_count = shaft.count;
      return out;
    }
    // No end at the boundary: instruments reach into the eye from above, so the tip is deeper.
    orientation = shaft.cyl.a.z() >= 0.0 ? +1 : -1;
    note = "; no end at the boundary, axis oriented toward depth";
  }
  // Instruments reach the work from an incision above it (the pars plana, the limbus), so a
  // shaft that descends is deepest at its tip: where the cloud's one end at the boundary is the
  // deeper end, that is where the shaft leaves toward its tip, beyond the volume (its other
  // end, not at the boundary, is where the shaft comes into view: through the cornea, from
  // under the iris).
  const int toward_depth = shaft.cyl.a.z() >= 0.0 ? +1 : -1;
  if (std::abs(shaft.cyl.a.z()) >= std::sin(kDescendingAngle) && orientation == -toward_depth) {
    out.status = ToolLocalizationStatus::kTipNotVisible;
    out.message =
        "the tool cloud reaches the volume boundary at its deeper end: the tip lies "
        "beyond the volume";
    out.z_M_tool = toward_depth * shaft.cyl.a;
    out.p_M_axis = shaft.cyl.c;
    out.point_count = shaft.count;
    return out;
  }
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
  if (!bracket.valid && (shaft.cyl.a.z() > 0.0 || !std::isfinite(end))) {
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
  const auto localize = [&](const ToolLocalizationOptions& o) {
    switch (volume.type()) {
      case VoxelType::kUInt8:
        return Localize<std::uint8_t>(volume, o);
      case VoxelType::kUInt16:
        return Localize<std::uint16_t>(volume, o);
      case VoxelType::kFloat32:
        return Localize<float>(volume, o);
    }
    return ToolLocalization{};
  };
  // First the surface above the threshold alone; where that finds no tool, or too little of
  // one, the surface grown down to the low threshold (a coarse axial grid, a faint shaft).
  ToolLocalizationOptions strict = options;
  strict.low_threshold_fraction = options.threshold_fraction;
  ToolLocalization first = localize(strict);
  if (first.status == ToolLocalizationStatus::kOk ||
      first.status == ToolLocalizationStatus::kTipNotVisible ||
      options.low_threshold_fraction == options.threshold_fraction) {
    return first;
  }
  ToolLocalization second = localize(options);
  if (second.status == ToolLocalizationStatus::kOk ||
      second.status == ToolLocalizationStatus::kTipNotVisible) {
    second.message += "; surface grown to the low threshold";
    return second;
  }
  return first;
}

}  // namespace sclera
