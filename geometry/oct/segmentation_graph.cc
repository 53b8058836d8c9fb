#include "geometry/oct/segmentation_graph.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>

namespace sclera {
namespace {

constexpr double kMinusInf = -std::numeric_limits<double>::infinity();

void CheckArguments(const Eigen::MatrixXf& score, const ColumnBand& band,
                    const PathSearchOptions& options) {
  const auto columns = static_cast<std::size_t>(score.cols());
  if (band.lo.size() != columns || band.hi.size() != columns) {
    throw std::invalid_argument("path search: band has " + std::to_string(band.lo.size()) + "/" +
                                std::to_string(band.hi.size()) + " columns, expected " +
                                std::to_string(columns) + " (the score's column count)");
  }
  for (std::size_t x = 0; x < columns; ++x) {
    if (band.hi[x] >= band.lo[x] && (band.lo[x] < 0 || band.hi[x] >= score.rows())) {
      throw std::invalid_argument("path search: band of column " + std::to_string(x) + " is [" +
                                  std::to_string(band.lo[x]) + ", " + std::to_string(band.hi[x]) +
                                  "], expected rows within [0, " +
                                  std::to_string(score.rows() - 1) + "]");
    }
  }
  if (options.max_jump < 0) {
    throw std::invalid_argument("path search: max_jump is " + std::to_string(options.max_jump) +
                                ", expected ≥ 0");
  }
  if (!std::isfinite(options.jump_penalty) || options.jump_penalty < 0.0) {
    throw std::invalid_argument("path search: jump_penalty is " +
                                std::to_string(options.jump_penalty) +
                                ", expected a finite value ≥ 0");
  }
  if (!std::isfinite(options.restart_penalty) || options.restart_penalty < 0.0) {
    throw std::invalid_argument("path search: restart_penalty is " +
                                std::to_string(options.restart_penalty) +
                                ", expected a finite value ≥ 0");
  }
  if (std::isnan(options.absent_reward) || options.absent_reward == -kMinusInf) {
    throw std::invalid_argument("path search: absent_reward is " +
                                std::to_string(options.absent_reward) +
                                ", expected a finite value or −∞");
  }
}

}  // namespace

std::vector<int> FindBestPath(const Eigen::MatrixXf& score, const ColumnBand& band,
                              const PathSearchOptions& options) {
  PathSearchWorkspace workspace;
  return FindBestPath(score, band, options, &workspace);
}

std::vector<int> FindBestPath(const Eigen::MatrixXf& score, const ColumnBand& band,
                              const PathSearchOptions& options, PathSearchWorkspace* workspace) {
  CheckArguments(score, band, options);
  const int columns = static_cast<int>(score.cols());
  std::vector<int> path(static_cast<std::size_t>(columns), kAbsentRow);
  if (columns == 0) return path;

  const int jump = options.max_jump;
  const double lambda = options.jump_penalty;
  const double restart = options.restart_penalty;

  PathSearchWorkspace& ws = *workspace;
  // Back pointers of each column's present states (row − lo) and of its absent state.
  std::vector<std::int64_t>& offset = ws.offset;
  offset.resize(static_cast<std::size_t>(columns) + 1);
  offset[0] = 0;
  for (int x = 0; x < columns; ++x) {
    offset[x + 1] = offset[x] + std::max(0, band.hi[x] - band.lo[x] + 1);
  }
  std::vector<int>& from = ws.from;
  if (from.size() < static_cast<std::size_t>(offset[columns])) {
    from.resize(static_cast<std::size_t>(offset[columns]));
  }
  std::vector<int>& from_absent = ws.from_absent;
  from_absent.assign(static_cast<std::size_t>(columns), kAbsentRow);

  // Scratch sized once for the tallest band.
  int tallest = 0;
  for (int x = 0; x < columns; ++x) tallest = std::max(tallest, band.hi[x] - band.lo[x] + 1);
  const auto fit = [](auto& v, std::size_t n) {
    if (v.size() < n) v.resize(n);
  };
  const auto size = static_cast<std::size_t>(tallest);
  std::vector<double>& value_prev = ws.value_prev;
  std::vector<double>& value = ws.value;
  std::vector<double>& left = ws.left;
  std::vector<double>& right = ws.right;
  std::vector<int>& left_row = ws.left_row;
  std::vector<int>& right_row = ws.right_row;
  for (auto* v : {&value_prev, &value, &left, &right}) fit(*v, size);
  for (auto* v : {&left_row, &right_row}) fit(*v, size);
  // A monotone queue of rows (front: the best) in a plain array: rows enter once per pass.
  std::vector<int>& queue = ws.queue;
  fit(queue, static_cast<std::size_t>(score.rows()) + 1);
  // Small jumps: every predecessor is tried (cheaper than the queues for a handful of rows).
  constexpr int kBruteForceJump = 8;
  std::vector<double>& penalty = ws.penalty;
  penalty.resize(static_cast<std::size_t>(2 * jump + 1));
  for (int d = -jump; d <= jump; ++d) penalty[d + jump] = lambda * std::abs(d);
  int plo = 0, phi = -1;     // previous column's band
  double absent_prev = 0.0;  // a virtual absent column before the first

  const auto prev_at = [&](int row) { return value_prev[row - plo]; };

  for (int x = 0; x < columns; ++x) {
    const int lo = band.lo[x], hi = band.hi[x];
    const int n = std::max(0, hi - lo + 1);
    if (n > 0) {
      std::fill_n(left.begin(), n, kMinusInf);
      std::fill_n(left_row.begin(), n, kAbsentRow);
      if (phi >= plo && jump <= kBruteForceJump) {
        // left/left_row: the best predecessor, the lowest row among equals.
        for (int z = lo; z <= hi; ++z) {
          const int a = std::max(plo, z - jump), b = std::min(phi, z + jump);
          double best = kMinusInf;
          int best_row = kAbsentRow;
          for (int r = a; r <= b; ++r) {
            const double v = prev_at(r) - penalty[r - z + jump];
            if (v > best) {
              best = v;
              best_row = r;
            }
          }
          left[z - lo] = best;
          left_row[z - lo] = best_row;
        }
      } else if (phi >= plo) {
        std::fill_n(right.begin(), n, kMinusInf);
        std::fill_n(right_row.begin(), n, kAbsentRow);
        // Predecessors at or above the row: max of value(z') + λ z' over [z − J, z].
        int head = 0, tail = 0;
        int next = std::max(plo, lo - jump);
        for (int z = lo; z <= hi; ++z) {
          for (; next <= std::min(z, phi); ++next) {
            const double v = prev_at(next) + lambda * next;
            while (tail > head && prev_at(queue[tail - 1]) + lambda * queue[tail - 1] < v) --tail;
            queue[tail++] = next;
          }
          while (tail > head && queue[head] < z - jump) ++head;
          if (tail > head) {
            const int r = queue[head];
            left[z - lo] = prev_at(r) - lambda * (z - r);
            left_row[z - lo] = r;
          }
        }
        // Predecessors at or below the row: max of value(z') − λ z' over [z, z + J].
        head = tail = 0;
        next = std::min(phi, hi + jump);
        for (int z = hi; z >= lo; --z) {
          for (; next >= std::max(z, plo); --next) {
            const double v = prev_at(next) - lambda * next;
            while (tail > head && prev_at(queue[tail - 1]) - lambda * queue[tail - 1] <= v) --tail;
            queue[tail++] = next;
          }
          while (tail > head && queue[head] > z + jump) ++head;
          if (tail > head) {
            const int r = queue[head];
            right[z - lo] = prev_at(r) - lambda * (r - z);
            right_row[z - lo] = r;
          }
        }
        for (int i = 0; i < n; ++i) {
          if (right[i] > left[i]) {
            left[i] = right[i];
            left_row[i] = right_row[i];
          }
        }
      }
      const double from_gap = absent_prev - restart;
      for (int z = lo; z <= hi; ++z) {
        const int i = z - lo;
        double best = left[i];
        int best_row = left_row[i];
        if (best_row == kAbsentRow || from_gap > best) {
          best = from_gap;
          best_row = kAbsentRow;
        }
        const float s = score(z, x);
        value[i] = (std::isnan(s) ? kMinusInf : static_cast<double>(s)) + best;
        from[offset[x] + i] = best_row;
      }
    }
    // The absent state: reached from the previous absent state or its best present row.
    double best_prev = absent_prev;
    int best_prev_row = kAbsentRow;
    for (int z = plo; z <= phi; ++z) {
      if (prev_at(z) > best_prev) {
        best_prev = prev_at(z);
        best_prev_row = z;
      }
    }
    const double reward = n > 0 ? options.absent_reward : 0.0;
    absent_prev = reward + best_prev;
    from_absent[x] = best_prev_row;
    value_prev.swap(value);
    plo = lo;
    phi = hi;
  }

  // The best final state, then back along the pointers.
  double best = absent_prev;
  int row = kAbsentRow;
  for (int z = plo; z <= phi; ++z) {
    if (prev_at(z) > best) {
      best = prev_at(z);
      row = z;
    }
  }
  for (int x = columns - 1; x >= 0; --x) {
    path[x] = row;
    row = row == kAbsentRow ? from_absent[x] : from[offset[x] + (row - band.lo[x])];
  }
  return path;
}

}  // namespace sclera
