#include "engine/planning/motion_planner.h"

#include <cmath>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <utility>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "engine/planning/trajectory_io.h"
#include "tests/support/planning_scenes.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3, kUm = 1e-6;

// Independent checks of a sampled motion against the safety contract: limits recomputed from
// the positions by finite differences, the RCM error and every margin at every sample.
void ExpectSafe(const PlanningProblem& problem, const TrajectorySamples& s, double rcm_bound) {
  const DofLimits& l = problem.limits();
  ASSERT_GT(s.size(), 3);
  const double dt = 1e-3;
  for (int k = 0; k < s.size(); ++k) {
    const Configuration x = s.q.col(k);
    for (int i = 0; i < problem.dofs(); ++i) {
      EXPECT_GE(x[i], l.lower[i]);
      EXPECT_LE(x[i], l.upper[i]);
    }
    EXPECT_LE(problem.RcmError(x), rcm_bound) << "t = " << s.t[k];
    EXPECT_GE(problem.MarginDistance(x), 0.0) << "t = " << s.t[k];
  }
  // Finite differences of the 1 kHz positions (the last interval may be shorter: left out).
  // Each difference quotient is the mean of the derivative over its stencil, so it cannot exceed
  // the derivative's bound.
  for (int k = 0; k + 4 < s.size(); ++k) {
    for (int i = 0; i < problem.dofs(); ++i) {
      const double v = (s.q(i, k + 1) - s.q(i, k)) / dt;
      const double a = (s.q(i, k + 2) - 2 * s.q(i, k + 1) + s.q(i, k)) / (dt * dt);
      const double j =
          (s.q(i, k + 3) - 3 * s.q(i, k + 2) + 3 * s.q(i, k + 1) - s.q(i, k)) / (dt * dt * dt);
      EXPECT_LE(std::abs(v), l.velocity[i] * (1 + 1e-6) + 1e-12) << i << " at " << k;
      EXPECT_LE(std::abs(a), l.acceleration[i] * (1 + 1e-6) + 1e-9) << i << " at " << k;
      EXPECT_LE(std::abs(j), l.jerk[i] * (1 + 1e-6) + 1e-6) << i << " at " << k;
    }
  }
  // At rest at both ends.
  EXPECT_LT(s.v.col(0).norm(), 1e-12);
  EXPECT_LT(s.v.col(s.size() - 1).norm(), 1e-9);
}

// A random solvable problem of the plain scene: a valid start and a valid goal configuration's
// tip. Configurations the continuous check cannot leave at all (the certified clearance bound
// already below its tolerance: a margin distance of a micrometre or less) are redrawn: under
// the contract no motion starts or ends there.
std::optional<PlanningProblem> RandomProblem(const test::PlanningScene& scene, std::mt19937_64& rng,
                                             double rcm_bound = 50e-6, bool stage = false) {
  const PlanningProblem probe =
      scene.Problem(Configuration::Zero(4), Eigen::Vector3d::Zero(), rcm_bound, stage);
  for (int draw = 0; draw < 100; ++draw) {
    const auto a = test::RandomValidConfiguration(probe, rng);
    const auto b = test::RandomValidConfiguration(probe, rng);
    if (!a || !b) return std::nullopt;
    if (!probe.CheckMotion(*a, *a).valid || !probe.CheckMotion(*b, *b).valid) continue;
    return scene.Problem(a->head<4>(), probe.ToolPose(*b).translation(), rcm_bound, stage);
  }
  return std::nullopt;
}

