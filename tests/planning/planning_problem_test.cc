#include "engine/planning/planning_problem.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>

#include "geometry/anatomy/height_slab.h"
#include "tests/support/planning_scenes.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3, kUm = 1e-6;

TEST(PlanningProblem, TheSceneHasRoomAndTheNominalArmKeepsItsRcm) {
  const auto scene = test::MakeAnteriorScene();
  const PlanningProblem problem = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  std::mt19937_64 rng(1);
  int valid = 0;
  for (int k = 0; k < 200; ++k) {
    const std::optional<Configuration> x = test::RandomValidConfiguration(problem, rng, 200);
    if (!x) continue;
    ++valid;
    // The nominal spherical mechanism: every tool line passes through the RCM, the incision.
    EXPECT_LT(problem.RcmError(*x), 1e-9);
    // The tip is in the aqueous.
    EXPECT_EQ(scene->model->LabelAt(problem.ToolPose(*x).translation()), Tissue::kAqueous);
  }
  RecordProperty("valid_of_200", valid);
  EXPECT_GT(valid, 150);
}

TEST(PlanningProblem, JacobiansMatchFiniteDifferences) {
  test::SceneOptions o;
  o.assembly_error_seed = 3;  // tool lines that miss the incision: a non-zero RCM residual
  const auto scene = test::MakeAnteriorScene(o);
  const PlanningProblem problem =
      scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero(), 1.0, true);
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    Configuration x = problem.start();
    x[kTheta1] = -0.6 + 0.5 * u(rng);
    x[kTheta2] = 0.4 * u(rng);
    x[kD3] = 5 * kMm + 3 * kMm * u(rng);
    x[kTheta4] = 2.0 * u(rng);
    for (int k = 0; k < kStageDofs; ++k) x[kArmDofs + k] += 0.5 * kMm * u(rng);
    Eigen::Matrix<double, 3, Eigen::Dynamic> J;
    (void)problem.RcmResidual(x, &J);
    const Eigen::Matrix<double, 3, Eigen::Dynamic> Jt = problem.TipJacobian(x);
    const Eigen::Vector3d p_T(0.01 * kMm, -0.02 * kMm, -3 * kMm);  // off the axis
    const Eigen::Matrix<double, 3, Eigen::Dynamic> Jp = problem.PointJacobian(x, p_T);
    const Eigen::Matrix<double, 3, Eigen::Dynamic> Ja =
        problem.PointJacobian(x, Eigen::Vector3d(0, 0, -2 * kMm));
    for (int i = 0; i < problem.dofs(); ++i) {
      const double h = 1e-6;
      Configuration a = x, b = x;
      a[i] += h;
      b[i] -= h;
      const Eigen::Vector3d fd_r =
          (problem.RcmResidual(a, nullptr) - problem.RcmResidual(b, nullptr)) / (2 * h);
      EXPECT_LT((J.col(i) - fd_r).norm(), 1e-6 * (1.0 + fd_r.norm())) << i;
      const Eigen::Vector3d fd_t =
          (problem.ToolPose(a).translation() - problem.ToolPose(b).translation()) / (2 * h);
      EXPECT_LT((Jt.col(i) - fd_t).norm(), 1e-6 * (1.0 + fd_t.norm())) << i;
      const Eigen::Vector3d fd_p =
          (problem.ToolPose(a) * p_T - problem.ToolPose(b) * p_T) / (2 * h);
      EXPECT_LT((Jp.col(i) - fd_p).norm(), 1e-6 * (1.0 + fd_p.norm())) << i;
      const Eigen::Vector3d q_T(0, 0, -2 * kMm);
      const Eigen::Vector3d fd_a =
          (problem.ToolPose(a) * q_T - problem.ToolPose(b) * q_T) / (2 * h);
      EXPECT_LT((Ja.col(i) - fd_a).norm(), 1e-6 * (1.0 + fd_a.norm())) << i;
    }
  }
}

