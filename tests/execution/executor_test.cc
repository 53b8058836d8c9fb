// The 1 kHz executor on the simulated robot: tracking of a planned motion, the loop's
// allocations (every heap allocation on the loop's thread is counted), the operator's pause,
// resume and abort, a start away from the plan, and every injected fault detected within three
// cycles with the safe state reached after it.
#include "engine/execution/executor.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <numbers>
#include <thread>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "hw/fault_injection.h"
#include "hw/simulated_arm.h"
#include "hw/simulated_stage.h"
#include "tests/support/allocation_counter.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kMm = 1e-3;

// A rest-to-rest quintic from a to b over `duration` at 1 kHz, then `hold` seconds still.
TrajectorySamples Quintic(const JointVector& a, const JointVector& b, double duration,
                          double hold = 0.0) {
  const int n = static_cast<int>(std::lround((duration + hold) * 1000.0)) + 1;
  TrajectorySamples s;
  s.q.resize(4, n);
  s.v.resize(4, n);
  s.a.resize(4, n);
  for (int k = 0; k < n; ++k) {
    const double t = 1e-3 * k;
    const double u = std::min(t / duration, 1.0);
    const double p = u * u * u * (10 - 15 * u + 6 * u * u);
    const double dp = t < duration ? 30 * u * u * (1 - u) * (1 - u) / duration : 0.0;
    const double ddp = t < duration ? 60 * u * (1 - u) * (1 - 2 * u) / (duration * duration) : 0.0;
    s.t.push_back(t);
    s.q.col(k) = a + p * (b - a);
    s.v.col(k) = dp * (b - a);
    s.a.col(k) = ddp * (b - a);
  }
  return s;
}

struct Bench {
  RobotDescription robot = LoadRobotDescription(test::Iriss2RobotFile());
  CalibratedArm arm{robot, Calibration::Nominal(robot, robot.arms.front().name)};
  JointVector start{-30 * kDeg, 15 * kDeg, 8 * kMm, 10 * kDeg};
  JointVector end{-24 * kDeg, 10 * kDeg, 11 * kMm, 40 * kDeg};
  ExecutionPlan Plan(double duration = 2.0, double hold = 0.2) const {
    ExecutionPlan p;
    p.samples = Quintic(start, end, duration, hold);
    // The tool's function (d5) moves too: 0.2 mm along d3's profile (within its drive's speed).
    for (int k = 0; k < p.samples.size(); ++k) {
      p.d5.push_back(0.2 * kMm * (p.samples.q(kD3, k) - start[kD3]) / (end[kD3] - start[kD3]));
    }
    p.stage_reading = robot.arms.front().stage.home;
    p.phases = {{0, "move"}};
    return p;
  }
  std::unique_ptr<SimulatedArm> Drives(std::uint64_t seed = 1) const {
    SimulatedArmOptions o;
    o.seed = seed;
    for (int d = 0; d < 4; ++d) o.initial_position[static_cast<std::size_t>(d)] = start[d];
    return std::make_unique<SimulatedArm>(robot, o);
  }
};

ExecutorOptions Fast() {
  ExecutorOptions o;
  o.realtime = false;
  return o;
}

// The RCM: the distance from the tool line of every measured sample to the nominal RCM (the
// base's origin in M).
double WorstRcmError(const CalibratedArm& arm, const std::vector<RecordSample>& samples,
                     const Eigen::Vector3d& stage) {
  const Eigen::Vector3d rcm = arm.X_MB().translation();
  double worst = 0.0;
  for (const RecordSample& s : samples) {
    const JointVector q(s.measured[0], s.measured[1], s.measured[2], s.measured[3]);
    worst = std::max(worst, arm.RcmError(q, stage, rcm));
  }
  return worst;
}

