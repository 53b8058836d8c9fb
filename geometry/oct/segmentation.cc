#include "geometry/oct/segmentation.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cctype>
#include <cmath>
#include <exception>
#include <limits>
#include <memory>
#include <mutex>
#include <numbers>
#include <stdexcept>
#include <string>
#include <string_view>
#include <thread>

#include "geometry/oct/nrrd.h"
#include "geometry/oct/segmentation_bscan.h"
#include "geometry/oct/segmentation_graph.h"

namespace sclera {
namespace {

constexpr double kUm = 1e-6;
constexpr double kMm = 1e-3;
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
// Least mean signal above the black level on a surface's bright side in its own A-scan [dB]
// (under a tool's shadow there is only noise, ≈ 0–2 dB).
constexpr float kMinSignal = 5.0f;

// Which way intensity steps at a surface, going down the A-scan.
enum class Polarity { kDarkToBright, kBrightToDark };

// What the signal well past the bright side must look like: the cornea's stroma keeps a moderate
// signal (required), the pigmented iris extinguishes it (penalized by how much it outshines the
// noise, wherever the display shows the noise), and the lens' cortex shines
// on beneath the capsule wherever the scan is sensitive enough to show it (required where most
// of the B-scan's columns of the surface show it: a tool's surface or the iris over their
// shadows have nothing beneath, while on a faint scan the capsule alone is all there is).
enum class BodyRule { kNone, kRequire, kPenalize, kRequireWhereSeen };

// What a column's score measures: a step of intensity (an edge), or the brightness of a thin
// band (to find the brightest layer first and then its edge).
enum class ScoreKind { kEdge, kBrightBand };

// How one surface is scored and where it is searched. Windows are in image units [m]; scores
// and levels in dB above the black level.
struct Recipe {
  std::string_view label;
  ScoreKind score = ScoreKind::kEdge;
  bool output = true;  // false: a helper path others hang from (not returned)
  Polarity polarity = Polarity::kDarkToBright;
  double dark = 30 * kUm;  // mean of this much on the dark side of the edge
  double near = 10 * kUm;  // the bright side: the dimmest `near`-long stretch within `far` of
  double far = 40 * kUm;   // the edge (a thin specular line over its shadow fails this)
  BodyRule body = BodyRule::kNone;
  double body_begin = 0.0, body_end = 0.0, body_weight = 0.0;
  int reference = -1;  // recipe index of the surface the band hangs from; −1: the whole A-scan
  double band_min = 0.0, band_max = 0.0;  // band below the reference [m]
  bool interpolate_reference = true;      // bridge the reference's gaps (else: no band there)
  int exclusive_with = -1;  // a surface that cannot share a column with this one (iris ⟂ lens)
  bool yields = false;      // where both are found the other stays (else the stronger edge)
  // A layer across the pupil (the lens' capsule) does not end in open fluid: a run of its
  // columns with both ends there is removed (a tool's surface over the aqueous). Nor does it
  // step: of two runs that meet with a step the layer cannot make, the upper one is what lies
  // over it (a tool's surface, the iris at the pupil's margin) and is removed.
  bool spans = false;
  double max_slope = 1.0;   // image depth per lateral distance (relative to the reference's when
                            // flattened)
  bool flatten = false;     // search in rows relative to the reference (layers run parallel)
  double min_score = 10.0;  // [dB] a column's edge must beat this to count as present
  double min_level = 0.0;   // [dB] the bright side must reach this
  double max_dark = 1e9;    // [dB] the dark side must stay below this (clear fluid, not tissue)
  // A thin bright layer (a capsule) must outshine this much of what lies beyond it [m] (0: no
  // such rule): the score is at most twice its excess over that.
  double ridge = 0.0;
  // Half-width of a final check of faint surfaces: the unsmoothed scores at the path's rows in
  // the 2v + 1 columns around each column must average min_score (0: no check).
  int verify_halfwidth = 0;
};

std::vector<Recipe> Recipes(EyeKind kind) {
  std::vector<Recipe> r;
  if (kind == EyeKind::kPosterior) {
    // ILM: vitreous (noise) over the bright nerve-fibre layer.
    r.push_back({.label = "ilm",
                 .dark = 30 * kUm,
                 .near = 10 * kUm,
                 .far = 40 * kUm,
                 .max_slope = 1.0,
                 .min_score = 10.0});
    // The RPE band: the brightest thin layer of the outer retina with no dark layer beneath it
    // (RPE over choroid, where the ellipsoid zone lies over the dark outer segments).
    r.push_back({.label = "rpe_band",
                 .score = ScoreKind::kBrightBand,
                 .output = false,
                 .dark = 10 * kUm,
                 .near = 7 * kUm,
                 .far = 30 * kUm,
                 .reference = 0,
                 .band_min = 100 * kUm,
                 .band_max = 700 * kUm,
                 .max_slope = 0.2,
                 .flatten = true,
                 .min_score = 15.0});
    // RPE inner boundary: the dark outer segments over that band, searched just above its
    // centre (the ellipsoid zone's step lies ≥ 35 µm higher).
    r.push_back({.label = "rpe",
                 .dark = 10 * kUm,
                 .near = 5 * kUm,
                 .far = 15 * kUm,
                 .reference = 1,
                 .band_min = -25 * kUm,
                 .band_max = 3 * kUm,
                 .max_slope = 0.2,
                 .flatten = true,
                 .min_score = 3.0});
    return r;
  }
  // 0 cornea_anterior: air over the epithelium, then the stroma's signal for ≥ 0.6 mm. Noise
  // alone scores ≲ 2.5 dB here (its mean is ≤ 1.6 dB above a black level at or above its median,
  // and the bright side is at most 1.5 × the 350 µm body's mean), so 5 dB is a cornea even on a
  // faint display (a 40 dB scanner under a high gamma shows the stroma 5–8 dB above black).
  r.push_back({.label = "cornea_anterior",
               .dark = 60 * kUm,
               .near = 20 * kUm,
               .far = 80 * kUm,
               .body = BodyRule::kRequire,
               .body_begin = 250 * kUm,
               .body_end = 600 * kUm,
               .body_weight = 1.5,
               .max_slope = 2.5,
               .min_score = 5.0});
  // 1 cornea_posterior: endothelium and stroma over the aqueous — the lower end of the stroma that
  // begins at the front, so the 100–300 µm above the edge are stroma (the iris' or the capsule's
  // lower edges have the aqueous above them); as faint as the front may be.
  r.push_back({.label = "cornea_posterior",
               .polarity = Polarity::kBrightToDark,
               .dark = 80 * kUm,
               .near = 20 * kUm,
               .far = 40 * kUm,
               .body = BodyRule::kRequire,
               .body_begin = 100 * kUm,
               .body_end = 300 * kUm,
               .body_weight = 1.5,
               .reference = 0,
               .band_min = 300 * kUm,
               .band_max = 3 * kMm,
               .max_slope = 2.5,
               .min_score = 5.0});
  // 2 iris_anterior: aqueous over a bright band whose signal is gone 0.4 mm below.
  r.push_back({.label = "iris_anterior",
               .dark = 40 * kUm,
               .near = 20 * kUm,
               .far = 80 * kUm,
               .body = BodyRule::kPenalize,
               .body_begin = 400 * kUm,
               .body_end = 900 * kUm,
               .body_weight = 4.0,
               .reference = 1,
               .band_min = 20 * kUm,
               .band_max = 6 * kMm,
               .interpolate_reference = false,
               .max_slope = 2.5,
               .min_score = 10.0});
  // 3 iris_posterior: a clear bright-to-dark step at the iris' back — only where the iris has
  // not extinguished the beam before it (min_level); searched only under a found iris.
  r.push_back({.label = "iris_posterior",
               .polarity = Polarity::kBrightToDark,
               .dark = 60 * kUm,
               .near = 20 * kUm,
               .far = 60 * kUm,
               .reference = 2,
               .band_min = 100 * kUm,
               .band_max = 1 * kMm,
               .interpolate_reference = false,
               .max_slope = 0.6,
               .flatten = true,
               .min_score = 8.0,
               .min_level = 15.0});
  // 4 lens_anterior: aqueous over the capsule (its bright side is the capsule alone), the cortex
  // beneath where the B-scan shows it. Where the iris claims the same A-scan the iris stays. The
  // lens is seen through the pupil, where the chamber is over a millimetre deep (≈ 2.1 mm at its
  // centre, ≈ 1.5 mm at a dilated pupil's margin in a shallow chamber): it is searched from 1 mm
  // below the cornea's back (the iris' root at the chamber's angle, just below it, is no capsule,
  // nor is a tool within a millimetre of the cornea, its shaft's end an arc over its shadow).
  r.push_back({.label = "lens_anterior",
               .dark = 40 * kUm,
               .near = 20 * kUm,
               .far = 20 * kUm,
               .body = BodyRule::kRequireWhereSeen,
               .body_begin = 400 * kUm,
               .body_end = 900 * kUm,
               .reference = 1,
               .band_min = 1 * kMm,
               .band_max = 6 * kMm,
               .exclusive_with = 2,
               .yields = true,
               .spans = true,
               .max_slope = 2.5,
               .min_score = 8.0});
  // 5 lens_posterior: the posterior capsule over the vitreous, deep in the lens where the
  // cortex above it may have faded into the noise: the bright side is the capsule alone, which
  // must outshine the cortex above it (the nucleus' lower border does not), and the vitreous
  // beneath must be as dark as clear fluid (the cortex' speckle is not).
  r.push_back({.label = "lens_posterior",
               .polarity = Polarity::kBrightToDark,
               .dark = 200 * kUm,
               .near = 15 * kUm,
               .far = 15 * kUm,
               .reference = 4,
               .band_min = 3 * kMm,
               .band_max = 20 * kMm,
               .interpolate_reference = false,
               .max_slope = 2.5,
               .min_score = 8.0,
               .max_dark = 3.0,
               .ridge = 60 * kUm,
               .verify_halfwidth = 2});
  return r;
}

// Processing order: a surface after its reference and after the one it excludes.
std::vector<int> ProcessingOrder(const std::vector<Recipe>& recipes) {
  std::vector<int> order;
  std::vector<bool> done(recipes.size(), false);
  while (order.size() < recipes.size()) {
    const std::size_t before = order.size();
    for (std::size_t i = 0; i < recipes.size(); ++i) {
      const Recipe& r = recipes[i];
      if (done[i]) continue;
      if (r.reference >= 0 && !done[r.reference]) continue;
      if (r.exclusive_with >= 0 && !done[r.exclusive_with]) continue;
      // A surface hanging from one that others exclude waits for the exclusion to settle.
      bool waits = false;
      for (std::size_t j = 0; j < recipes.size(); ++j) {
        if (!done[j] && recipes[j].exclusive_with == r.reference && r.reference >= 0) waits = true;
      }
      if (waits) continue;
      done[i] = true;
      order.push_back(static_cast<int>(i));
      break;
    }
    if (order.size() == before) throw std::logic_error("segmentation recipes depend on each other");
  }
  return order;
}

// A recipe's windows in rows.
struct RowWindows {
  int dark = 1, near = 1, far = 2, body_begin = 0, body_end = 0;
  int band_min = 0, band_max = 0;
  int ridge = 0;
  int max_jump = 1;
  int box_halfwidth = 0;  // lateral half-width of the unsteered average [columns]
};

int Rows(double length, double spacing, int at_least) {
  return std::max(at_least, static_cast<int>(std::lround(length / spacing)));
}

// Segments B-scans one at a time; one per thread (holds the scratch images). With a coarse
// factor f > 1 the chain of surfaces is first found on the B-scan averaged over f rows, then each
// surface again at full resolution within ±2f rows of where the coarse pass put it.
class BScanSegmenter {
 public:
  BScanSegmenter(const std::vector<Recipe>& recipes, const internal::BScanLayout& layout,
                 const SegmentationOptions& options, int coarse_factor, float noise)
      : recipes_(recipes),
        order_(ProcessingOrder(recipes)),
        rows_(static_cast<int>(layout.rows)),
        columns_(static_cast<int>(layout.columns)),
        lateral_halfwidth_(std::max(
            0, static_cast<int>(std::lround(options.lateral_smoothing / layout.column_spacing)))),
        factor_(coarse_factor),
        noise_(noise) {
    const double dd = layout.row_spacing, dx = layout.column_spacing;
    for (const Recipe& r : recipes_) {
      RowWindows w;
      w.dark = Rows(r.dark, dd, 1);
      w.near = Rows(r.near, dd, 1);
      w.far = std::max(w.near, Rows(r.far, dd, 1));
      w.body_begin = Rows(r.body_begin, dd, 0);
      w.body_end = std::max(w.body_begin + 1, Rows(r.body_end, dd, 1));
      w.ridge = r.ridge > 0.0 ? Rows(r.ridge, dd, 1) : 0;
      w.band_min = static_cast<int>(std::ceil(r.band_min / dd));
      w.band_max = static_cast<int>(std::floor(r.band_max / dd));
      const double rows_per_column = r.max_slope * dx / dd;
      w.max_jump = std::max(1, static_cast<int>(std::ceil(rows_per_column)));
      // Unsteered lateral averaging smears a sloping edge over slope × width rows: keep that
      // within 2 rows at the steepest slope expected.
      w.box_halfwidth =
          std::clamp(static_cast<int>(std::floor(2.0 / rows_per_column)), 0, lateral_halfwidth_);
      windows_.push_back(w);
    }
    // Jump cost: 1.5 dB per unit of slope (image depth per lateral distance).
    jump_penalty_ = 1.5 * dd / dx;
    // The edge fit's half-width: ±2σ of the intensity point-spread function (the amplitude
    // PSF's σ / √2), at least one row; the step is looked for within 8 µm of the path.
    const double sigma = options.axial_resolution / (2.0 * std::sqrt(2.0 * std::log(2.0)));
    fit_halfwidth_ = std::max(1, static_cast<int>(std::ceil(2.0 * sigma / std::sqrt(2.0) / dd)));
    search_halfwidth_ = std::max(1, static_cast<int>(std::ceil(8 * kUm / dd)));
    refine_halfwidth_ = std::max(1, lateral_halfwidth_);
    reach_columns_[0] = std::max(1, static_cast<int>(std::lround(75 * kUm / dx)));
    reach_columns_[1] = std::max(reach_columns_[0], static_cast<int>(std::lround(125 * kUm / dx)));
    inverse_.resize(static_cast<std::size_t>(rows_) + 1);
    inverse_[0] = 0.0f;
    for (int k = 1; k <= rows_; ++k) inverse_[k] = 1.0f / static_cast<float>(k);
    if (factor_ > 1) {
      internal::BScanLayout coarse = layout;
      coarse.rows = (layout.rows + factor_ - 1) / factor_;
      coarse.row_spacing = layout.row_spacing * factor_;
      coarse_ = std::make_unique<BScanSegmenter>(recipes, coarse, options, 1, noise);
    }
  }