TEST(PlanningProblem, MarginGradientPredictsTheChangeOfClearance) {
  const auto scene = test::MakeAnteriorScene();
  const PlanningProblem problem = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  std::mt19937_64 rng(4);
  int checked = 0, kinked = 0;
  for (int k = 0; k < 60; ++k) {
    const std::optional<Configuration> x = test::RandomValidConfiguration(problem, rng, 500);
    if (!x) continue;
    Eigen::VectorXd g;
    const double d0 = problem.MarginDistance(*x, nullptr, &g);
    // A small step along the gradient: the distance changes by |g|² step to first order.
    const double step = 2e-5 / std::max(g.norm(), 1e-9);
    const Configuration y = *x + step * g;
    const double d1 = problem.MarginDistance(y);
    const double predicted = step * g.squaredNorm();
    // The distance field is smooth except where the nearest piece or boundary changes (a max
    // of three distances, a min over pieces); a finite step can cross such a kink.
    if (std::abs(d1 - d0 - predicted) > 0.2 * predicted + 0.5 * kUm) ++kinked;
    ++checked;
  }
  EXPECT_GT(checked, 40);
  EXPECT_LE(kinked, checked / 10);
}

TEST(PlanningProblem, ChecksNameWhatIsBroken) {
  const auto scene = test::MakeAnteriorScene();
  const PlanningProblem problem = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  Configuration x(4);
  x << -0.3, 0.2, 4 * kMm, 0.0;
  Configuration beyond = x;
  beyond[kTheta1] = 0.2;  // θ1 ≤ 0
  int joint = -1;
  EXPECT_EQ(problem.Check(beyond, nullptr, &joint), PlanningProblem::Violation::kJointLimit);
  EXPECT_EQ(joint, kTheta1);
  Configuration deep = x;
  deep[kD3] = 20 * kMm;  // through the iris
  Tissue label = Tissue::kAir;
  EXPECT_EQ(problem.Check(deep, &label), PlanningProblem::Violation::kClearance);
  Configuration nan = x;
  nan[0] = std::nan("");
  EXPECT_EQ(problem.Check(nan), PlanningProblem::Violation::kNotFinite);
  EXPECT_THROW((void)scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero(), 0.0),
               std::invalid_argument);
}

// Recentring moves the stage alone: through the incision, perpendicular to the tool axis, when
// its limits allow; else as near as they allow (against an exhaustive search of the box), the
// RCM error falling all along the straight stage move.
TEST(PlanningProblem, RecentringComesAsNearTheIncisionAsTheStageLimitsAllow) {
  test::SceneOptions o;
  o.assembly_error_seed = 7;  // tool lines that miss the incision
  const auto scene = test::MakeAnteriorScene(o);
  const PlanningProblem probe =
      scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero(), 1.0, true);
  std::mt19937_64 rng(5);
  StageMotionLimits tight;
  tight.range = 3 * kUm;
  int bound_by_limits = 0, interior = 0;
  for (int k = 0; k < 8; ++k) {
    const std::optional<Configuration> x = test::RandomValidConfiguration(probe, rng);
    ASSERT_TRUE(x);
    const double before = probe.RcmError(*x);
    ASSERT_GT(before, 5 * kUm);
    const Configuration y = Recentred(probe, *x);
    EXPECT_LT(probe.RcmError(y), 1e-9);
    EXPECT_EQ(y.head<kArmDofs>(), x->head<kArmDofs>());
    // The stage translates the whole arm: the tip moves with it, perpendicular to the axis unless
    // a limit stops that (then it slides along the axis, which moves nothing, to stay inside).
    const Eigen::Vector3d s = probe.Stage(y);
    const DofLimits& pl = probe.limits();
    if (((s - pl.lower.tail<kStageDofs>()).array() > 1e-9).all() &&
        ((pl.upper.tail<kStageDofs>() - s).array() > 1e-9).all()) {
      ++interior;
      const RigidTransform X = probe.ToolPose(*x);
      EXPECT_LT(
          std::abs(X.rotation().col(2).dot(probe.ToolPose(y).translation() - X.translation())),
          1e-12);
    }

    const PlanningProblem limited(*scene->arm, *scene->checker, scene->p_M_incision, 1.0, *x,
                                  GoalSpec{}, true, tight);
    const Configuration z = Recentred(limited, *x);
    const DofLimits& l = limited.limits();
    for (int i = 0; i < limited.dofs(); ++i) {
      EXPECT_GE(z[i], l.lower[i]);
      EXPECT_LE(z[i], l.upper[i]);
    }
    // Every reading of a 21³ grid over the box is at least as far.
    double grid = std::numeric_limits<double>::infinity();
    Configuration g = *x;
    for (int i = 0; i <= 20; ++i) {
      for (int j = 0; j <= 20; ++j) {
        for (int m = 0; m <= 20; ++m) {
          const Eigen::Vector3d f(i / 20.0, j / 20.0, m / 20.0);
          g.tail<kStageDofs>() =
              l.lower.tail<kStageDofs>() +
              f.cwiseProduct(l.upper.tail<kStageDofs>() - l.lower.tail<kStageDofs>());
          grid = std::min(grid, limited.RcmError(g));
        }
      }
    }
    const double after = limited.RcmError(z);
    EXPECT_LE(after, grid + 1e-12);
    if (after > 1e-9) ++bound_by_limits;
    double previous = before;
    for (int i = 1; i <= 20; ++i) {
      const double e = limited.RcmError(*x + (z - *x) * (i / 20.0));
      EXPECT_LE(e, previous + 1e-15);
      previous = e;
    }
  }
  // Most tool lines miss the incision by more than the 3 µm box can make up.
  EXPECT_GE(bound_by_limits, 6);
  EXPECT_GE(interior, 4);
}

