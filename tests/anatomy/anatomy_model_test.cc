#include "geometry/anatomy/anatomy_model.h"

#include <cmath>
#include <functional>
#include <random>

#include <gtest/gtest.h>
#include <octomap/OcTree.h>

#include "geometry/oct/segmentation.h"
#include "tests/support/synthetic_scan.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3, kUm = 1e-6;

using test::MakeScan;

// 3 mm × 2.5 mm at 25 µm, centred on the origin.
const LateralGrid kGrid{121, 101, -1.5 * kMm, -1.25 * kMm, 25 * kUm, 25 * kUm};

// z0 + R − √(R² − x² − y²): a surface curving down away from the axis.
test::SurfaceFn Dome(double z0, double R) {
  return [z0, R](double x, double y) { return z0 + R - std::sqrt(R * R - x * x - y * y); };
}

// Anterior: a cornea over a lens (over kGrid), every surface a dome.
GeometricScan DomedLensScan() {
  return MakeScan({{"cornea_anterior", Dome(0.2 * kMm, 8 * kMm)},
                   {"cornea_posterior", Dome(0.9 * kMm, 7 * kMm)},
                   {"lens_anterior", Dome(1.4 * kMm, 10 * kMm)},
                   {"lens_posterior", Dome(2.1 * kMm, 12 * kMm)}},
                  kGrid, 2.4 * kMm);
}

AnatomyOptions Fast() {
  AnatomyOptions o;
  o.build_octree = false;
  return o;
}

TEST(AnatomyModel, FlatRetinaLabelsAndDistancesAreExact) {
  const GeometricScan scan = MakeScan({{"ilm", [](double, double) { return 1.0 * kMm; }},
                                       {"rpe", [](double, double) { return 1.25 * kMm; }}},
                                      kGrid, 2.4 * kMm);
  const AnatomyModel model(scan, EyeKind::kPosterior, Fast());
  EXPECT_EQ(model.LabelAt({0, 0, 0.5 * kMm}), Tissue::kVitreous);
  EXPECT_EQ(model.LabelAt({0, 0, 1.1 * kMm}), Tissue::kRetina);
  EXPECT_EQ(model.LabelAt({0, 0, 1.5 * kMm}), Tissue::kChoroid);
  EXPECT_EQ(model.LabelAt({0, 0, 3.0 * kMm}), Tissue::kUnknown);          // below the depth range
  EXPECT_EQ(model.LabelAt({0, 0, -0.2 * kMm}), Tissue::kUnknown);         // above the window
  EXPECT_EQ(model.LabelAt({2.0 * kMm, 0, 1.1 * kMm}), Tissue::kUnknown);  // outside the view

  const LabelDistance above =
      model.SignedDistance(Tissue::kRetina, {0.1 * kMm, 0.2 * kMm, 0.6 * kMm});
  EXPECT_NEAR(above.distance, 0.4 * kMm, 0.1 * kUm);
  EXPECT_NEAR(above.gradient_M.z(), -1.0, 1e-9);  // away from the retina: up
  const LabelDistance inside = model.SignedDistance(Tissue::kRetina, {0, 0, 1.2 * kMm});
  EXPECT_NEAR(inside.distance, -0.05 * kMm, 0.1 * kUm);
  EXPECT_NEAR(inside.gradient_M.z(), 1.0, 1e-9);  // toward the nearer boundary, the RPE
  EXPECT_NEAR(model.SignedDistance(Tissue::kChoroid, {0, 0, 1.2 * kMm}).distance, 0.05 * kMm,
              0.1 * kUm);
  EXPECT_NEAR(model.SignedDistance(Tissue::kVitreous, {0, 0, 1.2 * kMm}).distance, 0.2 * kMm,
              0.1 * kUm);
  // The unknown above the window and beyond the field of view.
  EXPECT_NEAR(model.SignedDistance(Tissue::kUnknown, {0, 0, 0.3 * kMm}).distance, 0.3 * kMm,
              0.1 * kUm);
  EXPECT_NEAR(model.SignedDistance(Tissue::kUnknown, {1.3 * kMm, 0, 0.8 * kMm}).distance,
              1.5 * kMm + 12.5 * kUm - 1.3 * kMm, 0.1 * kUm);
  // Labels absent from the model are infinitely far.
  EXPECT_TRUE(std::isinf(model.SignedDistance(Tissue::kLens, {0, 0, 0}).distance));
  // Margins.
  AnatomyOptions with_margin = Fast();
  with_margin.margins[static_cast<int>(Tissue::kRetina)] = 0.1 * kMm;
  const AnatomyModel margined(scan, EyeKind::kPosterior, with_margin);
  Tissue nearest = Tissue::kAir;
  EXPECT_NEAR(
      margined.MarginDistance({0, 0, 0.6 * kMm}, {Tissue::kRetina, Tissue::kChoroid}, &nearest),
      0.3 * kMm, 0.1 * kUm);
  EXPECT_EQ(nearest, Tissue::kRetina);
}