  // Fills rows[s][x] (fractional row of surface s in column x, NaN where absent).
  void Run(const Eigen::MatrixXf& db, std::vector<std::vector<float>>* rows) {
    PrefixSums(db);
    const std::size_t n = recipes_.size();
    rows->assign(n, std::vector<float>(static_cast<std::size_t>(columns_), kNaN));
    strength_.assign(n, std::vector<float>(static_cast<std::size_t>(columns_), kNaN));
    if (!coarse_) {
      for (const int s : order_) Find(db, s, rows);
      return;
    }
    coarse_db_.resize(coarse_->rows_, columns_);
    for (int c = 0; c < coarse_->rows_; ++c) {
      const int a = c * factor_, b = std::min(rows_, a + factor_);
      coarse_db_.row(c) = db.middleRows(a, b - a).colwise().mean();
    }
    coarse_->Run(coarse_db_, &guides_);
    const float f = static_cast<float>(factor_);
    for (const int s : order_) {
      // Coarse row u (an average of fine rows u·f … u·f + f − 1) is fine row u·f + (f − 1)/2.
      for (float& v : guides_[s]) v = v * f + 0.5f * (f - 1.0f);
      FindNear(db, s, guides_[s], rows);
    }
  }

 private:
  // Mean of column x of an image's prefix sums over rows [a, b), clipped to the A-scan; 0 when
  // nothing of it is inside (beyond the scan there is no signal).
  [[nodiscard]] float Mean(const Eigen::MatrixXf& prefix, int x, int a, int b) const {
    a = std::clamp(a, 0, rows_);
    b = std::clamp(b, 0, rows_);
    if (b <= a) return 0.0f;
    return (prefix(b, x) - prefix(a, x)) / static_cast<float>(b - a);
  }

