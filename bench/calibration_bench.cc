// Speed of calibration on simulated measurements (the paper's noise, 30 calibration poses).
// Targets: CT+FK on 30 poses ≤ 20 ms; tool re-calibration (5 poses) ≤ 5 ms.
//
//   build/bench/calibration_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true

#include <benchmark/benchmark.h>

#include "geometry/calibration/calibrate.h"

namespace sclera {
namespace {

const RobotDescription& Robot() {
  static const RobotDescription robot =
      LoadRobotDescription(std::filesystem::path(SCLERA_DATA_DIR) / "robots" / "iriss2.yaml");
  return robot;
}

Calibration Docked() {
  return Calibration::Nominal(Robot(), "left",
                              RigidTransform(RotX(M_PI), Eigen::Vector3d(0.0, 0.0, 10e-3)));
}

// range(0): 0 CT, 1 CT+FK, 2 tool (5 poses, from the CT+FK result).
void BM_Calibrate(benchmark::State& state) {
  SimulationOptions o;
  o.seed = 11;
  o.calibration_poses = state.range(0) == 2 ? 5 : 30;
  const Simulation sim = SimulateMeasurements(Robot(), Docked(), o);
  CalibrationOptions options;
  options.mode = state.range(0) == 0   ? CalibrationMode::kCt
                 : state.range(0) == 1 ? CalibrationMode::kCtFk
                                       : CalibrationMode::kTool;
  Calibration start = Docked();
  if (state.range(0) == 2) {
    SimulationOptions thirty = o;
    thirty.calibration_poses = 30;
    start =
        Calibrate(Robot(), Docked(), SimulateMeasurements(Robot(), Docked(), thirty).measurements,
                  CalibrationOptions{})
            .calibration;
  }
  CalibrationReport r;
  for (auto _ : state) {
    r = Calibrate(Robot(), start, sim.measurements, options);
    // (DoNotOptimize on a double member corrupted it here: GCC 12 and benchmark 1.7's "+r"
    // constraint; a memory clobber keeps the result without touching it.)
    benchmark::ClobberMemory();
  }
  state.SetLabel(std::string(ToString(options.mode)));
  state.counters["validation_rms_um"] = r.validation_set.position_rms * 1e6;
  state.counters["evaluations"] = r.evaluations;
}

BENCHMARK(BM_Calibrate)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace sclera

BENCHMARK_MAIN();