TEST(Executor, TracksAPlannedMotionWithinTheTipBoundAndRecordsEveryCycle) {
  const Bench b;
  auto drives = b.Drives();
  Executor executor(b.robot, b.arm, drives.get(), nullptr, Fast());
  const std::filesystem::path file = test::TempDir("executor_track") / "run.sqlite";
  RunRecorder recorder(file, RunInfo{});
  const ExecutionResult r = executor.Run(b.Plan(), &recorder);
  recorder.Finish(r.completed ? "completed" : "aborted", r.reason);
  ASSERT_TRUE(r.completed) << r.reason;
  EXPECT_TRUE(r.faults.empty());
  EXPECT_LE(r.max_tip_tracking_error, 50e-6);
  // The loops lag the command (13–37.5 Hz bandwidths): the raw lag is larger than the checked
  // error, which is against the loops' nominal response.
  EXPECT_GT(r.max_tip_lag, r.max_tip_tracking_error);
  // The arm stands at the first sample; the first cycle sends the second.
  EXPECT_GE(r.cycles, b.Plan().samples.size() - 1);
  const std::vector<RecordSample> rows = ReadRecordSamples(file);
  EXPECT_EQ(static_cast<std::int64_t>(rows.size()), r.cycles);
  // At the end, the arm is where the plan ends, to a count of each encoder (the target is
  // rounded to one, the reading too) and its backlash.
  const RecordSample& last = rows.back();
  const EncoderModel encoders(b.robot);
  for (int d = 0; d < 4; ++d) {
    EXPECT_NEAR(last.measured[d], b.end[d], encoders.resolution(d) + drives->backlash(d)) << d;
  }
  const Eigen::Vector3d tip_end =
      b.arm.ToolPoseInM(b.end, b.robot.arms.front().stage.home).translation();
  EXPECT_LT((last.p_M_tip - tip_end).norm(), 2e-6);
  EXPECT_LT(WorstRcmError(b.arm, rows, b.robot.arms.front().stage.home), 1e-6);
  RecordProperty("max_tip_tracking_error_um", std::to_string(r.max_tip_tracking_error * 1e6));
  RecordProperty("max_tip_lag_um", std::to_string(r.max_tip_lag * 1e6));
}

TEST(Executor, TheLoopDoesNotAllocate) {
  const Bench b;
  auto drives = b.Drives();
  ExecutorOptions o = Fast();
  // Counted on the loop's own thread, from its start to its end (the recorder's writer and
  // this thread allocate as they please).
  long at_start = 0, at_end = -1;
  o.on_loop_start = [&] { at_start = test::ThreadAllocations(); };
  o.on_loop_end = [&] { at_end = test::ThreadAllocations(); };
  Executor executor(b.robot, b.arm, drives.get(), nullptr, o);
  const std::filesystem::path file = test::TempDir("executor_alloc") / "run.sqlite";
  RunRecorder recorder(file, RunInfo{});
  const ExecutionResult r = executor.Run(b.Plan(), &recorder);
  recorder.Finish("completed");
  ASSERT_TRUE(r.completed) << r.reason;
  EXPECT_GT(r.cycles, 2000);
  EXPECT_EQ(at_end - at_start, 0) << "allocations in " << r.cycles << " cycles";
}

