#pragma once

// The specular surface of a metal instrument in one A-scan: the shared first stage of tool
// localization in a volume (tool_localization.cc) and in single B-scans (bscan_perception.cc).

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <type_traits>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "geometry/oct/volume.h"

namespace sclera::internal {

/// Decibels per voxel unit of a log-compressed display: `option` when > 0, else 48 dB over an
/// integer type's full scale (the Telesto display range) and 1 dB per unit for float voxels.
[[nodiscard]] inline double DecibelsPerUnit(VoxelType type, double option) {
  if (option > 0.0) return option;
  switch (type) {
    case VoxelType::kUInt8:
      return 48.0 / 255.0;
    case VoxelType::kUInt16:
      return 48.0 / 65535.0;
    case VoxelType::kFloat32:
      return 1.0;
  }
  return 1.0;
}

/// Intensity levels of a scan for finding a metal tool's specular surface, in voxel units.
struct SpecularLevels {
  double background = 0.0;  // 25th percentile of the samples: the noise floor of fluid and shadow
  double bright = 0.0;      // 99th percentile of the A-scans' maxima
  double threshold = 0.0;   // a seed of the tool's surface is at least this bright
  double low = 0.0;         // the tool's surface grows from its seeds through samples this bright
  double lit = 0.0;         // a sample brighter than this is not in a shadow
  double faint = 0.0;       // no sample in a total shadow is as bright as this
  double fit_floor = 0.0;   // samples above this enter the sub-voxel peak fit
  double saturation = std::numeric_limits<double>::infinity();  // clipped samples
};

/// How far above the 25th percentile of noise its 97th lies in a log display [dB]: the
/// magnitude of complex Gaussian noise is Rayleigh distributed, P(A > a) = exp(−a²/2σ²), so the
/// percentiles are σ·√(−2 ln 0.75) and σ·√(−2 ln 0.03): 20·log10(2.648 / 0.759) = 10.9 dB.
inline constexpr double kNoiseSpreadDb = 10.9;

/// The levels from the background (noise floor) and bright level of a scan, with the seed and
/// growth thresholds as fractions of the height between them (ToolLocalizationOptions).
/// `noise_spread` (voxel units; 0: none) raises `lit` to at least that far above the background:
/// a sample counts as lit only where noise seldom reaches (kNoiseSpreadDb over the display's dB
/// per unit) — on a display that does not clip the noise at a black level (dB voxels), a lit
/// level a fifth of the way to the threshold lies within the noise's own spread.
template <typename T>
[[nodiscard]] SpecularLevels MakeSpecularLevels(double background, double bright,
                                                double threshold_fraction, double low_fraction,
                                                double noise_spread = 0.0) {
  SpecularLevels levels;
  levels.background = background;
  levels.bright = bright;
  const double height = levels.bright - levels.background;
  levels.threshold = levels.background + threshold_fraction * height;
  levels.low = levels.background + low_fraction * height;
  levels.lit = levels.background +
               std::max(0.2 * (levels.threshold - levels.background),
                        std::min(noise_spread, 0.5 * (levels.threshold - levels.background)));
  levels.faint = levels.background + 0.5 * (levels.threshold - levels.background);
  levels.fit_floor = levels.background + 0.25 * height;
  if constexpr (std::is_integral_v<T>) {
    levels.saturation = static_cast<double>(std::numeric_limits<T>::max());
  }
  return levels;
}

// The specular surface found in one A-scan.
struct SurfaceSample {
  double k = std::numeric_limits<double>::quiet_NaN();          // sub-sample depth index
  double amplitude = std::numeric_limits<double>::quiet_NaN();  // fitted peak value [voxel units]
  bool total_shadow = false;  // nothing bright beneath, down to the bottom of the depth range
};

// Sub-sample peak of a bright run: least-squares parabola through the unclipped samples around
// the peak. Scanners display log-compressed amplitude, in which a Gaussian point-spread function
// is exactly a parabola; clipped (saturated) and floor samples are left out.
template <typename T>
SurfaceSample FitPeak(const T* a, std::int64_t nd, std::int64_t peak, const SpecularLevels& levels,
                      std::int64_t half_window) {
  std::int64_t last = peak;  // the plateau of equal maxima
  while (last + 1 < nd && a[last + 1] == a[peak]) ++last;
  const double centre = 0.5 * static_cast<double>(peak + last);
  std::int64_t lo = peak, hi = last;
  // The main lobe only: outward while the samples fall, stay above the floor and within the
  // half window (side lobes of neighbouring A-scans lie beyond a dip).
  while (lo - 1 >= 0 && peak - (lo - 1) <= half_window && a[lo - 1] <= a[lo] &&
         static_cast<double>(a[lo - 1]) > levels.fit_floor) {
    --lo;
  }
  while (hi + 1 < nd && (hi + 1) - last <= half_window && a[hi + 1] <= a[hi] &&
         static_cast<double>(a[hi + 1]) > levels.fit_floor) {
    ++hi;
  }
  Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
  Eigen::Vector3d atb = Eigen::Vector3d::Zero();
  int used = 0, below = 0, above = 0;
  for (std::int64_t k = lo; k <= hi; ++k) {
    const double v = static_cast<double>(a[k]);
    if (v >= levels.saturation) continue;
    const double x = static_cast<double>(k) - centre;
    const Eigen::Vector3d row(1.0, x, x * x);
    ata += row * row.transpose();
    atb += row * v;
    ++used;
    below += x < 0.0;
    above += x > 0.0;
  }
  SurfaceSample s;
  s.k = centre;
  s.amplitude = static_cast<double>(a[peak]);
  if (used >= 3 && below >= 1 && above >= 1) {
    const Eigen::Vector3d c = ata.ldlt().solve(atb);
    if (c[2] < 0.0) {
      const double x = -c[1] / (2.0 * c[2]);
      if (std::abs(x) <= 0.5 * static_cast<double>(last - peak) + 1.0) {
        s.k = centre + x;
        s.amplitude = c[0] - c[1] * c[1] / (4.0 * c[2]);
      }
    }
  }
  return s;
}

// The tool's surface in one A-scan, or NaN. A metal tool is opaque: beneath it all is dark,
// tissue included, while the bright tissue layers have tissue beneath them (the ILM the retina,
// the RPE the choroid, the iris its own tail). A candidate is a cluster of bright samples —
// a run at or above the threshold, extended by the runs that start within `gap` of its end (on
// a steep surface the lateral point-spread function brings the neighbouring A-scans' returns
// into this one as side lobes a few samples above and below its own, brightest, one) — no
// longer than `max_extent` (longer is a tissue layer: the cornea between air and aqueous), with
// at most `max_lit_fraction` of the `length` samples beneath it lit. The surface is the deepest
// candidate (the tool shadows all beneath it, so tissue candidates in its A-scans lie above
// it); it is in total shadow when nothing beneath it down to the bottom of the range is as
// bright as half the threshold (but two outliers). The tool's edges see the tissue beside the
// shadow through the point-spread function and are not in total shadow; a thin layer over fluid
// (the corneal endothelium over the anterior chamber) has the iris or lens beneath.
template <typename T>
SurfaceSample FindSurface(const T* a, std::int64_t nd, const SpecularLevels& levels,
                          std::int64_t gap, std::int64_t length, std::int64_t max_extent,
                          double max_lit_fraction, std::int64_t half_window) {
  // The levels as thresholds in T's own arithmetic (int for integer voxels), each test
  // `value >= threshold`: exact, and cheap in the loops below.
  using P = std::conditional_t<std::is_integral_v<T>, int, double>;
  const auto at_least = [](double level) -> P {
    if constexpr (std::is_integral_v<T>) {
      return static_cast<P>(std::clamp(std::ceil(level), -1.0,
                                       static_cast<double>(std::numeric_limits<T>::max()) + 1.0));
    } else {
      return level;
    }
  };
  const auto above = [](double level) -> P {
    if constexpr (std::is_integral_v<T>) {
      return static_cast<P>(std::clamp(std::floor(level) + 1.0, -1.0,
                                       static_cast<double>(std::numeric_limits<T>::max()) + 1.0));
    } else {
      return std::nextafter(level, std::numeric_limits<double>::infinity());
    }
  };
  const P low = at_least(levels.low), lit_level = above(levels.lit);
  const P faint = at_least(levels.faint);
  const auto bright = [&](std::int64_t k) { return static_cast<P>(a[k]) >= low; };
  // Whether the `length` samples from `begin` are dark; a window cut short by the bottom of the
  // depth range is not judged.
  const auto dark = [&](std::int64_t begin, std::int64_t count) {
    if (begin < 0 || begin + count > nd) return false;
    std::int64_t lit = 0;
    for (std::int64_t j = begin; j < begin + count; ++j) {
      lit += static_cast<P>(a[j]) >= lit_level;
    }
    return static_cast<double>(lit) <= max_lit_fraction * static_cast<double>(count);
  };
  const auto total = [&](std::int64_t begin) {
    constexpr std::int64_t kAllowed = 2;
    std::int64_t strong = 0;
    for (std::int64_t j = begin; j < nd && strong <= kAllowed; ++j) {
      strong += static_cast<P>(a[j]) >= faint;
    }
    return strong <= kAllowed;
  };
  std::int64_t deepest = -1, deepest_below = 0;
  std::int64_t k = 0;
  while (k < nd) {
    while (k < nd && !bright(k)) ++k;
    if (k >= nd) break;
    const std::int64_t first = k;
    std::int64_t peak = k;
    std::int64_t end = k + 1;  // one past the cluster's last bright sample
    for (std::int64_t j = k; j < nd && j < end + gap; ++j) {
      if (!bright(j)) continue;
      end = j + 1;
      if (a[j] > a[peak]) peak = j;
    }
    k = end;
    // The shadow is judged from a gap below the peak and half a gap below the last lobe.
    const std::int64_t below = std::max(peak + gap, end + std::max<std::int64_t>(1, gap / 2));
    if (end - first <= max_extent && dark(below, length)) {
      deepest = peak;
      deepest_below = below;
    }
  }
  if (deepest < 0) return {};
  SurfaceSample s = FitPeak(a, nd, deepest, levels, half_window);
  s.total_shadow = total(deepest_below);
  return s;
}

}  // namespace sclera::internal