TEST(MotionPlanner, PlansOptimizesAndValidatesAroundAPost) {
  test::SceneOptions o;
  o.posts = {{-1.0 * kMm, 0.0, 0.5 * kMm}};
  const auto scene = test::MakeAnteriorScene(o);
  // From one side of the post to the other, both tips 0.3 mm deep in the chamber.
  std::mt19937_64 rng(5);
  const PlanningProblem probe = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  int planned = 0;
  for (int trial = 0; trial < 40 && planned < 3; ++trial) {
    const auto a = test::RandomValidConfiguration(probe, rng);
    const auto b = test::RandomValidConfiguration(probe, rng);
    ASSERT_TRUE(a && b);
    const Eigen::Vector3d pa = probe.ToolPose(*a).translation(),
                          pb = probe.ToolPose(*b).translation();
    // Only pairs the post separates: the straight joint motion between them is not allowed.
    if (probe.CheckMotion(*a, *b).valid) continue;
    if (pa.y() * pb.y() > 0.0) continue;
    const PlanningProblem problem = scene->Problem(*a, pb);
    const MotionPlan plan = PlanMotion(problem);
    ASSERT_TRUE(plan.ok()) << ToString(plan.status) << ": " << plan.message;
    ++planned;
    const TrajectorySamples s = plan.Samples();
    ExpectSafe(problem, s, problem.rcm_bound());
    EXPECT_LT((problem.ToolPose(s.q.col(s.size() - 1)).translation() - pb).norm(),
              problem.goal().tolerance);
    EXPECT_LT((s.q.col(0) - *a).norm(), 1e-12);
    // The report's least clearance per label against every sample's (an exhaustive search).
    ASSERT_EQ(plan.segments.size(), 1U);
    ASSERT_FALSE(plan.segments[0].validation.clearance.empty());
    for (const LabelClearanceSummary& c : plan.segments[0].validation.clearance) {
      double least = std::numeric_limits<double>::infinity();
      for (int k = 0; k < s.size(); ++k) {
        least = std::min(
            least, scene->checker->Clearance(problem.ToolPose(s.q.col(k)), c.label).clearance);
      }
      EXPECT_NEAR(c.min_clearance, least, 1.0 * kUm) << ToString(c.label);
      EXPECT_GE(c.min_clearance, c.margin) << ToString(c.label);
    }
  }
  EXPECT_EQ(planned, 3);
}

TEST(MotionPlanner, SucceedsOnNinetyNinePercentOfRandomProblems) {
  const auto scene = test::MakeAnteriorScene();
  std::mt19937_64 rng(11);
  int solved = 0, total = 0;
  for (int k = 0; k < 100; ++k) {
    const std::optional<PlanningProblem> problem = RandomProblem(*scene, rng);
    ASSERT_TRUE(problem);
    MotionPlannerOptions options;
    options.path.seed = 100 + k;
    const MotionPlan plan = PlanMotion(*problem, options);
    ++total;
    if (plan.ok()) {
      ++solved;
      EXPECT_TRUE(plan.segments.front().validation.valid);
    } else {
      ADD_FAILURE() << k << ": " << ToString(plan.status) << ": " << plan.message;
    }
  }
  RecordProperty("solved", std::to_string(solved) + " of " + std::to_string(total));
  EXPECT_GE(solved, 99);
}

