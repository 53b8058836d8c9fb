#include "hw/simulated_arm.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <set>
#include <stdexcept>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "hw/cycle_pacer.h"
#include "hw/identification.h"
#include "hw/step_response.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

using ::testing::HasSubstr;
constexpr double kDeg = std::numbers::pi / 180.0;

const RobotDescription& Robot() {
  static const RobotDescription robot = LoadRobotDescription(test::Iriss2RobotFile());
  return robot;
}

// A minimal master on the simulated bus: it brings the drives up through CiA 402 and sends
// targets in joint units.
class Master {
 public:
  explicit Master(SimulatedArm* arm) : arm_(arm) {
    for (int d = 0; d < kNumDrives; ++d) {
      command.drives[d].target_position = Counts(d, arm->motor_position(d));
    }
  }

  void Cycle() { ASSERT_EQ(arm_->Exchange(command, &feedback), BusStatus::kOk); }
  void Run(double seconds) {
    for (long i = 0; i < std::lround(seconds / arm_->cycle_period()); ++i) Cycle();
  }
  void EnableAll() {
    for (int cycle = 0; cycle < 10; ++cycle) {
      Cycle();
      for (int d = 0; d < kNumDrives; ++d) {
        command.drives[d].controlword = ControlwordTowardOperationEnabled(State(d), false);
      }
    }
    for (int d = 0; d < kNumDrives; ++d) ASSERT_EQ(State(d), Cia402State::kOperationEnabled);
  }
  Cia402State State(int d) const { return StateFromStatusword(feedback.drives[d].statusword); }
  std::int32_t Counts(int d, double value) const {
    return static_cast<std::int32_t>(arm_->encoders().ToCounts(d, value));
  }
  void SetTarget(int d, double value) { command.drives[d].target_position = Counts(d, value); }
  double Reading(int d) const {
    return arm_->encoders().FromCounts(d, feedback.drives[d].position_actual);
  }

  ArmDriveCommand command;
  ArmDriveFeedback feedback;

 private:
  SimulatedArm* arm_;
};

SimulatedArmOptions StartAt(double theta1, double theta2, double d3, std::uint64_t seed = 1) {
  SimulatedArmOptions o;
  o.seed = seed;
  o.initial_position = {theta1, theta2, d3, 0.0, 0.0};
  return o;
}

// The paper's bandwidth table (θ1 37.5 Hz, θ2 18 Hz, d3 13 Hz), measured through the same
// identification the paper used, on steps small enough to stay linear.
TEST(SimulatedArm, IdentifiedBandwidthsMatchThePaper) {
  struct Case {
    int drive;
    double amplitude;
    double paper_hz;
  };
  for (const Case& c : {Case{kDriveTheta1, 0.1 * kDeg, 37.5}, Case{kDriveTheta2, 0.1 * kDeg, 18.0},
                        Case{kDriveD3, 0.1e-3, 13.0}}) {
    for (std::uint64_t seed = 1; seed <= 5; ++seed) {  // the bus jitter moves the samples
      StepResponseOptions o;
      o.drive = c.drive;
      o.amplitude = c.amplitude;
      o.duration = 1.0;
      o.arm.seed = seed;
      const StepResponse step = RunStepResponse(Robot(), o);
      EXPECT_EQ(step.saturation.speed_limited, 0) << DriveName(c.drive);
      EXPECT_EQ(step.saturation.acceleration_limited, 0) << DriveName(c.drive);
      const BandwidthIdentification id =
          IdentifyBandwidth(step.command, step.measured, step.sample_rate);
      ASSERT_TRUE(id.found);
      EXPECT_NEAR(id.bandwidth, c.paper_hz, 0.10 * c.paper_hz) << DriveName(c.drive) << seed;
      EXPECT_NEAR(id.dc_gain, 1.0, 0.02) << DriveName(c.drive);
      // "No vibration mode is observed": no resonance peak above the DC gain.
      EXPECT_LT(id.peak_gain_db, 0.5) << DriveName(c.drive);
      std::printf("%s seed %d: identified %.2f Hz (paper %.1f Hz), peak %.3f dB, dc gain %.4f\n",
                  std::string(DriveName(c.drive)).c_str(), static_cast<int>(seed), id.bandwidth,
                  c.paper_hz, id.peak_gain_db, id.dc_gain);
    }
  }
}

