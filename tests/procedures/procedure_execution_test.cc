// The shipped subretinal task planned on its shipped eye, then executed on the simulated robot:
// healthy, and with a fault in each phase. Every measured sample keeps every margin of the
// phase it belongs to (the retraction, those of the phase it left), the tip tracks within its
// bound, and each fault ends in the safe state.
#include "engine/procedures/procedure_execution.h"

#include <cmath>
#include <filesystem>
#include <optional>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "engine/planning/path_planner.h"
#include "hw/fault_injection.h"
#include "hw/simulated_arm.h"
#include "hw/simulated_stage.h"
#include "tasks/task_file.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

const ProcedurePlan& ShippedSubretinalPlan() {
  static const std::unique_ptr<ProcedurePlan> plan = [] {
    const TaskSpec task =
        LoadTaskFile(test::DataDir() / "tasks" / "subretinal_injection.yaml", PlannerNames());
    return PlanProcedure(task);
  }();
  return *plan;
}

struct Case {
  std::string name;
  std::optional<FaultEvent> fault;
};

class ShippedSubretinalRun : public ::testing::TestWithParam<Case> {};

TEST_P(ShippedSubretinalRun, KeepsEveryMarginAndEndsSafe) {
  const ProcedurePlan& plan = ShippedSubretinalPlan();
  ASSERT_TRUE(plan.ok()) << plan.message;
  const ExecutionPlan execution = ExecutionPlanOf(plan);
  ASSERT_EQ(execution.samples.size(), plan.Samples().size());
  const Case& c = GetParam();

  SimulatedArmOptions ao;
  ao.seed = 5;
  for (int d = 0; d < kNumArmJoints; ++d) {
    ao.initial_position[static_cast<std::size_t>(d)] = execution.samples.q(d, 0);
  }
  ao.initial_position[kDriveD5] = execution.d5.front() / kDefaultD5Lead;
  SimulatedArm drives(plan.robot, ao);
  SimulatedStage stage(plan.arm->arm().stage);
  FaultSchedule schedule(c.fault ? std::vector<FaultEvent>{*c.fault} : std::vector<FaultEvent>{});
  ExecutorOptions eo;
  eo.realtime = false;
  eo.retract_speed = plan.task.speeds.retract;
  eo.before_cycle = [&](double t) { schedule.Apply(t, &drives, &stage); };
  Executor executor(plan.robot, *plan.arm, &drives, &stage, eo);
  const std::filesystem::path file = test::TempDir("shipped_run_" + c.name) / "run.sqlite";
  RunRecorder recorder(file, RunInfo{});
  const ExecutionResult r = executor.Run(execution, &recorder);
  recorder.Finish(r.completed ? "completed" : "aborted", r.reason);
  EXPECT_LE(r.max_tip_tracking_error, 50e-6);

  int fault_sample = execution.samples.size();
  if (!c.fault) {
    EXPECT_TRUE(r.completed) << r.reason;
  } else {
    ASSERT_FALSE(r.completed);
    ASSERT_FALSE(r.faults.empty());
    // It shows in the first cycle at or after its time (cycles every 1 ms).
    const double shows = std::ceil(c.fault->t * 1000.0 - 1e-9) / 1000.0;
    double allowed = shows + 2e-3 + 1e-9;
    if (c.fault->kind == FaultEventKind::kTrackingError) {
      // A jam shows once the command has moved past the joint's bound from where it stuck.
      const EncoderModel encoders(plan.robot);
      const int d = c.fault->target, jam = static_cast<int>(std::lround(shows * 1000));
      for (int k = jam; k < execution.samples.size(); ++k) {
        const double v = std::abs(execution.samples.v(d, k));
        if (std::abs(execution.samples.q(d, k) - execution.samples.q(d, jam - 1)) >
            4.0 * encoders.resolution(d) + 1.6e-3 * v) {
          allowed = execution.samples.t[k] + 2e-3 + 1e-9;
          break;
        }
      }
    }
    EXPECT_LE(r.faults.front().t, allowed) << r.faults.front().detail;
    if (c.fault->target == kDriveD3) {
      EXPECT_FALSE(r.retracted);  // d3 itself failed: held where it stopped
      EXPECT_THAT(r.faults.front().reaction, ::testing::HasSubstr("held"));
    } else {
      EXPECT_TRUE(r.retracted) << r.faults.front().reaction;
    }
    fault_sample = static_cast<int>(std::lround(r.faults.front().t * 1000.0));
  }
  // Every 5th measured sample against the margins of its phase (the plan's sample the cycle
  // ran, then the fault's phase), with a micrometre for the encoders' rounding.
  const std::vector<RecordSample> rows = ReadRecordSamples(file);
  ASSERT_GT(rows.size(), 1000u);
  double least = std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k < rows.size(); k += 5) {
    const int at = std::min<int>(static_cast<int>(k) + 1, fault_sample);
    const PlanningProblem& problem = ProblemAtSample(plan, at);
    Configuration x(problem.dofs());
    for (int d = 0; d < kNumArmJoints; ++d) x[d] = rows[k].measured[static_cast<std::size_t>(d)];
    if (problem.dofs() > kNumArmJoints) {
      for (int a = 0; a < 3; ++a) x[kNumArmJoints + a] = rows[k].measured[5 + a];
    }
    const double m = problem.MarginDistance(x);
    least = std::min(least, m);
    ASSERT_GE(m, -1e-6) << "t = " << rows[k].t << " s";
    ASSERT_LE(problem.RcmError(x), problem.rcm_bound() + 1e-6) << "t = " << rows[k].t << " s";
  }
  RecordProperty("least_margin_distance_um", std::to_string(least * 1e6));
}

INSTANTIATE_TEST_SUITE_P(
    Faults, ShippedSubretinalRun,
    ::testing::Values(
        Case{"healthy", std::nullopt},
        Case{"heartbeat_approach",
             FaultEvent{FaultEventKind::kHeartbeatStop, kDriveTheta1, 12.0, std::nullopt}},
        Case{"jam_near_field",
             FaultEvent{FaultEventKind::kTrackingError, kDriveD3, 80.0, std::nullopt}},
        Case{"encoder_jump_near_field",
             FaultEvent{FaultEventKind::kEncoderJump, kDriveTheta2, 150.0, std::nullopt}},
        Case{"latency_spike_injection",
             FaultEvent{FaultEventKind::kLatencySpike, FaultEvent::kBusTarget, 205.0, 0.008}},
        Case{"stage_fault_retraction", FaultEvent{FaultEventKind::kStageFault,
                                                  FaultEvent::kStageTarget, 230.0, std::nullopt}}),
    [](const ::testing::TestParamInfo<Case>& i) { return i.param.name; });

}  // namespace
}  // namespace sclera
