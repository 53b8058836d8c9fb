#include "engine/planning/validation.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "engine/planning/motion_planner.h"
#include "tests/support/planning_scenes.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3;

// A straight move in `problem` from a to b, slowed to `tip_speed`, sampled at 1 kHz.
TrajectorySamples SlowStraightMove(const PlanningProblem& problem, const Configuration& a,
                                   const Configuration& b, double tip_speed) {
  const PlanningProblem from_a = problem.WithStart(a);
  SplineTrajectory t = StraightMotion(from_a, a, b);
  LimitTipSpeed(from_a, &t, tip_speed);
  return Sample(t);
}

const TrajectoryViolation* Find(const ValidationResult& r, const std::string& kind) {
  const auto it = std::find_if(r.violations.begin(), r.violations.end(),
                               [&](const TrajectoryViolation& v) { return v.kind == kind; });
  return it == r.violations.end() ? nullptr : &*it;
}

// A move of several seconds whose shaft sweeps through a post on the iris after its first
// second: the breach is found where the exact margin distance of the samples (evaluated here,
// sample by sample) first turns negative, though the samples before it are checked in other
// blocks; stopping at the first violation reports the same one and skips the report's figures.
TEST(ValidateTrajectory, FindsALateBreachWhereTheExactDistanceTurnsNegative) {
  test::SceneOptions o;
  o.posts = {{-1.0 * kMm, 0.0, 0.8 * kMm}};
  const auto scene = test::MakeAnteriorScene(o);
  const PlanningProblem sampler = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  const auto ends = test::AcrossAPost(*scene);
  ASSERT_TRUE(ends);
  const TrajectorySamples s = SlowStraightMove(sampler, ends->first, ends->second, 0.2 * kMm);
  ASSERT_GT(s.size(), 3000);
  int first = -1;
  for (int k = 0; k < s.size() && first < 0; ++k) {
    if (sampler.MarginDistance(s.q.col(k)) < 0.0) first = k;
  }
  ASSERT_GE(first, 0);
  ASSERT_GT(s.t[first], 1.0) << "the breach should lie beyond the first block of samples";

  const ValidationResult full = ValidateTrajectory(sampler, s);
  EXPECT_FALSE(full.valid);
  const TrajectoryViolation* clearance = Find(full, "clearance");
  ASSERT_NE(clearance, nullptr);
  // The exact check and the refined distance differ by their tolerance: a sample or two.
  EXPECT_NEAR(clearance->t, s.t[first], 3e-3);
  EXPECT_LT(clearance->value, clearance->limit);
  EXPECT_FALSE(full.clearance.empty());

  const ValidationResult stopped = ValidateTrajectory(sampler, s, {.stop_at_first = true});
  EXPECT_FALSE(stopped.valid);
  const TrajectoryViolation* first_found = Find(stopped, "clearance");
  ASSERT_NE(first_found, nullptr);
  EXPECT_DOUBLE_EQ(first_found->t, clearance->t);
  EXPECT_TRUE(stopped.clearance.empty());
}

