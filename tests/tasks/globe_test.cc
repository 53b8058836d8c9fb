#include "tasks/globe.h"

#include <cmath>
#include <numbers>

#include <gtest/gtest.h>

#include "geometry/anatomy/anatomy_model.h"
#include "tests/support/synthetic_scan.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3, kUm = 1e-6;

// A posterior scan about the pole of a globe whose ILM is a sphere of radius R about
// (cx, cy, cz) (cz above the window), the RPE 0.22 mm deeper along z; 6 mm × 6 mm at 50 µm,
// 2.5 mm deep.
struct Fundus {
  static constexpr double R = 12 * kMm, cx = 0.4 * kMm, cy = -0.3 * kMm, cz = 1.0 * kMm - 12 * kMm;
  static double Ilm(double x, double y) {
    return cz + std::sqrt(R * R - (x - cx) * (x - cx) - (y - cy) * (y - cy));
  }
  GeometricScan scan = test::MakeScan(
      {{"ilm", Ilm}, {"rpe", [](double x, double y) { return Ilm(x, y) + 0.22 * kMm; }}},
      LateralGrid{121, 121, -3 * kMm, -3 * kMm, 50 * kUm, 50 * kUm}, 2.5 * kMm);
};

TEST(Globe, FitsTheFundusSphere) {
  const Fundus f;
  const GlobeFit g = FitGlobe(f.scan);
  ASSERT_TRUE(g.ok) << g.why;
  // The scan's float depths only (~1e-10 m) stand between the fit and the sphere; a 6 mm cap of
  // a 12 mm sphere conditions the centre's depth ~10× worse than its radius' residual.
  EXPECT_NEAR((g.centre_A - Eigen::Vector3d(Fundus::cx, Fundus::cy, Fundus::cz)).norm(), 0.0,
              0.1 * kUm);
  EXPECT_NEAR(g.radius, Fundus::R, 0.1 * kUm);
  EXPECT_LT(g.rms_residual, 0.01 * kUm);
  EXPECT_NEAR(g.retina_thickness, 0.22 * kMm, 0.01 * kUm);
}

TEST(Globe, SaysWhyItFitsNone) {
  const Fundus f;
  GeometricScan flat = test::MakeScan({{"ilm", [](double, double) { return 1 * kMm; }}},
                                      LateralGrid{5, 5, 0, 0, 50 * kUm, 50 * kUm}, 2 * kMm);
  EXPECT_FALSE(FitGlobe(flat).ok);
  EXPECT_NE(FitGlobe(flat).why.find("only 25 ILM samples"), std::string::npos);
  // A dome (the sphere's upper cap) is no fundus.
  GeometricScan dome = test::MakeScan(
      {{"ilm", [](double x, double y) { return 2 * kMm - (Fundus::Ilm(x, y) - Fundus::cz); }}},
      f.scan.grid, 2.5 * kMm);
  const GlobeFit g = FitGlobe(dome);
  EXPECT_FALSE(g.ok);
  EXPECT_NE(g.why.find("not a fundus"), std::string::npos) << g.why;
}

TEST(Globe, PlacesTheParsPlanaBehindTheLimbus) {
  const Fundus f;
  const GlobeFit g = FitGlobe(f.scan);
  ASSERT_TRUE(g.ok);
  const GlobeOptions o;
  for (double azimuth : {0.0, 0.7, std::numbers::pi, -2.0}) {
    IncisionSpec spec;
    spec.site = IncisionSite::kParsPlana;
    spec.azimuth = azimuth;
    spec.from_limbus = 3.5 * kMm;
    const IncisionPlacement p = PlaceIncision(spec, f.scan, EyeKind::kPosterior);
    ASSERT_TRUE(p.ok) << p.why;
    const Eigen::Vector3d c(Fundus::cx, Fundus::cy, Fundus::cz);
    const double r = Fundus::R + 0.5 * o.wall_thickness;
    // Mid-way through the wall, at the azimuth, in front of the centre.
    EXPECT_NEAR((p.p_M - c).norm(), r, 0.5 * kUm);
    EXPECT_NEAR(std::remainder(std::atan2(p.p_M.y() - c.y(), p.p_M.x() - c.x()) - azimuth,
                               2 * std::numbers::pi),
                0.0, 1e-6);
    EXPECT_LT(p.p_M.z(), c.z());
    // The limbus at that azimuth: on the mid-wall sphere, limbus_radius off the axis, in front.
    const Eigen::Vector3d d(std::cos(azimuth), std::sin(azimuth), 0.0);
    const Eigen::Vector3d limbus =
        c + o.limbus_radius * d -
        std::sqrt(r * r - o.limbus_radius * o.limbus_radius) * Eigen::Vector3d::UnitZ();
    // 3.5 mm from it along the great circle.
    const double angle = std::acos((limbus - c).normalized().dot((p.p_M - c).normalized()));
    EXPECT_NEAR(r * angle, 3.5 * kMm, 1 * kUm);
    EXPECT_GT((p.p_M - c).head<2>().norm(), o.limbus_radius);
  }
}