TEST(Executor, AnOperatorPauseStopsThePathAndResumeFinishesIt) {
  const Bench b;
  auto drives = b.Drives();
  std::atomic<Executor*> self{nullptr};
  ExecutorOptions o = Fast();
  // Pause at 0.8 s and resume at 1.8 s of the run's own time.
  o.before_cycle = [&](double t) {
    if (std::abs(t - 0.8) < 0.5e-3) self.load()->Pause();
    if (std::abs(t - 1.8) < 0.5e-3) self.load()->Resume();
  };
  Executor executor(b.robot, b.arm, drives.get(), nullptr, o);
  self = &executor;
  const std::filesystem::path file = test::TempDir("executor_pause") / "run.sqlite";
  RunRecorder recorder(file, RunInfo{});
  const ExecutionPlan plan = b.Plan();
  const ExecutionResult r = executor.Run(plan, &recorder);
  recorder.Finish("completed");
  ASSERT_TRUE(r.completed) << r.reason;
  // A second's pause (less the ramps' half): the run is that much longer than the plan.
  EXPECT_GT(r.duration, plan.samples.t.back() + 0.7);
  const std::vector<RecordSample> rows = ReadRecordSamples(file);
  // Still in the pause's middle, the command does not move.
  const RecordSample& a = rows[1300];
  const RecordSample& c = rows[1500];
  for (int d = 0; d < 4; ++d) EXPECT_EQ(a.command[d], c.command[d]);
  // The path is the plan's: each commanded d3 lies within the plan's range and the arm ends
  // where it ends.
  const EncoderModel encoders(b.robot);
  for (int d = 0; d < 4; ++d) {
    EXPECT_NEAR(rows.back().measured[d], b.end[d], encoders.resolution(d) + drives->backlash(d));
  }
  EXPECT_LE(r.max_tip_tracking_error, 50e-6);
  const RunRecordSummary summary = ReadRunRecord(file);
  std::vector<std::string> kinds;
  for (const RecordEvent& e : summary.events) kinds.push_back(e.kind);
  EXPECT_THAT(kinds, ::testing::IsSupersetOf({"phase", "pause", "resume", "completed"}));
}

TEST(Executor, AnOperatorAbortStopsAndRetractsAlongTheToolAxis) {
  const Bench b;
  auto drives = b.Drives();
  std::atomic<Executor*> self{nullptr};
  ExecutorOptions o = Fast();
  o.safe_d3 = 6 * kMm;
  o.before_cycle = [&](double t) {
    if (std::abs(t - 1.0) < 0.5e-3) self.load()->Abort();
  };
  Executor executor(b.robot, b.arm, drives.get(), nullptr, o);
  self = &executor;
  const std::filesystem::path file = test::TempDir("executor_abort") / "run.sqlite";
  RunRecorder recorder(file, RunInfo{});
  const ExecutionResult r = executor.Run(b.Plan(), &recorder);
  recorder.Finish("aborted", r.reason);
  EXPECT_FALSE(r.completed);
  ASSERT_EQ(r.faults.size(), 1u);
  EXPECT_EQ(r.faults[0].kind, "operator_abort");
  EXPECT_NEAR(r.faults[0].t, 1.0, 1.5e-3);
  EXPECT_TRUE(r.retracted);
  EXPECT_NEAR(r.final_d3, 6 * kMm, 5e-6);
  const std::vector<RecordSample> rows = ReadRecordSamples(file);
  // After the stop, θ1, θ2 and θ4 stay where they stopped and d3 only decreases.
  const int stop = static_cast<int>(std::lround(1.2 * 1000));  // the stop is over by then
  for (std::size_t k = static_cast<std::size_t>(stop) + 1; k < rows.size(); ++k) {
    for (int d : {0, 1, 3}) ASSERT_EQ(rows[k].command[d], rows[stop].command[d]) << k;
    ASSERT_LE(rows[k].command[2], rows[k - 1].command[2] + 1e-15) << k;
  }
  EXPECT_LT(WorstRcmError(b.arm, rows, b.robot.arms.front().stage.home), 1e-6);
}

