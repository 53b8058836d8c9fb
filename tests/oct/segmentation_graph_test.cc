#include "geometry/oct/segmentation_graph.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <random>
#include <regex>
#include <stdexcept>

#include <gtest/gtest.h>

namespace sclera {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// The objective FindBestPath maximizes, computed directly from its definition.
double Objective(const Eigen::MatrixXf& score, const std::vector<int>& path,
                 const PathSearchOptions& o) {
  double total = 0.0;
  for (std::size_t x = 0; x < path.size(); ++x) {
    const bool present = path[x] != kAbsentRow;
    const bool was = x > 0 && path[x - 1] != kAbsentRow;
    if (!present) {
      total += o.absent_reward;
      continue;
    }
    total += score(path[x], static_cast<int>(x));
    if (was) {
      const int jump = std::abs(path[x] - path[x - 1]);
      if (jump > o.max_jump) return -kInf;
      total -= o.jump_penalty * jump;
    } else {
      total -= o.restart_penalty;
    }
  }
  return total;
}

// Every path of a small problem, tried one by one.
double ExhaustiveBest(const Eigen::MatrixXf& score, const PathSearchOptions& o) {
  const int rows = static_cast<int>(score.rows()), columns = static_cast<int>(score.cols());
  std::vector<int> path(static_cast<std::size_t>(columns));
  double best = -kInf;
  std::function<void(int)> visit = [&](int x) {
    if (x == columns) {
      best = std::max(best, Objective(score, path, o));
      return;
    }
    for (int r = -1; r < rows; ++r) {
      path[x] = r;
      visit(x + 1);
    }
  };
  visit(0);
  return best;
}

TEST(FindBestPath, FollowsAKnownEdgeThroughNoise) {
  std::mt19937_64 rng(5);
  std::normal_distribution<float> noise(0.0f, 1.0f);
  const int rows = 60, columns = 80;
  Eigen::MatrixXf score(rows, columns);
  std::vector<int> truth(columns);
  for (int x = 0; x < columns; ++x) {
    truth[x] = 30 + static_cast<int>(std::lround(8.0 * std::sin(x / 9.0)));
    for (int z = 0; z < rows; ++z) score(z, x) = noise(rng);
    score(truth[x], x) += 5.0f;
  }
  PathSearchOptions o;
  o.max_jump = 1;
  o.jump_penalty = 0.1;
  EXPECT_EQ(FindBestPath(score, ColumnBand::Full(rows, columns), o), truth);
}

TEST(FindBestPath, MatchesAnExhaustiveSearchOnSmallProblems) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<float> u(-2.0f, 3.0f);
  for (int trial = 0; trial < 60; ++trial) {
    Eigen::MatrixXf score(4, 5);
    for (int i = 0; i < score.size(); ++i) score.data()[i] = u(rng);
    PathSearchOptions o;
    o.max_jump = trial % 3;
    o.jump_penalty = 0.3 * (trial % 4);
    o.absent_reward = (trial % 5 == 0) ? -kInf : 0.5 * (trial % 3);
    o.restart_penalty = 0.7 * (trial % 2);
    const std::vector<int> path = FindBestPath(score, ColumnBand::Full(4, 5), o);
    ASSERT_NEAR(Objective(score, path, o), ExhaustiveBest(score, o), 1e-9) << "trial " << trial;
  }
}

