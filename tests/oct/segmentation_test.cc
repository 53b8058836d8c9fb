#include "geometry/oct/segmentation.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <map>
#include <ostream>
#include <regex>
#include <stdexcept>
#include <string>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "geometry/oct/nrrd.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

constexpr double kUm = 1e-6;

struct Case {
  EyeKind kind;
  std::uint64_t seed;
  bool tool;
  bool optics;
  bool depth_fastest;
  // Lateral × lateral × depth samples; zero: the kind's test size.
  std::array<std::int64_t, 3> size = {0, 0, 0};
};

std::string Name(const Case& c);
void PrintTo(const Case& c, std::ostream* os);

std::string Name(const Case& c) {
  return std::string(ToString(c.kind)) + "_seed" + std::to_string(c.seed) +
         (c.tool ? "_tool" : "_notool") + (c.optics ? "_optics" : "_geometric") +
         (c.depth_fastest ? "_depthfirst" : "_depthlast") +
         (c.size[0] ? "_" + std::to_string(c.size[0]) + "x" + std::to_string(c.size[1]) + "x" +
                          std::to_string(c.size[2])
                    : "");
}

void PrintTo(const Case& c, std::ostream* os) { *os << Name(c); }

PhantomOptions Options(const Case& c) {
  PhantomOptions o;
  o.kind = c.kind;
  o.seed = c.seed;
  o.random_tool = c.tool;
  o.optics = c.optics;
  o.depth_fastest = c.depth_fastest;
  // Posterior: 6.5 µm samples; anterior: 23 µm (a 12 mm deep range over 512 samples).
  o.size = c.kind == EyeKind::kPosterior ? std::array<std::int64_t, 3>{128, 16, 384}
                                         : std::array<std::int64_t, 3>{128, 16, 512};
  if (c.size[0] > 0) o.size = c.size;
  return o;
}

// Surfaces that lie above others, pairwise, wherever both are found.
const std::vector<std::pair<std::string, std::string>> kOrder = {
    {"ilm", "rpe"},
    {"cornea_anterior", "cornea_posterior"},
    {"cornea_posterior", "iris_anterior"},
    {"cornea_posterior", "lens_anterior"},
    {"iris_anterior", "iris_posterior"},
    {"lens_anterior", "lens_posterior"}};

// The two surfaces of each tissue layer.
const std::vector<std::pair<std::string, std::string>> kTissues = {
    {"ilm", "rpe"},
    {"cornea_anterior", "cornea_posterior"},
    {"iris_anterior", "iris_posterior"},
    {"lens_anterior", "lens_posterior"}};

// Per-label figures of a segmentation against the phantom's image truth. A column counts as
// resolvable where its truth exists, no other surface's truth lies within 3 samples (where the
// phantom's iris rests against the cornea the two are one edge in the image), the truth's slope
// is within the method's 2 (image depth per lateral distance; the corneal sphere reaches its
// equator in the scan's corners) and such columns run for at least 8 A-scans (a surface glimpsed
// in a sliver is not one a smooth path can be asked to find).
struct LabelFigures {
  std::int64_t resolvable = 0, found = 0, swapped = 0, found_any = 0;
  double absolute_error = 0.0;  // [samples], summed over resolvable found columns
  std::int64_t shadowed = 0, found_in_shadow = 0;
  std::int64_t hidden = 0, found_hidden = 0;
  [[nodiscard]] double mae() const { return found ? absolute_error / found : 0.0; }
  [[nodiscard]] double found_fraction() const {
    return resolvable ? static_cast<double>(found) / resolvable : 1.0;
  }
};

