#pragma once

#include <vector>

namespace sclera {

/// The result of a closed-loop identification from a step response.
struct BandwidthIdentification {
  /// True when the gain fell 3 dB below its DC value below the Nyquist frequency.
  bool found = false;
  double bandwidth = 0.0;  ///< the −3 dB frequency of command → measured [Hz]
  /// The response's final change over the step's size (1 for a loop without steady error).
  double dc_gain = 0.0;
  /// The highest gain relative to DC over the band [dB]; above 0 a resonance peak.
  double peak_gain_db = 0.0;
  double peak_frequency = 0.0;  ///< where the peak gain is [Hz]
  /// The frequency response |H(f)| relative to DC [dB] on `frequency` [Hz], from 0 to Nyquist
  /// (the zero-padded FFT's bins).
  std::vector<double> frequency;
  std::vector<double> gain_db;
  /// The impulse response from the step on: h[n] = (y[n] − y[n−1]) / step size.
  std::vector<double> impulse_response;
};

/// Closed-loop identification as the paper did it ("Manipulator Dynamics"): a step command
/// and the measured response sampled at `sample_rate` [Hz] → the impulse response (the
/// response's difference from the step on, over the step's size) → its FFT (zero-padded,
/// OpenCV's cv::dft) → the frequency response relative to DC → the −3 dB frequency (linear
/// interpolation of the gain in dB between bins).
///
/// `command` holds one step: constant before sample n0, constant (another value) from n0 on.
/// The record should extend until the response has settled; what follows the record is taken
/// as settled.
/// @throws std::invalid_argument for sizes that differ, a non-positive rate, non-finite
///         samples, a command that is not one step, fewer than 16 samples from the step on, or a
///         response without net change.
[[nodiscard]] BandwidthIdentification IdentifyBandwidth(const std::vector<double>& command,
                                                        const std::vector<double>& measured,
                                                        double sample_rate);

}  // namespace sclera