TEST(AnatomyModel, SphereShellDistancesToWithinAMicrometre) {
  // The fundus: the bowl of a sphere of radius R centred 12 mm above; the RPE 250 µm outside.
  const double R = 12 * kMm;
  const Eigen::Vector3d c(0.2 * kMm, -0.1 * kMm, 1.0 * kMm - R);
  const auto bowl = [c](double r) {
    return [c, r](double x, double y) {
      return c.z() + std::sqrt(r * r - std::pow(x - c.x(), 2) - std::pow(y - c.y(), 2));
    };
  };
  const GeometricScan scan =
      MakeScan({{"ilm", bowl(R)}, {"rpe", bowl(R + 0.25 * kMm)}}, kGrid, 2.4 * kMm);
  const AnatomyModel model(scan, EyeKind::kPosterior, Fast());
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-0.8 * kMm, 0.8 * kMm), r(R - 0.9 * kMm, R + 0.4 * kMm);
  for (int k = 0; k < 500; ++k) {
    const Eigen::Vector3d dir = Eigen::Vector3d(u(rng), u(rng), R).normalized();
    const Eigen::Vector3d p = c + r(rng) * dir;
    const double rho = (p - c).norm();
    const double to_retina =
        rho < R ? R - rho
                : (rho > R + 0.25 * kMm ? rho - R - 0.25 * kMm
                                        : -std::min(rho - R, R + 0.25 * kMm - rho));
    EXPECT_NEAR(model.SignedDistance(Tissue::kRetina, p).distance, to_retina, 1 * kUm) << k;
    const Tissue want = rho < R                ? Tissue::kVitreous
                        : rho < R + 0.25 * kMm ? Tissue::kRetina
                                               : Tissue::kChoroid;
    if (std::abs(rho - R) > 1 * kUm && std::abs(rho - R - 0.25 * kMm) > 1 * kUm) {
      EXPECT_EQ(model.LabelAt(p), want) << k;
    }
  }
}

