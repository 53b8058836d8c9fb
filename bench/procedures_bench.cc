// End-to-end dry runs (`sclera plan`) on 512 × 128 × 1024 synthetic eyes: load, segment, model,
// place, dock, plan, optimize and validate every phase at 1 kHz. The shipped subretinal task
// (defaults: 1 µm steps at 20 µm/s) on a posterior eye; writing the files is timed apart. Lens
// extraction (the shipped example's sweep: 0.5 mm layers, 1 mm tracks, a spiral in a 2.5 mm
// capsulorhexis) from a clear-corneal incision 1.5 mm inside the limbus on a deep anterior eye
// (13.5 mm over a 14 mm field, so that the lens' back and the limbus are in the scan).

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

// Dry runs of `task`, with the last one's stage times and sample count as counters (and the
// lens' reach and coverage).
void DryRuns(benchmark::State& state, const TaskSpec& task) {
  DryRunOptions options;
  ProcedurePlan::Timing timing;
  std::size_t samples = 0;
  std::unique_ptr<ProcedurePlan> plan;
  for (auto _ : state) {
    plan = PlanProcedure(task, options);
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
  if (plan && plan->lens) {
    state.counters["reachable"] = plan->lens->reachable_fraction();
    state.counters["swept"] = plan->lens->swept.fraction();
  }
}

void BM_SubretinalDryRun(benchmark::State& state) { DryRuns(state, SubretinalTask()); }
BENCHMARK(BM_SubretinalDryRun)->Unit(benchmark::kMillisecond)->Iterations(1)->Repetitions(5);

// The lens task on the benchmark's deep anterior eye (written once as a folder).
const TaskSpec& LensTask() {
  static const TaskSpec task = [] {
    const std::filesystem::path eye = Scratch() / "anterior_eye";
    PhantomOptions o;
    o.kind = EyeKind::kAnterior;
    o.seed = 3;
    o.size = {512, 128, 1024};
    o.field_of_view = Eigen::Vector3d(14e-3, 14e-3, 13.5e-3);
    o.depth_fastest = true;
    o.voxel_type = VoxelType::kUInt8;
    WritePhantomEye(MakePhantom(o), eye, "benchmark deep anterior eye, 512x128x1024");
    const std::filesystem::path data(SCLERA_DATA_DIR);
    const std::string text = fmt::format(
        "procedure: lens_extraction\neye: {}\nrobot: {}\narm: left\ncalibration: nominal\n"
        "tool: {}\nincision: {{site: limbus, azimuth: 180 deg, from_limbus: 1.5 mm}}\n"
        "lens_extraction:\n  capsulorhexis_radius: 2.5 mm\n  pattern: spiral\n"
        "  layer_thickness: 0.5 mm\n  track_spacing: 1 mm\n"
        "  aspiration: {{idle: 0 mL/min, sweep: 25 mL/min}}\n",
        eye.string(), (data / "robots" / "iriss2.yaml").string(),
        (data / "tools" / "ia_handpiece.yaml").string());
    return ParseTaskFile(text, "lens_bench.yaml", Scratch());
  }();
  return task;
}

void BM_LensDryRun(benchmark::State& state) { DryRuns(state, LensTask()); }
BENCHMARK(BM_LensDryRun)->Unit(benchmark::kMillisecond)->Iterations(1)->Repetitions(3);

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
