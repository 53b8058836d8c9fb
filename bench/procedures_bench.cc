// End-to-end dry runs (`sclera plan`) on 512 × 128 × 1024 synthetic eyes: load, segment, model,
// place, dock, plan, optimize and validate every phase at 1 kHz. The shipped subretinal task
// (defaults: 1 µm steps at 20 µm/s) on a posterior eye; writing the files is timed apart.

#include <filesystem>
#include <fstream>
#include <sstream>

#include <unistd.h>

#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include "bench/eyes.h"
#include "engine/procedures/procedure_plan.h"
#include "geometry/oct/recorded_eye.h"
#include "tasks/task_file.h"

namespace sclera {
namespace {

const std::filesystem::path& Scratch() {
  static const std::filesystem::path dir = [] {
    const auto d = std::filesystem::temp_directory_path() /
                   fmt::format("sclera_procedures_bench_{}", ::getpid());
    std::filesystem::create_directories(d);
    return d;
  }();
  return dir;
}

// The shipped subretinal task on the benchmark's posterior eye (written once as a folder).
const TaskSpec& SubretinalTask() {
  static const TaskSpec task = [] {
    const std::filesystem::path eye = Scratch() / "posterior_eye";
    WritePhantomEye(bench::BenchEye(EyeKind::kPosterior, 21, false, false), eye,
                    "benchmark posterior eye, 512x128x1024");
    const std::filesystem::path shipped =
        std::filesystem::path(SCLERA_DATA_DIR) / "tasks" / "subretinal_injection.yaml";
    std::ifstream in(shipped);
    std::stringstream text;
    text << in.rdbuf();
    TaskSpec t = ParseTaskFile(text.str(), shipped.string(), shipped.parent_path());
    t.eye = eye;
    return t;
  }();
  return task;
}

void BM_SubretinalDryRun(benchmark::State& state) {
  const TaskSpec& task = SubretinalTask();
  DryRunOptions options;
  ProcedurePlan::Timing timing;
  std::size_t samples = 0;
  for (auto _ : state) {
    const std::unique_ptr<ProcedurePlan> plan = PlanProcedure(task, options);
    if (!plan->ok()) {
      state.SkipWithError(plan->message.c_str());
      return;
    }
    timing = plan->timing;
    samples = static_cast<std::size_t>(plan->Samples().size());
  }
  state.counters["load_s"] = timing.load;
  state.counters["model_s"] = timing.model;
  state.counters["plan_s"] = timing.plan;
  state.counters["samples"] = static_cast<double>(samples);
}
BENCHMARK(BM_SubretinalDryRun)->Unit(benchmark::kMillisecond)->Iterations(1)->Repetitions(5);

void BM_SubretinalFiles(benchmark::State& state) {
  const std::unique_ptr<ProcedurePlan> plan = PlanProcedure(SubretinalTask());
  if (!plan->ok()) {
    state.SkipWithError(plan->message.c_str());
    return;
  }
  for (auto _ : state) {
    benchmark::DoNotOptimize(WriteProcedureFiles(*plan, Scratch() / "out"));
  }
  state.counters["csv_MB"] =
      static_cast<double>(std::filesystem::file_size(Scratch() / "out" / "trajectory.csv")) / 1e6;
}
BENCHMARK(BM_SubretinalFiles)->Unit(benchmark::kMillisecond)->Iterations(1)->Repetitions(3);

}  // namespace
}  // namespace sclera

BENCHMARK_MAIN();
