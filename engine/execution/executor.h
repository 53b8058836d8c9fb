#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "engine/execution/run_record.h"
#include "engine/planning/trajectory.h"
#include "geometry/kinematics/calibrated_arm.h"
#include "geometry/robot/robot_description.h"
#include "hw/drives.h"
#include "hw/encoder.h"
#include "hw/stage.h"

namespace sclera {

/// What the executor runs: a validated trajectory at the drives' rate, as the dry run
/// planned it (DESIGN.md: only a trajectory checked at every sample is executed).
struct ExecutionPlan {
  /// θ1 θ2 d3 θ4, then the stage's x y z when the plan moves it (PlanningProblem's order),
  /// one column per cycle.
  TrajectorySamples samples;
  /// d5 at each sample [m]; empty: held at `d5_start`.
  std::vector<double> d5;
  double d5_start = 0.0;
  /// The stage reading the plan holds when it does not move the stage [m].
  Eigen::Vector3d stage_reading = Eigen::Vector3d::Zero();
  /// Each phase's first sample and name (recorded as events when reached).
  std::vector<std::pair<int, std::string>> phases;
};

/// The d5 lead a tool file does not give [m/rad] (1.219 mm per turn).
inline constexpr double kDefaultD5Lead = 1.219e-3 / (2.0 * 3.14159265358979323846);

/// The executor's checks and reactions.
struct ExecutorOptions {
  /// Largest tip tracking error before a fault [m]: the distance between the tip the drives'
  /// nominal closed loops would reach from the commands sent and the tip their encoders
  /// measure (so the loops' own lag is not an error, a jam or a jump is).
  double tip_tracking_bound = 50e-6;
  // Every drive is also held to its own loop's response in joint space: four encoder counts
  // and the bus delay's spread at the command's speed (θ4 and d5 do not move the tip).
  /// Cycles without a drive's heartbeat advancing, or with the bus failing, before a fault.
  int missed_cycles = 3;
  /// The retraction's speed along the tool axis [m/s] (at most d3's limit) and where it ends:
  /// d3 back to this value [m] (NaN: the plan's first sample, where the tool stood in the
  /// wound when the run began).
  double retract_speed = 2e-3;
  double safe_d3 = std::numeric_limits<double>::quiet_NaN();
  /// The tool's lead from its d5 drive's output shaft to the stroke it drives [m/rad]: the plan
  /// and the record give d5 as a stroke, the drive turns. The tool files give none; the default
  /// is a miniature lead screw like d3's (1.219 mm per turn).
  double d5_lead = kDefaultD5Lead;
  /// How long a pause or resume takes to bring the trajectory's time rate to 0 or back to 1
  /// [s] (the path is kept; only its timing changes).
  double pause_ramp = 0.2;
  /// Real time (each cycle waits for the next 1 ms boundary, the loop thread SCHED_FIFO and
  /// memory locked where permitted) or as fast as the drives answer.
  bool realtime = true;
  /// Called on the loop's thread before every cycle's exchange with the time since the run
  /// began: the simulator's fault schedule (it must neither allocate nor throw). Empty: none.
  std::function<void(double)> before_cycle;
  /// Called on the loop's thread when the loop starts and ends (an allocation counter's
  /// window, say). Empty: none.
  std::function<void()> on_loop_start, on_loop_end;
};

/// A fault the executor detected.
struct DetectedFault {
  std::string kind;   ///< "heartbeat", "stale_data", "drive_loss", "bus_timeout", "drive_fault",
                      ///< "encoder_jump", "tracking_error", "joint_limit", "not_finite",
                      ///< "stage_fault", "operator_abort"
  std::string joint;  ///< "theta1" … "d5", "stage", "bus" or "operator"
  double t = 0.0;     ///< the cycle it was detected in, since the run began [s]
  std::string detail;
  std::string reaction;  ///< "stopped and retracted", "stopped and held (…)"
};

/// How an execution ended.
struct ExecutionResult {
  bool completed = false;  ///< the whole trajectory ran with no fault and no abort
  std::string reason;      ///< why it was aborted
  std::vector<DetectedFault> faults;
  double duration = 0.0;  ///< simulated or wall time of the loop [s]
  std::int64_t cycles = 0;
  double max_tip_tracking_error = 0.0;  ///< [m] over the cycles before any fault
  double max_tip_lag = 0.0;             ///< [m] commanded tip − measured tip, before any fault
  bool retracted = false;               ///< a fault's retraction reached the safe depth
  double final_d3 = 0.0;                ///< measured [m]
  /// The loop's own compute per cycle (the exchange included, the wait for the boundary not)
  /// [s]: median and 99.9th percentile, and the worst.
  double cycle_p50 = 0.0, cycle_p999 = 0.0, cycle_max = 0.0;
  std::int64_t overruns = 0;     ///< cycles that missed their boundary (real time only)
  std::string realtime_warning;  ///< why SCHED_FIFO or mlockall could not be had
};

/// The 1 kHz execution loop (DESIGN.md, safety contract): on its own thread, every cycle it
/// interpolates the plan, sends the drives their targets, reads their encoders, and checks the
/// drives' heartbeats (a fault after `missed_cycles` cycles without one), the bus, the drives'
/// states, each reading's plausibility (a jump no joint can make in a cycle), the tip tracking
/// error, the joint limits and finite values. On a fault, an operator abort included: a
/// controlled stop (every DOF's speed brought to zero at its acceleration limit), then the
/// retraction along the tool axis (d3 decreasing at no more than its limits, θ1 θ2 θ4 and the
/// stage held, so the tool line stays through the incision) to the safe depth — or, when d3
/// itself is what failed, the arm held where it stopped. The loop neither allocates nor throws;
/// everything it needs is made before it starts.
class Executor {
 public:
  /// @param stage the arm's stage, or nullptr when the run holds the stage where it is.
  Executor(const RobotDescription& robot, const CalibratedArm& arm, ArmDrives* drives,
           XyzStage* stage, ExecutorOptions options = {});

  /// Runs `plan` to its end or to a fault, recording every cycle in `recorder` (may be null).
  /// @throws std::invalid_argument when the plan is empty or its DOFs do not match.
  ExecutionResult Run(const ExecutionPlan& plan, RunRecorder* recorder);

  /// The operator, from any thread (a signal handler too: each is one atomic store).
  void Pause() noexcept { request_.store(kPause); }
  void Resume() noexcept { request_.store(kResume); }
  void Abort() noexcept { request_.store(kAbort); }

 private:
  enum Request : int { kNone = 0, kPause, kResume, kAbort };
  const RobotDescription& robot_;
  const CalibratedArm& arm_;
  ArmDrives* drives_;
  XyzStage* stage_;
  ExecutorOptions options_;
  EncoderModel encoders_;
  std::atomic<int> request_{kNone};
};

}  // namespace sclera
