#include "engine/planning/trajectory_optimizer.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
#include <random>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <Eigen/Dense>

#include "engine/planning/motion_planner.h"
#include "tests/support/planning_scenes.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3, kUm = 1e-6;

Eigen::Vector3d Tip(const PlanningProblem& problem, const Configuration& x) {
  return problem.ToolPose(x).translation();
}

// A path between two random valid configurations whose tips are at least `min_tip` apart: the
// straight joint-space motion when it is valid, else two straight motions via a valid midpoint.
std::optional<std::vector<Configuration>> RandomPath(const PlanningProblem& sampler,
                                                     std::mt19937_64& rng, double min_tip,
                                                     int tries = 200) {
  for (int k = 0; k < tries; ++k) {
    const std::optional<Configuration> a = test::RandomValidConfiguration(sampler, rng);
    const std::optional<Configuration> b = test::RandomValidConfiguration(sampler, rng);
    if (!a || !b || (Tip(sampler, *a) - Tip(sampler, *b)).norm() < min_tip) continue;
    if (sampler.CheckMotion(*a, *b).valid) return std::vector<Configuration>{*a, *b};
    for (int m = 0; m < 20; ++m) {
      const std::optional<Configuration> mid = test::RandomValidConfiguration(sampler, rng);
      if (mid && sampler.CheckMotion(*a, *mid).valid && sampler.CheckMotion(*mid, *b).valid) {
        return std::vector<Configuration>{*a, *mid, *b};
      }
    }
  }
  return std::nullopt;
}

// Shortest time of a rest-to-rest motion over `distance` under |v| ≤ v, |a| ≤ a, |j| ≤ j (the
// time-optimal seven-phase profile): a lower bound on any trajectory's duration that moves a
// DOF by that much.
double AccelerationTime(double peak, double a, double j) {
  // From rest to `peak` speed and zero acceleration, jerk-limited (a reached or not).
  return peak * j >= a * a ? peak / a + a / j : 2.0 * std::sqrt(peak / j);
}
double MinimumTime(double distance, double v, double a, double j) {
  if (distance <= 0.0) return 0.0;
  // Speeding up to `peak` and back covers peak · AccelerationTime(peak) (symmetric profiles).
  if (distance >= v * AccelerationTime(v, a, j)) return distance / v + AccelerationTime(v, a, j);
  double lo = 0.0, hi = v;
  for (int k = 0; k < 200; ++k) {
    const double mid = 0.5 * (lo + hi);
    (mid * AccelerationTime(mid, a, j) < distance ? lo : hi) = mid;
  }
  return 2.0 * AccelerationTime(hi, a, j);
}

// The naive comparison: the constant-speed B-spline through the path (control points spread
// evenly by arc length, at rest at the ends) at the shortest knot spacing that meets every
// velocity, acceleration and jerk limit by its control points' differences.
double ConstantSpeedDuration(const PlanningProblem& problem, const std::vector<Configuration>& path,
                             int points) {
  Eigen::MatrixXd w(problem.dofs(), static_cast<Eigen::Index>(path.size()));
  for (std::size_t k = 0; k < path.size(); ++k) w.col(static_cast<Eigen::Index>(k)) = path[k];
  const DofLimits& l = problem.limits();
  const SplineTrajectory s = SplineTrajectory::Through(w, l.velocity, points, 1.0);
  double h = 0.0;
  for (int k = 0; k + 3 < s.points(); ++k) {
    const Eigen::VectorXd d1 = s.control.col(k + 1) - s.control.col(k);
    const Eigen::VectorXd d2 = s.control.col(k + 2) - 2 * s.control.col(k + 1) + s.control.col(k);
    const Eigen::VectorXd d3 = s.control.col(k + 3) - 3 * s.control.col(k + 2) +
                               3 * s.control.col(k + 1) - s.control.col(k);
    for (int i = 0; i < s.dofs(); ++i) {
      h = std::max({h, std::abs(d1[i]) / l.velocity[i],
                    std::sqrt(std::abs(d2[i]) / l.acceleration[i]),
                    std::cbrt(std::abs(d3[i]) / l.jerk[i])});
    }
  }
  return (points - 3) * h;
}

