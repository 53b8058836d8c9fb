#include "hw/identification.h"

#include <cmath>
#include <numbers>
#include <stdexcept>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace sclera {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kRate = 1000.0;

// Step command at sample n0 and the analytic unit step response y(t) of a known system,
// sampled at 1 kHz (t measured from the step).
template <typename Response>
void Sample(Response y, int n0, int n, std::vector<double>* command,
            std::vector<double>* measured) {
  for (int i = 0; i < n; ++i) {
    command->push_back(i < n0 ? 0.0 : 1.0);
    measured->push_back(i < n0 ? 0.0 : y((i - n0) / kRate));
  }
}

// −3 dB of ω_n²/(s² + 2ζω_n s + ω_n²) over f_n, from |H|² = 1/2.
double SecondOrderBandwidthRatio(double zeta) {
  const double b = 1.0 - 2.0 * zeta * zeta;
  return std::sqrt(b + std::sqrt(b * b + 1.0));
}

TEST(IdentifyBandwidth, FirstOrderLoop) {
  const double fc = 20.0, a = 2.0 * kPi * fc;
  std::vector<double> command, measured;
  Sample([&](double t) { return 1.0 - std::exp(-a * t); }, 50, 1000, &command, &measured);
  const BandwidthIdentification r = IdentifyBandwidth(command, measured, kRate);
  ASSERT_TRUE(r.found);
  EXPECT_NEAR(r.bandwidth, fc, 0.01 * fc);
  EXPECT_NEAR(r.dc_gain, 1.0, 1e-6);
  EXPECT_LT(r.peak_gain_db, 1e-9);  // a first-order loop has no peak
  // The impulse response is the step response's difference.
  EXPECT_NEAR(r.impulse_response[1], 1.0 - std::exp(-a / kRate), 1e-12);
}

TEST(IdentifyBandwidth, CriticallyDampedSecondOrderLoop) {
  for (double bandwidth : {13.0, 18.0, 37.5}) {
    const double wn = 2.0 * kPi * bandwidth / SecondOrderBandwidthRatio(1.0);
    std::vector<double> command, measured;
    Sample([&](double t) { return 1.0 - (1.0 + wn * t) * std::exp(-wn * t); }, 20, 1000, &command,
           &measured);
    const BandwidthIdentification r = IdentifyBandwidth(command, measured, kRate);
    ASSERT_TRUE(r.found);
    EXPECT_NEAR(r.bandwidth, bandwidth, 0.02 * bandwidth) << bandwidth;
    EXPECT_LT(r.peak_gain_db, 0.01);
  }
}

TEST(IdentifyBandwidth, ResonantLoopShowsItsPeak) {
  const double zeta = 0.2, fn = 15.0, wn = 2.0 * kPi * fn;
  const double wd = wn * std::sqrt(1.0 - zeta * zeta);
  std::vector<double> command, measured;
  Sample(
      [&](double t) {
        return 1.0 -
               std::exp(-zeta * wn * t) *
                   (std::cos(wd * t) + zeta / std::sqrt(1.0 - zeta * zeta) * std::sin(wd * t));
      },
      10, 2000, &command, &measured);
  const BandwidthIdentification r = IdentifyBandwidth(command, measured, kRate);
  ASSERT_TRUE(r.found);
  // Peak 1/(2ζ√(1−ζ²)) = 2.55 (8.1 dB) at f_n·√(1 − 2ζ²).
  const double peak_db = 20.0 * std::log10(1.0 / (2.0 * zeta * std::sqrt(1.0 - zeta * zeta)));
  EXPECT_NEAR(r.peak_gain_db, peak_db, 0.3);
  EXPECT_NEAR(r.peak_frequency, fn * std::sqrt(1.0 - 2.0 * zeta * zeta), 0.3);
  EXPECT_NEAR(r.bandwidth, fn * SecondOrderBandwidthRatio(zeta), 0.02 * fn);
}

TEST(IdentifyBandwidth, StepOfAnySizeAndSign) {
  const double a = 2.0 * kPi * 10.0;
  std::vector<double> command, measured;
  for (int i = 0; i < 800; ++i) {
    command.push_back(i < 30 ? 5.0 : 5.0 - 0.25);
    measured.push_back(i < 30 ? 5.0 : 5.0 - 0.25 * (1.0 - std::exp(-a * (i - 30) / kRate)));
  }
  const BandwidthIdentification r = IdentifyBandwidth(command, measured, kRate);
  EXPECT_NEAR(r.bandwidth, 10.0, 0.1);
  EXPECT_NEAR(r.dc_gain, 1.0, 1e-6);
}

TEST(IdentifyBandwidth, RejectsWhatIsNotAStepResponse) {
  using ::testing::HasSubstr;
  const std::vector<double> flat(100, 1.0);
  std::vector<double> step(100, 0.0);
  for (int i = 10; i < 100; ++i) step[i] = 1.0;
  try {
    (void)IdentifyBandwidth(flat, flat, kRate);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("no step"));
  }
  std::vector<double> two_steps = step;
  two_steps[50] = 2.0;
  try {
    (void)IdentifyBandwidth(two_steps, step, kRate);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("changes again at sample 50"));
  }
  EXPECT_THROW((void)IdentifyBandwidth(step, flat, kRate), std::invalid_argument);  // no change
  EXPECT_THROW((void)IdentifyBandwidth(step, std::vector<double>(99, 0.0), kRate),
               std::invalid_argument);
  EXPECT_THROW((void)IdentifyBandwidth(step, step, 0.0), std::invalid_argument);
  std::vector<double> late(100, 0.0);
  for (int i = 90; i < 100; ++i) late[i] = 1.0;
  EXPECT_THROW((void)IdentifyBandwidth(late, late, kRate), std::invalid_argument);  // < 16
  std::vector<double> nan = step;
  nan[20] = std::nan("");
  EXPECT_THROW((void)IdentifyBandwidth(step, nan, kRate), std::invalid_argument);
}

}  // namespace
}  // namespace sclera
