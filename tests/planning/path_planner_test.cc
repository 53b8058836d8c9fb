#include "engine/planning/path_planner.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <random>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "tests/support/planning_scenes.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3, kUm = 1e-6;
const Eigen::Vector2d kIncisionXy(-5.0 * kMm, 0.0);

// Whether the continuous check can start from x at all. Edges must pass
// PlanningProblem::CheckMotion, and its conservative advancement fails at once where the
// checker's certified clearance bound is below its tolerance — for about half of the
// configurations Check accepts in these scenes (that bound is loose). Starts and goals are
// chosen among the others: from the rest no path exists under the contract.
bool Leavable(const PlanningProblem& problem, const Configuration& x) {
  return problem.CheckMotion(x, x).valid;
}

// A configuration putting the tip on p_M that the continuous check can leave (IK, both θ2
// branches), or nullopt.
std::optional<Configuration> Reaching(const test::PlanningScene& scene,
                                      const Eigen::Vector3d& p_M) {
  const PlanningProblem p = scene.Problem(Configuration::Zero(4), p_M);
  for (const Configuration& x : p.GoalConfigurations()) {
    if (Leavable(p, x)) return x;
  }
  return std::nullopt;
}

// A tip in the chamber on the horizontal ray from the incision at `azimuth` (rad from +x),
// `reach` from it, at the first of `depths` (m) a leavable configuration reaches.
std::optional<Eigen::Vector3d> TipOnRay(const test::PlanningScene& scene, double azimuth,
                                        double reach, const std::vector<double>& depths) {
  const Eigen::Vector2d xy =
      kIncisionXy + reach * Eigen::Vector2d(std::cos(azimuth), std::sin(azimuth));
  for (double z : depths) {
    const Eigen::Vector3d p(xy.x(), xy.y(), z);
    if (Reaching(scene, p)) return p;
  }
  return std::nullopt;
}

std::vector<double> Depths() {
  std::vector<double> z;
  for (double d = 2.6; d < 3.45; d += 0.05) z.push_back(d * kMm);
  return z;
}

// The path's contract: solved, the start first, every waypoint valid, every edge valid by the
// continuous check, the last tip on the goal.
void ExpectValidPath(const PlanningProblem& problem, const PathResult& r) {
  ASSERT_EQ(r.status, PlanStatus::kSolved) << r.message;
  ASSERT_FALSE(r.waypoints.empty());
  EXPECT_TRUE(r.waypoints.front() == problem.start());
  for (std::size_t k = 0; k < r.waypoints.size(); ++k) {
    EXPECT_TRUE(problem.IsValid(r.waypoints[k])) << "waypoint " << k;
    if (k + 1 < r.waypoints.size()) {
      EXPECT_TRUE(problem.CheckMotion(r.waypoints[k], r.waypoints[k + 1]).valid) << "edge " << k;
    }
  }
  const double miss =
      (problem.ToolPose(r.waypoints.back()).translation() - problem.goal().p_M_tip).norm();
  EXPECT_LE(miss, problem.goal().tolerance);
}

// A post in front of the incision, and a start and a goal on either side of it.
struct PostScene {
  std::unique_ptr<test::PlanningScene> scene;
  Configuration start;
  Eigen::Vector3d goal;
};

PostScene MakePostScene() {
  test::SceneOptions o;
  o.posts = {{-2.0 * kMm, 0.0, 0.4 * kMm}};
  PostScene s;
  s.scene = test::MakeAnteriorScene(o);
  const std::optional<Eigen::Vector3d> a = TipOnRay(*s.scene, -0.36, 4.3 * kMm, Depths());
  const std::optional<Eigen::Vector3d> b = TipOnRay(*s.scene, 0.36, 4.3 * kMm, Depths());
  if (a && b) {
    s.start = *Reaching(*s.scene, *a);
    s.goal = *b;
  }
  return s;
}

