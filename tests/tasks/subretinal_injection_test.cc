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
  // The final tip on the axis, 10 µm from the RPE's plane along its normal (above_rpe is a
  // distance from the surface, not along the axis): the placement's bound is low by at most the
  // distance's 2 µm tolerance, never high.
  const Eigen::Vector3d n = Eigen::Vector3d(-slope, 0.0, 1.0).normalized();  // into the choroid
  const double clearance = (rpe - g.p_M_final).dot(n);
  EXPECT_GE(clearance, 10 * kUm - kTol);
  EXPECT_LE(clearance, 12 * kUm + kTol);
  EXPECT_NEAR((g.p_M_final - g.p_M_ilm).normalized().dot(u), 1.0, 1e-9);
  EXPECT_NEAR((g.p_M_pre_injection - (ilm - 1 * kMm * u)).norm(), 0.0, kTol);
  // 1 mm of vitreous and the retina but the last 10–12 µm of clearance (along the axis, over
  // n·u), in 1 µm steps.
  const auto path = [&](double c) { return 1 * kMm + (rpe - ilm).norm() - c / n.dot(u); };
  EXPECT_GE(g.near_field_steps, std::floor(path(12 * kUm + kTol) / kUm));
  EXPECT_LE(g.near_field_steps, std::ceil(path(10 * kUm - kTol) / kUm));
  // The final tip is in the retina, nearer the RPE than the ILM.
  EXPECT_EQ(model.LabelAt(g.p_M_final), Tissue::kRetina);
  EXPECT_LT((g.p_M_final - g.p_M_rpe).norm(), (g.p_M_final - g.p_M_ilm).norm());
}

