#pragma once

#include <ostream>
#include <string>

namespace sclera::cli {

/// `sclera plan` options.
struct PlanCliOptions {
  std::string task;  ///< a task file
  std::string eye;   ///< empty: the task's eye
  std::string out;
  bool json = false;
};

/// The checks `sclera plan` and `sclera run` make before anything is planned: `eye` (when given)
/// exists, and the folder `out` exists or is made.
/// @throws UsageError naming the option and the value.
void CheckEyeAndMakeOutput(const std::string& eye, const std::string& out);

/// The dry run of a task file (README "Dry run"): plans every phase on the recorded eye and
/// writes the trajectory, the report, pictures and the anatomy's `.bt` into `out`. Progress on
/// `err`; on `out` a summary, or with `json` the report. Exit 0 when planned and every success
/// criterion holds, 3 when a target is out of reach, 5 when no valid plan was found or it misses
/// a criterion.
/// @throws UsageError, SchemaError and file errors for bad input.
int RunPlan(const PlanCliOptions& options, std::ostream& out, std::ostream& err);

}  // namespace sclera::cli