TEST(SimulatedArm, ToolRollTakesTheSlowestPrintedBandwidth) {
  StepResponseOptions o;
  o.drive = kDriveTheta4;
  o.amplitude = 0.5 * kDeg;  // 22 counts of 0.023°
  const StepResponse step = RunStepResponse(Robot(), o);
  const BandwidthIdentification id =
      IdentifyBandwidth(step.command, step.measured, step.sample_rate);
  EXPECT_NEAR(id.bandwidth, 13.0, 1.3);
}

TEST(SimulatedArm, EncoderReadingsAreOnTheCountGrid) {
  SimulatedArm arm(Robot(), StartAt(-20 * kDeg, 5 * kDeg, 3e-3));
  Master m(&arm);
  m.EnableAll();
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> jump(-0.3, 0.3);
  for (int i = 0; i < 40; ++i) {
    m.SetTarget(kDriveTheta1, (-20 + jump(rng)) * kDeg);
    m.SetTarget(kDriveTheta2, (5 + jump(rng)) * kDeg);
    m.SetTarget(kDriveD3, 3e-3 + jump(rng) * 1e-3);
    for (int k = 0; k < 25; ++k) {
      m.Cycle();
      for (int d : {kDriveTheta1, kDriveTheta2, kDriveD3}) {
        // The reading is the nearest count to where the encoder's side of the joint is.
        const double truth = d == kDriveD3 ? arm.link_position(d) : arm.motor_position(d);
        const double resolution = Robot().joints[d].resolution;
        ASSERT_LE(std::abs(m.Reading(d) - truth), 0.5 * resolution * (1 + 1e-9));
        const double grid = m.Reading(d) / resolution;
        ASSERT_NEAR(grid, std::round(grid), 1e-6);
      }
    }
  }
  // At rest the readings hold still: quantization, no noise.
  m.Run(0.5);
  const ArmDriveFeedback settled = m.feedback;
  for (int k = 0; k < 100; ++k) {
    m.Cycle();
    for (int d = 0; d < kNumDrives; ++d) {
      ASSERT_EQ(m.feedback.drives[d].position_actual, settled.drives[d].position_actual);
    }
  }
}

// Paper: "a 1 µm backlash at the measuring location at the link, which is equivalent to
// 0.2 µm at the tooltip". The link stays put on reversal until the motor has crossed the play.
TEST(SimulatedArm, BacklashIsADeadBandOnReversal) {
  const double start = -7.5e-3;
  SimulatedArm arm(Robot(), StartAt(-35 * kDeg, 0.0, start));
  Master m(&arm);
  m.EnableAll();

  // d3: up 40 counts, then back one count at a time, each settled.
  const double res = Robot().joints[kD3].resolution;
  const std::int32_t top = m.Counts(kDriveD3, start) + 40;
  m.command.drives[kDriveD3].target_position = top;
  m.Run(0.3);
  const double link_top = arm.link_position(kDriveD3);
  const std::int32_t reading_top = m.feedback.drives[kDriveD3].position_actual;
  double link = link_top;
  std::int32_t reading = reading_top;
  const double play = Robot().backlash_at_link;  // 1 µm, on the rail
  for (int n = 1; n <= 12; ++n) {
    m.command.drives[kDriveD3].target_position = top - n;
    m.Run(0.3);
    link = arm.link_position(kDriveD3);
    reading = m.feedback.drives[kDriveD3].position_actual;
    if (n * res < play) {
      EXPECT_NEAR(link, link_top, 1e-12) << n << " counts back: the link must not move yet";
    }
  }
  // After reversing by 12 counts (3.06 µm) the link moved by 3.06 µm − play.
  EXPECT_NEAR(12 * res - (link_top - link), play, 0.01 * play);
  // The rail sensor shows the same dead band, within its count.
  EXPECT_NEAR((12 - (reading_top - reading)) * res, play, res);

  // θ1: its angular play moves a tip at the 10 mm reference depth by backlash_at_tip.
  const double res1 = Robot().joints[kTheta1].resolution;
  const std::int32_t up = m.Counts(kDriveTheta1, -35 * kDeg) + 20;
  m.command.drives[kDriveTheta1].target_position = up;
  m.Run(0.2);
  const double link1_top = arm.link_position(kDriveTheta1);
  m.command.drives[kDriveTheta1].target_position = up - 1;
  m.Run(0.2);
  const double dead_band = res1 - (link1_top - arm.link_position(kDriveTheta1));
  EXPECT_NEAR(dead_band * 10e-3, Robot().backlash_at_tip, 0.01 * Robot().backlash_at_tip);
  // … which is backlash_at_link at a 50 mm link radius.
  EXPECT_NEAR(dead_band * 50e-3, Robot().backlash_at_link, 0.01 * Robot().backlash_at_link);
}

