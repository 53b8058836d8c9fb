#include "engine/execution/executor.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <numbers>
#include <optional>
#include <stdexcept>
#include <thread>

#include <sched.h>
#include <sys/mman.h>

#include <fmt/format.h>

#include "hw/cia402.h"
#include "hw/cycle_pacer.h"

namespace sclera {
namespace {

constexpr int kArm = kNumArmJoints;  // θ1 θ2 d3 θ4 in a plan's columns
constexpr double kInf = std::numeric_limits<double>::infinity();
// How far the bus delay of a frame may lie from the half cycle the reference loops assume [s]
// (delays below bus_latency_max, 1 ms).
constexpr double kDelaySpread = 0.6e-3;

// The −3 dB frequency of a critically damped second-order loop ω²/(s + ω)² is ω √(√2 − 1).
constexpr double kCriticalBandwidthRatio = 0.6435942529055827;

// A drive's nominal closed position loop (critically damped at its bandwidth), run beside it
// from the commands sent, so that what the encoders read can be compared with what the loop
// should have done: its lag is expected, a jam or a jump is not. The command takes effect half
// a cycle after it is sent (the bus' mean delay).
struct ReferenceLoop {
  double omega = 0.0;  // [rad/s]
  double x = 0.0, v = 0.0;
  void Step(double previous_target, double target, double period) {
    constexpr int kSubsteps = 20;
    const double h = period / kSubsteps;
    for (int i = 0; i < kSubsteps; ++i) {
      const double r = i < kSubsteps / 2 ? previous_target : target;
      const double a = omega * omega * (r - x) - 2.0 * omega * v;
      v += a * h;
      x += v * h;
    }
  }
};

// A cycle histogram: 0…5 ms in 0.1 µs bins (made before the loop; the loop only counts).
class CycleHistogram {
 public:
  CycleHistogram() : bins_(kBins + 1, 0) {}
  void Add(double seconds) {
    max_ = std::max(max_, seconds);
    const auto b = static_cast<std::size_t>(std::clamp(seconds / kBin, 0.0, double{kBins}));
    ++bins_[b];
    ++count_;
  }
  [[nodiscard]] double Quantile(double q) const {
    if (count_ == 0) return 0.0;
    const auto target = static_cast<std::int64_t>(std::ceil(q * static_cast<double>(count_)));
    std::int64_t seen = 0;
    for (std::size_t b = 0; b < bins_.size(); ++b) {
      seen += bins_[b];
      if (seen >= target) return (static_cast<double>(b) + 0.5) * kBin;
    }
    return max_;
  }
  [[nodiscard]] double max() const { return max_; }

