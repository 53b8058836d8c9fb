#pragma once

#include <ostream>
#include <string>

namespace sclera::cli {

/// `sclera hw step` options, as given on the command line.
struct HwStepCliOptions {
  std::string robot_file;
  std::string joint;      ///< theta1, theta2, d3 or theta4
  std::string amplitude;  ///< with its unit: "0.1 deg", "0.05 mm"
  std::string duration = "1 s";
  unsigned long long seed = 1;
  std::string out;  ///< the CSV to write
  bool json = false;
};

/// `sclera hw step`: a step of one joint of the simulated robot, recorded at the control rate
/// into a CSV (t_s, command, measured in deg or mm), and the closed-loop bandwidth identified
/// from it as the paper did. Returns the exit code.
/// @throws UsageError, SchemaError on bad input.
int RunHwStep(const HwStepCliOptions& options, std::ostream& out);

}  // namespace sclera::cli
