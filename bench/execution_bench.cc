// Execution: the run record's cost to the control loop (one Push per 1 ms cycle) and its
// writer's (one transaction per 50 ms, synchronous in full), and the simulated arm's cycle.

#include <cmath>
#include <filesystem>

#include <unistd.h>

#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include "engine/execution/executor.h"
#include "engine/execution/run_record.h"
#include "geometry/kinematics/calibrated_arm.h"
#include "geometry/robot/robot_description.h"
#include "hw/simulated_arm.h"

namespace sclera {
namespace {

std::filesystem::path Scratch(const std::string& name) {
  const auto d =
      std::filesystem::temp_directory_path() / fmt::format("sclera_execution_bench_{}", ::getpid());
  std::filesystem::create_directories(d);
  const auto f = d / name;
  std::filesystem::remove(f);
  return f;
}

RecordSample Sample(std::int64_t k) {
  RecordSample s;
  s.t = 1e-3 * static_cast<double>(k);
  for (std::size_t i = 0; i < kRecordDofs; ++i) s.command[i] = s.measured[i] = 1e-3 * s.t;
  return s;
}

// The control loop's side: one sample handed to the recorder, the writer committing beside it
// (a minute of cycles per repetition, as fast as they come: the queue holds them all).
void BM_RecorderPush(benchmark::State& state) {
  RunRecorder recorder(Scratch("push.sqlite"), RunInfo{});
  std::int64_t k = 0;
  for (auto _ : state) benchmark::DoNotOptimize(recorder.Push(Sample(k++)));
  recorder.Finish("completed");
  state.counters["dropped"] = static_cast<double>(recorder.dropped());
}
BENCHMARK(BM_RecorderPush)->Iterations(60000)->Repetitions(5);

// The writer's side: a 50 ms batch (50 samples) inserted and committed, per sample.
void BM_RecordCommitBatch(benchmark::State& state) {
  const auto record = RunRecord::Create(Scratch("batch.sqlite"), RunInfo{});
  std::int64_t k = 0;
  for (auto _ : state) {
    for (int i = 0; i < 50; ++i) record->Add(Sample(k++));
    record->Commit();
  }
  state.SetItemsProcessed(k);
  state.counters["us_per_sample"] = benchmark::Counter(
      static_cast<double>(k), benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_RecordCommitBatch)->Unit(benchmark::kMillisecond);

// One bus cycle of the simulated arm (five drives, 20 integration steps each).
void BM_SimulatedArmCycle(benchmark::State& state) {
  const RobotDescription robot =
      LoadRobotDescription(std::filesystem::path(SCLERA_DATA_DIR) / "robots" / "iriss2.yaml");
  SimulatedArm arm(robot);
  ArmDriveCommand command;
  ArmDriveFeedback feedback;
  for (auto _ : state) benchmark::DoNotOptimize(arm.Exchange(command, &feedback));
}
BENCHMARK(BM_SimulatedArmCycle);

// A rest-to-rest sweep of θ1, θ2, d3 and θ4 lasting `seconds` (a minute's work for 60 s).
ExecutionPlan Sweep(const RobotDescription& robot, double seconds) {
  const JointVector a(-0.5, 0.25, 8e-3, 0.2), b(-0.4, 0.15, 11e-3, 0.7);
  ExecutionPlan plan;
  const int n = static_cast<int>(std::lround(seconds * 1000)) + 1;
  plan.samples.q.resize(4, n);
  plan.samples.v.resize(4, n);
  plan.samples.a.resize(4, n);
  for (int k = 0; k < n; ++k) {
    const double u = static_cast<double>(k) / (n - 1);
    const double p = u * u * u * (10 - 15 * u + 6 * u * u);
    plan.samples.t.push_back(1e-3 * k);
    plan.samples.q.col(k) = a + p * (b - a);
    plan.samples.v.col(k).setZero();
    plan.samples.a.col(k).setZero();
  }
  plan.stage_reading = robot.arms.front().stage.home;
  return plan;
}

// The plan executed on the simulated arm (real time or as fast as possible), recorded; the
// loop's compute per cycle (median, 99.9th percentile, worst) and its overruns as counters.
void Execute(benchmark::State& state, double seconds, bool realtime) {
  const RobotDescription robot =
      LoadRobotDescription(std::filesystem::path(SCLERA_DATA_DIR) / "robots" / "iriss2.yaml");
  const CalibratedArm arm(robot, Calibration::Nominal(robot, robot.arms.front().name));
  const ExecutionPlan plan = Sweep(robot, seconds);
  ExecutionResult r;
  static int run = 0;
  for (auto _ : state) {
    SimulatedArmOptions o;
    for (int d = 0; d < 4; ++d)
      o.initial_position[static_cast<std::size_t>(d)] = plan.samples.q(d, 0);
    SimulatedArm drives(robot, o);
    ExecutorOptions eo;
    eo.realtime = realtime;
    Executor executor(robot, arm, &drives, nullptr, eo);
    RunRecorder recorder(Scratch(fmt::format("executor_{}.sqlite", run++)), RunInfo{});
    r = executor.Run(plan, &recorder);
    recorder.Finish(r.completed ? "completed" : "aborted", r.reason);
  }
  if (!r.completed) state.SkipWithError(r.reason.c_str());
  state.counters["cycle_p50_us"] = r.cycle_p50 * 1e6;
  state.counters["cycle_p999_us"] = r.cycle_p999 * 1e6;
  state.counters["cycle_max_us"] = r.cycle_max * 1e6;
  state.counters["cycles"] = static_cast<double>(r.cycles);
  state.counters["overruns"] = static_cast<double>(r.overruns);
}

// A 60 s procedure as fast as possible (goal: at most 2 s).
void BM_Executor60s(benchmark::State& state) { Execute(state, 60.0, false); }
BENCHMARK(BM_Executor60s)->Unit(benchmark::kMillisecond)->Iterations(1)->Repetitions(5);

// 5 s in real time: each cycle waits for its 1 ms boundary, the loop SCHED_FIFO with memory
// locked where permitted (as root here): the loop's compute per cycle as a run sees it.
void BM_ExecutorRealtime5s(benchmark::State& state) { Execute(state, 5.0, true); }
BENCHMARK(BM_ExecutorRealtime5s)->Unit(benchmark::kMillisecond)->Iterations(1)->Repetitions(3);

}  // namespace
}  // namespace sclera

BENCHMARK_MAIN();
