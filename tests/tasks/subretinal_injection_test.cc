#include "tasks/subretinal_injection.h"

#include <cmath>
#include <regex>

#include <gtest/gtest.h>

#include "tests/support/synthetic_scan.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3, kUm = 1e-6;

// A posterior scan of a retina whose ILM is the plane z = 1 mm + slope·x and whose RPE lies
// 0.25 mm deeper (frame A = M), over 3 mm × 2.5 mm at 25 µm.
AnatomyModel TiltedRetina(double slope) {
  const auto ilm = [slope](double x, double) { return 1 * kMm + slope * x; };
  const GeometricScan scan = test::MakeScan(
      {{"ilm", ilm}, {"rpe", [&](double x, double y) { return ilm(x, y) + 0.25 * kMm; }}},
      LateralGrid{121, 101, -1.5 * kMm, -1.25 * kMm, 25 * kUm, 25 * kUm}, 2.4 * kMm);
  AnatomyOptions options;
  options.build_octree = false;
  return AnatomyModel(scan, EyeKind::kPosterior, options);
}

SubretinalInjectionSpec EnFace(double x, double y) {
  SubretinalInjectionSpec s;
  s.target_en_face = Eigen::Vector2d(x, y);
  s.above_rpe = 10 * kUm;
  s.pre_injection_height = 1 * kMm;
  s.step = 1 * kUm;
  return s;
}

TEST(SubretinalInjection, PlacesTheInjectionOnTheAxisThroughTheTarget) {
  const double slope = 0.1;
  const AnatomyModel model = TiltedRetina(slope);
  const Eigen::Vector3d incision(-4 * kMm, 0.3 * kMm, -1 * kMm);
  const SubretinalGeometry g =
      PlaceSubretinalInjection(EnFace(0.2 * kMm, -0.1 * kMm), model, incision);
  ASSERT_TRUE(g.ok) << g.why;
  // Truth from the planes: the en-face point on the ILM, the axis through it, the RPE plane's
  // crossing 0.25 mm / (u_z − slope u_x) further along it.
  const Eigen::Vector3d ilm(0.2 * kMm, -0.1 * kMm, 1 * kMm + slope * 0.2 * kMm);
  const Eigen::Vector3d u = (ilm - incision).normalized();
  const Eigen::Vector3d rpe = ilm + 0.25 * kMm / (u.z() - slope * u.x()) * u;
  constexpr double kTol = 0.2 * kUm;  // the bisection's 0.1 µm and the model's float depths
  // The axis' direction within the target's error over the distance from the incision.
  EXPECT_NEAR((g.axis_M - u).norm(), 0.0, 2 * kTol / (ilm - incision).norm());
  EXPECT_NEAR((g.p_M_ilm - ilm).norm(), 0.0, kTol);
  EXPECT_NEAR((g.p_M_rpe - rpe).norm(), 0.0, kTol);
  EXPECT_NEAR(g.retina_thickness, (rpe - ilm).norm(), 2 * kTol);
  EXPECT_NEAR((g.p_M_final - (rpe - 10 * kUm * u)).norm(), 0.0, 2 * kTol);
  EXPECT_NEAR((g.p_M_pre_injection - (ilm - 1 * kMm * u)).norm(), 0.0, kTol);
  // 1 mm of vitreous and all but 10 µm of the retina, in 1 µm steps.
  const double path = 1 * kMm + (rpe - ilm).norm() - 10 * kUm;
  EXPECT_NEAR(g.near_field_steps, std::ceil(path / kUm), 1.0);
  // The final tip is in the retina, nearer the RPE than the ILM.
  EXPECT_EQ(model.LabelAt(g.p_M_final), Tissue::kRetina);
  EXPECT_LT((g.p_M_final - g.p_M_rpe).norm(), (g.p_M_final - g.p_M_ilm).norm());
}

TEST(SubretinalInjection, ADepthBelowTheIlmIsMeasuredAlongTheAxis) {
  const AnatomyModel model = TiltedRetina(0.0);
  const Eigen::Vector3d incision(-4 * kMm, 0.0, -1 * kMm);
  SubretinalInjectionSpec s = EnFace(0.0, 0.0);
  s.below_ilm = 0.1 * kMm;
  const SubretinalGeometry g = PlaceSubretinalInjection(s, model, incision);
  ASSERT_TRUE(g.ok) << g.why;
  EXPECT_NEAR((g.p_M_final - g.p_M_ilm).norm(), 0.1 * kMm, 0.2 * kUm);
  EXPECT_NEAR((g.p_M_final - g.p_M_ilm).normalized().dot(g.axis_M), 1.0, 1e-9);
}

TEST(SubretinalInjection, SaysWhyWhenThereIsNoRoomOrNoRetina) {
  const AnatomyModel model = TiltedRetina(0.0);
  // Steeply down onto the target: 0.25 mm / sin(68°) = 0.27 mm of retina along the axis.
  const Eigen::Vector3d incision(-2 * kMm, 0.0, -4 * kMm);
  SubretinalInjectionSpec thick = EnFace(0.0, 0.0);
  thick.above_rpe = 0.4 * kMm;  // more than that
  const SubretinalGeometry a = PlaceSubretinalInjection(thick, model, incision);
  EXPECT_FALSE(a.ok);
  EXPECT_TRUE(std::regex_search(
      a.why,
      std::regex(
          R"(the retina is 2[5-9]\d\.?\d* um thick along the axis .* 400 um above the RPE leaves no depth)")))
      << a.why;
  const SubretinalGeometry b = PlaceSubretinalInjection(EnFace(5 * kMm, 0.0), model, incision);
  EXPECT_FALSE(b.ok);
  EXPECT_TRUE(std::regex_search(b.why, std::regex(R"(no retina below the en-face target)")))
      << b.why;
}