TEST(SimulatedArm, SpeedLimitHoldsOnALargeStep) {
  struct Case {
    int drive;
    double start, step;
  };
  for (const Case& c : {Case{kDriveTheta1, -35 * kDeg, 10 * kDeg}, Case{kDriveD3, -7.5e-3, 5e-3}}) {
    SimulatedArm arm(Robot(), StartAt(c.drive == kDriveTheta1 ? c.start : -35 * kDeg, 0.0,
                                      c.drive == kDriveD3 ? c.start : 0.0));
    Master m(&arm);
    m.EnableAll();
    m.SetTarget(c.drive, c.start + c.step);
    const double v_max = Robot().joints[c.drive].max_speed;  // 30 deg/s, 15.36 mm/s
    const double res = Robot().joints[c.drive].resolution;
    double peak = 0.0;
    std::vector<double> readings;
    for (int i = 0; i < 1000; ++i) {
      m.Cycle();
      peak = std::max(peak, std::abs(arm.motor_velocity(c.drive)));
      readings.push_back(m.Reading(c.drive));
    }
    EXPECT_LE(peak, v_max * (1 + 1e-12)) << DriveName(c.drive);
    EXPECT_GE(peak, 0.999 * v_max) << DriveName(c.drive);  // the step does reach the limit
    // The encoders agree: over 10 ms no more than v_max · 10 ms, within a count.
    for (std::size_t i = 10; i < readings.size(); ++i) {
      ASSERT_LE(std::abs(readings[i] - readings[i - 10]), v_max * 10e-3 + res * (1 + 1e-9));
    }
    // It arrives (d3's rail reading lags the motor by half the play).
    EXPECT_NEAR(readings.back(), c.start + c.step, res + 0.5 * arm.backlash(c.drive));
  }
}

TEST(SimulatedArm, AccelerationStaysWithinThePeak) {
  SimulatedArm arm(Robot(), StartAt(-35 * kDeg, 0.0, -7.5e-3));
  Master m(&arm);
  m.EnableAll();
  const double a_max = SimulatedArmOptions{}.peak_acceleration[kDriveD3];
  double previous = 0.0, largest = 0.0;
  for (int i = 0; i < 600; ++i) {
    // Out, then back while still moving out: the reversal asks for the most.
    m.SetTarget(kDriveD3, i < 150 ? -2.5e-3 : -7.5e-3);
    m.Cycle();
    const double v = arm.motor_velocity(kDriveD3);
    largest = std::max(largest, std::abs(v - previous) / 1e-3);
    previous = v;
  }
  EXPECT_LE(largest, a_max * (1 + 1e-9));
  EXPECT_GE(largest, 0.99 * a_max);
  EXPECT_GT(arm.saturation(kDriveD3).acceleration_limited, 0);
}

// The time a step takes to show: x(τ)/A = 1 − (1 + ω_n τ)e^(−ω_n τ) for the critically damped
// loop whose −3 dB frequency is θ1's 37.5 Hz; what remains of the 1 ms cycle is the delay.
double InferredDelay(double fraction_moved) {
  const double wn = 2.0 * std::numbers::pi * 37.5 / std::sqrt(std::sqrt(2.0) - 1.0);
  double lo = 0.0, hi = 20.0;
  for (int i = 0; i < 100; ++i) {
    const double u = 0.5 * (lo + hi);
    (1.0 - (1.0 + u) * std::exp(-u) < fraction_moved ? lo : hi) = u;
  }
  return 1e-3 - 0.5 * (lo + hi) / wn;
}