TEST(Globe, WidensTheScanOverTheVitreous) {
  const Fundus f;
  const GlobeFit g = FitGlobe(f.scan);
  ASSERT_TRUE(g.ok);
  IncisionSpec spec;
  spec.site = IncisionSite::kParsPlana;
  spec.azimuth = std::numbers::pi;
  spec.from_limbus = 3.5 * kMm;
  const IncisionPlacement incision = PlaceParsPlanaIncision(spec, g);
  ASSERT_TRUE(incision.ok);
  const GlobeOptions o;
  const GeometricScan wide = WidenWithGlobe(f.scan, g, incision.p_M, o);
  AnatomyOptions ao;
  ao.build_octree = false;
  const AnatomyModel model(wide, EyeKind::kPosterior, ao);
  const AnatomyModel seen(f.scan, EyeKind::kPosterior, ao);
  const Eigen::Vector3d c(Fundus::cx, Fundus::cy, Fundus::cz);
  // The globe's middle, far outside the scan (above its window), is vitreous; the scan alone
  // says unknown there.
  EXPECT_EQ(model.LabelAt(c), Tissue::kVitreous);
  EXPECT_EQ(seen.LabelAt(c), Tissue::kUnknown);
  // The lens hangs in front: its back pole apex_to_lens_back behind the cornea's apex (one
  // radius in front of the centre), drawn back by the uncertainty.
  const double pole = c.z() - Fundus::R + o.apex_to_lens_back + o.uncertainty;
  EXPECT_EQ(model.LabelAt(Eigen::Vector3d(c.x(), c.y(), pole - 0.05 * kMm)), Tissue::kLens);
  EXPECT_EQ(model.LabelAt(Eigen::Vector3d(c.x(), c.y(), pole + 0.05 * kMm)), Tissue::kVitreous);
  EXPECT_NEAR(
      model.SignedDistance(Tissue::kLens, Eigen::Vector3d(c.x(), c.y(), pole + 1 * kMm)).distance,
      1 * kMm, 2 * kUm);
  // Beside the lens, across the globe: the prior's ILM lies `uncertainty` inside the sphere, and
  // beyond it nothing is known.
  const Eigen::Vector3d side = c + Eigen::Vector3d(8 * kMm, 0, 0);
  const double inner = Fundus::R - o.uncertainty;
  EXPECT_EQ(model.LabelAt(c + Eigen::Vector3d(0, 8 * kMm, 0)), Tissue::kVitreous);
  EXPECT_NEAR(model.SignedDistance(Tissue::kUnknown, side).distance, -(8 * kMm - inner), 0.1 * kMm);
  // Where the scan saw the fundus, its retina (at the pole, within the grid's resampling).
  const double ilm = Fundus::Ilm(0, 0);
  EXPECT_EQ(model.LabelAt(Eigen::Vector3d(0, 0, ilm + 0.11 * kMm)), Tissue::kRetina);
  EXPECT_EQ(model.LabelAt(Eigen::Vector3d(0, 0, ilm - 0.05 * kMm)), Tissue::kVitreous);
  EXPECT_NEAR(
      model.SignedDistance(Tissue::kRetina, Eigen::Vector3d(0, 0, ilm - 0.3 * kMm)).distance,
      0.3 * kMm, 2 * kUm);
  // The incision lies on the window's top; from it to 1 mm above the pole's ILM the straight
  // path runs through vitreous once clear of the wall (1.5 mm), keeping 0.5 mm from the lens.
  const Eigen::Vector3d goal(0, 0, ilm - 1 * kMm);
  const double length = (goal - incision.p_M).norm();
  for (double s = 1.5 * kMm; s <= length; s += 0.05 * kMm) {
    const Eigen::Vector3d p = incision.p_M + s / length * (goal - incision.p_M);
    ASSERT_EQ(model.LabelAt(p), Tissue::kVitreous) << "at " << s * 1e3 << " mm";
    ASSERT_GT(model.SignedDistance(Tissue::kLens, p).distance, 0.5 * kMm)
        << "at " << s * 1e3 << " mm";
  }
}

}  // namespace
}  // namespace sclera
