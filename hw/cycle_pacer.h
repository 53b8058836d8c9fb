#pragma once

#include <cstdint>
#include <ctime>

namespace sclera {

/// Paces a loop at a fixed period on CLOCK_MONOTONIC: each WaitForNextCycle() sleeps until the
/// next absolute cycle boundary (clock_nanosleep with TIMER_ABSTIME, so that the period does
/// not drift with the loop's own run time). The simulated robot runs without it, as fast as the
/// host allows; a real-time run wraps its Exchange() calls in it.
class CyclePacer {
 public:
  /// The first boundary lies one `period` [s] after construction.
  /// @throws std::invalid_argument for a period that is not positive and finite.
  explicit CyclePacer(double period);

  /// Sleeps until the next boundary. Returns how many boundaries had already passed (0 when on
  /// time); after an overrun the schedule skips them instead of bursting to catch up.
  int WaitForNextCycle();

  /// Boundaries waited for so far.
  [[nodiscard]] std::int64_t cycles() const { return cycles_; }

 private:
  std::int64_t period_ns_ = 0;
  std::int64_t next_ns_ = 0;
  std::int64_t cycles_ = 0;
};

}  // namespace sclera