TEST(AnatomyModel, CylinderAndPlaneCornerIsNeverOptimistic) {
  // A retina whose ILM is a cylinder (axis along y, radius 3 mm) over part of the field only
  // (x < 0.5 mm): the lateral edge makes a corner, where the distance is a lower bound.
  const double Rc = 3 * kMm;
  const GeometricScan scan =
      MakeScan({{"ilm",
                 [Rc](double x, double) {
                   return x < 0.5 * kMm ? 1.0 * kMm + Rc - std::sqrt(Rc * Rc - x * x) : NAN;
                 }},
                {"rpe",
                 [Rc](double x, double) {
                   return x < 0.5 * kMm ? 1.2 * kMm + Rc - std::sqrt(Rc * Rc - x * x) : NAN;
                 }}},
               kGrid, 2.4 * kMm);
  const AnatomyModel model(scan, EyeKind::kPosterior, Fast());
  const Eigen::Vector3d axis_point(0, 0, 1.0 * kMm + Rc);  // the cylinder's axis (y) passes here
  for (double x = -1.0 * kMm; x <= 0.3 * kMm; x += 0.1 * kMm) {
    const Eigen::Vector3d p(x, 0.1 * kMm, 0.5 * kMm);
    const double rho = std::hypot(p.x() - axis_point.x(), p.z() - axis_point.z());
    EXPECT_NEAR(model.SignedDistance(Tissue::kRetina, p).distance, rho - Rc, 1 * kUm) << x;
  }
  // Beyond the edge (x > 0.5 mm, where the scan saw no retina): the true distance to the
  // retina's edge is at least what the model says.
  for (double x = 0.6 * kMm; x < 1.4 * kMm; x += 0.1 * kMm) {
    const Eigen::Vector3d p(x, 0.0, 1.1 * kMm);
    const double edge_x = 0.5 * kMm - 12.5 * kUm;  // half a node beyond the last column
    const double true_lower = x - edge_x - 25 * kUm;
    EXPECT_GE(model.SignedDistance(Tissue::kRetina, p).distance, true_lower - 1 * kUm) << x;
    EXPECT_LE(model.SignedDistance(Tissue::kRetina, p).distance, x - 0.5 * kMm + 25 * kUm) << x;
  }
}

TEST(AnatomyModel, ReposingEqualsRebuildingFromMovedSurfaces) {
  const auto ilm = [](double x, double y) {
    return 1.0 * kMm + 0.05 * x + 0.1 * std::sin(y / kMm) * kMm;
  };
  const auto rpe = [ilm](double x, double y) { return ilm(x, y) + 0.22 * kMm; };
  const GeometricScan scan = MakeScan({{"ilm", ilm}, {"rpe", rpe}}, kGrid, 2.4 * kMm);
  const RigidTransform X_MnewM(RotZ(0.3) * RotX(0.05),
                               Eigen::Vector3d(0.4 * kMm, -0.2 * kMm, 0.1 * kMm));
  AnatomyModel moved(scan, EyeKind::kPosterior, Fast());
  moved.Repose(X_MnewM);
  GeometricScan moved_scan = scan;
  moved_scan.X_MA = X_MnewM * scan.X_MA;
  const AnatomyModel rebuilt(moved_scan, EyeKind::kPosterior, Fast());
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.5 * kMm, 1.5 * kMm), z(0.0, 2.5 * kMm);
  for (int k = 0; k < 300; ++k) {
    const Eigen::Vector3d p(u(rng), u(rng), z(rng));
    ASSERT_EQ(moved.LabelAt(p), rebuilt.LabelAt(p));
    for (Tissue t : {Tissue::kRetina, Tissue::kVitreous, Tissue::kChoroid, Tissue::kUnknown}) {
      const LabelDistance a = moved.SignedDistance(t, p), b = rebuilt.SignedDistance(t, p);
      ASSERT_NEAR(a.distance, b.distance, 1e-12);
      ASSERT_LT((a.gradient_M - b.gradient_M).norm(), 1e-9);
    }
  }
}

TEST(AnatomyModel, ShadowIsUnknownBelowTheToolOnly) {
  // A tool 0.4 mm above the ILM hides the surfaces under it (a band of columns, |y| < 0.2 mm).
  Occluder tool;
  tool.tip = {0.5 * kMm, 0.0, 0.5 * kMm};
  tool.axis = Eigen::Vector3d(1, 0, 0);
  tool.radius = 0.15 * kMm;
  const auto shadowed = [&](double x, double y) {
    return std::abs(y) < 0.2 * kMm && x < 0.5 * kMm + 50 * kUm;
  };
  const GeometricScan scan =
      MakeScan({{"ilm", [&](double x, double y) { return shadowed(x, y) ? NAN : 0.9 * kMm; }},
                {"rpe", [&](double x, double y) { return shadowed(x, y) ? NAN : 1.15 * kMm; }}},
               kGrid, 2.4 * kMm);
  AnatomyOptions with_tool = Fast();
  with_tool.occluders = {tool};
  const AnatomyModel model(scan, EyeKind::kPosterior, with_tool);
  EXPECT_EQ(model.LabelAt({0, 0, 0.2 * kMm}), Tissue::kVitreous);  // above the tool
  EXPECT_EQ(model.LabelAt({0, 0, 0.6 * kMm}), Tissue::kVitreous);  // in the tool's own place
  EXPECT_EQ(model.LabelAt({0, 0, 0.7 * kMm}), Tissue::kUnknown);   // under it
  EXPECT_EQ(model.LabelAt({0, 0.5 * kMm, 0.7 * kMm}), Tissue::kVitreous);  // beside the shadow
  const AnatomyModel blind(scan, EyeKind::kPosterior, Fast());
  EXPECT_EQ(blind.LabelAt({0, 0, 0.2 * kMm}), Tissue::kUnknown);  // no tool known: all unknown
}