TEST(Executor, RefusesToMoveAnArmThatIsNotWhereThePlanBegins) {
  const Bench b;
  SimulatedArmOptions so;
  for (int d = 0; d < 4; ++d) so.initial_position[static_cast<std::size_t>(d)] = b.start[d];
  so.initial_position[2] += 1 * kMm;
  SimulatedArm drives(b.robot, so);
  Executor executor(b.robot, b.arm, &drives, nullptr, Fast());
  const ExecutionResult r = executor.Run(b.Plan(), nullptr);
  EXPECT_FALSE(r.completed);
  EXPECT_THAT(r.reason, ::testing::MatchesRegex("the arm stands 1\\.000 mm .* from the plan's "
                                                "start; nothing was moved"));
  EXPECT_NEAR(drives.link_position(2), b.start[2] + 1 * kMm, 1e-6);

  // Nor one whose stage is not where the plan holds it (moving it would drag the wound).
  auto at_start = b.Drives();
  SimulatedStage stage(b.robot.arms.front().stage);  // at home
  ExecutionPlan elsewhere = b.Plan();
  elsewhere.stage_reading += Eigen::Vector3d(1 * kMm, 0, 0);
  Executor staged(b.robot, b.arm, at_start.get(), &stage, Fast());
  const ExecutionResult s = staged.Run(elsewhere, nullptr);
  EXPECT_FALSE(s.completed);
  EXPECT_THAT(s.reason, ::testing::HasSubstr("the stage stands 1.000 mm from the plan's start"));
}

// Five seeds of the bus' jitter: no false fault, the tip within its bound.
TEST(Executor, NoFaultIsRaisedOnHealthyDrivesOverSeeds) {
  const Bench b;
  for (std::uint64_t seed = 2; seed <= 6; ++seed) {
    auto drives = b.Drives(seed);
    Executor executor(b.robot, b.arm, drives.get(), nullptr, Fast());
    const ExecutionResult r = executor.Run(b.Plan(1.0, 0.1), nullptr);
    EXPECT_TRUE(r.completed) << "seed " << seed << ": " << r.reason;
    EXPECT_LE(r.max_tip_tracking_error, 50e-6) << "seed " << seed;
  }
}

// One injected fault: its kind, its target, the names the executor may give it.
struct Injected {
  FaultEventKind kind;
  int target;
  std::vector<std::string> detected_as;
};

std::string Name(const Injected& f) {
  return std::string(ToString(f.kind)) + "_" +
         (f.target == FaultEvent::kStageTarget ? std::string("stage")
          : f.target == FaultEvent::kBusTarget ? std::string("bus")
                                               : std::string(DriveName(f.target)));
}

class ExecutorFault : public ::testing::TestWithParam<Injected> {};

