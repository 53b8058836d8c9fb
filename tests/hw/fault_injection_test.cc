// Each injected fault shows on the bus, in the very cycle after it is applied, the way the real
// fault would; nothing shows before. The arm follows ramps on every joint and the stage a ramp
// along x, so that a reading that stops refreshing, a jam or a coasting motor is told apart
// from a joint at rest.
#include "hw/fault_injection.h"

#include <cmath>
#include <cstdlib>
#include <numbers>
#include <regex>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

#include "tests/support/test_data.h"

namespace sclera {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

const RobotDescription& Robot() {
  static const RobotDescription robot = LoadRobotDescription(test::Iriss2RobotFile());
  return robot;
}

// The ramps each joint is commanded along (θ1, θ2, d3, θ4, d5) [rad | m], [rad/s | m/s]: several
// counts per cycle on every joint, within the joints' limits and speed limits.
constexpr std::array<double, kNumDrives> kStart = {-45 * kDeg, 10 * kDeg, 5e-3, 0.0, 0.0};
constexpr std::array<double, kNumDrives> kSpeed = {20 * kDeg, 15 * kDeg, 2e-3, 60 * kDeg,
                                                   60 * kDeg};
constexpr double kStageSpeed = 1e-3;  // [m/s] along x, below the stage's 5 mm/s

// The fault strikes at 200.5 ms: the executor's Apply() before cycle 201 (t = 201 ms) applies
// it, so cycle 201's exchange is the first to show it.
constexpr double kFaultTime = 0.2005;
constexpr int kFirstFaultCycle = 201;
constexpr int kCycles = 320;

// One cycle's outcome as the master sees it, and the simulation's truth after it.
struct Sample {
  BusStatus status = BusStatus::kOk;
  ArmDriveFeedback feedback;
  ArmDriveCommand command;
  BusStatus stage_status = BusStatus::kOk;
  StageFeedback stage_feedback;
  Eigen::Vector3d stage_setpoint;
  std::array<double, kNumDrives> motor{}, velocity{}, link{};
  std::size_t applied = 0;
};

// The simulated arm and stage, enabled and then run along the ramps under a fault schedule.
class Rig {
 public:
  explicit Rig(std::vector<FaultEvent> events)
      : arm_(Robot(), Options()), stage_(Robot().arms.front().stage), schedule_(std::move(events)) {
    // Bring every drive to OperationEnabled, holding where it stands (before execution starts).
    for (int d = 0; d < kNumDrives; ++d) command_.drives[d].target_position = Counts(d, kStart[d]);
    for (int cycle = 0; cycle < 10; ++cycle) {
      EXPECT_EQ(arm_.Exchange(command_, &feedback_), BusStatus::kOk);
      for (int d = 0; d < kNumDrives; ++d) {
        command_.drives[d].controlword = ControlwordTowardOperationEnabled(
            StateFromStatusword(feedback_.drives[d].statusword), false);
      }
    }
    for (int d = 0; d < kNumDrives; ++d) {
      EXPECT_EQ(StateFromStatusword(feedback_.drives[d].statusword),
                Cia402State::kOperationEnabled);
    }
    stage_start_ = Robot().arms.front().stage.home;
  }

  // Runs `cycles` cycles of execution; cycle k starts at t = k ms.
  std::vector<Sample> Run(int cycles) {
    std::vector<Sample> samples(cycles);
    const double period = arm_.cycle_period();
    for (int k = 0; k < cycles; ++k) {
      const double t = k * period;
      schedule_.Apply(t, &arm_, &stage_);
      Sample& s = samples[k];
      s.applied = schedule_.num_applied();
      for (int d = 0; d < kNumDrives; ++d) {
        command_.drives[d].target_position = Counts(d, kStart[d] + kSpeed[d] * t);
      }
      StageCommand stage_command;
      stage_command.setpoint = stage_start_ + Eigen::Vector3d(kStageSpeed * t, 0.0, 0.0);
      s.command = command_;
      s.stage_setpoint = stage_command.setpoint;
      s.status = arm_.Exchange(command_, &feedback_);
      s.feedback = feedback_;
      s.stage_status = stage_.Exchange(stage_command, &stage_feedback_);
      s.stage_feedback = stage_feedback_;
      for (int d = 0; d < kNumDrives; ++d) {
        s.motor[d] = arm_.motor_position(d);
        s.velocity[d] = arm_.motor_velocity(d);
        s.link[d] = arm_.link_position(d);
      }
    }
    return samples;
  }