  // Scores of rows z0 … z1 of column x into out[0 … z1 − z0] [dB]: for an edge between rows
  // z − 1 and z, bright side − dark side, where the bright side is the dimmest `near`-long
  // stretch within `far` of the edge (a bright side must stay bright: a thin specular line or a
  // thin bright layer over a dark one fails), with the body, level and darkness rules; for a
  // bright band centred on row z, its mean over ±near plus the dimmest `dark`-long stretch of
  // the `far` beneath it (a bright band over a dark one scores low). NaN: cannot be there.
  void ScoreColumn(const Eigen::MatrixXf& prefix, int s, int x, int z0, int z1, float* out) {
    const Recipe& r = recipes_[s];
    const RowWindows& w = windows_[s];
    const int n = z1 - z0 + 1;
    if (n <= 0) return;
    // Mean over rows [a, b) of this column, clipped to the A-scan (0 when nothing is inside).
    const float* column = prefix.col(x).data();
    const float* inverse = inverse_.data();
    const int rows = rows_;
    const auto mean = [column, inverse, rows](int a, int b) {
      a = std::clamp(a, 0, rows);
      b = std::clamp(b, 0, rows);
      return b > a ? (column[b] - column[a]) * inverse[b - a] : 0.0f;
    };
    // The stretch means m(t) = mean(t, t + len) for t in [z0 + a, z1 + a + span], and the
    // minimum of m over [z + a, z + a + span] for each z.
    int a, len, span;
    if (r.score == ScoreKind::kBrightBand) {
      a = w.near + 1;
      len = w.dark;
      span = std::max(0, w.far - w.dark);
    } else if (r.polarity == Polarity::kDarkToBright) {
      a = 0;
      len = w.near;
      span = w.far - w.near;
    } else {
      a = -w.far;
      len = w.near;
      span = w.far - w.near;
    }
    const int count = n + span;
    if (static_cast<int>(stretch_.size()) < count) stretch_.resize(static_cast<std::size_t>(count));
    if (static_cast<int>(minima_.size()) < n) minima_.resize(static_cast<std::size_t>(n));
    for (int i = 0; i < count; ++i) stretch_[i] = mean(z0 + a + i, z0 + a + i + len);
    SlidingMinimum(stretch_.data(), count, span + 1, minima_.data());
    const auto weight = static_cast<float>(r.body_weight);
    const auto min_level = static_cast<float>(r.min_level);
    const auto max_dark = static_cast<float>(r.max_dark);
    const bool down = r.polarity == Polarity::kDarkToBright;
    for (int i = 0; i < n; ++i) {
      const int z = z0 + i;
      if (r.score == ScoreKind::kBrightBand) {
        out[i] = mean(z - w.near, z + w.near + 1) + minima_[i];
        continue;
      }
      // The dark side must lie at least half inside the A-scan (else the edge may be the
      // image's own).
      const int dark_inside = down ? std::min(z, w.dark) : std::min(rows_ - z, w.dark);
      if (2 * dark_inside < w.dark || dark_inside < 1) {
        out[i] = kNaN;
        continue;
      }
      float bright = minima_[i], body = 0.0f;
      const float dark = down ? mean(z - w.dark, z) : mean(z, z + w.dark);
      if (r.body == BodyRule::kRequire || r.body == BodyRule::kPenalize) {
        body =
            down ? mean(z + w.body_begin, z + w.body_end) : mean(z - w.body_end, z - w.body_begin);
      }
      if (r.body == BodyRule::kRequire) bright = std::min(bright, weight * body);
      float e = bright - dark;
      // Penalized by the body's excess over the noise (as far as the body lies in the A-scan).
      if (r.body == BodyRule::kPenalize) e -= weight * std::max(0.0f, body - noise_);
      if (min_level > 0.0f) e = std::min(e, bright - min_level);
      if (dark > max_dark) e -= 4.0f * (dark - max_dark);
      if (w.ridge > 0) {
        const float layer = down ? mean(z, z + w.near) : mean(z - w.near, z);
        const float beyond =
            down ? mean(z + w.near, z + w.near + w.ridge) : mean(z - w.near - w.ridge, z - w.near);
        e = std::min(e, 2.0f * (layer - beyond));
      }
      out[i] = e;
    }
  }