TEST(PathPlanner, GoesAroundAPost) {
  const PostScene s = MakePostScene();
  ASSERT_EQ(s.start.size(), 4) << "no leavable start and goal on either side of the post";
  const PlanningProblem problem = s.scene->Problem(s.start, s.goal);
  const std::vector<Configuration> goals = problem.GoalConfigurations();
  ASSERT_FALSE(goals.empty());
  // The straight motion to every goal configuration is not allowed.
  for (const Configuration& g : goals) {
    EXPECT_FALSE(problem.CheckMotion(problem.start(), g).valid);
  }
  // Without the post the same straight motion is free: the post is what is in the way.
  const auto plain = test::MakeAnteriorScene();
  const PlanningProblem open = plain->Problem(s.start, s.goal);
  EXPECT_TRUE(open.CheckMotion(open.start(), goals.front()).valid);

  const PathResult r = PlanPath(problem);
  ExpectValidPath(problem, r);
  EXPECT_GE(r.waypoints.size(), 3u);  // not the straight motion
  EXPECT_EQ(r.planner, "RRTConnect");
  EXPECT_GT(r.plan_time, 0.0);
  RecordProperty("waypoints", static_cast<int>(r.waypoints.size()));
  RecordProperty("plan_ms", static_cast<int>(1e3 * r.plan_time));
}

// Two posts 2.5 mm in, across the ray from the incision at 20°, with a gap 0.05 mm wider than
// the shaft with the iris' margins (0.3 mm + 2 × 0.1 mm; below the iris' 0.45 mm a post is
// "unknown", margin 0.05 mm).
struct GapScene {
  static constexpr double kAzimuth = 0.35, kGap = 0.55 * kMm, kRadius = 0.6 * kMm;
  std::unique_ptr<test::PlanningScene> scene;
};

GapScene MakeGapScene() {
  const Eigen::Vector2d along(std::cos(GapScene::kAzimuth), std::sin(GapScene::kAzimuth));
  const Eigen::Vector2d across(-along.y(), along.x());
  const Eigen::Vector2d centre = kIncisionXy + 2.5 * kMm * along;
  const Eigen::Vector2d p1 = centre + (0.5 * GapScene::kGap + GapScene::kRadius) * across;
  const Eigen::Vector2d p2 = centre - (0.5 * GapScene::kGap + GapScene::kRadius) * across;
  test::SceneOptions o;
  o.posts = {{p1.x(), p1.y(), GapScene::kRadius}, {p2.x(), p2.y(), GapScene::kRadius}};
  return GapScene{test::MakeAnteriorScene(o)};
}

TEST(PathPlanner, ThreadsANarrowGapBetweenTwoPosts) {
  const GapScene g = MakeGapScene();
  // The goal lies beyond the gap on its ray: there the shaft is in the gap. The start lies
  // beyond the posts too, but with the shaft past the outside of one of them.
  const std::optional<Eigen::Vector3d> a =
      TipOnRay(*g.scene, GapScene::kAzimuth - 0.7, 4.0 * kMm, Depths());
  const std::optional<Eigen::Vector3d> b =
      TipOnRay(*g.scene, GapScene::kAzimuth, 4.0 * kMm, Depths());
  ASSERT_TRUE(a && b) << "no leavable start and goal";
  const PlanningProblem problem = g.scene->Problem(*Reaching(*g.scene, *a), *b);
  const std::vector<Configuration> goals = problem.GoalConfigurations();
  ASSERT_FALSE(goals.empty());
  for (const Configuration& x : goals) {
    const MotionCheck straight = problem.CheckMotion(problem.start(), x);
    EXPECT_FALSE(straight.valid);
    EXPECT_TRUE(straight.label == Tissue::kIris || straight.label == Tissue::kUnknown)
        << ToString(straight.label);
  }
  // The gap is narrow: with the shaft 0.2 mm off its centre line at the posts (the goal's ray
  // turned by 0.2 mm / 2.5 mm) it runs into a post, either way. (0.1 mm off would be within a
  // post's margin by construction, but the posts are drawn on the 50 µm grid: their edges are
  // where the grid puts them, up to a cell's half-diagonal from the circle.)
  for (const double turn : {-0.08, 0.08}) {
    const Eigen::Vector2d xy =
        kIncisionXy + 4.0 * kMm *
                          Eigen::Vector2d(std::cos(GapScene::kAzimuth + turn),
                                          std::sin(GapScene::kAzimuth + turn));
    const PlanningProblem off =
        g.scene->Problem(problem.start(), Eigen::Vector3d(xy.x(), xy.y(), b->z()));
    const PathResult r = PlanPath(off);
    EXPECT_EQ(r.status, PlanStatus::kGoalInvalid) << turn << ": " << r.message;
  }

  const PathResult r = PlanPath(problem);
  ExpectValidPath(problem, r);
  RecordProperty("plan_ms", static_cast<int>(1e3 * r.plan_time));
}