 private:
  static constexpr int kBins = 50000;
  static constexpr double kBin = 0.1e-6;
  std::vector<std::int64_t> bins_;
  std::int64_t count_ = 0;
  double max_ = 0.0;
};

// A fault as the loop keeps it: no allocation.
struct FaultRecord {
  const char* kind = "";
  const char* joint = "";
  double t = 0.0;
  std::array<char, 200> detail{};
};

template <typename... Args>
void Format(std::array<char, 200>* out, fmt::format_string<Args...> f, Args&&... args) {
  const auto r = fmt::format_to_n(out->data(), out->size() - 1, f, std::forward<Args>(args)...);
  *r.out = '\0';
}

enum class Mode { kRunning, kSettling, kStopping, kRetracting, kHeld, kDone };

}  // namespace

Executor::Executor(const RobotDescription& robot, const CalibratedArm& arm, ArmDrives* drives,
                   XyzStage* stage, ExecutorOptions options)
    : robot_(robot),
      arm_(arm),
      drives_(drives),
      stage_(stage),
      options_(std::move(options)),
      encoders_(robot) {
  if (drives_ == nullptr) throw std::invalid_argument("Executor: no drives");
  if (!(options_.tip_tracking_bound > 0.0) || options_.missed_cycles < 1 ||
      !(options_.retract_speed > 0.0) || !(options_.pause_ramp > 0.0)) {
    throw std::invalid_argument(
        "Executor: the tracking bound, missed cycles, retraction speed and pause ramp must be "
        "positive");
  }
}

ExecutionResult Executor::Run(const ExecutionPlan& plan, RunRecorder* recorder) {
  const TrajectorySamples& s = plan.samples;
  const int n = s.size();
  if (n < 2) throw std::invalid_argument("Executor: the plan has fewer than two samples");
  const int rows = static_cast<int>(s.q.rows());
  if (rows != kArm && rows != kArm + 3) {
    throw std::invalid_argument(fmt::format(
        "Executor: the plan has {} DOFs; 4 (the arm) or 7 (with the stage) expected", rows));
  }
  if (!plan.d5.empty() && static_cast<int>(plan.d5.size()) != n) {
    throw std::invalid_argument("Executor: d5 has a value for each sample or none");
  }
  if (rows == kArm + 3 && stage_ == nullptr) {
    throw std::invalid_argument("Executor: the plan moves the stage but the run has none");
  }
  const bool stage_dofs = rows == kArm + 3;
  const double dt = drives_->cycle_period();

  // Everything the loop touches, made here.
  std::array<double, kNumDrives> lower{}, upper{}, v_max{}, a_max{};
  std::array<ReferenceLoop, kNumDrives> reference{};
  for (int d = 0; d < kNumDrives; ++d) {
    if (d < kArm) {
      const JointDescription& j = robot_.joints[static_cast<std::size_t>(d)];
      lower[d] = j.min;
      upper[d] = j.max;
      v_max[d] = j.max_speed;
      a_max[d] = j.max_acceleration;
      const double bw = j.bandwidth.value_or(robot_.joints[kD3].bandwidth.value_or(13.0));
      reference[d].omega = 2.0 * std::numbers::pi * bw / kCriticalBandwidthRatio;
    } else {  // d5: the tool function; θ4's motor, no position limits of its own here
      lower[d] = -kInf;
      upper[d] = kInf;
      v_max[d] = robot_.joints[kTheta4].max_speed * options_.d5_lead;
      a_max[d] = robot_.joints[kTheta4].max_acceleration * options_.d5_lead;
      reference[d].omega = 2.0 * std::numbers::pi * robot_.joints[kD3].bandwidth.value_or(13.0) /
                           kCriticalBandwidthRatio;
    }
  }
  // d5 is a stroke [m] in the plan and the record, an angle at its drive: the tool's lead.
  std::array<double, kNumDrives> scale{1.0, 1.0, 1.0, 1.0, options_.d5_lead};
  std::array<double, kNumDrives> resolution{};
  for (int d = 0; d < kNumDrives; ++d) resolution[d] = encoders_.resolution(d) * scale[d];
  const double safe_d3 = std::isnan(options_.safe_d3) ? s.q(kD3, 0) : options_.safe_d3;
  const double retract_speed = std::min(options_.retract_speed, v_max[kD3]);
  CycleHistogram histogram;
  std::array<FaultRecord, 8> faults{};
  int fault_count = 0;
  ExecutionResult result;
  std::string realtime_warning;
  std::array<char, 200> text{};
  const auto d5_at = [&](int k) {
    return plan.d5.empty() ? plan.d5_start : plan.d5[static_cast<std::size_t>(k)];
  };

  const auto loop = [&] {
    if (options_.realtime) {
      sched_param p{};
      p.sched_priority = 80;
      if (sched_setscheduler(0, SCHED_FIFO, &p) != 0) {
        realtime_warning = fmt::format(
            "SCHED_FIFO not permitted ({}); the loop runs at normal "
            "priority",
            std::strerror(errno));
      }
      if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
        if (!realtime_warning.empty()) realtime_warning += "; ";
        realtime_warning +=
            fmt::format("mlockall not permitted ({}); pages may fault", std::strerror(errno));
      }
    }
    ArmDriveCommand command;
    ArmDriveFeedback feedback;
    StageCommand stage_command;
    StageFeedback stage_feedback;
    stage_feedback.position =
        stage_dofs ? Eigen::Vector3d(s.q.col(0).tail<3>()) : plan.stage_reading;

    // Bring the drives up, holding each where it stands.
    (void)drives_->Exchange(command, &feedback);
    bool enabled = false;
    for (int cycle = 0; cycle < 200 && !enabled; ++cycle) {
      enabled = true;
      for (int d = 0; d < kNumDrives; ++d) {
        const Cia402State st = StateFromStatusword(feedback.drives[d].statusword);
        enabled = enabled && st == Cia402State::kOperationEnabled;
        command.drives[d].controlword = ControlwordTowardOperationEnabled(st, false);
        command.drives[d].target_position = feedback.drives[d].position_actual;
      }
      if (!enabled) (void)drives_->Exchange(command, &feedback);
    }
    // The stage is only looked at: it receives a setpoint once the start is checked.
    if (stage_ != nullptr) stage_feedback = stage_->Reading();
    if (!enabled) {
      for (int d = 0; d < kNumDrives; ++d) {
        const Cia402State st = StateFromStatusword(feedback.drives[d].statusword);
        if (st != Cia402State::kOperationEnabled) {
          result.reason = fmt::format("the {} drive did not enable: it stays in {} (error {:#06x})",
                                      DriveName(d), ToString(st), feedback.drives[d].error_code);
          break;
        }
      }
      return;
    }
    // The arm must stand where the plan begins.
    std::array<double, kNumDrives> q_meas{}, q_cmd{}, q_prev_cmd{}, q_prev_meas{}, v_cmd{};
    for (int d = 0; d < kNumDrives; ++d) {
      q_meas[d] = encoders_.FromCounts(d, feedback.drives[d].position_actual) * scale[d];
      q_cmd[d] = d < kArm ? s.q(d, 0) : d5_at(0);
    }
    const auto joints_of = [](const std::array<double, kNumDrives>& q) {
      return JointVector(q[0], q[1], q[2], q[3]);
    };
    const Eigen::Vector3d stage0 =
        stage_dofs ? Eigen::Vector3d(s.q.col(0).tail<3>()) : plan.stage_reading;
    {
      const double off = (arm_.ToolPoseInM(joints_of(q_meas), stage0).translation() -
                          arm_.ToolPoseInM(joints_of(q_cmd), stage0).translation())
                             .norm();
      if (off > options_.tip_tracking_bound) {
        result.reason = fmt::format(
            "the arm stands {:.3f} mm (at the tip) from the plan's start; nothing was moved",
            off * 1e3);
        return;
      }
      // The stage too: moving it with the tool in the wound would drag the wound.
      const double stage_off = stage_ != nullptr ? (stage_feedback.position - stage0).norm() : 0.0;
      if (stage_off > options_.tip_tracking_bound) {
        result.reason = fmt::format(
            "the stage stands {:.3f} mm from the plan's start; nothing was moved", stage_off * 1e3);
        return;
      }
    }
    for (int d = 0; d < kNumDrives; ++d) {
      reference[d].x = q_meas[d];
      q_prev_cmd[d] = q_meas[d];
      q_prev_meas[d] = q_meas[d];
    }
    std::array<std::uint16_t, kNumDrives> last_heartbeat{};
    std::array<int, kNumDrives> misses{};
    std::array<std::int32_t, kNumDrives> position_at_miss{};
    for (int d = 0; d < kNumDrives; ++d) last_heartbeat[d] = feedback.drives[d].heartbeat;
    int bus_bad = 0;
    Mode mode = Mode::kRunning;
    double index = 0.0, rate = 1.0, rate_target = 1.0;
    int next_phase = 0, hold_cycles = 0;
    double retract_v = 0.0;
    bool d3_usable = true, faulted = false;
    Eigen::Vector3d stage_cmd = stage0;

    const auto event = [&](double t, const char* kind, const char* detail) {
      if (recorder != nullptr) (void)recorder->PushEvent(t, kind, detail);
    };
    const auto fault = [&](double t, const char* kind, int drive, const char* joint) {
      if (fault_count >= static_cast<int>(faults.size())) return;
      FaultRecord& f = faults[fault_count++];
      f.kind = kind;
      f.joint = drive >= 0 ? DriveName(drive).data() : joint;
      f.t = t;
      f.detail = text;
      if (!faulted) {
        faulted = true;
        mode = Mode::kStopping;
        event(t, "fault", text.data());
        event(t, "stop", "controlled stop");
      }
      if (drive == kDriveD3) d3_usable = false;
    };

    if (options_.on_loop_start) options_.on_loop_start();
    std::optional<CyclePacer> pacer;
    if (options_.realtime) pacer.emplace(dt);
    std::int64_t k = 0;
    for (; mode != Mode::kDone; ++k) {
      const double t = static_cast<double>(k) * dt;
      if (pacer) result.overruns += pacer->WaitForNextCycle();
      const auto c0 = std::chrono::steady_clock::now();
      if (options_.before_cycle) options_.before_cycle(t);

      // The operator.
      switch (request_.exchange(kNone)) {
        case kPause:
          if (mode == Mode::kRunning && rate_target != 0.0) {
            rate_target = 0.0;
            event(t, "pause", "operator pause");
          }
          break;
        case kResume:
          if (mode == Mode::kRunning && rate_target != 1.0) {
            rate_target = 1.0;
            event(t, "resume", "operator resume");
          }
          break;
        case kAbort:
          if (!faulted) {
            Format(&text, "operator abort at t = {:.3f} s", t);
            fault(t, "operator_abort", -1, "operator");
          }
          break;
        default:
          break;
      }

      // This cycle's command.
      q_prev_cmd = q_cmd;
      switch (mode) {
        case Mode::kRunning: {
          const double step = dt / options_.pause_ramp;
          rate = rate < rate_target ? std::min(rate_target, rate + step)
                                    : std::max(rate_target, rate - step);
          index = std::min(index + rate, static_cast<double>(n - 1));
          const int i0 = static_cast<int>(std::floor(index));
          const int i1 = std::min(i0 + 1, n - 1);
          const double f = index - i0;
          for (int d = 0; d < kArm; ++d) q_cmd[d] = (1.0 - f) * s.q(d, i0) + f * s.q(d, i1);
          q_cmd[kDriveD5] = (1.0 - f) * d5_at(i0) + f * d5_at(i1);
          if (stage_dofs) stage_cmd = (1.0 - f) * s.q.col(i0).tail<3>() + f * s.q.col(i1).tail<3>();
          while (next_phase < static_cast<int>(plan.phases.size()) &&
                 plan.phases[static_cast<std::size_t>(next_phase)].first <= i0) {
            event(t, "phase", plan.phases[static_cast<std::size_t>(next_phase)].second.c_str());
            ++next_phase;
          }
          if (index >= n - 1) mode = Mode::kSettling;
          break;
        }
        case Mode::kStopping: {
          bool still = true;
          for (int d = 0; d < kNumDrives; ++d) {
            const double dv = std::min(std::abs(v_cmd[d]), a_max[d] * dt);
            v_cmd[d] -= std::copysign(dv, v_cmd[d]);
            q_cmd[d] += v_cmd[d] * dt;
            still = still && v_cmd[d] == 0.0;
          }
          if (still) {
            if (d3_usable && q_cmd[kD3] > safe_d3) {
              mode = Mode::kRetracting;
              event(t, "retract", "along the tool axis, d3 decreasing");
            } else {
              mode = Mode::kHeld;
              event(t, "hold", d3_usable ? "already at the safe depth" : "d3 cannot retract");
            }
          }
          break;
        }
        case Mode::kRetracting: {
          // A trapezoid in d3 alone: speed up at its limit, then stop on the safe depth.
          const double left = q_cmd[kD3] - safe_d3;
          const double a = a_max[kD3];
          const double v_stop = std::sqrt(std::max(0.0, 2.0 * a * left));
          retract_v = std::min({retract_v + a * dt, retract_speed, v_stop});
          q_cmd[kD3] = std::max(safe_d3, q_cmd[kD3] - retract_v * dt);
          if (q_cmd[kD3] <= safe_d3) {
            ++hold_cycles;
            if (std::abs(q_meas[kD3] - safe_d3) < 5e-6 || hold_cycles > 500) {
              result.retracted = std::abs(q_meas[kD3] - safe_d3) < 20e-6;
              event(t, "retracted",
                    result.retracted ? "at the safe depth" : "the retraction did not arrive");
              mode = Mode::kDone;
            }
          }
          if (!d3_usable) {
            mode = Mode::kHeld;
            event(t, "hold", "d3 failed during the retraction");
          }
          break;
        }
        case Mode::kSettling:
        case Mode::kHeld:
        case Mode::kDone:
          break;
      }
      for (int d = 0; d < kNumDrives; ++d) v_cmd[d] = (q_cmd[d] - q_prev_cmd[d]) / dt;

      // Send and read.
      bool finite = true;
      for (int d = 0; d < kNumDrives; ++d) {
        finite = finite && std::isfinite(q_cmd[d]);
        command.drives[d].controlword = controlword::kEnableOperation;
        command.drives[d].target_position = static_cast<std::int32_t>(
            encoders_.ToCounts(d, (finite ? q_cmd[d] : q_prev_cmd[d]) / scale[d]));
      }
      const BusStatus bus = drives_->Exchange(command, &feedback);
      BusStatus stage_bus = BusStatus::kOk;
      if (stage_ != nullptr) {
        stage_command.setpoint = stage_cmd;
        stage_bus = stage_->Exchange(stage_command, &stage_feedback);
      }
      q_prev_meas = q_meas;
      for (int d = 0; d < kNumDrives; ++d) {
        q_meas[d] = encoders_.FromCounts(d, feedback.drives[d].position_actual) * scale[d];
        reference[d].Step(q_prev_cmd[d], q_cmd[d], dt);
      }
      const Eigen::Vector3d stage_read = stage_ != nullptr ? stage_feedback.position : stage0;
      const Eigen::Vector3d tip_meas =
          arm_.ToolPoseInM(joints_of(q_meas), stage_read).translation();
      const Eigen::Vector3d tip_cmd = arm_.ToolPoseInM(joints_of(q_cmd), stage_cmd).translation();
      JointVector q_ref(reference[0].x, reference[1].x, reference[2].x, reference[3].x);
      const double tip_error =
          (arm_.ToolPoseInM(q_ref, stage_read).translation() - tip_meas).norm();

      // Checks. After the first fault only d3's matter (the retraction needs it).
      const bool ok = bus == BusStatus::kOk && stage_bus == BusStatus::kOk;
      bus_bad = ok ? 0 : bus_bad + 1;
      for (int d = 0; d < kNumDrives; ++d) {
        if (!ok) break;
        const JointDriveFeedback& fb = feedback.drives[d];
        if (fb.heartbeat == last_heartbeat[d]) {
          if (misses[d] == 0) position_at_miss[d] = fb.position_actual;
          ++misses[d];
        } else {
          misses[d] = 0;
        }
        last_heartbeat[d] = fb.heartbeat;
      }
      const auto checked = [&](int d) { return !faulted || d == kDriveD3; };
      if (!finite && !faulted) {
        Format(&text, "a command is not finite at t = {:.3f} s", t);
        fault(t, "not_finite", -1, "command");
      }
      if (bus_bad >= options_.missed_cycles && (!faulted || d3_usable)) {
        int lost = -1;
        for (int d = 0; d < kNumDrives && lost < 0; ++d) {
          if (feedback.drives[d].heartbeat == last_heartbeat[d] &&
              bus == BusStatus::kWorkingCounterMismatch) {
            lost = d;
          }
        }
        if (!faulted || lost == kDriveD3) {
          const std::string_view what = ToString(bus != BusStatus::kOk ? bus : stage_bus);
          if (lost >= 0) {
            Format(&text, "{} for {} cycles: the {} drive stopped answering", what, bus_bad,
                   DriveName(lost));
          } else {
            Format(&text, "{} for {} cycles", what, bus_bad);
          }
          if (bus == BusStatus::kWorkingCounterMismatch) {
            fault(t, "drive_loss", lost, "bus");
          } else {
            fault(t, "bus_timeout", -1, "bus");
          }
        }
      }
      for (int d = 0; d < kNumDrives && ok; ++d) {
        if (!checked(d)) continue;
        const JointDriveFeedback& fb = feedback.drives[d];
        const Cia402State st = StateFromStatusword(fb.statusword);
        if (st != Cia402State::kOperationEnabled) {
          Format(&text, "{} drive in {} (error {:#06x})", DriveName(d), ToString(st),
                 fb.error_code);
          fault(t, "drive_fault", d, "");
          continue;
        }
        if (misses[d] >= options_.missed_cycles) {
          const bool stale =
              fb.position_actual == position_at_miss[d] && std::abs(q_cmd[d] - q_prev_cmd[d]) > 0.0;
          Format(&text, "{} drive's {} did not advance for {} cycles", DriveName(d),
                 stale ? "inputs (heartbeat and position)" : "heartbeat", misses[d]);
          fault(t, stale ? "stale_data" : "heartbeat", d, "");
          misses[d] = 0;
          continue;
        }
        const double jump = std::abs(q_meas[d] - q_prev_meas[d]);
        if (jump > 1.5 * v_max[d] * dt + 2.0 * resolution[d]) {
          Format(&text, "{} reading jumped {:.4g} {} in one cycle (at most {:.4g} possible)",
                 DriveName(d),
                 d == kD3 || d == kDriveD5 ? jump * 1e3 : jump * 180 / std::numbers::pi,
                 d == kD3 || d == kDriveD5 ? "mm" : "deg",
                 (d == kD3 || d == kDriveD5 ? 1e3 : 180 / std::numbers::pi) * v_max[d] * dt);
          fault(t, "encoder_jump", d, "");
          continue;
        }
        if (q_meas[d] < lower[d] - 2.0 * resolution[d] ||
            q_meas[d] > upper[d] + 2.0 * resolution[d]) {
          Format(&text, "{} measured beyond its limits", DriveName(d));
          fault(t, "joint_limit", d, "");
          continue;
        }
        // Each joint against its own loop too: four counts (the target's and the reading's
        // rounding, the backlash) and the spread of the bus delay about its mean at the
        // command's speed. A jam shows here as soon as the command has moved that far from it.
        const double residual = std::abs(q_meas[d] - reference[d].x);
        const double bound = 4.0 * resolution[d] + kDelaySpread * std::abs(v_cmd[d]);
        if (residual > bound) {
          Format(&text, "{} does not follow its command: {:.1f} counts off its loop's response",
                 DriveName(d), residual / resolution[d]);
          fault(t, "tracking_error", d, "");
        }
      }
      if (ok && !faulted && tip_error > options_.tip_tracking_bound) {
        // The joint whose deviation moves the tip most names it.
        int worst = 0;
        double most = -1.0;
        for (int d = 0; d < kArm; ++d) {
          JointVector q = q_ref;
          q[d] = q_meas[d];
          const double e = (arm_.ToolPoseInM(q, stage_read).translation() -
                            arm_.ToolPoseInM(q_ref, stage_read).translation())
                               .norm();
          if (e > most) {
            most = e;
            worst = d;
          }
        }
        Format(&text, "tip tracking error {:.1f} um (bound {:.1f} um), mostly {}", tip_error * 1e6,
               options_.tip_tracking_bound * 1e6, DriveName(worst));
        fault(t, "tracking_error", worst, "");
      }
      if (faulted && d3_usable && mode == Mode::kRetracting &&
          std::abs(q_meas[kD3] - reference[kD3].x) > options_.tip_tracking_bound) {
        Format(&text, "d3 does not follow the retraction ({:.1f} um off)",
               std::abs(q_meas[kD3] - reference[kD3].x) * 1e6);
        fault(t, "tracking_error", kDriveD3, "");
      }
      if (stage_ != nullptr && ok && !faulted &&
          (stage_read - stage_cmd).norm() > options_.tip_tracking_bound) {
        Format(&text, "the stage stands {:.1f} um from its setpoint",
               (stage_read - stage_cmd).norm() * 1e6);
        fault(t, "tracking_error", -1, "stage");
      }
      if (stage_ != nullptr && stage_feedback.state == StageState::kFault && !faulted) {
        Format(&text, "the stage reports a fault");
        fault(t, "stage_fault", -1, "stage");
      }
      if (!faulted) {
        result.max_tip_tracking_error = std::max(result.max_tip_tracking_error, tip_error);
        result.max_tip_lag = std::max(result.max_tip_lag, (tip_cmd - tip_meas).norm());
      }

      // Settling and holding end the run.
      if (mode == Mode::kSettling) {
        ++hold_cycles;
        if ((tip_cmd - tip_meas).norm() < 2e-6 || hold_cycles > 300) {
          result.completed = true;
          event(t, "completed", "the plan's last sample reached");
          mode = Mode::kDone;
        }
      } else if (mode == Mode::kHeld) {
        if (++hold_cycles > 200) mode = Mode::kDone;
      }

      // The record.
      if (recorder != nullptr) {
        RecordSample r;
        r.t = t;
        for (int d = 0; d < kNumDrives; ++d) {
          r.command[static_cast<std::size_t>(d)] = q_cmd[d];
          r.measured[static_cast<std::size_t>(d)] = q_meas[d];
        }
        for (int a = 0; a < 3; ++a) {
          r.command[static_cast<std::size_t>(kNumDrives + a)] = stage_cmd[a];
          r.measured[static_cast<std::size_t>(kNumDrives + a)] = stage_read[a];
        }
        r.p_M_tip = tip_meas;
        // In real time the writer keeps up with room to spare (a row costs microseconds); as
        // fast as possible, the loop waits for it rather than drop a row.
        if (options_.realtime) {
          (void)recorder->Push(r);
        } else {
          recorder->PushWaiting(r);
        }
      }
      histogram.Add(std::chrono::duration<double>(std::chrono::steady_clock::now() - c0).count());
    }
    result.cycles = k;
    result.duration = static_cast<double>(k) * dt;
    result.final_d3 = q_meas[kD3];
    if (options_.on_loop_end) options_.on_loop_end();
  };
  std::thread thread(loop);
  thread.join();

  for (int i = 0; i < fault_count; ++i) {
    const FaultRecord& f = faults[static_cast<std::size_t>(i)];
    DetectedFault d;
    d.kind = f.kind;
    d.joint = f.joint;
    d.t = f.t;
    d.detail = f.detail.data();
    result.faults.push_back(d);
  }
  if (!result.faults.empty()) {
    const std::string reaction = result.retracted ? "stopped and retracted along the tool axis"
                                 : std::find_if(result.faults.begin(), result.faults.end(),
                                                [](const DetectedFault& f) {
                                                  return f.joint == "d3";
                                                }) != result.faults.end()
                                     ? "stopped and held (d3 failed: no retraction)"
                                     : "stopped and held";
    for (DetectedFault& f : result.faults) f.reaction = reaction;
    result.completed = false;
    result.reason = result.faults.front().kind + ": " + result.faults.front().detail;
  }
  result.cycle_p50 = histogram.Quantile(0.5);
  result.cycle_p999 = histogram.Quantile(0.999);
  result.cycle_max = histogram.max();
  result.realtime_warning = realtime_warning;
  return result;
}

}  // namespace sclera
