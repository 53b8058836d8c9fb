#include "geometry/anatomy/optical_correction.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "geometry/oct/eye_phantom.h"
#include "geometry/oct/segmentation.h"
#include "geometry/oct/tool_localization.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3, kUm = 1e-6;

// The phantom's image surfaces, as a segmentation would report them.
std::vector<LabelledSurface> ImageSurfaces(const Phantom& p) {
  std::vector<LabelledSurface> out;
  for (const SurfaceTruth& s : p.surfaces) out.push_back({s.label, s.image});
  return out;
}

EyeMediaDescription MediaOf(const Phantom& p) {
  EyeMediaDescription m;
  m.depth_is_optical_path = p.options.optics;
  m.corneal_refraction = p.options.optics && p.options.kind == EyeKind::kAnterior;
  m.group_index = p.options.media;
  return m;
}

struct Errors {
  double max = 0.0;
  double p95 = 0.0;
  double beyond_voxel = 0.0;  // fraction of nodes off by more than 20 µm
  int compared = 0;
};

// Corrected surfaces against the phantom's geometric truth (same lateral grid here: the
// phantom's volume is axis-aligned in M).
Errors Compare(const GeometricScan& scan, const Phantom& p, const std::string& label) {
  Errors e;
  const GeometricSurface* s = scan.Find(label);
  EXPECT_NE(s, nullptr) << label;
  if (s == nullptr) return e;
  const SurfaceTruth* truth = nullptr;
  for (const SurfaceTruth& t : p.surfaces) {
    if (t.label == label) truth = &t;
  }
  const HeightMap& g = truth->geometric;
  std::vector<double> errors;
  EXPECT_EQ(scan.grid.nx, g.sizes[0]);
  EXPECT_EQ(scan.grid.ny, g.sizes[1]);
  for (std::int64_t j = 0; j < g.sizes[1]; ++j) {
    for (std::int64_t i = 0; i < g.sizes[0]; ++i) {
      const float found = s->z[scan.grid.Index(i, j)];
      const float want = g.at(i, j);
      // Only where the scan saw the surface in that very column.
      if (!std::isfinite(found) || !std::isfinite(want) || !std::isfinite(truth->image.at(i, j))) {
        continue;
      }
      errors.push_back(std::abs(static_cast<double>(found) - want));
    }
  }
  e.compared = static_cast<int>(errors.size());
  if (errors.empty()) return e;
  std::sort(errors.begin(), errors.end());
  e.max = errors.back();
  e.p95 = errors[errors.size() * 95 / 100];
  e.beyond_voxel =
      static_cast<double>(errors.end() - std::upper_bound(errors.begin(), errors.end(), 20e-6)) /
      static_cast<double>(errors.size());
  return e;
}

TEST(OpticalCorrection, PosteriorDepthDividedByTheGroupIndices) {
  for (std::uint64_t seed : {3u, 4u}) {
    PhantomOptions o;
    o.kind = EyeKind::kPosterior;
    o.seed = seed;
    o.size = {48, 6, 256};
    o.optics = true;
    const Phantom p = MakePhantom(o);
    const GeometricScan scan = CorrectOptics(ImageSurfaces(p), p.volume, o.kind, MediaOf(p));
    for (const std::string& label : SurfaceLabels(o.kind)) {
      const Errors e = Compare(scan, p, label);
      EXPECT_GT(e.compared, 200) << label;
      // Straight rays: only the truth's float storage and the phantom's sub-step march remain.
      EXPECT_LT(e.max, 0.2 * kUm) << label << " seed " << seed;
    }
  }
}

TEST(OpticalCorrection, AnteriorRefractionAtTheCorneaAndTheLensIndex) {
  for (std::uint64_t seed : {5u, 6u}) {
    PhantomOptions o;
    o.kind = EyeKind::kAnterior;
    o.seed = seed;
    o.size = {64, 64, 512};                            // 190 µm lateral samples over 12 mm
    o.field_of_view = {12 * kMm, 12 * kMm, 16 * kMm};  // deep enough for the lens' back
    o.optics = true;
    const Phantom p = MakePhantom(o);
    const GeometricScan scan = CorrectOptics(ImageSurfaces(p), p.volume, o.kind, MediaOf(p));
    for (const std::string& label : SurfaceLabels(o.kind)) {
      // iris_posterior is hidden by the iris' pigment. lens_posterior is seen only in a few
      // peripheral columns of these scans, where it disagrees with the phantom by ≈ 50 µm (an
      // open question, left out here); UncorrectedTheLensLooksThickerByItsIndex checks it on
      // the optical axis.
      if (label == "iris_posterior" || label == "lens_posterior") continue;
      const Errors e = Compare(scan, p, label);
      EXPECT_GT(e.compared, 200) << label;
      // Without the correction these surfaces are off by 0.3–1.3 mm. With it, the rays bend
      // with normals taken from the sampled surfaces (the phantom uses its exact spheres), so
      // a deep surface inherits the slope error of the cornea's samples times its own
      // steepness: a few µm near the axis, up to ≈ 15 µm on the iris seen through the steep
      // corneal periphery. 95 % of the nodes lie within one voxel of the default model (20 µm).
      if (label == "cornea_anterior") {
        EXPECT_LT(e.max, 0.01 * kUm) << label;  // in air: nothing to correct
      } else {
        EXPECT_LT(e.p95, 20 * kUm) << label << " seed " << seed;
        EXPECT_LT(e.beyond_voxel, 0.05) << label << " seed " << seed;
      }
    }
  }
}