// Beside a post standing in the pupil (an island of the iris, its wall the edge of its nodes'
// squares) the iris' margin distance is the distance to that wall less the margin: along a line
// passing it, it changes by no more than the point moves and equals the distance to the nearest
// of the post's squares — the truth from the scan's own nodes. (A maximum of lateral, top and
// bottom terms over filled surfaces jumped here, by a third of a millimetre.)
TEST(PlanningProblem, TheIrisDistanceBesideAPostIsTheDistanceToItsWall) {
  test::SceneOptions o;
  o.posts = {{-2.0 * kMm, 0.0, 0.4 * kMm}};
  const auto scene = test::MakeAnteriorScene(o);
  const AnatomyModel& model = *scene->model;
  TissueSet iris;
  iris.insert(Tissue::kIris);
  // The post's nodes: the iris raised to the cornea in the pupil. The line below stays between
  // the post's top and bottom (1.2 mm and 3.85 mm deep), so its nearest point is on the wall.
  const GeometricScan& scan = model.scan();
  const GeometricSurface* iris_top = scan.Find("iris_anterior");
  ASSERT_NE(iris_top, nullptr);
  std::vector<Eigen::Vector2d> post;
  for (std::int64_t n = 0; n < scan.grid.size(); ++n) {
    if (std::isfinite(iris_top->z[n]) && iris_top->z[n] < 2 * kMm) {
      post.emplace_back(scan.grid.X(n % scan.grid.nx), scan.grid.Y(n / scan.grid.nx));
    }
  }
  ASSERT_GT(post.size(), 100u);
  const auto to_post = [&](const Eigen::Vector3d& p_M) {
    const Eigen::Vector3d p = scan.X_MA.inverse() * p_M;
    double best = INFINITY;
    for (const Eigen::Vector2d& c : post) {
      const double gx = std::max(std::abs(p.x() - c.x()) - 0.5 * scan.grid.dx, 0.0);
      const double gy = std::max(std::abs(p.y() - c.y()) - 0.5 * scan.grid.dy, 0.0);
      best = std::min(best, std::hypot(gx, gy));
    }
    return best;
  };
  const double margin = model.margin(Tissue::kIris);
  const Eigen::Vector3d a(-2.8 * kMm, 0.43 * kMm, 2.9 * kMm), b(-1.2 * kMm, 0.47 * kMm, 3.0 * kMm);
  constexpr int kSteps = 1600;
  const double step = (b - a).norm() / kSteps;
  double previous = model.MarginDistance(a, iris);
  double least = previous;
  int near = 0;
  for (int k = 1; k <= kSteps; ++k) {
    const Eigen::Vector3d p = a + (b - a) * (static_cast<double>(k) / kSteps);
    const double d = model.MarginDistance(p, iris);
    // Within the margin the distance is exact; beyond it the search may stop short by a tenth
    // of the excess.
    ASSERT_LE(std::abs(d - previous), step * 1.001 + 0.2 * std::max(d, 0.0) + 4 * kUm)
        << k << ": " << previous / kUm << " um to " << d / kUm << " um";
    const double truth = to_post(p) - margin;
    if (truth < 0.0) {
      ++near;
      ASSERT_NEAR(d, truth, HeightSlab::kAbsoluteTolerance + 1e-9) << k;
    }
    least = std::min(least, d);
    previous = d;
  }
  EXPECT_GT(near, 100);
  EXPECT_LT(least, -0.02 * kMm);  // the line passes within 80 µm of the wall
}

}  // namespace
}  // namespace sclera
