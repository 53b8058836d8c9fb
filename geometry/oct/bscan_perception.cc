#include "geometry/oct/bscan_perception.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include "geometry/oct/segmentation_bscan.h"
#include "geometry/oct/specular_surface.h"
#include "geometry/oct/tool_localization.h"

namespace sclera {

// What happens in Perceive, in order (every buffer reserved by the constructor):
//  1. levels of the B-scans (background: 25th percentile of an even subsample; bright: 99th
//     percentile of the A-scans' maxima), as the volume localizer measures them;
//  2. per A-scan the tool's specular surface with its shadow (internal::FindSurface, shared
//     with LocalizeTool);
//  3. per B-scan the longest run of neighbouring A-scans whose surface is in total shadow and
//     continuous in depth, holding a seed above the threshold: the tool's top — if the A-scans
//     beside it show tissue beneath where its own show only noise (a shadow is a lateral
//     contrast);
//  4. the top's line in the plane (robust least squares), its ends: an end at the B-scan's side
//     or at the top of the range is the shaft, the other is the tip; the rim midway between the
//     last A-scan showing the shaft at half its amplitude and the first that does not; the centre
//     of the end face a radius beneath the rim, across the axis; a plane 15° or more off the
//     axis crosses the shaft;
//  5. from ≥ 3 B-scans a cylinder of the known radius fitted to all their top points (the
//     plane's offset from the axis becomes observable), the tip where the rims of the B-scans
//     project onto its axis;
//  6. the ILM and RPE in groups of A-scans clear of the tool within tissue_window of the tip:
//     the ILM at the first strong dark-to-bright step whose bright side stays bright (vitreous →
//     retina), the RPE from the profiles aligned on their ILM and averaged — the brightest thin
//     band with no dark layer beneath (the RPE over the choroid; the ellipsoid zone lies over the
//     dark outer segments), refined per group — each edge halfway up its step in linear
//     intensity; lines through the nearest groups (gross outliers out first), evaluated at the
//     tip.

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr std::int64_t kLevelSamples = 16384;
constexpr int kMaxPositions = 12;
constexpr double kHalfAmplitudeDb = -6.02;  // 20·log10(1/2): the display is amplitude in dB

std::int64_t Samples(double length, double spacing, std::int64_t at_least) {
  return std::max<std::int64_t>(at_least, std::llround(length / spacing));
}

// The value below which a fraction q of n values lie: the k-th smallest, k = ⌊q·(n − 1)⌋.
float Quantile(float* begin, std::int64_t n, double q) {
  if (n <= 0) return 0.0f;
  const auto k =
      std::clamp<std::int64_t>(static_cast<std::int64_t>(q * static_cast<double>(n - 1)), 0, n - 1);
  std::nth_element(begin, begin + k, begin + n);
  return begin[k];
}

// Quantile's value of the n integer values counted in `histogram` (one bin per value).
float HistogramQuantile(const std::uint32_t* histogram, std::int64_t bins, std::int64_t n,
                        double q) {
  if (n <= 0) return 0.0f;
  const auto k =
      std::clamp<std::int64_t>(static_cast<std::int64_t>(q * static_cast<double>(n - 1)), 0, n - 1);
  std::int64_t seen = 0;
  for (std::int64_t v = 0; v < bins; ++v) {
    seen += histogram[v];
    if (seen > k) return static_cast<float>(v);
  }
  return static_cast<float>(bins - 1);
}

// The largest of n ≥ 1 values, in blocks of 16 independent lanes, which compilers vectorize
// in a function of its own (inlined into the caller's loop nest, GCC 12 at -O2 does not).
template <typename T>
[[gnu::noinline]] T MaxOf(const T* a, std::int64_t n) {
  constexpr int kLanes = 16;
  T m[kLanes];  // NOLINT: a plain array and a conditional are what vectorizes at -O2
  for (int j = 0; j < kLanes; ++j) m[j] = a[0];
  std::int64_t i = 0;
  for (; i + kLanes <= n; i += kLanes) {
    for (int j = 0; j < kLanes; ++j) m[j] = m[j] > a[i + j] ? m[j] : a[i + j];
  }
  T best = a[0];
  for (; i < n; ++i) best = std::max(best, a[i]);
  for (int j = 0; j < kLanes; ++j) best = std::max(best, m[j]);
  return best;
}

// Least squares w = a + b·u over the points with weight > 0; false with fewer than two
// distinct u.
bool FitLine(const double* u, const double* w, const std::uint8_t* keep, int n, double* a,
             double* b) {
  double s = 0, su = 0, sw = 0, suu = 0, suw = 0;
  for (int i = 0; i < n; ++i) {
    if (!keep[i]) continue;
    s += 1;
    su += u[i];
    sw += w[i];
    suu += u[i] * u[i];
    suw += u[i] * w[i];
  }
  if (s < 1) return false;
  const double det = s * suu - su * su;
  if (s < 2 || det <= 1e-30 * std::max(1.0, s * suu)) {
    *a = sw / s;
    *b = 0.0;
    return s >= 1;
  }
  *b = (s * suw - su * sw) / det;
  *a = (sw - *b * su) / s;
  return true;
}

// A robust line: least squares, then again without the points farther than `tolerance` or
// three times the residuals' robust spread from it.
bool RobustLine(const double* u, const double* w, std::uint8_t* keep, double* scratch, int n,
                double tolerance, double* a, double* b) {
  if (!FitLine(u, w, keep, n, a, b)) return false;
  for (int pass = 0; pass < 2; ++pass) {
    int m = 0;
    for (int i = 0; i < n; ++i) {
      if (keep[i]) scratch[m++] = std::abs(w[i] - (*a + *b * u[i]));
    }
    if (m < 3) return true;
    std::nth_element(scratch, scratch + m / 2, scratch + m);
    const double limit = std::max(tolerance, 3.0 * 1.4826 * scratch[m / 2]);
    int kept = 0;
    for (int i = 0; i < n; ++i) {
      if (keep[i] && std::abs(w[i] - (*a + *b * u[i])) > limit) keep[i] = 0;
      kept += keep[i];
    }
    if (kept < 2) return true;
    FitLine(u, w, keep, n, a, b);
  }
  return true;
}

// A line through at most kMaxPositions points that a few gross outliers do not move (a floater
// or the haze taken for the ILM at one position): Theil–Sen (the median of the pairwise slopes,
// then the median intercept) finds the outliers — points farther from it than three times
// `tolerance` or the residuals' robust spread — and RobustLine through the rest is the line
// (Theil–Sen's own estimate scatters more over a handful of points). False with fewer than two.
bool SmallRobustLine(const double* u, const double* w, std::uint8_t* keep, int n, double tolerance,
                     double* a, double* b) {
  std::array<double, kMaxPositions*(kMaxPositions - 1) / 2> slopes{};
  std::array<double, kMaxPositions> values{};
  n = std::min(n, kMaxPositions);
  int m = 0;
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      if (keep[i] && keep[j] && u[j] != u[i]) slopes[m++] = (w[j] - w[i]) / (u[j] - u[i]);
    }
  }
  int k = 0;
  for (int i = 0; i < n; ++i) k += keep[i];
  if (k < 2) return false;
  *b = 0.0;
  if (m > 0) {
    std::nth_element(slopes.begin(), slopes.begin() + m / 2, slopes.begin() + m);
    *b = slopes[m / 2];
  }
  k = 0;
  for (int i = 0; i < n; ++i) {
    if (keep[i]) values[k++] = w[i] - *b * u[i];
  }
  std::nth_element(values.begin(), values.begin() + k / 2, values.begin() + k);
  *a = values[k / 2];
  k = 0;
  for (int i = 0; i < n; ++i) {
    if (keep[i]) values[k++] = std::abs(w[i] - (*a + *b * u[i]));
  }
  std::nth_element(values.begin(), values.begin() + k / 2, values.begin() + k);
  const double limit = 3.0 * std::max(tolerance, 1.4826 * values[k / 2]);
  for (int i = 0; i < n; ++i) {
    if (keep[i] && std::abs(w[i] - (*a + *b * u[i])) > limit) keep[i] = 0;
  }
  const double a0 = *a, b0 = *b;
  std::array<double, kMaxPositions> scratch{};
  if (!RobustLine(u, w, keep, scratch.data(), n, tolerance, a, b)) {
    *a = a0;
    *b = b0;
  }
  return true;
}