TEST(AnatomyModel, APointLabelledUnknownIsNeverOutsideTheUnknownAtAShadowsEdge) {
  // A blind band of columns (|y| < 0.2 mm, no tool known): unknown from the window's top there,
  // from the bottom of the scan elsewhere. Across the band's edges the label and the distance
  // field must agree that unknown holds (regression: the field interpolated the jump).
  const auto blind = [](double, double y) { return std::abs(y) < 0.2 * kMm; };
  const GeometricScan scan =
      MakeScan({{"ilm", [&](double x, double y) { return blind(x, y) ? NAN : 0.9 * kMm; }},
                {"rpe", [&](double x, double y) { return blind(x, y) ? NAN : 1.15 * kMm; }}},
               kGrid, 2.4 * kMm);
  const AnatomyModel model(scan, EyeKind::kPosterior, Fast());
  int unknown = 0;
  for (double y = 0.1 * kMm; y < 0.35 * kMm; y += 1 * kUm) {
    for (double z : {0.05 * kMm, 0.3 * kMm, 0.8 * kMm}) {
      const Eigen::Vector3d p(0.1 * kMm, y, z);
      if (model.LabelAt(p) != Tissue::kUnknown) continue;
      ++unknown;
      ASSERT_LE(model.SignedDistance(Tissue::kUnknown, p).distance, 1e-9) << y << " " << z;
    }
  }
  EXPECT_GT(unknown, 300);
}