  std::int32_t Counts(int d, double value) const {
    return static_cast<std::int32_t>(arm_.encoders().ToCounts(d, value));
  }
  const SimulatedArm& arm() const { return arm_; }

 private:
  static SimulatedArmOptions Options() {
    SimulatedArmOptions o;
    o.seed = 3;
    o.initial_position = kStart;
    return o;
  }

  SimulatedArm arm_;
  SimulatedStage stage_;
  FaultSchedule schedule_;
  ArmDriveCommand command_;
  ArmDriveFeedback feedback_;
  StageFeedback stage_feedback_;
  Eigen::Vector3d stage_start_;
};

bool SameInputs(const JointDriveFeedback& a, const JointDriveFeedback& b) {
  return a.position_actual == b.position_actual && a.statusword == b.statusword &&
         a.error_code == b.error_code && a.heartbeat == b.heartbeat;
}

// What a healthy drive shows from one cycle to the next: its heartbeat one up, OperationEnabled
// and following, its reading within the ramp's lag of the command (a critically damped loop
// trails a ramp by 2ζ/ω_n·v; the bound is generous: 40 ms of motion plus a few counts).
void ExpectHealthy(const Sample& before, const Sample& now, int d, const SimulatedArm& arm) {
  const JointDriveFeedback& f = now.feedback.drives[d];
  EXPECT_EQ(static_cast<std::uint16_t>(f.heartbeat - before.feedback.drives[d].heartbeat), 1)
      << DriveName(d);
  EXPECT_EQ(StateFromStatusword(f.statusword), Cia402State::kOperationEnabled) << DriveName(d);
  EXPECT_EQ(f.error_code, 0) << DriveName(d);
  const double lag_counts = 0.04 * kSpeed[d] / arm.encoders().resolution(d) + 5;
  EXPECT_LE(std::abs(now.command.drives[d].target_position - f.position_actual), lag_counts)
      << DriveName(d);
}

// Before the fault: every cycle ok, every drive healthy, the stage moving, nothing applied.
void ExpectNothingBefore(const std::vector<Sample>& s, const SimulatedArm& arm) {
  for (int k = 1; k < kFirstFaultCycle; ++k) {
    SCOPED_TRACE(::testing::Message() << "cycle " << k);
    ASSERT_EQ(s[k].applied, 0u);
    ASSERT_EQ(s[k].status, BusStatus::kOk);
    ASSERT_EQ(s[k].stage_status, BusStatus::kOk);
    EXPECT_NE(s[k].stage_feedback.state, StageState::kFault);
    EXPECT_NEAR(s[k].feedback.time - s[k - 1].feedback.time, arm.cycle_period(), 1e-12);
    for (int d = 0; d < kNumDrives; ++d) ExpectHealthy(s[k - 1], s[k], d, arm);
  }
  EXPECT_EQ(s[kFirstFaultCycle].applied, 1u);
}

TEST(FaultInjection, DriveLossStopsTheWorkingCounterFreezesTheInputsAndTheMotorCoasts) {
  Rig rig({{.kind = FaultEventKind::kDriveLoss,
            .target = kDriveTheta2,
            .t = kFaultTime,
            .magnitude = std::nullopt}});
  const std::vector<Sample> s = rig.Run(kCycles);
  ExpectNothingBefore(s, rig.arm());
  const Sample& last_good = s[kFirstFaultCycle - 1];
  const double v0 = last_good.velocity[kDriveTheta2];
  ASSERT_GT(v0, 0.9 * kSpeed[kDriveTheta2]);  // it was following the ramp
  // Coasting against friction at a constant deceleration: rest after v0/a, v0²/(2a) further.
  const double a = 0.1 * rig.arm().peak_acceleration(kDriveTheta2);  // the default ratio
  const double dt = rig.arm().cycle_period() / 20;                   // the integration step
  const int rest_cycle = kFirstFaultCycle + static_cast<int>(std::ceil(v0 / a / 1e-3));
  for (int k = kFirstFaultCycle; k < kCycles; ++k) {
    SCOPED_TRACE(::testing::Message() << "cycle " << k);
    EXPECT_EQ(s[k].status, BusStatus::kWorkingCounterMismatch);
    // The master's image of the lost drive keeps what it last sent; the others stay fresh.
    EXPECT_TRUE(
        SameInputs(s[k].feedback.drives[kDriveTheta2], last_good.feedback.drives[kDriveTheta2]));
    for (int d = 0; d < kNumDrives; ++d) {
      if (d != kDriveTheta2) ExpectHealthy(s[k - 1], s[k], d, rig.arm());
    }
    // Not driven any more: never faster than before, and slower by a·t.
    const double elapsed = (k - kFirstFaultCycle + 1) * 1e-3;
    EXPECT_LE(s[k].velocity[kDriveTheta2], std::max(0.0, v0 - a * elapsed) + a * dt + 1e-12);
    EXPECT_GE(s[k].velocity[kDriveTheta2], 0.0);
    if (k > rest_cycle) {
      EXPECT_EQ(s[k].velocity[kDriveTheta2], 0.0);
      EXPECT_EQ(s[k].motor[kDriveTheta2], s[k - 1].motor[kDriveTheta2]);
    }
  }
  const double coast = s.back().motor[kDriveTheta2] - last_good.motor[kDriveTheta2];
  EXPECT_NEAR(coast, v0 * v0 / (2 * a), 2 * v0 * dt);
  // Meanwhile the command went on.
  EXPECT_GT(kSpeed[kDriveTheta2] * (kCycles - kFirstFaultCycle) * 1e-3, 10 * coast);
}

TEST(FaultInjection, HeartbeatStopFreezesOnlyTheCounter) {
  Rig rig({{.kind = FaultEventKind::kHeartbeatStop,
            .target = kDriveTheta1,
            .t = kFaultTime,
            .magnitude = std::nullopt}});
  const std::vector<Sample> s = rig.Run(kCycles);
  ExpectNothingBefore(s, rig.arm());
  const std::uint16_t frozen = s[kFirstFaultCycle - 1].feedback.drives[kDriveTheta1].heartbeat;
  for (int k = kFirstFaultCycle; k < kCycles; ++k) {
    SCOPED_TRACE(::testing::Message() << "cycle " << k);
    EXPECT_EQ(s[k].status, BusStatus::kOk);
    const JointDriveFeedback& f = s[k].feedback.drives[kDriveTheta1];
    EXPECT_EQ(f.heartbeat, frozen);
    // The rest of its inputs stay fresh: 20°/s is 3.7 counts a cycle.
    EXPECT_GT(f.position_actual, s[k - 1].feedback.drives[kDriveTheta1].position_actual);
    EXPECT_EQ(StateFromStatusword(f.statusword), Cia402State::kOperationEnabled);
    for (int d = 0; d < kNumDrives; ++d) {
      if (d != kDriveTheta1) ExpectHealthy(s[k - 1], s[k], d, rig.arm());
    }
  }
}

TEST(FaultInjection, StaleDataRepeatsTheInputsWhileTheMotorMoves) {
  Rig rig({{.kind = FaultEventKind::kStaleData,
            .target = kDriveD3,
            .t = kFaultTime,
            .magnitude = std::nullopt}});
  const std::vector<Sample> s = rig.Run(kCycles);
  ExpectNothingBefore(s, rig.arm());
  const Sample& last_good = s[kFirstFaultCycle - 1];
  for (int k = kFirstFaultCycle; k < kCycles; ++k) {
    SCOPED_TRACE(::testing::Message() << "cycle " << k);
    EXPECT_EQ(s[k].status, BusStatus::kOk);
    EXPECT_TRUE(SameInputs(s[k].feedback.drives[kDriveD3], last_good.feedback.drives[kDriveD3]));
    for (int d = 0; d < kNumDrives; ++d) {
      if (d != kDriveD3) ExpectHealthy(s[k - 1], s[k], d, rig.arm());
    }
  }
  // The rail kept moving with the command (2 mm/s for 119 ms), unseen.
  const double moved = s.back().link[kDriveD3] - last_good.link[kDriveD3];
  EXPECT_NEAR(moved, kSpeed[kDriveD3] * (kCycles - kFirstFaultCycle) * 1e-3, 5e-6);
}

// The reading minus what an ideal encoder reads at the joint's true position [count].
std::int64_t ReadingOffset(const Sample& s, int d, const SimulatedArm& arm) {
  const double truth = d == kDriveD3 ? s.link[d] : s.motor[d];  // d3 reads the rail
  return s.feedback.drives[d].position_actual - arm.encoders().ToCounts(d, truth);
}

TEST(FaultInjection, EncoderJumpOffsetsTheReadingByItsCounts) {
  struct Case {
    int drive;
    std::optional<double> magnitude;
    std::int64_t counts;  // from the robot file's printed resolutions
  };
  const std::vector<Case> cases = {
      {kDriveD3, 0.05e-3, 196},           // 0.05 mm / 0.255 µm = 196.1
      {kDriveTheta1, std::nullopt, 500},  // the default
      {kDriveTheta2, -1.0 * kDeg, -185},  // -1° / 0.0054° = -185.2
      {kDriveTheta4, -0.01 * kDeg, -1},   // below half a count (0.023°): still one count
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(DriveName(c.drive));
    Rig rig({{.kind = FaultEventKind::kEncoderJump,
              .target = c.drive,
              .t = kFaultTime,
              .magnitude = c.magnitude}});
    const std::vector<Sample> s = rig.Run(kCycles);
    ExpectNothingBefore(s, rig.arm());
    for (int k = 0; k < kCycles; ++k) {
      ASSERT_EQ(ReadingOffset(s[k], c.drive, rig.arm()), k < kFirstFaultCycle ? 0 : c.counts)
          << "cycle " << k;
      if (k >= kFirstFaultCycle) {
        EXPECT_EQ(s[k].status, BusStatus::kOk);
        // The heartbeat goes on: only the reading is wrong.
        EXPECT_EQ(static_cast<std::uint16_t>(s[k].feedback.drives[c.drive].heartbeat -
                                             s[k - 1].feedback.drives[c.drive].heartbeat),
                  1);
      }
    }
    // The joint itself stays on its ramp (the drive's loop does not see the jump).
    const double lag = 0.04 * kSpeed[c.drive];
    const double t_end = (kCycles - 1) * 1e-3;
    EXPECT_NEAR(s.back().motor[c.drive], kStart[c.drive] + kSpeed[c.drive] * t_end, lag);
  }
}

TEST(FaultInjection, TrackingErrorJamsTheJointWhereItIs) {
  Rig rig({{.kind = FaultEventKind::kTrackingError,
            .target = kDriveTheta1,
            .t = kFaultTime,
            .magnitude = std::nullopt}});
  const std::vector<Sample> s = rig.Run(kCycles);
  ExpectNothingBefore(s, rig.arm());
  const Sample& last_good = s[kFirstFaultCycle - 1];
  const auto divergence = [&](const Sample& x) {
    return x.command.drives[kDriveTheta1].target_position -
           x.feedback.drives[kDriveTheta1].position_actual;
  };
  for (int k = kFirstFaultCycle; k < kCycles; ++k) {
    SCOPED_TRACE(::testing::Message() << "cycle " << k);
    EXPECT_EQ(s[k].status, BusStatus::kOk);
    const JointDriveFeedback& f = s[k].feedback.drives[kDriveTheta1];
    EXPECT_EQ(f.position_actual, last_good.feedback.drives[kDriveTheta1].position_actual);
    EXPECT_EQ(s[k].motor[kDriveTheta1], last_good.motor[kDriveTheta1]);
    EXPECT_EQ(StateFromStatusword(f.statusword), Cia402State::kOperationEnabled);
    EXPECT_EQ(
        static_cast<std::uint16_t>(f.heartbeat - s[k - 1].feedback.drives[kDriveTheta1].heartbeat),
        1);
    // The divergence grows by exactly what the command moved on.
    EXPECT_EQ(divergence(s[k]) - divergence(last_good),
              s[k].command.drives[kDriveTheta1].target_position -
                  last_good.command.drives[kDriveTheta1].target_position);
  }
  // 119 ms of 20°/s: 2.4°, some 440 counts.
  EXPECT_GT(divergence(s.back()), 400);
}

TEST(FaultInjection, StageFaultStopsTheStageAndReportsIt) {
  Rig rig({{.kind = FaultEventKind::kStageFault,
            .target = FaultEvent::kStageTarget,
            .t = kFaultTime,
            .magnitude = std::nullopt}});
  const std::vector<Sample> s = rig.Run(kCycles);
  ExpectNothingBefore(s, rig.arm());
  const Sample& last_good = s[kFirstFaultCycle - 1];
  // It was following its setpoint (1 µm a cycle).
  EXPECT_NEAR(last_good.stage_feedback.position.x() - s[100].stage_feedback.position.x(),
              kStageSpeed * (kFirstFaultCycle - 1 - 100) * 1e-3, 1e-9);
  for (int k = kFirstFaultCycle; k < kCycles; ++k) {
    SCOPED_TRACE(::testing::Message() << "cycle " << k);
    EXPECT_EQ(s[k].stage_status, BusStatus::kOk);
    EXPECT_EQ(s[k].stage_feedback.state, StageState::kFault);
    EXPECT_EQ(s[k].stage_feedback.position, last_good.stage_feedback.position);
    EXPECT_EQ(s[k].status, BusStatus::kOk);  // the arm is not affected
  }
  EXPECT_GT(s.back().stage_setpoint.x() - last_good.stage_feedback.position.x(), 0.1e-3);
}

TEST(FaultInjection, LatencySpikeTimesOutForItsDurationThenRecovers) {
  for (const std::optional<double> duration :
       {std::optional<double>(8e-3), std::optional<double>()}) {
    const int cycles = duration ? 8 : 5;  // 8 ms; the default 5 ms
    SCOPED_TRACE(::testing::Message() << cycles << " cycles");
    Rig rig({{.kind = FaultEventKind::kLatencySpike,
              .target = FaultEvent::kBusTarget,
              .t = kFaultTime,
              .magnitude = duration}});
    const std::vector<Sample> s = rig.Run(kCycles);
    ExpectNothingBefore(s, rig.arm());
    const Sample& last_good = s[kFirstFaultCycle - 1];
    const int recovered = kFirstFaultCycle + cycles;
    for (int k = kFirstFaultCycle; k < recovered; ++k) {
      SCOPED_TRACE(::testing::Message() << "cycle " << k);
      EXPECT_EQ(s[k].status, BusStatus::kTimeout);
      EXPECT_EQ(s[k].stage_status, BusStatus::kTimeout);
      EXPECT_EQ(s[k].feedback.time, last_good.feedback.time);
      for (int d = 0; d < kNumDrives; ++d) {
        EXPECT_TRUE(SameInputs(s[k].feedback.drives[d], last_good.feedback.drives[d]));
      }
      EXPECT_EQ(s[k].stage_feedback.position, last_good.stage_feedback.position);
      EXPECT_EQ(s[k].stage_feedback.time, last_good.stage_feedback.time);
    }
    // Then fresh again: the drives processed every frame meanwhile (the delay was on the way
    // back), so each heartbeat is up by the cycles since the last good one.
    for (int k = recovered; k < kCycles; ++k) {
      SCOPED_TRACE(::testing::Message() << "cycle " << k);
      EXPECT_EQ(s[k].status, BusStatus::kOk);
      EXPECT_EQ(s[k].stage_status, BusStatus::kOk);
      EXPECT_NEAR(s[k].feedback.time, last_good.feedback.time + (k - kFirstFaultCycle + 1) * 1e-3,
                  1e-12);
      for (int d = 0; d < kNumDrives; ++d) {
        if (k > recovered) ExpectHealthy(s[k - 1], s[k], d, rig.arm());
      }
    }
    for (int d = 0; d < kNumDrives; ++d) {
      EXPECT_EQ(static_cast<std::uint16_t>(s[recovered].feedback.drives[d].heartbeat -
                                           last_good.feedback.drives[d].heartbeat),
                cycles + 1);
    }
  }
}

TEST(FaultSchedule, AppliesEachEventOnceInTimeOrder) {
  // Given out of order; two at the same time keep their order.
  FaultSchedule schedule({
      {.kind = FaultEventKind::kEncoderJump,
       .target = kDriveD3,
       .t = 0.003,
       .magnitude = std::nullopt},
      {.kind = FaultEventKind::kHeartbeatStop,
       .target = kDriveTheta1,
       .t = 0.001,
       .magnitude = std::nullopt},
      {.kind = FaultEventKind::kStageFault,
       .target = FaultEvent::kStageTarget,
       .t = 0.001,
       .magnitude = std::nullopt},
  });
  ASSERT_EQ(schedule.events().size(), 3u);
  EXPECT_EQ(schedule.events()[0].kind, FaultEventKind::kHeartbeatStop);
  EXPECT_EQ(schedule.events()[1].kind, FaultEventKind::kStageFault);
  EXPECT_EQ(schedule.events()[2].kind, FaultEventKind::kEncoderJump);
  SimulatedArm arm(Robot());
  SimulatedStage stage(Robot().arms.front().stage);
  schedule.Apply(0.0, &arm, &stage);
  EXPECT_EQ(schedule.num_applied(), 0u);
  schedule.Apply(0.002, &arm, &stage);
  EXPECT_EQ(schedule.num_applied(), 2u);
  EXPECT_TRUE(stage.fault());
  for (int i = 0; i < 3; ++i) schedule.Apply(0.01, &arm, &stage);  // and again: no second jump
  EXPECT_EQ(schedule.num_applied(), 3u);
  EXPECT_EQ(arm.encoder_jump(kDriveD3), FaultEvent::kDefaultEncoderJumpCounts);
  // Without a stage, a stage fault is passed over.
  FaultSchedule no_stage({{.kind = FaultEventKind::kStageFault,
                           .target = FaultEvent::kStageTarget,
                           .t = 0.0,
                           .magnitude = std::nullopt}});
  no_stage.Apply(1.0, &arm, nullptr);
  EXPECT_EQ(no_stage.num_applied(), 1u);
}

TEST(FaultSchedule, RejectsAnEventThatDoesNotFit) {
  const auto message = [](const FaultEvent& e) -> std::string {
    try {
      FaultSchedule schedule(
          {{.kind = FaultEventKind::kDriveLoss, .target = 0, .t = 0.0, .magnitude = std::nullopt},
           e});
    } catch (const std::invalid_argument& error) {
      return error.what();
    }
    return "accepted";
  };
  const auto expect = [&](const FaultEvent& e, const std::string& pattern) {
    const std::string m = message(e);
    EXPECT_TRUE(std::regex_search(m, std::regex(pattern))) << m;
  };
  expect({.kind = FaultEventKind::kDriveLoss, .target = 5, .t = 0.0, .magnitude = std::nullopt},
         R"(^fault 1 \(drive_loss on target 5\): expected a joint drive 0 to 4)");
  expect({.kind = FaultEventKind::kEncoderJump,
          .target = FaultEvent::kStageTarget,
          .t = 0.0,
          .magnitude = std::nullopt},
         R"(encoder_jump on stage\): expected a joint drive)");
  expect({.kind = FaultEventKind::kStageFault,
          .target = kDriveD3,
          .t = 0.0,
          .magnitude = std::nullopt},
         R"(stage_fault on d3\): expected the stage)");
  expect({.kind = FaultEventKind::kLatencySpike,
          .target = FaultEvent::kStageTarget,
          .t = 0.0,
          .magnitude = std::nullopt},
         R"(latency_spike on stage\): expected the bus)");
  expect({.kind = FaultEventKind::kDriveLoss, .target = 0, .t = -1.0, .magnitude = std::nullopt},
         R"(time -1 s)");
  expect({.kind = FaultEventKind::kDriveLoss,
          .target = 0,
          .t = std::nan(""),
          .magnitude = std::nullopt},
         R"(time nan s)");
  expect({.kind = FaultEventKind::kDriveLoss, .target = 0, .t = 1.0, .magnitude = 1.0},
         R"(takes no magnitude)");
  expect({.kind = FaultEventKind::kEncoderJump, .target = 0, .t = 1.0, .magnitude = 0.0},
         R"(jump 0, expected nonzero)");
  expect({.kind = FaultEventKind::kLatencySpike,
          .target = FaultEvent::kBusTarget,
          .t = 1.0,
          .magnitude = -1e-3},
         R"(duration -0.001 s, expected more than 0 s)");
}

TEST(FaultSchedule, KindsAreNamedAsInTheTaskFile) {
  // The engine converts the task file's FaultKind by value: the same names in the same order.
  const std::vector<std::string> names = {"drive_loss",   "heartbeat_stop", "stale_data",
                                          "encoder_jump", "tracking_error", "stage_fault",
                                          "latency_spike"};
  for (std::size_t i = 0; i < names.size(); ++i) {
    EXPECT_EQ(ToString(static_cast<FaultEventKind>(i)), names[i]);
  }
  EXPECT_EQ(FaultEvent::kStageTarget, -1);
  EXPECT_EQ(FaultEvent::kBusTarget, -2);
}

TEST(SimulatedArm, ADriveWhosePowerReturnsStartsAgainAsAtPowerUp) {
  SimulatedArm arm(Robot());
  ArmDriveCommand command;
  ArmDriveFeedback feedback;
  for (int i = 0; i < 5; ++i) ASSERT_EQ(arm.Exchange(command, &feedback), BusStatus::kOk);
  arm.SetDriveLost(kDriveD5, true);
  EXPECT_EQ(arm.Exchange(command, &feedback), BusStatus::kWorkingCounterMismatch);
  EXPECT_EQ(feedback.drives[kDriveD5].heartbeat, 5);
  arm.SetDriveLost(kDriveD5, false);
  EXPECT_EQ(arm.Exchange(command, &feedback), BusStatus::kOk);
  EXPECT_EQ(feedback.drives[kDriveD5].heartbeat, 1);  // counting again from power up
  EXPECT_EQ(StateFromStatusword(feedback.drives[kDriveD5].statusword),
            Cia402State::kSwitchOnDisabled);
}

}  // namespace
}  // namespace sclera
