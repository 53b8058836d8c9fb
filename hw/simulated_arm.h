#pragma once

#include <array>
#include <cstdint>
#include <random>

#include "geometry/robot/robot_description.h"
#include "hw/cia402.h"
#include "hw/drives.h"
#include "hw/encoder.h"

namespace sclera {

/// Settings of the simulated arm that the robot file does not hold. Each default says where
/// it comes from. Units SI.
struct SimulatedArmOptions {
  /// Seeds the bus jitter; a run is a function of (robot file, options, commands).
  std::uint64_t seed = 1;
  /// Integration rate inside each bus cycle [Hz]; a whole multiple of the control rate.
  double internal_rate = 20e3;
  /// Closed-loop bandwidth of θ4 and d5 [Hz]. The paper prints none (they do not move the tip);
  /// ≤ 0 takes the slowest printed one (d3's 13 Hz): their DCX6M drives are the arm's smallest.
  double tool_bandwidth = 0.0;
  /// Damping ratio of every joint's loop. 1 (critically damped): no overshoot and no resonance
  /// peak, as the paper's frequency responses show none.
  double damping_ratio = 1.0;
  /// Peak acceleration of each drive (θ1, θ2, d3, θ4, d5) [rad/s² | m/s²]: its current limit
  /// over the moving inertia, d3 with its rated 0.9 kg load. Not in the paper; of the order of
  /// these motors' peak torque over their reflected inertia. A step of up to about 0.1° (θ1,
  /// θ2) or 0.1 mm (d3) stays below them and below the speed limits (the loop stays linear);
  /// larger steps are shaped by both limits.
  std::array<double, kNumDrives> peak_acceleration = {300.0, 150.0, 3.0, 500.0, 500.0};
  /// Speed limit of d5 [rad/s]; the robot file gives none. ≤ 0: θ4's (the same motor).
  double tool_drive_max_speed = 0.0;
  /// Shortest delay between a frame leaving the master and its setpoints taking effect [s].
  /// Delays are drawn per cycle, uniformly from [latency_min, bus_latency_max) on the
  /// integration grid (bus_latency_max from the robot file).
  double latency_min = 0.2e-3;
  /// Insertion depth at which a revolute joint's backlash moves the tip by the robot file's
  /// backlash_at_tip [m]: the angular play is backlash_at_tip / this (0.2 µm / 10 mm =
  /// 2·10⁻⁵ rad, which is the file's 1 µm backlash_at_link at a 50 mm link radius). θ1 and θ2
  /// get it; θ4 and d5 get none (not measured). d3 takes backlash_at_link itself: its link is
  /// the rail, where the paper measured it.
  double backlash_reference_depth = 10e-3;
  /// Joint values at power up (θ1, θ2, d3, θ4, d5) [rad | m]. Motor and link start together.
  std::array<double, kNumDrives> initial_position{};
  QuickStopOption quick_stop_option = QuickStopOption::kStopThenSwitchOnDisabled;
  /// Deceleration of a drive that lost power (SetDriveLost), as a fraction of its peak
  /// acceleration. The paper names no holding brakes: an unpowered motor coasts to rest against
  /// its gearhead's and bearings' friction, taken as a constant deceleration (Coulomb friction).
  /// Not in the paper; 0.1 lets θ1 at its 30 °/s coast 0.26° in 17 ms, d3 at 15.36 mm/s 0.39 mm
  /// in 51 ms.
  double coast_deceleration_ratio = 0.1;
};

/// How often a joint's loop was clipped by its limits, in integration steps.
struct JointSaturation {
  std::int64_t speed_limited = 0;         ///< the speed command was clipped at max speed
  std::int64_t acceleration_limited = 0;  ///< the acceleration was clipped at its peak
};

/// The arm's five joint drives, simulated from the robot file, behind the ArmDrives interface.
///
/// Each joint is a drive's cascaded position and velocity loop on a rigid motor and link:
/// speed command v_c = clamp(K_p·(r − x), ±v_max), acceleration a = clamp(K_v·(v_c − v),
/// ±a_max). Unclipped, x/r = ω_n²/(s² + 2ζω_n s + ω_n²) with K_v = 2ζω_n and
/// K_p = ω_n/(2ζ); ω_n is chosen so that this transfer function's −3 dB frequency is the robot
/// file's bandwidth (37.5, 18, 13 Hz for θ1, θ2, d3). v_max is the file's max_speed and a_max
/// SimulatedArmOptions::peak_acceleration. The loop is integrated at internal_rate
/// (semi-implicit Euler) inside each 1 ms cycle.
///
/// The link follows the motor through a play of the backlash's width (a dead band on
/// reversal). Encoders read at the printed resolutions: θ1, θ2, θ4, d5 on the motor (the value
/// it implies at the joint), d3 on the rail (RLC2HD sensor), so d3's reading shows the backlash.
///
/// The drives power up in NotReadyToSwitchOn and finish their self-test (SwitchOnDisabled)
/// within the first cycle. Each frame's setpoints and controlwords take effect after a delay
/// drawn per cycle below the file's bus_latency_max, in order. Each drive runs the CiA 402 state
/// machine (Cia402Drive) in cyclic synchronous position mode: it follows its target position
/// only in OperationEnabled; in QuickStopActive and FaultReactionActive it brakes at its peak
/// acceleration; in every other state its motor is held and does not move. Targets outside the
/// joint limits are clipped and the statusword's internal-limit bit is set. Feedback is latched
/// at the end of each cycle.
///
/// Deterministic per seed. Exchange() never sleeps (it runs as fast as the host allows; pace it
/// with CyclePacer for real time), never throws and never allocates.
class SimulatedArm final : public ArmDrives {
 public:
  /// @throws std::invalid_argument when the robot file lacks a bandwidth for θ1, θ2 or d3, or
  ///         the options are inconsistent (internal rate not a multiple of the control rate or too
  ///         low for the loop, non-positive limits, a latency bound beyond eight cycles).
  SimulatedArm(const RobotDescription& robot, const SimulatedArmOptions& options = {});

