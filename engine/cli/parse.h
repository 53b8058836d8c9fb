#pragma once

#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "geometry/kinematics/joint_limits.h"

namespace sclera::cli {

/// Bad command-line input: the message names the option, the value and what was expected.
/// The command exits with code 2.
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Splits "a,b,c" and parses exactly `n` finite numbers; `what` describes them for the
/// message (e.g. "theta1_deg,theta2_deg,d3_mm,theta4_deg").
/// @throws UsageError naming `option`, the text and the expected form.
[[nodiscard]] std::vector<double> ParseNumberList(std::string_view option, std::string_view text,
                                                  std::size_t n, std::string_view what);

/// Parses "θ1_deg,θ2_deg,d3_mm,θ4_deg" into SI joint values and checks them against `limits`.
/// @throws UsageError naming the joint, its value and its limits.
[[nodiscard]] JointVector ParseJoints(std::string_view option, std::string_view text,
                                      const JointLimits& limits);

/// Parses "x_mm,y_mm,z_mm" into metres.
[[nodiscard]] Eigen::Vector3d ParsePointMm(std::string_view option, std::string_view text);

/// The shaft radius a tool localization fits [m]: from `--tool` (a tool file, or a name under
/// data/tools) or `--shaft-diameter` (mm), exactly one of them; neither: 0 when `required` is
/// false. @throws UsageError for both, neither (when required), a bad diameter or tool.
[[nodiscard]] double ShaftRadius(const std::string& tool, double shaft_diameter_mm, bool required);

/// The default robot file (the installed `data/robots/iriss2.yaml`).
[[nodiscard]] std::filesystem::path DefaultRobotFile();

}  // namespace sclera::cli