// The default optimization, a straight path timed on its line (`line`) or by Ipopt.
OptimizerResult Optimized(const PlanningProblem& problem, const std::vector<Configuration>& path,
                          bool line) {
  OptimizerOptions options;
  options.straight_lines = line;
  return OptimizeTrajectory(problem, path, options);
}

TEST(TrajectoryOptimizer, NeverExceedsTheLimitsByTheSampledMotion) {
  const auto scene = test::MakeAnteriorScene();
  const PlanningProblem sampler = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  std::mt19937_64 rng(11);
  const std::optional<std::vector<Configuration>> path = RandomPath(sampler, rng, 4 * kMm);
  ASSERT_TRUE(path);
  const PlanningProblem problem = scene->Problem(path->front(), Tip(sampler, path->back()));
  // Both ways of optimizing a straight path: timed on its line, and Ipopt's.
  for (const bool line : {true, false}) {
    SCOPED_TRACE(line ? "timed on the line" : "Ipopt");
    const OptimizerResult r = Optimized(problem, *path, line);
    ASSERT_TRUE(r.success) << r.status << ": " << r.message;
    const DofLimits& l = problem.limits();
    constexpr double kRate = 1000.0, dt = 1.0 / kRate;
    const TrajectorySamples s = Sample(r.trajectory, kRate);
    ASSERT_GT(s.size(), 10);
    // The samples are exact positions of the curve, so a finite difference has no truncation
    // error in the direction that matters: (q_{k+1} − q_k)/Δt is the mean velocity over the step,
    // the second difference over Δt² a weighted mean of the acceleration (weight: the hat
    // B-spline of unit mass), the third over Δt³ one of the jerk (the quadratic B-spline) — so
    // each is bounded by the limit of the derivative it averages. What is left is rounding:
    // each sample is good to a few ulps of |q|, and a difference of order o sums 2^o of them.
    // Only the samples a full step apart count (the last one sits at T, closer than Δt).
    int uniform = s.size();
    if (uniform >= 2 && std::abs(s.t[uniform - 1] - s.t[uniform - 2] - dt) > 1e-12) --uniform;
    const Eigen::MatrixXd q = s.q.leftCols(uniform);
    for (int i = 0; i < problem.dofs(); ++i) {
      const double ulps = 16.0 * std::numeric_limits<double>::epsilon() *
                          std::max(1.0, q.row(i).cwiseAbs().maxCoeff());
      double v = 0, a = 0, j = 0;
      for (int k = 0; k + 1 < uniform; ++k) v = std::max(v, std::abs(q(i, k + 1) - q(i, k)) / dt);
      for (int k = 0; k + 2 < uniform; ++k) {
        a = std::max(a, std::abs(q(i, k + 2) - 2 * q(i, k + 1) + q(i, k)) / (dt * dt));
      }
      for (int k = 0; k + 3 < uniform; ++k) {
        j = std::max(j, std::abs(q(i, k + 3) - 3 * q(i, k + 2) + 3 * q(i, k + 1) - q(i, k)) /
                            (dt * dt * dt));
      }
      EXPECT_LE(v, l.velocity[i] * (1 + 1e-6) + 2 * ulps / dt) << i;
      EXPECT_LE(a, l.acceleration[i] * (1 + 1e-6) + 4 * ulps / (dt * dt)) << i;
      EXPECT_LE(j, l.jerk[i] * (1 + 1e-6) + 8 * ulps / (dt * dt * dt)) << i;
      // The analytic samples too.
      EXPECT_LE(s.v.row(i).cwiseAbs().maxCoeff(), l.velocity[i] * (1 + 1e-6)) << i;
      EXPECT_LE(s.a.row(i).cwiseAbs().maxCoeff(), l.acceleration[i] * (1 + 1e-6)) << i;
      // And the position limits at every sample.
      EXPECT_GE(s.q.row(i).minCoeff(), l.lower[i]) << i;
      EXPECT_LE(s.q.row(i).maxCoeff(), l.upper[i]) << i;
      const std::string route = line ? "line_" : "ipopt_";
      RecordProperty(route + "peak_velocity_ratio_" + std::to_string(i), v / l.velocity[i]);
      RecordProperty(route + "peak_jerk_ratio_" + std::to_string(i), j / l.jerk[i]);
    }
  }
}

