#pragma once

#include <array>
#include <string>
#include <string_view>

namespace sclera {

/// Physical dimension as integer exponents of the base quantities sclera's files use.
/// An angle is its own base quantity (so "deg" and "mm" are never confused), and so is a
/// count (encoder resolutions are per count).
struct Dimension {
  int length = 0;
  int angle = 0;
  int time = 0;
  int mass = 0;
  int count = 0;

  friend bool operator==(const Dimension&, const Dimension&) = default;
};

/// The dimensions the files use, by name.
namespace dim {
inline constexpr Dimension kDimensionless{};
inline constexpr Dimension kLength{.length = 1};
inline constexpr Dimension kAngle{.angle = 1};
inline constexpr Dimension kTime{.time = 1};
inline constexpr Dimension kFrequency{.time = -1};
inline constexpr Dimension kMass{.mass = 1};
inline constexpr Dimension kLinearSpeed{.length = 1, .time = -1};
inline constexpr Dimension kAngularSpeed{.angle = 1, .time = -1};
inline constexpr Dimension kLinearAcceleration{.length = 1, .time = -2};
inline constexpr Dimension kAngularAcceleration{.angle = 1, .time = -2};
inline constexpr Dimension kLinearJerk{.length = 1, .time = -3};
inline constexpr Dimension kAngularJerk{.angle = 1, .time = -3};
inline constexpr Dimension kLengthPerCount{.length = 1, .count = -1};
inline constexpr Dimension kAnglePerCount{.angle = 1, .count = -1};
inline constexpr Dimension kLengthPerAngle{.length = 1, .angle = -1};
inline constexpr Dimension kVolume{.length = 3};
inline constexpr Dimension kVolumeFlow{.length = 3, .time = -1};
}  // namespace dim

/// A human name for a dimension ("length", "angular speed", …) and the units that express it,
/// for error messages: e.g. "a length (m, mm, um, nm)".
[[nodiscard]] std::string DescribeDimension(const Dimension& dimension);

/// A quantity read from text, converted to SI (m, rad, s, kg, count).
struct Quantity {
  double value = 0.0;
  Dimension dimension;
};

/// Parses "<number> <unit>" — e.g. "0.2 mm", "15 deg", "1 um", "0.5 mm/s", "2 deg/s^2",
/// "0.0054 deg/count", "1.219 mm/rev" — into SI. Units are products and quotients of
/// m mm um µm nm, rad mrad deg rev turn, s ms us min, Hz kHz, kg g, count cnt, mL uL, with optional
/// integer powers (^2). A plain number without a unit is dimensionless.
/// @throws std::invalid_argument naming the text and what was expected, for a malformed
///         number, an unknown unit, or a non-finite value.
[[nodiscard]] Quantity ParseQuantity(std::string_view text);

/// Parses `text` as a quantity of the `expected` dimension and returns its SI value.
/// @throws std::invalid_argument when malformed or of another dimension; the message says
///         which dimension and units were expected.
[[nodiscard]] double ParseQuantityAs(std::string_view text, const Dimension& expected);

/// Parses a plain decimal number (the whole text, no unit), rejecting NaN and infinities.
/// @throws std::invalid_argument naming the text.
[[nodiscard]] double ParseFiniteNumber(std::string_view text);

}  // namespace sclera
