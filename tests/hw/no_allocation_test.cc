// The 1 kHz path allocates nothing: every heap allocation of this program is counted, and the
// simulated robot's cycles must not add to the count.

#include <gtest/gtest.h>

#include "hw/fault_injection.h"
#include "hw/simulated_arm.h"
#include "hw/simulated_stage.h"
#include "tests/support/allocation_counter.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

TEST(SimulatedRobot, CyclesDoNotAllocate) {
  const RobotDescription robot = LoadRobotDescription(test::Iriss2RobotFile());
  SimulatedArm arm(robot);
  SimulatedStage stage(robot.arms.front().stage);
  ArmDriveCommand command;
  ArmDriveFeedback feedback;
  StageCommand stage_command;
  stage_command.setpoint = robot.arms.front().stage.home;
  StageFeedback stage_feedback;
  const long before = test::Allocations();
  for (int i = 0; i < 2000; ++i) {
    for (int d = 0; d < kNumDrives; ++d) {
      command.drives[d].controlword = ControlwordTowardOperationEnabled(
          StateFromStatusword(feedback.drives[d].statusword), false);
      command.drives[d].target_position = (i / 100) % 2 == 0 ? 100 : -100;
    }
    stage_command.setpoint.x() += (i % 2 == 0 ? 1e-6 : -1e-6);
    (void)arm.Exchange(command, &feedback);
    (void)stage.Exchange(stage_command, &stage_feedback);
  }
  EXPECT_EQ(test::Allocations() - before, 0);
  EXPECT_EQ(StateFromStatusword(feedback.drives[kDriveD3].statusword),
            Cia402State::kOperationEnabled);
}

TEST(SimulatedRobot, FaultsAndTheirCyclesDoNotAllocate) {
  const RobotDescription robot = LoadRobotDescription(test::Iriss2RobotFile());
  SimulatedArm arm(robot);
  SimulatedStage stage(robot.arms.front().stage);
  // Every kind, one after another (the schedule is built before the loop, off the 1 kHz path).
  FaultSchedule schedule({
      {.kind = FaultEventKind::kHeartbeatStop,
       .target = kDriveTheta1,
       .t = 0.2,
       .magnitude = std::nullopt},
      {.kind = FaultEventKind::kStaleData,
       .target = kDriveTheta2,
       .t = 0.4,
       .magnitude = std::nullopt},
      {.kind = FaultEventKind::kEncoderJump, .target = kDriveD3, .t = 0.6, .magnitude = 50e-6},
      {.kind = FaultEventKind::kTrackingError,
       .target = kDriveTheta4,
       .t = 0.8,
       .magnitude = std::nullopt},
      {.kind = FaultEventKind::kStageFault,
       .target = FaultEvent::kStageTarget,
       .t = 1.0,
       .magnitude = std::nullopt},
      {.kind = FaultEventKind::kLatencySpike,
       .target = FaultEvent::kBusTarget,
       .t = 1.2,
       .magnitude = std::nullopt},
      {.kind = FaultEventKind::kDriveLoss, .target = kDriveD5, .t = 1.4, .magnitude = std::nullopt},
  });
  ArmDriveCommand command;
  ArmDriveFeedback feedback;
  StageCommand stage_command;
  stage_command.setpoint = robot.arms.front().stage.home;
  StageFeedback stage_feedback;
  int timeouts = 0, mismatches = 0;
  const long before = test::Allocations();
  for (int i = 0; i < 2000; ++i) {
    schedule.Apply(i * 1e-3, &arm, &stage);
    for (int d = 0; d < kNumDrives; ++d) {
      command.drives[d].controlword = ControlwordTowardOperationEnabled(
          StateFromStatusword(feedback.drives[d].statusword), false);
      command.drives[d].target_position = (i / 100) % 2 == 0 ? 100 : -100;
    }
    stage_command.setpoint.x() += (i % 2 == 0 ? 1e-6 : -1e-6);
    const BusStatus status = arm.Exchange(command, &feedback);
    timeouts += status == BusStatus::kTimeout;
    mismatches += status == BusStatus::kWorkingCounterMismatch;
    (void)stage.Exchange(stage_command, &stage_feedback);
  }
  EXPECT_EQ(test::Allocations() - before, 0);
  EXPECT_EQ(schedule.num_applied(), schedule.events().size());
  EXPECT_EQ(timeouts, 5);      // the default spike
  EXPECT_EQ(mismatches, 600);  // d5 lost from 1.4 s on
}

}  // namespace
}  // namespace sclera
