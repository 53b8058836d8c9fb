// Per-B-scan perception for supervision (BScanPerceiver): one Telesto-size B-scan of 512 A-scans
// × 1024 samples (uint8, depth fastest as scanners write; 12 µm × 2.9 µm pixels over a 6.1 ×
// 3 mm plane) of a posterior eye with a 0.2 mm needle descending at 30° toward the retina, its
// tip 50 µm above the ILM; and a B5 cluster of five such B-scans 15 µm apart. Target: ≤ 1 ms per
// B-scan on one core. Each scan is rendered once per program.
//
//   build/bench/bscan_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <cmath>
#include <cstdint>
#include <map>
#include <memory>
#include <string>

#include <benchmark/benchmark.h>

#include "geometry/oct/bscan_perception.h"
#include "geometry/oct/eye_phantom.h"

namespace sclera {
namespace {

constexpr double kRadius = 0.1e-3;

// The B-scan (count 1) or cluster (count 5) with the needle's tip over its middle.
const Phantom& Scan(std::int64_t count) {
  static std::map<std::int64_t, std::unique_ptr<Phantom>> scans;
  auto& scan = scans[count];
  if (scan) return *scan;
  PhantomOptions o;
  o.kind = EyeKind::kPosterior;
  o.seed = 11;
  o.size = {512, count, 1024};
  o.field_of_view = Eigen::Vector3d(512 * 12e-6, static_cast<double>(count) * 15e-6, 3e-3);
  o.depth_fastest = true;
  o.voxel_type = VoxelType::kUInt8;
  const Phantom bare = MakePhantom(o);
  const double elevation = 30.0 * M_PI / 180.0;
  PhantomTool tool;
  tool.shaft_radius = kRadius;
  tool.axis = Eigen::Vector3d(-std::cos(elevation), 0.0, std::sin(elevation));
  const std::int64_t column = 300, row = count / 2;
  const Eigen::Vector3d p_M = bare.volume.IndexToM(
      Eigen::Vector3d(0.0, static_cast<double>(column), static_cast<double>(row)));
  const double ilm = bare.surfaces[0].geometric.at(column, row);
  tool.tip = Eigen::Vector3d(
      p_M.x(), p_M.y(), bare.volume.origin().z() + ilm - 50e-6 - kRadius * std::cos(elevation));
  o.tool = tool;
  scan = std::make_unique<Phantom>(MakePhantom(o));
  return *scan;
}

// range(0): B-scans in the cluster (1 or 5).
void BM_PerceiveBScan(benchmark::State& state) {
  const Phantom& scan = Scan(state.range(0));
  BScanPerceptionOptions options;
  options.tool.shaft_radius = kRadius;
  BScanPerceiver perceiver(options);
  BScanPerception result = perceiver.Perceive(scan.volume);  // warm-up
  for (auto _ : state) {
    result = perceiver.Perceive(scan.volume);
    benchmark::DoNotOptimize(result);
  }
  if (result.status != BScanToolStatus::kOk) {
    state.SkipWithError(("perception failed: " + std::string(result.reason)).c_str());
    return;
  }
  state.counters["tip_error_um"] = (result.p_M_tip - scan.tool->tip).norm() * 1e6;
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations()) *
                          static_cast<std::int64_t>(scan.volume.byte_count()));
}
BENCHMARK(BM_PerceiveBScan)
    ->Arg(1)
    ->Arg(5)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(1.0);

}  // namespace
}  // namespace sclera

BENCHMARK_MAIN();