TEST(PathPlanner, SolvesAtLeast99PercentOfRandomProblems) {
  // Random valid starts and random valid goal configurations' tips in the plain scene, each
  // planned with its own seed. Pairs the continuous check cannot leave or reach are redrawn
  // (see Leavable): no path exists for them under the contract.
  const auto scene = test::MakeAnteriorScene();
  const PlanningProblem any = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  std::mt19937_64 rng(2024);
  constexpr int kProblems = 100;
  int solved = 0, redrawn = 0;
  double slowest = 0.0;
  for (int k = 0; k < kProblems; ++k) {
    std::optional<Configuration> a, b;
    for (int draw = 0; draw < 100; ++draw) {
      a = test::RandomValidConfiguration(any, rng);
      b = test::RandomValidConfiguration(any, rng);
      if (a && b && Leavable(any, *a) && Leavable(any, *b)) break;
      a.reset();
      ++redrawn;
    }
    ASSERT_TRUE(a.has_value());
    const PlanningProblem problem = scene->Problem(*a, any.ToolPose(*b).translation());
    PathPlannerOptions options;
    options.seed = static_cast<std::uint64_t>(k + 1);
    const PathResult r = PlanPath(problem, options);
    slowest = std::max(slowest, r.plan_time + r.simplify_time);
    if (r.status != PlanStatus::kSolved) {
      ADD_FAILURE() << "problem " << k << ": " << ToString(r.status) << ": " << r.message;
      continue;
    }
    ++solved;
    ExpectValidPath(problem, r);
  }
  RecordProperty("solved", solved);
  RecordProperty("redrawn", redrawn);
  RecordProperty("slowest_ms", static_cast<int>(1e3 * slowest));
  EXPECT_GE(solved, 99);
}

TEST(PathPlanner, GoalInsideTheIrisIsInvalid) {
  const auto scene = test::MakeAnteriorScene();
  const PostScene s = MakePostScene();
  ASSERT_EQ(s.start.size(), 4);
  // 0.1 mm deep into the iris, on a tool line of the arm.
  const std::optional<Eigen::Vector3d> in_iris =
      test::TipInIris(scene->Problem(s.start, Eigen::Vector3d::Zero()), 0.1 * kMm);
  ASSERT_TRUE(in_iris.has_value());
  const Eigen::Vector3d tip = *in_iris;
  const PlanningProblem problem = scene->Problem(s.start, tip);
  // The arm reaches it (the IK converges), so the goal is invalid rather than unreachable.
  EXPECT_TRUE(Reached(scene->arm->InverseKinematicsInM(tip, 0.0, scene->arm->stage_home()).status));
  const PathResult r = PlanPath(problem);
  EXPECT_EQ(r.status, PlanStatus::kGoalInvalid);
  EXPECT_TRUE(std::regex_search(r.message, std::regex("^goal invalid: .*clearance \\(iris")))
      << r.message;
  EXPECT_TRUE(r.waypoints.empty());
}

