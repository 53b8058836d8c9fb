#include "engine/cli/run_command.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <thread>

#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/cli/cli.h"
#include "engine/cli/parse.h"
#include "engine/cli/plan_command.h"
#include "engine/execution/executor.h"
#include "engine/execution/run_plots.h"
#include "engine/execution/run_record.h"
#include "engine/planning/path_planner.h"
#include "engine/procedures/procedure_execution.h"
#include "engine/procedures/procedure_plan.h"
#include "hw/fault_injection.h"
#include "hw/simulated_arm.h"
#include "hw/simulated_stage.h"
#include "tasks/faults.h"
#include "tasks/task_file.h"

namespace sclera::cli {
namespace {

using Json = nlohmann::ordered_json;

// The executor the operator's signals reach (one run at a time per process).
std::atomic<Executor*> g_executor{nullptr};

extern "C" void OnOperatorSignal(int signal) {
  Executor* e = g_executor.load();
  if (e == nullptr) return;
  if (signal == SIGUSR1) {
    e->Pause();
  } else if (signal == SIGUSR2) {
    e->Resume();
  } else {
    e->Abort();
  }
}

// Signals and, on a terminal, keys (p pause, r resume, a or q abort) reach the executor while
// this lives; the terminal and the previous handlers are restored after.
class OperatorInput {
 public:
  explicit OperatorInput(Executor* executor) {
    g_executor.store(executor);
    for (const int s : {SIGINT, SIGTERM, SIGUSR1, SIGUSR2}) {
      struct sigaction a {};
      a.sa_handler = OnOperatorSignal;
      sigemptyset(&a.sa_mask);
      sigaction(s, &a, &previous_[Slot(s)]);
    }
    if (::isatty(STDIN_FILENO) != 0 && ::tcgetattr(STDIN_FILENO, &terminal_) == 0) {
      termios raw = terminal_;
      raw.c_lflag &= ~static_cast<tcflag_t>(ICANON | ECHO);
      raw.c_cc[VMIN] = 0;
      raw.c_cc[VTIME] = 0;
      keys_ = ::tcsetattr(STDIN_FILENO, TCSANOW, &raw) == 0;
    }
    if (keys_) {
      reader_ = std::thread([this, executor] {
        while (!stop_.load()) {
          pollfd p{STDIN_FILENO, POLLIN, 0};
          if (::poll(&p, 1, 100) <= 0) continue;
          char c = 0;
          if (::read(STDIN_FILENO, &c, 1) != 1) continue;
          if (c == 'p') executor->Pause();
          if (c == 'r') executor->Resume();
          if (c == 'a' || c == 'q') executor->Abort();
        }
      });
    }
  }
  ~OperatorInput() {
    stop_ = true;
    if (reader_.joinable()) reader_.join();
    if (keys_) ::tcsetattr(STDIN_FILENO, TCSANOW, &terminal_);
    for (const int s : {SIGINT, SIGTERM, SIGUSR1, SIGUSR2})
      sigaction(s, &previous_[Slot(s)], nullptr);
    g_executor.store(nullptr);
  }
  OperatorInput(const OperatorInput&) = delete;
  OperatorInput& operator=(const OperatorInput&) = delete;
  [[nodiscard]] bool keys() const { return keys_; }