TEST(TrajectoryOptimizer, StartsAndEndsAtRestAtThePathsEnds) {
  const auto scene = test::MakeAnteriorScene();
  const PlanningProblem sampler = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  std::mt19937_64 rng(12);
  const std::optional<std::vector<Configuration>> path = RandomPath(sampler, rng, 3 * kMm);
  ASSERT_TRUE(path);
  const PlanningProblem problem = scene->Problem(path->front(), Tip(sampler, path->back()));
  for (const bool line : {true, false}) {
    SCOPED_TRACE(line ? "timed on the line" : "Ipopt");
    const OptimizerResult r = Optimized(problem, *path, line);
    ASSERT_TRUE(r.success) << r.status << ": " << r.message;
    const TrajectorySamples s = Sample(r.trajectory);
    const int last = s.size() - 1;
    EXPECT_DOUBLE_EQ(s.t[last], r.trajectory.duration());
    EXPECT_LT((s.q.col(0) - path->front()).norm(), 1e-12);
    EXPECT_LT((s.q.col(last) - path->back()).norm(), 1e-12);
    EXPECT_LT(s.v.col(0).norm(), 1e-12);
    EXPECT_LT(s.a.col(0).norm(), 1e-12);
    EXPECT_LT(s.v.col(last).norm(), 1e-12);
    EXPECT_LT(s.a.col(last).norm(), 1e-12);
    // And it reaches the goal the problem names.
    EXPECT_TRUE(problem.SatisfiesGoal(s.q.col(last)));
  }
}

TEST(TrajectoryOptimizer, KeepsTheRcmWithTheStageWhenTheToolLinesMissTheIncision) {
  test::SceneOptions o;
  o.assembly_error_seed = 3;  // tool lines that miss the nominal RCM by tenths of a mm
  const auto scene = test::MakeAnteriorScene(o);
  constexpr double kBound = 50 * kUm;
  // Configurations drawn without the RCM (a loose bound), then put on it by the stage.
  const PlanningProblem loose =
      scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero(), 1.0, true);
  std::mt19937_64 rng(13);
  std::optional<PlanningProblem> problem;
  std::vector<Configuration> path;
  double miss = 0.0;  // the RCM error the joints alone would have, at the stage's home
  for (int attempt = 0; attempt < 100 && !problem; ++attempt) {
    const std::optional<Configuration> a0 = test::RandomValidConfiguration(loose, rng);
    const std::optional<Configuration> b0 = test::RandomValidConfiguration(loose, rng);
    if (!a0 || !b0 || (Tip(loose, *a0) - Tip(loose, *b0)).norm() < 3 * kMm) continue;
    const Configuration a = Recentred(loose, *a0), b = Recentred(loose, *b0);
    PlanningProblem candidate = scene->Problem(a, Tip(loose, b), kBound, true);
    if (!candidate.IsValid(a) || !candidate.IsValid(b)) continue;
    // Waypoints on the RCM along the straight joint motion, each straight piece checked.
    std::vector<Configuration> waypoints{a};
    constexpr int kPieces = 8;
    bool valid = true;
    for (int k = 1; k <= kPieces && valid; ++k) {
      const double f = static_cast<double>(k) / kPieces;
      const Configuration x = k == kPieces ? b : Recentred(candidate, (1 - f) * a + f * b);
      valid = candidate.IsValid(x) && candidate.CheckMotion(waypoints.back(), x).valid;
      waypoints.push_back(x);
    }
    if (!valid) continue;
    miss = std::max(loose.RcmError(*a0), loose.RcmError(*b0));
    problem.emplace(std::move(candidate));
    path = std::move(waypoints);
  }
  ASSERT_TRUE(problem);
  EXPECT_GT(miss, 4 * kBound) << "the scene should need the stage";
  RecordProperty("rcm_miss_without_stage_um", miss / kUm);

  const OptimizerResult r = OptimizeTrajectory(*problem, path);
  ASSERT_TRUE(r.success) << r.status << ": " << r.message;
  const TrajectorySamples s = Sample(r.trajectory);
  double worst = 0.0, stage_motion = 0.0;
  for (int k = 0; k < s.size(); ++k) {
    worst = std::max(worst, problem->RcmError(s.q.col(k)));
    stage_motion = std::max(
        stage_motion, (s.q.col(k).tail<kStageDofs>() - path.front().tail<kStageDofs>()).norm());
  }
  EXPECT_LE(worst, kBound);
  EXPECT_GT(stage_motion, 10 * kUm) << "the stage compensates";
  RecordProperty("worst_rcm_error_um", worst / kUm);
  RecordProperty("stage_motion_um", stage_motion / kUm);
}