std::map<std::string, LabelFigures> Evaluate(const Phantom& p,
                                             const std::vector<LabelledSurface>& found,
                                             const Phantom* without_tool) {
  const double dd = p.volume.spacing(p.volume.depth_axis());
  const double dx = p.volume.spacing(p.volume.lateral_axes()[0]);
  const std::int64_t nx = p.surfaces[0].image.sizes[0], ny = p.surfaces[0].image.sizes[1];
  std::map<std::string, LabelFigures> figures;
  // The surface on top of the tissue each surface bounds from below (−1: none).
  std::vector<int> tissue_top(found.size(), -1);
  for (std::size_t s = 0; s < found.size(); ++s) {
    for (const auto& [top, bottom] : kTissues) {
      if (found[s].label != bottom) continue;
      for (std::size_t o = 0; o < found.size(); ++o) {
        if (found[o].label == top) tissue_top[s] = static_cast<int>(o);
      }
    }
  }
  for (std::size_t s = 0; s < found.size(); ++s) {
    const HeightMap& t = p.surfaces[s].image;
    const HeightMap& f = found[s].depth;
    LabelFigures& fig = figures[found[s].label];
    std::vector<char> ok(static_cast<std::size_t>(nx * ny), 0);
    for (std::int64_t j = 0; j < ny; ++j) {
      for (std::int64_t i = 0; i < nx; ++i) {
        const float v = t.at(i, j);
        if (std::isnan(v)) continue;
        bool resolvable = true;
        for (std::size_t o = 0; o < found.size(); ++o) {
          if (o != s && std::abs(p.surfaces[o].image.at(i, j) - v) < 3 * dd) resolvable = false;
        }
        if (i > 0 && i + 1 < nx && !std::isnan(t.at(i - 1, j)) && !std::isnan(t.at(i + 1, j)) &&
            std::abs(t.at(i + 1, j) - t.at(i - 1, j)) > 2.0 * 2.0 * dx) {
          resolvable = false;
        }
        ok[i + nx * j] = resolvable;
      }
      for (std::int64_t i = 0; i < nx;) {
        if (!ok[i + nx * j]) {
          ++i;
          continue;
        }
        std::int64_t e = i;
        while (e < nx && ok[e + nx * j]) ++e;
        if (e - i < 8) std::fill(ok.begin() + i + nx * j, ok.begin() + e + nx * j, 0);
        i = e;
      }
    }
    for (std::int64_t k = 0; k < nx * ny; ++k) {
      const float v = t.values[k], w = f.values[k];
      if (!std::isnan(w)) ++fig.found_any;
      if (std::isnan(v)) {
        ++fig.hidden;
        if (!std::isnan(w)) ++fig.found_hidden;
      } else if (!std::isnan(w) && std::abs(w - v) > 3 * dd) {
        // Where the two truths are apart (≥ 3 samples), nearer the other's than its own.
        for (std::size_t o = 0; o < found.size(); ++o) {
          const float u = p.surfaces[o].image.values[k];
          if (o != s && std::abs(u - w) <= 3 * dd && std::abs(u - v) >= 3 * dd) {
            ++fig.swapped;
            break;
          }
        }
      }
      if (ok[k]) {
        ++fig.resolvable;
        if (!std::isnan(w)) {
          ++fig.found;
          fig.absolute_error += std::abs(w - v) / dd;
        }
      }
      // Under the tool's shadow: hidden with the tool, seen without it; counted inside the
      // shadow (both neighbours along the B-scan shadowed too), as its edge is blurred. Not
      // where the tool is inside the tissue this surface bounds (the phantom's random tool can
      // cut into the cornea: its upper surface is seen, this one is not), where the shadow's
      // border through the bright stroma is an edge like this surface's.
      if (without_tool != nullptr) {
        const auto shadowed = [&](std::int64_t m) {
          return std::isnan(t.values[m]) && !std::isnan(without_tool->surfaces[s].image.values[m]);
        };
        const std::int64_t i = k % nx;
        const bool in_tissue =
            tissue_top[s] >= 0 && !std::isnan(p.surfaces[tissue_top[s]].image.values[k]);
        if (!in_tissue && i > 0 && i + 1 < nx && shadowed(k) && shadowed(k - 1) &&
            shadowed(k + 1)) {
          ++fig.shadowed;
          if (!std::isnan(w)) ++fig.found_in_shadow;
        }
      }
    }
  }
  return figures;
}

