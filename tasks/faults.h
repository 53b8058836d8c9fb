#pragma once

#include <optional>
#include <string>
#include <string_view>

#include "geometry/io/units.h"

namespace sclera {

/// The faults a simulated run can be made to suffer (README "Task file", `faults:`; `sclera run
/// --inject`). Each shows on the bus the way the real one would (hw/fault_injection.h); the
/// executor must detect it.
enum class FaultKind {
  kDriveLoss,      ///< a joint drive drops off the bus (loses power)
  kHeartbeatStop,  ///< a joint drive's heartbeat counter freezes; frames still exchanged
  kStaleData,      ///< a joint drive's inputs stop being refreshed; the frame still counts
  kEncoderJump,    ///< a joint's position reading jumps and stays offset
  kTrackingError,  ///< a joint jams where it is and stops following its target
  kStageFault,     ///< the XYZ stage's controller faults and stops
  kLatencySpike,   ///< frames come back after the cycle for a while (bus timeouts)
};

/// "drive_loss", "heartbeat_stop", "stale_data", "encoder_jump", "tracking_error",
/// "stage_fault", "latency_spike" (the names the task file and --inject use).
[[nodiscard]] std::string_view ToString(FaultKind kind);

/// The kind a name stands for (the names of ToString(FaultKind)); nullopt for another text.
[[nodiscard]] std::optional<FaultKind> FaultKindFromString(std::string_view name);

/// One fault to inject into a simulated run, in SI.
struct FaultSpec {
  /// `target` of a stage_fault.
  static constexpr int kStageTarget = -1;
  /// `target` of a latency_spike.
  static constexpr int kBusTarget = -2;

  FaultKind kind = FaultKind::kDriveLoss;
  /// The joint drive 0…4 (θ1, θ2, d3, θ4, d5) for drive_loss, heartbeat_stop, stale_data,
  /// encoder_jump and tracking_error; kStageTarget for stage_fault; kBusTarget for
  /// latency_spike.
  int target = 0;
  /// When the fault strikes: seconds from the start of the run's execution [s], ≥ 0.
  double t = 0.0;
  /// encoder_jump: the jump of the reading [rad | m] (d3 in m, the other joints in rad; either
  /// sign); latency_spike: how long frames come back late [s]. nullopt: the simulator's default
  /// (500 counts; 5 ms). Always nullopt for the other kinds.
  std::optional<double> magnitude;

  friend bool operator==(const FaultSpec&, const FaultSpec&) = default;
};

/// "theta1", "theta2", "d3", "theta4", "d5", "stage", "bus" for a FaultSpec::target; "unknown"
/// otherwise.
[[nodiscard]] std::string_view FaultTargetName(int target);

/// Parses one `--inject` value, `KIND:JOINT@TIME_S[:MAGNITUDE]`:
///  - KIND one of ToString(FaultKind)'s names;
///  - JOINT theta1, theta2, d3, theta4 or d5 for the drive faults, `stage` for stage_fault,
///    `bus` for latency_spike;
///  - TIME_S seconds from the start of the run's execution, a plain number (`2.5`), ≥ 0;
///  - MAGNITUDE, only for encoder_jump (a length for d3, an angle for the other joints, either
///    sign, nonzero, at most 100 mm or 360 deg: `encoder_jump:d3@1.5:0.05mm`) and latency_spike
///    (a duration above 0 and at most 10 s: `latency_spike:bus@2:8ms`), with its unit.
/// Example: `drive_loss:theta2@1.5`.
/// @throws std::invalid_argument "--inject 'VALUE': problem; expected …", e.g. "--inject
///         'heartbeat_stop:elbow@1': 'elbow' is not a joint; expected theta1, theta2, d3, theta4
///         or d5".
[[nodiscard]] FaultSpec ParseInjectOption(std::string_view value);

/// `spec` in the --inject form (ParseInjectOption's input): the time in seconds, an encoder
/// jump in mm (d3) or deg, a spike's duration in ms, each at the precision that reads back as
/// the same double.
[[nodiscard]] std::string ToString(const FaultSpec& spec);

namespace internal {

/// The problem with `joint` as the target of `kind` ("'elbow' is not a joint; expected …"), or
/// nullopt with `*target` set when it fits. Shared by the task file and --inject.
[[nodiscard]] std::optional<std::string> FaultTargetProblem(FaultKind kind, std::string_view joint,
                                                            int* target);

/// The dimension of `kind`'s magnitude on `target`: a length (encoder_jump on d3), an angle
/// (encoder_jump on another joint), a time (latency_spike); nullopt when it takes none.
[[nodiscard]] std::optional<Dimension> FaultMagnitudeDimension(FaultKind kind, int target);

/// The problem with `magnitude` [SI] for `kind` on `target` ("is 0 mm, expected …"), or nullopt
/// when it is in range.
[[nodiscard]] std::optional<std::string> FaultMagnitudeProblem(FaultKind kind, int target,
                                                               double magnitude);

}  // namespace internal
}  // namespace sclera