// Two posts standing in the chamber, between the incision and the pupil.
test::SceneOptions PostScene() {
  test::SceneOptions o;
  o.posts = {{-1.5 * kMm, 1.2 * kMm, 0.4 * kMm}, {-1.5 * kMm, -1.2 * kMm, 0.4 * kMm}};
  return o;
}

// The least margin distance along the straight motion a → b (sampled finely) and whether a post
// is what it is least to.
double LeastAlong(const PlanningProblem& problem, const test::SceneOptions& o,
                  const std::vector<Configuration>& path, bool* near_post) {
  double least = std::numeric_limits<double>::infinity();
  *near_post = false;
  for (std::size_t seg = 0; seg + 1 < path.size(); ++seg) {
    for (int k = 0; k <= 50; ++k) {
      const Configuration x = path[seg] + (k / 50.0) * (path[seg + 1] - path[seg]);
      LabelClearance c;
      Tissue label = Tissue::kUnknown;
      const double d = problem.checker().MarginDistance(problem.ToolPose(x), &label, &c);
      if (d < least) {
        least = d;
        *near_post = false;
        for (const test::Post& p : o.posts) {
          *near_post |= std::hypot(c.tissue_point_M.x() - p.x, c.tissue_point_M.y() - p.y) <
                        p.radius + 0.1 * kMm;
        }
      }
    }
  }
  return least;
}

TEST(TrajectoryOptimizer, KeepsEveryMarginAtEverySampleNearPosts) {
  const test::SceneOptions o = PostScene();
  const auto scene = test::MakeAnteriorScene(o);
  const PlanningProblem sampler = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  std::mt19937_64 rng(14);
  int checked = 0;
  for (int attempt = 0; attempt < 300 && checked < 2; ++attempt) {
    const std::optional<std::vector<Configuration>> path = RandomPath(sampler, rng, 2 * kMm, 5);
    if (!path) continue;
    bool near_post = false;
    const double least = LeastAlong(sampler, o, *path, &near_post);
    // Paths that pass a post closely: the optimizer must not cut the corner.
    if (!near_post || least > 150 * kUm) continue;
    const PlanningProblem problem = scene->Problem(path->front(), Tip(sampler, path->back()));
    RecordProperty("path_least_margin_distance_um_" + std::to_string(checked), least / kUm);
    for (const bool line : {true, false}) {
      const OptimizerResult r = Optimized(problem, *path, line);
      ASSERT_TRUE(r.success) << r.status << ": " << r.message;
      const TrajectorySamples s = Sample(r.trajectory);
      double worst = std::numeric_limits<double>::infinity();
      for (int k = 0; k < s.size(); ++k) {
        worst = std::min(worst, problem.MarginDistance(s.q.col(k)));
      }
      EXPECT_GE(worst, 0.0) << (line ? "on the line" : "Ipopt") << ": margin broken by "
                            << -worst / kUm << " µm";
      RecordProperty(std::string(line ? "line" : "ipopt") + "_least_margin_distance_um_" +
                         std::to_string(checked),
                     worst / kUm);
    }
    ++checked;
  }
  EXPECT_GE(checked, 1) << "no path passing close to a post found";
}