  [[nodiscard]] BusStatus Exchange(const ArmDriveCommand& command,
                                   ArmDriveFeedback* feedback) noexcept override;
  [[nodiscard]] double cycle_period() const override { return cycle_period_; }

  /// The encoders' count grids (shared with the commands' target positions).
  [[nodiscard]] const EncoderModel& encoders() const { return encoders_; }

  /// The drive's CiA 402 state now.
  [[nodiscard]] Cia402State state(int drive) const { return joints_[drive].drive.state(); }

  /// Simulation truth, as a gauge would measure it (not on the bus).
  /// Motor-side joint value [rad | m] and speed [rad/s | m/s].
  [[nodiscard]] double motor_position(int drive) const { return joints_[drive].x; }
  [[nodiscard]] double motor_velocity(int drive) const { return joints_[drive].v; }
  /// The link's joint value, after the backlash [rad | m].
  [[nodiscard]] double link_position(int drive) const { return joints_[drive].link; }
  /// The width of the drive's backlash dead band [rad | m].
  [[nodiscard]] double backlash(int drive) const { return joints_[drive].backlash; }
  /// The closed-loop bandwidth the drive's loop was tuned to [Hz].
  [[nodiscard]] double bandwidth(int drive) const { return joints_[drive].bandwidth; }
  /// The speed and acceleration limits the loop saturates at.
  [[nodiscard]] double max_speed(int drive) const { return joints_[drive].v_max; }
  [[nodiscard]] double peak_acceleration(int drive) const { return joints_[drive].a_max; }
  [[nodiscard]] const JointSaturation& saturation(int drive) const {
    return joints_[drive].saturation;
  }
  /// Delay of the last frame sent, between Exchange() and its setpoints taking effect [s].
  [[nodiscard]] double last_latency() const { return last_latency_; }
  /// Simulated time: the end of the last cycle [s].
  [[nodiscard]] double time() const;

