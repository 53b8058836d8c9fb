#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <regex>
#include <stdexcept>
#include <string>

#include <gtest/gtest.h>

#include "geometry/oct/segmentation.h"

namespace sclera {
namespace {

constexpr double kUm = 1e-6;

// Where the build put the fixed-weight test models (tests/support/make_onnx_model.py).
std::filesystem::path Model(const std::string& name) {
  return std::filesystem::path(SCLERA_TEST_MODEL_DIR) / name;
}

bool HaveModels() {
  return std::string(SCLERA_TEST_MODEL_DIR).size() > 0 &&
         std::filesystem::exists(Model("edges.onnx"));
}

// A synthetic volume (depth first): dark above row top(x, y), bright down to bottom(x, y),
// dark below, with the boundary samples partly filled so that the edges lie between samples.
struct TwoEdges {
  Volume volume;
  std::vector<double> top, bottom;  // [samples], edge positions in index units (x fastest)
};

TwoEdges MakeTwoEdges() {
  const std::int64_t nd = 96, nx = 40, ny = 3;
  TwoEdges t;
  Eigen::Matrix3d steps;    // axis 0 along z_M (depth), axes 1 and 2 along x_M and y_M
  steps << 0, 20 * kUm, 0,  //
      0, 0, 40 * kUm,       //
      5 * kUm, 0, 0;
  t.volume = Volume(VoxelType::kUInt8, {nd, nx, ny}, Eigen::Vector3d(0.1, -0.2, 0.3), steps);
  for (std::int64_t y = 0; y < ny; ++y) {
    for (std::int64_t x = 0; x < nx; ++x) {
      // Edge positions (between samples k − 1 and k the edge is at k − 0.5).
      const double a = 30.0 + 6.0 * std::sin(0.15 * x + y) + 0.25 * y;
      const double b = a + 25.0 + 3.0 * std::cos(0.2 * x);
      t.top.push_back(a);
      t.bottom.push_back(b);
      for (std::int64_t k = 0; k < nd; ++k) {
        // Fraction of sample k (spanning [k − ½, k + ½]) inside [a, b].
        const double inside = std::clamp(std::min(b, k + 0.5) - std::max(a, k - 0.5), 0.0, 1.0);
        t.volume.SetValue(t.volume.Offset(k, x, y), 20.0 + 200.0 * inside);
      }
    }
  }
  return t;
}

TEST(ModelSegmentation, DecodesAFixedWeightModelsProbabilitiesIntoTheEdges) {
  if (!HaveModels()) GTEST_SKIP() << "no Python with onnx at build time";
  const TwoEdges t = MakeTwoEdges();
  ModelSegmentationOptions options;
  options.labels = {"top", "bottom"};
  options.batch = 2;  // 3 B-scans: a full batch and a partial one
  const auto found = SegmentWithModel(t.volume, Model("edges.onnx"), options);
  ASSERT_EQ(found.size(), 2u);
  EXPECT_EQ(found[0].label, "top");
  const double dd = 5 * kUm;
  for (std::size_t k = 0; k < t.top.size(); ++k) {
    ASSERT_FALSE(std::isnan(found[0].depth.values[k])) << k;
    ASSERT_FALSE(std::isnan(found[1].depth.values[k])) << k;
    EXPECT_NEAR(found[0].depth.values[k] / dd, t.top[k], 0.35) << k;
    EXPECT_NEAR(found[1].depth.values[k] / dd, t.bottom[k], 0.35) << k;
  }
  EXPECT_EQ(found[0].depth.sizes, (std::array<std::int64_t, 2>{40, 3}));
  EXPECT_LT((found[0].depth.origin - t.volume.origin()).norm(), 1e-15);
}

TEST(ModelSegmentation, FindsTheIlmOfAPhantomEndToEnd) {
  if (!HaveModels()) GTEST_SKIP() << "no Python with onnx at build time";
  PhantomOptions o;
  o.kind = EyeKind::kPosterior;
  o.seed = 3;
  o.size = {128, 8, 384};
  const Phantom p = MakePhantom(o);
  ModelSegmentationOptions options;
  options.labels = {"ilm"};
  const auto found = SegmentWithModel(p.volume, Model("ilm.onnx"), options);
  ASSERT_EQ(found.size(), 1u);
  const double dd = p.volume.spacing(0);
  double error = 0.0;
  std::int64_t visible = 0, hits = 0;
  for (std::size_t k = 0; k < found[0].depth.values.size(); ++k) {
    const float truth = p.surfaces[0].image.values[k], f = found[0].depth.values[k];
    if (std::isnan(truth)) continue;
    ++visible;
    if (std::isnan(f)) continue;
    ++hits;
    error += std::abs(f - truth) / dd;
  }
  std::printf("  ONNX ilm: found %.1f%% of %lld, MAE %.2f px\n", 100.0 * hits / visible,
              static_cast<long long>(visible), error / hits);
  EXPECT_GE(hits, visible * 9 / 10);
  EXPECT_LE(error / hits, 2.0);
}

TEST(ModelSegmentation, ReportsAModelThatDoesNotFitTheContract) {
  if (!HaveModels()) GTEST_SKIP() << "no Python with onnx at build time";
  const TwoEdges t = MakeTwoEdges();
  ModelSegmentationOptions options;
  options.labels = {"a", "b", "c"};  // the model has two channels
  try {
    (void)SegmentWithModel(t.volume, Model("edges.onnx"), options);
    ADD_FAILURE() << "expected std::runtime_error";
  } catch (const std::runtime_error& e) {
    EXPECT_TRUE(std::regex_search(e.what(), std::regex("edges.onnx: output is 3 x 2 x 96 x 40, "
                                                       "expected 3 x 3 x 96 x 40")))
        << e.what();
  }
  try {
    (void)SegmentWithModel(t.volume, Model("missing.onnx"), options);
    ADD_FAILURE() << "expected std::runtime_error";
  } catch (const std::runtime_error& e) {
    EXPECT_TRUE(std::regex_search(e.what(), std::regex("missing.onnx: cannot read"))) << e.what();
  }
  options.min_probability = 1.5;
  EXPECT_THROW((void)SegmentWithModel(t.volume, Model("edges.onnx"), options),
               std::invalid_argument);
}

}  // namespace
}  // namespace sclera