// out[i] = min(v[i … i + window − 1]) for i in [0, n − window] (van Herk / Gil–Werman: two
// passes over blocks of `window`), with `scratch` of n values.
void SlidingMinimum(const float* v, int n, int window, float* scratch, float* out) {
  if (window <= 1) {
    std::copy(v, v + n, out);
    return;
  }
  // scratch: prefix minima within each block; out (reused): suffix minima within each block.
  for (int i = 0; i < n; ++i)
    scratch[i] = (i % window == 0) ? v[i] : std::min(scratch[i - 1], v[i]);
  for (int i = n - 1; i >= 0; --i) {
    out[i] = (i == n - 1 || (i + 1) % window == 0) ? v[i] : std::min(out[i + 1], v[i]);
  }
  for (int i = 0; i + window <= n; ++i) out[i] = std::min(out[i], scratch[i + window - 1]);
}

}  // namespace

std::string_view ToString(BScanToolStatus status) {
  switch (status) {
    case BScanToolStatus::kOk:
      return "ok";
    case BScanToolStatus::kNoTool:
      return "no_tool";
    case BScanToolStatus::kTooFewPoints:
      return "too_few_points";
    case BScanToolStatus::kTipNotVisible:
      return "tip_not_visible";
  }
  return "unknown";
}

struct BScanPerceiver::Workspace {
  std::vector<std::uint8_t> gather;      // one A-scan, gathered when depth is not fastest (bytes)
  std::vector<float> sample;             // the levels' subsample
  std::vector<float> maxima;             // A-scans' maxima
  std::vector<std::uint32_t> histogram;  // of integer levels
  std::vector<internal::SurfaceSample> surface;  // per (B-scan, A-scan)
  // The tool's run in each B-scan: [begin, end] A-scans, or begin > end.
  std::vector<std::int64_t> run_begin, run_end;
  std::vector<double> u, w, scratch;  // plane coordinates of a run's top points
  std::vector<std::uint8_t> keep;
  std::vector<Eigen::Vector3d> points;
  std::vector<double> rim_s;
  // Tissue profiles: mean dB, prefix sums, stretch means and their minima, their scratch.
  std::vector<float> db, prefix, stretch, minima, block;
  // Each position's profiles (kMaxPositions × (rows + 1)) and the ILM-aligned means.
  std::vector<float> position_db, position_linear, aligned_db, aligned_linear;
  std::array<std::int64_t, kMaxPositions> position_ilm_row{};
  std::vector<std::uint8_t> clear;  // A-scans of the tissue B-scan clear of the tool
  std::array<double, kMaxPositions> pos_u{}, ilm{}, rpe{};
  std::array<std::uint8_t, kMaxPositions> keep_ilm{}, keep_rpe{};
  // Linear intensity of each integer level, for the dB per unit they were made for.
  std::array<float, 256> lut8{};
  std::vector<float> lut16;
  double lut8_db_per_unit = -1.0, lut16_db_per_unit = -1.0;
};

BScanPerceiver::~BScanPerceiver() = default;
BScanPerceiver::BScanPerceiver(BScanPerceiver&&) noexcept = default;
BScanPerceiver& BScanPerceiver::operator=(BScanPerceiver&&) noexcept = default;

BScanPerceiver::BScanPerceiver(const BScanPerceptionOptions& options)
    : options_(options), work_(std::make_unique<Workspace>()) {
  const auto positive = [](double v, const char* name) {
    if (!(v > 0.0) || !std::isfinite(v)) {
      throw std::invalid_argument(std::string("BScanPerceptionOptions::") + name + " = " +
                                  std::to_string(v) + ", expected > 0");
    }
  };
  positive(options.tool.shaft_radius, "tool.shaft_radius");
  positive(options.tool.shadow_gap, "tool.shadow_gap");
  positive(options.tool.shadow_length, "tool.shadow_length");
  positive(options.tool.max_surface_extent, "tool.max_surface_extent");
  positive(options.tool.lateral_resolution, "tool.lateral_resolution");
  positive(options.axial_resolution, "axial_resolution");
  positive(options.tissue_window, "tissue_window");
  if (!(options.tool.threshold_fraction > 0.0 && options.tool.threshold_fraction < 1.0)) {
    throw std::invalid_argument("BScanPerceptionOptions::tool.threshold_fraction = " +
                                std::to_string(options.tool.threshold_fraction) +
                                ", expected in (0, 1)");
  }
  if (!(options.tool.low_threshold_fraction > 0.0 &&
        options.tool.low_threshold_fraction <= options.tool.threshold_fraction)) {
    throw std::invalid_argument("BScanPerceptionOptions::tool.low_threshold_fraction = " +
                                std::to_string(options.tool.low_threshold_fraction) +
                                ", expected in (0, threshold_fraction]");
  }
  if (!(options.tool.max_lit_fraction >= 0.0 && options.tool.max_lit_fraction < 1.0)) {
    throw std::invalid_argument("BScanPerceptionOptions::tool.max_lit_fraction = " +
                                std::to_string(options.tool.max_lit_fraction) +
                                ", expected in [0, 1)");
  }
  if (!(options.tool.decibels_per_unit >= 0.0) || !std::isfinite(options.tool.decibels_per_unit)) {
    throw std::invalid_argument("BScanPerceptionOptions::tool.decibels_per_unit = " +
                                std::to_string(options.tool.decibels_per_unit) + ", expected ≥ 0");
  }
  const auto size = [](std::int64_t v, std::int64_t lo, const char* name) {
    if (v < lo || v > 65536) {
      throw std::invalid_argument(std::string("BScanPerceptionOptions::") + name + " = " +
                                  std::to_string(v) + ", expected in [" + std::to_string(lo) +
                                  ", 65536]");
    }
  };
  size(options.max_rows, 16, "max_rows");
  size(options.max_columns, 4, "max_columns");
  size(options.max_bscans, 1, "max_bscans");
  Workspace& w = *work_;
  const auto rows = static_cast<std::size_t>(options.max_rows);
  const auto ascans = static_cast<std::size_t>(options.max_columns * options.max_bscans);
  w.gather.resize(rows * sizeof(float));
  w.sample.resize(static_cast<std::size_t>(kLevelSamples) + rows);
  w.maxima.resize(ascans);
  w.histogram.resize(65536);
  w.surface.resize(ascans);
  w.run_begin.resize(static_cast<std::size_t>(options.max_bscans));
  w.run_end.resize(static_cast<std::size_t>(options.max_bscans));
  w.u.resize(static_cast<std::size_t>(options.max_columns));
  w.w.resize(static_cast<std::size_t>(options.max_columns));
  w.scratch.resize(static_cast<std::size_t>(options.max_columns));
  w.keep.resize(static_cast<std::size_t>(options.max_columns));
  w.points.reserve(ascans);
  w.rim_s.reserve(static_cast<std::size_t>(options.max_bscans));
  for (auto* v :
       {&w.db, &w.prefix, &w.stretch, &w.minima, &w.block, &w.aligned_db, &w.aligned_linear}) {
    v->resize(rows + 1);
  }
  w.position_db.resize(static_cast<std::size_t>(kMaxPositions) * (rows + 1));
  w.position_linear.resize(static_cast<std::size_t>(kMaxPositions) * (rows + 1));
  w.clear.resize(static_cast<std::size_t>(options.max_columns));
  w.lut16.resize(65536);
}