TEST(SubretinalInjection, TheCriteriaJudgeWhereTheTipEnded) {
  const AnatomyModel model = TiltedRetina(0.0);
  const Eigen::Vector3d incision(-4 * kMm, 0.0, -1 * kMm);
  const SubretinalGeometry g = PlaceSubretinalInjection(EnFace(0.0, 0.0), model, incision);
  ASSERT_TRUE(g.ok) << g.why;
  // On the planned point: met, with 10 µm (along the axis) to the RPE's plane.
  const SubretinalCriteria at = EvaluateSubretinalInjection(g, model, g.p_M_final);
  EXPECT_TRUE(at.Met());
  EXPECT_NEAR(at.depth_error, 0.0, 1e-12);
  EXPECT_NEAR(at.rpe_clearance, 10 * kUm * g.axis_M.z(), 0.2 * kUm);  // the plane's normal is z
  // 4 µm deeper along the axis: still within 5 µm; 6 µm: not.
  EXPECT_TRUE(EvaluateSubretinalInjection(g, model, g.p_M_final + 4 * kUm * g.axis_M).Met());
  const SubretinalCriteria deep =
      EvaluateSubretinalInjection(g, model, g.p_M_final + 6 * kUm * g.axis_M);
  EXPECT_FALSE(deep.Met());
  EXPECT_NEAR(deep.depth_error, 6 * kUm, 1e-12);
  // Through the RPE: in the choroid, no clearance.
  const SubretinalCriteria through =
      EvaluateSubretinalInjection(g, model, g.p_M_rpe + 20 * kUm * g.axis_M);
  EXPECT_FALSE(through.in_retina);
  EXPECT_LT(through.rpe_clearance, 0.0);
  // Short of the ILM: not in the retina.
  EXPECT_FALSE(EvaluateSubretinalInjection(g, model, g.p_M_ilm - 20 * kUm * g.axis_M).in_retina);
}

// The end face against a plane RPE: the disc's least distance to the plane is its centre's less
// r·sin(tilt) (the rim's deepest point), by geometry. EndFaceClearance bounds it from below, by
// at most its sampling and the distance's tolerance (h + 2 µm, h = 2 µm here).
TEST(SubretinalInjection, TheEndFaceClearanceBoundsTheDiscFromBelow) {
  const double slope = 0.1;
  const AnatomyModel model = TiltedRetina(slope);
  const Eigen::Vector3d n = Eigen::Vector3d(-slope, 0.0, 1.0).normalized();  // into the choroid
  const double r = 20 * kUm;
  for (const Eigen::Vector3d& axis :
       {Eigen::Vector3d(0.4, 0.1, 0.9).normalized(), Eigen::Vector3d(-0.2, 0.3, 0.93).normalized(),
        Eigen::Vector3d::UnitZ().eval()}) {
    const Eigen::Vector3d tip(0.1 * kMm, -0.2 * kMm, 1.2 * kMm + slope * 0.1 * kMm);
    // The RPE plane through (0, 0, 1.25 mm): the tip's distance along n, less the rim's reach.
    const double centre = (Eigen::Vector3d(0, 0, 1.25 * kMm) - tip).dot(n);
    const double sin_tilt = std::sqrt(std::max(0.0, 1.0 - std::pow(axis.dot(n), 2)));
    const double truth = centre - r * sin_tilt;
    const double bound = EndFaceClearance(model, {Tissue::kChoroid}, tip, axis, r);
    EXPECT_LE(bound, truth + 1e-9);
    EXPECT_GE(bound, truth - 4.2 * kUm);
  }
}

// Placed with the cannula's end face: the whole disc keeps above_rpe from the RPE plane, so the
// tip's centre ends deeper than above_rpe only where the axis is upright.
TEST(SubretinalInjection, TheEndFaceKeepsItsDepthAboveTheRpe) {
  const double slope = 0.1;
  const AnatomyModel model = TiltedRetina(slope);
  const Eigen::Vector3d n = Eigen::Vector3d(-slope, 0.0, 1.0).normalized();
  const Eigen::Vector3d incision(-4 * kMm, 0.3 * kMm, -1 * kMm);
  const double r = 20 * kUm;
  const SubretinalGeometry g =
      PlaceSubretinalInjection(EnFace(0.2 * kMm, -0.1 * kMm), model, incision, r);
  ASSERT_TRUE(g.ok) << g.why;
  const double centre = (g.p_M_rpe - g.p_M_final).dot(n);
  const double rim = centre - r * std::sqrt(1.0 - std::pow(g.axis_M.dot(n), 2));
  EXPECT_GE(rim, 10 * kUm - 1e-9);       // never closer than asked
  EXPECT_LE(rim, 10 * kUm + 4.3 * kUm);  // and no farther than the bound's slack
  EXPECT_EQ(model.LabelAt(g.p_M_final), Tissue::kRetina);
}

}  // namespace
}  // namespace sclera
