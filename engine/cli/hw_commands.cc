#include "engine/cli/hw_commands.h"

#include <cmath>
#include <fstream>
#include <numbers>
#include <optional>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/cli/cli.h"
#include "engine/cli/parse.h"
#include "geometry/io/units.h"
#include "hw/encoder.h"
#include "hw/identification.h"
#include "hw/step_response.h"

namespace sclera::cli {
namespace {

using Json = nlohmann::ordered_json;

// The joints a step can be run on, and the unit their values are written in.
struct JointChoice {
  int drive = kDriveTheta1;
  bool prismatic = false;
  const char* unit = "deg";
  double per_si = 180.0 / std::numbers::pi;  // file units per SI unit
};

JointChoice ParseJoint(const std::string& name) {
  if (name == "theta1") return {kDriveTheta1};
  if (name == "theta2") return {kDriveTheta2};
  if (name == "theta4") return {kDriveTheta4};
  if (name == "d3") return {kDriveD3, true, "mm", 1e3};
  throw UsageError(
      fmt::format("--joint: '{}' is not a joint that can be stepped; expected "
                  "theta1, theta2, d3 or theta4",
                  name));
}

double ParseQuantityOption(const char* option, const std::string& text, const Dimension& dim,
                           const std::string& context) {
  try {
    return ParseQuantityAs(text, dim);
  } catch (const std::invalid_argument& e) {
    throw UsageError(fmt::format("{}: {}{}", option, e.what(), context));
  }
}

}  // namespace

int RunHwStep(const HwStepCliOptions& o, std::ostream& out) {
  if (o.out.empty()) throw UsageError("--out: a CSV file for the record is needed");
  if (o.amplitude.empty()) throw UsageError("--amplitude: the step size is needed, e.g. '0.1 deg'");
  const JointChoice joint = ParseJoint(o.joint);
  const RobotDescription robot = LoadRobotDescription(
      o.robot_file.empty() ? DefaultRobotFile() : std::filesystem::path(o.robot_file));

  StepResponseOptions step;
  step.drive = joint.drive;
  step.amplitude =
      ParseQuantityOption("--amplitude", o.amplitude, joint.prismatic ? dim::kLength : dim::kAngle,
                          fmt::format(" for {}", o.joint));
  step.duration = ParseQuantityOption("--duration", o.duration, dim::kTime, "");
  if (!(step.duration >= 0.1 && step.duration <= 600.0)) {
    throw UsageError(fmt::format("--duration: '{}' is outside [0.1 s, 600 s]", o.duration));
  }
  step.arm.seed = o.seed;

  const EncoderModel encoders(robot);
  const JointDescription& description = robot.joints[joint.drive];
  const double start = encoders.Quantize(joint.drive, 0.5 * (description.min + description.max));
  const double end = encoders.Quantize(joint.drive, start + step.amplitude);
  if (end == start) {
    throw UsageError(fmt::format("--amplitude: '{}' is less than one encoder count of {} ({:g} {})",
                                 o.amplitude, o.joint,
                                 encoders.resolution(joint.drive) * joint.per_si, joint.unit));
  }
  if (end < description.min || end > description.max) {
    throw UsageError(fmt::format(
        "--amplitude: '{}' from {}'s mid-range {:g} {} ends at {:g} {}, outside its limits [{:g}, "
        "{:g}] {}",
        o.amplitude, o.joint, start * joint.per_si, joint.unit, end * joint.per_si, joint.unit,
        description.min * joint.per_si, description.max * joint.per_si, joint.unit));
  }
  step.start = start;
  const StepResponse r = RunStepResponse(robot, step);
  const BandwidthIdentification id = IdentifyBandwidth(r.command, r.measured, r.sample_rate);
  const bool saturated = r.saturation.speed_limited > 0 || r.saturation.acceleration_limited > 0;

  std::ofstream csv(o.out);
  if (!csv) throw UsageError(fmt::format("--out: cannot write '{}'", o.out));
  // The columns the step-response format names; their unit is the joint's (deg, or mm for d3),
  // as the summary and the JSON say.
  csv << "t_s,command,measured\n";
  for (std::size_t i = 0; i < r.time.size(); ++i) {
    csv << fmt::format("{:.3f},{:.6f},{:.6f}\n", r.time[i], r.command[i] * joint.per_si,
                       r.measured[i] * joint.per_si);
  }
  csv.close();
  if (!csv) throw UsageError(fmt::format("--out: writing '{}' failed", o.out));

  const std::optional<double> paper = description.bandwidth;
  const long counts = std::lround(r.amplitude / encoders.resolution(joint.drive));
  if (o.json) {
    Json j;
    j["joint"] = o.joint;
    j["unit"] = joint.unit;
    j["start"] = r.start * joint.per_si;
    j["amplitude"] = r.amplitude * joint.per_si;
    j["requested_amplitude"] = step.amplitude * joint.per_si;
    j["counts"] = counts;
    j["rows"] = r.time.size();
    j["rate_hz"] = r.sample_rate;
    j["step_time_s"] = step.step_time;
    j["seed"] = o.seed;
    j["bandwidth_hz"] = id.found ? Json(id.bandwidth) : Json(nullptr);
    j["robot_bandwidth_hz"] = paper ? Json(*paper) : Json(nullptr);
    j["dc_gain"] = id.dc_gain;
    j["peak_gain_db"] = id.peak_gain_db;
    j["saturated"] = saturated;
    j["peak_speed"] = r.peak_speed * joint.per_si;
    j["speed_limit"] = r.max_speed * joint.per_si;
    j["max_latency_ms"] = r.max_latency * 1e3;
    j["file"] = o.out;
    out << j.dump() << "\n";
    return kExitOk;
  }
  std::string identified = id.found ? fmt::format("closed-loop bandwidth {:.1f} Hz", id.bandwidth)
                                    : std::string("no -3 dB point below the Nyquist frequency");
  if (paper) identified += fmt::format(" (robot file {:g} Hz)", *paper);
  out << fmt::format(
      "{}: {:.4g} {} step ({} counts) from {:g} {}, {} rows at {:g} kHz in {}; {}{}\n", o.joint,
      r.amplitude * joint.per_si, joint.unit, counts, r.start * joint.per_si, joint.unit,
      r.time.size(), r.sample_rate / 1e3, o.out, identified,
      saturated ? "; the step hit the joint's speed or acceleration limit, so this "
                  "is a large-signal response, not the small-signal bandwidth"
                : "");
  return kExitOk;
}

}  // namespace sclera::cli