TEST(MotionPlanner, PlansALongMoveAcrossThePosteriorSegment) {
  // From a pars plana incision across the vitreous: the longest move among seeded valid
  // configurations (more than 15 mm between the tips), every sample within the contract.
  const auto scene = test::MakePosteriorScene();
  const PlanningProblem probe = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  std::mt19937_64 rng(29);
  const test::LongMove move = test::LongestMove(probe, rng, 120, 2 * kMm, 25 * kMm);
  const double longest = move.tip_distance;
  ASSERT_GT(longest, 15 * kMm);
  const Eigen::Vector3d goal = probe.ToolPose(move.to).translation();
  const PlanningProblem problem = scene->Problem(move.from, goal);
  const MotionPlan plan = PlanMotion(problem);
  ASSERT_TRUE(plan.ok()) << ToString(plan.status) << ": " << plan.message;
  const TrajectorySamples s = plan.Samples();
  ExpectSafe(problem, s, problem.rcm_bound());
  EXPECT_LT((problem.ToolPose(s.q.col(s.size() - 1)).translation() - goal).norm(),
            problem.goal().tolerance);
  // The retina's margin holds against the analytic ILM: every tool point (sampled along the
  // shaft every 0.1 mm) above the sphere by more than the margin and the shaft's radius.
  for (int k = 0; k < s.size(); k += 10) {
    const RigidTransform X = problem.ToolPose(s.q.col(k));
    for (double z = 0.0; z <= 25 * kMm; z += 0.1 * kMm) {
      const Eigen::Vector3d p = X * Eigen::Vector3d(0, 0, -z);
      if (std::hypot(p.x(), p.y()) > 9.5 * kMm || p.z() < 0.0) continue;
      const double below = test::PlanningScene::PosteriorIlm(p.x(), p.y()) - p.z();
      // The ILM is a sphere: its distance from p is at most the vertical one.
      ASSERT_GT(below, scene->options.retina_margin + scene->options.shaft_radius - 1 * kUm)
          << "t = " << s.t[k] << ", " << z / kMm << " mm behind the tip";
    }
  }
}

TEST(MotionPlanner, InfeasibleGoalsSayWhy) {
  const auto scene = test::MakeAnteriorScene();
  std::mt19937_64 rng(3);
  const PlanningProblem probe = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  const auto a = test::RandomValidConfiguration(probe, rng);
  ASSERT_TRUE(a);
  // In the iris (0.1 mm under its surface, on a tool line of the arm).
  const std::optional<Eigen::Vector3d> in_iris =
      test::TipInIris(scene->Problem(*a, Eigen::Vector3d::Zero()), 0.1 * kMm);
  ASSERT_TRUE(in_iris.has_value());
  const MotionPlan iris = PlanMotion(scene->Problem(*a, *in_iris));
  EXPECT_EQ(iris.status, PlanStatus::kGoalInvalid) << iris.message;
  EXPECT_FALSE(iris.message.empty());
  const MotionPlan far = PlanMotion(scene->Problem(*a, Eigen::Vector3d(0, 30 * kMm, 0)));
  EXPECT_EQ(far.status, PlanStatus::kGoalUnreachable) << far.message;
}

TEST(MotionPlanner, ReplansAfterTheEyeMovedAndKeepsEveryConstraint) {
  test::SceneOptions o;
  o.assembly_error_seed = 7;  // a calibrated arm whose tool lines miss the nominal RCM
  auto scene = test::MakeAnteriorScene(o);
  std::mt19937_64 rng(21);
  const double bound = 20 * kUm;
  // A start whose tool line passes through the incision: the stage placed for it.
  PlanningProblem probe =
      scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero(), 1.0, true);
  std::optional<PlanningProblem> problem;
  for (int trial = 0; trial < 50 && !problem; ++trial) {
    auto a = test::RandomValidConfiguration(probe, rng);
    auto b = test::RandomValidConfiguration(probe, rng);
    ASSERT_TRUE(a && b);
    // Put the stage where the tool line of `a` passes through the incision.
    const Configuration start = Recentred(probe, *a);
    const PlanningProblem p = scene->Problem(start, probe.ToolPose(*b).translation(), bound, true);
    if (p.IsValid(start) && !p.GoalConfigurations().empty()) problem = p;
  }
  ASSERT_TRUE(problem);
  const MotionPlan first = PlanMotion(*problem);
  ASSERT_TRUE(first.ok()) << first.message;
  ExpectSafe(*problem, first.Samples(), bound);

  // Halfway, the eye moves: 0.15 mm sideways and 1° about the vertical through the apex. The
  // tool is stopped where it was (at rest) and the anatomy re-posed.
  const TrajectorySamples s = first.Samples();
  const Configuration stopped = s.q.col(s.size() / 2);
  const RigidTransform X_MnewM(
      Eigen::AngleAxisd(1.0 * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix(),
      Eigen::Vector3d(0.1 * kMm, 0.11 * kMm, 0.0));
  scene->model->Repose(X_MnewM);
  const PlanningProblem moved = MovedProblem(*problem, X_MnewM, stopped);
  ASSERT_GT(moved.RcmError(stopped), bound);  // the incision moved off the tool line
  const MotionPlan again = Replan(moved);
  ASSERT_TRUE(again.ok()) << ToString(again.status) << ": " << again.message;
  ASSERT_EQ(again.segments.size(), 2u);
  EXPECT_EQ(again.segments[0].name, "recentre");
  // The recentring never makes the RCM error worse than where it started ...
  ExpectSafe(moved.WithRcmBound(moved.RcmError(stopped) * (1 + 1e-6) + 1e-9),
             again.segments[0].samples, moved.RcmError(stopped) * (1 + 1e-6) + 1e-9);
  // ... and the rest keeps the bound, the margins of the moved anatomy and the limits, and ends
  // on the moved goal.
  const TrajectorySamples rest = again.segments[1].samples;
  ExpectSafe(moved, rest, bound);
  EXPECT_LT(
      (moved.ToolPose(rest.q.col(rest.size() - 1)).translation() - moved.goal().p_M_tip).norm(),
      moved.goal().tolerance);
  EXPECT_LT((moved.goal().p_M_tip - X_MnewM * problem->goal().p_M_tip).norm(), 1e-12);
}