TEST(FindBestPath, LargeJumpsUseTheQueueAndStillMatchBruteForce) {
  // max_jump above the brute-force limit exercises the monotone-queue predecessor search.
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  const int rows = 40, columns = 30;
  Eigen::MatrixXf score(rows, columns);
  for (int i = 0; i < score.size(); ++i) score.data()[i] = u(rng);
  PathSearchOptions wide;
  wide.max_jump = 12;
  wide.jump_penalty = 0.05;
  const std::vector<int> a = FindBestPath(score, ColumnBand::Full(rows, columns), wide);
  for (int x = 1; x < columns; ++x) ASSERT_LE(std::abs(a[x] - a[x - 1]), 12);
  // Independent check by a plain O(rows² × columns) dynamic programme.
  std::vector<double> v(rows), next(rows);
  for (int z = 0; z < rows; ++z) v[z] = score(z, 0);
  for (int x = 1; x < columns; ++x) {
    for (int z = 0; z < rows; ++z) {
      double best = -kInf;
      for (int r = std::max(0, z - 12); r <= std::min(rows - 1, z + 12); ++r) {
        best = std::max(best, v[r] - 0.05 * std::abs(z - r));
      }
      next[z] = best + score(z, x);
    }
    v.swap(next);
  }
  EXPECT_NEAR(Objective(score, a, wide), *std::max_element(v.begin(), v.end()), 1e-4);
}

TEST(FindBestPath, LeavesColumnsWithoutAnEdgeAbsent) {
  const int rows = 20, columns = 50;
  Eigen::MatrixXf score = Eigen::MatrixXf::Constant(rows, columns, -1.0f);
  for (int x = 0; x < 30; ++x) score(7, x) = 10.0f;
  PathSearchOptions o;
  o.absent_reward = 2.0;
  o.restart_penalty = 5.0;
  const std::vector<int> path = FindBestPath(score, ColumnBand::Full(rows, columns), o);
  for (int x = 0; x < columns; ++x) EXPECT_EQ(path[x], x < 30 ? 7 : kAbsentRow) << x;
  // Without an absent state the surface is everywhere.
  o.absent_reward = -kInf;
  for (const int r : FindBestPath(score, ColumnBand::Full(rows, columns), o))
    EXPECT_NE(r, kAbsentRow);
}

TEST(FindBestPath, StaysInsideTheBandAndRespectsTheMaxJump) {
  const int rows = 30, columns = 40;
  Eigen::MatrixXf score = Eigen::MatrixXf::Zero(rows, columns);
  // The best row steps from 5 to 25 at column 20; a max jump of 2 makes the path ramp.
  for (int x = 0; x < columns; ++x) score(x < 20 ? 5 : 25, x) = 10.0f;
  ColumnBand band = ColumnBand::Full(rows, columns);
  band.lo[10] = 12;  // column 10 may only hold rows 12 … 14
  band.hi[10] = 14;
  PathSearchOptions o;
  o.max_jump = 2;
  const std::vector<int> path = FindBestPath(score, band, o);
  EXPECT_GE(path[10], 12);
  EXPECT_LE(path[10], 14);
  for (int x = 1; x < columns; ++x) EXPECT_LE(std::abs(path[x] - path[x - 1]), 2) << x;
  EXPECT_EQ(path[0], 5);
  EXPECT_EQ(path[columns - 1], 25);
}

TEST(FindBestPath, RejectsBadArguments) {
  const Eigen::MatrixXf score = Eigen::MatrixXf::Zero(10, 4);
  const ColumnBand full = ColumnBand::Full(10, 4);
  PathSearchOptions o;
  ColumnBand short_band = full;
  short_band.lo.pop_back();
  EXPECT_THROW(
      {
        try {
          (void)FindBestPath(score, short_band, o);
        } catch (const std::invalid_argument& e) {
          EXPECT_TRUE(std::regex_search(e.what(), std::regex("band has 3/4 columns, expected 4")));
          throw;
        }
      },
      std::invalid_argument);
  ColumnBand outside = full;
  outside.hi[2] = 10;
  EXPECT_THROW((void)FindBestPath(score, outside, o), std::invalid_argument);
  o.max_jump = -1;
  EXPECT_THROW((void)FindBestPath(score, full, o), std::invalid_argument);
  o = {};
  o.jump_penalty = -0.5;
  EXPECT_THROW((void)FindBestPath(score, full, o), std::invalid_argument);
  o = {};
  o.absent_reward = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW((void)FindBestPath(score, full, o), std::invalid_argument);
  o = {};
  o.restart_penalty = kInf;
  EXPECT_THROW((void)FindBestPath(score, full, o), std::invalid_argument);
}

}  // namespace
}  // namespace sclera
