#include "geometry/oct/eye_phantom.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <numbers>
#include <numeric>
#include <regex>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace sclera {
namespace {

constexpr double kMm = 1e-3;

PhantomOptions Options(EyeKind kind, std::uint64_t seed) {
  PhantomOptions o;
  o.kind = kind;
  o.seed = seed;
  o.size = {64, 8, 256};
  return o;
}

TEST(EyePhantom, DeterministicPerSeed) {
  const Phantom a = MakePhantom(Options(EyeKind::kPosterior, 7));
  const Phantom b = MakePhantom(Options(EyeKind::kPosterior, 7));
  const Phantom c = MakePhantom(Options(EyeKind::kPosterior, 8));
  ASSERT_EQ(a.volume.byte_count(), b.volume.byte_count());
  EXPECT_TRUE(
      std::equal(a.volume.bytes(), a.volume.bytes() + a.volume.byte_count(), b.volume.bytes()));
  EXPECT_FALSE(
      std::equal(a.volume.bytes(), a.volume.bytes() + a.volume.byte_count(), c.volume.bytes()));
}

TEST(EyePhantom, GeometryFollowsTheOptionsInEitherAxisOrder) {
  PhantomOptions o = Options(EyeKind::kPosterior, 3);
  o.field_of_view = {4 * kMm, 2 * kMm, 2 * kMm};
  const Phantom fast = MakePhantom(o);
  o.depth_fastest = false;
  const Phantom last = MakePhantom(o);
  EXPECT_EQ(fast.volume.depth_axis(), 0);
  EXPECT_EQ(last.volume.depth_axis(), 2);
  EXPECT_EQ(fast.volume.sizes(), (Volume::Sizes{256, 64, 8}));
  EXPECT_EQ(last.volume.sizes(), (Volume::Sizes{64, 8, 256}));
  EXPECT_DOUBLE_EQ(fast.volume.spacing(0), 2 * kMm / 256);
  EXPECT_DOUBLE_EQ(fast.volume.spacing(1), 4 * kMm / 64);
  EXPECT_DOUBLE_EQ(fast.volume.spacing(2), 2 * kMm / 8);
  // The same scan, only stored in another order: voxel (k, x, y) of one is (x, y, k) of the other,
  // and both put it at the same place in M.
  for (std::int64_t k = 0; k < 256; k += 17) {
    for (std::int64_t x = 0; x < 64; x += 5) {
      for (std::int64_t y = 0; y < 8; y += 3) {
        ASSERT_EQ(fast.volume.ValueAt(k, x, y), last.volume.ValueAt(x, y, k));
        ASSERT_LT((fast.volume.IndexToM(Eigen::Vector3d(k, x, y)) -
                   last.volume.IndexToM(Eigen::Vector3d(x, y, k)))
                      .norm(),
                  1e-15);
      }
    }
  }
  // The lateral grid of the truth lies under the volume's lateral axes.
  const HeightMap& ilm = fast.surfaces[0].geometric;
  EXPECT_LT((ilm.origin - fast.volume.origin()).norm(), 1e-15);
  EXPECT_LT((ilm.directions.col(0) - fast.volume.directions().col(1)).norm(), 1e-18);
}

TEST(EyePhantom, UnrandomizedFundusIsTheLiteratureSphere) {
  PhantomOptions o = Options(EyeKind::kPosterior, 1);
  o.randomize_anatomy = false;
  const Phantom p = MakePhantom(o);
  const double dd = p.volume.spacing(0);
  // ILM: a bowl of radius 12 mm (half the pig eye's axial length) whose deepest point lies at
  // 0.42 of the depth range; depth measured from sample 0's centre.
  const double depth_range = 2.5 * kMm, radius = 12 * kMm;
  const HeightMap& ilm = p.surfaces[0].geometric;
  for (std::int64_t ix = 0; ix < ilm.sizes[0]; ix += 7) {
    for (std::int64_t iy = 0; iy < ilm.sizes[1]; ++iy) {
      const Eigen::Vector3d q = ilm.origin + ilm.directions * Eigen::Vector2d(ix, iy);
      const double r2 = q.x() * q.x() + q.y() * q.y();
      const double expected =
          0.42 * depth_range - radius + std::sqrt(radius * radius - r2) - 0.5 * dd;
      ASSERT_NEAR(ilm.at(ix, iy), expected, 1e-9);
    }
  }
  // ILM to RPE: the sum of the retinal layers, 243 µm before randomization (Gloesmann 2003).
  EXPECT_NEAR(p.surfaces[1].geometric.at(10, 3) - p.surfaces[0].geometric.at(10, 3), 243e-6, 1e-9);
}

TEST(EyePhantom, ImageDepthIsOpticalPathWhenOpticsAreOn) {
  PhantomOptions o = Options(EyeKind::kPosterior, 5);
  const Phantom geometric = MakePhantom(o);
  o.optics = true;
  const Phantom optical = MakePhantom(o);
  const double dd = geometric.volume.spacing(0);
  int compared = 0;
  for (std::size_t i = 0; i < geometric.surfaces[0].image.values.size(); ++i) {
    const double g = geometric.surfaces[0].geometric.values[i];
    const double img = geometric.surfaces[0].image.values[i];
    const double opt = optical.surfaces[0].image.values[i];
    if (std::isnan(img) || std::isnan(opt)) continue;
    // Without optics the image shows the geometry; with them the vitreous above the ILM
    // (group index 1.336) stretches the depth.
    ASSERT_NEAR(img, g, 1e-7);
    ASSERT_NEAR(opt + 0.5 * dd, 1.336 * (g + 0.5 * dd), 1e-7);
    ++compared;
  }
  EXPECT_GT(compared, 400);
}

TEST(EyePhantom, CorneaSeenThroughItsGroupIndexAtTheApex) {
  PhantomOptions o = Options(EyeKind::kAnterior, 2);
  o.randomize_anatomy = false;
  o.size = {65, 3, 512};  // a column through the corneal apex (x = y = 0)
  o.optics = true;
  const Phantom p = MakePhantom(o);
  const double dd = p.volume.spacing(0);
  const std::int64_t ix = 32, iy = 1;
  const double front = p.surfaces[0].geometric.at(ix, iy),
               back = p.surfaces[1].geometric.at(ix, iy);
  EXPECT_NEAR(back - front, 0.9 * kMm, 1e-6);  // central corneal thickness (Sanchez 2011)
  // At the apex the beam meets the cornea at normal incidence: no bending, the thickness
  // appears multiplied by the cornea's group index 1.376.
  EXPECT_NEAR(p.surfaces[0].image.at(ix, iy), front, 1e-7);
  EXPECT_NEAR(p.surfaces[1].image.at(ix, iy) - p.surfaces[0].image.at(ix, iy), 1.376 * 0.9 * kMm,
              0.5e-6);
  // Behind the iris the lens is hidden; through the pupil it is seen.
  const HeightMap& lens = p.surfaces[4].image;
  EXPECT_FALSE(std::isnan(lens.at(ix, iy)));
  EXPECT_TRUE(std::isnan(lens.at(2, iy)));
  EXPECT_FALSE(std::isnan(p.surfaces[4].geometric.at(10, iy)));
  (void)dd;
}

// Mean and standard deviation of the float (dB) volume over voxels where `select` holds.
template <typename Select>
std::pair<double, double> Stats(const Phantom& p, const Select& select) {
  double sum = 0, sum2 = 0;
  long n = 0;
  const Volume& v = p.volume;
  for (std::int64_t iy = 0; iy < v.size(2); ++iy) {
    for (std::int64_t ix = 0; ix < v.size(1); ++ix) {
      for (std::int64_t k = 0; k < v.size(0); ++k) {
        if (!select(k, ix, iy)) continue;
        const double x = v.ValueAt(k, ix, iy);
        sum += x;
        sum2 += x * x;
        ++n;
      }
    }
  }
  const double mean = sum / n;
  return {mean, std::sqrt(sum2 / n - mean * mean)};
}

TEST(EyePhantom, NoiseFloorIsRicianAndSpeckleFullyDeveloped) {
  PhantomOptions o = Options(EyeKind::kAnterior, 9);
  o.voxel_type = VoxelType::kFloat32;  // the detected signal in dB over the noise rms
  o.size = {96, 8, 512};
  const Phantom p = MakePhantom(o);
  const double dd = p.volume.spacing(0);
  const HeightMap& cornea = p.surfaces[0].geometric;
  // Air above the cornea holds noise alone: |complex Gaussian| is Rayleigh, whose mean in dB
  // relative to the per-quadrature rms is 10·log10(2) − 10·γ/ln(10) = 0.504 dB.
  const auto [noise_mean, noise_std] =
      Stats(p, [&](std::int64_t k, std::int64_t ix, std::int64_t iy) {
        return (k + 8) * dd < cornea.at(ix, iy);
      });
  EXPECT_NEAR(noise_mean, 0.504, 0.1);
  // Inside the corneal stroma (homogeneous scatterers, ≈ 30 dB above the noise) the speckle is
  // fully developed: the log of a Rayleigh amplitude has a standard deviation of
  // (20/ln 10)·π/√24 = 5.57 dB.
  const HeightMap& back = p.surfaces[1].geometric;
  const auto [stroma_mean, stroma_std] =
      Stats(p, [&](std::int64_t k, std::int64_t ix, std::int64_t iy) {
        const double z = k * dd;
        return ix > 24 && ix < 72 && z > cornea.at(ix, iy) + 0.15 * kMm &&
               z < back.at(ix, iy) - 0.1 * kMm;
      });
  EXPECT_GT(stroma_mean, noise_mean + 20.0);
  EXPECT_NEAR(stroma_std, 5.57, 0.35);
}

TEST(EyePhantom, MetalToolShowsItsTopSurfaceAndShadowsBeneath) {
  PhantomOptions o = Options(EyeKind::kPosterior, 4);
  o.size = {120, 16, 400};
  o.field_of_view = {3 * kMm, 3 * kMm, 2.5 * kMm};
  PhantomTool tool;
  tool.shaft_radius = 0.2 * kMm;
  const double pitch = 20.0 * std::numbers::pi / 180.0;
  tool.axis = Eigen::Vector3d(std::cos(pitch), 0.0, std::sin(pitch));
  tool.tip = {0.6 * kMm, 0.0, 0.55 * kMm};
  o.tool = tool;
  const Phantom p = MakePhantom(o);
  const Volume& v = p.volume;
  const double dd = v.spacing(0);
  int checked = 0;
  for (std::int64_t ix = 0; ix < v.size(1); ++ix) {
    const std::int64_t iy = 8;  // y ≈ +0.09 mm, near the axis' plane y = 0
    const Eigen::Vector3d q = v.IndexToM(Eigen::Vector3d(0, ix, iy));
    const double s = (q.x() - tool.tip.x()) / tool.axis.x();  // along the axis from the tip
    if (s > -0.1 * kMm || s < -0.8 * kMm) continue;           // on the shaft, away from the end
    // A vertical ray at lateral offset e from the axis' plane meets the tilted cylinder's top
    // at z_axis − √(r² − e²)/cos(pitch).
    const double e = q.y() - tool.tip.y();
    const double z_axis = tool.tip.z() + s * tool.axis.z();
    const double z_top =
        z_axis - std::sqrt(tool.shaft_radius * tool.shaft_radius - e * e) / std::cos(pitch);
    std::int64_t brightest = 0;
    for (std::int64_t k = 0; k < v.size(0); ++k) {
      if (v.ValueAt(k, ix, iy) > v.ValueAt(brightest, ix, iy)) brightest = k;
    }
    EXPECT_NEAR(brightest * dd, z_top - v.origin().z() + 0.5 * dd, 1.01 * dd) << ix;
    // Beneath it, the retina is gone: the column is as dark as the noise.
    double below = 0.0;
    int n = 0;
    for (std::int64_t k = brightest + 10; k < v.size(0); ++k, ++n) below += v.ValueAt(k, ix, iy);
    EXPECT_LT(below / n, 25.0) << ix;
    // Its truth: the ILM exists but is hidden.
    EXPECT_FALSE(std::isnan(p.surfaces[0].geometric.at(ix, iy)));
    EXPECT_TRUE(std::isnan(p.surfaces[0].image.at(ix, iy)));
    ++checked;
  }
  EXPECT_GT(checked, 10);
}

TEST(EyePhantom, RandomToolsLieInTheFluid) {
  for (std::uint64_t seed = 0; seed < 30; ++seed) {
    for (const EyeKind kind : {EyeKind::kPosterior, EyeKind::kAnterior}) {
      PhantomOptions o = Options(kind, seed);
      o.size = {128, 64, 16};  // a fine lateral grid: the truth is read at the nearest column
      o.random_tool = true;
      const Phantom p = MakePhantom(o);
      ASSERT_TRUE(p.tool.has_value());
      EXPECT_NEAR(p.tool->axis.norm(), 1.0, 1e-12);
      EXPECT_GT(p.tool->axis.z(), 0.0);  // pointing down into the eye
      // The tip is above the first tissue surface under it (ILM, or the lens) and below the
      // corneal endothelium.
      const HeightMap& h = p.surfaces[kind == EyeKind::kPosterior ? 0 : 4].geometric;
      const Eigen::Vector3d idx = p.volume.MToIndex(p.tool->tip);
      const auto ix = std::clamp<std::int64_t>(std::lround(idx[1]), 0, h.sizes[0] - 1);
      const auto iy = std::clamp<std::int64_t>(std::lround(idx[2]), 0, h.sizes[1] - 1);
      const double tip_depth = p.tool->tip.z() - h.origin.z();
      if (!std::isnan(h.at(ix, iy))) {
        EXPECT_LT(tip_depth, h.at(ix, iy)) << seed;
      }
      if (kind == EyeKind::kAnterior) {
        EXPECT_GT(tip_depth, p.surfaces[1].geometric.at(ix, iy)) << seed;
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Variations of the image formation. Each renders a scan twice, with and without the variation,
// from the same seed (so with the same speckle and noise draws), and compares voxel by voxel.

double Median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

// Image depth of sample k's centre below sample 0's centre [m] and the image truth's convention.
double SampleDepth(const Phantom& p, std::int64_t k) { return k * p.volume.spacing(0); }

TEST(EyePhantom, DisplayGammaAndOffsetMapTheDecibelsAsStated) {
  PhantomOptions o = Options(EyeKind::kPosterior, 12);
  o.random_tool = true;  // a specular line: levels up to full scale
  o.voxel_type = VoxelType::kFloat32;
  const Phantom db = MakePhantom(o);
  o.voxel_type = VoxelType::kUInt8;
  o.scanner.display_gamma = 2.2;
  o.scanner.display_offset = 0.1;
  const Phantom shown = MakePhantom(o);
  const ScannerModel& sc = o.scanner;
  std::int64_t differs_from_linear = 0, clipped_white = 0;
  for (std::int64_t i = 0; i < db.volume.voxel_count(); ++i) {
    const double n =
        std::clamp((db.volume.ValueAt(i) - sc.floor_db) / sc.dynamic_range_db, 0.0, 1.0);
    const double expected = 255.0 * std::clamp(0.1 + std::pow(n, 2.2), 0.0, 1.0);
    // ±1 level: the float volume holds the dB rounded to float.
    ASSERT_NEAR(shown.volume.ValueAt(i), expected, 1.0) << i;
    if (std::abs(expected - 255.0 * n) > 10.0) ++differs_from_linear;
    if (expected == 255.0) ++clipped_white;
  }
  // A known level: half the displayed range shows at 255·(0.1 + 0.5^2.2) = 81, not 128.
  EXPECT_NEAR(255.0 * (0.1 + std::pow(0.5, 2.2)), 81.0, 0.5);
  EXPECT_GT(differs_from_linear, db.volume.voxel_count() / 4);
  EXPECT_GT(clipped_white, 0);
}

TEST(EyePhantom, SaturationClipsTheBrightestReturnsAndNothingElse) {
  PhantomOptions o = Options(EyeKind::kPosterior, 13);
  o.random_tool = true;  // the specular line reaches ≈ 60 dB above the noise
  o.voxel_type = VoxelType::kFloat32;
  const Phantom plain = MakePhantom(o);
  o.scanner.saturation_db = 45.0;
  const Phantom saturated = MakePhantom(o);
  std::int64_t clipped = 0;
  for (std::int64_t i = 0; i < plain.volume.voxel_count(); ++i) {
    const double a = plain.volume.ValueAt(i), b = saturated.volume.ValueAt(i);
    if (a < 45.0 - 1e-3) {
      ASSERT_EQ(a, b) << i;
    } else if (a > 45.0 + 1e-3) {
      ASSERT_NEAR(b, 45.0, 1e-4) << i;
      ++clipped;
    }
  }
  EXPECT_GT(clipped, 20);  // the tool's line, at least
}

TEST(EyePhantom, SensitivityLowersTheSignalAndLeavesTheNoise) {
  PhantomOptions o = Options(EyeKind::kAnterior, 14);
  o.voxel_type = VoxelType::kFloat32;
  const Phantom plain = MakePhantom(o);
  o.scanner.sensitivity_db = 40.0;
  const Phantom noisy = MakePhantom(o);
  const HeightMap& cornea = plain.surfaces[0].image;
  std::vector<double> strong;
  std::vector<double> air_plain, air_noisy;
  const Volume& v = plain.volume;
  for (std::int64_t iy = 0; iy < v.size(2); ++iy) {
    for (std::int64_t ix = 0; ix < v.size(1); ++ix) {
      for (std::int64_t k = 0; k < v.size(0); ++k) {
        const double a = v.ValueAt(k, ix, iy), b = noisy.volume.ValueAt(k, ix, iy);
        if (SampleDepth(plain, k) + 8 * v.spacing(0) < cornea.at(ix, iy)) {
          air_plain.push_back(a);
          air_noisy.push_back(b);
        } else if (a > 40.0) {
          strong.push_back(b - a);  // 40 dB above the noise: the noise moves it by < 0.1 dB
        }
      }
    }
  }
  ASSERT_GT(strong.size(), 500u);
  EXPECT_NEAR(Median(strong), -12.0, 0.3);
  // Air holds noise alone: the same Rayleigh floor either way.
  EXPECT_NEAR(Median(air_plain), Median(air_noisy), 0.05);
}

TEST(EyePhantom, SpeckleGrainScalesTheSpeckleCorrelation) {
  // A corneal stroma sampled finely across (4.7 µm pixels, the PSF's σ = 25 µm / 2.3548 =
  // 10.6 µm): for fully developed speckle the intensity correlation coefficient at lateral lag
  // τ is exp(−τ² / (2 s²)), s the speckle's σ; s = σ_PSF at grain 1, grain · σ_PSF otherwise.
  PhantomOptions o = Options(EyeKind::kAnterior, 15);
  o.randomize_anatomy = false;
  o.size = {128, 4, 256};
  o.field_of_view = {0.6 * kMm, 0.3 * kMm, 3 * kMm};
  o.voxel_type = VoxelType::kFloat32;
  const auto speckle_sigma = [&](double grain, double* mean_db, double* std_db) {
    o.scanner.speckle_grain = grain;
    const Phantom p = MakePhantom(o);
    const Volume& v = p.volume;
    const double dx = v.spacing(1);
    const HeightMap& front = p.surfaces[0].image;
    const HeightMap& back = p.surfaces[1].image;
    constexpr int kMaxLag = 16;
    std::vector<double> covariance(kMaxLag + 1, 0.0);
    double sum_db = 0.0, sum_db2 = 0.0;
    long n_db = 0;
    for (std::int64_t iy = 0; iy < v.size(2); ++iy) {
      for (std::int64_t k = 0; k < v.size(0); ++k) {
        const double z = SampleDepth(p, k);
        // Rows inside the stroma all across (the apex is flat to ≈ 5 µm over 0.6 mm).
        bool inside = true;
        for (std::int64_t ix = 0; ix < v.size(1) && inside; ++ix) {
          inside = z > front.at(ix, iy) + 0.15 * kMm && z < back.at(ix, iy) - 0.1 * kMm;
        }
        if (!inside) continue;
        std::vector<double> row;
        for (std::int64_t ix = 10; ix < v.size(1) - 10; ++ix) {
          const double db = v.ValueAt(k, ix, iy);
          row.push_back(std::pow(10.0, db / 10.0));
          sum_db += db;
          sum_db2 += db * db;
          ++n_db;
        }
        const double mean = std::accumulate(row.begin(), row.end(), 0.0) / row.size();
        for (int lag = 0; lag <= kMaxLag; ++lag) {
          double c = 0.0;
          for (std::size_t i = 0; i + lag < row.size(); ++i) {
            c += (row[i] - mean) * (row[i + lag] - mean);
          }
          covariance[lag] += c / static_cast<double>(row.size() - lag);
        }
      }
    }
    *mean_db = sum_db / n_db;
    *std_db = std::sqrt(sum_db2 / n_db - *mean_db * *mean_db);
    // s from the lags where the coefficient lies in (0.2, 0.9).
    double sum = 0.0;
    int lags = 0;
    for (int lag = 1; lag <= kMaxLag; ++lag) {
      const double rho = covariance[lag] / covariance[0];
      if (rho < 0.2 || rho > 0.9) continue;
      sum += lag * dx / std::sqrt(-2.0 * std::log(rho));
      ++lags;
    }
    EXPECT_GT(lags, 0);
    return sum / lags;
  };
  double mean1, std1, mean2, std2;
  const double s1 = speckle_sigma(1.0, &mean1, &std1);
  const double s2 = speckle_sigma(2.0, &mean2, &std2);
  const double sigma_psf = 25e-6 / 2.3548;
  EXPECT_NEAR(s1 / sigma_psf, 1.0, 0.15);
  EXPECT_NEAR(s2 / s1, 2.0, 0.3);
  // Still fully developed speckle (5.57 dB of a Rayleigh amplitude's log), at the same mean.
  EXPECT_NEAR(std2, 5.57, 0.5);
  EXPECT_NEAR(mean2, mean1, 1.0);
}

TEST(EyePhantom, AttenuationScaleScalesTheExponent) {
  // Beneath the retina the signal has lost Σ μ·l (×10·log10 e dB) on its round trip; scaling
  // every μ by 2 and 3 loses it twice and thrice: equal steps in dB.
  PhantomOptions o = Options(EyeKind::kPosterior, 16);
  o.voxel_type = VoxelType::kFloat32;
  std::vector<Phantom> p;
  for (const double scale : {1.0, 2.0, 3.0}) {
    o.attenuation_scale = scale;
    p.push_back(MakePhantom(o));
  }
  const Volume& v = p[0].volume;
  const HeightMap& rpe = p[0].surfaces[1].image;
  std::vector<double> step1, step2;
  for (std::int64_t iy = 0; iy < v.size(2); ++iy) {
    for (std::int64_t ix = 0; ix < v.size(1); ++ix) {
      if (std::isnan(rpe.at(ix, iy))) continue;
      for (std::int64_t k = 0; k < v.size(0); ++k) {
        const double z = SampleDepth(p[0], k);
        if (z < rpe.at(ix, iy) + 40e-6 || z > rpe.at(ix, iy) + 150e-6) continue;  // choroid
        if (p[2].volume.ValueAt(k, ix, iy) < 20.0) continue;  // well above the noise
        step1.push_back(p[1].volume.ValueAt(k, ix, iy) - v.ValueAt(k, ix, iy));
        step2.push_back(p[2].volume.ValueAt(k, ix, iy) - p[1].volume.ValueAt(k, ix, iy));
      }
    }
  }
  ASSERT_GT(step1.size(), 200u);
  EXPECT_LT(Median(step1), -2.0);
  EXPECT_NEAR(Median(step2), Median(step1), 0.3);
}

TEST(EyePhantom, HazeScattersInTheFluidOnlyAndAttenuatesAsStated) {
  PhantomOptions o = Options(EyeKind::kPosterior, 17);
  o.voxel_type = VoxelType::kFloat32;
  const Phantom clear = MakePhantom(o);
  o.fluid.haze_db = -30.0;
  const Phantom hazy = MakePhantom(o);
  o.fluid.haze_db = -20.0;
  const Phantom hazier = MakePhantom(o);
  o.fluid.haze_attenuation = 1.0e3;  // 1/mm
  const Phantom dimming = MakePhantom(o);
  const Volume& v = clear.volume;
  const HeightMap& ilm = clear.surfaces[0].image;
  const HeightMap& rpe = clear.surfaces[1].image;
  std::vector<double> fluid_clear, fluid_hazy, fluid_hazier, retina_change, dimming_error;
  for (std::int64_t iy = 0; iy < v.size(2); ++iy) {
    for (std::int64_t ix = 0; ix < v.size(1); ++ix) {
      if (std::isnan(ilm.at(ix, iy)) || std::isnan(rpe.at(ix, iy))) continue;
      // The haze's round trip through the vitreous down to the ILM (optics off: geometric path
      // from the top of the range, 0.5 sample above sample 0's centre).
      const double path = clear.surfaces[0].geometric.at(ix, iy) + 0.5 * v.spacing(0);
      const double loss_db = 10.0 * std::log10(std::numbers::e) * 1.0e3 * path;
      std::vector<double> retina_dimming;
      for (std::int64_t k = 0; k < v.size(0); ++k) {
        const double z = SampleDepth(clear, k);
        if (z < ilm.at(ix, iy) - 30e-6) {
          fluid_clear.push_back(v.ValueAt(k, ix, iy));
          fluid_hazy.push_back(hazy.volume.ValueAt(k, ix, iy));
          fluid_hazier.push_back(hazier.volume.ValueAt(k, ix, iy));
        } else if (z > ilm.at(ix, iy) + 30e-6 && z < rpe.at(ix, iy)) {
          retina_change.push_back(std::abs(hazy.volume.ValueAt(k, ix, iy) - v.ValueAt(k, ix, iy)));
          retina_dimming.push_back(dimming.volume.ValueAt(k, ix, iy) -
                                   hazier.volume.ValueAt(k, ix, iy));
        }
      }
      if (!retina_dimming.empty()) dimming_error.push_back(Median(retina_dimming) + loss_db);
    }
  }
  ASSERT_GT(fluid_clear.size(), 1000u);
  // The clear vitreous (−55 dB) is under the noise; haze at −30 dB stands ≈ 20 dB above it, and
  // 10 dB more haze shows 10 dB brighter.
  EXPECT_GT(Median(fluid_hazy), Median(fluid_clear) + 15.0);
  EXPECT_NEAR(Median(fluid_hazier) - Median(fluid_hazy), 10.0, 0.3);
  // The tissue is not hazy.
  EXPECT_LT(Median(retina_change), 0.05);
  // An attenuating haze dims the retina by its round trip through the vitreous above.
  ASSERT_GT(dimming_error.size(), 100u);
  for (const double e : dimming_error) ASSERT_NEAR(e, 0.0, 0.3);
}

TEST(EyePhantom, FloatersScatterAndShadowPartly) {
  PhantomOptions o = Options(EyeKind::kPosterior, 18);
  o.size = {96, 48, 256};
  o.field_of_view = {2.4 * kMm, 2.4 * kMm, 2.5 * kMm};
  o.voxel_type = VoxelType::kFloat32;
  const Phantom clear = MakePhantom(o);
  o.fluid.floater_count = 4;
  o.fluid.floater_radius_min = 100e-6;
  o.fluid.floater_radius_max = 150e-6;
  o.fluid.floater_db = -30.0;
  o.fluid.floater_shadow_db = 4.0;
  const Phantom cloudy = MakePhantom(o);
  ASSERT_GE(cloudy.floaters.size(), 2u);
  EXPECT_TRUE(clear.floaters.empty());
  const Volume& v = clear.volume;
  for (const PhantomFloater& f : cloudy.floaters) {
    EXPECT_GE(f.radius, 100e-6);
    EXPECT_LE(f.radius, 150e-6);
    const Eigen::Vector3d index = v.MToIndex(f.centre);
    const std::int64_t ix = std::lround(index[1]), iy = std::lround(index[2]);
    if (ix < 0 || iy < 0 || ix >= v.size(1) || iy >= v.size(2)) continue;
    // Its column passes the centre at impact parameter b: a vertical line through the blob
    // exp(−(r/R)²) carries exp(−b²/R²) of the central line integral, so of the shadow.
    const Eigen::Vector3d column = v.IndexToM(Eigen::Vector3d(0, ix, iy));
    const double b = std::hypot(column.x() - f.centre.x(), column.y() - f.centre.y());
    const double shadow = f.shadow_db * std::exp(-b * b / (f.radius * f.radius));
    // The blob itself: bright where the clear vitreous is dark (−30 dB over −55 dB, the latter
    // under the noise: ≈ 15 dB brighter at its core, in speckle's median over its voxels).
    std::vector<double> core_clear, core_cloudy;
    for (std::int64_t jx = std::max<std::int64_t>(0, ix - 1); jx <= std::min(v.size(1) - 1, ix + 1);
         ++jx) {
      for (std::int64_t jy = std::max<std::int64_t>(0, iy - 1);
           jy <= std::min(v.size(2) - 1, iy + 1); ++jy) {
        for (std::int64_t k = 0; k < v.size(0); ++k) {
          if (std::abs(k - index[0]) * v.spacing(0) > 0.5 * f.radius) continue;
          core_clear.push_back(v.ValueAt(k, jx, jy));
          core_cloudy.push_back(cloudy.volume.ValueAt(k, jx, jy));
        }
      }
    }
    EXPECT_GT(Median(core_cloudy), Median(core_clear) + 8.0);
    // Beneath it the retina, dimmed by the shadow and not more: the floater hides nothing.
    const HeightMap& ilm = clear.surfaces[0].image;
    const HeightMap& rpe = clear.surfaces[1].image;
    std::vector<double> change;
    for (std::int64_t k = 0; k < v.size(0); ++k) {
      const double z = SampleDepth(clear, k);
      if (z > ilm.at(ix, iy) + 20e-6 && z < rpe.at(ix, iy) - 10e-6) {
        change.push_back(cloudy.volume.ValueAt(k, ix, iy) - v.ValueAt(k, ix, iy));
      }
    }
    ASSERT_GT(change.size(), 10u);
    EXPECT_NEAR(Median(change), -shadow, 0.3);
    EXPECT_FALSE(std::isnan(cloudy.surfaces[0].image.at(ix, iy)));
  }
}

TEST(EyePhantom, MotionDisplacesEachBScanAndItsTruth) {
  PhantomOptions o = Options(EyeKind::kPosterior, 19);
  const double dx = 6 * kMm / 64, dd = 2.5 * kMm / 256, dy = 6 * kMm / 8;
  // A tool along x through B-scan 5 (y = −3 mm + 5.5·dy).
  PhantomTool tool;
  tool.shaft_radius = 0.2 * kMm;
  const double pitch = 20.0 * std::numbers::pi / 180.0;
  tool.axis = Eigen::Vector3d(std::cos(pitch), 0.0, std::sin(pitch));
  tool.tip = {0.5 * kMm, -3 * kMm + 5.5 * dy, 0.6 * kMm};
  o.tool = tool;
  o.voxel_type = VoxelType::kFloat32;  // the specular line's peak, unclipped
  const Phantom still = MakePhantom(o);
  o.motion.displacement.assign(8, Eigen::Vector3d::Zero());
  o.motion.displacement[3] = {dx, 0.0, 0.0};        // one pixel along the B-scan
  o.motion.displacement[5] = {0.0, 0.0, 2.0 * dd};  // two samples deeper
  const Phantom moved = MakePhantom(o);
  EXPECT_EQ(moved.motion, o.motion.displacement);
  EXPECT_EQ((moved.tool->tip - tool.tip).norm(), 0.0);  // the truth is the scene's pose
  for (std::size_t s = 0; s < still.surfaces.size(); ++s) {
    for (const bool image : {true, false}) {
      const HeightMap& a = image ? still.surfaces[s].image : still.surfaces[s].geometric;
      const HeightMap& b = image ? moved.surfaces[s].image : moved.surfaces[s].geometric;
      int compared = 0;
      for (std::int64_t ix = 1; ix < 64; ++ix) {
        for (std::int64_t iy = 0; iy < 8; ++iy) {
          // What B-scan 3 shows at column ix, the still scene shows at ix − 1; B-scan 5 shows
          // the surface 2 samples deeper (optics off: image depth is geometric); the others are
          // unchanged.
          const float expected = iy == 3   ? a.at(ix - 1, iy)
                                 : iy == 5 ? a.at(ix, iy) + static_cast<float>(2.0 * dd)
                                           : a.at(ix, iy);
          const float got = b.at(ix, iy);
          ASSERT_EQ(std::isnan(expected), std::isnan(got)) << s << " " << ix << " " << iy;
          if (std::isnan(got)) continue;
          ASSERT_NEAR(got, expected, 1e-9) << s << " " << ix << " " << iy;
          ++compared;
        }
      }
      EXPECT_GT(compared, 300) << s;
    }
  }
  // The image moves with it: the tool's specular line in B-scan 5 lies 2 samples deeper.
  const Volume& v = still.volume;
  int lines = 0;
  for (std::int64_t ix = 0; ix < 64; ++ix) {
    std::int64_t a = 0, b = 0;
    for (std::int64_t k = 0; k < v.size(0); ++k) {
      if (v.ValueAt(k, ix, 5) > v.ValueAt(a, ix, 5)) a = k;
      if (moved.volume.ValueAt(k, ix, 5) > moved.volume.ValueAt(b, ix, 5)) b = k;
    }
    if (v.ValueAt(a, ix, 5) < 50.0) continue;  // no specular line in view here (tissue < 50 dB)
    EXPECT_EQ(b, a + 2) << ix;
    ++lines;
  }
  EXPECT_GT(lines, 5);
  // The B-scans without motion are the same image.
  for (std::int64_t k = 0; k < v.size(0); ++k) {
    for (std::int64_t ix = 0; ix < 64; ++ix) {
      ASSERT_EQ(v.ValueAt(k, ix, 4), moved.volume.ValueAt(k, ix, 4));
    }
  }
}

TEST(EyePhantom, RandomMotionIsAZeroMeanJitterOfTheStatedRms) {
  PhantomOptions o = Options(EyeKind::kPosterior, 20);
  o.size = {4, 1000, 4};
  o.motion.lateral_rms = 3e-6;
  o.motion.axial_rms = 2e-6;
  const Phantom p = MakePhantom(o);
  ASSERT_EQ(p.motion.size(), 1000u);
  Eigen::Vector3d mean = Eigen::Vector3d::Zero(), square = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& d : p.motion) {
    mean += d / 1000.0;
    square += d.cwiseProduct(d) / 1000.0;
  }
  EXPECT_LT(mean.norm(), 1e-15);
  // 1000 draws: the rms is within ±10 % at 3.5 standard errors.
  EXPECT_NEAR(std::sqrt(square.x()), 3e-6, 0.3e-6);
  EXPECT_NEAR(std::sqrt(square.y()), 3e-6, 0.3e-6);
  EXPECT_NEAR(std::sqrt(square.z()), 2e-6, 0.2e-6);
  // Without motion: one zero displacement per B-scan.
  const Phantom still = MakePhantom(Options(EyeKind::kPosterior, 20));
  ASSERT_EQ(still.motion.size(), 8u);
  for (const Eigen::Vector3d& d : still.motion) EXPECT_TRUE(d.isZero());
}

TEST(EyePhantom, RejectsVariationsOutOfRangeNamingTheField) {
  const auto expect_throw = [](const std::function<void(PhantomOptions*)>& set,
                               const std::string& pattern) {
    PhantomOptions o = Options(EyeKind::kPosterior, 1);
    o.size = {8, 4, 16};
    set(&o);
    try {
      (void)MakePhantom(o);
      ADD_FAILURE() << "no exception for " << pattern;
    } catch (const std::invalid_argument& e) {
      EXPECT_TRUE(std::regex_search(e.what(), std::regex(pattern))) << e.what();
    }
  };
  expect_throw([](PhantomOptions* o) { o->scanner.display_gamma = 0.0; },
               "scanner.display_gamma = 0, expected");
  expect_throw([](PhantomOptions* o) { o->scanner.speckle_grain = 0.5; },
               "scanner.speckle_grain = 0.5");
  expect_throw([](PhantomOptions* o) { o->scanner.saturation_db = std::nan(""); },
               "scanner.saturation_db");
  expect_throw([](PhantomOptions* o) { o->fluid.haze_db = std::nan(""); }, "fluid.haze_db");
  expect_throw([](PhantomOptions* o) { o->attenuation_scale = -1.0; }, "attenuation_scale = -1");
  expect_throw(
      [](PhantomOptions* o) {
        o->fluid.floater_count = 2;
        o->fluid.floater_radius_max = 1e-6;
      },
      "fluid.floater_radius_max");
  expect_throw([](PhantomOptions* o) { o->motion.displacement.assign(3, Eigen::Vector3d::Zero()); },
               "motion.displacement \\(its size\\) = 3, expected one displacement per B-scan, 4");
}

TEST(EyePhantom, OneBScanIsTheMiddleRowOfAThreeRowScan) {
  // Size 1 along y is the single B-scan through y = 0; a scan of three rows 20 µm apart has it
  // as its middle row. The anatomy, its truth and the tool's shadow are those of that row.
  PhantomOptions o = Options(EyeKind::kPosterior, 21);
  o.size = {96, 1, 300};
  o.field_of_view = {2.4 * kMm, 20e-6, 2.5 * kMm};
  PhantomTool tool;
  tool.shaft_radius = 0.1 * kMm;
  const double pitch = 25.0 * std::numbers::pi / 180.0;
  tool.axis = Eigen::Vector3d(std::cos(pitch), 0.0, std::sin(pitch));
  tool.tip = {0.3 * kMm, 0.0, 0.6 * kMm};
  o.tool = tool;
  const Phantom one = MakePhantom(o);
  EXPECT_EQ(one.volume.sizes(), (Volume::Sizes{300, 96, 1}));
  EXPECT_EQ(one.volume.lateral_axes(), (std::array<int, 2>{1, 2}));
  EXPECT_NEAR(one.volume.spacing(2), 20e-6, 1e-18);
  EXPECT_NEAR(one.volume.IndexToM(Eigen::Vector3d(0, 0, 0)).y(), 0.0, 1e-18);
  o.size = {96, 3, 300};
  o.field_of_view.y() = 60e-6;
  const Phantom three = MakePhantom(o);
  int shadowed = 0;
  for (std::int64_t ix = 0; ix < 96; ++ix) {
    for (std::size_t s = 0; s < one.surfaces.size(); ++s) {
      const float g = one.surfaces[s].geometric.at(ix, 0), i = one.surfaces[s].image.at(ix, 0);
      ASSERT_EQ(g, three.surfaces[s].geometric.at(ix, 1)) << ix;
      ASSERT_FALSE(std::isnan(g)) << ix;
      if (std::isnan(i)) {
        ASSERT_TRUE(std::isnan(three.surfaces[s].image.at(ix, 1))) << ix;
        shadowed += s == 0;
      } else {
        ASSERT_EQ(i, three.surfaces[s].image.at(ix, 1)) << ix;
      }
    }
  }
  // The shaft from the tip (x = 0.3 mm) back to the top of the range (0.6 mm / tan 25° = 1.29
  // mm of x, beyond the field's edge at −1.2 mm) shadows every A-scan from −1.2 to 0.3 + r sin 25°.
  EXPECT_NEAR(shadowed, (1.5 * kMm + tool.shaft_radius * std::sin(pitch)) / 25e-6, 2);

  // Coarse speckle keeps the mean intensity in a single B-scan too: the mean of the dB (of fully
  // developed speckle, 2.5 dB under the mean intensity's) over the retina does not change.
  o.size = {96, 1, 300};
  o.field_of_view.y() = 20e-6;
  o.tool.reset();
  o.voxel_type = VoxelType::kFloat32;
  const auto retina_mean_db = [&](double grain) {
    o.scanner.speckle_grain = grain;
    const Phantom p = MakePhantom(o);
    double sum = 0.0;
    int n = 0;
    for (std::int64_t ix = 0; ix < 96; ++ix) {
      for (std::int64_t k = 0; k < 300; ++k) {
        const double z = SampleDepth(p, k);
        if (z < p.surfaces[0].geometric.at(ix, 0) + 20e-6 ||
            z > p.surfaces[1].geometric.at(ix, 0) - 20e-6) {
          continue;
        }
        sum += p.volume.ValueAt(k, ix, 0);
        ++n;
      }
    }
    EXPECT_GT(n, 1500);
    return sum / n;
  };
  // About 300 speckle cells of 5.6 dB rms at grain 2: 0.3 dB of statistical spread. Blurring
  // the white field along the axis of one sample (or counting its kernels' energy) would raise
  // the mean by 3–4 dB here.
  EXPECT_NEAR(retina_mean_db(2.0), retina_mean_db(1.0), 1.5);
}

TEST(EyePhantom, RejectsBadOptions) {
  PhantomOptions o;
  o.size = {1, 8, 64};
  EXPECT_THROW((void)MakePhantom(o), std::invalid_argument);
  o.size = {16, 0, 64};
  EXPECT_THROW((void)MakePhantom(o), std::invalid_argument);
  o.size = {16, 8, 1};
  EXPECT_THROW((void)MakePhantom(o), std::invalid_argument);
  o.size = {16, 8, 64};
  o.field_of_view = {-1e-3, 1e-3, 1e-3};
  EXPECT_THROW((void)MakePhantom(o), std::invalid_argument);
  EXPECT_THROW((void)EyeKindFromString("middle"), std::invalid_argument);
  EXPECT_EQ(SurfaceLabels(EyeKind::kPosterior), (std::vector<std::string>{"ilm", "rpe"}));
}

}  // namespace
}  // namespace sclera