  [[nodiscard]] float Score(const Eigen::MatrixXf& prefix, int s, int x, int z) {
    float e = kNaN;
    ScoreColumn(prefix, s, x, z, z, &e);
    return e;
  }

  // out[i] = min(v[i], …, v[i + window − 1]) for i in [0, n − window]: directly for short
  // windows, else by a monotone queue.
  void SlidingMinimum(const float* v, int n, int window, float* out) {
    if (window <= 8) {
      std::copy(v, v + (n - window + 1), out);
      for (int k = 1; k < window; ++k) {
        for (int i = 0; i + window <= n; ++i) out[i] = std::min(out[i], v[i + k]);
      }
      return;
    }
    if (static_cast<int>(queue_.size()) < n) queue_.resize(static_cast<std::size_t>(n));
    int head = 0, tail = 0;
    for (int i = 0; i < n; ++i) {
      while (tail > head && v[queue_[tail - 1]] >= v[i]) --tail;
      queue_[tail++] = i;
      const int start = i - window + 1;
      if (start < 0) continue;
      while (queue_[head] < start) ++head;
      out[start] = v[queue_[head]];
    }
  }

  // Mean of column x alone over the bright side's reach of recipe s at row z [dB].
  [[nodiscard]] float BrightLevel(int s, int x, int z) const {
    const RowWindows& w = windows_[s];
    if (recipes_[s].score == ScoreKind::kBrightBand) {
      return Mean(raw_prefix_, x, z - w.near, z + w.near + 1);
    }
    return recipes_[s].polarity == Polarity::kDarkToBright ? Mean(raw_prefix_, x, z, z + w.far)
                                                           : Mean(raw_prefix_, x, z - w.far, z);
  }

  void PrefixSums(const Eigen::MatrixXf& db) {
    raw_prefix_.resize(rows_ + 1, columns_);
    box_prefix_.resize(rows_ + 1, columns_);
    for (int x = 0; x < columns_; ++x) {
      float sum = 0.0f;
      raw_prefix_(0, x) = 0.0f;
      for (int z = 0; z < rows_; ++z) raw_prefix_(z + 1, x) = sum += db(z, x);
    }
    box_halfwidth_ = -1;
  }

  // Lateral box average of the prefix sums = prefix sums of the laterally averaged image.
  void BoxPrefixSums(int h) {
    if (h == box_halfwidth_) return;
    box_halfwidth_ = h;
    for (int x = 0; x < columns_; ++x) {
      const int a = std::max(0, x - h), b = std::min(columns_ - 1, x + h);
      box_prefix_.col(x) =
          raw_prefix_.middleCols(a, b - a + 1).rowwise().sum() / static_cast<float>(b - a + 1);
    }
  }

  // Prefix sums of the image averaged laterally along a guide surface (fractional rows, NaN
  // where absent): neighbour x' of column x is shifted by guide(x') − guide(x) rows, so that
  // layers parallel to the guide stay sharp however steep they run.
  void SteeredPrefixSums(const Eigen::MatrixXf& db, const std::vector<float>& guide) {
    steered_prefix_.resize(rows_ + 1, columns_);
    const int h = lateral_halfwidth_;
    column_.resize(rows_);
    for (int x = 0; x < columns_; ++x) {
      column_.setZero();
      int count = 0;
      for (int i = std::max(0, x - h); i <= std::min(columns_ - 1, x + h); ++i) {
        const int shift = std::isnan(guide[i]) || std::isnan(guide[x])
                              ? 0
                              : static_cast<int>(std::lround(guide[i] - guide[x]));
        if (std::abs(shift) >= rows_) continue;
        // Row z of column x takes row z + shift of column i (clamped at the A-scan's ends).
        const int lo = std::max(0, -shift), hi = std::min(rows_, rows_ - shift);
        column_.segment(lo, hi - lo) += db.col(i).segment(lo + shift, hi - lo);
        if (lo > 0) column_.head(lo).array() += db(0, i);
        if (hi < rows_) column_.tail(rows_ - hi).array() += db(rows_ - 1, i);
        ++count;
      }
      float sum = 0.0f;
      steered_prefix_(0, x) = 0.0f;
      const float scale = 1.0f / static_cast<float>(count);
      for (int z = 0; z < rows_; ++z) steered_prefix_(z + 1, x) = sum += column_[z] * scale;
    }
  }