TEST(SimulatedArm, LatencyStaysBelowTheBound) {
  const double bound = Robot().bus_latency_max;  // "latency less than 1 ms"
  SimulatedArm arm(Robot(), StartAt(-35 * kDeg, 0.0, 0.0, 11));
  Master m(&arm);
  m.EnableAll();
  std::set<double> seen;
  double lowest = 1.0, highest = 0.0;
  for (int i = 0; i < 20000; ++i) {
    m.Cycle();
    ASSERT_LT(arm.last_latency(), bound);
    lowest = std::min(lowest, arm.last_latency());
    highest = std::max(highest, arm.last_latency());
    seen.insert(arm.last_latency());
  }
  EXPECT_GE(lowest, 0.0);
  EXPECT_GT(highest - lowest, 0.5e-3);  // it jitters
  EXPECT_GT(seen.size(), 5u);

  // The delay is real: a step sent in one cycle has acted for (1 ms − delay) when that cycle's
  // feedback is latched, as the loop's own step response tells.
  for (std::uint64_t seed = 1; seed <= 40; ++seed) {
    SimulatedArm fresh(Robot(), StartAt(-35 * kDeg, 0.0, 0.0, seed));
    Master f(&fresh);
    f.EnableAll();
    f.Run(0.05);
    const double x0 = fresh.motor_position(kDriveTheta1);
    f.command.drives[kDriveTheta1].target_position += 10;
    f.Cycle();
    const double amplitude = 10 * Robot().joints[kTheta1].resolution;
    const double moved = (fresh.motor_position(kDriveTheta1) - x0) / amplitude;
    ASSERT_GT(moved, 0.0) << "the step must act within its own cycle";
    const double delay = InferredDelay(moved);
    EXPECT_NEAR(delay, fresh.last_latency(), 0.06e-3) << seed;
    EXPECT_LT(delay, bound + 0.06e-3) << seed;
  }
}

TEST(SimulatedArm, SameSeedSameRunOtherSeedOtherJitter) {
  auto run = [](std::uint64_t seed) {
    SimulatedArm arm(Robot(), StartAt(-35 * kDeg, 0.0, -7.5e-3, seed));
    Master m(&arm);
    m.EnableAll();
    std::vector<double> trace;
    for (int i = 0; i < 2000; ++i) {
      if (i % 100 == 0) {
        const double s = (i / 100) % 2 == 0 ? 1.0 : -1.0;
        m.SetTarget(kDriveTheta1, (-35 + 0.3 * s) * kDeg);
        m.SetTarget(kDriveTheta2, 0.2 * s * kDeg);
        m.SetTarget(kDriveD3, -7.5e-3 + 0.1e-3 * s);
      }
      m.Cycle();
      trace.push_back(arm.last_latency());
      for (int d = 0; d < kNumDrives; ++d) {
        trace.push_back(m.feedback.drives[d].position_actual);
        trace.push_back(m.feedback.drives[d].statusword);
        trace.push_back(arm.motor_position(d));
      }
    }
    return trace;
  };
  const std::vector<double> a = run(5), b = run(5), c = run(6);
  EXPECT_EQ(a, b);
  const std::size_t stride = 1 + 3 * kNumDrives;
  int latency_differs = 0;
  for (std::size_t i = 0; i < a.size(); i += stride) latency_differs += a[i] != c[i];
  EXPECT_GT(latency_differs, 1500);  // 16 delay values: ~94 % of cycles differ
  EXPECT_NE(a, c);
}

TEST(SimulatedArm, DriveMovesOnlyInOperationEnabled) {
  SimulatedArm arm(Robot(), StartAt(-35 * kDeg, 0.0, 0.0));
  EXPECT_EQ(arm.state(kDriveTheta1), Cia402State::kNotReadyToSwitchOn);
  Master m(&arm);
  m.SetTarget(kDriveTheta1, -30 * kDeg);  // a target far away, sent all along
  m.SetTarget(kDriveD3, 5e-3);
  const std::int32_t reading = m.Counts(kDriveTheta1, -35 * kDeg);
  for (std::uint16_t cw :
       {controlword::kDisableVoltage, controlword::kShutdown, controlword::kSwitchOn}) {
    for (auto& d : m.command.drives) d.controlword = cw;
    m.Run(0.1);
    EXPECT_NE(m.State(kDriveTheta1), Cia402State::kOperationEnabled);
    EXPECT_EQ(m.feedback.drives[kDriveTheta1].position_actual, reading);
    EXPECT_EQ(arm.motor_position(kDriveTheta1), -35 * kDeg);
    EXPECT_EQ(arm.motor_position(kDriveD3), 0.0);
    EXPECT_EQ(m.feedback.drives[kDriveTheta1].statusword & statusword::kDriveFollowsCommandBit, 0);
  }
  EXPECT_EQ(m.State(kDriveTheta1), Cia402State::kSwitchedOn);
  for (auto& d : m.command.drives) d.controlword = controlword::kEnableOperation;
  m.Run(0.5);
  EXPECT_EQ(m.State(kDriveTheta1), Cia402State::kOperationEnabled);
  EXPECT_NE(m.feedback.drives[kDriveTheta1].statusword & statusword::kDriveFollowsCommandBit, 0);
  EXPECT_NEAR(m.Reading(kDriveTheta1), -30 * kDeg, Robot().joints[kTheta1].resolution);
}

