#pragma once

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace sclera {

/// Runs body(i) for every i in [0, n) on up to `max_threads` of the machine's cores (the calling
/// thread among them), handing out indices in order. Returns when every call has returned. The
/// first exception a call throws is rethrown here, after the others have finished; the indices
/// not yet handed out are then skipped. What each index computes must not depend on which thread
/// runs it, so that a result never depends on the machine.
template <typename Body>
void ParallelFor(std::int64_t n, const Body& body, unsigned max_threads = 16) {
  if (n <= 0) return;
  const std::int64_t threads = std::clamp<std::int64_t>(
      std::min<std::int64_t>(std::thread::hardware_concurrency(), max_threads), 1, n);
  if (threads == 1) {
    for (std::int64_t i = 0; i < n; ++i) body(i);
    return;
  }
  std::atomic<std::int64_t> next{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  const auto work = [&] {
    for (std::int64_t i = next++; i < n; i = next++) {
      try {
        body(i);
      } catch (...) {
        const std::lock_guard<std::mutex> lock(error_mutex);
        if (!error) error = std::current_exception();
        next = n;
      }
    }
  };
  std::vector<std::thread> pool;
  pool.reserve(static_cast<std::size_t>(threads - 1));
  for (std::int64_t t = 1; t < threads; ++t) pool.emplace_back(work);
  work();
  for (std::thread& t : pool) t.join();
  if (error) std::rethrow_exception(error);
}

}  // namespace sclera
