#include "geometry/anatomy/surface_field.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

namespace sclera {
namespace {

TEST(DistanceTransform, EqualsBruteForceOnAnAnisotropicGrid) {
  const LateralGrid grid{37, 23, -1e-3, 2e-3, 20e-6, 55e-6};
  std::mt19937 rng(4);
  std::bernoulli_distribution site_p(0.02);
  std::vector<bool> site(grid.size());
  for (std::size_t k = 0; k < site.size(); ++k) site[k] = site_p(rng);
  std::vector<float> d;
  std::vector<std::int64_t> nearest;
  DistanceTransform(grid, site, &d, &nearest);
  for (std::int64_t j = 0; j < grid.ny; ++j) {
    for (std::int64_t i = 0; i < grid.nx; ++i) {
      double best = INFINITY;
      for (std::int64_t q = 0; q < grid.size(); ++q) {
        if (!site[q]) continue;
        best = std::min(
            best, std::hypot(grid.X(i) - grid.X(q % grid.nx), grid.Y(j) - grid.Y(q / grid.nx)));
      }
      const std::int64_t k = grid.Index(i, j);
      ASSERT_NEAR(d[k], best, 1e-9) << i << "," << j;
      const std::int64_t n = nearest[k];
      ASSERT_NEAR(std::hypot(grid.X(i) - grid.X(n % grid.nx), grid.Y(j) - grid.Y(n / grid.nx)),
                  best, 1e-9);
    }
  }
}

TEST(FillAbsent, TakesTheNearestPresentValue) {
  const LateralGrid grid{5, 1, 0, 0, 1, 1};
  const float nan = NAN;
  const std::vector<float> filled = FillAbsent(grid, {nan, 2.0f, nan, nan, 7.0f});
  EXPECT_EQ(filled, (std::vector<float>{2.0f, 2.0f, 2.0f, 7.0f, 7.0f}));
}

}  // namespace
}  // namespace sclera