// Breaches planted at known samples of a valid move, in different blocks: a velocity beyond its
// limit early, d3 beyond its travel late. Both are reported at their own times; stopping at the
// first reports only the early one.
TEST(ValidateTrajectory, ReportsEachKindAtItsFirstSampleAcrossTheMove) {
  const auto scene = test::MakeAnteriorScene();
  const PlanningProblem probe = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  std::mt19937_64 rng(11);
  std::optional<TrajectorySamples> s;
  for (int draw = 0; draw < 200 && !s; ++draw) {
    const auto a = test::RandomValidConfiguration(probe, rng);
    const auto b = test::RandomValidConfiguration(probe, rng);
    ASSERT_TRUE(a && b);
    if (!probe.CheckMotion(*a, *b).valid) continue;
    TrajectorySamples candidate = SlowStraightMove(probe, *a, *b, 0.5 * kMm);
    if (candidate.size() > 3000 && ValidateTrajectory(probe, candidate).valid) s = candidate;
  }
  ASSERT_TRUE(s) << "no valid straight move of more than 3 s among the seeded draws";
  const DofLimits& l = probe.limits();
  const int early = 400, late = s->size() - 300;
  s->v(kTheta1, early) = 2.0 * l.velocity[kTheta1];
  s->v(kTheta1, early + 1) = 3.0 * l.velocity[kTheta1];
  s->q(kD3, late) = l.upper[kD3] + 1e-3;

  const ValidationResult full = ValidateTrajectory(probe, *s);
  EXPECT_FALSE(full.valid);
  const TrajectoryViolation* velocity = Find(full, "velocity");
  ASSERT_NE(velocity, nullptr);
  EXPECT_DOUBLE_EQ(velocity->t, s->t[early]);
  EXPECT_NEAR(velocity->value, 2.0 * l.velocity[kTheta1] * 180.0 / M_PI, 1e-9);
  const TrajectoryViolation* position = Find(full, "position");
  ASSERT_NE(position, nullptr);
  EXPECT_DOUBLE_EQ(position->t, s->t[late]);
  EXPECT_EQ(position->what, PlanningProblem::DofFileName(kD3));
  EXPECT_NEAR(full.max_velocity[kTheta1], 3.0 * l.velocity[kTheta1], 1e-12);

  const ValidationResult stopped = ValidateTrajectory(probe, *s, {.stop_at_first = true});
  EXPECT_FALSE(stopped.valid);
  ASSERT_NE(Find(stopped, "velocity"), nullptr);
  EXPECT_DOUBLE_EQ(Find(stopped, "velocity")->t, s->t[early]);
  EXPECT_EQ(Find(stopped, "position"), nullptr);
}

// A valid move is validated alike either way: stopping at the first violation only stops early
// when there is one.
TEST(ValidateTrajectory, AValidMoveIsReportedAlikeWhenStoppingAtTheFirst) {
  const auto scene = test::MakeAnteriorScene();
  const PlanningProblem probe = scene->Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  std::mt19937_64 rng(12);
  for (int checked = 0, draw = 0; checked < 3 && draw < 200; ++draw) {
    const auto a = test::RandomValidConfiguration(probe, rng);
    const auto b = test::RandomValidConfiguration(probe, rng);
    ASSERT_TRUE(a && b);
    if (!probe.CheckMotion(*a, *b).valid) continue;
    const TrajectorySamples s = SlowStraightMove(probe, *a, *b, 1.0 * kMm);
    const ValidationResult full = ValidateTrajectory(probe, s);
    if (!full.valid) continue;
    ++checked;
    const ValidationResult stopped = ValidateTrajectory(probe, s, {.stop_at_first = true});
    EXPECT_TRUE(stopped.valid);
    EXPECT_EQ(stopped.samples, full.samples);
    EXPECT_EQ(stopped.max_rcm_error, full.max_rcm_error);
    EXPECT_EQ(stopped.max_velocity, full.max_velocity);
    EXPECT_EQ(stopped.max_acceleration, full.max_acceleration);
    ASSERT_EQ(stopped.clearance.size(), full.clearance.size());
    for (std::size_t c = 0; c < full.clearance.size(); ++c) {
      EXPECT_EQ(stopped.clearance[c].label, full.clearance[c].label);
      EXPECT_EQ(stopped.clearance[c].min_clearance, full.clearance[c].min_clearance);
      EXPECT_EQ(stopped.clearance[c].t, full.clearance[c].t);
      // The least over the samples is no more than at any one of them.
      for (int k = 0; k < s.size(); k += s.size() / 7) {
        EXPECT_LE(full.clearance[c].min_clearance,
                  probe.checker()
                          .Clearance(probe.ToolPose(s.q.col(k)), full.clearance[c].label)
                          .clearance +
                      1e-12);
      }
    }
  }
}

}  // namespace
}  // namespace sclera