TEST(PathPlanner, GoalOutOfReachIsUnreachable) {
  const auto scene = test::MakeAnteriorScene();
  const PostScene s = MakePostScene();
  ASSERT_EQ(s.start.size(), 4);
  // 30 mm from the incision along the tool's rest direction: d3 reaches 25 mm at most.
  const Eigen::Vector3d tip =
      scene->p_M_incision + 30 * kMm * Eigen::Vector3d(1, 0, 0.15).normalized();
  const PathResult r = PlanPath(scene->Problem(s.start, tip));
  EXPECT_EQ(r.status, PlanStatus::kGoalUnreachable);
  EXPECT_TRUE(std::regex_search(
      r.message, std::regex("^goal unreachable: .*nearest tip is 5\\.000 mm from it")))
      << r.message;
}

TEST(PathPlanner, InvalidStartsAreNamed) {
  const auto scene = test::MakeAnteriorScene();
  Configuration deep(4);
  deep << -0.3, 0.2, 20 * kMm, 0.0;  // through the iris
  PathResult r = PlanPath(scene->Problem(deep, Eigen::Vector3d(-1 * kMm, 0, 3 * kMm)));
  EXPECT_EQ(r.status, PlanStatus::kInvalidStart);
  EXPECT_TRUE(std::regex_search(r.message, std::regex("^invalid start: clearance \\(\\w+")))
      << r.message;
  Configuration beyond(4);
  beyond << 0.2, 0.2, 4 * kMm, 0.0;  // θ1 ≤ 0
  r = PlanPath(scene->Problem(beyond, Eigen::Vector3d(-1 * kMm, 0, 3 * kMm)));
  EXPECT_EQ(r.status, PlanStatus::kInvalidStart);
  EXPECT_TRUE(std::regex_search(
      r.message, std::regex("^invalid start: joint_limit \\(theta1_deg = 11\\.46, limits "
                            "\\[-70, 0\\]\\)")))
      << r.message;
}

TEST(PathPlanner, UnknownPlannerIsReportedWithTheValidNames) {
  const PostScene s = MakePostScene();
  ASSERT_EQ(s.start.size(), 4);
  PathPlannerOptions options;
  options.planner = "RRTSmart";
  const PathResult r = PlanPath(s.scene->Problem(s.start, s.goal), options);
  EXPECT_EQ(r.status, PlanStatus::kUnknownPlanner);
  EXPECT_EQ(ToString(r.status), "unknown_planner");
  EXPECT_TRUE(std::regex_search(
      r.message, std::regex("^unknown planner 'RRTSmart'; one of: RRTConnect, RRT, .*KPIECE1")))
      << r.message;
  options.time_budget = 0.0;
  EXPECT_THROW((void)PlanPath(s.scene->Problem(s.start, s.goal), options), std::invalid_argument);
}

TEST(PathPlanner, SeveralPlannersGoAroundThePost) {
  const PostScene s = MakePostScene();
  ASSERT_EQ(s.start.size(), 4);
  const PlanningProblem problem = s.scene->Problem(s.start, s.goal);
  for (const std::string name : {"RRTConnect", "KPIECE1", "BiTRRT", "LBKPIECE1", "PRM"}) {
    SCOPED_TRACE(name);
    PathPlannerOptions options;
    options.planner = name;
    // Each returns at its first solution: the budget (wall-clock) only has to outlast a machine
    // busy with other work.
    options.time_budget = 10.0;
    const PathResult r = PlanPath(problem, options);
    ExpectValidPath(problem, r);
    EXPECT_EQ(r.planner, name);
  }
}

