// Speed and memory of OCT volume files: a 512 × 128 × 1024 (lateral × lateral × depth) uint8
// volume with OCT-like content, stored depth-fastest as scanners write it (64 MiB).
// Targets: load of the gzip NRRD ≤ 1 s median; peak memory while loading ≤ 4× the volume.
//
//   build-io/bench/io_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>

#include <benchmark/benchmark.h>

#include "bench/peak_memory.h"

#include "geometry/oct/nrrd.h"
#include "geometry/oct/volume.h"

namespace sclera {
namespace {

namespace fs = std::filesystem;

constexpr std::int64_t kDepth = 1024, kFast = 512, kSlow = 128;

// xorshift64*: fast, seeded, good enough for image noise.
class Rng {
 public:
  explicit Rng(std::uint64_t seed) : s_(seed * 0x9E3779B97F4A7C15ull + 1) {}
  std::uint64_t Next() {
    s_ ^= s_ >> 12;
    s_ ^= s_ << 25;
    s_ ^= s_ >> 27;
    return s_ * 0x2545F4914F6CDD1Dull;
  }
  double Uniform() { return static_cast<double>(Next() >> 11) * 0x1.0p-53; }

 private:
  std::uint64_t s_;
};

// An OCT-like retina: dark noisy vitreous; a curved, gently undulating surface; bright nerve
// fibre layer, greyer plexiform and nuclear layers, a bright RPE band, a fading choroid; all
// multiplied by exponential (fully developed) speckle and log-compressed to 8 bits.
Volume MakeOctLikeVolume(std::uint64_t seed) {
  Eigen::Matrix3d D;
  D.col(0) = Eigen::Vector3d(0, 0, 3.5e-6);  // depth
  D.col(1) = Eigen::Vector3d(12e-6, 0, 0);   // fast lateral
  D.col(2) = Eigen::Vector3d(0, 47e-6, 0);   // slow lateral
  Volume v(VoxelType::kUInt8, {kDepth, kFast, kSlow}, Eigen::Vector3d::Zero(), D);
  std::uint8_t* out = v.mutable_bytes();
  Rng rng(seed);
  // Reflectivity of the layers below the surface, by depth offset in samples.
  auto reflectivity = [](double d) {
    if (d < 0) return 0.0;
    if (d < 12) return 0.9;  // nerve fibre layer
    if (d < 40) return 0.35 + 0.1 * std::sin(d * 0.4);
    if (d < 75) return 0.15;
    if (d < 90) return 0.5;
    if (d < 105) return 0.1;
    if (d < 120) return 1.0;                    // RPE
    return 0.45 * std::exp(-(d - 120) / 90.0);  // choroid
  };
  for (std::int64_t j = 0; j < kSlow; ++j) {
    for (std::int64_t i = 0; i < kFast; ++i) {
      const double x = (i - kFast / 2) / double(kFast), y = (j - kSlow / 2) / double(kSlow);
      const double surface = 300 + 180 * (x * x + y * y) + 12 * std::sin(9 * x + 3 * y) +
                             25 * std::exp(-(x * x + y * y) * 40);  // foveal pit-like bump
      for (std::int64_t k = 0; k < kDepth; ++k) {
        const double r = reflectivity(k - surface);
        const double speckle = -std::log(1.0 - rng.Uniform());  // exponential, mean 1
        const double signal = 1e-3 + r * speckle;
        const double db = 10 * std::log10(signal) + 30;  // 1e-3 → 0 dB
        const double noise = 6 * rng.Uniform();
        *out++ = static_cast<std::uint8_t>(std::clamp(db * 6.5 + noise, 0.0, 255.0));
      }
    }
  }
  return v;
}

struct Fixture {
  fs::path dir;
  Volume volume;
  fs::path gzip_file, raw_file;
  Fixture() {
    dir = fs::temp_directory_path() / ("sclera_io_bench_" + std::to_string(::getpid()));
    fs::create_directories(dir);
    volume = MakeOctLikeVolume(2024);
    gzip_file = dir / "eye.nrrd";
    raw_file = dir / "eye_raw.nrrd";
    WriteNrrd(volume, gzip_file);
    NrrdWriteOptions raw;
    raw.encoding = NrrdEncoding::kRaw;
    WriteNrrd(volume, raw_file, raw);
  }
  ~Fixture() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
};

Fixture& Data() {
  static Fixture f;
  return f;
}

using bench::ResetPeak;
using bench::StatusBytes;

void BM_LoadGzipNrrd(benchmark::State& state) {
  Fixture& f = Data();
  for (auto _ : state) {
    Volume v = ReadNrrd(f.gzip_file);
    benchmark::DoNotOptimize(v.bytes());
  }
  state.SetBytesProcessed(state.iterations() * static_cast<std::int64_t>(f.volume.byte_count()));
  state.counters["file_MB"] = static_cast<double>(fs::file_size(f.gzip_file)) / 1e6;
  state.counters["volume_MB"] = static_cast<double>(f.volume.byte_count()) / 1e6;
}

void BM_LoadRawNrrd(benchmark::State& state) {
  Fixture& f = Data();
  for (auto _ : state) {
    Volume v = ReadNrrd(f.raw_file);
    benchmark::DoNotOptimize(v.bytes());
  }
  state.SetBytesProcessed(state.iterations() * static_cast<std::int64_t>(f.volume.byte_count()));
}

void BM_SaveGzipNrrd(benchmark::State& state) {
  Fixture& f = Data();
  NrrdWriteOptions options;
  options.gzip_level = static_cast<int>(state.range(0));
  const fs::path file = f.dir / "save.nrrd";
  for (auto _ : state) WriteNrrd(f.volume, file, options);
  state.SetBytesProcessed(state.iterations() * static_cast<std::int64_t>(f.volume.byte_count()));
  state.counters["file_MB"] = static_cast<double>(fs::file_size(file)) / 1e6;
}

// Peak resident memory added while loading the gzip file, over the volume's size.
void BM_LoadGzipNrrdPeakMemory(benchmark::State& state) {
  Fixture& f = Data();
  double ratio = NAN, peak_mb = NAN;
  for (auto _ : state) {
    const bool reset = ResetPeak();
    const double before = StatusBytes("VmRSS");
    {
      Volume v = ReadNrrd(f.gzip_file);
      benchmark::DoNotOptimize(v.bytes());
      const double peak = StatusBytes("VmHWM");
      if (reset) {
        ratio = (peak - before) / static_cast<double>(f.volume.byte_count());
        peak_mb = (peak - before) / 1e6;
      }
    }
  }
  if (std::isnan(ratio)) state.SkipWithError("cannot reset VmHWM (/proc/self/clear_refs)");
  state.counters["peak_added_MB"] = peak_mb;
  state.counters["peak_over_volume"] = ratio;
}

BENCHMARK(BM_LoadGzipNrrd)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);
BENCHMARK(BM_LoadRawNrrd)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK(BM_SaveGzipNrrd)->Arg(1)->Arg(6)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_LoadGzipNrrdPeakMemory)->Unit(benchmark::kMillisecond)->Iterations(1);

}  // namespace
}  // namespace sclera

BENCHMARK_MAIN();
