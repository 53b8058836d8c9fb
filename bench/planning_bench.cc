// Speed of planning on the analytic anterior-segment scene (tests/support/planning_scenes.h):
// RRTConnect + Ipopt (AutomaticControlPoints) + validation at 1 kHz of the longest move among
// seeded random pairs of valid configurations, a move around a post, the longest move across the
// posterior scene's vitreous, and a re-plan (stage recentring and the rest) after the eye moved.
// Targets: plan + optimize + validate a long move ≤ 50 ms; re-plan ≤ 20 ms.
//
//   build/bench/planning_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true

#include <optional>
#include <random>
#include <utility>
#include <vector>

#include <benchmark/benchmark.h>

#include "engine/planning/motion_planner.h"
#include "tests/support/planning_scenes.h"

namespace sclera {
namespace {

// The pair of valid configurations whose tips lie farthest apart among `pairs` seeded draws.
std::pair<Configuration, Configuration> LongestMove(const PlanningProblem& probe, int pairs) {
  std::mt19937_64 rng(17);
  std::pair<Configuration, Configuration> best;
  double longest = -1.0;
  for (int k = 0; k < pairs; ++k) {
    const auto a = test::RandomValidConfiguration(probe, rng);
    const auto b = test::RandomValidConfiguration(probe, rng);
    if (!a || !b) continue;
    const double d = (probe.ToolPose(*a).translation() - probe.ToolPose(*b).translation()).norm();
    if (d > longest) {
      longest = d;
      best = {*a, *b};
    }
  }
  return best;
}

double TipPathLength(const PlanningProblem& problem, const TrajectorySamples& s) {
  double length = 0.0;
  for (int k = 1; k < s.size(); ++k) {
    length += (problem.ToolPose(s.q.col(k)).translation() -
               problem.ToolPose(s.q.col(k - 1)).translation())
                  .norm();
  }
  return length;
}

void BM_PlanOptimizeValidate(benchmark::State& state) {
  const auto scene = test::MakeAnteriorScene();
  const PlanningProblem probe = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  const auto [a, b] = LongestMove(probe, 60);
  const PlanningProblem problem = scene->Problem(a, probe.ToolPose(b).translation());
  MotionPlan plan;
  for (auto _ : state) {
    plan = PlanMotion(problem);
    benchmark::DoNotOptimize(plan.status);
  }
  state.counters["ok"] = plan.ok() ? 1 : 0;
  state.counters["tip_distance_mm"] =
      (problem.ToolPose(a).translation() - problem.goal().p_M_tip).norm() * 1e3;
  if (plan.ok()) {
    state.counters["tip_path_mm"] = TipPathLength(problem, plan.Samples()) * 1e3;
    state.counters["duration_s"] = plan.duration();
    state.counters["plan_ms"] = plan.plan_time * 1e3;
    state.counters["optimize_ms"] = plan.optimize_time * 1e3;
    state.counters["validate_ms"] = plan.validate_time * 1e3;
    state.counters["iterations"] = plan.optimizer_iterations;
  }
}
BENCHMARK(BM_PlanOptimizeValidate)->Unit(benchmark::kMillisecond);

// Around a post standing in front of the incision (the straight motion is blocked): the
// planner's search, the optimizer and the validation all do real work.
void BM_PlanAroundAPost(benchmark::State& state) {
  test::SceneOptions o;
  o.posts = {{-2.0e-3, 0.0, 0.4e-3}};
  const auto scene = test::MakeAnteriorScene(o);
  const std::optional<Eigen::Vector3d> a = test::TipOnRay(*scene, -0.36, 4.3e-3);
  const std::optional<Eigen::Vector3d> b = test::TipOnRay(*scene, 0.36, 4.3e-3);
  if (!a || !b) {
    state.SkipWithError("no start or goal beside the post");
    return;
  }
  const PlanningProblem problem = scene->Problem(*test::LeavableReaching(*scene, *a), *b);
  MotionPlan plan;
  for (auto _ : state) {
    plan = PlanMotion(problem);
    benchmark::DoNotOptimize(plan.status);
  }
  state.counters["ok"] = plan.ok() ? 1 : 0;
  if (plan.ok()) {
    state.counters["tip_distance_mm"] = (*b - *a).norm() * 1e3;
    state.counters["duration_s"] = plan.duration();
    state.counters["plan_ms"] = plan.plan_time * 1e3;
    state.counters["optimize_ms"] = plan.optimize_time * 1e3;
    state.counters["validate_ms"] = plan.validate_time * 1e3;
    state.counters["waypoints"] = static_cast<double>(plan.path.size());
    state.counters["iterations"] = plan.optimizer_iterations;
    state.counters["control_points"] = plan.segments.back().trajectory.points();
  } else {
    state.SetLabel(plan.message);
  }
}
BENCHMARK(BM_PlanAroundAPost)->Unit(benchmark::kMillisecond);

// The posterior segment (tests/support/planning_scenes.h): the longest move among seeded valid
// configurations across the vitreous from a pars plana incision (18 mm: the class of 20 mm
// moves the scene allows).
void BM_PlanOptimizeValidatePosterior(benchmark::State& state) {
  const auto scene = test::MakePosteriorScene();
  const PlanningProblem probe = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  std::mt19937_64 rng(17);
  const test::LongMove move = test::LongestMove(probe, rng, 300, 2e-3, 25e-3);
  const double longest = move.tip_distance;
  const PlanningProblem problem = scene->Problem(move.from, probe.ToolPose(move.to).translation());
  MotionPlan plan;
  for (auto _ : state) {
    plan = PlanMotion(problem);
    benchmark::DoNotOptimize(plan.status);
  }
  state.counters["ok"] = plan.ok() ? 1 : 0;
  state.counters["tip_distance_mm"] = longest * 1e3;
  if (plan.ok()) {
    state.counters["duration_s"] = plan.duration();
    state.counters["plan_ms"] = plan.plan_time * 1e3;
    state.counters["optimize_ms"] = plan.optimize_time * 1e3;
    state.counters["validate_ms"] = plan.validate_time * 1e3;
    state.counters["control_points"] = plan.segments.back().trajectory.points();
  } else {
    state.SetLabel(plan.message);
  }
}
BENCHMARK(BM_PlanOptimizeValidatePosterior)->Unit(benchmark::kMillisecond);

void BM_Replan(benchmark::State& state) {
  test::SceneOptions o;
  o.assembly_error_seed = 7;
  auto scene = test::MakeAnteriorScene(o);
  PlanningProblem probe =
      scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero(), 1.0, true);
  std::mt19937_64 rng(23);
  auto a = test::RandomValidConfiguration(probe, rng);
  auto b = test::RandomValidConfiguration(probe, rng);
  const Configuration start = Recentred(probe, *a);
  // The goal: b's tip with the stage where the start has it (reachable from there).
  Configuration goal = *b;
  goal.tail<3>() = start.tail<3>();
  const PlanningProblem problem =
      scene->Problem(start, probe.ToolPose(goal).translation(), 20e-6, true);
  const MotionPlan first = PlanMotion(problem);
  const TrajectorySamples s = first.Samples();
  const Configuration stopped = s.size() > 0 ? Configuration(s.q.col(s.size() / 2)) : start;
  const RigidTransform X_MnewM(
      Eigen::AngleAxisd(0.5 * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix(),
      Eigen::Vector3d(0.05e-3, 0.05e-3, 0.0));
  scene->model->Repose(X_MnewM);
  const PlanningProblem moved = MovedProblem(problem, X_MnewM, stopped);
  MotionPlan plan;
  for (auto _ : state) {
    plan = Replan(moved);
    benchmark::DoNotOptimize(plan.status);
  }
  state.counters["first_ok"] = first.ok() ? 1 : 0;
  if (!first.ok())
    state.SetLabel("first plan: " + first.message);
  else if (!plan.ok())
    state.SetLabel("re-plan: " + plan.message);
  state.counters["ok"] = plan.ok() ? 1 : 0;
  if (plan.ok()) {
    state.counters["duration_s"] = plan.duration();
    state.counters["plan_ms"] = plan.plan_time * 1e3;
    state.counters["optimize_ms"] = plan.optimize_time * 1e3;
    state.counters["validate_ms"] = plan.validate_time * 1e3;
    state.counters["iterations"] = plan.optimizer_iterations;
    state.counters["control_points"] = plan.segments.back().trajectory.points();
  }
}
BENCHMARK(BM_Replan)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace sclera

BENCHMARK_MAIN();