namespace internal {

// Everything Perceive works on for one call.
struct BScanPerceptionContext {
  const Volume* volume = nullptr;
  internal::BScanLayout layout;
  const BScanPerceptionOptions* options = nullptr;
  double db_per_unit = 1.0;
};

}  // namespace internal

namespace {

using Context = internal::BScanPerceptionContext;

// A-scan (b, c) as a contiguous array of T: in place when depth is fastest, else gathered.
template <typename T>
const T* AScan(const Context& x, std::int64_t b, std::int64_t c, std::uint8_t* gather) {
  const internal::BScanLayout& l = x.layout;
  const T* base = x.volume->voxels<T>().data() + b * l.bscan_stride + c * l.column_stride;
  if (l.row_stride == 1) return base;
  T* out = reinterpret_cast<T*>(gather);
  for (std::int64_t k = 0; k < l.rows; ++k) out[k] = base[k * l.row_stride];
  return out;
}

// M position of (fractional) row k, A-scan c of B-scan b.
Eigen::Vector3d PointM(const Context& x, double k, double c, double b) {
  Eigen::Vector3d index;
  index[x.layout.depth_axis] = k;
  index[x.layout.lateral_axes[0]] = c;
  index[x.layout.lateral_axes[1]] = b;
  return x.volume->IndexToM(index);
}

// The tool's top in one B-scan: its line w = a + b·u in plane coordinates (u = column ·
// column spacing, w = row · row spacing) and its ends.
struct RunFit {
  bool ok = false;
  double a = 0.0, slope = 0.0;
  std::int64_t begin = 0, end = -1;
  bool begin_at_boundary = false, end_at_boundary = false;
  double curvature = 0.0;  // of a parabola through the run's points [1/m]
};

// The specular amplitude the top shows at A-scan c in dB: the run's own peak where it has
// one, else the brightest sample within `reach` rows of the line's depth there.
template <typename T>
double AmplitudeDb(const Context& x, std::int64_t b, std::int64_t c, const RunFit& fit,
                   const std::vector<internal::SurfaceSample>& surface, std::int64_t reach,
                   std::uint8_t* gather) {
  const internal::BScanLayout& l = x.layout;
  const internal::SurfaceSample& s = surface[static_cast<std::size_t>(b * l.columns + c)];
  if (c >= fit.begin && c <= fit.end && std::isfinite(s.k)) return s.amplitude * x.db_per_unit;
  const double row =
      (fit.a + fit.slope * static_cast<double>(c) * l.column_spacing) / l.row_spacing;
  const auto centre = static_cast<std::int64_t>(std::lround(row));
  const std::int64_t lo = std::max<std::int64_t>(0, centre - reach);
  const std::int64_t hi = std::min<std::int64_t>(l.rows - 1, centre + reach);
  if (lo > hi) return -std::numeric_limits<double>::infinity();
  const T* a = AScan<T>(x, b, c, gather);
  double m = static_cast<double>(a[lo]);
  for (std::int64_t k = lo + 1; k <= hi; ++k) m = std::max(m, static_cast<double>(a[k]));
  return m * x.db_per_unit;
}

}  // namespace

