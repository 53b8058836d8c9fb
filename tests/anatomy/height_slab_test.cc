#include "geometry/anatomy/height_slab.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <string>

#include <gtest/gtest.h>

namespace sclera {
namespace {

constexpr double kUm = 1e-6, kMm = 1e-3;

std::vector<float> Sampled(const LateralGrid& grid, const auto& depth) {
  std::vector<float> z(grid.size());
  for (std::int64_t j = 0; j < grid.ny; ++j) {
    for (std::int64_t i = 0; i < grid.nx; ++i) {
      z[grid.Index(i, j)] = static_cast<float>(depth(grid.X(i), grid.Y(j)));
    }
  }
  return z;
}

std::vector<bool> Everywhere(const LateralGrid& grid) {
  return std::vector<bool>(grid.size(), true);
}

// The signed distance from p to the solid by brute force from its definition alone (which
// columns are in it and between which depths: Contains, Top and Bottom): over a square lattice
// of columns within `reach` of p laterally, the nearest point of the solid in each column
// (outside p) or of its complement (inside p). Each column is exact, so the result is above
// the truth by at most the lattice's half diagonal times the faces' slope and below it never
// by more than that either (a wall lies between two lattice columns).
double BruteForce(const HeightSlab& s, const Eigen::Vector3d& p, double reach, double step) {
  const bool inside = s.Contains(p);
  double best2 = INFINITY;
  const int n = static_cast<int>(std::ceil(reach / step));
  for (int b = -n; b <= n; ++b) {
    for (int a = -n; a <= n; ++a) {
      const double x = p.x() + a * step, y = p.y() + b * step;
      const double lateral2 = (x - p.x()) * (x - p.x()) + (y - p.y()) * (y - p.y());
      if (lateral2 > reach * reach) continue;
      const double t = s.Top(x, y), bt = s.Bottom(x, y);
      const double z = std::clamp(p.z(), t, bt);
      const bool column_in = s.Contains(Eigen::Vector3d(x, y, z));
      double vertical;
      if (!inside) {
        if (!column_in) continue;
        vertical = p.z() - z;
      } else if (!column_in) {
        vertical = 0.0;
      } else {
        vertical = p.z() >= t && p.z() <= bt ? std::min(p.z() - t, bt - p.z()) : 0.0;
      }
      best2 = std::min(best2, lateral2 + vertical * vertical);
    }
  }
  return (inside ? -1.0 : 1.0) * std::sqrt(best2);
}

TEST(HeightSlab, ASphereCapIsExactToItsSampling) {
  // Tissue below z = c_z + sqrt(R² − r²): the bowl of a sphere of radius R centred above the
  // grid. Points at a known signed distance along its radius, nearer to it than to the walls at
  // the grid's edge.
  const double R = 12 * kMm;
  const Eigen::Vector3d c(0.1 * kMm, -0.2 * kMm, -9 * kMm);
  const LateralGrid grid{201, 161, -3 * kMm, -2.4 * kMm, 30e-6, 30e-6};
  const HeightSlab s(grid, Everywhere(grid),
                     Sampled(grid,
                             [&](double x, double y) {
                               const double dx = x - c.x(), dy = y - c.y();
                               return c.z() + std::sqrt(R * R - dx * dx - dy * dy);
                             }),
                     {}, {});
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-1.2 * kMm, 1.2 * kMm), dist(-1 * kMm, 1 * kMm);
  for (int k = 0; k < 2000; ++k) {
    const double x = u(rng), y = u(rng);
    const Eigen::Vector3d on(
        x, y, c.z() + std::sqrt(R * R - (x - c.x()) * (x - c.x()) - (y - c.y()) * (y - c.y())));
    const Eigen::Vector3d radial = (on - c).normalized();
    const double want = dist(rng);  // positive above (outside, toward the centre)
    const Eigen::Vector3d p = on - want * radial;
    Eigen::Vector3d g;
    const double got = s.SignedDistance(p, &g);
    // The facets' sagitta at 30 µm is 0.01 µm; the search is exact to 0.5 µm within 1 mm.
    ASSERT_NEAR(got, want, 0.5 * kUm) << k;
    ASSERT_NEAR(g.dot(-radial), 1.0, 1e-3) << k;  // grows toward the centre
    ASSERT_EQ(s.Contains(p), want < 0.0) << k;
  }
}

TEST(HeightSlab, FarInsideAWholeBowlStaysWithinItsTolerance) {
  // The eye's bowl seen from the vitreous: the inner wall of a sphere of radius 11 mm over a
  // 20 mm field (slopes to 2.2 at its rim), points 2.5–10.5 mm from it below the sphere's
  // centre, where its nearest point (along the radius) lies on the bowl the field holds.
  const double R = 11 * kMm;
  const Eigen::Vector3d c(0.0, 0.0, 4.58 * kMm);
  const LateralGrid grid{201, 201, -10 * kMm, -10 * kMm, 0.1 * kMm, 0.1 * kMm};
  HeightSlab::Options options;
  options.exact_within = 1 * kMm;
  const HeightSlab s(grid, Everywhere(grid),
                     Sampled(grid,
                             [&](double x, double y) {
                               return c.z() +
                                      std::sqrt(R * R - std::min(x * x + y * y, 100 * kMm * kMm));
                             }),
                     {}, options);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0), depth(0.5 * kMm, 7 * kMm);
  double worst = 0.0;
  for (int k = 0; k < 500; ++k) {
    const Eigen::Vector3d p(2 * kMm * u(rng), 2 * kMm * u(rng), c.z() + depth(rng));
    const double want = R - (p - c).norm();
    const double got = s.SignedDistance(p);
    // The facets' sagitta at 0.1 mm is 0.1 µm; the search may stop short by its stated
    // tolerance beyond exact_within, never below the truth.
    ASSERT_GT(got, want - 1 * kUm) << k;
    ASSERT_LT(got, want + HeightSlab::kRelativeTolerance * (want - options.exact_within) +
                       HeightSlab::kAbsoluteTolerance + 1 * kUm)
        << k;
    worst = std::max(worst, got / want - 1.0);
  }
  RecordProperty("worst_overstatement_percent", std::to_string(100 * worst));
}

