#include "engine/planning/trajectory.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

namespace sclera {
namespace {

SplineTrajectory RandomSpline(std::uint64_t seed, int dofs, int points, double h) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  SplineTrajectory s;
  s.h = h;
  s.control.resize(dofs, points);
  for (int k = 0; k < points; ++k) {
    for (int i = 0; i < dofs; ++i) s.control(i, k) = n(rng);
  }
  return s;
}

TEST(SplineTrajectory, DerivativesAreThoseOfThePosition) {
  const SplineTrajectory s = RandomSpline(1, 3, 12, 0.05);
  const double e = 1e-6;
  for (double t = 0.013; t < s.duration() - 0.01; t += 0.0371) {
    Eigen::VectorXd q0, q1, v0, v1, a0, a1, v, a, j;
    s.Evaluate(t - e, &q0, &v0, &a0);
    s.Evaluate(t + e, &q1, &v1, &a1);
    s.Evaluate(t, nullptr, &v, &a, &j);
    EXPECT_LT(((q1 - q0) / (2 * e) - v).norm(), 1e-5 * (1 + v.norm())) << t;
    EXPECT_LT(((v1 - v0) / (2 * e) - a).norm(), 1e-4 * (1 + a.norm())) << t;
    // Jerk is constant on a span: compare with the span's acceleration slope away from knots.
    const double u = t / s.h - std::floor(t / s.h);
    if (u > 0.01 && u < 0.99) {
      EXPECT_LT(((a1 - a0) / (2 * e) - j).norm(), 1e-3 * (1 + j.norm())) << t;
    }
  }
  // Continuity of position, velocity and acceleration across the knots (C²).
  for (int k = 1; k < s.points() - 3; ++k) {
    Eigen::VectorXd qa, va, aa, qb, vb, ab;
    s.Evaluate(k * s.h - 1e-9, &qa, &va, &aa);
    s.Evaluate(k * s.h + 1e-9, &qb, &vb, &ab);
    EXPECT_LT((qa - qb).norm(), 1e-7);
    EXPECT_LT((va - vb).norm(), 1e-5);
    EXPECT_LT((aa - ab).norm(), 1e-4);
    EXPECT_LT((s.KnotPoint(k) - qa).norm(), 1e-7);
  }
}

TEST(SplineTrajectory, ControlPointBoundsHoldEverywhere) {
  for (std::uint64_t seed = 2; seed < 8; ++seed) {
    const SplineTrajectory s = RandomSpline(seed, 4, 20, 0.02);
    const Eigen::VectorXd vb = s.VelocityBound(), ab = s.AccelerationBound(), jb = s.JerkBound();
    for (double t = 0.0; t <= s.duration(); t += 1e-4) {
      Eigen::VectorXd v, a, j;
      s.Evaluate(t, nullptr, &v, &a, &j);
      for (int i = 0; i < 4; ++i) {
        EXPECT_LE(std::abs(v[i]), vb[i] * (1 + 1e-12));
        EXPECT_LE(std::abs(a[i]), ab[i] * (1 + 1e-12));
        EXPECT_LE(std::abs(j[i]), jb[i] * (1 + 1e-12));
      }
    }
  }
}

TEST(SplineTrajectory, ThroughWaypointsStartsAndEndsAtRest) {
  Eigen::MatrixXd w(2, 3);
  w << 0.0, 1.0, 1.0,  //
      0.0, 0.0, 2.0;
  const SplineTrajectory s = SplineTrajectory::Through(w, Eigen::Vector2d(1, 1), 30, 0.1);
  Eigen::VectorXd q, v, a;
  s.Evaluate(0.0, &q, &v, &a);
  EXPECT_LT((q - w.col(0)).norm(), 1e-12);
  EXPECT_LT(v.norm(), 1e-12);
  EXPECT_LT(a.norm(), 1e-12);
  s.Evaluate(s.duration(), &q, &v, &a);
  EXPECT_LT((q - w.col(2)).norm(), 1e-12);
  EXPECT_LT(v.norm(), 1e-12);
  EXPECT_LT(a.norm(), 1e-12);
  EXPECT_NEAR(s.duration(), 27 * 0.1, 1e-12);
  // The control polygon follows the polyline: every curve point within its bounding box.
  for (double t = 0; t <= s.duration(); t += 0.01) {
    s.Evaluate(t, &q);
    EXPECT_GE(q[0], -1e-12);
    EXPECT_LE(q[0], 1 + 1e-12);
    EXPECT_GE(q[1], -1e-12);
    EXPECT_LE(q[1], 2 + 1e-12);
  }
}

TEST(SplineTrajectory, SamplesAtTheRateEndOnTheLastInstant) {
  const SplineTrajectory s = RandomSpline(9, 2, 10, 0.0123);  // T = 86.1 ms
  const TrajectorySamples samples = Sample(s, 1000.0);
  ASSERT_EQ(samples.size(), 88);
  EXPECT_DOUBLE_EQ(samples.t.front(), 0.0);
  EXPECT_DOUBLE_EQ(samples.t.back(), s.duration());
  for (int k = 1; k + 1 < samples.size(); ++k)
    EXPECT_NEAR(samples.t[k] - samples.t[k - 1], 1e-3, 1e-12);
  Eigen::VectorXd q;
  s.Evaluate(0.05, &q);
  EXPECT_LT((samples.q.col(50) - q).norm(), 1e-12);
}

}  // namespace
}  // namespace sclera
