#include "engine/planning/validation.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <limits>
#include <optional>
#include <vector>

#include <fmt/format.h>

#include "geometry/math/parallel.h"

namespace sclera {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// The unit a DOF's rate is written in: "deg/s" or "mm/s" with `suffix` ("", "^2").
std::string RateUnit(int i, const char* suffix) {
  const bool length = i == kD3 || i >= kArmDofs;
  return fmt::format("{}/s{}", length ? "mm" : "deg", suffix);
}

}  // namespace

std::string TrajectoryViolation::Describe() const {
  return fmt::format("at t = {:.3f} s: {} {} {:.6g} beyond its limit {:.6g}", t, what, kind, value,
                     limit);
}

ValidationResult ValidateTrajectory(const PlanningProblem& problem,
                                    const TrajectorySamples& samples,
                                    const ValidationOptions& options) {
  ValidationResult r;
  const int n = problem.dofs();
  const DofLimits& l = problem.limits();
  const int count = samples.size();
  r.samples = count;
  r.max_velocity = Eigen::VectorXd::Zero(n);
  r.max_acceleration = Eigen::VectorXd::Zero(n);
  std::vector<std::string> dof_names(n);
  for (int i = 0; i < n; ++i) dof_names[i] = PlanningProblem::DofFileName(i);
  constexpr double kRel = 1e-9;
  // The margin distance is 1-Lipschitz; bounds step by √3, room for the tolerance within which a
  // validity query may overstate it (as ToolCollisionChecker's searches do).
  constexpr double kLipschitz = 1.7320508075688772;
  const ToolCollisionChecker& checker = problem.checker();
  // The samples are checked in blocks of kBlock on the machine's cores, each block on its own
  // (its first sample an anchor), then merged in time order: the first violation of each kind
  // is the serial one's, and the blocks, being fixed, make the result the same on any machine.
  constexpr int kBlock = 1000;
  const int blocks = std::max(1, (count + kBlock - 1) / kBlock);
  struct Block {
    bool valid = true;
    std::vector<std::string> keys;
    std::vector<TrajectoryViolation> violations;  // the first of each kind in the block
    Eigen::VectorXd max_velocity, max_acceleration;
    double max_rcm_error = 0.0;
    std::optional<TrajectoryViolation> motion;  // the block's first chord that fails
  };
  std::vector<Block> parts(blocks);
  // Per sample: a certified lower bound of the margin distance (≥ 0 once the sample is known to
  // keep every margin) and the anchor sample whose bound it came from.
  std::vector<double> bound(count, -kInf), rcm_error(count, kInf);
  std::vector<int> anchor(count, -1);
  // When stopping at the first violation: the earliest block known to break the contract (the
  // blocks after it need not finish).
  std::atomic<std::int64_t> first_failed{std::numeric_limits<std::int64_t>::max()};
  const auto fail = [&](std::int64_t block) {
    std::int64_t known = first_failed.load();
    while (block < known && !first_failed.compare_exchange_weak(known, block)) {
    }
  };
  ParallelFor(blocks, [&](std::int64_t block) {
    Block& part = parts[block];
    part.max_velocity = Eigen::VectorXd::Zero(n);
    part.max_acceleration = Eigen::VectorXd::Zero(n);
    const auto report = [&](double t, const std::string& kind, const std::string& what,
                            double value, double limit) {
      part.valid = false;
      if (options.stop_at_first) fail(block);
      const std::string key = kind + "/" + what;
      if (std::find(part.keys.begin(), part.keys.end(), key) != part.keys.end()) return;
      part.keys.push_back(key);
      part.violations.push_back({t, kind, what, value, limit});
    };
    int ball = -1;  // the current anchor
    double ball_bound = -kInf;
    RigidTransform ball_pose;
    const int end = std::min<int>(count, static_cast<int>(block + 1) * kBlock);
    for (int k = static_cast<int>(block) * kBlock; k < end; ++k) {
      if (options.stop_at_first && (!part.valid || first_failed.load() < block)) break;
      const double t = samples.t[k];
      const Configuration x = samples.q.col(k);
      if (!x.allFinite() || !samples.v.col(k).allFinite() || !samples.a.col(k).allFinite()) {
        report(t, "not_finite", "sample", 0.0, 0.0);
        continue;
      }
      for (int i = 0; i < n; ++i) {
        const std::string& name = dof_names[i];
        const double q = x[i], v = std::abs(samples.v(i, k)), a = std::abs(samples.a(i, k));
        part.max_velocity[i] = std::max(part.max_velocity[i], v);
        part.max_acceleration[i] = std::max(part.max_acceleration[i], a);
        if (q < l.lower[i] - kRel * std::abs(l.lower[i])) {
          report(t, "position", name, PlanningProblem::DofToFileUnits(i, q),
                 PlanningProblem::DofToFileUnits(i, l.lower[i]));
        }
        if (q > l.upper[i] + kRel * std::abs(l.upper[i])) {
          report(t, "position", name, PlanningProblem::DofToFileUnits(i, q),
                 PlanningProblem::DofToFileUnits(i, l.upper[i]));
        }
        if (v > l.velocity[i] * (1.0 + kRel)) {
          report(t, "velocity", name + " [" + RateUnit(i, "") + "]",
                 PlanningProblem::DofToFileUnits(i, v),
                 PlanningProblem::DofToFileUnits(i, l.velocity[i]));
        }
        if (a > l.acceleration[i] * (1.0 + kRel)) {
          report(t, "acceleration", name + " [" + RateUnit(i, "^2") + "]",
                 PlanningProblem::DofToFileUnits(i, a),
                 PlanningProblem::DofToFileUnits(i, l.acceleration[i]));
        }
      }
      const double rcm = problem.RcmError(x);
      part.max_rcm_error = std::max(part.max_rcm_error, rcm);
      rcm_error[k] = rcm;
      if (rcm > problem.rcm_bound())
        report(t, "rcm", "rcm_mm", rcm * 1e3, problem.rcm_bound() * 1e3);
      // Every margin at this sample and on the chord from the previous one. Where every tool
      // point lies within δ of where it was at the anchor — its displacement between the two
      // poses plus the chord's own motion bound (ToolMotionBound of one sample's joint
      // difference) — margins hold while L δ stays below the anchor's certified bound: the
      // margin distance is L-Lipschitz in a tool point's position (where the port's exemption
      // ends, within its small radius of the RCM, the shaft's crossing of the port's sphere moves
      // less than the tool's points do). Otherwise the sample becomes the anchor: its own
      // certified bound, and where that is negative the exact check decides.
      const RigidTransform X = problem.ToolPose(x);
      if (ball >= 0) {
        const double delta = checker.MaxDisplacement(ball_pose, X) +
                             ToolMotionBound(x - samples.q.col(k - 1).eval());
        const double inherited = ball_bound - kLipschitz * delta;
        if (inherited >= 0.0) {
          bound[k] = inherited;
          anchor[k] = ball;
          continue;
        }
      }
      double b = checker.MarginDistanceBound(X);
      Tissue label = Tissue::kUnknown;
      if (!(b >= 0.0)) {
        if (checker.IsValid(X, &label)) {
          b = 0.0;  // every margin kept, by the exact check
        } else {
          const double d = problem.MarginDistance(x, &label);
          report(t, "clearance", std::string(ToString(label)),
                 (d + checker.model().margin(label)) * 1e3, checker.model().margin(label) * 1e3);
        }
      }
      bound[k] = b;
      anchor[k] = k;
      ball = k;
      ball_bound = b;
      ball_pose = X;
    }
  });
  std::vector<std::string> seen;
  for (const Block& part : parts) {
    if (options.stop_at_first && !r.valid) break;
    if (!part.valid) r.valid = false;
    for (std::size_t j = 0; j < part.violations.size(); ++j) {
      if (std::find(seen.begin(), seen.end(), part.keys[j]) != seen.end()) continue;
      seen.push_back(part.keys[j]);
      r.violations.push_back(part.violations[j]);
    }
    r.max_velocity = r.max_velocity.cwiseMax(part.max_velocity);
    r.max_acceleration = r.max_acceleration.cwiseMax(part.max_acceleration);
    r.max_rcm_error = std::max(r.max_rcm_error, part.max_rcm_error);
  }
  // Between the samples, once every sample keeps the contract. A sample inside an anchor's ball
  // brought the chord to it in too (its motion bound was counted). Otherwise any tool point
  // moves at most δ along the chord, so the margin distance there stays above
  // (b_k + b_{k+1} − L δ) / 2, and the RCM error below max(e_k, e_{k+1}) + δ / 2. Only an
  // interval those bounds do not clear goes to the continuous check; the first that fails is
  // reported.
  if (r.valid) {
    ParallelFor(blocks, [&](std::int64_t block) {
      const int end = std::min<int>(count - 1, static_cast<int>(block + 1) * kBlock);
      for (int k = static_cast<int>(block) * kBlock; k < end; ++k) {
        if (first_failed.load() < block) return;  // an earlier chord fails: it is the one reported
        const double delta = ToolMotionBound(samples.q.col(k + 1) - samples.q.col(k));
        const bool rcm_clear =
            std::max(rcm_error[k], rcm_error[k + 1]) + 0.5 * delta <= problem.rcm_bound();
        const bool tissue_clear = (anchor[k + 1] >= 0 && anchor[k + 1] != k + 1) ||
                                  0.5 * (bound[k] + bound[k + 1] - kLipschitz * delta) >= 0.0;
        if (rcm_clear && tissue_clear) continue;
        const MotionCheck m = problem.CheckMotion(samples.q.col(k), samples.q.col(k + 1));
        if (!m.valid) {
          const double t = samples.t[k] + m.s * (samples.t[k + 1] - samples.t[k]);
          parts[block].motion = TrajectoryViolation{t, "motion", std::string(ToString(m.label)),
                                                    m.margin_distance * 1e3, 0.0};
          fail(block);
          return;
        }
      }
    });
    for (const Block& part : parts) {
      if (!part.motion) continue;
      r.valid = false;
      r.violations.push_back(*part.motion);
      break;
    }
  }

  if (options.stop_at_first && !r.valid) return r;

  // Each obstacle label's least clearance over the samples: every `kStride`-th sample, then
  // golden section over the samples about each coarse local minimum within kNear of the least
  // coarse value (clearance along a smooth motion varies smoothly between such minima).
  constexpr double kNear = 20e-6;  // [m]
  // Every 20 ms, or 64 coarse samples over a long motion.
  const int kStride = std::max(20, count / 64);
  std::vector<int> coarse;
  for (int k = 0; k < count; k += kStride) coarse.push_back(k);
  if (!coarse.empty() && coarse.back() != count - 1) coarse.push_back(count - 1);
  std::vector<RigidTransform> poses(coarse.size());
  for (std::size_t c = 0; c < coarse.size(); ++c)
    poses[c] = problem.ToolPose(samples.q.col(coarse[c]));
  // One label per core at a time.
  std::vector<Tissue> labels;
  for (const Tissue label : checker.model().labels())
    if (checker.obstacles().contains(label)) labels.push_back(label);
  std::vector<LabelClearanceSummary> summaries(labels.size());
  ParallelFor(static_cast<std::int64_t>(labels.size()), [&](std::int64_t j) {
    const Tissue label = labels[j];
    std::vector<double> value(coarse.size());
    LabelClearanceSummary& s = summaries[j];
    s.label = label;
    s.margin = checker.model().margin(label);
    s.min_clearance = kInf;
    const auto at = [&](int k) {
      return checker.Clearance(problem.ToolPose(samples.q.col(k)), label).clearance;
    };
    const auto consider = [&](int k, double v) {
      if (v < s.min_clearance) {
        s.min_clearance = v;
        s.t = samples.t[k];
      }
    };
    double least = kInf;
    for (std::size_t c = 0; c < coarse.size(); ++c) {
      value[c] = checker.Clearance(poses[c], label).clearance;
      consider(coarse[c], value[c]);
      least = std::min(least, value[c]);
    }
    for (std::size_t c = 0; c < coarse.size() && std::isfinite(least); ++c) {
      const bool local = (c == 0 || value[c] <= value[c - 1]) &&
                         (c + 1 == coarse.size() || value[c] <= value[c + 1]);
      if (!local || value[c] > least + kNear) continue;
      // Golden section over the samples between the neighbours, the last few enumerated.
      int lo = coarse[c == 0 ? c : c - 1], hi = coarse[c + 1 == coarse.size() ? c : c + 1];
      const auto inner = [&](int from, int to, bool left) {
        const int step = static_cast<int>(std::lround(0.3819660112501051 * (to - from)));
        return left ? from + step : to - step;
      };
      int x1 = inner(lo, hi, true), x2 = inner(lo, hi, false);
      double f1 = at(x1), f2 = at(x2);
      consider(x1, f1);
      consider(x2, f2);
      while (hi - lo > 4 && x1 < x2) {
        if (f1 <= f2) {
          hi = x2;
          x2 = x1;
          f2 = f1;
          x1 = std::min(inner(lo, hi, true), x2 - 1);
          f1 = at(x1);
          consider(x1, f1);
        } else {
          lo = x1;
          x1 = x2;
          f1 = f2;
          x2 = std::max(inner(lo, hi, false), x1 + 1);
          f2 = at(x2);
          consider(x2, f2);
        }
      }
      for (int k = lo; k <= hi; ++k) consider(k, at(k));
    }
  });
  for (const LabelClearanceSummary& s : summaries)
    if (std::isfinite(s.min_clearance)) r.clearance.push_back(s);
  return r;
}

}  // namespace sclera
