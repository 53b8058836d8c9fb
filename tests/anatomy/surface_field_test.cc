#include "geometry/anatomy/surface_field.h"

#include <cmath>
#include <random>
#include <string>

#include <gtest/gtest.h>

namespace sclera {
namespace {

constexpr double kUm = 1e-6, kMm = 1e-3;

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

TEST(SignedDistanceToSurface, SphereCapIsExactToItsSampling) {
  // z = c_z + sqrt(R² − r²): the bowl of a sphere of radius R centred above the grid.
  const double R = 12 * kMm;
  const Eigen::Vector3d c(0.1 * kMm, -0.2 * kMm, -9 * kMm);
  const LateralGrid grid{201, 161, -3 * kMm, -2.4 * kMm, 30e-6, 30e-6};
  std::vector<float> z(grid.size());
  for (std::int64_t j = 0; j < grid.ny; ++j) {
    for (std::int64_t i = 0; i < grid.nx; ++i) {
      const double dx = grid.X(i) - c.x(), dy = grid.Y(j) - c.y();
      z[grid.Index(i, j)] = static_cast<float>(c.z() + std::sqrt(R * R - dx * dx - dy * dy));
    }
  }
  const LateralField h(grid, z);
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-1.5 * kMm, 1.5 * kMm), dist(-1 * kMm, 1 * kMm);
  for (int k = 0; k < 2000; ++k) {
    // A point at a known signed distance along the sphere's radius.
    const double x = u(rng), y = u(rng);
    const Eigen::Vector3d on =
        c + R * Eigen::Vector3d(x - c.x(), y - c.y(), 0).normalized() * 0 +
        Eigen::Vector3d(x - c.x(), y - c.y(),
                        std::sqrt(R * R - (x - c.x()) * (x - c.x()) - (y - c.y()) * (y - c.y())));
    const Eigen::Vector3d radial = (on - c).normalized();
    const double want = dist(rng);  // positive above (inside the sphere, toward its centre)
    const Eigen::Vector3d p = on - want * radial;
    Eigen::Vector3d g;
    const double got = SignedDistanceToSurface(h, p, &g);
    ASSERT_NEAR(got, want, 0.5 * kUm) << k;
    ASSERT_NEAR(g.dot(-radial), 1.0, 1e-3) << k;  // grows toward the centre
  }
}

TEST(SignedDistanceToSurface, FarInsideAWholeBowlStaysNearTheTruth) {
  // The eye's bowl seen from the vitreous: the inner wall of a sphere of radius 11 mm over a
  // 20 mm field (slopes to 2.2 at its rim), points 3.4–10.5 mm from it below the sphere's centre.
  // The sphere's distance is R − |p − c| (its nearest point along the radius, inside the field). A
  // plain projection along the normal overshoots from foot to foot here (it once gave 4.1 mm
  // for 7.6 mm).
  const double R = 11 * kMm;
  const Eigen::Vector3d c(0.0, 0.0, 4.58 * kMm);
  const LateralGrid grid{201, 201, -10 * kMm, -10 * kMm, 0.1 * kMm, 0.1 * kMm};
  std::vector<float> z(grid.size());
  for (std::int64_t j = 0; j < grid.ny; ++j) {
    for (std::int64_t i = 0; i < grid.nx; ++i) {
      const double r2 = std::min(grid.X(i) * grid.X(i) + grid.Y(j) * grid.Y(j), 100 * kMm * kMm);
      z[grid.Index(i, j)] = static_cast<float>(c.z() + std::sqrt(R * R - r2));
    }
  }
  const LateralField h(grid, z);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0), depth(0.5 * kMm, 7 * kMm);
  double worst = 0.0;
  for (int k = 0; k < 500; ++k) {
    // Below the centre: the nearest point of the sphere is on the bowl the field holds.
    const Eigen::Vector3d p(3 * kMm * u(rng), 3 * kMm * u(rng), c.z() + depth(rng));
    const double want = R - (p - c).norm();
    const double got = SignedDistanceToSurface(h, p);
    // The facets' sagitta at 0.1 mm is far below 1 µm. The descent's four steps may stop short
    // of the nearest point (so an upper bound of the distance): by at most ~5 % this far from a
    // bowl this curved (the searches' √3 Lipschitz constant leaves 73 % for it), never below.
    ASSERT_GT(got, want - 1 * kUm) << k;
    ASSERT_LT(got, want * 1.06 + 1 * kUm) << k;
    worst = std::max(worst, got / want - 1.0);
  }
  RecordProperty("worst_overstatement_percent", std::to_string(100 * worst));
}

TEST(SignedRegionDistance, DiscBoundaryWithinHalfANode) {
  const LateralGrid grid{101, 101, -1 * kMm, -1 * kMm, 20e-6, 20e-6};
  std::vector<bool> in(grid.size());
  const double r = 0.6 * kMm;
  for (std::int64_t j = 0; j < grid.ny; ++j) {
    for (std::int64_t i = 0; i < grid.nx; ++i)
      in[grid.Index(i, j)] = std::hypot(grid.X(i), grid.Y(j)) <= r;
  }
  const std::vector<float> sd = SignedRegionDistance(grid, in);
  for (std::int64_t j = 0; j < grid.ny; j += 3) {
    for (std::int64_t i = 0; i < grid.nx; i += 3) {
      const double want = std::hypot(grid.X(i), grid.Y(j)) - r;
      ASSERT_NEAR(sd[grid.Index(i, j)], want, 20e-6) << i << "," << j;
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
