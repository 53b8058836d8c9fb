#include "hw/simulated_stage.h"

#include <algorithm>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "tests/support/test_data.h"

namespace sclera {
namespace {

const StageDescription& Stage() {
  static const RobotDescription robot = LoadRobotDescription(test::Iriss2RobotFile());
  return robot.arms.front().stage;  // 100 mm travel, precision 1 µm, accuracy 5 µm
}

// Sends `setpoint` until the stage reports it is there; returns its true position.
Eigen::Vector3d MoveTo(SimulatedStage* stage, const Eigen::Vector3d& setpoint) {
  StageCommand command{setpoint};
  StageFeedback feedback;
  for (int i = 0; i < 100000; ++i) {
    EXPECT_EQ(stage->Exchange(command, &feedback), BusStatus::kOk);
    if (feedback.state == StageState::kInPosition) break;
  }
  EXPECT_EQ(feedback.state, StageState::kInPosition);
  EXPECT_EQ(feedback.position, setpoint);  // its own reading says it arrived
  return stage->true_position();
}

TEST(SimulatedStage, ErrorStaysWithinTheAccuracy) {
  // Paper: "the accuracy was less than 5 µm".
  const double accuracy = Stage().accuracy;
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  double largest = 0.0;
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    SimulatedStage stage(Stage(), {.seed = seed, .max_speed = 50e-3});
    for (int i = 0; i < 60; ++i) {
      const Eigen::Vector3d target(u(rng) * 20e-3 + 40e-3, u(rng) * 20e-3 + 40e-3,
                                   u(rng) * 20e-3 + 40e-3);
      const double error = (MoveTo(&stage, target) - target).norm();
      ASSERT_LE(error, accuracy);
      largest = std::max(largest, error);
    }
  }
  // The error is mostly systematic, well above the repeatability.
  EXPECT_GT(largest, 2.0 * Stage().precision);
}

TEST(SimulatedStage, RepeatabilityWithinThePrecision) {
  // Paper: "with a precision of 1 µm": the same setpoint, approached again and again from
  // elsewhere, is reached within 1 µm.
  SimulatedStage stage(Stage(), {.seed = 4, .max_speed = 50e-3});
  const Eigen::Vector3d target(52e-3, 47e-3, 50.5e-3);
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(45e-3, 55e-3);
  std::vector<Eigen::Vector3d> arrivals;
  for (int i = 0; i < 50; ++i) {
    (void)MoveTo(&stage, Eigen::Vector3d(u(rng), u(rng), u(rng)));
    arrivals.push_back(MoveTo(&stage, target));
  }
  double spread = 0.0;
  for (const Eigen::Vector3d& a : arrivals) {
    for (const Eigen::Vector3d& b : arrivals) spread = std::max(spread, (a - b).norm());
  }
  EXPECT_LE(spread, Stage().precision);
  EXPECT_GT(spread, 0.3 * Stage().precision);  // it does scatter
}

TEST(SimulatedStage, SystematicErrorIsFixedPerSeed) {
  SimulatedStage a(Stage(), {.seed = 1}), b(Stage(), {.seed = 1}), c(Stage(), {.seed = 2});
  const Eigen::Vector3d s(30e-3, 60e-3, 45e-3);
  EXPECT_EQ(a.SystematicError(s), b.SystematicError(s));
  EXPECT_GT((a.SystematicError(s) - c.SystematicError(s)).norm(), 1e-8);
}

TEST(SimulatedStage, MovesAtItsSpeedAndRejectsSetpointsOutsideTheTravel) {
  SimulatedStage stage(Stage(), {.seed = 1, .max_speed = 5e-3});
  StageCommand command{Stage().home + Eigen::Vector3d(1e-3, 0.0, 0.0)};
  StageFeedback feedback;
  (void)stage.Exchange(command, &feedback);
  EXPECT_EQ(feedback.state, StageState::kMoving);
  EXPECT_NEAR(feedback.position.x() - Stage().home.x(), 5e-6, 1e-12);  // 5 mm/s for 1 ms
  for (int i = 0; i < 100; ++i) (void)stage.Exchange(command, &feedback);
  const Eigen::Vector3d held = feedback.position;
  command.setpoint = Eigen::Vector3d(50e-3, 120e-3, 50e-3);  // y beyond 100 mm
  (void)stage.Exchange(command, &feedback);
  EXPECT_EQ(feedback.state, StageState::kSetpointRejected);
  for (int i = 0; i < 10; ++i) (void)stage.Exchange(command, &feedback);
  EXPECT_EQ(feedback.position, held);  // stopped where it was
  command.setpoint = held;
  (void)stage.Exchange(command, &feedback);
  EXPECT_EQ(feedback.state, StageState::kInPosition);
  stage.SetFault(true);
  command.setpoint = Stage().home;
  for (int i = 0; i < 10; ++i) (void)stage.Exchange(command, &feedback);
  EXPECT_EQ(feedback.state, StageState::kFault);
  EXPECT_EQ(feedback.position, held);
}

}  // namespace
}  // namespace sclera
