#include "geometry/oct/eye_phantom.h"

#include <cmath>
#include <numbers>
#include <numeric>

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

TEST(EyePhantom, RejectsBadOptions) {
  PhantomOptions o;
  o.size = {1, 8, 64};
  EXPECT_THROW((void)MakePhantom(o), std::invalid_argument);
  o.size = {16, 8, 64};
  o.field_of_view = {-1e-3, 1e-3, 1e-3};
  EXPECT_THROW((void)MakePhantom(o), std::invalid_argument);
  EXPECT_THROW((void)EyeKindFromString("middle"), std::invalid_argument);
  EXPECT_EQ(SurfaceLabels(EyeKind::kPosterior), (std::vector<std::string>{"ilm", "rpe"}));
}

}  // namespace
}  // namespace sclera
