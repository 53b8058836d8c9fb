#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <random>

#include <Eigen/Core>

#include "geometry/robot/robot_description.h"
#include "hw/stage.h"

namespace sclera {

/// Settings of the simulated stage that the robot file does not hold. Units SI.
struct SimulatedStageOptions {
  /// Seeds the stage's systematic error (fixed for the seed) and its repeatability noise.
  std::uint64_t seed = 1;
  /// Speed of each axis [m/s]. Not in the paper; a moderate speed for a lead-screw stage.
  double max_speed = 5e-3;
  /// Exchange period [s] (the control cycle).
  double cycle_period = 1e-3;
  /// The reading at power up, at rest (the stage docked before the run) [m]; none: home.
  std::optional<Eigen::Vector3d> initial = std::nullopt;
};

/// An arm's XYZ stage, simulated from its description (paper: accuracy better than 5 µm,
/// precision 1 µm).
///
/// The stage's reading moves toward the setpoint at max_speed per axis and is exact at rest;
/// its true position differs from the reading by
///  - a systematic error e(s), fixed per seed and smooth in the reading s: per axis an offset,
///    a scale error over the travel and a periodic lead-screw error, each drawn within a share
///    of (accuracy − precision/2)/√3 so that |e| ≤ accuracy − precision/2 everywhere;
///  - a repeatability error drawn each time the stage comes to rest, uniform in a ball of
///    diameter `precision`, so that two arrivals at one setpoint lie within `precision`.
/// Hence |true − setpoint| ≤ accuracy at rest. A setpoint outside [0, travel] (or not finite)
/// is rejected: the stage stops where it is and reports kSetpointRejected until a valid one.
///
/// Deterministic per seed; Exchange() never sleeps, throws or allocates.
class SimulatedStage final : public XyzStage {
 public:
  /// Starts at rest at the stage's home reading, or at `options.initial`.
  /// @throws std::invalid_argument for non-positive speed or cycle period, or a precision larger
  ///         than twice the accuracy.
  SimulatedStage(const StageDescription& stage, const SimulatedStageOptions& options = {});

  [[nodiscard]] BusStatus Exchange(const StageCommand& command,
                                   StageFeedback* feedback) noexcept override;
  [[nodiscard]] StageFeedback Reading() const noexcept override { return reported_; }

  /// Simulation truth: where the stage really is along S [m] (what an external gauge reads).
  [[nodiscard]] Eigen::Vector3d true_position() const;
  /// The stage's reading along S [m].
  [[nodiscard]] const Eigen::Vector3d& reading() const { return reading_; }
  /// The fixed systematic error at reading s [m] (true − reading without the repeatability).
  [[nodiscard]] Eigen::Vector3d SystematicError(const Eigen::Vector3d& s) const;

  /// Hooks for fault injection (hw/fault_injection.h schedules them); each acts from the next
  /// Exchange() on and allocates nothing.
  ///
  /// stage_fault: the controller stops the axes where they are and reports kFault (`fault`
  /// true), ignoring setpoints; false: it resumes.
  void SetFault(bool fault) noexcept { fault_ = fault; }
  /// latency_spike: for the cycles that begin in the next `duration` [s] (at least one),
  /// Exchange() returns kTimeout and leaves the feedback as last received (reading, state,
  /// time); the controller still gets each setpoint and moves (the delay is on the way back).
  void BeginLatencySpike(double duration) noexcept;

  [[nodiscard]] bool fault() const { return fault_; }
  /// Exchanges still to time out from the latency spike.
  [[nodiscard]] int latency_spike_cycles() const { return spike_cycles_; }

 private:
  StageDescription stage_;
  SimulatedStageOptions options_;
  std::mt19937_64 rng_;
  // Systematic error per axis: offset + scale·(s − home)/(travel/2) + lead·sin(2π s/pitch + φ).
  Eigen::Vector3d offset_, scale_, lead_, pitch_, phase_;
  Eigen::Vector3d reading_, target_, noise_;
  double time_ = 0.0;
  bool moving_ = false;
  bool rejected_ = false;
  bool fault_ = false;
  int spike_cycles_ = 0;
  StageFeedback reported_;  // what the master last received
};

}  // namespace sclera
