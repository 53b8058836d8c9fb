#pragma once

#include <ostream>
#include <string>
#include <vector>

namespace sclera::cli {

/// Exit codes of the `sclera` command.
enum ExitCode : int {
  kExitOk = 0,
  kExitFailure = 1,       ///< an unexpected internal error
  kExitUsage = 2,         ///< bad input: a value, an option or a file
  kExitUnreachable = 3,   ///< the target cannot be reached within the joint limits
  kExitNotConverged = 4,  ///< a solver stopped before an answer
  kExitNotPlanned = 5,    ///< a procedure has no valid plan, or its plan misses its criteria
  kExitAborted = 6,       ///< a run was aborted: a fault, or the operator
};

/// Runs `sclera` with `args` (without the program name), writing results to `out` and
/// diagnostics to `err`. With no subcommand it runs the embedded default job. Never throws.
[[nodiscard]] int RunCli(const std::vector<std::string>& args, std::ostream& out,
                         std::ostream& err);

}  // namespace sclera::cli