TEST(AnatomyModel, UnknownBeneathARaisedIrisColumnIsTheDistanceToItsWall) {
  // The iris' back is hidden, so it is taken 0.45 mm thick and unknown below: where a column
  // of it stands 0.6 mm higher (a fold or a post on the iris), the unknown's top has a cliff of
  // 0.6 mm at the column's edge. Beside it the unknown is the column's wall, tens of micrometres
  // away, not the floor 0.25 mm below; along a line past it the distance changes by no more
  // than the point moves, and it is negative wherever the label is unknown.
  const auto dome = [](double z0, double R) {
    return [z0, R](double x, double y) { return z0 + R - std::sqrt(R * R - x * x - y * y); };
  };
  const Eigen::Vector2d column(1.1 * kMm, 0.0);
  const double column_radius = 0.2 * kMm;
  const auto raised = [&](double x, double y) {
    return std::hypot(x - column.x(), y - column.y()) <= column_radius;
  };
  const GeometricScan scan = MakeScan(
      {{"cornea_anterior", dome(0.2 * kMm, 8 * kMm)},
       {"cornea_posterior", dome(0.9 * kMm, 7 * kMm)},
       {"iris_anterior",
        [&](double x, double y) {
          return std::hypot(x, y) < 0.8 * kMm ? NAN : (raised(x, y) ? 1.2 * kMm : 1.8 * kMm);
        }}},
      kGrid, 2.4 * kMm);
  const AnatomyModel model(scan, EyeKind::kAnterior, Fast());
  // The raised nodes' squares: the unknown holds them at depth 2 mm (their unknown starts at
  // 1.65 mm), so its distance is at most the lateral distance to them.
  const auto to_raised = [&](const Eigen::Vector3d& p) {
    double best = INFINITY;
    for (std::int64_t n = 0; n < kGrid.size(); ++n) {
      const double x = kGrid.X(n % kGrid.nx), y = kGrid.Y(n / kGrid.nx);
      if (!raised(x, y)) continue;
      best = std::min(best, std::hypot(std::max(std::abs(p.x() - x) - 0.5 * kGrid.dx, 0.0),
                                       std::max(std::abs(p.y() - y) - 0.5 * kGrid.dy, 0.0)));
    }
    return best;
  };
  const Eigen::Vector3d a(0.6 * kMm, 0.26 * kMm, 2.0 * kMm), b(1.6 * kMm, 0.2 * kMm, 2.0 * kMm);
  constexpr int kSteps = 2000;
  const double step = (b - a).norm() / kSteps;
  double previous = model.SignedDistance(Tissue::kUnknown, a).distance;
  int beside = 0;
  for (int k = 1; k <= kSteps; ++k) {
    const Eigen::Vector3d p = a + (b - a) * (static_cast<double>(k) / kSteps);
    const double d = model.SignedDistance(Tissue::kUnknown, p).distance;
    ASSERT_LE(std::abs(d - previous), step * 1.001 + 4 * kUm)
        << k << ": " << previous / kUm << " um to " << d / kUm << " um";
    // A point labelled unknown is inside the unknown. (Not the converse: where the unknown's
    // top takes its neighbours' shallowest depth it overlaps the iris, whose label wins.)
    if (model.LabelAt(p) == Tissue::kUnknown) {
      ASSERT_LE(d, 1e-9) << k;
    }
    const double lateral = to_raised(p);
    ASSERT_LE(d, lateral + 1e-9) << k;
    if (lateral > 0.0 && lateral < 0.1 * kMm) ++beside;
    previous = d;
  }
  EXPECT_GT(beside, 100);  // the line passes beside the column, within 0.1 mm of it
}

TEST(AnatomyModel, OctreeLabelsMatchTheRegionsAndKeepAThinCapsule) {
  // Anterior: cornea, then a lens whose posterior capsule (12 µm) is thinner than a voxel.
  const GeometricScan scan = DomedLensScan();
  AnatomyOptions options;
  options.resolution = 20 * kUm;
  const AnatomyModel model(scan, EyeKind::kAnterior, options);
  ASSERT_NE(model.octree(), nullptr);
  const octomap::OcTree& tree = *model.octree();
  // Built on several threads through node factories: the node count still adds up.
  EXPECT_EQ(tree.size(), tree.calcNumNodes());
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.4 * kMm, 1.4 * kMm), z(-0.2 * kMm, 2.6 * kMm);
  int checked = 0;
  for (int k = 0; k < 3000; ++k) {
    const Eigen::Vector3d p(u(rng), 0.8 * u(rng), z(rng));
    // Away from every boundary by more than a voxel's diagonal (and the capsule's thickness).
    bool near = false;
    for (const GeometricSurface& s : scan.surfaces) {
      const double h =
          s.label == "lens_posterior" || s.label == "lens_anterior" ? 80 * kUm : 40 * kUm;
      near = near || std::abs(p.z() - Dome(0, 1)(0, 0) - 0) < 0 ||
             std::abs(model.SignedDistance(Tissue::kCornea, p).distance) < h ||
             std::abs(model.SignedDistance(Tissue::kCapsule, p).distance) < h;
    }
    if (near) continue;
    const octomap::OcTreeNode* node = tree.search(p.x(), p.y(), p.z());
    ASSERT_NE(node, nullptr);
    ASSERT_EQ(AnatomyModel::DecodeLabel(node->getLogOdds()), model.LabelAt(p)) << p.transpose();
    EXPECT_EQ(tree.isNodeOccupied(node), !IsFree(model.LabelAt(p)));
    ++checked;
  }
  EXPECT_GT(checked, 1000);
  // The posterior capsule is in the tree in every column: no gap to tunnel through.
  const GeometricSurface* lp = scan.Find("lens_posterior");
  for (std::int64_t j = 0; j < kGrid.ny; j += 7) {
    for (std::int64_t i = 0; i < kGrid.nx; i += 7) {
      const double zc = lp->z[kGrid.Index(i, j)] - 6 * kUm;
      const octomap::OcTreeNode* node = tree.search(kGrid.X(i), kGrid.Y(j), zc);
      ASSERT_NE(node, nullptr);
      EXPECT_EQ(AnatomyModel::DecodeLabel(node->getLogOdds()), Tissue::kCapsule) << i << "," << j;
    }
  }
  // Outside the scanned field the tree says unknown (occupied).
  const octomap::OcTreeNode* far = tree.search(5 * kMm, 0.0, 1 * kMm);
  ASSERT_NE(far, nullptr);
  EXPECT_EQ(AnatomyModel::DecodeLabel(far->getLogOdds()), Tissue::kUnknown);
  EXPECT_TRUE(tree.isNodeOccupied(far));
}

