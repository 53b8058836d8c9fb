// Execution: the run record's cost to the control loop (one Push per 1 ms cycle) and its
// writer's (one transaction per 50 ms, synchronous in full), and the simulated arm's cycle.

#include <filesystem>

#include <unistd.h>

#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include "engine/execution/run_record.h"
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

}  // namespace
}  // namespace sclera

BENCHMARK_MAIN();