// A stage that may move only 3 µm cannot follow a 30 µm eye motion: the re-plan says so, and
// how far from the incision its limits leave the tool line.
TEST(MotionPlanner, ReplanningSaysWhenTheStageCannotFollowTheEye) {
  test::SceneOptions o;
  o.assembly_error_seed = 7;
  auto scene = test::MakeAnteriorScene(o);
  std::mt19937_64 rng(23);
  const PlanningProblem probe =
      scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero(), 1.0, true);
  StageMotionLimits tight;
  tight.range = 3 * kUm;
  std::optional<PlanningProblem> problem;
  // A start with room to spare at the incision: the eye's motion must not press the shaft.
  for (int trial = 0; trial < 50 && !problem; ++trial) {
    const std::optional<Configuration> a = test::RandomValidConfiguration(probe, rng);
    ASSERT_TRUE(a);
    const Configuration start = Recentred(probe, *a);
    GoalSpec goal;
    goal.p_M_tip = probe.ToolPose(start).translation();
    const PlanningProblem p(*scene->arm, *scene->checker, scene->p_M_incision, 10 * kUm, start,
                            goal, true, tight);
    if (p.IsValid(start) && p.MarginDistance(start) > 60 * kUm) problem = p;
  }
  ASSERT_TRUE(problem);
  const Configuration start = problem->start();
  const Eigen::Vector3d axis = problem->ToolPose(start).rotation().col(2);
  const RigidTransform X_MnewM(Eigen::Matrix3d::Identity(),
                               axis.cross(Eigen::Vector3d::UnitZ()).normalized() * 30 * kUm);
  scene->model->Repose(X_MnewM);
  const MotionPlan again = Replan(MovedProblem(*problem, X_MnewM, start));
  EXPECT_EQ(again.status, PlanStatus::kInvalidStart);
  EXPECT_THAT(again.message, ::testing::MatchesRegex(".*within 0.0100 mm of the incision: its "
                                                     "limits stop it 0.0[0-9]+ mm from it.*"));
}