namespace {

// Fits the top of the tool's run in B-scan b: a robust line through its points, leaving out
// `tip_margin` A-scans at the tip's end (`tip_side`: +1 the run's end, −1 its begin, 0 none).
RunFit FitRun(const Context& x, const std::vector<internal::SurfaceSample>& surface, std::int64_t b,
              std::int64_t begin, std::int64_t end, int tip_side, std::int64_t tip_margin,
              double* u, double* w, std::uint8_t* keep, double* scratch) {
  const internal::BScanLayout& l = x.layout;
  RunFit fit;
  fit.begin = begin;
  fit.end = end;
  int n = 0;
  for (std::int64_t c = begin; c <= end; ++c) {
    const internal::SurfaceSample& s = surface[static_cast<std::size_t>(b * l.columns + c)];
    if (!std::isfinite(s.k) || !s.total_shadow) continue;
    if (tip_side > 0 && c > end - tip_margin) continue;
    if (tip_side < 0 && c < begin + tip_margin) continue;
    u[n] = static_cast<double>(c) * l.column_spacing;
    w[n] = s.k * l.row_spacing;
    keep[n] = 1;
    ++n;
  }
  if (n < 2) return fit;
  const double tolerance = std::max(2.0 * l.row_spacing, 3e-6);
  if (!RobustLine(u, w, keep, scratch, n, tolerance, &fit.a, &fit.slope)) return fit;
  // Curvature of a parabola through the kept points (about their mean u).
  double mu = 0.0;
  int m = 0;
  for (int i = 0; i < n; ++i) {
    if (keep[i]) {
      mu += u[i];
      ++m;
    }
  }
  mu /= std::max(1, m);
  Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
  Eigen::Vector3d atb = Eigen::Vector3d::Zero();
  for (int i = 0; i < n; ++i) {
    if (!keep[i]) continue;
    const double t = u[i] - mu;
    const Eigen::Vector3d row(1.0, t, t * t);
    ata += row * row.transpose();
    atb += row * w[i];
  }
  if (m >= 5) {
    const Eigen::Vector3d c = ata.ldlt().solve(atb);
    if (c.allFinite()) fit.curvature = 2.0 * c[2];
  }
  const auto top = [&](std::int64_t c) {
    const internal::SurfaceSample& s = surface[static_cast<std::size_t>(b * l.columns + c)];
    return std::isfinite(s.k) && s.k <= 3.0;
  };
  fit.begin_at_boundary = begin <= 1 || top(begin);
  fit.end_at_boundary = end >= l.columns - 2 || top(end);
  fit.ok = true;
  return fit;
}

// The rim at the tip's end of a fitted run (tip_side ±1): the middle between the last A-scan
// whose specular amplitude along the top's line is at least half the shaft's (−6.02 dB: the
// half-amplitude contour of an edge blurred by the point-spread function is the edge) and the
// first beyond it that is not.
template <typename T>
double RimColumn(const Context& x, std::int64_t b, const RunFit& fit, int tip_side,
                 std::int64_t tip_margin, const std::vector<internal::SurfaceSample>& surface,
                 std::uint8_t* gather) {
  const internal::BScanLayout& l = x.layout;
  const std::int64_t tip = tip_side > 0 ? fit.end : fit.begin;
  // The shaft's amplitude along the run: a line in dB over the A-scans behind the rim's blur
  // (its trend follows the roll-off and the tissue over a shaft that enters the retina),
  // extrapolated to the rim.
  const std::int64_t reference = std::max<std::int64_t>(3, Samples(100e-6, l.column_spacing, 3));
  double s0 = 0, s1 = 0, s2 = 0, sy = 0, sxy = 0;
  for (std::int64_t j = tip_margin; j < tip_margin + reference; ++j) {
    const std::int64_t c = tip - tip_side * j;
    if (c < fit.begin || c > fit.end) break;
    const internal::SurfaceSample& s = surface[static_cast<std::size_t>(b * l.columns + c)];
    if (!std::isfinite(s.k)) continue;
    const double t = static_cast<double>(j), v = s.amplitude * x.db_per_unit;
    s0 += 1;
    s1 += t;
    s2 += t * t;
    sy += v;
    sxy += t * v;
  }
  if (s0 == 0) return static_cast<double>(tip) + 0.5 * tip_side;
  const double det = s0 * s2 - s1 * s1;
  const double trend = (s0 >= 3 && det > 0) ? (s0 * sxy - s1 * sy) / det : 0.0;  // dB per A-scan
  const double at_tip = (sy - trend * s1) / s0;  // the line at j = 0
  // Half the shaft's amplitude at A-scan c (j A-scans behind the run's end).
  const auto level = [&](std::int64_t c) {
    const double j = static_cast<double>((tip - c) * tip_side);
    return at_tip + trend * j + kHalfAmplitudeDb;
  };
  const std::int64_t reach =
      std::max<std::int64_t>(2, Samples(x.options->axial_resolution, l.row_spacing, 2));
  std::int64_t previous = tip - tip_side * tip_margin;
  previous = std::clamp(previous, fit.begin, fit.end);
  for (std::int64_t c = previous + tip_side; c >= 0 && c < l.columns; c += tip_side) {
    if ((c - tip) * tip_side > tip_margin + 2) break;
    const double db = AmplitudeDb<T>(x, b, c, fit, surface, reach, gather);
    if (db < level(c)) {
      // The rim lies between the last A-scan that shows the shaft at half its amplitude or more
      // and the first that does not; their middle is the estimate whose error is least
      // whatever the renderer or scanner does between A-scans (uniform over the gap: its
      // width / √12).
      return static_cast<double>(previous) + 0.5 * tip_side;
    }
    previous = c;
  }
  return static_cast<double>(tip) + 0.5 * tip_side;
}

// The plane point (u along the A-scans, w along depth) [m] as M.
Eigen::Vector3d PlaneToM(const Context& x, double u, double w, double b) {
  return PointM(x, w / x.layout.row_spacing, u / x.layout.column_spacing, b);
}

// Where the fitted top of B-scan b ends at its rim, and the centre of the end face a radius
// beneath it across the axis, in M; z_M the axis toward the tip.
struct RimPoint {
  Eigen::Vector3d p_M_rim, p_M_centre, z_M;
};
RimPoint Rim(const Context& x, const RunFit& fit, double rim_column, int tip_side, double b) {
  const double dx = x.layout.column_spacing;
  const double u = rim_column * dx, w = fit.a + fit.slope * u;
  const double norm = std::sqrt(1.0 + fit.slope * fit.slope);
  const double du = tip_side / norm, dw = tip_side * fit.slope / norm;  // toward the tip
  const double nu = -fit.slope / norm, nw = 1.0 / norm;                 // across, deeper
  const double r = x.options->tool.shaft_radius;
  RimPoint p;
  p.p_M_rim = PlaneToM(x, u, w, b);
  p.p_M_centre = PlaneToM(x, u + r * nu, w + r * nw, b);
  p.z_M = (PlaneToM(x, u + du, w + dw, b) - p.p_M_rim).normalized();
  return p;
}

// Mean over the columns of a group of each row's dB and linear intensity.
template <typename T>
void Profile(const Context& x, std::int64_t b, std::int64_t first, std::int64_t count,
             const std::uint8_t* clear, const float* lut8, const float* lut16, float* db,
             float* linear, std::uint8_t* gather) {
  const std::int64_t nd = x.layout.rows;
  std::fill(db, db + nd, 0.0f);
  std::fill(linear, linear + nd, 0.0f);
  int used = 0;
  const auto dbpu = static_cast<float>(x.db_per_unit);
  for (std::int64_t c = first; c < first + count; ++c) {
    if (!clear[c]) continue;
    const T* a = AScan<T>(x, b, c, gather);
    for (std::int64_t k = 0; k < nd; ++k) {
      db[k] += static_cast<float>(a[k]) * dbpu;
      if constexpr (std::is_same_v<T, std::uint8_t>) {
        linear[k] += lut8[a[k]];
      } else if constexpr (std::is_same_v<T, std::uint16_t>) {
        linear[k] += lut16[a[k]];
      } else {
        linear[k] += std::exp(0.23025851f * static_cast<float>(a[k]) * dbpu);
      }
    }
    ++used;
  }
  const float inverse = used > 0 ? 1.0f / static_cast<float>(used) : 0.0f;
  for (std::int64_t k = 0; k < nd; ++k) {
    db[k] *= inverse;
    linear[k] *= inverse;
  }
}

// The edge of a step from dark to bright in the linear profile: where the profile (a 3-sample
// running mean) first rises, within rows [lo, hi], through the middle between the dark level
// (the mean over rows [dark_begin, dark_end)) and the bright level (the mean over [bright_begin,
// bright_end)), interpolated between samples; NaN if it does not. A step blurred by a symmetric
// point-spread function passes its middle at the step; the steepest rise would lie deeper, where
// the bright side's multiplicative speckle makes the largest differences.
double HalfRise(const float* linear, std::int64_t nd, std::int64_t dark_begin,
                std::int64_t dark_end, std::int64_t bright_begin, std::int64_t bright_end,
                std::int64_t lo, std::int64_t hi) {
  if (dark_begin < 0 || dark_end <= dark_begin || bright_end > nd || bright_end <= bright_begin ||
      lo < 1 || hi > nd - 2 || hi <= lo) {
    return kNaN;
  }
  double low = 0.0, high = 0.0;
  for (std::int64_t k = dark_begin; k < dark_end; ++k) low += linear[k];
  for (std::int64_t k = bright_begin; k < bright_end; ++k) high += linear[k];
  low /= static_cast<double>(dark_end - dark_begin);
  high /= static_cast<double>(bright_end - bright_begin);
  if (!(high > low)) return kNaN;
  const double half = 0.5 * (low + high);
  const auto smooth = [&](std::int64_t k) {
    return (linear[k - 1] + linear[k] + linear[k + 1]) / 3.0;
  };
  double previous = smooth(lo);
  for (std::int64_t k = lo + 1; k <= hi; ++k) {
    const double v = smooth(k);
    if (v >= half && previous < half) {
      return static_cast<double>(k - 1) + (half - previous) / (v - previous);
    }
    previous = v;
  }
  return kNaN;
}

}  // namespace

