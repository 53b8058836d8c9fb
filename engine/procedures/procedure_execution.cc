#include "engine/procedures/procedure_execution.h"

#include <stdexcept>

namespace sclera {
namespace {

// Each planned phase's first sample in Samples(): a later segment's first sample repeats the
// one before and is left out there.
std::vector<std::pair<int, const ProcedurePhase*>> PhaseStarts(const ProcedurePlan& plan) {
  std::vector<std::pair<int, const ProcedurePhase*>> starts;
  int offset = 0;
  bool first = true;
  for (const ProcedurePhase& p : plan.phases) {
    if (!p.problem || p.plan.segments.empty()) continue;
    starts.emplace_back(first ? 0 : offset - 1, &p);
    for (const MotionSegment& s : p.plan.segments) {
      offset += first ? s.samples.size() : s.samples.size() - 1;
      first = false;
    }
    starts.back().first = std::max(0, starts.back().first);
  }
  return starts;
}

}  // namespace

ExecutionPlan ExecutionPlanOf(const ProcedurePlan& plan) {
  if (!plan.ok() || plan.FirstProblem() == nullptr) {
    throw std::invalid_argument("ExecutionPlanOf: the procedure is not planned");
  }
  ExecutionPlan e;
  e.samples = plan.Samples();
  e.d5 = plan.D5();
  e.stage_reading = plan.FirstProblem()->Stage(e.samples.q.col(0));
  for (const auto& [start, phase] : PhaseStarts(plan)) e.phases.emplace_back(start, phase->name);
  return e;
}

const PlanningProblem& ProblemAtSample(const ProcedurePlan& plan, int k) {
  const auto starts = PhaseStarts(plan);
  if (starts.empty()) throw std::invalid_argument("ProblemAtSample: no phase was planned");
  const ProcedurePhase* at = starts.front().second;
  for (const auto& [start, phase] : starts) {
    if (start <= k) at = phase;
  }
  return *at->problem;
}

}  // namespace sclera
