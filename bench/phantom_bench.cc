// Synthetic eye generation: how long tests and benchmarks wait for their volumes.
#include <benchmark/benchmark.h>

#include "geometry/oct/eye_phantom.h"

namespace sclera {
namespace {

void BM_Phantom(benchmark::State& state) {
  PhantomOptions o;
  o.kind = state.range(0) == 0 ? EyeKind::kPosterior : EyeKind::kAnterior;
  o.optics = state.range(1) != 0;
  o.size = {state.range(2), state.range(3), state.range(4)};
  o.random_tool = true;
  for (auto _ : state) {
    ++o.seed;
    benchmark::DoNotOptimize(MakePhantom(o));
  }
  state.counters["voxels/s"] =
      benchmark::Counter(static_cast<double>(o.size[0] * o.size[1] * o.size[2]),
                         benchmark::Counter::kIsIterationInvariantRate);
}
// kind (0 posterior, 1 anterior), optics, NX, NY, ND
BENCHMARK(BM_Phantom)
    ->Args({0, 0, 128, 32, 384})
    ->Args({1, 1, 128, 32, 512})
    ->Args({0, 0, 512, 128, 1024})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace sclera

BENCHMARK_MAIN();
