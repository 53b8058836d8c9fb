#include "hw/identification.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <stdexcept>

#include <fmt/format.h>
#include <opencv2/core.hpp>

namespace sclera {

BandwidthIdentification IdentifyBandwidth(const std::vector<double>& command,
                                          const std::vector<double>& measured, double sample_rate) {
  if (command.size() != measured.size()) {
    throw std::invalid_argument(fmt::format("identification: {} command samples but {} measured",
                                            command.size(), measured.size()));
  }
  if (!(sample_rate > 0.0) || !std::isfinite(sample_rate)) {
    throw std::invalid_argument(
        fmt::format("identification: sample rate {} Hz is not positive", sample_rate));
  }
  for (std::size_t i = 0; i < command.size(); ++i) {
    if (!std::isfinite(command[i]) || !std::isfinite(measured[i])) {
      throw std::invalid_argument(fmt::format("identification: sample {} is not finite", i));
    }
  }
  if (command.empty()) throw std::invalid_argument("identification: no samples");

  // The step: the first change of the command, which must then hold its new value.
  const std::size_t n = command.size();
  std::size_t n0 = 0;
  while (n0 < n && command[n0] == command[0]) ++n0;
  if (n0 == n || n0 == 0) {
    throw std::invalid_argument("identification: the command has no step");
  }
  const double step = command[n0] - command[0];
  const double tolerance = 1e-9 * std::abs(step);
  for (std::size_t i = n0; i < n; ++i) {
    if (std::abs(command[i] - command[n0]) > tolerance) {
      throw std::invalid_argument(
          fmt::format("identification: the command changes again at sample {}; expected a "
                      "single step at sample {}",
                      i, n0));
    }
  }
  const std::size_t length = n - n0;
  if (length < 16) {
    throw std::invalid_argument(
        fmt::format("identification: {} samples from the step on; at least 16 are needed", length));
  }

  BandwidthIdentification r;
  r.impulse_response.resize(length);
  for (std::size_t i = 0; i < length; ++i) {
    r.impulse_response[i] = (measured[n0 + i] - measured[n0 + i - 1]) / step;
  }
  r.dc_gain = (measured[n - 1] - measured[n0 - 1]) / step;
  if (!(std::abs(r.dc_gain) > 1e-6)) {
    throw std::invalid_argument("identification: the response does not follow the step");
  }

  // Zero padding interpolates the transform of the (settled, hence finite) impulse response.
  const int padded =
      cv::getOptimalDFTSize(static_cast<int>(std::max<std::size_t>(16384, 8 * length)));
  cv::Mat h = cv::Mat::zeros(1, padded, CV_64F);
  for (std::size_t i = 0; i < length; ++i)
    h.at<double>(0, static_cast<int>(i)) = r.impulse_response[i];
  cv::Mat spectrum;
  cv::dft(h, spectrum, cv::DFT_COMPLEX_OUTPUT);

  const int bins = padded / 2 + 1;
  r.frequency.resize(bins);
  r.gain_db.resize(bins);
  const double dc = std::abs(r.dc_gain);
  for (int k = 0; k < bins; ++k) {
    const cv::Vec2d c = spectrum.at<cv::Vec2d>(0, k);
    const double gain = std::hypot(c[0], c[1]) / dc;
    r.frequency[k] = sample_rate * k / padded;
    r.gain_db[k] = 20.0 * std::log10(std::max(gain, 1e-300));
  }
  const auto peak = std::max_element(r.gain_db.begin(), r.gain_db.end());
  r.peak_gain_db = *peak;
  r.peak_frequency = r.frequency[peak - r.gain_db.begin()];

  const double minus_3db = -10.0 * std::log10(2.0);
  for (int k = 1; k < bins; ++k) {
    if (r.gain_db[k] <= minus_3db) {
      const double g0 = r.gain_db[k - 1], g1 = r.gain_db[k];
      const double s = g0 == g1 ? 0.0 : (g0 - minus_3db) / (g0 - g1);
      r.bandwidth = r.frequency[k - 1] + s * (r.frequency[k] - r.frequency[k - 1]);
      r.found = true;
      break;
    }
  }
  return r;
}

}  // namespace sclera