// Moves θ1 at its speed limit, for the stop tests.
void MoveAtFullSpeed(Master* m) {
  m->EnableAll();
  m->SetTarget(kDriveTheta1, -20 * kDeg);
  m->Run(0.2);
}

TEST(SimulatedArm, FaultStopsTheDriveUntilReset) {
  SimulatedArm arm(Robot(), StartAt(-35 * kDeg, 0.0, 0.0));
  Master m(&arm);
  MoveAtFullSpeed(&m);
  const double v0 = arm.motor_velocity(kDriveTheta1);
  ASSERT_NEAR(v0, Robot().joints[kTheta1].max_speed, 1e-9);
  const double x0 = arm.motor_position(kDriveTheta1);
  arm.RaiseFault(kDriveTheta1, 0x8611);
  m.Cycle();
  EXPECT_EQ(m.State(kDriveTheta1), Cia402State::kFaultReactionActive);  // still braking
  m.Cycle();
  m.Cycle();
  EXPECT_EQ(m.State(kDriveTheta1), Cia402State::kFault);
  EXPECT_NE(m.feedback.drives[kDriveTheta1].statusword & statusword::kFaultBit, 0);
  EXPECT_EQ(m.feedback.drives[kDriveTheta1].error_code, 0x8611);
  EXPECT_EQ(m.State(kDriveTheta2), Cia402State::kOperationEnabled);  // the others run on
  // It braked at no more than its peak deceleration: within v²/(2a) of where the fault came.
  const double a = SimulatedArmOptions{}.peak_acceleration[kDriveTheta1];
  const double stopped_at = arm.motor_position(kDriveTheta1);
  EXPECT_LE(stopped_at - x0, v0 * v0 / (2 * a) + v0 * 5e-5);
  EXPECT_GE(stopped_at - x0, v0 * v0 / (2 * a) - v0 * 5e-5);
  // Enable operation does nothing in Fault; the drive does not move.
  m.Run(0.1);
  EXPECT_EQ(m.State(kDriveTheta1), Cia402State::kFault);
  EXPECT_EQ(arm.motor_position(kDriveTheta1), stopped_at);
  // Fault reset (bit 7 rising), then the usual sequence.
  m.command.drives[kDriveTheta1].controlword = controlword::kFaultReset;
  m.Cycle();
  m.Cycle();
  EXPECT_EQ(m.State(kDriveTheta1), Cia402State::kSwitchOnDisabled);
  EXPECT_EQ(m.feedback.drives[kDriveTheta1].error_code, 0);
  m.command.drives[kDriveTheta1].target_position = m.feedback.drives[kDriveTheta1].position_actual;
  m.EnableAll();
}

TEST(SimulatedArm, QuickStopBrakesThenDisables) {
  SimulatedArm arm(Robot(), StartAt(-35 * kDeg, 0.0, 0.0));
  Master m(&arm);
  MoveAtFullSpeed(&m);
  m.command.drives[kDriveTheta1].controlword = controlword::kQuickStop;
  m.Cycle();
  EXPECT_EQ(m.State(kDriveTheta1), Cia402State::kQuickStopActive);
  EXPECT_EQ(m.feedback.drives[kDriveTheta1].statusword & statusword::kQuickStopBit, 0);
  m.Run(0.01);
  EXPECT_EQ(arm.motor_velocity(kDriveTheta1), 0.0);
  EXPECT_EQ(m.State(kDriveTheta1), Cia402State::kSwitchOnDisabled);  // option code 2
  const double x = arm.motor_position(kDriveTheta1);
  m.command.drives[kDriveTheta1].controlword = controlword::kEnableOperation;
  m.Run(0.1);  // no shortcut from SwitchOnDisabled
  EXPECT_EQ(m.State(kDriveTheta1), Cia402State::kSwitchOnDisabled);
  EXPECT_EQ(arm.motor_position(kDriveTheta1), x);

  SimulatedArmOptions stay = StartAt(-35 * kDeg, 0.0, 0.0);
  stay.quick_stop_option = QuickStopOption::kStopAndStay;
  SimulatedArm arm2(Robot(), stay);
  Master m2(&arm2);
  MoveAtFullSpeed(&m2);
  m2.command.drives[kDriveTheta1].controlword = controlword::kQuickStop;
  m2.Run(0.01);
  EXPECT_EQ(m2.State(kDriveTheta1), Cia402State::kQuickStopActive);
  EXPECT_EQ(arm2.motor_velocity(kDriveTheta1), 0.0);
  m2.command.drives[kDriveTheta1].target_position =
      m2.feedback.drives[kDriveTheta1].position_actual;
  m2.command.drives[kDriveTheta1].controlword = controlword::kEnableOperation;
  m2.Cycle();
  EXPECT_EQ(m2.State(kDriveTheta1), Cia402State::kOperationEnabled);
}

