#include "tasks/incision.h"

#include <cmath>
#include <numbers>
#include <regex>

#include <gtest/gtest.h>

#include "tests/support/synthetic_scan.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3, kUm = 1e-6;

// An anterior segment about the apex (0.2, −0.1) mm: the cornea's front a dome of 7.8 mm from
// 0.6 mm deep, its back 0.55 mm below thickening outward, the iris' front a cone rising from
// the pupil (2.5 mm) that ends where it comes within 30 µm of the cornea's back (as the
// phantom's does, at the chamber angle). Over 14 mm × 14 mm at 50 µm, A = M.
struct Chamber {
  Eigen::Vector2d apex{0.2 * kMm, -0.1 * kMm};
  static double Front(double r) {
    return 0.6 * kMm + 7.8 * kMm - std::sqrt(std::pow(7.8 * kMm, 2) - r * r);
  }
  static double Back(double r) {
    return Front(r) + 0.55 * kMm + 0.05 * kMm * std::pow(r / (5 * kMm), 2);
  }
  static double IrisLine(double r) { return 3.4 * kMm - 0.12 * (r - 2.5 * kMm); }
  GeometricScan scan;
  Chamber() {
    const auto r = [this](double x, double y) { return std::hypot(x - apex.x(), y - apex.y()); };
    scan = test::MakeScan(
        {{"cornea_anterior", [&](double x, double y) { return Front(r(x, y)); }},
         {"cornea_posterior", [&](double x, double y) { return Back(r(x, y)); }},
         {"iris_anterior",
          [&](double x, double y) {
            const double q = r(x, y);
            return q >= 2.5 * kMm && IrisLine(q) >= Back(q) + 30 * kUm ? IrisLine(q) : NAN;
          }}},
        LateralGrid{281, 281, -7 * kMm, -7 * kMm, 50 * kUm, 50 * kUm}, 6 * kMm);
  }
  // Where the iris comes within `gap` of the cornea's back (bisection on the analytic surfaces).
  static double Meet(double gap) {
    double lo = 2.5 * kMm, hi = 6.9 * kMm;
    for (int k = 0; k < 60; ++k) {
      const double mid = 0.5 * (lo + hi);
      (IrisLine(mid) - Back(mid) > gap ? lo : hi) = mid;
    }
    return lo;
  }
};

TEST(Incision, TheLimbusIsTheChamberAnglesCircleAboutTheApex) {
  const Chamber chamber;
  const LimbusFit limbus = FindLimbus(chamber.scan);
  ASSERT_TRUE(limbus.ok) << limbus.why;
  EXPECT_EQ(limbus.points, 72);
  EXPECT_NEAR((limbus.apex_M - chamber.apex).norm(), 0.0, 2 * kUm);
  EXPECT_NEAR((limbus.centre_M - chamber.apex).norm(), 0.0, 20 * kUm);
  // The first point along each ray within 60 µm of the cornea: the rays' 25 µm steps and the
  // grid's bilinear sampling put it within 40 µm of the truth.
  EXPECT_NEAR(limbus.radius, Chamber::Meet(60 * kUm), 40 * kUm);
  EXPECT_LT(limbus.rms_residual, 20 * kUm);
}

TEST(Incision, ALimbalIncisionIsMidCorneaInsideTheLimbus) {
  const Chamber chamber;
  IncisionSpec spec;
  spec.site = IncisionSite::kLimbus;
  spec.azimuth = std::numbers::pi;  // toward −x_M
  spec.from_limbus = 0.5 * kMm;
  const IncisionPlacement p = PlaceIncision(spec, chamber.scan, EyeKind::kAnterior);
  ASSERT_TRUE(p.ok) << p.why;
  const double r = Chamber::Meet(60 * kUm) - 0.5 * kMm;
  EXPECT_NEAR(p.p_M.x(), chamber.apex.x() - r, 50 * kUm);
  EXPECT_NEAR(p.p_M.y(), chamber.apex.y(), 20 * kUm);
  // Mid-way through the cornea where it is.
  const double here = std::hypot(p.p_M.x() - chamber.apex.x(), p.p_M.y() - chamber.apex.y());
  EXPECT_NEAR(p.p_M.z(), 0.5 * (Chamber::Front(here) + Chamber::Back(here)), 2 * kUm);
}

TEST(Incision, SaysWhatItCannotPlace) {
  const Chamber chamber;
  IncisionSpec pars_plana;
  pars_plana.site = IncisionSite::kParsPlana;
  pars_plana.from_limbus = 3.5 * kMm;
  // An anterior scan has no globe to place it on; nor has a "posterior" scan without a retina.
  const IncisionPlacement a = PlaceIncision(pars_plana, chamber.scan, EyeKind::kAnterior);
  EXPECT_FALSE(a.ok);
  EXPECT_TRUE(std::regex_search(
      a.why, std::regex(R"(on a posterior scan's globe.*give the incision as a point)")))
      << a.why;
  const IncisionPlacement no_retina = PlaceIncision(pars_plana, chamber.scan, EyeKind::kPosterior);
  EXPECT_FALSE(no_retina.ok);
  EXPECT_TRUE(std::regex_search(no_retina.why, std::regex(R"(no globe: the scan has no ILM)")))
      << no_retina.why;
  IncisionSpec point;
  point.site = IncisionSite::kPoint;
  point.p_M = Eigen::Vector3d(1e-3, 2e-3, 3e-3);
  const IncisionPlacement b = PlaceIncision(point, chamber.scan, EyeKind::kPosterior);
  ASSERT_TRUE(b.ok);
  EXPECT_EQ(b.p_M, point.p_M);
  // A field of view that ends inside the angle.
  GeometricScan small = chamber.scan;
  for (GeometricSurface& s : small.surfaces) {
    for (std::int64_t n = 0; n < small.grid.size(); ++n) {
      const double x = small.grid.X(n % small.grid.nx), y = small.grid.Y(n / small.grid.nx);
      if (std::hypot(x, y) > 4 * kMm) s.z[n] = NAN;
    }
  }
  const LimbusFit c = FindLimbus(small);
  EXPECT_FALSE(c.ok);
  EXPECT_TRUE(std::regex_search(c.why, std::regex(R"(seen on only \d+ of 72 rays)"))) << c.why;
}

}  // namespace
}  // namespace sclera
