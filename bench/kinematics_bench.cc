// Kinematics on the hot paths of the 1 kHz loop and the planner. Each benchmark cycles through
// 1024 seeded random in-limit configurations so that nothing is folded at compile time.
#include <filesystem>
#include <numbers>
#include <random>
#include <vector>

#include <benchmark/benchmark.h>

#include "geometry/kinematics/calibrated_arm.h"
#include "geometry/kinematics/dh_chain.h"
#include "geometry/kinematics/spm_arm.h"

namespace sclera {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr std::size_t kPool = 1024;

const RobotDescription& Robot() {
  static const RobotDescription robot =
      LoadRobotDescription(std::filesystem::path(SCLERA_DATA_DIR) / "robots" / "iriss2.yaml");
  return robot;
}

std::vector<JointVector> Configurations() {
  std::mt19937_64 rng(99);
  std::vector<JointVector> out(kPool);
  for (JointVector& q : out) {
    for (int j = 0; j < kNumArmJoints; ++j) {
      q[j] =
          std::uniform_real_distribution<double>(Robot().joints[j].min, Robot().joints[j].max)(rng);
    }
  }
  return out;
}

// A calibrated arm with assembly errors of the paper's scale.
const CalibratedArm& Calibrated() {
  static const CalibratedArm arm = [] {
    Calibration c = Calibration::Nominal(
        Robot(), "left", RigidTransform(RotationFromZyx({0.2, -0.1, 0.3}), {3e-3, -4e-3, 12e-3}));
    std::mt19937_64 rng(3);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int i = 0; i < DhParameters::kSize; ++i) {
      c.eta.eta[i] += DhParameters::IsAngle(i) ? 0.5 * kDeg * u(rng) : 0.5e-3 * u(rng);
    }
    return CalibratedArm(Robot(), c);
  }();
  return arm;
}

void BM_NominalFkPose(benchmark::State& state) {
  const SpmArm arm = SpmArm::FromRobot(Robot());
  const auto qs = Configurations();
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(arm.ToolPose(qs[i++ % kPool]));
  }
}
BENCHMARK(BM_NominalFkPose);

void BM_NominalFkTip(benchmark::State& state) {
  const SpmArm arm = SpmArm::FromRobot(Robot());
  const auto qs = Configurations();
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(arm.TipPosition(qs[i++ % kPool]));
  }
}
BENCHMARK(BM_NominalFkTip);

void BM_DhFkPose(benchmark::State& state) {
  const DhChain& chain = Calibrated().chain();
  const auto qs = Configurations();
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(chain.ToolPose(qs[i++ % kPool]));
  }
}
BENCHMARK(BM_DhFkPose);

void BM_NominalJacobian(benchmark::State& state) {
  const SpmArm arm = SpmArm::FromRobot(Robot());
  const auto qs = Configurations();
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(arm.Jacobian(qs[i++ % kPool]));
  }
}
BENCHMARK(BM_NominalJacobian);

void BM_DhJointJacobian(benchmark::State& state) {
  const DhChain& chain = Calibrated().chain();
  const auto qs = Configurations();
  DhFrames frames;
  std::size_t i = 0;
  for (auto _ : state) {
    chain.ComputeFrames(qs[i++ % kPool], &frames);
    benchmark::DoNotOptimize(chain.JointJacobian(frames));
  }
}
BENCHMARK(BM_DhJointJacobian);

void BM_CalibrationJacobian(benchmark::State& state) {
  const CalibratedArm& arm = Calibrated();
  const auto qs = Configurations();
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(arm.ParameterJacobian(qs[i++ % kPool], arm.stage_home()));
  }
}
BENCHMARK(BM_CalibrationJacobian);

void BM_AnalyticIk(benchmark::State& state) {
  const SpmArm arm = SpmArm::FromRobot(Robot());
  const auto qs = Configurations();
  std::vector<Eigen::Vector3d> targets;
  for (const JointVector& q : qs) targets.push_back(arm.TipPosition(q));
  std::size_t i = 0;
  for (auto _ : state) {
    const std::size_t k = i++ % kPool;
    benchmark::DoNotOptimize(arm.InverseKinematics(targets[k], qs[k]));
  }
}
BENCHMARK(BM_AnalyticIk);

// Warm start: the seed is the previous control cycle's solution (a 1 kHz step at the joints'
// speed limits is ≤ 0.03°; here 0.05° and 5 µm away).
void BM_NumericIkWarm(benchmark::State& state) {
  const CalibratedArm& arm = Calibrated();
  const auto qs = Configurations();
  std::vector<Eigen::Vector3d> targets;
  std::vector<JointVector> seeds;
  for (const JointVector& q : qs) {
    targets.push_back(arm.ToolPoseInB(q).translation());
    seeds.push_back(arm.limits().Clamp(q + JointVector(0.05 * kDeg, -0.05 * kDeg, 5e-6, 0.0)));
  }
  std::size_t i = 0;
  int failures = 0;
  for (auto _ : state) {
    const std::size_t k = i++ % kPool;
    const IkResult r = arm.InverseKinematicsInB(targets[k], qs[k][kTheta4], seeds[k]);
    failures += Reached(r.status) ? 0 : 1;
    benchmark::DoNotOptimize(r);
  }
  state.counters["failures"] = failures;
}
BENCHMARK(BM_NumericIkWarm);

void BM_NumericIkCold(benchmark::State& state) {
  const CalibratedArm& arm = Calibrated();
  const auto qs = Configurations();
  std::vector<Eigen::Vector3d> targets;
  for (const JointVector& q : qs) targets.push_back(arm.ToolPoseInB(q).translation());
  std::size_t i = 0;
  int failures = 0;
  for (auto _ : state) {
    const std::size_t k = i++ % kPool;
    const IkResult r = arm.InverseKinematicsInB(targets[k], qs[k][kTheta4]);
    failures += Reached(r.status) ? 0 : 1;
    benchmark::DoNotOptimize(r);
  }
  state.counters["failures"] = failures;
}
BENCHMARK(BM_NumericIkCold);

}  // namespace
}  // namespace sclera

BENCHMARK_MAIN();