  // The reference surface's rows per column, bridged across gaps when the recipe allows.
  [[nodiscard]] std::vector<float> ReferenceRows(
      const Recipe& r, const std::vector<std::vector<float>>& rows) const {
    std::vector<float> ref = rows[r.reference];
    if (!r.interpolate_reference) return ref;
    // Beyond its ends the reference is extended along its slope there (a layer that leaves the
    // image keeps going), measured over up to 8 columns.
    const auto extend = [&](int from, int step) {
      int other = from;
      for (int i = from + step, n = 0; i >= 0 && i < columns_ && n < 8; i += step, ++n) {
        if (!std::isnan(ref[i])) other = i;
      }
      const float slope =
          other == from ? 0.0f : (ref[other] - ref[from]) / static_cast<float>(other - from);
      for (int i = from - step; i >= 0 && i < columns_; i -= step) {
        ref[i] = ref[from] + slope * static_cast<float>(i - from);
      }
    };
    int last = -1;
    for (int x = 0; x < columns_; ++x) {
      if (std::isnan(ref[x])) continue;
      if (last < 0) {
        extend(x, +1);
      } else {
        for (int i = last + 1; i < x; ++i) {
          const float t = static_cast<float>(i - last) / static_cast<float>(x - last);
          ref[i] = (1.0f - t) * ref[last] + t * ref[x];
        }
      }
      last = x;
    }
    if (last >= 0) extend(last, -1);
    return ref;
  }

  // The reference's row per column (an edge at z − ½ counts as row z; a band's centre as its
  // row), or nothing; bands hang from it.
  void Anchors(const Recipe& r, const std::vector<std::vector<float>>& rows) {
    anchor_.assign(static_cast<std::size_t>(columns_), 0);
    has_anchor_.assign(static_cast<std::size_t>(columns_), r.reference < 0);
    if (r.reference < 0) return;
    ref_ = ReferenceRows(r, rows);
    const float half = recipes_[r.reference].score == ScoreKind::kEdge ? 0.5f : 0.0f;
    for (int x = 0; x < columns_; ++x) {
      if (std::isnan(ref_[x])) continue;
      anchor_[x] = static_cast<int>(std::lround(ref_[x] + half));
      has_anchor_[x] = true;
    }
  }

  [[nodiscard]] PathSearchOptions Search(int s) const {
    PathSearchOptions search;
    search.max_jump = windows_[s].max_jump;
    search.jump_penalty = jump_penalty_;
    search.absent_reward = recipes_[s].min_score;
    search.restart_penalty = 3.0 * recipes_[s].min_score;
    return search;
  }

  // Searches surface s in its band over the whole B-scan.
  void Find(const Eigen::MatrixXf& db, int s, std::vector<std::vector<float>>* rows) {
    const Recipe& r = recipes_[s];
    const RowWindows& w = windows_[s];
    Anchors(r, *rows);
    const Eigen::MatrixXf* prefix = &box_prefix_;
    if (r.flatten) {
      SteeredPrefixSums(db, ref_);
      prefix = &steered_prefix_;
    } else {
      BoxPrefixSums(w.box_halfwidth);
    }
    std::vector<int> path;
    if (r.flatten) {
      // Rows relative to the reference (the B-scan flattened to it): smoothness then bounds the
      // change of the distance to the reference, not of the depth.
      const int depth = w.band_max - w.band_min + 1;
      score_.resize(depth, columns_);
      ColumnBand band = ColumnBand::Full(depth, columns_);
      for (int x = 0; x < columns_; ++x) {
        if (!has_anchor_[x]) {
          band.hi[x] = -1;
          continue;
        }
        // Rows of the band inside the A-scan, scored in one pass; the rest cannot hold it.
        const int first = anchor_[x] + w.band_min;
        const int k0 = std::clamp(-first, 0, depth), k1 = std::clamp(rows_ - first, 0, depth);
        score_.col(x).head(k0).setConstant(kNaN);
        score_.col(x).segment(k1, depth - k1).setConstant(kNaN);
        ScoreColumn(*prefix, s, x, first + k0, first + k1 - 1, score_.col(x).data() + k0);
      }
      path = FindBestPath(score_, band, Search(s), &search_ws_);
      for (int x = 0; x < columns_; ++x) {
        if (path[x] == kAbsentRow) continue;
        path[x] += anchor_[x] + w.band_min;
        if (path[x] < 0 || path[x] >= rows_) path[x] = kAbsentRow;
      }
    } else {
      ColumnBand band = ColumnBand::Full(rows_, columns_);
      for (int x = 0; x < columns_; ++x) {
        if (!has_anchor_[x]) {
          band.hi[x] = -1;
        } else if (r.reference >= 0) {
          band.lo[x] = std::clamp(anchor_[x] + w.band_min, 0, rows_);
          band.hi[x] = std::min(rows_ - 1, anchor_[x] + w.band_max);
        }
      }
      score_.resize(rows_, columns_);
      for (int x = 0; x < columns_; ++x) {
        ScoreColumn(*prefix, s, x, band.lo[x], band.hi[x], score_.col(x).data() + band.lo[x]);
      }
      path = FindBestPath(score_, band, Search(s), &search_ws_);
    }
    Accept(db, s, path, r.flatten ? rows_ : w.max_jump, *prefix, rows);
  }

