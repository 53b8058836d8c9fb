#pragma once

// Peak-memory measurement for the benchmarks (Linux /proc).
#include <cmath>
#include <fstream>
#include <string>

namespace sclera::bench {

/// A field of /proc/self/status in bytes ("VmHWM", "VmRSS"); NaN when absent.
inline double StatusBytes(const std::string& field) {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(field + ":", 0) == 0) return std::stod(line.substr(field.size() + 1)) * 1024.0;
  }
  return NAN;
}

/// Resets VmHWM to the current RSS (Linux ≥ 4.0); false when not allowed.
inline bool ResetPeak() {
  std::ofstream out("/proc/self/clear_refs");
  out << "5";
  out.flush();
  return static_cast<bool>(out);
}

}  // namespace sclera::bench
