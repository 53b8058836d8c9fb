// Speed and memory of the anatomy segmentation (SegmentSurfaces): 512 × 128 × 1024 (lateral ×
// lateral × depth) uint8 synthetic eyes (MakePhantom, random tool, depth-fastest as scanners
// write them; 64 MiB each), posterior and anterior.
// Targets: ≤ 2 s median on 2 cores; peak memory added while segmenting ≤ 4× the volume.
//
//   build-seg/bench/segment_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//
// Making each phantom takes tens of seconds (once, in a static).

#include <cmath>
#include <cstdint>
#include <fstream>
#include <string>

#include <benchmark/benchmark.h>

#include "bench/eyes.h"
#include "bench/peak_memory.h"

#include "geometry/oct/eye_phantom.h"
#include "geometry/oct/segmentation.h"

namespace sclera {
namespace {

const Phantom& Eye(EyeKind kind) { return bench::BenchEye(kind, 2024, false, true); }

using bench::ResetPeak;
using bench::StatusBytes;

// range(0): 0 posterior, 1 anterior; range(1): threads (0: all cores).
void BM_Segment(benchmark::State& state) {
  const EyeKind kind = state.range(0) == 0 ? EyeKind::kPosterior : EyeKind::kAnterior;
  const Phantom& eye = Eye(kind);
  SegmentationOptions options;
  options.kind = kind;
  options.threads = static_cast<int>(state.range(1));
  for (auto _ : state) {
    auto surfaces = SegmentSurfaces(eye.volume, options);
    benchmark::DoNotOptimize(surfaces.data());
  }
  state.SetLabel(std::string(ToString(kind)));
  state.SetBytesProcessed(state.iterations() * static_cast<std::int64_t>(eye.volume.byte_count()));
}

// Peak resident memory added while segmenting, over the volume's size.
void BM_SegmentPeakMemory(benchmark::State& state) {
  const EyeKind kind = state.range(0) == 0 ? EyeKind::kPosterior : EyeKind::kAnterior;
  const Phantom& eye = Eye(kind);
  SegmentationOptions options;
  options.kind = kind;
  double ratio = NAN, peak_mb = NAN;
  for (auto _ : state) {
    const bool reset = ResetPeak();
    const double before = StatusBytes("VmRSS");
    {
      auto surfaces = SegmentSurfaces(eye.volume, options);
      benchmark::DoNotOptimize(surfaces.data());
      const double peak = StatusBytes("VmHWM");
      if (reset) {
        ratio = (peak - before) / static_cast<double>(eye.volume.byte_count());
        peak_mb = (peak - before) / 1e6;
      }
    }
  }
  if (std::isnan(ratio)) state.SkipWithError("cannot reset VmHWM (/proc/self/clear_refs)");
  state.SetLabel(std::string(ToString(kind)));
  state.counters["peak_added_MB"] = peak_mb;
  state.counters["peak_over_volume"] = ratio;
  state.counters["volume_MB"] = static_cast<double>(eye.volume.byte_count()) / 1e6;
}

BENCHMARK(BM_Segment)
    ->ArgsProduct({{0, 1}, {0, 1}})
    ->ArgNames({"anterior", "threads"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(3.0);
BENCHMARK(BM_SegmentPeakMemory)
    ->Arg(0)
    ->Arg(1)
    ->ArgName("anterior")
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);

}  // namespace
}  // namespace sclera

BENCHMARK_MAIN();
