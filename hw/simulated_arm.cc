#include "hw/simulated_arm.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>

#include <fmt/format.h>

namespace sclera {
namespace {

// −3 dB frequency of ω_n²/(s² + 2ζω_n s + ω_n²) over ω_n.
double BandwidthOverNaturalFrequency(double zeta) {
  const double b = 1.0 - 2.0 * zeta * zeta;
  return std::sqrt(b + std::sqrt(b * b + 1.0));
}

std::string JointField(int drive, const char* field) {
  return fmt::format("joints.{}.{}", DriveName(drive), field);
}

}  // namespace

SimulatedArm::SimulatedArm(const RobotDescription& robot, const SimulatedArmOptions& o)
    : encoders_(robot),
      rng_(o.seed),
      quick_stop_option_(o.quick_stop_option),
      coast_deceleration_ratio_(o.coast_deceleration_ratio) {
  if (!(robot.control_rate > 0.0)) {
    throw std::invalid_argument("simulated arm: the robot's control_rate must be positive");
  }
  cycle_period_ = 1.0 / robot.control_rate;
  const double ratio = o.internal_rate / robot.control_rate;
  steps_per_cycle_ = static_cast<int>(std::lround(ratio));
  if (!std::isfinite(ratio) || steps_per_cycle_ < 1 ||
      std::abs(ratio - steps_per_cycle_) > 1e-9 * ratio) {
    throw std::invalid_argument(fmt::format(
        "simulated arm: internal rate {} Hz is not a whole multiple of the control rate {} Hz",
        o.internal_rate, robot.control_rate));
  }
  dt_ = cycle_period_ / steps_per_cycle_;
  if (!(o.damping_ratio > 0.0)) {
    throw std::invalid_argument("simulated arm: the damping ratio must be positive");
  }
  if (!(o.backlash_reference_depth > 0.0)) {
    throw std::invalid_argument("simulated arm: the backlash reference depth must be positive");
  }
  if (!(o.coast_deceleration_ratio > 0.0) || !std::isfinite(o.coast_deceleration_ratio)) {
    throw std::invalid_argument("simulated arm: the coast deceleration ratio must be positive");
  }

  double slowest = std::numeric_limits<double>::infinity();
  for (int j = 0; j < kNumArmJoints; ++j) {
    if (robot.joints[j].bandwidth) slowest = std::min(slowest, *robot.joints[j].bandwidth);
  }
  const double tool_bandwidth = o.tool_bandwidth > 0.0 ? o.tool_bandwidth : slowest;
  const double omega_over_bandwidth =
      2.0 * std::numbers::pi / BandwidthOverNaturalFrequency(o.damping_ratio);

  for (int j = 0; j < kNumDrives; ++j) {
    Joint& joint = joints_[j];
    joint.drive = Cia402Drive(o.quick_stop_option);
    if (j <= kDriveD3) {
      if (!robot.joints[j].bandwidth) {
        throw std::invalid_argument(
            fmt::format("simulated arm: the robot file has no {}", JointField(j, "bandwidth")));
      }
      joint.bandwidth = *robot.joints[j].bandwidth;
    } else if (j == kDriveTheta4 && robot.joints[j].bandwidth) {
      joint.bandwidth = *robot.joints[j].bandwidth;
    } else {
      joint.bandwidth = tool_bandwidth;
    }
    if (!(joint.bandwidth > 0.0) || !std::isfinite(joint.bandwidth)) {
      throw std::invalid_argument(
          fmt::format("simulated arm: {} has no positive bandwidth "
                      "(set SimulatedArmOptions::tool_bandwidth)",
                      DriveName(j)));
    }
    const double omega_n = omega_over_bandwidth * joint.bandwidth;
    joint.kv = 2.0 * o.damping_ratio * omega_n;
    joint.kp = omega_n / (2.0 * o.damping_ratio);
    if (joint.kv * dt_ > 0.5) {
      throw std::invalid_argument(
          fmt::format("simulated arm: internal rate {} Hz is too low for {}'s {} Hz loop",
                      o.internal_rate, DriveName(j), joint.bandwidth));
    }
    if (j < kNumArmJoints) {
      joint.v_max = robot.joints[j].max_speed;
      joint.min = robot.joints[j].min;
      joint.max = robot.joints[j].max;
    } else {
      joint.v_max =
          o.tool_drive_max_speed > 0.0 ? o.tool_drive_max_speed : robot.joints[kTheta4].max_speed;
      // d5's stroke belongs to the tool; the drive itself has no limit.
      joint.min = -std::numeric_limits<double>::infinity();
      joint.max = std::numeric_limits<double>::infinity();
    }
    joint.a_max = o.peak_acceleration[j];
    if (!(joint.v_max > 0.0) || !(joint.a_max > 0.0)) {
      throw std::invalid_argument(fmt::format(
          "simulated arm: {} needs a positive speed limit and peak acceleration", DriveName(j)));
    }
    if (j == kDriveTheta1 || j == kDriveTheta2) {
      joint.backlash = robot.backlash_at_tip / o.backlash_reference_depth;
    } else if (j == kDriveD3) {
      joint.backlash = robot.backlash_at_link;
    }
    joint.reads_link = j == kDriveD3;
    joint.x = joint.link = joint.reference = o.initial_position[j];
  }

  // Delays on the integration grid, strictly below the bound ("latency less than 1 ms").
  const double eps = 1e-9;
  int max_steps = robot.bus_latency_max > 0.0
                      ? static_cast<int>(std::ceil(robot.bus_latency_max / dt_ - eps)) - 1
                      : 0;
  max_steps = std::max(max_steps, 0);
  const int min_steps = std::clamp(
      static_cast<int>(std::ceil(std::max(o.latency_min, 0.0) / dt_ - eps)), 0, max_steps);
  if (max_steps > 8 * steps_per_cycle_) {
    throw std::invalid_argument(fmt::format(
        "simulated arm: bus_latency_max {} s spans more than eight cycles", robot.bus_latency_max));
  }
  delay_steps_ = std::uniform_int_distribution<int>(min_steps, max_steps);
}

double SimulatedArm::time() const { return static_cast<double>(step_) * dt_; }

void SimulatedArm::RaiseFault(int drive, std::uint16_t error_code) {
  joints_[drive].drive.RaiseFault(error_code);
}

void SimulatedArm::FreezeHeartbeat(int drive, bool frozen) {
  joints_[drive].heartbeat_frozen = frozen;
}

void SimulatedArm::SetDriveLost(int drive, bool lost) noexcept {
  Joint& joint = joints_[drive];
  if (joint.lost && !lost) {
    // Power returns: the drive boots again and holds where the motor came to rest.
    joint.drive = Cia402Drive(quick_stop_option_);
    if (powered_up_) joint.drive.PowerUp();
    joint.heartbeat = 0;
    joint.reference = joint.x;
    joint.limit_active = false;
  }
  joint.lost = lost;
}

void SimulatedArm::SetInputsStale(int drive, bool stale) noexcept { joints_[drive].stale = stale; }

void SimulatedArm::JumpEncoder(int drive, std::int64_t counts) noexcept {
  joints_[drive].encoder_offset += counts;
}

void SimulatedArm::SetJammed(int drive, bool jammed) noexcept {
  Joint& joint = joints_[drive];
  joint.jammed = jammed;
  if (jammed) joint.v = 0.0;  // a jam stops the joint dead
}

void SimulatedArm::BeginLatencySpike(double duration) noexcept {
  if (!(duration > 0.0)) return;
  // The exchanges that begin within `duration`; a duration that is a whole number of cycles
  // (up to rounding) covers exactly that many.
  const double cycles = std::ceil(std::min(duration / cycle_period_, 1e9) - 1e-9);
  spike_cycles_ = std::max(spike_cycles_, std::max(1, static_cast<int>(cycles)));
}

void SimulatedArm::ApplyFrame(const ArmDriveCommand& command) {
  for (int j = 0; j < kNumDrives; ++j) {
    Joint& joint = joints_[j];
    const JointDriveCommand& c = command.drives[j];
    if (joint.lost) continue;  // the frame passes a drive that is no longer on the bus
    if (!joint.heartbeat_frozen) ++joint.heartbeat;
    if (joint.drive.Apply(c.controlword) == Cia402State::kOperationEnabled) {
      const double target = encoders_.FromCounts(j, c.target_position);
      joint.reference = std::clamp(target, joint.min, joint.max);
      joint.limit_active = joint.reference != target;
    }
  }
}

void SimulatedArm::Integrate(Joint* joint) {
  if (joint->jammed) {
    joint->v = 0.0;  // blocked: neither the motor nor the link moves
    const Cia402State state = joint->drive.state();
    if (state == Cia402State::kQuickStopActive || state == Cia402State::kFaultReactionActive) {
      joint->drive.MotorStopped();  // a stop ramp ends at once on a motor at rest
    }
    return;
  }
  if (joint->lost) {
    // No power: the motor coasts to rest against friction, and friction holds it there.
    const double dv = coast_deceleration_ratio_ * joint->a_max * dt_;
    joint->v = std::abs(joint->v) <= dv ? 0.0 : joint->v - std::copysign(dv, joint->v);
    joint->x += joint->v * dt_;
    const double half = 0.5 * joint->backlash;
    joint->link = std::clamp(joint->link, joint->x - half, joint->x + half);
    return;
  }
  switch (joint->drive.state()) {
    case Cia402State::kOperationEnabled: {
      double v_command = joint->kp * (joint->reference - joint->x);
      if (std::abs(v_command) > joint->v_max) {
        v_command = std::copysign(joint->v_max, v_command);
        ++joint->saturation.speed_limited;
      }
      double a = joint->kv * (v_command - joint->v);
      if (std::abs(a) > joint->a_max) {
        a = std::copysign(joint->a_max, a);
        ++joint->saturation.acceleration_limited;
      }
      joint->v += a * dt_;
      joint->x += joint->v * dt_;
      break;
    }
    case Cia402State::kQuickStopActive:
    case Cia402State::kFaultReactionActive: {
      const double dv = joint->a_max * dt_;
      if (std::abs(joint->v) <= dv) {
        joint->v = 0.0;
        joint->drive.MotorStopped();
      } else {
        joint->v -= std::copysign(dv, joint->v);
      }
      joint->x += joint->v * dt_;
      break;
    }
    default:
      joint->v = 0.0;  // power stage off: the motor is held
      break;
  }
  const double half = 0.5 * joint->backlash;
  joint->link = std::clamp(joint->link, joint->x - half, joint->x + half);
}

BusStatus SimulatedArm::Exchange(const ArmDriveCommand& command,
                                 ArmDriveFeedback* feedback) noexcept {
  // Frames take effect in the order they were sent, each after its own delay.
  const std::int64_t effect = std::max(step_ + delay_steps_(rng_), last_effect_step_);
  last_effect_step_ = effect;
  last_latency_ = static_cast<double>(effect - step_) * dt_;
  Frame& frame = frames_[(frames_head_ + frames_count_) % kMaxFramesInFlight];
  frame.command = command;
  frame.effect_step = effect;
  ++frames_count_;

  for (int s = 0; s < steps_per_cycle_; ++s) {
    while (frames_count_ > 0 && frames_[frames_head_].effect_step <= step_) {
      ApplyFrame(frames_[frames_head_].command);
      frames_head_ = (frames_head_ + 1) % kMaxFramesInFlight;
      --frames_count_;
    }
    for (Joint& joint : joints_) Integrate(&joint);
    ++step_;
  }
  if (!powered_up_) {
    // The drives finish their self-test within the first cycle (transition 1).
    for (Joint& joint : joints_) joint.drive.PowerUp();
    powered_up_ = true;
  }

  // A frame delayed beyond the cycle brings no inputs: the master keeps its process image.
  const bool timeout = spike_cycles_ > 0;
  if (timeout) --spike_cycles_;
  bool any_lost = false;
  for (int j = 0; j < kNumDrives; ++j) {
    const Joint& joint = joints_[j];
    any_lost = any_lost || joint.lost;
    if (timeout || joint.lost || joint.stale) continue;
    JointDriveFeedback& f = reported_.drives[j];
    const double reading = joint.reads_link ? joint.link : joint.x;
    const std::int64_t counts = encoders_.ToCounts(j, reading) + joint.encoder_offset;
    f.position_actual = static_cast<std::int32_t>(
        std::clamp<std::int64_t>(counts, std::numeric_limits<std::int32_t>::min(),
                                 std::numeric_limits<std::int32_t>::max()));
    const Cia402State state = joint.drive.state();
    std::uint16_t sw = StatuswordStateBits(state) | statusword::kRemoteBit;
    if (state == Cia402State::kOperationEnabled) {
      sw |= statusword::kDriveFollowsCommandBit;
      if (joint.limit_active) sw |= statusword::kInternalLimitActiveBit;
    }
    f.statusword = sw;
    f.error_code = joint.drive.error_code();
    f.heartbeat = joint.heartbeat;
  }
  if (!timeout) reported_.time = time();
  *feedback = reported_;
  if (timeout) return BusStatus::kTimeout;
  return any_lost ? BusStatus::kWorkingCounterMismatch : BusStatus::kOk;
}

}  // namespace sclera
