#pragma once

#include <optional>
#include <vector>

#include "geometry/robot/robot_description.h"
#include "hw/simulated_arm.h"

namespace sclera {

/// A step test of one joint of the simulated arm, as the paper's identification ran it.
struct StepResponseOptions {
  int drive = kDriveTheta1;  ///< the joint stepped (DriveIndex)
  /// Step size [rad | m]; the command is rounded to the drive's count grid.
  double amplitude = 0.0;
  double duration = 1.0;    ///< length of the record [s]
  double step_time = 0.02;  ///< when the command steps, from the start of the record [s]
  /// Joint value before the step [rad | m] (rounded to the count grid); default: the middle of
  /// the joint's range (0 for d5).
  std::optional<double> start;
  /// The simulated arm (seed, …); its initial position of the stepped joint is replaced by the
  /// start.
  SimulatedArmOptions arm;
};

/// The record: one row per control cycle.
struct StepResponse {
  std::vector<double> time;      ///< from the start of the record [s]
  std::vector<double> command;   ///< the target position sent at `time` [rad | m]
  std::vector<double> measured;  ///< the encoder reading latched at `time` [rad | m]
  double sample_rate = 0.0;      ///< [Hz] (the control rate)
  double start = 0.0;            ///< the joint value before the step, on the count grid
  double amplitude = 0.0;        ///< the step as commanded, on the count grid [rad | m]
  double max_latency = 0.0;      ///< the longest frame delay of the run [s]
  double max_speed = 0.0;        ///< the stepped joint's speed limit [rad/s | m/s]
  double peak_speed = 0.0;       ///< its highest speed during the record (simulation truth)
  /// Integration steps during the record in which the loop hit its speed or acceleration limit:
  /// 0 means the step stayed in the loop's linear range.
  JointSaturation saturation;
};

/// Powers the simulated arm up, enables every drive through the CiA 402 sequence (shutdown,
/// switch on, enable operation; targets held at the actual positions), then records the
/// stepped joint's command and measured position at the control rate while the command steps
/// by `amplitude` at `step_time`. The other joints hold their initial positions.
/// @throws std::invalid_argument for a drive index out of range, an amplitude that rounds to
///         zero counts, a start or end outside the joint's limits, a step time outside the record
///         or a record shorter than 16 cycles after the step, or a bad arm option.
[[nodiscard]] StepResponse RunStepResponse(const RobotDescription& robot,
                                           const StepResponseOptions& options);

}  // namespace sclera
