// The anatomy model of segmented synthetic eyes against the eyes' ground truth.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>

#include <gtest/gtest.h>

#include "geometry/anatomy/anatomy_model.h"
#include "geometry/oct/eye_phantom.h"
#include "geometry/oct/segmentation.h"

namespace sclera {
namespace {

constexpr double kUm = 1e-6, kMm = 1e-3;

struct Stats {
  double median = 0.0, p95 = 0.0;
  int n = 0;
};

Stats Of(std::vector<double> e) {
  Stats s;
  s.n = static_cast<int>(e.size());
  if (e.empty()) return s;
  std::sort(e.begin(), e.end());
  s.median = e[e.size() / 2];
  s.p95 = e[e.size() * 95 / 100];
  return s;
}

// The truth surface where the scan sees it, as points in M, upsampled 4× bilinearly between
// its columns (so that the distance to the point set is the distance to the surface to well
// under a micrometre). Where it is hidden (under the iris, in a shadow) the model has unknown,
// not this tissue.
std::vector<Eigen::Vector3d> TruthPoints(const Phantom& p, const std::string& label) {
  const SurfaceTruth* truth = nullptr;
  for (const SurfaceTruth& s : p.surfaces) {
    if (s.label == label) truth = &s;
  }
  const HeightMap& g = truth->geometric;
  const Eigen::Vector3d z_M = p.volume.directions().col(p.volume.depth_axis()).normalized();
  std::vector<Eigen::Vector3d> out;
  constexpr int kUp = 4;
  for (std::int64_t j = 0; j + 1 < g.sizes[1]; ++j) {
    for (std::int64_t i = 0; i + 1 < g.sizes[0]; ++i) {
      const float z00 = g.at(i, j), z10 = g.at(i + 1, j), z01 = g.at(i, j + 1),
                  z11 = g.at(i + 1, j + 1);
      const HeightMap& seen = truth->image;
      if (!std::isfinite(z00) || !std::isfinite(z10) || !std::isfinite(z01) ||
          !std::isfinite(z11) || !std::isfinite(seen.at(i, j)) ||
          !std::isfinite(seen.at(i + 1, j)) || !std::isfinite(seen.at(i, j + 1)) ||
          !std::isfinite(seen.at(i + 1, j + 1))) {
        continue;
      }
      for (int b = 0; b < kUp; ++b) {
        for (int a = 0; a < kUp; ++a) {
          const double u = static_cast<double>(a) / kUp, v = static_cast<double>(b) / kUp;
          const double z =
              (1 - u) * (1 - v) * z00 + u * (1 - v) * z10 + (1 - u) * v * z01 + u * v * z11;
          out.push_back(g.origin + g.directions * Eigen::Vector2d(i + u, j + v) + z * z_M);
        }
      }
    }
  }
  return out;
}

double Nearest(const std::vector<Eigen::Vector3d>& pts, const Eigen::Vector3d& p) {
  double best = INFINITY;
  for (const Eigen::Vector3d& q : pts) best = std::min(best, (q - p).squaredNorm());
  return std::sqrt(best);
}

// Segment a scan with optics (optical-path depth, and corneal refraction for the anterior
// segment), build its model, and compare the distance from points in the fluid to the first
// tissue below them with the distance to the truth surface.
// `side`: −1 samples above the surface (toward sample 0), +1 below it.
Stats DistanceErrors(EyeKind kind, std::uint64_t seed, const std::string& surface, Tissue label,
                     const PhantomOptions& base, double side = -1.0) {
  PhantomOptions o = base;
  o.kind = kind;
  o.seed = seed;
  o.optics = true;
  const Phantom p = MakePhantom(o);
  SegmentationOptions seg;
  seg.kind = kind;
  AnatomyInput input;
  input.surfaces = SegmentSurfaces(p.volume, seg);
  input.volume = &p.volume;
  input.kind = kind;
  input.media.depth_is_optical_path = true;
  input.media.corneal_refraction = kind == EyeKind::kAnterior;
  input.media.group_index = o.media;
  AnatomyOptions options;
  options.build_octree = false;
  const AnatomyModel model = BuildAnatomy(input, options);
  const std::vector<Eigen::Vector3d> truth = TruthPoints(p, surface);
  const SurfaceTruth* t = nullptr;
  for (const SurfaceTruth& s : p.surfaces) {
    if (s.label == surface) t = &s;
  }
  const HeightMap& g = t->geometric;
  const Eigen::Vector3d z_M = p.volume.directions().col(p.volume.depth_axis()).normalized();
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> height(0.05 * kMm, 0.6 * kMm);
  std::vector<double> errors;
  for (std::int64_t j = 2; j + 2 < g.sizes[1]; j += 3) {
    for (std::int64_t i = 4; i + 4 < g.sizes[0]; i += 7) {
      // Columns well inside the part of the surface the scan sees: at its edges (the pupil's
      // margin, a shadow's) what is nearest is a matter of visibility, not of distance.
      bool interior = true;
      for (std::int64_t b = std::max<std::int64_t>(0, j - 2); b <= std::min(g.sizes[1] - 1, j + 2);
           ++b) {
        for (std::int64_t a = std::max<std::int64_t>(0, i - 6);
             a <= std::min(g.sizes[0] - 1, i + 6); ++a) {
          interior = interior && std::isfinite(g.at(a, b)) && std::isfinite(t->image.at(a, b));
        }
      }
      if (!interior) continue;
      const Eigen::Vector3d p_M =
          g.origin + g.directions * Eigen::Vector2d(i, j) + (g.at(i, j) + side * height(rng)) * z_M;
      if (!IsFree(model.LabelAt(p_M))) continue;  // not in the fluid (a shadow's column)
      const double want = Nearest(truth, p_M);
      errors.push_back(std::abs(model.SignedDistance(label, p_M).distance - want));
      if (std::getenv("SCLERA_TEST_VERBOSE"))
        std::printf("%s %.2f um\n", surface.c_str(), errors.back() * 1e6);
    }
  }
  return Of(errors);
}

TEST(AnatomyOfSyntheticEyes, DistanceToTheRetinaAgreesWithTheTruth) {
  PhantomOptions o;
  o.size = {128, 24, 384};  // 47 µm × 250 µm lateral, 6.5 µm axial samples
  o.random_tool = true;
  for (std::uint64_t seed : {21u, 22u}) {
    const Stats s = DistanceErrors(EyeKind::kPosterior, seed, "ilm", Tissue::kRetina, o);
    EXPECT_GT(s.n, 60);
    // Segmentation places the ILM to ≈ 1 axial sample (6.5 µm here); the model adds nothing
    // but its interpolation. One voxel of the default model (20 µm) is the bound.
    EXPECT_LT(s.median, 6.5 * kUm) << seed;
    EXPECT_LT(s.p95, 6.5 * kUm + 20 * kUm) << seed;
  }
}

TEST(AnatomyOfSyntheticEyes, DistanceToTheLensAndCorneaThroughTheCorneaAgreesWithTheTruth) {
  PhantomOptions o;
  o.size = {128, 32, 768};  // 94 µm × 375 µm lateral, 15.6 µm axial samples over 12 mm
  for (std::uint64_t seed : {31u}) {
    const Stats lens =
        DistanceErrors(EyeKind::kAnterior, seed, "lens_anterior", Tissue::kCapsule, o);
    EXPECT_GT(lens.n, 20);
    EXPECT_LT(lens.median, 15.6 * kUm) << seed;
    EXPECT_LT(lens.p95, 15.6 * kUm + 20 * kUm) << seed;
    // From the aqueous up to the corneal endothelium, seen through the cornea's front surface.
    const Stats cornea =
        DistanceErrors(EyeKind::kAnterior, seed, "cornea_posterior", Tissue::kCornea, o, +1.0);
    EXPECT_GT(cornea.n, 20);
    EXPECT_LT(cornea.median, 15.6 * kUm) << seed;
    EXPECT_LT(cornea.p95, 15.6 * kUm + 20 * kUm) << seed;
  }
}

}  // namespace
}  // namespace sclera