// With assembly errors a goal the arm reaches at the start's stage can leave its tool line off
// the incision; the stage must then move too. Goals the arm misses from the start's stage by
// more than the bound are planned, end on the goal, keep every constraint and move the stage.
TEST(MotionPlanner, MovesTheStageToReachAGoalTheArmMissesFromTheStartsStage) {
  test::SceneOptions o;
  o.assembly_error_seed = 7;
  const auto scene = test::MakeAnteriorScene(o);
  std::mt19937_64 rng(41);
  const double bound = 20 * kUm;
  const PlanningProblem probe =
      scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero(), 1.0, true);
  int planned = 0;
  for (int trial = 0; trial < 200 && planned < 3; ++trial) {
    const auto a = test::RandomValidConfiguration(probe, rng);
    const auto b = test::RandomValidConfiguration(probe, rng);
    ASSERT_TRUE(a && b);
    const Configuration start = Recentred(probe, *a), target = Recentred(probe, *b);
    const Eigen::Vector3d goal = probe.ToolPose(target).translation();
    const PlanningProblem p = scene->Problem(start, goal, bound, true);
    // The tip and the incision fix the tool line: the goal is valid when `target` is.
    if (!p.IsValid(start) || !p.IsValid(target)) continue;
    // Only goals whose IK at the start's stage leaves the tool line off the incision.
    const IkResult ik =
        p.arm().InverseKinematicsInM(goal, start[kTheta4], p.Stage(start), p.Joints(start));
    if (!Reached(ik.status)) continue;
    Configuration at_start_stage = start;
    at_start_stage.head<kArmDofs>() = ik.q;
    if (p.RcmError(at_start_stage) <= bound) continue;
    const MotionPlan plan = PlanMotion(p);
    ASSERT_TRUE(plan.ok()) << ToString(plan.status) << ": " << plan.message;
    const TrajectorySamples s = plan.Samples();
    ExpectSafe(p, s, bound);
    const Configuration end = s.q.col(s.size() - 1);
    EXPECT_LT((p.ToolPose(end).translation() - goal).norm(), p.goal().tolerance);
    EXPECT_GT((p.Stage(end) - p.Stage(start)).norm(), 1 * kUm);
    ++planned;
  }
  EXPECT_EQ(planned, 3);
}

// Three motions planned one after another (each from where the one before stopped) and joined:
// the file's contract is one row per millisecond, so every step of the joined samples is
// exactly 1 ms from 0 to the end, across the joins too, and each joined sample is its own
// segment evaluated at that time (less the durations of the segments before it).
TEST(MotionPlanner, JoinedSegmentsStayOnTheMillisecondGrid) {
  const auto scene = test::MakeAnteriorScene();
  std::mt19937_64 rng(37);
  const std::optional<PlanningProblem> first = RandomProblem(*scene, rng);
  ASSERT_TRUE(first);
  std::vector<MotionPlan> plans;
  std::optional<PlanningProblem> problem = *first;
  for (int n = 0; n < 3; ++n) {
    MotionPlan plan = PlanMotion(*problem);
    ASSERT_TRUE(plan.ok()) << n << ": " << plan.message;
    const TrajectorySamples& s = plan.segments.back().samples;
    const Configuration end = s.q.col(s.size() - 1);
    plans.push_back(std::move(plan));
    const std::optional<Configuration> next = test::RandomValidConfiguration(*problem, rng);
    ASSERT_TRUE(next);
    const Eigen::Vector3d goal = problem->ToolPose(*next).translation();
    problem.emplace(scene->Problem(end.head<4>(), goal));
  }
  std::vector<const MotionSegment*> segments;
  for (const MotionPlan& p : plans) {
    for (const MotionSegment& s : p.segments) segments.push_back(&s);
  }
  ASSERT_GE(segments.size(), 3u);
  const TrajectorySamples joined = JoinSamples(segments);
  ASSERT_GT(joined.size(), 3);
  EXPECT_EQ(joined.t.front(), 0.0);
  int off_grid = 0;
  for (int k = 1; k < joined.size(); ++k) {
    const double step = joined.t[k] - joined.t[k - 1];
    if (std::abs(step - 1e-3) > 1e-9) {
      ++off_grid;
      ADD_FAILURE() << "step " << k << " at t = " << joined.t[k] << " s: " << step * 1e6 << " us";
    }
    EXPECT_NEAR(joined.t[k], k * 1e-3, 1e-9) << k;
  }
  EXPECT_EQ(off_grid, 0);
  // Each sample is its segment's own evaluation at the joined time, less the segments before.
  double offset = 0.0;
  std::size_t n = 0;
  Eigen::VectorXd q, v;
  for (int k = 0; k < joined.size(); ++k) {
    while (n + 1 < segments.size() &&
           joined.t[k] > offset + segments[n]->trajectory.duration() + 1e-12) {
      offset += segments[n]->trajectory.duration();
      ++n;
    }
    segments[n]->trajectory.Evaluate(joined.t[k] - offset, &q, &v);
    ASSERT_LT((joined.q.col(k) - q).cwiseAbs().maxCoeff(), 1e-12) << "t = " << joined.t[k];
    ASSERT_LT((joined.v.col(k) - v).cwiseAbs().maxCoeff(), 1e-9) << "t = " << joined.t[k];
  }
  EXPECT_EQ(n + 1, segments.size());
  EXPECT_NEAR(joined.t.back(), offset + segments.back()->trajectory.duration(), 1e-12);
}

