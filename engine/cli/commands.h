#pragma once

#include <optional>
#include <ostream>
#include <string>

namespace sclera::cli {

/// Options shared by the kinematics commands, as given on the command line.
struct KinematicsOptions {
  std::string robot_file;
  std::string arm;  ///< empty: the robot file's first arm
  std::string calibration_file;
  std::string stage;  ///< "x_mm,y_mm,z_mm"; empty: stage home
  bool json = false;
};

struct FkOptions {
  KinematicsOptions common;
  std::string joints;
};

struct IkOptionsCli {
  KinematicsOptions common;
  std::string tip;
  std::string frame = "B";
  std::string near;  ///< "θ1_deg,θ2_deg,d3_mm,θ4_deg"; empty: all zero
};

struct DemoOptions {
  std::string robot_file;
  bool json = false;
};

/// `sclera fk`: tip and tool axis for joint values. Returns the exit code.
/// @throws UsageError, SchemaError on bad input.
int RunFk(const FkOptions& options, std::ostream& out);
/// `sclera ik`: joint values for a tip position. Returns the exit code.
/// @throws UsageError, SchemaError on bad input.
int RunIk(const IkOptionsCli& options, std::ostream& out);
/// The embedded default job: a short demonstration of the arm's kinematics.
int RunDemo(const DemoOptions& options, std::ostream& out);

}  // namespace sclera::cli
