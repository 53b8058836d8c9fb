#include "engine/cli/parse.h"

#include <cmath>

#include <fmt/format.h>

#include "geometry/anatomy/tool_description.h"
#include "geometry/io/units.h"

namespace sclera::cli {

std::vector<double> ParseNumberList(std::string_view option, std::string_view text, std::size_t n,
                                    std::string_view what) {
  std::vector<double> values;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = text.find(',', start);
    const std::string_view item =
        text.substr(start, comma == std::string_view::npos ? text.npos : comma - start);
    try {
      values.push_back(ParseFiniteNumber(item));
    } catch (const std::invalid_argument&) {
      throw UsageError(fmt::format("{}: '{}' is not a finite number; expected {} numbers {}",
                                   option, item, n, what));
    }
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  if (values.size() != n) {
    throw UsageError(fmt::format("{}: got {} values in '{}'; expected {} numbers {}", option,
                                 values.size(), text, n, what));
  }
  return values;
}

JointVector ParseJoints(std::string_view option, std::string_view text, const JointLimits& limits) {
  const std::vector<double> v =
      ParseNumberList(option, text, 4, "theta1_deg,theta2_deg,d3_mm,theta4_deg");
  JointVector q;
  for (int j = 0; j < kNumArmJoints; ++j) {
    q[j] = JointFromFileUnits(j, v[j]);
    if (q[j] < limits.lower[j] || q[j] > limits.upper[j]) {
      const char* unit = j == kD3 ? "mm" : "deg";
      throw UsageError(fmt::format("{}: {} = {} {} is outside its limits [{}, {}] {}", option,
                                   JointName(j), v[j], unit, JointToFileUnits(j, limits.lower[j]),
                                   JointToFileUnits(j, limits.upper[j]), unit));
    }
  }
  return q;
}

Eigen::Vector3d ParsePointMm(std::string_view option, std::string_view text) {
  const std::vector<double> v = ParseNumberList(option, text, 3, "x_mm,y_mm,z_mm");
  return Eigen::Vector3d(v[0], v[1], v[2]) * 1e-3;
}

std::filesystem::path DefaultRobotFile() {
  return std::filesystem::path(SCLERA_DATA_DIR) / "robots" / "iriss2.yaml";
}

double ShaftRadius(const std::string& tool, double shaft_diameter_mm, bool required) {
  if (!tool.empty()) {
    if (shaft_diameter_mm != 0.0) {
      throw UsageError("--tool and --shaft-diameter: give one of them, not both");
    }
    std::filesystem::path file;
    try {
      file = ResolveToolFile(tool, SCLERA_DATA_DIR);
    } catch (const std::invalid_argument& e) {
      throw UsageError(std::string("--tool: ") + e.what());
    }
    // The straight tube that ends at the tip is what the localization fits.
    return LoadToolDescription(file).shaft_radius;
  }
  if (shaft_diameter_mm == 0.0 && !required) return 0.0;
  if (!(shaft_diameter_mm > 0.0) || !std::isfinite(shaft_diameter_mm)) {
    throw UsageError(
        shaft_diameter_mm == 0.0
            ? std::string("--tool or --shaft-diameter: one of them is needed")
            : fmt::format("--shaft-diameter: {} mm is not a positive diameter", shaft_diameter_mm));
  }
  return 0.5e-3 * shaft_diameter_mm;
}

}  // namespace sclera::cli