// Lens extraction opens the anterior capsule: inside the capsulorhexis the lens begins at its
// anterior surface, outside the capsule stays; the capsule's distance from the lens' middle is
// then the posterior capsule's, not the opened anterior one's.
TEST(AnatomyModel, ACapsulorhexisOpensTheAnteriorCapsuleWithinItsRadius) {
  const GeometricScan scan = DomedLensScan();
  AnatomyOptions closed = Fast();
  AnatomyOptions open = Fast();
  open.capsulorhexis = AnatomyOptions::Capsulorhexis{Eigen::Vector2d::Zero(), 1 * kMm};
  const AnatomyModel before(scan, EyeKind::kAnterior, closed);
  const AnatomyModel after(scan, EyeKind::kAnterior, open);
  const Eigen::Vector3d in_capsule(0.2 * kMm, 0.1 * kMm,
                                   Dome(1.4 * kMm, 10 * kMm)(0.2 * kMm, 0.1 * kMm) + 20 * kUm);
  EXPECT_EQ(before.LabelAt(in_capsule), Tissue::kCapsule);
  EXPECT_EQ(after.LabelAt(in_capsule), Tissue::kLens);
  const Eigen::Vector3d rim(1.2 * kMm, 0.0, Dome(1.4 * kMm, 10 * kMm)(1.2 * kMm, 0.0) + 20 * kUm);
  EXPECT_EQ(after.LabelAt(rim), Tissue::kCapsule);
  // From the lens' middle on the axis: 0.31 mm to the closed anterior capsule's underside
  // (1.44 mm), 0.338 mm to the posterior capsule (2.1 mm less its 12 µm) once it is open.
  const Eigen::Vector3d middle(0.0, 0.0, 1.75 * kMm);
  EXPECT_NEAR(before.SignedDistance(Tissue::kCapsule, middle).distance, 0.31 * kMm, 2 * kUm);
  EXPECT_NEAR(after.SignedDistance(Tissue::kCapsule, middle).distance, 0.338 * kMm, 2 * kUm);
  AnatomyOptions bad = Fast();
  bad.capsulorhexis = AnatomyOptions::Capsulorhexis{Eigen::Vector2d::Zero(), -1.0};
  EXPECT_THROW(AnatomyModel(scan, EyeKind::kAnterior, bad), std::invalid_argument);
}

TEST(AnatomyModel, RejectsBadOptions) {
  const GeometricScan scan =
      MakeScan({{"ilm", [](double, double) { return 1.0 * kMm; }}}, kGrid, 2 * kMm);
  AnatomyOptions bad = Fast();
  bad.resolution = 0.0;
  EXPECT_THROW(AnatomyModel(scan, EyeKind::kPosterior, bad), std::invalid_argument);
  bad = Fast();
  bad.margins[3] = -1.0;
  EXPECT_THROW(AnatomyModel(scan, EyeKind::kPosterior, bad), std::invalid_argument);
}

}  // namespace
}  // namespace sclera
