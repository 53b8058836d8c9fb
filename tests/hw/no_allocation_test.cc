// The 1 kHz path allocates nothing: every heap allocation of this program is counted, and the
// simulated robot's cycles must not add to the count.
#include <atomic>
#include <cstdlib>
#include <new>

#include <gtest/gtest.h>

#include "hw/simulated_arm.h"
#include "hw/simulated_stage.h"
#include "tests/support/test_data.h"

namespace {
std::atomic<long> g_allocations{0};
}  // namespace

void* operator new(std::size_t size) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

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
  const long before = g_allocations.load();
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
  EXPECT_EQ(g_allocations.load() - before, 0);
  EXPECT_EQ(StateFromStatusword(feedback.drives[kDriveD3].statusword),
            Cia402State::kOperationEnabled);
}

}  // namespace
}  // namespace sclera