class PhantomSegmentation : public ::testing::TestWithParam<Case> {};

TEST_P(PhantomSegmentation, FindsEveryVisibleSurfaceInOrderAndNothingInTheShadow) {
  const Case& c = GetParam();
  const Phantom p = MakePhantom(Options(c));
  Phantom without_tool;
  if (c.tool) {
    // The same eye without the instrument (the tool is drawn after the anatomy, so the anatomy
    // and its truth are the same): what the shadow hides.
    PhantomOptions o = Options(c);
    o.random_tool = false;
    without_tool = MakePhantom(o);
  }
  SegmentationOptions options;
  options.kind = c.kind;
  const std::vector<LabelledSurface> found = SegmentSurfaces(p.volume, options);
  ASSERT_EQ(found.size(), SurfaceLabels(c.kind).size());
  const auto figures = Evaluate(p, found, c.tool ? &without_tool : nullptr);

  for (std::size_t s = 0; s < found.size(); ++s) {
    const std::string& label = found[s].label;
    EXPECT_EQ(label, SurfaceLabels(c.kind)[s]);
    const LabelFigures& f = figures.at(label);
    std::printf(
        "  %-40s %-17s resolvable %5lld found %5.1f%% MAE %.2f px swapped %lld | "
        "shadow %lld (found %lld) hidden %lld (found %lld)\n",
        Name(c).c_str(), label.c_str(), static_cast<long long>(f.resolvable),
        100.0 * f.found_fraction(), f.mae(), static_cast<long long>(f.swapped),
        static_cast<long long>(f.shadowed), static_cast<long long>(f.found_in_shadow),
        static_cast<long long>(f.hidden), static_cast<long long>(f.found_hidden));
    if (f.resolvable >= 50) {
      EXPECT_LE(f.mae(), 2.0) << label;
      EXPECT_GE(f.found_fraction(), 0.90) << label;
    }
    // A found value near another surface's truth and not its own: a label swap.
    EXPECT_LE(f.swapped, std::max<std::int64_t>(2, f.found_any / 100)) << label;
    if (f.shadowed >= 10) {
      EXPECT_LE(f.found_in_shadow, f.shadowed / 20) << label << ": found under the tool's shadow";
    }
  }
  // The iris' posterior surface lies in its own shadow (the phantom hides it everywhere): it is
  // left NaN rather than guessed.
  if (c.kind == EyeKind::kAnterior) {
    const LabelFigures& ip = figures.at("iris_posterior");
    EXPECT_LE(ip.found_hidden, ip.hidden / 50);
    // The lens behind the iris is hidden: no lens_anterior where the truth has the iris.
    const HeightMap& iris = p.surfaces[2].image;
    const HeightMap& lens_truth = p.surfaces[4].image;
    const HeightMap& lens = found[4].depth;
    std::int64_t behind = 0, found_behind = 0;
    for (std::size_t k = 0; k < lens.values.size(); ++k) {
      if (std::isnan(iris.values[k]) || !std::isnan(lens_truth.values[k])) continue;
      ++behind;
      if (!std::isnan(lens.values[k])) ++found_behind;
    }
    EXPECT_LE(found_behind, std::max<std::int64_t>(3, behind / 50));
  }
  // Order: wherever both surfaces of a pair are found, the upper one is above.
  std::map<std::string, const HeightMap*> by_label;
  for (const LabelledSurface& s : found) by_label[s.label] = &s.depth;
  for (const auto& [upper, lower] : kOrder) {
    if (!by_label.count(upper) || !by_label.count(lower)) continue;
    const HeightMap& a = *by_label[upper];
    const HeightMap& b = *by_label[lower];
    for (std::size_t k = 0; k < a.values.size(); ++k) {
      if (std::isnan(a.values[k]) || std::isnan(b.values[k])) continue;
      ASSERT_LT(a.values[k], b.values[k]) << upper << " below " << lower << " at " << k;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(
    Eyes, PhantomSegmentation,
    ::testing::Values(
        // Every combination of tool × optics × axis order once per kind, each with its own seed.
        Case{EyeKind::kPosterior, 1, false, false, true},
        Case{EyeKind::kPosterior, 2, false, true, false},
        Case{EyeKind::kPosterior, 3, true, false, false},
        Case{EyeKind::kPosterior, 4, true, true, true},
        Case{EyeKind::kPosterior, 5, false, false, false},
        Case{EyeKind::kPosterior, 6, true, true, false},
        Case{EyeKind::kPosterior, 7, false, true, true},
        Case{EyeKind::kPosterior, 8, true, false, true},
        // Finer sampling (the coarse-to-fine search): 2.4 µm / 11.7 µm samples in depth.
        Case{EyeKind::kPosterior, 9, true, true, true, {256, 8, 1024}},
        Case{EyeKind::kPosterior, 10, true, false, true, {512, 4, 1024}},
        Case{EyeKind::kAnterior, 1, false, false, true},
        Case{EyeKind::kAnterior, 2, false, true, false},
        Case{EyeKind::kAnterior, 3, true, false, false},
        Case{EyeKind::kAnterior, 4, true, true, true},
        Case{EyeKind::kAnterior, 5, false, false, false},
        Case{EyeKind::kAnterior, 6, true, true, false},
        Case{EyeKind::kAnterior, 7, false, true, true},
        Case{EyeKind::kAnterior, 8, true, false, true},
        Case{EyeKind::kAnterior, 9, true, false, true, {256, 8, 1024}},
        Case{EyeKind::kAnterior, 10, false, true, false, {512, 4, 1024}}),
    [](const ::testing::TestParamInfo<Case>& info) { return Name(info.param); });

PhantomOptions Small(EyeKind kind, std::uint64_t seed) {
  PhantomOptions o;
  o.kind = kind;
  o.seed = seed;
  o.size = {64, 6, 256};
  o.random_tool = true;
  return o;
}

bool SameMaps(const std::vector<LabelledSurface>& a, const std::vector<LabelledSurface>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t s = 0; s < a.size(); ++s) {
    const auto& u = a[s].depth.values;
    const auto& v = b[s].depth.values;
    if (a[s].label != b[s].label || u.size() != v.size()) return false;
    for (std::size_t k = 0; k < u.size(); ++k) {
      if (std::isnan(u[k]) != std::isnan(v[k]) || (!std::isnan(u[k]) && u[k] != v[k])) {
        return false;
      }
    }
  }
  return true;
}

TEST(Segmentation, GivesTheSameSurfacesWhateverTheAxisOrderAndThreadCount) {
  for (const EyeKind kind : {EyeKind::kPosterior, EyeKind::kAnterior}) {
    PhantomOptions o = Small(kind, 21);
    const Phantom first = MakePhantom(o);
    o.depth_fastest = false;
    const Phantom last = MakePhantom(o);
    SegmentationOptions options;
    options.kind = kind;
    options.threads = 1;
    const auto reference = SegmentSurfaces(first.volume, options);
    EXPECT_TRUE(SameMaps(reference, SegmentSurfaces(last.volume, options)));
    for (const int threads : {2, 3}) {
      options.threads = threads;
      EXPECT_TRUE(SameMaps(reference, SegmentSurfaces(first.volume, options))) << threads;
    }
    // A third order, built here: (lateral x, depth, lateral y), with the depth axis in the
    // middle; the lateral axes keep their order, so the maps are the same.
    const Volume& v = first.volume;
    const std::int64_t nd = v.size(0), nx = v.size(1), ny = v.size(2);
    Eigen::Matrix3d directions;
    directions << v.directions().col(1), v.directions().col(0), v.directions().col(2);
    Volume middle(v.type(), {nx, nd, ny}, v.origin(), directions);
    for (std::int64_t y = 0; y < ny; ++y) {
      for (std::int64_t d = 0; d < nd; ++d) {
        for (std::int64_t x = 0; x < nx; ++x) {
          middle.SetValue(middle.Offset(x, d, y), v.ValueAt(d, x, y));
        }
      }
    }
    ASSERT_EQ(middle.depth_axis(), 1);
    options.threads = 2;
    EXPECT_TRUE(SameMaps(reference, SegmentSurfaces(middle, options)));
  }
}

TEST(Segmentation, MapsLieOnTheVolumesLateralGrid) {
  const Phantom p = MakePhantom(Small(EyeKind::kPosterior, 4));
  SegmentationOptions options;
  const auto found = SegmentSurfaces(p.volume, options);
  for (std::size_t s = 0; s < found.size(); ++s) {
    const HeightMap& f = found[s].depth;
    const HeightMap& t = p.surfaces[s].image;
    EXPECT_EQ(f.sizes, t.sizes);
    EXPECT_LT((f.origin - t.origin).norm(), 1e-15);
    EXPECT_LT((f.directions - t.directions).norm(), 1e-15);
    EXPECT_EQ(f.values.size(), t.values.size());
  }
}

TEST(Segmentation, UintAndFloatVoxelsAgree) {
  // The same scan stored as 16-bit levels and as dB: the surfaces agree to a sample.
  PhantomOptions o = Small(EyeKind::kPosterior, 6);
  o.random_tool = false;
  const Phantom as_uint8 = MakePhantom(o);
  o.voxel_type = VoxelType::kUInt16;
  const Phantom as_uint16 = MakePhantom(o);
  o.voxel_type = VoxelType::kFloat32;
  const Phantom as_float = MakePhantom(o);
  const SegmentationOptions options;
  const auto a = SegmentSurfaces(as_uint8.volume, options);
  const double dd = as_uint8.volume.spacing(0);
  for (const Phantom* other : {&as_uint16, &as_float}) {
    const auto b = SegmentSurfaces(other->volume, options);
    for (std::size_t s = 0; s < a.size(); ++s) {
      double error = 0.0;
      std::int64_t both = 0, either = 0;
      for (std::size_t k = 0; k < a[s].depth.values.size(); ++k) {
        const float u = a[s].depth.values[k], v = b[s].depth.values[k];
        if (!std::isnan(u) || !std::isnan(v)) ++either;
        if (std::isnan(u) || std::isnan(v)) continue;
        ++both;
        error += std::abs(u - v) / dd;
      }
      EXPECT_GE(both, either * 95 / 100) << a[s].label;
      EXPECT_LE(error / std::max<std::int64_t>(1, both), 1.0) << a[s].label;
    }
  }
}

TEST(Segmentation, RejectsBadArguments) {
  const SegmentationOptions options;
  EXPECT_THROW((void)SegmentSurfaces(Volume(), options), std::invalid_argument);
  // Axis 0 along z_M (the depth axis), axes 1 and 2 across.
  Eigen::Matrix3d steps;
  steps << 0, 20 * kUm, 0,  //
      0, 0, 20 * kUm,       //
      10 * kUm, 0, 0;
  const Volume shallow(VoxelType::kUInt8, {4, 20, 20}, Eigen::Vector3d::Zero(), steps);
  try {
    (void)SegmentSurfaces(shallow, options);
    ADD_FAILURE() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_TRUE(std::regex_search(e.what(), std::regex("4 samples along its depth axis 0, "
                                                       "expected at least 8")))
        << e.what();
  }
  const Volume fine(VoxelType::kUInt8, {32, 8, 8}, Eigen::Vector3d::Zero(), steps);
  for (const auto& [field, set] :
       std::vector<std::pair<std::string, std::function<void(SegmentationOptions*)>>>{
           {"threads", [](SegmentationOptions* o) { o->threads = -1; }},
           {"display_range_db", [](SegmentationOptions* o) { o->display_range_db = 0.0; }},
           {"axial_resolution", [](SegmentationOptions* o) { o->axial_resolution = -1.0; }},
           {"lateral_smoothing",
            [](SegmentationOptions* o) { o->lateral_smoothing = std::nan(""); }}}) {
    SegmentationOptions bad;
    set(&bad);
    try {
      (void)SegmentSurfaces(fine, bad);
      ADD_FAILURE() << field;
    } catch (const std::invalid_argument& e) {
      EXPECT_TRUE(std::regex_search(e.what(), std::regex(field))) << e.what();
    }
  }
}

TEST(Segmentation, WritesOneNrrdPerLabel) {
  const Phantom p = MakePhantom(Small(EyeKind::kPosterior, 8));
  const auto found = SegmentSurfaces(p.volume, SegmentationOptions{});
  const std::filesystem::path dir = test::TempDir("segmentation_nrrd") / "out";
  const auto files = WriteSegmentation(found, dir);
  ASSERT_EQ(files.size(), found.size());
  for (std::size_t s = 0; s < found.size(); ++s) {
    EXPECT_EQ(files[s], dir / (found[s].label + ".nrrd"));
    const HeightMap back = ReadHeightMapNrrd(files[s]);
    ASSERT_EQ(back.sizes, found[s].depth.sizes);
    EXPECT_LT((back.origin - found[s].depth.origin).norm(), 1e-12);
    for (std::size_t k = 0; k < back.values.size(); ++k) {
      const float a = found[s].depth.values[k], b = back.values[k];
      ASSERT_EQ(std::isnan(a), std::isnan(b)) << k;
      if (!std::isnan(a)) {
        ASSERT_NEAR(a, b, 1e-9) << k;
      }
    }
  }
  std::vector<LabelledSurface> bad = found;
  bad[0].label = "../escape";
  EXPECT_THROW((void)WriteSegmentation(bad, dir), std::invalid_argument);
  bad[0].label = found[1].label;
  EXPECT_THROW((void)WriteSegmentation(bad, dir), std::invalid_argument);
}

TEST(Segmentation, PicturesShowTheSurfacesInTheirColours) {
  const Phantom p = MakePhantom(Small(EyeKind::kAnterior, 2));
  const auto found = SegmentSurfaces(p.volume, SegmentationOptions{.kind = EyeKind::kAnterior});
  SegmentationPictureOptions options;
  for (const SurfaceTruth& t : p.surfaces) options.truth.push_back({t.label, t.image});
  options.bscans = {3};
  const std::filesystem::path dir = test::TempDir("segmentation_pictures");
  const auto files = WriteSegmentationPictures(p.volume, found, dir, options);
  std::vector<std::string> names;
  for (const auto& f : files) names.push_back(f.filename().string());
  EXPECT_EQ(names, (std::vector<std::string>{"bscan_3.png", "enface_depth.png",
                                             "enface_thickness.png", "enface_mean.png"}));
  const cv::Mat bscan = cv::imread((dir / "bscan_3.png").string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(bscan.empty());
  EXPECT_GE(bscan.cols, p.volume.size(1));
  EXPECT_GE(bscan.rows, p.volume.size(0));
  // The cornea's anterior surface is drawn in red (BGR 60, 60, 255) below the legend: at
  // least a pixel per A-scan on the gray B-scan.
  std::int64_t red = 0;
  for (int y = 120; y < bscan.rows; ++y) {
    for (int x = 0; x < bscan.cols; ++x) {
      const cv::Vec3b c = bscan.at<cv::Vec3b>(y, x);
      if (c[2] > 150 && c[2] > std::max(c[0], c[1]) + 80) ++red;
    }
  }
  EXPECT_GT(red, p.volume.size(1));
  for (const char* name : {"enface_depth.png", "enface_thickness.png", "enface_mean.png"}) {
    const cv::Mat m = cv::imread((dir / name).string(), cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(m.empty()) << name;
    EXPECT_GE(m.cols, p.volume.size(1)) << name;
  }
  options.bscans = {6};
  EXPECT_THROW((void)WriteSegmentationPictures(p.volume, found, dir, options),
               std::invalid_argument);
}

}  // namespace
}  // namespace sclera
