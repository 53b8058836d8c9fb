// Speed and memory of the anatomy model on 512 × 128 × 1024 synthetic eyes (MakePhantom with
// a random tool; the surfaces are the phantom's image truth, as a segmentation reports them,
// so that only the model is timed).
// Targets: build ≤ 1 s and ≤ 300 MB; discrete validity check ≤ 10 µs; clearance with gradient
// ≤ 30 µs; continuous check of a 1 mm motion ≤ 100 µs.
//
//   build/bench/anatomy_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true

#include <malloc.h>

#include <cstdint>
#include <memory>
#include <string>

#include <benchmark/benchmark.h>

#include "bench/eyes.h"
#include "bench/peak_memory.h"
#include "geometry/anatomy/anatomy_model.h"
#include "geometry/anatomy/collision.h"
#include "geometry/anatomy/tool_description.h"
#include "geometry/oct/eye_phantom.h"
#include "geometry/robot/robot_description.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3;

const Phantom& Eye(EyeKind kind) { return bench::BenchEye(kind, 2024, true, false); }

AnatomyInput Input(const Phantom& p) {
  AnatomyInput in;
  for (const SurfaceTruth& s : p.surfaces) in.surfaces.push_back({s.label, s.image});
  in.volume = &p.volume;
  in.kind = p.options.kind;
  in.media.depth_is_optical_path = true;
  in.media.corneal_refraction = p.options.kind == EyeKind::kAnterior;
  in.media.group_index = p.options.media;
  return in;
}

const AnatomyModel& Model(EyeKind kind) {
  static const AnatomyModel posterior = BuildAnatomy(Input(Eye(EyeKind::kPosterior)), {});
  static const AnatomyModel anterior = BuildAnatomy(Input(Eye(EyeKind::kAnterior)), {});
  return kind == EyeKind::kPosterior ? posterior : anterior;
}

// range(0): 0 posterior, 1 anterior. The model's destruction is not timed.
void BM_Build(benchmark::State& state) {
  const EyeKind kind = state.range(0) == 0 ? EyeKind::kPosterior : EyeKind::kAnterior;
  const AnatomyInput input = Input(Eye(kind));
  std::size_t leaves = 0, bytes = 0;
  for (auto _ : state) {
    auto model = std::make_unique<AnatomyModel>(BuildAnatomy(input, {}));
    leaves = model->octree_leaf_count();
    bytes = model->octree_memory_bytes();
    state.PauseTiming();
    model.reset();
    state.ResumeTiming();
  }
  state.SetLabel(std::string(ToString(kind)));
  state.counters["leaves"] = static_cast<double>(leaves);
  state.counters["tree_MB"] = static_cast<double>(bytes) / 1e6;
}

// Memory the built model holds (heap in use after the build minus before, mallinfo2: freed
// blocks kept by the allocator would hide it from the resident-set peak), and the resident
// peak the build added over the resident size before it.
void BM_BuildMemory(benchmark::State& state) {
  const EyeKind kind = state.range(0) == 0 ? EyeKind::kPosterior : EyeKind::kAnterior;
  const AnatomyInput input = Input(Eye(kind));
  double held = 0.0, peak = 0.0;
  for (auto _ : state) {
    malloc_trim(0);
    bench::ResetPeak();
    const double rss_before = bench::StatusBytes("VmRSS");
    const double in_use_before = static_cast<double>(mallinfo2().uordblks);
    const AnatomyModel model = BuildAnatomy(input, {});
    benchmark::DoNotOptimize(model.octree_leaf_count());
    held = static_cast<double>(mallinfo2().uordblks) - in_use_before;
    peak = bench::StatusBytes("VmHWM") - rss_before;
  }
  state.SetLabel(std::string(ToString(kind)));
  state.counters["model_MB"] = held / 1e6;
  state.counters["peak_added_MB"] = peak / 1e6;
}

// The 48 G cannula 1 mm above the retina (posterior) or the I/A tip in the anterior chamber
// 1 mm above the lens through a corneal port, pointing along +z_M; tissue labels as obstacles (the
// shaft leaves the scan, so unknown is left out here: otherwise every check would end at once).
struct Scene {
  const AnatomyModel& model;
  ToolCollisionChecker checker;
  RigidTransform X_MT;
};