template <typename T>
void BScanPerceiver::Run(const Context& x) {
  Workspace& ws = *work_;
  const internal::BScanLayout& l = x.layout;
  const BScanPerceptionOptions& o = options_;
  BScanPerception& r = result_;
  const std::int64_t nb = l.count, nc = l.columns, nd = l.rows;
  const double dd = l.row_spacing, dx = l.column_spacing;
  std::uint8_t* gather = ws.gather.data();

  // 1. Levels.
  const std::int64_t total = nb * nc * nd;
  const std::int64_t step = std::max<std::int64_t>(1, (total + kLevelSamples - 1) / kLevelSamples);
  std::int64_t sampled = 0;
  const auto cap = static_cast<std::int64_t>(ws.sample.size());
  for (std::int64_t b = 0; b < nb; ++b) {
    for (std::int64_t c = 0; c < nc; ++c) {
      const T* a = AScan<T>(x, b, c, gather);
      const T m = MaxOf(a, nd);
      const std::int64_t index = b * nc + c;
      ws.maxima[static_cast<std::size_t>(index)] = static_cast<float>(m);
      const std::int64_t first = ((-(index * nd)) % step + step) % step;
      for (std::int64_t k = first; k < nd && sampled < cap; k += step) {
        ws.sample[static_cast<std::size_t>(sampled++)] = static_cast<float>(a[k]);
      }
    }
  }
  double background, bright;
  if constexpr (std::is_integral_v<T>) {
    // Integer levels: exact quantiles from a histogram (a selection costs ten times more).
    constexpr std::int64_t kBins = std::int64_t{std::numeric_limits<T>::max()} + 1;
    std::uint32_t* histogram = ws.histogram.data();
    std::fill(histogram, histogram + kBins, 0u);
    for (std::int64_t i = 0; i < sampled; ++i) ++histogram[static_cast<std::size_t>(ws.sample[i])];
    background = HistogramQuantile(histogram, kBins, sampled, 0.25);
    std::fill(histogram, histogram + kBins, 0u);
    for (std::int64_t i = 0; i < nb * nc; ++i) ++histogram[static_cast<std::size_t>(ws.maxima[i])];
    bright = HistogramQuantile(histogram, kBins, nb * nc, 0.99);
  } else {
    background = Quantile(ws.sample.data(), sampled, 0.25);
    bright = Quantile(ws.maxima.data(), nb * nc, 0.99);
  }
  if (!(bright > background)) {
    r.status = BScanToolStatus::kNoTool;
    r.reason = "the B-scans are uniform";
    return;
  }
  const internal::SpecularLevels levels = internal::MakeSpecularLevels<T>(
      background, bright, o.tool.threshold_fraction, o.tool.low_threshold_fraction,
      internal::kNoiseSpreadDb / x.db_per_unit);

  // 2. The tool's surface in each A-scan.
  const std::int64_t gap = Samples(o.tool.shadow_gap, dd, 1);
  const std::int64_t length = Samples(o.tool.shadow_length, dd, 1);
  const std::int64_t half_window = Samples(20e-6, dd, 2);
  const std::int64_t max_extent = Samples(o.tool.max_surface_extent, dd, 1);
  const double lit = levels.lit;
  for (std::int64_t b = 0; b < nb; ++b) {
    for (std::int64_t c = 0; c < nc; ++c) {
      ws.surface[static_cast<std::size_t>(b * nc + c)] =
          internal::FindSurface(AScan<T>(x, b, c, gather), nd, levels, gap, length, max_extent,
                                o.tool.max_lit_fraction, half_window);
    }
  }
  const auto tool_like = [&](std::int64_t b, std::int64_t c) {
    const internal::SurfaceSample& s = ws.surface[static_cast<std::size_t>(b * nc + c)];
    return std::isfinite(s.k) && s.total_shadow;
  };

  // 3. The longest run per B-scan, continuous in depth (a shaft as steep as 80° changes depth
  // by tan 80° per unit of lateral distance), bridging single missing A-scans.
  const double max_step = (dx * std::tan(80.0 * std::numbers::pi / 180.0) + 3.0 * dd) / dd;
  std::int64_t main = -1, main_count = 0;
  for (std::int64_t b = 0; b < nb; ++b) {
    std::int64_t best_begin = 0, best_end = -1, best = 0;
    std::int64_t c = 0;
    while (c < nc) {
      if (!tool_like(b, c)) {
        ++c;
        continue;
      }
      const std::int64_t begin = c;
      std::int64_t last = c, count = 1;
      bool seed = ws.surface[static_cast<std::size_t>(b * nc + c)].amplitude >= levels.threshold;
      for (std::int64_t j = c + 1; j < nc && j - last <= 2; ++j) {
        if (!tool_like(b, j)) continue;
        const double kj = ws.surface[static_cast<std::size_t>(b * nc + j)].k;
        const double kl = ws.surface[static_cast<std::size_t>(b * nc + last)].k;
        if (std::abs(kj - kl) > max_step * static_cast<double>(j - last)) break;
        last = j;
        ++count;
        seed =
            seed || ws.surface[static_cast<std::size_t>(b * nc + j)].amplitude >= levels.threshold;
      }
      if (seed && count > best) {
        best = count;
        best_begin = begin;
        best_end = last;
      }
      c = last + 1;
    }
    ws.run_begin[static_cast<std::size_t>(b)] = best_begin;
    ws.run_end[static_cast<std::size_t>(b)] = best_end;
    if (best > main_count) {
      main_count = best;
      main = b;
    }
  }
  if (main < 0) {
    r.status = BScanToolStatus::kNoTool;
    r.reason = "no bright, thin surface in total shadow";
    return;
  }
  r.tool_columns = static_cast<int>(main_count);
  // 4. The main B-scan's line, its ends and its rim.
  const std::int64_t tip_margin = Samples(2.0 * o.tool.lateral_resolution, dx, 1);
  {
    // A shadow is a lateral contrast: the A-scans beside the run (beyond the blur of its rims)
    // show tissue beneath the depth of the run's end there, where the run's show none. The
    // deepest bright layer whose signal dies out in depth (the RPE over an attenuating choroid
    // on a weak scan) is dark beneath in every A-scan alike, and is no tool.
    const std::int64_t begin = ws.run_begin[static_cast<std::size_t>(main)];
    const std::int64_t end = ws.run_end[static_cast<std::size_t>(main)];
    const std::int64_t beside = Samples(300e-6, dx, 3);
    // Share of lit samples from `from` down in A-scans edge + side·j, j in [j0, j1].
    const auto lit_share = [&](std::int64_t edge, int side, std::int64_t j0, std::int64_t j1,
                               std::int64_t from, bool inside) {
      std::int64_t lit_count = 0, samples = 0;
      for (std::int64_t j = j0; j <= j1; ++j) {
        const std::int64_t c = edge + side * j;
        if (c < 0 || c >= nc || (c >= begin && c <= end) != inside) continue;
        const T* a = AScan<T>(x, main, c, gather);
        for (std::int64_t k = from; k < nd; ++k) lit_count += static_cast<double>(a[k]) > lit;
        samples += nd - from;
      }
      return samples > 0 ? static_cast<double>(lit_count) / static_cast<double>(samples) : -1.0;
    };
    bool judged = false, shadow = false;
    for (const int side : {-1, +1}) {
      const std::int64_t edge = side < 0 ? begin : end;
      const double k_edge = ws.surface[static_cast<std::size_t>(main * nc + edge)].k;
      const auto from = std::min<std::int64_t>(nd, static_cast<std::int64_t>(k_edge) + 2 * gap);
      if (nd - from < length) continue;
      const double outside =
          lit_share(edge, side, tip_margin + 1, tip_margin + beside, from, false);
      // Inside: the run's A-scans behind its rim's blur (side·j with j < 0 looks back in), or
      // the whole run where it is no wider than that blur.
      double inside = lit_share(edge, side, -(tip_margin + beside), -(tip_margin + 1), from, true);
      if (inside < 0.0) inside = lit_share(edge, side, -(end - begin), 0, from, true);
      if (outside < 0.0 || inside < 0.0) continue;
      judged = true;
      shadow = shadow || outside >= std::max(2.0 * inside, inside + 0.05);
    }
    if (judged && !shadow) {
      r.status = BScanToolStatus::kNoTool;
      r.reason = "the A-scans beside the surface are as dark beneath it: no shadow, no tool";
      return;
    }
  }
  constexpr std::int64_t kMinColumns = 5;
  if (main_count < kMinColumns) {
    r.status = BScanToolStatus::kTooFewPoints;
    r.reason = "the tool's surface spans fewer than 5 A-scans";
    return;
  }

  const auto run = [&](std::int64_t b) {
    return std::array<std::int64_t, 2>{ws.run_begin[static_cast<std::size_t>(b)],
                                       ws.run_end[static_cast<std::size_t>(b)]};
  };
  RunFit fit = FitRun(x, ws.surface, main, run(main)[0], run(main)[1], 0, 0, ws.u.data(),
                      ws.w.data(), ws.keep.data(), ws.scratch.data());
  if (!fit.ok) {
    r.status = BScanToolStatus::kTooFewPoints;
    r.reason = "no line through the tool's surface";
    return;
  }
  if (fit.begin_at_boundary && fit.end_at_boundary) {
    r.status = BScanToolStatus::kTipNotVisible;
    r.reason = "the shaft runs across the B-scan";
    return;
  }
  const double extent = static_cast<double>(fit.end - fit.begin) * dx;
  // A plane at an angle φ to the axis (seen from above) cuts the cylinder in an ellipse whose top
  // bends by sin²φ / r and spans 2r / sin φ; along the axis (φ = 0) the top is straight. From
  // φ = 15° on, the B-scan crosses the shaft and its end is no tip.
  constexpr double kSinCrossing = 0.25881904510252074;  // sin 15°
  if (extent < 2.0 * o.tool.shaft_radius / kSinCrossing &&
      std::abs(fit.curvature) * o.tool.shaft_radius > kSinCrossing * kSinCrossing) {
    r.status = BScanToolStatus::kTipNotVisible;
    r.reason = "the B-scan crosses the shaft";
    return;
  }
  int tip_side;
  if (fit.begin_at_boundary != fit.end_at_boundary) {
    tip_side = fit.begin_at_boundary ? +1 : -1;
  } else {
    // Neither end at the side: instruments reach in from above, so the deeper end is the tip.
    const double w_begin = fit.a + fit.slope * static_cast<double>(fit.begin) * dx;
    const double w_end = fit.a + fit.slope * static_cast<double>(fit.end) * dx;
    tip_side = w_end >= w_begin ? +1 : -1;
  }
  const auto refit = [&](std::int64_t b) {
    RunFit f = FitRun(x, ws.surface, b, run(b)[0], run(b)[1], tip_side, tip_margin, ws.u.data(),
                      ws.w.data(), ws.keep.data(), ws.scratch.data());
    if (!f.ok) {
      f = FitRun(x, ws.surface, b, run(b)[0], run(b)[1], 0, 0, ws.u.data(), ws.w.data(),
                 ws.keep.data(), ws.scratch.data());
    }
    return f;
  };
  fit = refit(main);
  const double rim_column = RimColumn<T>(x, main, fit, tip_side, tip_margin, ws.surface, gather);
  const RimPoint rim = Rim(x, fit, rim_column, tip_side, static_cast<double>(main));
  r.p_M_tip = rim.p_M_centre;
  r.z_M_tool = rim.z_M;
  r.tip_bscan = static_cast<int>(main);
  r.tip_column = rim_column;
  // The rim's gap of one A-scan along the B-scan is 1 / cos(slope angle) of it along the axis.
  r.tip_uncertainty = dx * std::sqrt(1.0 + fit.slope * fit.slope) / std::sqrt(12.0);

  // 5. Across a cluster: the cylinder through every B-scan's top, the tip where their rims
  // project onto its axis.
  if (nb >= 3) {
    ws.points.clear();
    ws.rim_s.clear();
    int with_run = 0;
    const std::int64_t reach = Samples(2.0 * o.tool.shaft_radius, dx, 1);
    for (std::int64_t b = 0; b < nb; ++b) {
      const auto [begin, end] = run(b);
      if (end - begin + 1 < kMinColumns || end < run(main)[0] - reach ||
          begin > run(main)[1] + reach) {
        continue;
      }
      ++with_run;
      for (std::int64_t c = begin; c <= end; ++c) {
        if (!tool_like(b, c)) continue;
        if (tip_side > 0 && c > end - tip_margin) continue;
        if (tip_side < 0 && c < begin + tip_margin) continue;
        ws.points.push_back(PointM(x, ws.surface[static_cast<std::size_t>(b * nc + c)].k,
                                   static_cast<double>(c), static_cast<double>(b)));
      }
    }
    if (with_run >= 3 && ws.points.size() >= 10) {
      const CylinderFit cylinder = FitCylinderOfKnownRadius(
          ws.points, r.p_M_tip - 0.5 * extent * r.z_M_tool, r.z_M_tool, o.tool.shaft_radius, 50);
      if (cylinder.converged && cylinder.rms_residual < std::max(3.0 * dd, 10e-6)) {
        Eigen::Vector3d z = cylinder.z_M_axis;
        if (z.dot(r.z_M_tool) < 0.0) z = -z;
        for (std::int64_t b = 0; b < nb; ++b) {
          const auto [begin, end] = run(b);
          if (end - begin + 1 < kMinColumns || end < run(main)[0] - reach ||
              begin > run(main)[1] + reach) {
            continue;
          }
          const RunFit f = refit(b);
          if (!f.ok || (tip_side > 0 ? f.end_at_boundary : f.begin_at_boundary)) continue;
          const double column = RimColumn<T>(x, b, f, tip_side, tip_margin, ws.surface, gather);
          const RimPoint p = Rim(x, f, column, tip_side, static_cast<double>(b));
          ws.rim_s.push_back((p.p_M_rim - cylinder.p_M_axis).dot(z));
        }
        if (!ws.rim_s.empty()) {
          std::nth_element(ws.rim_s.begin(),
                           ws.rim_s.begin() + static_cast<std::ptrdiff_t>(ws.rim_s.size() / 2),
                           ws.rim_s.end());
          const double s = ws.rim_s[ws.rim_s.size() / 2];
          // The main B-scan cuts the shaft, so its centerline lies within a radius of that
          // plane's estimate; a cylinder farther off has settled on something else.
          const Eigen::Vector3d p = cylinder.p_M_axis + s * z;
          if ((p - r.p_M_tip).norm() <= o.tool.shaft_radius) {
            r.p_M_tip = p;
            r.z_M_tool = z;
          }
        }
      }
    }
  }

  // 6. The retina beneath the tip, in the B-scan nearest it.
  const Eigen::Vector3d tip_index = x.volume->MToIndex(r.p_M_tip);
  r.tip_depth = tip_index[l.depth_axis] * dd;
  const auto bt = std::clamp<std::int64_t>(std::llround(tip_index[l.lateral_axes[1]]), 0, nb - 1);
  r.tip_bscan = static_cast<int>(bt);
  const double c_tip = tip_index[l.lateral_axes[0]];
  const std::int64_t margin = Samples(2.0 * o.tool.lateral_resolution, dx, 1) + 1;
  std::uint8_t* clear = ws.clear.data();
  // Clear of the tool: outside its run, any A-scan with a seed-bright shadowed surface (the
  // shaft where its run broke off), and the blur of their rims (A-scans in the shadow of its end
  // face beyond the rim show no retina and are left out by the ILM's test).
  std::fill(clear, clear + nc, std::uint8_t{1});
  for (std::int64_t c = 0; c < nc; ++c) {
    const internal::SurfaceSample& sc = ws.surface[static_cast<std::size_t>(bt * nc + c)];
    if (!tool_like(bt, c) || !(sc.amplitude >= levels.threshold)) continue;
    for (std::int64_t j = std::max<std::int64_t>(0, c - margin);
         j <= std::min<std::int64_t>(nc - 1, c + margin); ++j) {
      clear[j] = 0;
    }
  }
  {
    const auto [begin, end] = run(bt);
    for (std::int64_t j = std::max<std::int64_t>(0, begin - margin);
         j <= std::min<std::int64_t>(nc - 1, end + margin); ++j) {
      clear[j] = 0;
    }
  }
  if constexpr (std::is_same_v<T, std::uint8_t>) {
    if (x.db_per_unit != ws.lut8_db_per_unit) {
      for (int v = 0; v < 256; ++v) {
        ws.lut8[static_cast<std::size_t>(v)] =
            static_cast<float>(std::pow(10.0, 0.1 * v * x.db_per_unit));
      }
      ws.lut8_db_per_unit = x.db_per_unit;
    }
  } else if constexpr (std::is_same_v<T, std::uint16_t>) {
    if (x.db_per_unit != ws.lut16_db_per_unit) {
      for (int v = 0; v < 65536; ++v) {
        ws.lut16[static_cast<std::size_t>(v)] =
            static_cast<float>(std::pow(10.0, 0.1 * v * x.db_per_unit));
      }
      ws.lut16_db_per_unit = x.db_per_unit;
    }
  }
  const std::int64_t group = Samples(50e-6, dx, 1);
  const auto window = static_cast<std::int64_t>(std::floor(o.tissue_window / dx));
  const std::int64_t near = Samples(15e-6, dd, 2), far = Samples(60e-6, dd, near + 1);
  const std::int64_t dark = Samples(30e-6, dd, 2);
  const std::int64_t band = Samples(5e-6, dd, 1), beneath = Samples(10e-6, dd, 1);
  const std::int64_t span = Samples(40e-6, dd, beneath + 1);
  float* db = ws.db.data();
  float* prefix = ws.prefix.data();
  float* stretch = ws.stretch.data();
  float* minima = ws.minima.data();
  const auto mean = [&](std::int64_t a, std::int64_t b) {
    a = std::clamp<std::int64_t>(a, 0, nd);
    b = std::clamp<std::int64_t>(b, 0, nd);
    return b > a ? (prefix[b] - prefix[a]) / static_cast<float>(b - a) : 0.0f;
  };
  int positions = 0;
  const auto measure = [&](std::int64_t first) {
    const std::size_t i = static_cast<std::size_t>(positions);
    const std::size_t stride = static_cast<std::size_t>(o.max_rows) + 1;
    float* linear = ws.position_linear.data() + i * stride;
    Profile<T>(x, bt, first, group, clear, ws.lut8.data(), ws.lut16.data(), db, linear, gather);
    std::copy(db, db + nd, ws.position_db.data() + i * stride);
    prefix[0] = 0.0f;
    for (std::int64_t k = 0; k < nd; ++k) prefix[k + 1] = prefix[k] + db[k];
    // ILM: the first strong step from the dark vitreous to the retina's signal (the mean of the
    // `far` beneath: a speck or a floater's edge does not stay bright).
    const std::int64_t z_last = nd - far;
    float best = -std::numeric_limits<float>::infinity();
    for (std::int64_t z = dark; z <= z_last; ++z) {
      best = std::max(best, mean(z, z + far) - mean(z - dark, z));
    }
    double ilm = kNaN;
    std::int64_t z_ilm = -1;
    if (best >= 6.0f) {
      for (std::int64_t z = dark; z <= z_last; ++z) {
        float e = mean(z, z + far) - mean(z - dark, z);
        if (e < 0.5f * best) continue;
        while (z + 1 <= z_last) {
          const float e1 = mean(z + 1, z + 1 + far) - mean(z + 1 - dark, z + 1);
          if (e1 <= e) break;
          e = e1;
          ++z;
        }
        z_ilm = z;
        break;
      }
      // The bright side: the nerve-fibre layer just beneath the step.
      if (z_ilm >= 0) {
        ilm = HalfRise(linear, nd, z_ilm - near - dark, z_ilm - near, z_ilm + near,
                       z_ilm + 2 * near, z_ilm - near, z_ilm + near);
      }
    }
    ws.position_ilm_row[i] = std::isfinite(ilm) ? z_ilm : -1;
    ws.pos_u[i] = (static_cast<double>(first) + 0.5 * static_cast<double>(group - 1) - c_tip) * dx;
    ws.ilm[i] = ilm * dd;
    ws.keep_ilm[i] = std::isfinite(ilm) ? 1 : 0;
    ++positions;
  };
  // Groups of `group` clear A-scans walking outward from the tip on both sides, alternating.
  const auto centre = static_cast<std::int64_t>(std::llround(c_tip));
  std::array<std::int64_t, 2> next = {centre + 1, centre};
  std::array<bool, 2> open = {true, true};
  while (positions < kMaxPositions && (open[0] || open[1])) {
    for (int side = 0; side < 2 && positions < kMaxPositions; ++side) {
      if (!open[side]) continue;
      const std::int64_t dir = side == 0 ? +1 : -1;
      std::int64_t c = next[side];
      // Skip to the next clear A-scan.
      while (c >= 0 && c < nc && std::abs(c - centre) <= window && !clear[c]) c += dir;
      if (c < 0 || c >= nc || std::abs(c - centre) > window) {
        open[side] = false;
        continue;
      }
      std::int64_t first = dir > 0 ? c : c - group + 1;
      if (first < 0 || first + group > nc) {
        open[side] = false;
        continue;
      }
      bool all_clear = true;
      for (std::int64_t j = first; j < first + group; ++j) all_clear = all_clear && clear[j];
      next[side] = dir > 0 ? first + group : first - 1;
      if (all_clear) measure(first);
    }
  }
  // RPE: the retina's thickness varies slowly, so the profiles aligned on their ILM and averaged
  // show its layers with the speckle averaged out. Its inner boundary is the step into the
  // brightest thin band with no dark layer beneath (the RPE over the choroid; the ellipsoid zone
  // lies over the dark outer segments), its depth below the ILM the retina's thickness; each
  // position's RPE is its ILM plus that thickness.
  {
    const std::size_t stride = static_cast<std::size_t>(o.max_rows) + 1;
    const std::int64_t span_rows = Samples(700e-6, dd, 1);
    float* adb = ws.aligned_db.data();
    float* alin = ws.aligned_linear.data();
    std::int64_t length_rows = span_rows + dark + near;  // aligned rows: t = −(dark + near) …
    const std::int64_t t0 = dark + near;
    int used = 0;
    for (int i = 0; i < positions; ++i) {
      const std::int64_t z = ws.position_ilm_row[static_cast<std::size_t>(i)];
      if (z < 0) continue;
      length_rows = std::min(length_rows, nd - (z - t0));
    }
    std::fill(adb, adb + std::max<std::int64_t>(0, length_rows), 0.0f);
    std::fill(alin, alin + std::max<std::int64_t>(0, length_rows), 0.0f);
    for (int i = 0; i < positions; ++i) {
      const std::int64_t z = ws.position_ilm_row[static_cast<std::size_t>(i)];
      if (z < 0 || z - t0 < 0) continue;
      const float* pdb = ws.position_db.data() + static_cast<std::size_t>(i) * stride;
      const float* plin = ws.position_linear.data() + static_cast<std::size_t>(i) * stride;
      for (std::int64_t t = 0; t < length_rows; ++t) {
        adb[t] += pdb[z - t0 + t];
        alin[t] += plin[z - t0 + t];
      }
      ++used;
    }
    double thickness = kNaN;  // rows from the aligned ILM edge to the RPE's
    if (used > 0 && length_rows > t0 + Samples(100e-6, dd, 1)) {
      for (std::int64_t t = 0; t < length_rows; ++t) {
        adb[t] /= static_cast<float>(used);
        alin[t] /= static_cast<float>(used);
      }
      prefix[0] = 0.0f;
      for (std::int64_t k = 0; k < length_rows; ++k) prefix[k + 1] = prefix[k] + adb[k];
      const auto amean = [&](std::int64_t p, std::int64_t q) {
        p = std::clamp<std::int64_t>(p, 0, length_rows);
        q = std::clamp<std::int64_t>(q, 0, length_rows);
        return q > p ? (prefix[q] - prefix[p]) / static_cast<float>(q - p) : 0.0f;
      };
      const std::int64_t n2 = length_rows - beneath + 1;
      for (std::int64_t t = 0; t < n2; ++t) stretch[t] = amean(t, t + beneath);
      const auto win2 = static_cast<int>(span - beneath + 1);
      if (n2 >= win2) {
        SlidingMinimum(stretch, static_cast<int>(n2), win2, ws.block.data(), minima);
        const std::int64_t lo = t0 + Samples(60e-6, dd, 1);
        const std::int64_t hi = n2 - win2 - band - 1;
        float best_band = -std::numeric_limits<float>::infinity();
        std::int64_t t_rpe = -1;
        for (std::int64_t t = lo; t <= hi; ++t) {
          const float v = amean(t - band, t + band + 1) + minima[t + band + 1];
          if (v > best_band) {
            best_band = v;
            t_rpe = t;
          }
        }
        const double ilm_edge = HalfRise(alin, length_rows, t0 - near - dark, t0 - near, t0 + near,
                                         t0 + 2 * near, t0 - near, t0 + near);
        // The band's bright level: its own samples (it is thin); the dark: the outer segments
        // above it.
        const std::int64_t reach = Samples(10e-6, dd, 2);
        const std::int64_t top = t_rpe - band;  // the band's first row
        const double rpe_edge =
            t_rpe >= 0 ? HalfRise(alin, length_rows, top - reach - Samples(15e-6, dd, 2),
                                  top - reach, top, t_rpe + band + 1, top - reach, t_rpe)
                       : kNaN;
        thickness = rpe_edge - ilm_edge;
      }
    }
    // Each position's own step into the band, within a few samples of its ILM plus that
    // thickness (the thickness varies a little across the window).
    const std::int64_t reach = Samples(10e-6, dd, 2);
    for (int i = 0; i < positions; ++i) {
      const std::size_t j = static_cast<std::size_t>(i);
      ws.rpe[j] = kNaN;
      const std::int64_t z = ws.position_ilm_row[j];
      if (z >= 0 && std::isfinite(thickness)) {
        const float* plin = ws.position_linear.data() + j * stride;
        const auto guess = static_cast<std::int64_t>(std::llround(ws.ilm[j] / dd + thickness));
        const double own =
            HalfRise(plin, nd, guess - 2 * reach - Samples(15e-6, dd, 2), guess - 2 * reach,
                     guess + band, guess + 3 * band + 1, guess - reach, guess + reach);
        ws.rpe[j] = (std::isfinite(own) ? own : ws.ilm[j] / dd + thickness) * dd;
      }
      ws.keep_rpe[j] = std::isfinite(ws.rpe[j]) ? 1 : 0;
    }
  }
  // The lines through the nearest five positions where each surface was found (the positions
  // come nearest first): the fundus curves, and a line over the whole window would miss it at
  // the tip by the sagitta.
  constexpr int kNearest = 5;
  for (auto* keep : {&ws.keep_ilm, &ws.keep_rpe}) {
    int kept = 0;
    for (int i = 0; i < positions; ++i) {
      std::uint8_t& k = (*keep)[static_cast<std::size_t>(i)];
      if (k && ++kept > kNearest) k = 0;
    }
  }
  const double tolerance = std::max(2.0 * dd, 5e-6);
  double a = 0.0, slope = 0.0;
  int found = 0;
  for (int i = 0; i < positions; ++i) found += ws.keep_ilm[static_cast<std::size_t>(i)];
  if (found >= 2 && SmallRobustLine(ws.pos_u.data(), ws.ilm.data(), ws.keep_ilm.data(), positions,
                                    tolerance, &a, &slope)) {
    r.ilm_depth = a;
  }
  found = 0;
  for (int i = 0; i < positions; ++i) found += ws.keep_rpe[static_cast<std::size_t>(i)];
  if (found >= 2 && SmallRobustLine(ws.pos_u.data(), ws.rpe.data(), ws.keep_rpe.data(), positions,
                                    tolerance, &a, &slope)) {
    r.rpe_depth = a;
  }
  r.tip_to_ilm = r.ilm_depth - r.tip_depth;
  r.tip_to_rpe = r.rpe_depth - r.tip_depth;
  r.depth_fraction = (r.tip_depth - r.ilm_depth) / (r.rpe_depth - r.ilm_depth);
  r.status = BScanToolStatus::kOk;
  r.reason = "";
}