TEST(SimulatedArm, HeartbeatCountsCyclesAndCanStop) {
  SimulatedArm arm(Robot());
  Master m(&arm);
  m.Cycle();
  std::uint16_t previous = m.feedback.drives[kDriveD3].heartbeat;
  for (int i = 0; i < 70000; ++i) {  // past the 16-bit wrap
    m.Cycle();
    ASSERT_EQ(m.feedback.drives[kDriveD3].heartbeat, static_cast<std::uint16_t>(previous + 1));
    previous = m.feedback.drives[kDriveD3].heartbeat;
  }
  arm.FreezeHeartbeat(kDriveD3, true);
  m.Run(0.01);
  const std::uint16_t frozen = m.feedback.drives[kDriveD3].heartbeat;
  m.Run(0.01);
  EXPECT_EQ(m.feedback.drives[kDriveD3].heartbeat, frozen);
  EXPECT_NE(m.feedback.drives[kDriveTheta1].heartbeat, m.feedback.drives[kDriveD3].heartbeat);
  arm.FreezeHeartbeat(kDriveD3, false);
  m.Cycle();
  EXPECT_EQ(m.feedback.drives[kDriveD3].heartbeat, static_cast<std::uint16_t>(frozen + 1));
}

TEST(SimulatedArm, TargetsBeyondTheJointLimitsAreClipped) {
  SimulatedArm arm(Robot(), StartAt(-1 * kDeg, 0.0, 0.0));
  Master m(&arm);
  m.EnableAll();
  m.SetTarget(kDriveTheta1, 5 * kDeg);  // θ1's range is −70°…0°
  m.Run(0.5);
  EXPECT_NE(m.feedback.drives[kDriveTheta1].statusword & statusword::kInternalLimitActiveBit, 0);
  EXPECT_NEAR(arm.motor_position(kDriveTheta1), 0.0, 1e-9);
  EXPECT_LE(arm.motor_position(kDriveTheta1), 1e-12);
  m.SetTarget(kDriveTheta1, -2 * kDeg);
  m.Cycle();
  EXPECT_EQ(m.feedback.drives[kDriveTheta1].statusword & statusword::kInternalLimitActiveBit, 0);
}

TEST(SimulatedArm, RejectsInconsistentOptions) {
  SimulatedArmOptions o;
  o.internal_rate = 15500;
  try {
    SimulatedArm arm(Robot(), o);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("whole multiple"));
  }
  o.internal_rate = 1000;  // one step per cycle: too coarse for θ1's loop
  try {
    SimulatedArm arm(Robot(), o);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("too low for theta1"));
  }
  RobotDescription robot = Robot();
  robot.joints[kTheta2].bandwidth.reset();
  try {
    SimulatedArm arm(robot);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("joints.theta2.bandwidth"));
  }
}

TEST(StepResponse, RejectsStepsItCannotRun) {
  StepResponseOptions o;
  o.drive = kDriveTheta1;
  o.amplitude = 0.001 * kDeg;  // below one count
  EXPECT_THROW((void)RunStepResponse(Robot(), o), std::invalid_argument);
  o.amplitude = 50 * kDeg;  // −35° + 50° leaves −70°…0°
  EXPECT_THROW((void)RunStepResponse(Robot(), o), std::invalid_argument);
  o.amplitude = 1 * kDeg;
  o.duration = 0.025;  // too little after the step
  EXPECT_THROW((void)RunStepResponse(Robot(), o), std::invalid_argument);
  o.drive = 7;
  EXPECT_THROW((void)RunStepResponse(Robot(), o), std::invalid_argument);
}

TEST(CyclePacer, WaitsForEachBoundary) {
  const auto start = std::chrono::steady_clock::now();
  CyclePacer pacer(2e-3);
  for (int i = 0; i < 20; ++i) (void)pacer.WaitForNextCycle();
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_GE(elapsed, 20 * 2e-3 - 1e-4);
  EXPECT_EQ(pacer.cycles(), 20);
  EXPECT_THROW(CyclePacer(0.0), std::invalid_argument);
}

}  // namespace
}  // namespace sclera
