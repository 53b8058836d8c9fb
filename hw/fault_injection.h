#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>
#include <vector>

#include "hw/simulated_arm.h"
#include "hw/simulated_stage.h"

namespace sclera {

/// The faults the simulated robot can suffer, in the order (and with the meaning) of the task
/// file's FaultKind (tasks/faults.h), so that the engine converts one to the other by value.
enum class FaultEventKind : std::uint8_t {
  kDriveLoss,      ///< SimulatedArm::SetDriveLost
  kHeartbeatStop,  ///< SimulatedArm::FreezeHeartbeat
  kStaleData,      ///< SimulatedArm::SetInputsStale
  kEncoderJump,    ///< SimulatedArm::JumpEncoder
  kTrackingError,  ///< SimulatedArm::SetJammed
  kStageFault,     ///< SimulatedStage::SetFault
  kLatencySpike,   ///< SimulatedArm::BeginLatencySpike and SimulatedStage::BeginLatencySpike
};

/// "drive_loss", "heartbeat_stop", "stale_data", "encoder_jump", "tracking_error",
/// "stage_fault", "latency_spike".
[[nodiscard]] std::string_view ToString(FaultEventKind kind);

/// One fault to inject, with the fields of the task file's FaultSpec. Units SI.
struct FaultEvent {
  /// `target` of a stage_fault.
  static constexpr int kStageTarget = -1;
  /// `target` of a latency_spike (every device on the bus).
  static constexpr int kBusTarget = -2;
  /// An encoder_jump without a magnitude jumps by this many counts.
  static constexpr std::int64_t kDefaultEncoderJumpCounts = 500;
  /// A latency_spike without a magnitude lasts this long [s].
  static constexpr double kDefaultLatencySpikeDuration = 5e-3;

  FaultEventKind kind = FaultEventKind::kDriveLoss;
  /// The drive (DriveIndex 0…4) for the drive faults; kStageTarget; kBusTarget.
  int target = 0;
  /// When it strikes: seconds from the start of the run's execution [s].
  double t = 0.0;
  /// encoder_jump: the reading's jump at the joint [rad | m], either sign, rounded to the
  /// nearest count but at least one; latency_spike: its duration [s]. nullopt: the defaults
  /// above. Not used by the other kinds.
  std::optional<double> magnitude;
};

/// The counts an encoder_jump `event` adds to its drive's reading at `encoders`' resolution:
/// its magnitude rounded to the nearest count (at least one, of its sign), or the default.
[[nodiscard]] std::int64_t EncoderJumpCounts(const FaultEvent& event,
                                             const EncoderModel& encoders) noexcept;

/// The faults of one simulated run, applied at their times by the control loop.
///
/// Each cycle, before its exchange, the executor calls Apply(t) with the cycle's time since the
/// start of execution; every event with event.t ≤ t not applied yet is applied then (each
/// once, in time order, ties in the order given), so it shows in that cycle's Exchange(). Once
/// applied, a fault stays for the rest of the run (a latency spike for its duration).
/// Deterministic; Apply() never throws and never allocates.
class FaultSchedule {
 public:
  FaultSchedule() = default;
  /// @throws std::invalid_argument naming the event ("fault 2 (encoder_jump on stage): …") for a
  ///         target that does not fit its kind (a drive 0…4 for the drive faults, kStageTarget
  ///         for stage_fault, kBusTarget for latency_spike), a time negative or not finite, a
  ///         magnitude on a kind that takes none, a jump zero or not finite, a duration not
  ///         positive or not finite.
  explicit FaultSchedule(std::vector<FaultEvent> events);

  /// Applies every event whose time has come (event.t ≤ t) and that was not applied yet, to
  /// `arm` (the drive faults; a latency spike) and `stage` (stage_fault; a latency spike, which
  /// hits every device on the bus). An event whose device is null is passed over (and counted
  /// as applied). t [s] from the start of execution.
  void Apply(double t, SimulatedArm* arm, SimulatedStage* stage) noexcept;

  /// The events, in time order (stable).
  [[nodiscard]] const std::vector<FaultEvent>& events() const { return events_; }
  /// How many of events() have been applied (the first num_applied()).
  [[nodiscard]] std::size_t num_applied() const { return next_; }
  [[nodiscard]] bool empty() const { return events_.empty(); }

 private:
  std::vector<FaultEvent> events_;
  std::size_t next_ = 0;
};

}  // namespace sclera
