#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

namespace sclera {

/// RMS, largest value and standard deviation of a set of errors (the paper's tables).
struct Spread {
  double rms = 0.0, max = 0.0, std = 0.0;
};

[[nodiscard]] inline Spread SpreadOf(const std::vector<double>& errors) {
  Spread s;
  if (errors.empty()) return s;
  double sum = 0.0, sum2 = 0.0;
  for (double x : errors) {
    sum += x;
    sum2 += x * x;
    s.max = std::max(s.max, x);
  }
  const double n = static_cast<double>(errors.size());
  s.rms = std::sqrt(sum2 / n);
  s.std = std::sqrt(std::max(0.0, sum2 / n - (sum / n) * (sum / n)));
  return s;
}

}  // namespace sclera