// below_ilm is the end face's depth under the ILM, along the ILM's normal (here z): the whole
// disc at least that deep, its shallowest point (the rim's, the axis being oblique) no more
// than the distance's 2 µm tolerance deeper.
TEST(SubretinalInjection, ADepthBelowTheIlmIsTheEndFacesDistanceFromIt) {
  const AnatomyModel model = TiltedRetina(0.0);
  const Eigen::Vector3d incision(-4 * kMm, 0.0, -1 * kMm);
  SubretinalInjectionSpec s = EnFace(0.0, 0.0);
  s.below_ilm = 0.1 * kMm;
  for (const double r : {0.0, 20 * kUm}) {
    SCOPED_TRACE(r);
    const SubretinalGeometry g = PlaceSubretinalInjection(s, model, incision, r);
    ASSERT_TRUE(g.ok) << g.why;
    EXPECT_NEAR((g.p_M_final - g.p_M_ilm).normalized().dot(g.axis_M), 1.0, 1e-9);
    const double sin_tilt = std::sqrt(1.0 - g.axis_M.z() * g.axis_M.z());
    const double shallowest = g.p_M_final.z() - r * sin_tilt - 1 * kMm;
    EXPECT_GE(shallowest, 0.1 * kMm - 0.2 * kUm);
    EXPECT_LE(shallowest, 0.1 * kMm + 2.2 * kUm + (r > 0 ? 2 * kUm : 0.0));
  }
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

// The end face measured on a tilted retina's planes, against their geometry: the disc's least
// distance to a plane is its centre's less r·sin(tilt) (the rim's nearest point), for the RPE
// from above and the ILM from below; a face through the RPE is negative.
TEST(SubretinalInjection, MeasuresTheEndFaceAgainstTheSurfaces) {
  const double slope = 0.1;
  const AnatomyModel model = TiltedRetina(slope);
  const Eigen::Vector3d n = Eigen::Vector3d(-slope, 0.0, 1.0).normalized();  // downward normal
  const double r = 20 * kUm;
  for (const Eigen::Vector3d& axis :
       {Eigen::Vector3d(0.4, 0.1, 0.9).normalized(), Eigen::Vector3d(-0.2, 0.3, 0.93).normalized(),
        Eigen::Vector3d::UnitZ().eval()}) {
    for (const double depth : {30 * kUm, 120 * kUm, 231 * kUm}) {
      SCOPED_TRACE(testing::Message() << axis.transpose() << ", " << depth / kUm << " um");
      // A tip `depth` below the ILM plane along its normal, at (0.1, −0.2) mm.
      const Eigen::Vector3d on_ilm(0.1 * kMm, -0.2 * kMm, 1 * kMm + slope * 0.1 * kMm);
      const Eigen::Vector3d tip = on_ilm + depth * n;
      const double sin_tilt = std::sqrt(std::max(0.0, 1.0 - std::pow(axis.dot(n), 2)));
      const double thickness = 0.25 * kMm * n.z();  // the planes 0.25 mm apart along z
      const SurfaceClearance rpe =
          MeasureEndFaceClearance(model, "rpe", SurfaceSide::kAbove, tip, axis, r);
      const SurfaceClearance ilm =
          MeasureEndFaceClearance(model, "ilm", SurfaceSide::kBelow, tip, axis, r);
      ASSERT_TRUE(rpe.found && ilm.found);
      EXPECT_NEAR(rpe.distance, thickness - depth - r * sin_tilt, 0.1 * kUm);
      EXPECT_NEAR(ilm.distance, depth - r * sin_tilt, 0.1 * kUm);
      // The nearest points: one on the disc, one on the plane, apart by the distance.
      EXPECT_NEAR((rpe.p_M_surface - rpe.p_M_face).norm(), rpe.distance, 1e-9);
      EXPECT_NEAR((rpe.p_M_face - tip).dot(axis), 0.0, 1e-9);
      EXPECT_LE((rpe.p_M_face - tip).norm(), r + 1e-9);
      const SurfaceClearance centre =
          MeasureEndFaceClearance(model, "rpe", SurfaceSide::kAbove, tip, axis, 0.0);
      EXPECT_NEAR(centre.distance, thickness - depth, 0.1 * kUm);
    }
  }
  // Through the RPE (its centre 5 µm past the plane along z): negative.
  const Eigen::Vector3d through(0.0, 0.0, 1.255 * kMm);
  EXPECT_LT(MeasureEndFaceClearance(model, "rpe", SurfaceSide::kAbove, through,
                                    Eigen::Vector3d::UnitZ(), r)
                .distance,
            -4 * kUm);
  // Off the scan: nothing to measure.
  EXPECT_FALSE(MeasureEndFaceClearance(model, "rpe", SurfaceSide::kAbove,
                                       Eigen::Vector3d(5 * kMm, 0, 1.1 * kMm),
                                       Eigen::Vector3d::UnitZ(), r)
                   .found);
}

// The criteria judge the pose the tip ended in: the end face's measured clearance against the
// depth asked, within 5 µm; wholly in the retina.
TEST(SubretinalInjection, TheCriteriaJudgeWhereTheTipEnded) {
  const double slope = 0.1;
  const AnatomyModel model = TiltedRetina(slope);
  const Eigen::Vector3d n = Eigen::Vector3d(-slope, 0.0, 1.0).normalized();
  const Eigen::Vector3d incision(-4 * kMm, 0.3 * kMm, -1 * kMm);
  const double r = 20 * kUm;
  const SubretinalInjectionSpec spec = EnFace(0.2 * kMm, -0.1 * kMm);
  const SubretinalGeometry g = PlaceSubretinalInjection(spec, model, incision, r);
  ASSERT_TRUE(g.ok) << g.why;
  const Eigen::Vector3d& u = g.axis_M;
  const double rim = r * std::sqrt(1.0 - std::pow(u.dot(n), 2));
  // The end face's true clearance to the RPE plane at a tip on the axis.
  const auto truth = [&](const Eigen::Vector3d& tip) { return (g.p_M_rpe - tip).dot(n) - rim; };
  const SubretinalCriteria at = EvaluateSubretinalInjection(spec, g, model, g.p_M_final, u, r);
  EXPECT_NEAR(at.depth_measured, truth(g.p_M_final), 0.1 * kUm);
  EXPECT_NEAR(at.depth_error, std::abs(truth(g.p_M_final) - 10 * kUm), 0.1 * kUm);
  EXPECT_NEAR(at.lateral_error, 0.0, 1e-9);
  EXPECT_TRUE(at.in_retina);
  EXPECT_TRUE(at.Met());
  // Placed where the face's true clearance is 10 + 4 µm: met; 10 + 6 µm, or 10 − 6 µm: not.
  const auto placed = [&](double clearance) {
    return g.p_M_final + (truth(g.p_M_final) - clearance) / u.dot(n) * u;
  };
  for (const auto& [clearance, met] :
       {std::pair{14 * kUm, true}, {6 * kUm, true}, {16 * kUm, false}, {4 * kUm, false}}) {
    const Eigen::Vector3d tip = placed(clearance);
    ASSERT_NEAR(truth(tip), clearance, 1e-12);
    const SubretinalCriteria c = EvaluateSubretinalInjection(spec, g, model, tip, u, r);
    EXPECT_NEAR(c.depth_measured, clearance, 0.1 * kUm) << clearance;
    EXPECT_EQ(c.Met(), met) << clearance;
  }
  // Through the RPE: not in the retina; short of the ILM: neither.
  EXPECT_FALSE(
      EvaluateSubretinalInjection(spec, g, model, g.p_M_rpe + 20 * kUm * u, u, r).in_retina);
  EXPECT_FALSE(
      EvaluateSubretinalInjection(spec, g, model, g.p_M_ilm - 20 * kUm * u, u, r).in_retina);
  // From the ILM: below_ilm asked, measured below it.
  SubretinalInjectionSpec deep = spec;
  deep.below_ilm = 0.1 * kMm;
  const SubretinalGeometry gi = PlaceSubretinalInjection(deep, model, incision, r);
  ASSERT_TRUE(gi.ok) << gi.why;
  const SubretinalCriteria ci = EvaluateSubretinalInjection(deep, gi, model, gi.p_M_final, u, r);
  EXPECT_TRUE(ci.from_ilm);
  EXPECT_NEAR(ci.depth_measured, (gi.p_M_final - gi.p_M_ilm).dot(n) - rim, 0.1 * kUm);
  EXPECT_TRUE(ci.Met()) << ci.depth_measured / kUm;
}

// An en-face target over a column where the segmentation left the ILM out (a hole of 3 × 3
// nodes about it, no bridging here): the ILM is taken from the surface about it, and the axis
// runs through the true ILM's point there. Only where no ILM was segmented within 0.15 mm is
// there no target.
TEST(SubretinalInjection, AnEnFaceTargetOverAGapTakesTheIlmAboutIt) {
  const double slope = 0.1;
  const auto make = [&](double hole) {
    const auto ilm = [slope](double x, double) { return 1 * kMm + slope * x; };
    const GeometricScan scan = test::MakeScan(
        {{"ilm",
          [=](double x, double y) {
            return std::hypot(x - 0.2 * kMm, y + 0.1 * kMm) <= hole ? NAN : ilm(x, y);
          }},
         {"rpe", [&](double x, double y) { return ilm(x, y) + 0.25 * kMm; }}},
        LateralGrid{121, 101, -1.5 * kMm, -1.25 * kMm, 25 * kUm, 25 * kUm}, 2.4 * kMm);
    AnatomyOptions options;
    options.build_octree = false;
    return AnatomyModel(scan, EyeKind::kPosterior, options);
  };
  const Eigen::Vector3d incision(-4 * kMm, 0.3 * kMm, -1 * kMm);
  const Eigen::Vector3d truth(0.2 * kMm, -0.1 * kMm, 1 * kMm + slope * 0.2 * kMm);
  const AnatomyModel gap = make(36 * kUm);
  ASSERT_EQ(gap.LabelAt(truth + 5 * kUm * Eigen::Vector3d::UnitZ()), Tissue::kUnknown);
  const SubretinalGeometry g =
      PlaceSubretinalInjection(EnFace(0.2 * kMm, -0.1 * kMm), gap, incision, 20 * kUm);
  EXPECT_FALSE(std::regex_search(g.why, std::regex("no retina below"))) << g.why;
  ASSERT_TRUE(g.ok) << g.why;
  EXPECT_LT((g.axis_M - (truth - incision).normalized()).norm(), 1e-6);
  const AnatomyModel hole = make(0.3 * kMm);
  const SubretinalGeometry none =
      PlaceSubretinalInjection(EnFace(0.2 * kMm, -0.1 * kMm), hole, incision, 20 * kUm);
  EXPECT_FALSE(none.ok);
  EXPECT_TRUE(std::regex_search(none.why, std::regex("no retina below the en-face target")))
      << none.why;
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
