#include "tasks/faults.h"

#include <array>
#include <charconv>
#include <cmath>
#include <numbers>
#include <sstream>
#include <stdexcept>

namespace sclera {
namespace {

constexpr double kMm = 1e-3, kMs = 1e-3, kDeg = std::numbers::pi / 180.0;

constexpr std::array<std::string_view, 7> kKindNames = {
    "drive_loss",     "heartbeat_stop", "stale_data",   "encoder_jump",
    "tracking_error", "stage_fault",    "latency_spike"};
constexpr std::array<std::string_view, 5> kJointNames = {"theta1", "theta2", "d3", "theta4", "d5"};
constexpr int kD3 = 2;

// The largest encoder jumps and spike duration a fault may ask for: a jump beyond a turn or the
// 100 mm of a stage's travel, or a "spike" of more than 10 s, is not what these faults model.
constexpr double kMaxJumpAngle = 360 * kDeg, kMaxJumpLength = 100 * kMm, kMaxSpike = 10.0;

constexpr std::string_view kExpectedJoint = "theta1, theta2, d3, theta4 or d5";
constexpr std::string_view kExpectedKind =
    "drive_loss, heartbeat_stop, stale_data, encoder_jump, tracking_error, stage_fault or "
    "latency_spike";

// `value` [SI] in `unit` (of scale `scale`), at the fewest digits that read back as the same
// double through ParseQuantity; SI with 17 digits when none does.
std::string WithUnit(double value, double scale, std::string_view unit, std::string_view si) {
  for (int digits = 1; digits <= 17; ++digits) {
    std::array<char, 64> buffer{};
    const auto [end, ec] = std::to_chars(buffer.data(), buffer.data() + buffer.size(),
                                         value / scale, std::chars_format::general, digits);
    if (ec != std::errc()) break;
    const std::string text = std::string(buffer.data(), end) + std::string(unit);
    if (ParseQuantity(text).value == value) return text;
  }
  std::array<char, 64> buffer{};
  const auto [end, ec] = std::to_chars(buffer.data(), buffer.data() + buffer.size(), value);
  return std::string(buffer.data(), ec == std::errc() ? end : buffer.data()) + std::string(si);
}

std::string Format(double value, double unit, std::string_view name) {
  std::ostringstream out;
  out << value / unit << " " << name;
  return out.str();
}

[[noreturn]] void Reject(std::string_view option, std::string_view problem) {
  throw std::invalid_argument("--inject '" + std::string(option) + "': " + std::string(problem));
}

}  // namespace

std::string_view ToString(FaultKind kind) {
  const auto i = static_cast<std::size_t>(kind);
  return i < kKindNames.size() ? kKindNames[i] : "unknown";
}

std::optional<FaultKind> FaultKindFromString(std::string_view name) {
  for (std::size_t i = 0; i < kKindNames.size(); ++i) {
    if (kKindNames[i] == name) return static_cast<FaultKind>(i);
  }
  return std::nullopt;
}

std::string_view FaultTargetName(int target) {
  if (target >= 0 && target < static_cast<int>(kJointNames.size())) return kJointNames[target];
  if (target == FaultSpec::kStageTarget) return "stage";
  if (target == FaultSpec::kBusTarget) return "bus";
  return "unknown";
}

namespace internal {

std::optional<std::string> FaultTargetProblem(FaultKind kind, std::string_view joint, int* target) {
  const std::string quoted = "'" + std::string(joint) + "'";
  if (kind == FaultKind::kStageFault) {
    if (joint == "stage") {
      *target = FaultSpec::kStageTarget;
      return std::nullopt;
    }
    return quoted + " is not the stage; stage_fault acts on the XYZ stage: expected stage";
  }
  if (kind == FaultKind::kLatencySpike) {
    if (joint == "bus") {
      *target = FaultSpec::kBusTarget;
      return std::nullopt;
    }
    return quoted + " is not the bus; latency_spike acts on the bus: expected bus";
  }
  for (std::size_t i = 0; i < kJointNames.size(); ++i) {
    if (kJointNames[i] == joint) {
      *target = static_cast<int>(i);
      return std::nullopt;
    }
  }
  if (joint == "stage" || joint == "bus") {
    return quoted + " is not a joint (" + std::string(ToString(kind)) +
           " acts on a joint drive); expected " + std::string(kExpectedJoint);
  }
  return quoted + " is not a joint; expected " + std::string(kExpectedJoint);
}

std::optional<Dimension> FaultMagnitudeDimension(FaultKind kind, int target) {
  if (kind == FaultKind::kLatencySpike) return dim::kTime;
  if (kind == FaultKind::kEncoderJump) return target == kD3 ? dim::kLength : dim::kAngle;
  return std::nullopt;
}

std::optional<std::string> FaultMagnitudeProblem(FaultKind kind, int target, double magnitude) {
  if (kind == FaultKind::kLatencySpike) {
    if (magnitude > 0.0 && magnitude <= kMaxSpike) return std::nullopt;
    return "is " + Format(magnitude, kMs, "ms") + ", expected a duration above 0 and at most " +
           Format(kMaxSpike, 1.0, "s");
  }
  if (kind == FaultKind::kEncoderJump) {
    const bool length = target == kD3;
    const double most = length ? kMaxJumpLength : kMaxJumpAngle;
    if (magnitude != 0.0 && std::abs(magnitude) <= most) return std::nullopt;
    const double unit = length ? kMm : kDeg;
    const std::string_view name = length ? "mm" : "deg";
    return "is " + Format(magnitude, unit, name) + ", expected a nonzero jump of at most " +
           Format(most, unit, name) + " either way";
  }
  return std::nullopt;
}

}  // namespace internal

FaultSpec ParseInjectOption(std::string_view value) {
  const std::string_view form =
      "expected KIND:JOINT@TIME_S[:MAGNITUDE], e.g. drive_loss:theta2@1.5 or "
      "encoder_jump:d3@1.5:0.05mm";
  const std::size_t colon = value.find(':');
  const std::size_t at = value.find('@');
  if (colon == std::string_view::npos || at == std::string_view::npos || at < colon) {
    Reject(value, form);
  }
  FaultSpec spec;
  const std::string_view kind_text = value.substr(0, colon);
  const std::optional<FaultKind> kind = FaultKindFromString(kind_text);
  if (!kind) {
    Reject(value, "'" + std::string(kind_text) + "' is not a fault kind; expected " +
                      std::string(kExpectedKind));
  }
  spec.kind = *kind;

  const std::string_view joint = value.substr(colon + 1, at - colon - 1);
  if (const auto problem = internal::FaultTargetProblem(spec.kind, joint, &spec.target)) {
    Reject(value, *problem);
  }

  const std::string_view rest = value.substr(at + 1);
  const std::size_t second_colon = rest.find(':');
  const std::string_view time_text = rest.substr(0, second_colon);
  const std::string time_expected =
      "expected the seconds from the start of execution as a plain number, at least 0 (e.g. "
      "2.5)";
  try {
    spec.t = ParseFiniteNumber(time_text);
  } catch (const std::invalid_argument&) {
    Reject(value, "'" + std::string(time_text) + "' is not a time; " + time_expected);
  }
  if (!(spec.t >= 0.0)) {
    Reject(value, "'" + std::string(time_text) + "' is before the start; " + time_expected);
  }

  if (second_colon == std::string_view::npos) return spec;
  const std::string_view magnitude_text = rest.substr(second_colon + 1);
  const std::optional<Dimension> dimension =
      internal::FaultMagnitudeDimension(spec.kind, spec.target);
  if (!dimension) {
    Reject(value, std::string(ToString(spec.kind)) + " takes no magnitude; expected " +
                      std::string(ToString(spec.kind)) + ":" +
                      std::string(FaultTargetName(spec.target)) + "@TIME_S");
  }
  const std::string what =
      spec.kind == FaultKind::kLatencySpike
          ? "latency_spike's duration"
          : "encoder_jump's magnitude on " + std::string(FaultTargetName(spec.target));
  try {
    spec.magnitude = ParseQuantityAs(magnitude_text, *dimension);
  } catch (const std::invalid_argument& e) {
    Reject(value, what + ": " + e.what());
  }
  if (const auto problem =
          internal::FaultMagnitudeProblem(spec.kind, spec.target, *spec.magnitude)) {
    Reject(value, what + " " + *problem);
  }
  return spec;
}

std::string ToString(const FaultSpec& spec) {
  std::array<char, 64> buffer{};
  const auto [end, ec] = std::to_chars(buffer.data(), buffer.data() + buffer.size(), spec.t);
  std::string text = std::string(ToString(spec.kind)) + ":" +
                     std::string(FaultTargetName(spec.target)) + "@" +
                     std::string(buffer.data(), ec == std::errc() ? end : buffer.data());
  if (spec.magnitude) {
    if (spec.kind == FaultKind::kLatencySpike) {
      text += ":" + WithUnit(*spec.magnitude, kMs, "ms", "s");
    } else if (spec.target == kD3) {
      text += ":" + WithUnit(*spec.magnitude, kMm, "mm", "m");
    } else {
      text += ":" + WithUnit(*spec.magnitude, kDeg, "deg", "rad");
    }
  }
  return text;
}

}  // namespace sclera
