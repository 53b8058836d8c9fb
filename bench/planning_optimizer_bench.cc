// Speed of the trajectory optimizer alone: Ipopt over a 100-control-point B-spline, warm-started
// from a straight joint-space path, on the longest straight move the analytic anterior scene
// allows among seeded random pairs (its chamber is ~8 mm across where the tool reaches, so this
// stands in for the ~20 mm class of moves in a real eye). Reports the median wall time and
// Ipopt's iterations. For comparison, the same path timed on its line without Ipopt (what the
// optimizer does with a straight path by default), with 100 and with 16 control points.
//
//   build/bench/planning_optimizer_bench --benchmark_repetitions=5
//       --benchmark_report_aggregates_only=true   (one command line)

#include <optional>
#include <random>
#include <vector>

#include <benchmark/benchmark.h>

#include "engine/planning/trajectory_optimizer.h"
#include "tests/support/planning_scenes.h"

namespace sclera {
namespace {

struct Move {
  std::unique_ptr<test::PlanningScene> scene;
  std::vector<Configuration> path;
  double tip_distance = 0.0;  // [m]
};

// The longest valid straight motion among 300 seeded random pairs of valid configurations.
const Move& LongMove() {
  static const Move move = [] {
    Move m;
    m.scene = test::MakeAnteriorScene();
    const PlanningProblem sampler =
        m.scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
    std::mt19937_64 rng(21);
    for (int k = 0; k < 300; ++k) {
      const std::optional<Configuration> a = test::RandomValidConfiguration(sampler, rng);
      const std::optional<Configuration> b = test::RandomValidConfiguration(sampler, rng);
      if (!a || !b) continue;
      const double d =
          (sampler.ToolPose(*a).translation() - sampler.ToolPose(*b).translation()).norm();
      if (d > m.tip_distance && sampler.CheckMotion(*a, *b).valid) {
        m.tip_distance = d;
        m.path = {*a, *b};
      }
    }
    return m;
  }();
  return move;
}

void BM_OptimizeTrajectory(benchmark::State& state) {
  const Move& m = LongMove();
  const PlanningProblem problem = m.scene->Problem(
      m.path.front(),
      m.scene->arm
          ->ToolPoseInM(JointVector(m.path.back().head<kArmDofs>()), m.scene->arm->stage_home())
          .translation());
  OptimizerOptions options;
  options.control_points = static_cast<int>(state.range(0));
  options.limited_memory = state.range(1) != 0;
  options.straight_lines = state.range(2) != 0;
  OptimizerResult r;
  for (auto _ : state) {
    r = OptimizeTrajectory(problem, m.path, options);
    benchmark::ClobberMemory();
  }
  state.SetLabel(r.success ? r.status : "failed: " + r.message);
  state.counters["iterations"] = r.iterations;
  state.counters["duration_s"] = r.trajectory.duration();
  state.counters["tip_move_mm"] = m.tip_distance * 1e3;
}

// Arguments: the control points; 0 the exact Hessian of the objective (Gauss–Newton for the RCM
// rows), 1 Ipopt's limited-memory approximation; 0 Ipopt, 1 a straight path timed on its line.
BENCHMARK(BM_OptimizeTrajectory)
    ->Args({100, 0, 0})
    ->Args({100, 1, 0})
    ->Args({100, 0, 1})
    ->Args({16, 0, 1})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace sclera

BENCHMARK_MAIN();