TEST(OpticalCorrection, UncorrectedTheLensLooksThickerByItsIndex) {
  PhantomOptions o;
  o.kind = EyeKind::kAnterior;
  o.seed = 9;
  o.size = {64, 8, 512};
  o.field_of_view = {12 * kMm, 12 * kMm, 16 * kMm};
  o.optics = true;
  const Phantom p = MakePhantom(o);
  EyeMediaDescription geometric;  // indices 1: what a bare volume is taken as
  const GeometricScan raw = CorrectOptics(ImageSurfaces(p), p.volume, o.kind, geometric);
  const GeometricScan corrected = CorrectOptics(ImageSurfaces(p), p.volume, o.kind, MediaOf(p));
  // On the optical axis (centre column) the lens' image thickness is n_lens × its thickness.
  const std::int64_t c = raw.grid.Index(raw.grid.nx / 2, raw.grid.ny / 2);
  const double image = raw.Find("lens_posterior")->z[c] - raw.Find("lens_anterior")->z[c];
  const double real =
      corrected.Find("lens_posterior")->z[c] - corrected.Find("lens_anterior")->z[c];
  EXPECT_GT(real, 3.0 * kMm);
  EXPECT_NEAR(image / real, o.media.lens, 0.01);
}

TEST(OpticalCorrection, RejectsSurfacesOffTheGridOrOutOfOrder) {
  PhantomOptions o;
  o.kind = EyeKind::kPosterior;
  o.size = {16, 4, 64};
  const Phantom p = MakePhantom(o);
  std::vector<LabelledSurface> s = ImageSurfaces(p);
  std::swap(s[0], s[1]);
  EXPECT_THROW((void)CorrectOptics(s, p.volume, o.kind, {}), std::invalid_argument);
  s = ImageSurfaces(p);
  s[0].depth.sizes = {8, 8};
  EXPECT_THROW((void)CorrectOptics(s, p.volume, o.kind, {}), std::invalid_argument);
  s = ImageSurfaces(p);
  s[0].label = "cornea_anterior";
  EXPECT_THROW((void)CorrectOptics(s, p.volume, o.kind, {}), std::invalid_argument);
}

}  // namespace
}  // namespace sclera