TEST(PathPlanner, TheSameSeedGivesTheSamePath) {
  const PostScene s = MakePostScene();
  ASSERT_EQ(s.start.size(), 4);
  const PlanningProblem problem = s.scene->Problem(s.start, s.goal);
  PathPlannerOptions options;
  options.seed = 77;
  options.simplify_budget = 5.0;  // simplification runs to its end, not to a clock
  const PathResult a = PlanPath(problem, options);
  const PathResult b = PlanPath(problem, options);
  ASSERT_EQ(a.status, PlanStatus::kSolved) << a.message;
  ASSERT_EQ(b.waypoints.size(), a.waypoints.size());
  for (std::size_t k = 0; k < a.waypoints.size(); ++k) {
    EXPECT_TRUE(a.waypoints[k] == b.waypoints[k]) << k;
  }
}

TEST(PathPlanner, AFreeStraightMotionIsThePath) {
  // Where the straight motion to the goal keeps the contract, it is the path: two waypoints,
  // whatever the planner.
  const auto scene = test::MakeAnteriorScene();
  const std::optional<Eigen::Vector3d> a = TipOnRay(*scene, -0.2, 4.0 * kMm, Depths());
  const std::optional<Eigen::Vector3d> b = TipOnRay(*scene, -0.1, 4.0 * kMm, Depths());
  ASSERT_TRUE(a && b);
  const PlanningProblem problem = scene->Problem(*Reaching(*scene, *a), *b);
  ASSERT_TRUE(problem.CheckMotion(problem.start(), problem.GoalConfigurations().front()).valid);
  const PathResult r = PlanPath(problem);
  ExpectValidPath(problem, r);
  EXPECT_EQ(r.waypoints.size(), 2u);
}

TEST(PathPlanner, EveryListedPlannerRuns) {
  // An easy problem (the straight motion is free) for every planner by name: none may fail to
  // construct or crash, and those that stop at their first solution find one.
  const auto scene = test::MakeAnteriorScene();
  const PlanningProblem any = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  const std::optional<Eigen::Vector3d> a = TipOnRay(*scene, -0.2, 4.0 * kMm, Depths());
  const std::optional<Eigen::Vector3d> b = TipOnRay(*scene, -0.1, 4.0 * kMm, Depths());
  ASSERT_TRUE(a && b);
  const PlanningProblem problem = scene->Problem(*Reaching(*scene, *a), *b);
  ASSERT_TRUE(problem.CheckMotion(problem.start(), problem.GoalConfigurations().front()).valid);
  // Those that return with their first solution must find this one.
  const std::vector<std::string> first_solution = {"RRTConnect", "RRT",       "LazyRRT", "KPIECE1",
                                                   "BKPIECE1",   "LBKPIECE1", "EST",     "BiEST",
                                                   "SBL",        "PDST",      "LazyPRM"};
  int solved = 0;
  for (const std::string& name : PlannerNames()) {
    const bool first =
        std::find(first_solution.begin(), first_solution.end(), name) != first_solution.end();
    PathPlannerOptions options;
    options.planner = name;
    // Those that return at their first solution get a budget (wall-clock) that outlasts a busy
    // machine; the optimizing ones use all of theirs, so theirs stays short.
    options.time_budget = first ? 3.0 : 0.3;
    options.straight_first = false;  // the planner itself must find it
    const PathResult r = PlanPath(problem, options);
    EXPECT_EQ(r.planner, name);
    EXPECT_TRUE(r.status == PlanStatus::kSolved || r.status == PlanStatus::kTimeout)
        << name << ": " << ToString(r.status) << ": " << r.message;
    if (r.status == PlanStatus::kSolved) {
      ++solved;
      ExpectValidPath(problem, r);
    } else {
      EXPECT_TRUE(std::regex_search(r.message, std::regex("^no path within 0.3 s by " + name)))
          << r.message;
      EXPECT_FALSE(first) << name << " did not solve an easy problem: " << r.message;
    }
  }
  RecordProperty("solved", solved);
  EXPECT_GE(solved, static_cast<int>(first_solution.size()));
}

}  // namespace
}  // namespace sclera
