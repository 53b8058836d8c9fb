#include "hw/cycle_pacer.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <stdexcept>

namespace sclera {
namespace {

std::int64_t NowNs() {
  timespec t{};
  clock_gettime(CLOCK_MONOTONIC, &t);
  return static_cast<std::int64_t>(t.tv_sec) * 1'000'000'000 + t.tv_nsec;
}

}  // namespace

CyclePacer::CyclePacer(double period) {
  if (!(period > 0.0) || !std::isfinite(period) || period > 3600.0) {
    throw std::invalid_argument("cycle pacer: the period must be positive and finite");
  }
  period_ns_ = std::max<std::int64_t>(1, std::llround(period * 1e9));
  next_ns_ = NowNs() + period_ns_;
}

int CyclePacer::WaitForNextCycle() {
  timespec deadline{};
  deadline.tv_sec = static_cast<time_t>(next_ns_ / 1'000'000'000);
  deadline.tv_nsec = static_cast<long>(next_ns_ % 1'000'000'000);
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &deadline, nullptr) == EINTR) {
  }
  ++cycles_;
  const std::int64_t now = NowNs();
  int missed = 0;
  next_ns_ += period_ns_;
  if (now >= next_ns_) {
    missed = static_cast<int>((now - next_ns_) / period_ns_) + 1;
    next_ns_ += static_cast<std::int64_t>(missed) * period_ns_;
  }
  return missed;
}

}  // namespace sclera
