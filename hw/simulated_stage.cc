#include "hw/simulated_stage.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>

namespace sclera {
namespace {

// A point uniform in the ball of radius r.
Eigen::Vector3d UniformInBall(double r, std::mt19937_64* rng) {
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  while (true) {
    const Eigen::Vector3d p(unit(*rng), unit(*rng), unit(*rng));
    if (p.squaredNorm() <= 1.0) return r * p;
  }
}

}  // namespace

SimulatedStage::SimulatedStage(const StageDescription& stage, const SimulatedStageOptions& options)
    : stage_(stage), options_(options), rng_(options.seed) {
  if (!(options.max_speed > 0.0) || !(options.cycle_period > 0.0)) {
    throw std::invalid_argument("simulated stage: speed and cycle period must be positive");
  }
  if (!(stage.precision >= 0.0) || !(stage.accuracy >= 0.5 * stage.precision)) {
    throw std::invalid_argument(
        "simulated stage: the accuracy must be at least half the precision");
  }
  // The systematic budget per axis; the three terms take at most 40 %, 30 % and 30 % of it.
  const double budget = (stage.accuracy - 0.5 * stage.precision) / std::sqrt(3.0);
  std::uniform_real_distribution<double> symmetric(-1.0, 1.0), unit(0.0, 1.0);
  for (int i = 0; i < 3; ++i) {
    offset_[i] = 0.4 * budget * symmetric(rng_);
    scale_[i] = 0.3 * budget * symmetric(rng_);
    lead_[i] = 0.3 * budget * unit(rng_);
    pitch_[i] = (0.5 + 1.5 * unit(rng_)) * 1e-3;  // a lead screw's period, 0.5–2 mm
    phase_[i] = 2.0 * std::numbers::pi * unit(rng_);
  }
  reading_ = target_ = options.initial.value_or(stage.home);
  noise_ = UniformInBall(0.5 * stage.precision, &rng_);
  reported_.position = reading_;
}

void SimulatedStage::BeginLatencySpike(double duration) noexcept {
  if (!(duration > 0.0)) return;
  const double cycles = std::ceil(std::min(duration / options_.cycle_period, 1e9) - 1e-9);
  spike_cycles_ = std::max(spike_cycles_, std::max(1, static_cast<int>(cycles)));
}

Eigen::Vector3d SimulatedStage::SystematicError(const Eigen::Vector3d& s) const {
  Eigen::Vector3d e;
  for (int i = 0; i < 3; ++i) {
    const double half_travel = 0.5 * stage_.travel[i];
    const double relative =
        half_travel > 0.0 ? std::clamp((s[i] - stage_.home[i]) / half_travel, -1.0, 1.0) : 0.0;
    e[i] = offset_[i] + scale_[i] * relative +
           lead_[i] * std::sin(2.0 * std::numbers::pi * s[i] / pitch_[i] + phase_[i]);
  }
  return e;
}

Eigen::Vector3d SimulatedStage::true_position() const {
  return reading_ + SystematicError(reading_) + noise_;
}

BusStatus SimulatedStage::Exchange(const StageCommand& command, StageFeedback* feedback) noexcept {
  const Eigen::Vector3d& s = command.setpoint;
  const bool valid =
      s.allFinite() && (s.array() >= 0.0).all() && (s.array() <= stage_.travel.array()).all();
  if (!fault_) {
    if (valid) {
      target_ = s;
      rejected_ = false;
    } else if (!rejected_) {
      target_ = reading_;  // stop where it is
      rejected_ = true;
    }
    const double step = options_.max_speed * options_.cycle_period;
    const Eigen::Vector3d before = reading_;
    for (int i = 0; i < 3; ++i) {
      const double to_go = target_[i] - reading_[i];
      reading_[i] = std::abs(to_go) <= step ? target_[i] : reading_[i] + std::copysign(step, to_go);
    }
    moving_ = reading_ != target_;
    // A new repeatability error each time the stage comes to rest after a move.
    if (reading_ != before && !moving_) noise_ = UniformInBall(0.5 * stage_.precision, &rng_);
  }
  time_ += options_.cycle_period;
  if (spike_cycles_ > 0) {
    --spike_cycles_;
    *feedback = reported_;  // the answer comes after the cycle: nothing new this cycle
    return BusStatus::kTimeout;
  }
  reported_.position = reading_;
  reported_.time = time_;
  reported_.state = fault_      ? StageState::kFault
                    : rejected_ ? StageState::kSetpointRejected
                    : moving_   ? StageState::kMoving
                                : StageState::kInPosition;
  *feedback = reported_;
  return BusStatus::kOk;
}

}  // namespace sclera