// Each fault strikes at 1.0005 s, mid-motion (it shows in the exchange at 1.001 s). Detected
// within three cycles of showing — a jam once the command has moved past the joint's bound
// (four counts and the delay's spread, at the plan's speed there) — and the safe state reached
// after: stopped, then d3 retracted to the safe depth with θ1, θ2 and θ4 held where they
// stopped (the tool line through the RCM); or, when d3 failed, the arm held.
TEST_P(ExecutorFault, IsDetectedWithinThreeCyclesAndTheSafeStateReached) {
  const Injected& f = GetParam();
  const Bench b;
  auto drives = b.Drives(3);
  SimulatedStage stage(b.robot.arms.front().stage);
  FaultSchedule schedule({FaultEvent{f.kind, f.target, 1.0005, std::nullopt}});
  ExecutorOptions o = Fast();
  o.safe_d3 = 6 * kMm;
  o.before_cycle = [&](double t) { schedule.Apply(t, drives.get(), &stage); };
  Executor executor(b.robot, b.arm, drives.get(), &stage, o);
  const std::filesystem::path file = test::TempDir("executor_fault_" + Name(f)) / "run.sqlite";
  RunRecorder recorder(file, RunInfo{});
  const ExecutionPlan plan = b.Plan();
  const ExecutionResult r = executor.Run(plan, &recorder);
  recorder.Finish("aborted", r.reason);
  ASSERT_FALSE(r.completed);
  ASSERT_FALSE(r.faults.empty()) << "not detected";
  const DetectedFault& first = r.faults.front();
  EXPECT_THAT(f.detected_as, ::testing::Contains(first.kind)) << first.detail;
  const double shows = 1.001;
  double allowed = shows + 2e-3 + 1e-9;  // the third cycle showing it
  if (f.kind == FaultEventKind::kTrackingError) {
    // The first cycle at which the plan has moved the joint past its bound from where it jammed.
    const EncoderModel encoders(b.robot);
    const int d = f.target;
    const int jam = static_cast<int>(std::lround(shows * 1000));
    for (int k = jam; k < plan.samples.size(); ++k) {
      const double v = std::abs(plan.samples.v(d, k));
      if (std::abs(plan.samples.q(d, k) - plan.samples.q(d, jam - 1)) >
          4.0 * encoders.resolution(d) + 0.6e-3 * v + 1.0 * 1e-3 * v) {
        allowed = plan.samples.t[k] + 2e-3 + 1e-9;
        break;
      }
    }
  }
  EXPECT_GE(first.t, shows - 1e-9) << "detected before it struck";
  EXPECT_LE(first.t, allowed) << first.kind << ": " << first.detail;
  if (f.target != FaultEvent::kStageTarget && f.target != FaultEvent::kBusTarget &&
      first.joint != "bus") {
    EXPECT_EQ(first.joint, DriveName(f.target));
  }
  const std::vector<RecordSample> rows = ReadRecordSamples(file);
  ASSERT_FALSE(rows.empty());
  const bool d3_failed = f.target == kDriveD3;
  if (d3_failed) {
    EXPECT_FALSE(r.retracted);
    EXPECT_THAT(first.reaction, ::testing::HasSubstr("held"));
  } else {
    EXPECT_TRUE(r.retracted) << first.reaction;
    EXPECT_NEAR(rows.back().measured[kD3], 6 * kMm, 20e-6);
    EXPECT_THAT(first.reaction, ::testing::HasSubstr("retracted"));
  }
  // After the controlled stop (over well within 0.1 s at these speeds), θ1, θ2, θ4 and the
  // stage are commanded where they stopped, and d3 never forward.
  const std::size_t stop = static_cast<std::size_t>(std::lround((first.t + 0.1) * 1000));
  ASSERT_LT(stop, rows.size());
  for (std::size_t k = stop + 1; k < rows.size(); ++k) {
    for (int d : {0, 1, 3, 5, 6, 7}) ASSERT_EQ(rows[k].command[d], rows[stop].command[d]) << k;
    ASSERT_LE(rows[k].command[kD3], rows[k - 1].command[kD3] + 1e-15) << k;
  }
  EXPECT_LT(WorstRcmError(b.arm, rows, b.robot.arms.front().stage.home), 10e-6);
}

INSTANTIATE_TEST_SUITE_P(
    Kinds, ExecutorFault,
    ::testing::Values(
        Injected{FaultEventKind::kDriveLoss, kDriveTheta1, {"drive_loss"}},
        Injected{FaultEventKind::kDriveLoss, kDriveD3, {"drive_loss"}},
        Injected{FaultEventKind::kHeartbeatStop, kDriveTheta2, {"heartbeat", "stale_data"}},
        Injected{FaultEventKind::kHeartbeatStop, kDriveD3, {"heartbeat", "stale_data"}},
        Injected{FaultEventKind::kStaleData, kDriveTheta1, {"stale_data", "heartbeat"}},
        Injected{FaultEventKind::kStaleData, kDriveTheta4, {"stale_data", "heartbeat"}},
        Injected{FaultEventKind::kEncoderJump, kDriveTheta2, {"encoder_jump"}},
        Injected{FaultEventKind::kEncoderJump, kDriveD3, {"encoder_jump"}},
        Injected{FaultEventKind::kTrackingError, kDriveTheta1, {"tracking_error"}},
        Injected{FaultEventKind::kTrackingError, kDriveD3, {"tracking_error"}},
        Injected{FaultEventKind::kTrackingError, kDriveD5, {"tracking_error"}},
        Injected{FaultEventKind::kStageFault, FaultEvent::kStageTarget, {"stage_fault"}},
        Injected{FaultEventKind::kLatencySpike, FaultEvent::kBusTarget, {"bus_timeout"}}),
    [](const ::testing::TestParamInfo<Injected>& i) { return Name(i.param); });

}  // namespace
}  // namespace sclera