TEST(TrajectoryOptimizer, SucceedsOnSeededRandomMovesAndBeatsTheConstantSpeedSpline) {
  const auto scene = test::MakeAnteriorScene();
  const PlanningProblem sampler = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  std::mt19937_64 rng(15);
  constexpr int kProblems = 20, kPoints = 100;
  int solved = 0, faster = 0;
  double ratio_sum = 0.0;
  for (int n = 0; n < kProblems; ++n) {
    const std::optional<std::vector<Configuration>> path = RandomPath(sampler, rng, 2 * kMm);
    ASSERT_TRUE(path);
    const PlanningProblem problem = scene->Problem(path->front(), Tip(sampler, path->back()));
    OptimizerOptions options;
    options.control_points = kPoints;
    const OptimizerResult r = OptimizeTrajectory(problem, *path, options);
    if (!r.success) {
      ADD_FAILURE() << "problem " << n << ": " << r.status << ": " << r.message;
      continue;
    }
    ++solved;
    // Slower than physics allows no DOF: the time-optimal rest-to-rest motion over its net
    // displacement, under its own limits, is a lower bound.
    const DofLimits& l = problem.limits();
    double fastest = 0.0;
    for (int i = 0; i < problem.dofs(); ++i) {
      fastest = std::max(fastest, MinimumTime(std::abs(path->back()[i] - path->front()[i]),
                                              l.velocity[i], l.acceleration[i], l.jerk[i]));
    }
    const double naive = ConstantSpeedDuration(problem, *path, kPoints);
    EXPECT_GE(r.trajectory.duration(), fastest) << n;
    // Never slower than the constant-speed spline (the optimizer falls back to it when Ipopt's
    // answer is slower), and faster on nearly every move.
    EXPECT_LE(r.trajectory.duration(), naive * (1.0 + 1e-9)) << n;
    faster += r.trajectory.duration() < 0.95 * naive ? 1 : 0;
    ratio_sum += r.trajectory.duration() / naive;
  }
  EXPECT_GE(solved, 19);  // ≥ 95 %
  EXPECT_GE(faster, 18);  // ≥ 90 % at least 5 % faster
  RecordProperty("solved_of_20", solved);
  if (solved > 0) RecordProperty("mean_duration_over_constant_speed", ratio_sum / solved);
}

// A straight path keeps its line: the curve stays on the segment, moves along it one way only,
// and is timed close to the fastest any motion along that line can be (the time-optimal
// rest-to-rest profile of the line parameter under every DOF's limits) and no slower than
// Ipopt's solution of the same path, which may leave the line.
TEST(TrajectoryOptimizer, TimesAStraightPathOnItsLine) {
  const auto scene = test::MakeAnteriorScene();
  const PlanningProblem sampler = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  std::mt19937_64 rng(16);
  int checked = 0;
  double worst_over_optimal = 0.0, worst_over_ipopt = 0.0;
  for (int attempt = 0; attempt < 100 && checked < 10; ++attempt) {
    const std::optional<std::vector<Configuration>> path = RandomPath(sampler, rng, 1 * kMm, 5);
    if (!path || path->size() != 2) continue;
    const PlanningProblem problem = scene->Problem(path->front(), Tip(sampler, path->back()));
    const OptimizerResult r = OptimizeTrajectory(problem, *path);
    ASSERT_TRUE(r.success) << r.status << ": " << r.message;
    EXPECT_EQ(r.status, "timed_on_the_line");
    const Configuration a = path->front(), d = path->back() - a;
    const TrajectorySamples s = Sample(r.trajectory);
    double previous = 0.0;
    for (int k = 0; k < s.size(); ++k) {
      const double sigma = d.dot(s.q.col(k) - a) / d.squaredNorm();
      EXPECT_LT((s.q.col(k) - a - sigma * d).norm(), 1e-12 * d.norm()) << k;
      EXPECT_GE(sigma, -1e-12);
      EXPECT_LE(sigma, 1.0 + 1e-12);
      EXPECT_GE(sigma, previous - 1e-12) << k;
      previous = sigma;
    }
    // The line parameter σ ∈ [0, 1] moves DOF i by σ d_i: its limits are each DOF's over |d_i|.
    const DofLimits& l = problem.limits();
    double v = std::numeric_limits<double>::infinity(), acc = v, jerk = v;
    for (int i = 0; i < problem.dofs(); ++i) {
      if (d[i] == 0.0) continue;
      v = std::min(v, l.velocity[i] / std::abs(d[i]));
      acc = std::min(acc, l.acceleration[i] / std::abs(d[i]));
      jerk = std::min(jerk, l.jerk[i] / std::abs(d[i]));
    }
    const double optimal = MinimumTime(1.0, v, acc, jerk);
    EXPECT_GE(r.trajectory.duration(), optimal * (1 - 1e-9));
    worst_over_optimal = std::max(worst_over_optimal, r.trajectory.duration() / optimal);
    const OptimizerResult n = Optimized(problem, *path, false);
    ASSERT_TRUE(n.success) << n.status << ": " << n.message;
    worst_over_ipopt =
        std::max(worst_over_ipopt, r.trajectory.duration() / n.trajectory.duration());
    ++checked;
  }
  EXPECT_EQ(checked, 10);
  // The smoothest timing of 16 control points, not the time-optimal one: the bang-bang profile
  // it is measured against has jerk switching at full limit, which a spline that minimizes jerk
  // does not attempt (about a third slower on these moves).
  EXPECT_LT(worst_over_optimal, 1.5);
  // Ipopt may bend off the line and so time the path a little differently; it is not faster.
  EXPECT_LT(worst_over_ipopt, 1.0 + 1e-3);
  RecordProperty("worst_duration_over_time_optimal", worst_over_optimal);
  RecordProperty("worst_duration_over_ipopt", worst_over_ipopt);
}