// A column raised 0.6 mm over a flat floor (a post standing on the iris): its wall a ramp of
// slope 12 across one cell. Beside the wall at mid-height the nearest point is on the wall,
// tens of micrometres away, while the vertical foot lies on the floor 0.3 mm below.
HeightSlab Column(const LateralGrid& grid, double radius, double floor, double top) {
  return HeightSlab(
      grid, Everywhere(grid),
      Sampled(grid, [&](double x, double y) { return std::hypot(x, y) <= radius ? top : floor; }),
      {}, {});
}

TEST(HeightSlab, BesideASteepFaceIsTheDistanceToIt) {
  const LateralGrid grid{61, 61, -1.5 * kMm, -1.5 * kMm, 50e-6, 50e-6};
  const double floor = 3 * kMm, top = 2.4 * kMm, radius = 0.4 * kMm;
  const HeightSlab s = Column(grid, radius, floor, top);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> angle(0.0, 2 * M_PI), out(0.46 * kMm, 0.65 * kMm),
      depth(2.5 * kMm, 2.9 * kMm);
  for (int k = 0; k < 12; ++k) {
    const double a = angle(rng), r = out(rng);
    const Eigen::Vector3d p(r * std::cos(a), r * std::sin(a), depth(rng));
    // The lattice's half diagonal (0.35 µm) times the ramp's slope (12): 4.3 µm.
    const double truth = BruteForce(s, p, 0.3 * kMm, 0.5 * kUm);
    ASSERT_LT(truth, 0.3 * kMm);
    const double got = s.SignedDistance(p);  // above the floor: positive
    EXPECT_NEAR(got, truth, 4.3 * kUm + HeightSlab::kAbsoluteTolerance) << k;
    EXPECT_LE(got, floor - p.z() + 1e-9) << k;  // never farther than the floor below
  }
}