Scene& SceneOf(EyeKind kind) {
  const auto make = [](EyeKind k) {
    const AnatomyModel& model = Model(k);
    const std::filesystem::path tools = std::filesystem::path(SCLERA_DATA_DIR) / "tools";
    const ToolDescription tool = LoadToolDescription(
        tools / (k == EyeKind::kPosterior ? "nanocannula_48g.yaml" : "ia_handpiece.yaml"));
    TissueSet obstacles = TissueSet::Obstacles();
    obstacles.erase(Tissue::kUnknown);
    // Over the centre column, 1 mm above the first tissue met going down (the ILM / the lens).
    const Eigen::Vector3d centre =
        model.scan().X_MA * Eigen::Vector3d(model.scan().grid.X(model.scan().grid.nx / 2),
                                            model.scan().grid.Y(model.scan().grid.ny / 2), 0.0);
    const GeometricSurface* s =
        model.scan().Find(k == EyeKind::kPosterior ? "ilm" : "lens_anterior");
    const float z =
        s->z[model.scan().grid.Index(model.scan().grid.nx / 2, model.scan().grid.ny / 2)];
    const RigidTransform X_MT(Eigen::Matrix3d::Identity(),
                              centre + Eigen::Vector3d(0, 0, z - 1.0 * kMm));
    // Anterior: the shaft enters through a port in the cornea above the tip (the wall it crosses).
    std::optional<IncisionPort> port;
    if (k == EyeKind::kAnterior) {
      const std::int64_t c =
          model.scan().grid.Index(model.scan().grid.nx / 2, model.scan().grid.ny / 2);
      const double z_port = 0.5 * (model.scan().Find("cornea_anterior")->z[c] +
                                   model.scan().Find("cornea_posterior")->z[c]);
      port = IncisionPort{centre + Eigen::Vector3d(0, 0, z_port), 1.0 * kMm};
    }
    return new Scene{model, ToolCollisionChecker(model, tool, port, obstacles), X_MT};
  };
  static Scene* posterior = make(EyeKind::kPosterior);
  static Scene* anterior = make(EyeKind::kAnterior);
  return kind == EyeKind::kPosterior ? *posterior : *anterior;
}

void BM_IsValid(benchmark::State& state) {
  Scene& scene = SceneOf(state.range(0) == 0 ? EyeKind::kPosterior : EyeKind::kAnterior);
  bool valid = false;
  for (auto _ : state) {
    valid = scene.checker.IsValid(scene.X_MT);
    benchmark::DoNotOptimize(valid);
  }
  state.counters["valid"] = valid ? 1 : 0;
}

void BM_MarginDistanceWithGradient(benchmark::State& state) {
  Scene& scene = SceneOf(state.range(0) == 0 ? EyeKind::kPosterior : EyeKind::kAnterior);
  std::array<LabelClearance, kNumTissues> c;
  double d = 0.0;
  for (auto _ : state) {
    // What the optimizer asks per knot: the least margin distance and its gradient.
    d = scene.checker.MarginDistance(scene.X_MT);
    benchmark::DoNotOptimize(d);
  }
  state.counters["margin_distance_mm"] = d * 1e3;
  (void)c;
}

void BM_ClearanceAllLabels(benchmark::State& state) {
  Scene& scene = SceneOf(state.range(0) == 0 ? EyeKind::kPosterior : EyeKind::kAnterior);
  std::array<LabelClearance, kNumTissues> c;
  for (auto _ : state) {
    scene.checker.Clearance(scene.X_MT, &c);
    benchmark::DoNotOptimize(c.data());
  }
}

void BM_InCollisionFcl(benchmark::State& state) {
  Scene& scene = SceneOf(state.range(0) == 0 ? EyeKind::kPosterior : EyeKind::kAnterior);
  for (auto _ : state) {
    bool hit = scene.checker.InCollision(scene.X_MT);
    benchmark::DoNotOptimize(hit);
  }
}

// 1 mm of insertion (d3) toward the tissue, from 0.5 mm above the scene's pose (1.5 mm above the
// tissue) to 0.5 mm below it: a valid motion that ends near the tissue.
void BM_MotionCheck1mm(benchmark::State& state) {
  const EyeKind kind = state.range(0) == 0 ? EyeKind::kPosterior : EyeKind::kAnterior;
  Scene& scene = SceneOf(kind);
  static const RobotDescription robot =
      LoadRobotDescription(std::filesystem::path(SCLERA_DATA_DIR) / "robots" / "iriss2.yaml");
  // The RCM 8 mm above the start pose, on the tool axis.
  const double d3 = 8 * kMm;
  const Eigen::Vector3d start = scene.X_MT.translation() - Eigen::Vector3d(0, 0, 0.5 * kMm);
  const CalibratedArm arm(
      robot,
      Calibration::Nominal(robot, "left", RigidTransform(start - Eigen::Vector3d(0, 0, d3))));
  const JointVector q0(0, 0, d3, 0), q1(0, 0, d3 + 1.0 * kMm, 0);
  MotionCheck m;
  for (auto _ : state) {
    m = scene.checker.CheckMotion(arm, q0, q1, arm.stage_home());
    benchmark::DoNotOptimize(m.valid);
  }
  state.counters["valid"] = m.valid ? 1 : 0;
  state.counters["poses"] = m.evaluations;
}

BENCHMARK(BM_Build)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_BuildMemory)->Arg(0)->Arg(1)->Iterations(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_IsValid)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_MarginDistanceWithGradient)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_ClearanceAllLabels)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_InCollisionFcl)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_MotionCheck1mm)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace sclera

BENCHMARK_MAIN();