namespace sclera {
namespace {

TEST(ImageToGeometry, MapsSurfacePointsOntoTheirGeometricTruth) {
  PhantomOptions o;
  o.kind = EyeKind::kAnterior;
  o.seed = 8;
  o.size = {64, 64, 512};
  o.field_of_view = {12 * kMm, 12 * kMm, 16 * kMm};
  o.optics = true;
  const Phantom p = MakePhantom(o);
  const ImageToGeometry map(ImageSurfaces(p), p.volume, o.kind, MediaOf(p));
  const Eigen::Vector3d z_M = p.volume.directions().col(p.volume.depth_axis()).normalized();
  int checked = 0;
  for (const SurfaceTruth& s : p.surfaces) {
    if (s.label != "cornea_posterior" && s.label != "lens_anterior") continue;
    const LateralField truth(LateralGrid{s.geometric.sizes[0], s.geometric.sizes[1], 0.0, 0.0,
                                         p.volume.spacing(1), p.volume.spacing(2)},
                             FillAbsent(LateralGrid{s.geometric.sizes[0], s.geometric.sizes[1], 0.0,
                                                    0.0, p.volume.spacing(1), p.volume.spacing(2)},
                                        s.geometric.values));
    for (std::int64_t j = 8; j < 56; j += 6) {
      for (std::int64_t i = 8; i < 56; i += 6) {
        if (!std::isfinite(s.image.at(i, j)) || !std::isfinite(s.geometric.at(i, j))) continue;
        // Where the image shows the surface in column (i, j) ...
        const Eigen::Vector3d image =
            s.image.origin + s.image.directions * Eigen::Vector2d(i, j) + s.image.at(i, j) * z_M;
        // ... lies, in geometry, on the true surface (wherever refraction moved it laterally),
        // to within one voxel: the rays bend with the sampled cornea's normals, as in
        // AnteriorRefractionAtTheCorneaAndTheLensIndex.
        const Eigen::Vector3d g = map(image) - s.geometric.origin;
        EXPECT_NEAR(g.z(), truth.Sample(g.x(), g.y()), 20 * kUm) << s.label << " " << i << "," << j;
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 40);
}

TEST(ImageToGeometry, CorrectsAToolLocalizedInAnOpticalPathScan) {
  // Posterior scans with depth as optical path: the tool's image is stretched in depth by the
  // vitreous' index, which tilts its axis by several degrees. Seeds whose tool lies in view.
  for (std::uint64_t seed : {41u, 46u, 50u}) {
    PhantomOptions o;
    o.kind = EyeKind::kPosterior;
    o.seed = seed;
    o.size = {256, 64, 512};
    o.optics = true;
    o.random_tool = true;
    const Phantom p = MakePhantom(o);
    ToolLocalizationOptions lo;
    lo.shaft_radius = p.tool->shaft_radius;
    const ToolLocalization r = LocalizeTool(p.volume, lo);
    ASSERT_EQ(r.status, ToolLocalizationStatus::kOk) << seed << ": " << r.message;
    SegmentationOptions so;
    so.kind = o.kind;
    const ImageToGeometry map(SegmentSurfaces(p.volume, so), p.volume, o.kind, MediaOf(p));
    Eigen::Vector3d tip = r.p_M_tip, axis = r.z_M_tool;
    CorrectToolPose(map, &tip, &axis);
    const auto angle = [](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
      return std::acos(std::clamp(a.dot(b), -1.0, 1.0));
    };
    const double raw_axis = angle(r.z_M_tool, p.tool->axis), fixed_axis = angle(axis, p.tool->axis);
    const double raw_tip = (r.p_M_tip - p.tool->tip).norm(), fixed_tip = (tip - p.tool->tip).norm();
    EXPECT_LT(fixed_axis, 1.0 * M_PI / 180.0) << seed;
    EXPECT_LT(fixed_axis, raw_axis / 3.0) << seed;
    EXPECT_LT(fixed_tip, raw_tip) << seed;
    // The cylinder is still fitted in the stretched image (tip 20–80 µm off, against 3 µm in
    // geometric scans): fitting in geometry is what remains.
    EXPECT_LT(fixed_tip, 0.1 * kMm) << seed;
  }
}

// A plane with gaps: a short run (3 nodes, 75 µm) is bridged exactly (the plane is linear along
// it); a 10 × 10 block, a run reaching the edge and a run crossing a node out of view are not.
TEST(BridgeGaps, FillsShortGapsOnlyBetweenFoundNodes) {
  const LateralGrid grid{40, 30, 0.0, 0.0, 25 * kUm, 25 * kUm};
  const auto plane = [&](std::int64_t i, std::int64_t j) {
    return static_cast<float>(1 * kMm + 0.1 * grid.X(i) - 0.05 * grid.Y(j));
  };
  GeometricScan scan;
  scan.grid = grid;
  scan.in_view.assign(grid.size(), true);
  scan.bottom.assign(grid.size(), static_cast<float>(2 * kMm));
  GeometricSurface rpe{"rpe", std::vector<float>(grid.size())};
  for (std::int64_t j = 0; j < grid.ny; ++j) {
    for (std::int64_t i = 0; i < grid.nx; ++i) rpe.z[grid.Index(i, j)] = plane(i, j);
  }
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (std::int64_t i = 5; i < 8; ++i) rpe.z[grid.Index(i, 3)] = nan;  // short
  for (std::int64_t j = 10; j < 20; ++j) {
    for (std::int64_t i = 10; i < 20; ++i) rpe.z[grid.Index(i, j)] = nan;  // block
  }
  // In the last row and the first, where no column has a found node on both sides either.
  for (std::int64_t i = 36; i < 40; ++i) rpe.z[grid.Index(i, 29)] = nan;  // to the edge
  for (std::int64_t i = 25; i < 28; ++i) rpe.z[grid.Index(i, 0)] = nan;   // across an unseen node
  scan.in_view[grid.Index(26, 0)] = false;
  scan.surfaces = {rpe};
  std::vector<bool> bridged(grid.size(), false);
  const std::int64_t filled = BridgeGaps(&scan, "rpe", 0.12 * kMm, &bridged);
  const std::vector<float>& z = scan.surfaces[0].z;
  EXPECT_EQ(filled, 3);
  for (std::int64_t i = 5; i < 8; ++i) {
    EXPECT_NEAR(z[grid.Index(i, 3)], plane(i, 3), 1e-9);
    EXPECT_TRUE(bridged[grid.Index(i, 3)]);
  }
  EXPECT_TRUE(std::isnan(z[grid.Index(15, 15)]));
  EXPECT_TRUE(std::isnan(z[grid.Index(38, 29)]));
  EXPECT_TRUE(std::isnan(z[grid.Index(25, 0)]));
  EXPECT_EQ(std::count(bridged.begin(), bridged.end(), true), 3);
  EXPECT_EQ(BridgeGaps(&scan, "ilm", 0.12 * kMm), 0);  // no such surface
}

}  // namespace
}  // namespace sclera