  // Searches surface s within ±2f rows of its coarse position `guide` (and within its band),
  // flattened to its reference as the full search is.
  void FindNear(const Eigen::MatrixXf& db, int s, const std::vector<float>& guide,
                std::vector<std::vector<float>>* rows) {
    const Recipe& r = recipes_[s];
    const RowWindows& w = windows_[s];
    Anchors(r, *rows);
    const float half = r.score == ScoreKind::kEdge ? 0.5f : 0.0f;
    const int reach = std::max(2, 2 * factor_);
    // Row z of column x is row z − offset[x] of the searched matrix.
    std::vector<int> offset(static_cast<std::size_t>(columns_), 0);
    const int depth = r.flatten ? w.band_max - w.band_min + 1 : rows_;
    ColumnBand band = ColumnBand::Full(depth, columns_);
    for (int x = 0; x < columns_; ++x) {
      band.hi[x] = -1;
      if (std::isnan(guide[x]) || !has_anchor_[x]) continue;
      const int g = static_cast<int>(std::lround(guide[x] + half));
      int lo = std::max(0, g - reach), hi = std::min(rows_ - 1, g + reach);
      if (r.reference >= 0) {
        lo = std::max(lo, anchor_[x] + w.band_min);
        hi = std::min(hi, anchor_[x] + w.band_max);
      }
      if (r.flatten) offset[x] = anchor_[x] + w.band_min;
      band.lo[x] = lo - offset[x];
      band.hi[x] = hi - offset[x];
    }
    // The same lateral averaging as the full search (the coarse guide is too rough to steer by).
    const Eigen::MatrixXf* prefix = &box_prefix_;
    if (r.flatten) {
      SteeredPrefixSums(db, ref_);
      prefix = &steered_prefix_;
    } else {
      BoxPrefixSums(w.box_halfwidth);
    }
    score_.resize(depth, columns_);
    for (int x = 0; x < columns_; ++x) {
      if (band.hi[x] < band.lo[x]) continue;
      ScoreColumn(*prefix, s, x, band.lo[x] + offset[x], band.hi[x] + offset[x],
                  score_.col(x).data() + band.lo[x]);
    }
    std::vector<int> path = FindBestPath(score_, band, Search(s), &search_ws_);
    for (int x = 0; x < columns_; ++x) {
      if (path[x] != kAbsentRow) path[x] += offset[x];
    }
    Accept(db, s, path, r.flatten ? rows_ : w.max_jump, *prefix, rows);
  }

  // Turns a path into surface s's rows: checks each column's own signal, places the edge to a
  // fraction of a row, and settles columns claimed by a surface it excludes.
  void Accept(const Eigen::MatrixXf& db, int s, const std::vector<int>& path, int max_jump,
              const Eigen::MatrixXf& prefix, std::vector<std::vector<float>>* rows) {
    const Recipe& r = recipes_[s];
    std::vector<float>& out = (*rows)[s];
    std::vector<float>& strength = strength_[s];
    for (int x = 0; x < columns_; ++x) {
      if (path[x] == kAbsentRow) continue;
      // The column's own signal on the bright side: a lateral average must not carry a surface
      // into a shadow, where only noise is left.
      if (BrightLevel(s, x, path[x]) < kMinSignal) continue;
      if (r.verify_halfwidth > 0) {
        float sum = 0.0f;
        int count = 0;
        for (int i = std::max(0, x - r.verify_halfwidth);
             i <= std::min(columns_ - 1, x + r.verify_halfwidth); ++i) {
          if (path[i] == kAbsentRow) continue;
          const float e = Score(raw_prefix_, s, i, path[i]);
          if (std::isnan(e)) continue;
          sum += e;
          ++count;
        }
        if (count == 0 || sum < static_cast<float>(r.min_score) * static_cast<float>(count)) {
          continue;
        }
      }
      // A band's row is its centre; an edge's is placed to a fraction of a row. Either way the
      // value is the position of what was found (an edge between rows z − 1 and z sits at z − ½).
      out[x] = r.score == ScoreKind::kBrightBand ? static_cast<float>(path[x])
                                                 : Refine(db, r.polarity, path, x, max_jump);
      strength[x] = Score(prefix, s, x, path[x]);
    }
    if (r.exclusive_with >= 0) {
      std::vector<float>& other = (*rows)[r.exclusive_with];
      const std::vector<float>& other_strength = strength_[r.exclusive_with];
      for (int x = 0; x < columns_; ++x) {
        if (std::isnan(out[x]) || std::isnan(other[x])) continue;
        const bool keep = r.yields ? false : strength[x] > other_strength[x];
        if (keep) {
          other[x] = kNaN;
        } else {
          out[x] = kNaN;
        }
      }
    }
    // After the iris has taken its columns: among the capsule's own, the cortex decides.
    if (r.body == BodyRule::kRequireWhereSeen) RequireBodyWhereSeen(s, path, &out);
    if (r.spans) {
      KeepLowerRuns(s, &out);
      RemoveFloatingRuns(s, &out);
    }
  }

  // Whether the A-scans beside column `end` (toward `step`) show open fluid where surface s would
  // go on at `row`: 75–125 µm away (at least one A-scan; nearer, a tool's bright return spreads
  // through the lateral point-spread function), none shows signal at that depth nor anything
  // bright above it below the reference's band (an occluder: the iris, a tool, under which the
  // layer goes on unseen) — signal being kMinSignal above the fluid over the end (its haze
  // included).
  [[nodiscard]] bool OpenFluidBeside(int s, int end, int step, float row) const {
    const RowWindows& w = windows_[s];
    const int z = static_cast<int>(std::lround(row));
    const float signal = Mean(raw_prefix_, end, z - w.dark, z) + kMinSignal;
    for (int n = reach_columns_[0]; n <= reach_columns_[1]; ++n) {
      const int c = end + step * n;
      if (c < 0 || c >= columns_) return false;  // the layer leaves the field
      if (Mean(raw_prefix_, c, z - w.near, z + w.near) >= signal) return false;
      const int top = has_anchor_[c] ? anchor_[c] + w.band_min : 0;
      for (int k = top; k + w.near <= z - w.dark; ++k) {
        if (Mean(raw_prefix_, c, k, k + w.near) >= signal) return false;
      }
    }
    return true;
  }

  // Where most of surface s's columns show signal well beneath it (the lens' cortex), those that
  // show none are something else (a tool's surface, the iris over their shadows): removed. Each
  // column by its own signal (a lateral average would carry the cortex into the iris' shadow
  // at the pupil's margin).
  void RequireBodyWhereSeen(int s, const std::vector<int>& path, std::vector<float>* out) {
    const RowWindows& w = windows_[s];
    body_seen_.assign(static_cast<std::size_t>(columns_), false);
    int found = 0, seen = 0;
    for (int x = 0; x < columns_; ++x) {
      if (std::isnan((*out)[x])) continue;
      const int z = path[x];
      body_seen_[x] = Mean(raw_prefix_, x, z + w.body_begin, z + w.body_end) >= kMinSignal;
      ++found;
      seen += body_seen_[x];
    }
    if (2 * seen < found) return;
    for (int x = 0; x < columns_; ++x) {
      if (!body_seen_[x]) (*out)[x] = kNaN;
    }
  }

