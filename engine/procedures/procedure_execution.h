#pragma once

#include "engine/execution/executor.h"
#include "engine/procedures/procedure_plan.h"

namespace sclera {

/// A planned procedure as the executor runs it: every phase's samples in one (as Samples()
/// joins them), d5 at each, the stage reading the plan holds, each phase's first sample.
/// @throws std::invalid_argument when the plan is not planned (ProcedurePlan::ok()).
[[nodiscard]] ExecutionPlan ExecutionPlanOf(const ProcedurePlan& plan);

/// The problem (its obstacles, margins and incision) of the phase sample `k` of Samples()
/// belongs to: what a configuration there must keep. The last phase's for k past the end.
[[nodiscard]] const PlanningProblem& ProblemAtSample(const ProcedurePlan& plan, int k);

}  // namespace sclera
