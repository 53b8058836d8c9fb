#include "hw/step_response.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <fmt/format.h>

namespace sclera {

StepResponse RunStepResponse(const RobotDescription& robot, const StepResponseOptions& o) {
  if (o.drive < 0 || o.drive >= kNumDrives) {
    throw std::invalid_argument(fmt::format("step response: no drive {}", o.drive));
  }
  const int j = o.drive;
  const EncoderModel encoders(robot);
  const bool limited = j < kNumArmJoints;
  const double unbounded = std::numeric_limits<double>::infinity();
  const double lower = limited ? robot.joints[j].min : -unbounded;
  const double upper = limited ? robot.joints[j].max : unbounded;
  const double start =
      encoders.Quantize(j, o.start.value_or(limited ? 0.5 * (lower + upper) : 0.0));
  const double end = encoders.Quantize(j, start + o.amplitude);
  if (!std::isfinite(o.amplitude) || end == start) {
    throw std::invalid_argument(
        fmt::format("step response: the amplitude {} is below one count of {} ({})", o.amplitude,
                    DriveName(j), encoders.resolution(j)));
  }
  if (start < lower || start > upper || end < lower || end > upper) {
    throw std::invalid_argument(
        fmt::format("step response: {} from {} to {} leaves its limits [{}, {}]", DriveName(j),
                    start, end, lower, upper));
  }
  const double period = 1.0 / robot.control_rate;
  const long rows = std::lround(o.duration / period);
  const long step_row = std::lround(o.step_time / period);
  if (!std::isfinite(o.duration) || !std::isfinite(o.step_time) || step_row < 1 ||
      rows - step_row < 16) {
    throw std::invalid_argument(fmt::format(
        "step response: a {} s record stepping at {} s; the step needs a cycle before it and 16 "
        "after it",
        o.duration, o.step_time));
  }

  SimulatedArmOptions arm_options = o.arm;
  arm_options.initial_position[j] = start;
  SimulatedArm arm(robot, arm_options);

  // Enable every drive, holding each at its actual position.
  ArmDriveCommand command;
  ArmDriveFeedback feedback;
  for (int d = 0; d < kNumDrives; ++d) {
    command.drives[d].target_position =
        static_cast<std::int32_t>(encoders.ToCounts(d, arm_options.initial_position[d]));
  }
  bool enabled = false;
  for (int cycle = 0; cycle < 50 && !enabled; ++cycle) {
    (void)arm.Exchange(command, &feedback);
    enabled = true;
    for (int d = 0; d < kNumDrives; ++d) {
      const Cia402State state = StateFromStatusword(feedback.drives[d].statusword);
      enabled = enabled && state == Cia402State::kOperationEnabled;
      command.drives[d].controlword = ControlwordTowardOperationEnabled(state, false);
    }
  }
  if (!enabled) throw std::runtime_error("step response: the drives did not enable");

  StepResponse r;
  r.sample_rate = robot.control_rate;
  r.start = start;
  r.amplitude = end - start;
  r.max_speed = arm.max_speed(j);
  r.time.reserve(rows);
  r.command.reserve(rows);
  r.measured.reserve(rows);
  const JointSaturation before = arm.saturation(j);
  const std::int32_t start_counts = static_cast<std::int32_t>(encoders.ToCounts(j, start));
  const std::int32_t end_counts = static_cast<std::int32_t>(encoders.ToCounts(j, end));
  for (long i = 0; i < rows; ++i) {
    // Row i: the target sent at t_i and the reading latched at t_i (the previous exchange's).
    command.drives[j].target_position = i < step_row ? start_counts : end_counts;
    r.time.push_back(static_cast<double>(i) * period);
    r.command.push_back(encoders.FromCounts(j, command.drives[j].target_position));
    r.measured.push_back(encoders.FromCounts(j, feedback.drives[j].position_actual));
    (void)arm.Exchange(command, &feedback);
    r.max_latency = std::max(r.max_latency, arm.last_latency());
    r.peak_speed = std::max(r.peak_speed, std::abs(arm.motor_velocity(j)));
  }
  r.saturation.speed_limited = arm.saturation(j).speed_limited - before.speed_limited;
  r.saturation.acceleration_limited =
      arm.saturation(j).acceleration_limited - before.acceleration_limited;
  return r;
}

}  // namespace sclera