 private:
  static int Slot(int s) { return s == SIGINT ? 0 : s == SIGTERM ? 1 : s == SIGUSR1 ? 2 : 3; }
  struct sigaction previous_[4]{};
  termios terminal_{};
  bool keys_ = false;
  std::atomic<bool> stop_{false};
  std::thread reader_;
};

// The task's faults and the command line's, on the simulator's terms (the two kinds are
// declared in the same order, with the same targets).
static_assert(static_cast<int>(FaultKind::kDriveLoss) ==
              static_cast<int>(FaultEventKind::kDriveLoss));
static_assert(static_cast<int>(FaultKind::kHeartbeatStop) ==
              static_cast<int>(FaultEventKind::kHeartbeatStop));
static_assert(static_cast<int>(FaultKind::kStaleData) ==
              static_cast<int>(FaultEventKind::kStaleData));
static_assert(static_cast<int>(FaultKind::kEncoderJump) ==
              static_cast<int>(FaultEventKind::kEncoderJump));
static_assert(static_cast<int>(FaultKind::kTrackingError) ==
              static_cast<int>(FaultEventKind::kTrackingError));
static_assert(static_cast<int>(FaultKind::kStageFault) ==
              static_cast<int>(FaultEventKind::kStageFault));
static_assert(static_cast<int>(FaultKind::kLatencySpike) ==
              static_cast<int>(FaultEventKind::kLatencySpike));
static_assert(FaultSpec::kStageTarget == FaultEvent::kStageTarget &&
              FaultSpec::kBusTarget == FaultEvent::kBusTarget);
std::vector<FaultEvent> Faults(const TaskSpec& task, const std::vector<std::string>& inject,
                               std::vector<FaultSpec>* specs) {
  *specs = task.faults;
  for (const std::string& s : inject) {
    try {
      specs->push_back(ParseInjectOption(s));
    } catch (const std::invalid_argument& e) {
      throw UsageError(e.what());
    }
  }
  std::vector<FaultEvent> out;
  for (const FaultSpec& f : *specs) {
    out.push_back(FaultEvent{static_cast<FaultEventKind>(f.kind), f.target, f.t, f.magnitude});
  }
  return out;
}

}  // namespace

int RunRun(const RunCliOptions& o, std::ostream& out, std::ostream& err) {
  if (o.out.empty()) throw UsageError("--out: an output folder is needed");
  if (o.hw != "sim") {
    throw UsageError(fmt::format(
        "--hw: '{}' is not a hardware backend of this build; expected sim (no EtherCAT master "
        "is packaged for this system, see hw/README.md)",
        o.hw));
  }
  if (o.pace != "realtime" && o.pace != "fast") {
    throw UsageError(fmt::format("--pace: '{}'; expected realtime or fast", o.pace));
  }
  const TaskSpec task = LoadTaskFile(o.task, PlannerNames());
  std::vector<FaultSpec> specs;
  const std::vector<FaultEvent> faults = Faults(task, o.inject, &specs);
  CheckEyeAndMakeOutput(o.eye, o.out);
  const std::filesystem::path dir(o.out);
  const std::filesystem::path record_file = dir / "run.sqlite";
  if (std::filesystem::exists(record_file)) {
    throw UsageError(fmt::format(
        "--out: {} holds a run record already (a record is never overwritten); choose another "
        "folder",
        o.out));
  }

  // Plan and validate, as the dry run does.
  DryRunOptions options;
  if (!o.eye.empty()) options.eye = o.eye;
  options.progress = [&err](std::string_view step, double fraction) {
    err << fmt::format("sclera run: planning [{:3.0f}%] {}\n", 100.0 * fraction, step);
    err.flush();
  };
  const std::unique_ptr<ProcedurePlan> plan = PlanProcedure(task, options);
  err << "sclera run: writing the plan's trajectory, report and pictures\n";
  (void)WriteProcedureFiles(*plan, dir);
  if (!plan->ok()) {
    const Json j = {{"status", "not_planned"},
                    {"plan_status", std::string(ToString(plan->status))},
                    {"reason", plan->message}};
    std::ofstream(dir / "run.json") << j.dump(2) << "\n";
    if (o.json) {
      out << j.dump() << "\n";
    } else {
      out << fmt::format("{}: not run — the plan is {}: {}\n", o.task, ToString(plan->status),
                         plan->message);
    }
    return plan->status == ProcedureStatus::kUnreachable ? kExitUnreachable : kExitNotPlanned;
  }

  // The plan as the executor takes it.
  const ExecutionPlan execution = ExecutionPlanOf(*plan);

  // The simulated robot, standing where the plan begins.
  SimulatedArmOptions arm_options;
  arm_options.seed = o.seed;
  for (int d = 0; d < kNumArmJoints; ++d) {
    arm_options.initial_position[static_cast<std::size_t>(d)] = execution.samples.q(d, 0);
  }
  arm_options.initial_position[kDriveD5] =
      (execution.d5.empty() ? 0.0 : execution.d5.front()) / kDefaultD5Lead;
  SimulatedArm drives(plan->robot, arm_options);
  SimulatedStageOptions stage_options;
  stage_options.seed = o.seed;
  stage_options.initial = execution.stage_reading;  // docked before the run, as planned
  SimulatedStage stage(plan->arm->arm().stage, stage_options);
  FaultSchedule schedule(faults);

  RunInfo info;
  info.task = o.task;
  info.versions = "sclera (simulated robot, seed " + std::to_string(o.seed) + ")";
  info.calibration = task.calibration ? task.calibration->string() : std::string("nominal");
  RunRecorder recorder(record_file, info);

  ExecutorOptions eo;
  eo.realtime = o.pace == "realtime";
  eo.retract_speed = task.speeds.retract;
  eo.before_cycle = [&](double t) { schedule.Apply(t, &drives, &stage); };
  Executor executor(plan->robot, *plan->arm, &drives, &stage, eo);

  const double planned = execution.samples.t.back();
  err << fmt::format("sclera run: executing {:.1f} s of motion on the simulated robot ({}){}\n",
                     planned, eo.realtime ? "real time" : "as fast as possible",
                     faults.empty() ? "" : fmt::format(", {} fault(s) to inject", faults.size()));
  ExecutionResult result;
  {
    OperatorInput input(&executor);
    if (input.keys()) err << "sclera run: keys: p pause, r resume, a abort\n";
    std::atomic<bool> running{true};
    std::thread progress([&] {
      int last = -1;
      while (running.load()) {
        std::this_thread::sleep_for(std::chrono::milliseconds(eo.realtime ? 1000 : 200));
        const double done = static_cast<double>(recorder.committed_samples()) /
                            static_cast<double>(execution.samples.size());
        const int percent = static_cast<int>(std::floor(100.0 * std::min(done, 1.0)));
        if (percent != last && running.load()) {
          err << fmt::format("sclera run: [{:3d}%] t = {:.1f} s\n", percent, done * planned);
          err.flush();
          last = percent;
        }
      }
    });
    result = executor.Run(execution, &recorder);
    running = false;
    progress.join();
  }
  recorder.Finish(result.completed ? "completed" : "aborted", result.reason);

  // When each injected fault was detected.
  Json fault_list = Json::array();
  std::vector<bool> matched(specs.size(), false);
  for (const DetectedFault& f : result.faults) {
    Json j = {{"kind", f.kind}, {"joint", f.joint}, {"t_s", f.t}};
    int best = -1;
    for (std::size_t i = 0; i < specs.size(); ++i) {
      if (matched[i] || specs[i].t > f.t + 1e-9) continue;
      const bool same = FaultTargetName(specs[i].target) == f.joint;
      if (best < 0 || same) best = static_cast<int>(i);
      if (same) break;
    }
    if (best >= 0) {
      matched[static_cast<std::size_t>(best)] = true;
      j["injected"] = std::string(ToString(specs[static_cast<std::size_t>(best)].kind));
      j["injected_t_s"] = specs[static_cast<std::size_t>(best)].t;
      j["detected_after_ms"] = (f.t - specs[static_cast<std::size_t>(best)].t) * 1e3;
    } else {
      j["detected_after_ms"] = nullptr;
    }
    j["detail"] = f.detail;
    j["reaction"] = f.reaction;
    fault_list.push_back(j);
  }
  Json undetected = Json::array();
  for (std::size_t i = 0; i < specs.size(); ++i) {
    if (matched[i] || specs[i].t > result.duration) continue;
    undetected.push_back({{"kind", std::string(ToString(specs[i].kind))},
                          {"joint", std::string(FaultTargetName(specs[i].target))},
                          {"t_s", specs[i].t}});
  }

  // Plots from the record as written.
  std::vector<std::filesystem::path> plots;
  {
    const std::vector<RecordSample> samples = ReadRecordSamples(record_file);
    const RunRecordSummary summary = ReadRunRecord(record_file);
    std::vector<double> tip_error;
    tip_error.reserve(samples.size());
    for (const RecordSample& s : samples) {
      const JointVector q(s.command[0], s.command[1], s.command[2], s.command[3]);
      const Eigen::Vector3d stage_cmd(s.command[5], s.command[6], s.command[7]);
      tip_error.push_back((plan->arm->ToolPoseInM(q, stage_cmd).translation() - s.p_M_tip).norm());
    }
    if (!samples.empty()) plots = WriteRunPlots(samples, summary.events, tip_error, dir);
  }

  Json j = {{"status", result.completed ? "completed" : "aborted"},
            {"record", "run.sqlite"},
            {"reason", result.reason.empty() ? Json(nullptr) : Json(result.reason)},
            {"max_tracking_error_um", result.max_tip_tracking_error * 1e6},
            {"max_tip_lag_um", result.max_tip_lag * 1e6},
            {"faults", fault_list},
            {"undetected_faults", undetected},
            {"retracted", result.retracted},
            {"final_d3_mm", result.final_d3 * 1e3},
            {"duration_s", result.duration},
            {"planned_duration_s", planned},
            {"cycles", result.cycles},
            {"pace", o.pace},
            {"cycle_p50_us", result.cycle_p50 * 1e6},
            {"cycle_p999_us", result.cycle_p999 * 1e6},
            {"cycle_max_us", result.cycle_max * 1e6},
            {"overruns", result.overruns},
            {"record_rows_dropped", recorder.dropped()}};
  if (!result.realtime_warning.empty()) j["realtime_warning"] = result.realtime_warning;
  Json files = Json::array();
  for (const auto& p : plots) files.push_back(p.filename().string());
  j["plots"] = files;
  std::ofstream(dir / "run.json") << j.dump(2) << "\n";
  if (!result.realtime_warning.empty())
    err << "sclera run: warning: " << result.realtime_warning << "\n";

  if (o.json) {
    out << j.dump() << "\n";
  } else {
    out << fmt::format(
        "{}: {}{}; {:.1f} s executed of {:.1f} s, tip tracking within {:.1f} um "
        "(lag {:.1f} um); loop {:.1f} / {:.1f} us (p50 / p99.9); recorded in {}\n",
        o.task, result.completed ? "completed" : "aborted",
        result.reason.empty() ? "" : " — " + result.reason, result.duration, planned,
        result.max_tip_tracking_error * 1e6, result.max_tip_lag * 1e6, result.cycle_p50 * 1e6,
        result.cycle_p999 * 1e6, (dir / "run.sqlite").string());
    for (const DetectedFault& f : result.faults) {
      out << fmt::format("  fault {} on {} at {:.3f} s: {}; {}\n", f.kind, f.joint, f.t, f.detail,
                         f.reaction);
    }
    for (const auto& u : undetected) {
      out << fmt::format("  injected {} on {} at {:.3f} s was NOT detected\n",
                         u["kind"].get<std::string>(), u["joint"].get<std::string>(),
                         u["t_s"].get<double>());
    }
  }
  return result.completed ? kExitOk : kExitAborted;
}

}  // namespace sclera::cli