TEST(HeightSlab, IsOneLipschitzPastASteepFaceAndTheGridsEdge) {
  // Along a line passing the column's wall and out over the grid's edge, the distance changes
  // by no more than the point moves: a true distance cannot jump.
  const LateralGrid grid{61, 61, -1.5 * kMm, -1.5 * kMm, 50e-6, 50e-6};
  const HeightSlab s = Column(grid, 0.4 * kMm, 3 * kMm, 2.4 * kMm);
  const Eigen::Vector3d a(-2.0 * kMm, 0.5 * kMm, 2.7 * kMm), b(2.0 * kMm, 0.47 * kMm, 2.75 * kMm);
  constexpr int kSteps = 4000;
  const double step = (b - a).norm() / kSteps;
  double previous = s.SignedDistance(a);
  double worst_jump = 0.0;
  for (int k = 1; k <= kSteps; ++k) {
    const double d = s.SignedDistance(a + (b - a) * (static_cast<double>(k) / kSteps));
    worst_jump = std::max(worst_jump, std::abs(d - previous) - step);
    ASSERT_LE(std::abs(d - previous), step * 1.001 + 2 * HeightSlab::kAbsoluteTolerance)
        << k << ": " << previous / kUm << " um to " << d / kUm << " um";
    previous = d;
  }
  RecordProperty("worst_jump_beyond_the_step_um", std::to_string(worst_jump / kUm));
}

TEST(HeightSlab, EndsHalfANodeBeyondItsOutermostNodes) {
  // A tilted layer 0.5 mm thick; its depths held beyond the grid's edge at x = 2 mm (0.9 mm to
  // 1.4 mm there), its wall at x = 2.05 mm.
  const LateralGrid grid{21, 21, 0.0, 0.0, 0.1 * kMm, 0.1 * kMm};
  const auto top = [](double x, double) { return 1 * kMm - 0.05 * x; };
  const HeightSlab s(grid, Everywhere(grid), Sampled(grid, top),
                     Sampled(grid, [&](double x, double y) { return top(x, y) + 0.5 * kMm; }), {});
  // Level with the layer, 0.95 mm beyond the wall: the distance to the wall.
  EXPECT_NEAR(s.SignedDistance(Eigen::Vector3d(3 * kMm, 1 * kMm, 1.1 * kMm)), 0.95 * kMm, 1e-9);
  // 0.2 mm above the layer's edge there: to the wall's top edge.
  EXPECT_NEAR(s.SignedDistance(Eigen::Vector3d(3 * kMm, 1 * kMm, 0.7 * kMm)),
              std::hypot(0.95 * kMm, 0.2 * kMm), 1e-9);
  // Inside, 0.1 mm within the wall and 0.2 mm from both faces: to the wall.
  Eigen::Vector3d g;
  EXPECT_NEAR(
      s.SignedDistance(Eigen::Vector3d(1.95 * kMm, 1 * kMm, top(1.95 * kMm, 0) + 0.25 * kMm), &g),
      -0.1 * kMm, 1e-9);
  EXPECT_NEAR(g.x(), 1.0, 1e-9);  // the distance grows outward, through the wall
}

// The iris ring with a post standing in the pupil, apart from it: two islands of one piece.
// The pupil's depths are filled from whichever island is nearer, and the fill's source changes
// across the pupil — where a maximum of lateral, top and bottom terms jumps.
struct Islands {
  LateralGrid grid{81, 81, -2 * kMm, -2 * kMm, 50e-6, 50e-6};
  static constexpr double kRing = 1.2 * kMm, kPost = 0.35 * kMm;
  static constexpr double kRingTop = 3.0 * kMm, kPostTop = 2.3 * kMm, kBottom = 3.45 * kMm;
  HeightSlab slab;
  Islands() {
    std::vector<bool> present(grid.size());
    std::vector<float> top(grid.size()), bottom(grid.size(), static_cast<float>(kBottom));
    for (std::int64_t j = 0; j < grid.ny; ++j) {
      for (std::int64_t i = 0; i < grid.nx; ++i) {
        const double r = std::hypot(grid.X(i), grid.Y(j) - 0.1 * kMm);
        const std::int64_t n = grid.Index(i, j);
        present[n] = r >= kRing || r <= kPost;
        // A ring sloping down toward the pupil; a dome-topped post.
        top[n] = static_cast<float>(r >= kRing ? kRingTop - 0.2 * (r - kRing)
                                               : kPostTop + r * r / (2 * kMm));
      }
    }
    slab = HeightSlab(grid, present, top, bottom, {});
  }
};

