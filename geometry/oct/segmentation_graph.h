#pragma once

#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>

namespace sclera {

/// Row of a path in a column where the surface is absent.
inline constexpr int kAbsentRow = -1;

/// The rows a surface may occupy in each column of a B-scan: lo[x] … hi[x], inclusive. A column
/// with hi[x] < lo[x] cannot hold the surface (the path is absent there).
struct ColumnBand {
  std::vector<int> lo;
  std::vector<int> hi;

  /// Every row of every column of a rows × columns image.
  [[nodiscard]] static ColumnBand Full(int rows, int columns) {
    return {std::vector<int>(static_cast<std::size_t>(columns), 0),
            std::vector<int>(static_cast<std::size_t>(columns), rows - 1)};
  }
};

/// Smoothness and presence rules of a path (score units are the score image's, e.g. dB).
struct PathSearchOptions {
  /// Largest row change between neighbouring columns of one run [rows], ≥ 0.
  int max_jump = 1;
  /// Cost per row of change between neighbouring columns [score units], ≥ 0.
  double jump_penalty = 0.0;
  /// Reward of a column left without the surface [score units]. −∞ (the default): the surface
  /// is present in every column whose band is not empty.
  double absent_reward = -std::numeric_limits<double>::infinity();
  /// Cost of each run of present columns (so that short runs in noise do not pay) [score units].
  double restart_penalty = 0.0;
};

/// Scratch memory of FindBestPath, kept between calls so that repeated searches (one per
/// surface and B-scan) do not allocate.
struct PathSearchWorkspace {
  std::vector<int> from, from_absent, queue, left_row, right_row;
  std::vector<std::int64_t> offset;
  std::vector<double> value, value_prev, left, right, penalty;
};

/// The globally best path across the columns of `score` (rows = depth samples, columns =
/// A-scans of one B-scan): the row r(x) ∈ band(x) of each column, or kAbsentRow, maximizing
///   Σ_present score(r(x), x) − jump_penalty · Σ |r(x) − r(x − 1)| + absent_reward · #absent
///   − restart_penalty · #runs,
/// with |r(x) − r(x − 1)| ≤ max_jump between neighbouring present columns. This is the
/// minimum-cost path through the graph of Chiu et al., "Automatic segmentation of seven retinal
/// layers in SDOCT images congruent with expert manual segmentation", Opt. Express 18 (2010),
/// with its edge weights taken from the score and its moves limited to max_jump rows, solved
/// exactly by dynamic programming column by column (each column's best predecessor found with
/// sliding-window maxima, so the cost is O(rows × columns) whatever max_jump). Ties go to the
/// lowest row. Deterministic.
/// @throws std::invalid_argument when the band's size is not the score's column count, a band
///         reaches outside the rows, max_jump < 0, a penalty is negative or not finite, or
///         absent_reward is NaN or +∞.
[[nodiscard]] std::vector<int> FindBestPath(const Eigen::MatrixXf& score, const ColumnBand& band,
                                            const PathSearchOptions& options);

/// The same, with caller-owned scratch memory. @throws as above.
[[nodiscard]] std::vector<int> FindBestPath(const Eigen::MatrixXf& score, const ColumnBand& band,
                                            const PathSearchOptions& options,
                                            PathSearchWorkspace* workspace);

}  // namespace sclera
