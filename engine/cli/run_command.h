#pragma once

#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

namespace sclera::cli {

/// `sclera run` options.
struct RunCliOptions {
  std::string task;  ///< a task file
  std::string eye;   ///< empty: the task's eye
  std::string hw = "sim";
  std::string pace = "realtime";  ///< or "fast"
  std::string out;
  std::vector<std::string> inject;  ///< "KIND:JOINT@TIME_S", each one fault
  std::uint64_t seed = 1;           ///< of the simulated robot
  bool json = false;
};

/// Plans and validates the task as `sclera plan` does (its files in `out`), then executes it on
/// the simulated robot through the 1 kHz executor, recording every cycle in `out/run.sqlite`;
/// writes `out/run.json` and plots of the run. Faults come from the task's `faults:` and
/// `--inject`. The operator pauses (key p, or SIGUSR1), resumes (r, SIGUSR2) and aborts (a, q,
/// Ctrl-C, SIGTERM). Exit 0 when completed, 6 when aborted, as `sclera plan` when not planned.
/// @throws UsageError, SchemaError and file errors for bad input.
int RunRun(const RunCliOptions& options, std::ostream& out, std::ostream& err);

}  // namespace sclera::cli