TEST(HeightSlab, BetweenTwoIslandsIsTheDistanceToTheNearer) {
  const Islands islands;
  const HeightSlab& s = islands.slab;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> angle(0.0, 2 * M_PI), radius(0.0, 1.5 * kMm),
      depth(2.0 * kMm, 3.6 * kMm);
  int outside = 0, inside = 0;
  for (int k = 0; k < 60; ++k) {
    const double a = angle(rng), r = radius(rng);
    const Eigen::Vector3d p(r * std::cos(a), 0.1 * kMm + r * std::sin(a), depth(rng));
    const double got = s.SignedDistance(p);
    if (std::abs(got) > 0.3 * kMm) continue;  // the brute force looks 0.35 mm around
    // The lattice's half diagonal (0.7 µm) times the faces' slope (under 1): 0.7 µm.
    const double truth = BruteForce(s, p, 0.35 * kMm, 1 * kUm);
    EXPECT_NEAR(got, truth, 0.7 * kUm + HeightSlab::kAbsoluteTolerance)
        << k << " at " << p.transpose() / kMm;
    (got < 0 ? inside : outside) += 1;
  }
  EXPECT_GE(inside, 3);
  EXPECT_GE(outside, 15);
}

TEST(HeightSlab, IsOneLipschitzAcrossThePupil) {
  // From the ring across the pupil and the post to the ring on the other side, at depths that
  // cross both islands' faces and the pupil's fill.
  const Islands islands;
  const HeightSlab& s = islands.slab;
  for (const double z : {2.2 * kMm, 2.6 * kMm, 2.95 * kMm, 3.2 * kMm, 3.5 * kMm}) {
    const Eigen::Vector3d a(-1.6 * kMm, 0.13 * kMm, z), b(1.6 * kMm, 0.17 * kMm, z + 0.1 * kMm);
    constexpr int kSteps = 3200;
    const double step = (b - a).norm() / kSteps;
    double previous = s.SignedDistance(a);
    for (int k = 1; k <= kSteps; ++k) {
      const Eigen::Vector3d p = a + (b - a) * (static_cast<double>(k) / kSteps);
      const double d = s.SignedDistance(p);
      ASSERT_LE(std::abs(d - previous), step * 1.001 + 2 * HeightSlab::kAbsoluteTolerance)
          << "z " << z / kMm << " mm, step " << k << ": " << previous / kUm << " um to " << d / kUm
          << " um";
      if (d != 0.0) {  // (0: on a wall)
        ASSERT_EQ(d < 0.0, s.Contains(p)) << k;
      }
      previous = d;
    }
  }
}

TEST(HeightSlab, RefusesWhatIsNotASolid) {
  const LateralGrid grid{3, 3, 0, 0, 1e-4, 1e-4};
  const std::vector<float> z(9, 1e-3f);
  EXPECT_THROW(HeightSlab(grid, std::vector<bool>(9, false), z, {}, {}), std::invalid_argument);
  EXPECT_THROW(HeightSlab(grid, std::vector<bool>(8, true), z, {}, {}), std::invalid_argument);
  std::vector<float> bad = z;
  bad[4] = NAN;
  EXPECT_THROW(HeightSlab(grid, Everywhere(grid), bad, {}, {}), std::invalid_argument);
  // A top below its bottom holds nothing: its faces would be candidates of no solid.
  std::vector<float> top = z, bottom(9, 2e-3f);
  top[4] = 3e-3f;
  EXPECT_THROW(HeightSlab(grid, Everywhere(grid), top, bottom, {}), std::invalid_argument);
  // Present beyond the grid is lateral only (faces held beyond it are not searched).
  HeightSlab::Options beyond;
  beyond.beyond_present = true;
  EXPECT_THROW(HeightSlab(grid, Everywhere(grid), z, {}, beyond), std::invalid_argument);
}