  /// Hooks for fault injection (hw/fault_injection.h schedules them). Each acts from the next
  /// Exchange() on; none allocates, and each can be called between any two cycles.
  ///
  /// RaiseFault puts the drive through FaultReactionActive into Fault with CiA 402 error code
  /// `error_code`.
  void RaiseFault(int drive, std::uint16_t error_code);
  /// heartbeat_stop: the drive's heartbeat counter stops (`frozen`) or counts again, while its
  /// frames keep being exchanged and its other inputs refreshed.
  void FreezeHeartbeat(int drive, bool frozen);
  /// drive_loss: the drive drops off the bus and its power stage loses power (`lost` true).
  /// Exchange() then returns kWorkingCounterMismatch; the drive's inputs in the feedback stay
  /// those it last sent (position, statusword, error code, heartbeat: the master's process
  /// image is not refreshed); it applies no frame; its motor is no longer driven and coasts to
  /// rest (SimulatedArmOptions::coast_deceleration_ratio). `lost` false: power returns and the
  /// drive starts as at power up (SwitchOnDisabled, heartbeat from 0, target where it stands).
  void SetDriveLost(int drive, bool lost) noexcept;
  /// stale_data: the drive stops refreshing its inputs (`stale` true): Exchange() still returns
  /// kOk, but the drive's position, statusword, error code and heartbeat repeat the values it
  /// last sent, while it keeps applying its frames and its motor keeps following them.
  void SetInputsStale(int drive, bool stale) noexcept;
  /// encoder_jump: the drive's position reading (0x6064) jumps by `counts` and stays offset
  /// (added to any earlier jump). The jump lies in the reported position, not in the drive's own
  /// loop (as a glitch of the reported sensor, like d3's rail sensor outside the loop): the
  /// joint stays where commanded and the reading is wrong by the jump.
  void JumpEncoder(int drive, std::int64_t counts) noexcept;
  /// tracking_error: the joint jams (`jammed` true): motor and link stop dead where they are
  /// and stay, whatever the target, while the drive stays OperationEnabled and reports a
  /// reading that no longer follows the command. False: the jam clears and the loop resumes.
  void SetJammed(int drive, bool jammed) noexcept;
  /// latency_spike: for the cycles that begin in the next `duration` [s] (at least one), the
  /// frames come back after the cycle: Exchange() returns kTimeout and leaves the feedback as
  /// last received (every drive's inputs and the latch time). The drives still get each frame
  /// within the cycle (the delay is on the way back) and apply it. A spike while one lasts
  /// extends it to the later end.
  void BeginLatencySpike(double duration) noexcept;

  /// The faults in effect (simulation truth).
  [[nodiscard]] bool drive_lost(int drive) const { return joints_[drive].lost; }
  [[nodiscard]] bool inputs_stale(int drive) const { return joints_[drive].stale; }
  [[nodiscard]] bool jammed(int drive) const { return joints_[drive].jammed; }
  [[nodiscard]] std::int64_t encoder_jump(int drive) const { return joints_[drive].encoder_offset; }
  /// Exchanges still to time out from the latency spike.
  [[nodiscard]] int latency_spike_cycles() const { return spike_cycles_; }

 private:
  struct Joint {
    Cia402Drive drive;
    double bandwidth = 0.0;  // [Hz]
    double kp = 0.0, kv = 0.0;
    double v_max = 0.0, a_max = 0.0;
    double min = 0.0, max = 0.0;  // position limits (target clipping)
    double backlash = 0.0;
    bool reads_link = false;  // the encoder sits after the backlash
    double x = 0.0, v = 0.0, link = 0.0;
    double reference = 0.0;
    bool limit_active = false;
    bool heartbeat_frozen = false;
    std::uint16_t heartbeat = 0;
    bool lost = false;                // off the bus, unpowered
    bool stale = false;               // inputs not refreshed
    bool jammed = false;              // motor and link blocked
    std::int64_t encoder_offset = 0;  // [count], added to the reading
    JointSaturation saturation;
  };
  struct Frame {
    ArmDriveCommand command;
    std::int64_t effect_step = 0;  // integration step at which it takes effect
  };
  static constexpr int kMaxFramesInFlight = 16;

  void ApplyFrame(const ArmDriveCommand& command);
  void Integrate(Joint* joint);

  EncoderModel encoders_;
  double cycle_period_ = 1e-3;
  double dt_ = 5e-5;
  int steps_per_cycle_ = 20;
  std::array<Joint, kNumDrives> joints_;
  std::mt19937_64 rng_;
  std::uniform_int_distribution<int> delay_steps_;
  std::array<Frame, kMaxFramesInFlight> frames_;
  int frames_head_ = 0, frames_count_ = 0;
  std::int64_t step_ = 0;  // integration steps since power up
  std::int64_t last_effect_step_ = 0;
  double last_latency_ = 0.0;
  bool powered_up_ = false;
  QuickStopOption quick_stop_option_;
  double coast_deceleration_ratio_ = 0.1;
  int spike_cycles_ = 0;
  ArmDriveFeedback reported_;  // the inputs the master last received
};

}  // namespace sclera