TEST(TrajectoryOptimizer, APathThroughAPostFailsNamingTheClearance) {
  test::SceneOptions o;
  o.posts = {{-1.0 * kMm, 0.0, 0.8 * kMm}};
  const auto scene = test::MakeAnteriorScene(o);
  const PlanningProblem sampler = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  // The straight motion between the two sweeps the shaft through the post.
  const auto across = test::AcrossAPost(*scene);
  ASSERT_TRUE(across);
  const std::optional<std::vector<Configuration>> path =
      std::vector<Configuration>{across->first, across->second};
  ASSERT_TRUE(path);
  const PlanningProblem problem = scene->Problem(path->front(), Tip(sampler, path->back()));
  const OptimizerResult r = OptimizeTrajectory(problem, *path);
  EXPECT_FALSE(r.success);
  EXPECT_FALSE(r.status.empty());
  EXPECT_THAT(r.message,
              ::testing::ContainsRegex(
                  "^Ipopt: .* — clearance to (iris|unknown) cannot be kept at knot [0-9]+"));
  RecordProperty("message", r.message);
}

TEST(TrajectoryOptimizer, RejectsInvalidArguments) {
  const auto scene = test::MakeAnteriorScene();
  const PlanningProblem sampler = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  std::mt19937_64 rng(17);
  const std::optional<Configuration> a = test::RandomValidConfiguration(sampler, rng);
  ASSERT_TRUE(a);
  const PlanningProblem problem = scene->Problem(*a, Tip(sampler, *a));
  EXPECT_THROW((void)OptimizeTrajectory(problem, {*a}), std::invalid_argument);
  EXPECT_THROW((void)OptimizeTrajectory(problem, {*a, Configuration::Zero(7)}),
               std::invalid_argument);
  OptimizerOptions few;
  few.control_points = 7;
  EXPECT_THROW((void)OptimizeTrajectory(problem, {*a, *a}, few), std::invalid_argument);
}

TEST(AutomaticControlPoints, SixteenForAStraightPathElseGrowWithTheToolsMotion) {
  // A path with a corner: its tool-point motion bound (ToolMotionBound: 1 per m of d3, 0.05 m
  // per rad) over 0.25 mm, plus the 6 fixed end points, within [16, 100].
  const Configuration a = Configuration::Zero(4);
  const auto via = [&](double d3, double theta1) {
    Configuration mid = a, end = a;
    mid[kD3] = 0.5 * d3;
    end[kD3] = d3;
    end[kTheta1] = theta1;
    return std::vector<Configuration>{a, mid, end};
  };
  EXPECT_EQ(AutomaticControlPoints(via(5e-3, 0.0)), 26);   // 5 mm: 20 + 6
  EXPECT_EQ(AutomaticControlPoints(via(1e-3, 0.0)), 16);   // 1 mm: 4 + 6, raised to the least
  EXPECT_EQ(AutomaticControlPoints(via(1e-3, 0.5)), 100);  // 25 mm of tool motion and 1: capped
  // Two per waypoint interval at the least: 20 intervals of 0.1 mm.
  std::vector<Configuration> many;
  for (int k = 0; k <= 20; ++k) {
    Configuration x = a;
    x[kD3] = 1e-4 * k;
    many.push_back(x);
  }
  EXPECT_EQ(AutomaticControlPoints(many), 46);
  // A straight path, however long.
  Configuration far = a;
  far[kTheta1] = 0.5;
  EXPECT_EQ(AutomaticControlPoints({a, far}), 16);
}

}  // namespace
}  // namespace sclera