  // The runs of surface s's columns: contiguous columns without a step the surface cannot make
  // (more than its largest slope allows, and a row).
  void Runs(int s, const std::vector<float>& rows) {
    const auto step = static_cast<float>(windows_[s].max_jump + 1);
    runs_.clear();
    for (int x = 0; x < columns_;) {
      if (std::isnan(rows[x])) {
        ++x;
        continue;
      }
      const int a = x++;
      while (x < columns_ && !std::isnan(rows[x]) && std::abs(rows[x] - rows[x - 1]) <= step) ++x;
      runs_.push_back({a, x - 1});
    }
  }

  // Of two runs of surface s's columns that meet with a step it cannot make, removes the upper
  // one, until none are left.
  void KeepLowerRuns(int s, std::vector<float>* out) {
    const RowWindows& w = windows_[s];
    std::vector<float>& rows = *out;
    for (bool changed = true; changed;) {
      changed = false;
      Runs(s, rows);
      for (std::size_t k = 0; k + 1 < runs_.size(); ++k) {
        const int e = runs_[k][1], b = runs_[k + 1][0];
        const float step = rows[b] - rows[e];
        if (std::abs(step) <= static_cast<float>(w.max_jump * (b - e) + 1)) continue;
        const std::array<int, 2> upper = step > 0.0f ? runs_[k] : runs_[k + 1];
        std::fill(rows.begin() + upper[0], rows.begin() + upper[1] + 1, kNaN);
        changed = true;
        break;
      }
    }
  }

  // Removes the runs of surface s's columns that end in open fluid at both ends.
  void RemoveFloatingRuns(int s, std::vector<float>* out) {
    std::vector<float>& rows = *out;
    int x = 0;
    while (x < columns_) {
      if (std::isnan(rows[x])) {
        ++x;
        continue;
      }
      const int a = x;
      while (x < columns_ && !std::isnan(rows[x])) ++x;
      const int b = x - 1;
      if (OpenFluidBeside(s, a, -1, rows[a]) && OpenFluidBeside(s, b, +1, rows[b])) {
        std::fill(rows.begin() + a, rows.begin() + b + 1, kNaN);
      }
    }
  }

  // Sub-sample edge position near path[x]: the centroid of the step of the linear intensity
  // profile averaged along the path over neighbouring columns. For a step blurred by a
  // symmetric point-spread function (intensity adds linearly within a sample), the centroid of
  // its derivative is the boundary; log-compressed profiles would put it on the dark side.
  [[nodiscard]] float Refine(const Eigen::MatrixXf& db, Polarity polarity,
                             const std::vector<int>& path, int x, int max_jump) {
    const int z0 = path[x];
    const int reach = search_halfwidth_ + fit_halfwidth_ + 1;
    profile_.assign(static_cast<std::size_t>(2 * reach + 1), 0.0f);
    counts_.assign(profile_.size(), 0);
    constexpr float kLn10Over10 = static_cast<float>(std::numbers::ln10 / 10.0);
    for (int i = std::max(0, x - refine_halfwidth_);
         i <= std::min(columns_ - 1, x + refine_halfwidth_); ++i) {
      if (path[i] == kAbsentRow || std::abs(path[i] - z0) > max_jump * std::abs(i - x)) continue;
      for (int k = -reach; k <= reach; ++k) {
        const int z = path[i] + k;
        if (z < 0 || z >= rows_) continue;
        profile_[k + reach] += std::exp(kLn10Over10 * db(z, i));
        ++counts_[k + reach];
      }
    }
    for (std::size_t k = 0; k < profile_.size(); ++k) {
      if (counts_[k] > 0) profile_[k] /= static_cast<float>(counts_[k]);
    }
    // Step d(k) between rows k − 1 and k (relative to z0), positive for the recipe's polarity.
    const float sign = polarity == Polarity::kDarkToBright ? 1.0f : -1.0f;
    const auto step = [&](int k) -> float {
      const int a = k - 1 + reach, b = k + reach;
      if (a < 0 || b >= static_cast<int>(profile_.size()) || counts_[a] == 0 || counts_[b] == 0) {
        return 0.0f;
      }
      return sign * (profile_[b] - profile_[a]);
    };
    int best = 0;
    float best_step = step(0);
    for (int k = -search_halfwidth_; k <= search_halfwidth_; ++k) {
      const float d = step(k);
      if (d > best_step) {
        best_step = d;
        best = k;
      }
    }
    if (!(best_step > 0.0f)) return static_cast<float>(z0) - 0.5f;
    double weight = 0.0, moment = 0.0;
    for (int k = best - fit_halfwidth_; k <= best + fit_halfwidth_; ++k) {
      const float d = step(k);
      if (d <= 0.0f) continue;
      weight += d;
      moment += d * (k - 0.5);
    }
    return static_cast<float>(z0 + moment / weight);
  }

