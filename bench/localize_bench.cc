// Tool localization (paper, Sec. "Tooltip Localization") in a full Telesto-size volume scan:
// 512 × 128 A-scans of 1024 samples, uint8, depth fastest as scanners write, a posterior eye
// with a random tool. The scan is rendered once (tens of seconds) and shared by the runs.
#include <cstdio>
#include <stdexcept>

#include <benchmark/benchmark.h>

#include "bench/eyes.h"

#include "geometry/oct/eye_phantom.h"
#include "geometry/oct/tool_localization.h"

namespace sclera {
namespace {

// Seed 4 of the default posterior field of view (6 × 6 × 2.5 mm) puts 1.8 mm of shaft in view:
// a scan whose localization succeeds, so that the whole pipeline is timed.
constexpr std::uint64_t kSeed = 4;

const Phantom& Scan() { return bench::BenchEye(EyeKind::kPosterior, kSeed, false, true); }

void BM_LocalizeTool(benchmark::State& state) {
  const Phantom& phantom = Scan();
  ToolLocalizationOptions options;
  options.shaft_radius = phantom.tool->shaft_radius;
  ToolLocalization result;
  for (auto _ : state) {
    result = LocalizeTool(phantom.volume, options);
    benchmark::DoNotOptimize(result);
  }
  if (result.status != ToolLocalizationStatus::kOk) {
    state.SkipWithError(("localization failed: " + result.message).c_str());
    return;
  }
  state.counters["tip_error_um"] = (result.p_M_tip - phantom.tool->tip).norm() * 1e6;
  state.counters["points"] = result.point_count;
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations()) *
                          static_cast<std::int64_t>(phantom.volume.byte_count()));
}
BENCHMARK(BM_LocalizeTool)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);

// The same eye without a tool: every way of finding one is tried and fails (the surface above
// the threshold, grown to the low threshold, and the shaft's shadow), the localizer's longest
// path.
void BM_LocalizeToolFree(benchmark::State& state) {
  const Phantom& phantom = bench::BenchEye(EyeKind::kPosterior, kSeed, false, false);
  ToolLocalizationOptions options;
  options.shaft_radius = 0.15e-3;
  ToolLocalization result;
  for (auto _ : state) {
    result = LocalizeTool(phantom.volume, options);
    benchmark::DoNotOptimize(result);
  }
  if (result.status == ToolLocalizationStatus::kOk ||
      result.status == ToolLocalizationStatus::kTipNotVisible) {
    state.SkipWithError(("a tool found in a tool-free scan: " + result.message).c_str());
    return;
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations()) *
                          static_cast<std::int64_t>(phantom.volume.byte_count()));
}
BENCHMARK(BM_LocalizeToolFree)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);

}  // namespace
}  // namespace sclera

BENCHMARK_MAIN();