// Random solids — islands, holes and checkerboards of present nodes, steep random depths, a top
// only, a bottom only or both — and points about them, inside and out, near walls, corners and
// beyond the grid. The nearest boundary point the search returns (p − d g) must lie on the
// solid (outside) or on its complement (inside): otherwise the distance is understated. And the
// distance must agree with the brute force within its tolerance.
TEST(HeightSlab, ItsNearestPointIsOnTheBoundaryOfRandomSolids) {
  std::mt19937 rng(17);
  std::uniform_int_distribution<int> mask_kind(0, 2), faces(0, 2);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  int checked = 0, inside = 0;
  for (int solid = 0; solid < 24; ++solid) {
    const LateralGrid grid{9, 7, 0.0, 0.0, 50e-6, 70e-6};
    std::vector<bool> present(grid.size());
    std::vector<float> top(grid.size()), bottom(grid.size());
    const int kind = mask_kind(rng);
    for (std::int64_t j = 0; j < grid.ny; ++j) {
      for (std::int64_t i = 0; i < grid.nx; ++i) {
        const std::int64_t n = grid.Index(i, j);
        present[n] = kind == 0   ? unit(rng) < 0.6   // scattered
                     : kind == 1 ? (i + j) % 2 == 0  // checkerboard
                                 : std::hypot(i - 4.0, j - 3.0) > 1.5 ||
                                       (i == 4 && j == 3);  // ring + island
        top[n] = static_cast<float>(0.2e-3 * unit(rng));
        bottom[n] = static_cast<float>(top[n] + 0.05e-3 + 0.2e-3 * unit(rng));
      }
    }
    if (std::none_of(present.begin(), present.end(), [](bool b) { return b; })) continue;
    const int f = faces(rng);
    const HeightSlab s(grid, present, f != 1 ? top : std::vector<float>{},
                       f != 0 ? bottom : std::vector<float>{}, {});
    // Whether q lies in the closure of the solid (or of its complement): some point of a box
    // about it does (its 27 points, so edges and corners count), 1 nm across and 10 nm deep
    // (the faces' slopes stay below 10).
    const auto in_closure = [&](const Eigen::Vector3d& q, bool of_solid) {
      constexpr double e = 1e-9;
      for (int a = -1; a <= 1; ++a) {
        for (int b = -1; b <= 1; ++b) {
          for (int c = -1; c <= 1; ++c) {
            if (s.Contains(q + e * Eigen::Vector3d(a, b, 10 * c)) == of_solid) return true;
          }
        }
      }
      return false;
    };
    for (int k = 0; k < 40; ++k) {
      const Eigen::Vector3d p((unit(rng) * 1.2 - 0.1) * 8 * grid.dx,
                              (unit(rng) * 1.2 - 0.1) * 6 * grid.dy,
                              (unit(rng) * 0.8 - 0.2) * 1e-3);
      Eigen::Vector3d g;
      const double d = s.SignedDistance(p, &g);
      ASSERT_TRUE(std::isfinite(d)) << solid << "/" << k;
      if (d == 0.0) continue;
      const bool in = d < 0.0;
      ASSERT_EQ(in, s.Contains(p)) << solid << "/" << k;
      const Eigen::Vector3d foot = p - d * g;
      ASSERT_TRUE(in_closure(foot, !in)) << solid << "/" << k << ": foot " << foot.transpose();
      // The brute force looks 0.3 mm about p; farther distances are checked by the foot alone.
      if (std::abs(d) < 0.25e-3) {
        const double truth = BruteForce(s, p, 0.3e-3, 1e-6);
        // The lattice's half diagonal (0.7 µm) times the steepest face (slope ~4): 3 µm.
        ASSERT_NEAR(d, truth, 3 * kUm + HeightSlab::kAbsoluteTolerance) << solid << "/" << k;
      }
      ++checked;
      inside += in ? 1 : 0;
    }
  }
  EXPECT_GT(checked, 600);
  EXPECT_GT(inside, 60);
}

}  // namespace
}  // namespace sclera