  const std::vector<Recipe>& recipes_;
  std::vector<int> order_;
  std::vector<RowWindows> windows_;
  int rows_, columns_;
  int lateral_halfwidth_;
  int factor_ = 1;
  float noise_ = 0.0f;      // the noise' median above black [dB]
  int box_halfwidth_ = -1;  // of box_prefix_ as computed
  int fit_halfwidth_ = 1, search_halfwidth_ = 1, refine_halfwidth_ = 1;
  std::array<int, 2> reach_columns_ = {1, 1};  // nearest and farthest A-scans OpenFluidBeside sees
  double jump_penalty_ = 0.0;
  Eigen::MatrixXf raw_prefix_, box_prefix_, steered_prefix_, score_, coarse_db_;
  Eigen::VectorXf column_;
  std::vector<float> stretch_, minima_, ref_, inverse_;
  std::vector<int> queue_, anchor_;
  std::vector<bool> has_anchor_, body_seen_;
  std::vector<std::array<int, 2>> runs_;
  std::vector<std::vector<float>> strength_, guides_;
  std::vector<float> profile_;
  std::vector<int> counts_;
  PathSearchWorkspace search_ws_;
  std::unique_ptr<BScanSegmenter> coarse_;
};

// Median of each present value with its present neighbours along the B-scan (1 × 3): removes
// single-column outliers. Not across B-scans, whose spacing may be coarse.
void MedianAlongBScans(HeightMap* map) {
  const std::int64_t n0 = map->sizes[0], n1 = map->sizes[1];
  const std::vector<float> in = map->values;
  for (std::int64_t j = 0; j < n1; ++j) {
    for (std::int64_t i = 1; i + 1 < n0; ++i) {
      const float a = in[i - 1 + n0 * j], b = in[i + n0 * j], c = in[i + 1 + n0 * j];
      if (std::isnan(a) || std::isnan(b) || std::isnan(c)) continue;
      map->values[i + n0 * j] = std::max(std::min(a, b), std::min(std::max(a, b), c));
    }
  }
}

void CheckOptions(const SegmentationOptions& o) {
  const auto positive = [](double v, const char* name) {
    if (!(v > 0.0) || !std::isfinite(v)) {
      throw std::invalid_argument(std::string("segmentation option ") + name + " is " +
                                  std::to_string(v) + ", expected a finite value > 0");
    }
  };
  positive(o.display_range_db, "display_range_db");
  positive(o.axial_resolution, "axial_resolution");
  if (!(o.lateral_smoothing >= 0.0) || !std::isfinite(o.lateral_smoothing)) {
    throw std::invalid_argument("segmentation option lateral_smoothing is " +
                                std::to_string(o.lateral_smoothing) +
                                ", expected a finite value ≥ 0");
  }
  if (o.threads < 0) {
    throw std::invalid_argument("segmentation option threads is " + std::to_string(o.threads) +
                                ", expected ≥ 0 (0: the machine's cores)");
  }
}

}  // namespace

std::vector<LabelledSurface> SegmentSurfaces(const Volume& volume,
                                             const SegmentationOptions& options) {
  CheckOptions(options);
  const internal::BScanLayout layout = internal::BScanLayout::Of(volume);
  if (layout.rows < 8) {
    throw std::invalid_argument("segmentation: the volume has " + std::to_string(layout.rows) +
                                " samples along its depth axis " +
                                std::to_string(layout.depth_axis) + ", expected at least 8");
  }
  const std::vector<Recipe> recipes = Recipes(options.kind);
  const std::vector<std::string>& labels = SurfaceLabels(options.kind);
  std::vector<LabelledSurface> surfaces(labels.size());
  std::vector<std::size_t> recipe_of(labels.size());  // which recipe gives each label
  for (std::size_t s = 0; s < labels.size(); ++s) {
    surfaces[s].label = labels[s];
    surfaces[s].depth = internal::EmptyHeightMap(volume, layout);
    const auto it = std::find_if(recipes.begin(), recipes.end(),
                                 [&](const Recipe& r) { return r.output && r.label == labels[s]; });
    if (it == recipes.end()) throw std::logic_error("segmentation has no recipe for " + labels[s]);
    recipe_of[s] = static_cast<std::size_t>(it - recipes.begin());
  }
  const internal::IntensityMap map = internal::DecibelMap(volume, options.display_range_db);

  // Coarse pass: B-scans averaged to about the finest spacing the recipes' windows need.
  const double coarse_spacing = options.kind == EyeKind::kPosterior ? 10 * kUm : 24 * kUm;
  const int coarse_factor =
      std::max(1, static_cast<int>(std::floor(coarse_spacing / layout.row_spacing + 1e-9)));

  const std::int64_t count = layout.count;
  std::int64_t threads =
      options.threads > 0 ? options.threads : std::thread::hardware_concurrency();
  threads = std::clamp<std::int64_t>(threads, 1, std::max<std::int64_t>(1, count));
  std::atomic<std::int64_t> next{0};
  const auto work = [&] {
    BScanSegmenter segmenter(recipes, layout, options, coarse_factor, map.noise);
    Eigen::MatrixXf db;
    std::vector<std::vector<float>> rows;
    for (std::int64_t j = next++; j < count; j = next++) {
      internal::ReadBScan(volume, layout, j, map, &db);
      segmenter.Run(db, &rows);
      for (std::size_t s = 0; s < surfaces.size(); ++s) {
        float* out = surfaces[s].depth.values.data() + j * layout.columns;
        for (std::int64_t x = 0; x < layout.columns; ++x) {
          out[x] = static_cast<float>(rows[recipe_of[s]][x] * layout.row_spacing);
        }
      }
    }
  };
  // A worker's exception ends the others' work and is rethrown here.
  std::exception_ptr failure;
  std::mutex failure_mutex;
  const auto guarded = [&] {
    try {
      work();
    } catch (...) {
      const std::lock_guard<std::mutex> lock(failure_mutex);
      if (!failure) failure = std::current_exception();
      next = count;
    }
  };
  std::vector<std::thread> pool;
  for (std::int64_t t = 1; t < threads; ++t) pool.emplace_back(guarded);
  guarded();
  for (std::thread& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);

  if (options.smooth_result) {
    for (LabelledSurface& s : surfaces) MedianAlongBScans(&s.depth);
  }
  return surfaces;
}

std::vector<std::filesystem::path> WriteSegmentation(const std::vector<LabelledSurface>& surfaces,
                                                     const std::filesystem::path& dir) {
  std::vector<std::string> seen;
  for (const LabelledSurface& s : surfaces) {
    const bool valid = !s.label.empty() && std::all_of(s.label.begin(), s.label.end(), [](char c) {
      return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-';
    });
    if (!valid) {
      throw std::invalid_argument("segmentation label '" + s.label +
                                  "' cannot name a file: expected letters, digits, '_' or '-'");
    }
    if (std::find(seen.begin(), seen.end(), s.label) != seen.end()) {
      throw std::invalid_argument("segmentation label '" + s.label + "' appears twice");
    }
    seen.push_back(s.label);
  }
  std::filesystem::create_directories(dir);
  std::vector<std::filesystem::path> files;
  for (const LabelledSurface& s : surfaces) {
    files.push_back(dir / (s.label + ".nrrd"));
    WriteHeightMapNrrd(s.depth, files.back());
  }
  return files;
}

}  // namespace sclera
