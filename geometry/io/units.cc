#include "geometry/io/units.h"

#include <charconv>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <utility>

namespace sclera {
namespace {

struct UnitEntry {
  std::string_view name;
  double scale;
  Dimension dimension;
};

constexpr double kDeg = std::numbers::pi / 180.0;

// Base units and their SI scale. "rev" is a whole turn, so a lead in mm/rev is a length per
// angle; "count" is an encoder count.
constexpr std::array kUnits = {
    UnitEntry{"m", 1.0, dim::kLength},
    UnitEntry{"mm", 1e-3, dim::kLength},
    UnitEntry{"um", 1e-6, dim::kLength},
    UnitEntry{"\xC2\xB5m", 1e-6, dim::kLength},  // µm
    UnitEntry{"nm", 1e-9, dim::kLength},
    UnitEntry{"rad", 1.0, dim::kAngle},
    UnitEntry{"mrad", 1e-3, dim::kAngle},
    UnitEntry{"deg", kDeg, dim::kAngle},
    UnitEntry{"rev", 2.0 * std::numbers::pi, dim::kAngle},
    UnitEntry{"turn", 2.0 * std::numbers::pi, dim::kAngle},
    UnitEntry{"s", 1.0, dim::kTime},
    UnitEntry{"ms", 1e-3, dim::kTime},
    UnitEntry{"us", 1e-6, dim::kTime},
    UnitEntry{"min", 60.0, dim::kTime},
    UnitEntry{"mL", 1e-6, dim::kVolume},
    UnitEntry{"ml", 1e-6, dim::kVolume},
    UnitEntry{"uL", 1e-9, dim::kVolume},
    UnitEntry{"ul", 1e-9, dim::kVolume},
    UnitEntry{"Hz", 1.0, dim::kFrequency},
    UnitEntry{"kHz", 1e3, dim::kFrequency},
    UnitEntry{"kg", 1.0, dim::kMass},
    UnitEntry{"g", 1e-3, dim::kMass},
    UnitEntry{"count", 1.0, Dimension{.count = 1}},
    UnitEntry{"cnt", 1.0, Dimension{.count = 1}},
};

Dimension Scaled(const Dimension& d, int power) {
  return {d.length * power, d.angle * power, d.time * power, d.mass * power, d.count * power};
}

Dimension Sum(const Dimension& a, const Dimension& b) {
  return {a.length + b.length, a.angle + b.angle, a.time + b.time, a.mass + b.mass,
          a.count + b.count};
}

std::string_view Trim(std::string_view s) {
  const auto first = s.find_first_not_of(" \t");
  if (first == std::string_view::npos) return {};
  const auto last = s.find_last_not_of(" \t");
  return s.substr(first, last - first + 1);
}

[[noreturn]] void Fail(std::string_view text, std::string_view why) {
  throw std::invalid_argument("'" + std::string(text) + "': " + std::string(why));
}

// Parses one factor "unit" or "unit^n" into its scale and dimension.
std::pair<double, Dimension> ParseFactor(std::string_view whole, std::string_view factor) {
  int power = 1;
  if (const auto caret = factor.find('^'); caret != std::string_view::npos) {
    const std::string_view exponent = factor.substr(caret + 1);
    const auto [ptr, ec] =
        std::from_chars(exponent.data(), exponent.data() + exponent.size(), power);
    if (ec != std::errc() || ptr != exponent.data() + exponent.size() || power == 0) {
      Fail(whole, "malformed unit power '" + std::string(factor) + "'");
    }
    factor = factor.substr(0, caret);
  }
  for (const UnitEntry& unit : kUnits) {
    if (unit.name == factor) {
      return {std::pow(unit.scale, power), Scaled(unit.dimension, power)};
    }
  }
  Fail(whole, "unknown unit '" + std::string(factor) +
                  "' (known: m mm um nm, rad mrad deg rev, s ms us, Hz kHz, kg g, count)");
}

}  // namespace

std::string DescribeDimension(const Dimension& d) {
  struct Named {
    Dimension dimension;
    std::string_view text;
  };
  static constexpr std::array kNamed = {
      Named{dim::kDimensionless, "a plain number"},
      Named{dim::kLength, "a length (m, mm, um, nm)"},
      Named{dim::kAngle, "an angle (deg, rad, mrad)"},
      Named{dim::kTime, "a time (s, ms, us, min)"},
      Named{dim::kVolume, "a volume (mL, uL, mm^3)"},
      Named{dim::kVolumeFlow, "a volume flow (mL/min, uL/s, mm^3/s)"},
      Named{dim::kFrequency, "a frequency (Hz, kHz)"},
      Named{dim::kMass, "a mass (kg, g)"},
      Named{dim::kLinearSpeed, "a linear speed (mm/s, m/s, um/s)"},
      Named{dim::kAngularSpeed, "an angular speed (deg/s, rad/s)"},
      Named{dim::kLinearAcceleration, "a linear acceleration (mm/s^2, m/s^2)"},
      Named{dim::kAngularAcceleration, "an angular acceleration (deg/s^2, rad/s^2)"},
      Named{dim::kLinearJerk, "a linear jerk (mm/s^3, m/s^3)"},
      Named{dim::kAngularJerk, "an angular jerk (deg/s^3, rad/s^3)"},
      Named{dim::kLengthPerCount, "a length per count (um/count, nm/count)"},
      Named{dim::kAnglePerCount, "an angle per count (deg/count)"},
      Named{dim::kLengthPerAngle, "a length per turn (mm/rev)"},
  };
  for (const Named& named : kNamed) {
    if (named.dimension == d) return std::string(named.text);
  }
  return "a quantity of dimension [L^" + std::to_string(d.length) + " A^" +
         std::to_string(d.angle) + " T^" + std::to_string(d.time) + " M^" + std::to_string(d.mass) +
         " N^" + std::to_string(d.count) + "]";
}

double ParseFiniteNumber(std::string_view text) {
  const std::string_view trimmed = Trim(text);
  double value = 0.0;
  const char* begin = trimmed.data();
  const char* end = trimmed.data() + trimmed.size();
  // from_chars rejects a leading '+'; accept it, as people write "+0.5 mm".
  if (begin != end && *begin == '+') ++begin;
  const auto [ptr, ec] = std::from_chars(begin, end, value);
  if (trimmed.empty() || ec != std::errc() || ptr != end) Fail(text, "not a number");
  if (!std::isfinite(value)) Fail(text, "not a finite number");
  return value;
}

Quantity ParseQuantity(std::string_view text) {
  const std::string_view trimmed = Trim(text);
  if (trimmed.empty()) Fail(text, "empty; expected a number with a unit");
  // The number is the longest prefix that from_chars accepts.
  const char* begin = trimmed.data();
  const char* end = trimmed.data() + trimmed.size();
  if (*begin == '+') ++begin;
  double value = 0.0;
  const auto [ptr, ec] = std::from_chars(begin, end, value);
  if (ec != std::errc() || ptr == begin) Fail(text, "does not start with a number");
  if (!std::isfinite(value)) Fail(text, "not a finite number");
  const std::string_view unit_text = Trim(std::string_view(ptr, end - ptr));
  Quantity q{value, dim::kDimensionless};
  if (unit_text.empty()) return q;

  // unit_text: factors joined by '*' or '.', one optional '/' separating the denominator.
  const auto slash = unit_text.find('/');
  const std::string_view numerator = unit_text.substr(0, slash);
  const std::string_view denominator =
      slash == std::string_view::npos ? std::string_view{} : unit_text.substr(slash + 1);
  if (slash != std::string_view::npos &&
      (denominator.empty() || denominator.find('/') != std::string_view::npos)) {
    Fail(text, "malformed unit '" + std::string(unit_text) + "'");
  }
  auto apply = [&](std::string_view part, int sign) {
    std::size_t start = 0;
    while (start <= part.size()) {
      const auto stop = part.find('*', start);
      const std::string_view factor =
          Trim(part.substr(start, stop == std::string_view::npos ? part.npos : stop - start));
      if (factor.empty()) Fail(text, "malformed unit '" + std::string(unit_text) + "'");
      const auto [scale, dimension] = ParseFactor(text, factor);
      q.value = sign > 0 ? q.value * scale : q.value / scale;
      q.dimension = Sum(q.dimension, Scaled(dimension, sign));
      if (stop == std::string_view::npos) break;
      start = stop + 1;
    }
  };
  apply(numerator, +1);
  if (!denominator.empty()) apply(denominator, -1);
  return q;
}

double ParseQuantityAs(std::string_view text, const Dimension& expected) {
  const Quantity q = ParseQuantity(text);
  if (!(q.dimension == expected)) {
    throw std::invalid_argument("'" + std::string(Trim(text)) + "' is " +
                                DescribeDimension(q.dimension) + ", expected " +
                                DescribeDimension(expected));
  }
  return q.value;
}

}  // namespace sclera