const BScanPerception& BScanPerceiver::Perceive(const Volume& bscans) {
  if (bscans.voxel_count() <= 0) throw std::invalid_argument("Perceive: the B-scans are empty");
  Context x;
  x.volume = &bscans;
  x.layout = internal::BScanLayout::Of(bscans);
  x.options = &options_;
  x.db_per_unit = internal::DecibelsPerUnit(bscans.type(), options_.tool.decibels_per_unit);
  const internal::BScanLayout& l = x.layout;
  if (l.rows > options_.max_rows || l.columns > options_.max_columns ||
      l.count > options_.max_bscans) {
    throw std::invalid_argument(
        "Perceive: B-scans of " + std::to_string(l.rows) + " samples × " +
        std::to_string(l.columns) + " A-scans × " + std::to_string(l.count) +
        " exceed the reserved " + std::to_string(options_.max_rows) + " × " +
        std::to_string(options_.max_columns) + " × " + std::to_string(options_.max_bscans));
  }
  if (l.rows < 16 || l.columns < 4) {
    throw std::invalid_argument("Perceive: B-scans of " + std::to_string(l.rows) + " samples × " +
                                std::to_string(l.columns) + " A-scans, expected at least 16 × 4");
  }
  result_ = BScanPerception{};
  switch (bscans.type()) {
    case VoxelType::kUInt8:
      Run<std::uint8_t>(x);
      break;
    case VoxelType::kUInt16:
      Run<std::uint16_t>(x);
      break;
    case VoxelType::kFloat32:
      Run<float>(x);
      break;
  }
  return result_;
}

}  // namespace sclera
