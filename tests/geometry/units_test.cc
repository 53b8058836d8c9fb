#include "geometry/io/units.h"

#include <cmath>
#include <numbers>
#include <stdexcept>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace sclera {
namespace {

using ::testing::HasSubstr;
using ::testing::MatchesRegex;

constexpr double kPi = std::numbers::pi;

TEST(Units, ConvertsToSi) {
  EXPECT_DOUBLE_EQ(ParseQuantityAs("0.2 mm", dim::kLength), 0.2e-3);
  EXPECT_DOUBLE_EQ(ParseQuantityAs("15 deg", dim::kAngle), 15.0 * kPi / 180.0);
  EXPECT_DOUBLE_EQ(ParseQuantityAs("1 um", dim::kLength), 1e-6);
  EXPECT_DOUBLE_EQ(ParseQuantityAs("1 \xC2\xB5m", dim::kLength), 1e-6);
  EXPECT_DOUBLE_EQ(ParseQuantityAs("0.5 mm/s", dim::kLinearSpeed), 0.5e-3);
  EXPECT_DOUBLE_EQ(ParseQuantityAs("300 deg/s^2", dim::kAngularAcceleration), 300.0 * kPi / 180.0);
  EXPECT_DOUBLE_EQ(ParseQuantityAs("3000 mm/s^3", dim::kLinearJerk), 3.0);
  EXPECT_DOUBLE_EQ(ParseQuantityAs("37.5 Hz", dim::kFrequency), 37.5);
  EXPECT_DOUBLE_EQ(ParseQuantityAs("1 kHz", dim::kFrequency), 1000.0);
  EXPECT_DOUBLE_EQ(ParseQuantityAs("1 ms", dim::kTime), 1e-3);
  EXPECT_DOUBLE_EQ(ParseQuantityAs("0.9 kg", dim::kMass), 0.9);
  EXPECT_DOUBLE_EQ(ParseQuantityAs("0.0054 deg/count", dim::kAnglePerCount), 0.0054 * kPi / 180.0);
  EXPECT_DOUBLE_EQ(ParseQuantityAs("0.255 um/count", dim::kLengthPerCount), 0.255e-6);
  // A lead of 1.219 mm per turn is 1.219 mm per 2π rad.
  EXPECT_DOUBLE_EQ(ParseQuantityAs("1.219 mm/rev", dim::kLengthPerAngle), 1.219e-3 / (2 * kPi));
  EXPECT_DOUBLE_EQ(ParseQuantityAs("-40 mm", dim::kLength), -0.04);
  EXPECT_DOUBLE_EQ(ParseQuantityAs("+2.5e-1 mm", dim::kLength), 0.25e-3);
  EXPECT_DOUBLE_EQ(ParseQuantityAs("100", dim::kDimensionless), 100.0);
  EXPECT_DOUBLE_EQ(ParseQuantityAs("  7mm ", dim::kLength), 7e-3);
  // Volumes and flows (an aspiration schedule): 1 mL = 1 cm³ = 10⁻⁶ m³, 1 min = 60 s.
  EXPECT_DOUBLE_EQ(ParseQuantityAs("2 min", dim::kTime), 120.0);
  EXPECT_DOUBLE_EQ(ParseQuantityAs("30 mL/min", dim::kVolumeFlow), 30e-6 / 60.0);
  EXPECT_DOUBLE_EQ(ParseQuantityAs("5 uL/s", dim::kVolumeFlow), 5e-9);
  EXPECT_DOUBLE_EQ(ParseQuantityAs("1000 mm^3", dim::kVolume), 1e-6);
  EXPECT_DOUBLE_EQ(ParseQuantityAs("1 ml", dim::kVolume),
                   ParseQuantityAs("1000 mm^3", dim::kVolume));
}

TEST(Units, WrongDimensionNamesWhatWasExpected) {
  try {
    (void)ParseQuantityAs("15 deg/s", dim::kLinearSpeed);
    FAIL() << "accepted an angular speed as a linear speed";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("'15 deg/s'"));
    EXPECT_THAT(e.what(), HasSubstr("an angular speed"));
    EXPECT_THAT(e.what(), HasSubstr("expected a linear speed"));
  }
  EXPECT_THROW((void)ParseQuantityAs("15", dim::kLength), std::invalid_argument);
  EXPECT_THROW((void)ParseQuantityAs("15 mm", dim::kAngle), std::invalid_argument);
}

TEST(Units, RejectsMalformedText) {
  const char* bad[] = {"",           "mm",    "abc",     "nan mm", "inf deg", "1e400 mm",
                       "3 furlongs", "3 mm/", "3 mm//s", "3 mm^x", "3 mm^0",  "1..2 mm"};
  for (const char* text : bad) {
    EXPECT_THROW((void)ParseQuantity(text), std::invalid_argument) << text;
  }
  try {
    (void)ParseQuantity("3 furlongs");
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), MatchesRegex(".*unknown unit 'furlongs'.*"));
  }
}

TEST(Units, PlainNumbers) {
  EXPECT_DOUBLE_EQ(ParseFiniteNumber("-12.5"), -12.5);
  EXPECT_DOUBLE_EQ(ParseFiniteNumber(" 3 "), 3.0);
  EXPECT_THROW((void)ParseFiniteNumber("NaN"), std::invalid_argument);
  EXPECT_THROW((void)ParseFiniteNumber("3 mm"), std::invalid_argument);
  EXPECT_THROW((void)ParseFiniteNumber(""), std::invalid_argument);
  EXPECT_THROW((void)ParseFiniteNumber("1,5"), std::invalid_argument);
}

}  // namespace
}  // namespace sclera