TEST(MotionPlanner, WritesTheTrajectoryFileAndReport) {
  const auto scene = test::MakeAnteriorScene();
  std::mt19937_64 rng(31);
  const std::optional<PlanningProblem> problem = RandomProblem(*scene, rng);
  ASSERT_TRUE(problem);
  const MotionPlan plan = PlanMotion(*problem);
  ASSERT_TRUE(plan.ok()) << plan.message;
  const std::filesystem::path dir = test::TempDir("motion_planner_io");
  const TrajectorySamples s = plan.Samples();
  WriteTrajectoryCsv(*problem, s, dir / "trajectory.csv");
  std::ifstream in(dir / "trajectory.csv");
  std::string header;
  std::getline(in, header);
  EXPECT_EQ(header,
            "t_s,theta1_deg,theta2_deg,d3_mm,theta4_deg,d5_mm,tip_x_mm,tip_y_mm,tip_z_mm,axis_x,"
            "axis_y,axis_z");
  int rows = 0;
  std::string line;
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::vector<double> v;
    std::string cell;
    while (std::getline(ss, cell, ',')) v.push_back(std::stod(cell));
    ASSERT_EQ(v.size(), 12u);
    // The tool line is the calibrated model's at the row's joints.
    Configuration x(4);
    x << v[1] * M_PI / 180, v[2] * M_PI / 180, v[3] * 1e-3, v[4] * M_PI / 180;
    const RigidTransform X = problem->ToolPose(x);
    EXPECT_LT((X.translation() * 1e3 - Eigen::Vector3d(v[6], v[7], v[8])).norm(), 1e-5);
    EXPECT_NEAR(v[0], s.t[rows], 1e-6);
    ++rows;
  }
  EXPECT_EQ(rows, s.size());
  const auto j = PlanReport(*problem, plan, "trajectory.csv");
  EXPECT_EQ(j["status"], "solved");
  EXPECT_EQ(j["trajectory"], "trajectory.csv");
  EXPECT_NEAR(j["duration_s"].get<double>(), plan.duration(), 1e-12);
  EXPECT_EQ(j["incision_M_mm"].size(), 3u);
  EXPECT_NEAR(j["rcm_bound_mm"].get<double>(), 0.05, 1e-12);
  EXPECT_LE(j["max_rcm_error_mm"].get<double>(), 0.05);
  ASSERT_TRUE(j["clearance"].contains("iris"));
  EXPECT_GE(j["clearance"]["iris"]["min_mm"].get<double>(),
            j["clearance"]["iris"]["margin_mm"].get<double>());
  for (const char* k : {"plan", "optimize", "validate", "total"}) {
    EXPECT_TRUE(j["timing_s"].contains(k)) << k;
  }
}

}  // namespace
}  // namespace sclera
