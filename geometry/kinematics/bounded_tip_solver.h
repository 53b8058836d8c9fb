#pragma once

#include <algorithm>
#include <cmath>

#include <Eigen/Core>
#include <Eigen/LU>

#include "geometry/kinematics/ik_result.h"
#include "geometry/kinematics/joint_limits.h"

namespace sclera::internal {

/// Bound-constrained Levenberg–Marquardt on the tip position over (θ1, θ2, d3), θ4 held at
/// q_start[3]. `tip(q, &p, &J)` writes the tip position p and its 3×3 Jacobian J with respect
/// to (θ1, θ2, d3). Joints stay inside `limits` at every iterate (projection onto the box, with
/// joints whose gradient pushes outward held on their bound), so the result is either the
/// target or a point of the in-limits workspace where no feasible direction brings the tip
/// closer — the nearest reachable tip, locally. Allocation-free.
template <typename TipFunction>
[[nodiscard]] IkResult SolveTipPositionBounded(const TipFunction& tip,
                                               const Eigen::Vector3d& target,
                                               const JointVector& q_start,
                                               const JointLimits& limits,
                                               const IkOptions& options) {
  IkResult result;
  JointVector q = limits.Clamp(q_start);
  Eigen::Vector3d p;
  Eigen::Matrix3d J;
  tip(q, &p, &J);
  Eigen::Vector3d r = p - target;
  double cost = r.squaredNorm();
  double lambda = 1e-9;
  bool stationary = false;
  int it = 0;
  for (; it < options.max_iterations; ++it) {
    if (std::sqrt(cost) <= options.tolerance) break;
    const Eigen::Vector3d g = J.transpose() * r;
    // Joints on a bound whose descent direction leaves the box are held there.
    Eigen::Vector3d free = Eigen::Vector3d::Ones();
    for (int i = 0; i < 3; ++i) {
      const bool at_lower = q[i] <= limits.lower[i] + options.limit_tolerance;
      const bool at_upper = q[i] >= limits.upper[i] - options.limit_tolerance;
      if ((at_lower && g[i] > 0.0) || (at_upper && g[i] < 0.0)) free[i] = 0.0;
    }
    const Eigen::Vector3d g_free = g.cwiseProduct(free);
    // Stationary on the box: the projected gradient vanishes relative to the problem's scale.
    if (g_free.norm() <= 1e-15 * (J.norm() * std::sqrt(cost) + 1e-300)) {
      stationary = true;
      break;
    }
    const Eigen::Matrix3d H = J.transpose() * J;
    bool improved = false;
    while (lambda < 1e12) {
      Eigen::Matrix3d A = H;
      for (int i = 0; i < 3; ++i) {
        // Marquardt scaling with a floor, so a zero column (a singular direction) stays solvable.
        A(i, i) += lambda * (H(i, i) + 1e-12);
        if (free[i] == 0.0) {
          A.row(i).setZero();
          A.col(i).setZero();
          A(i, i) = 1.0;
        }
      }
      const Eigen::Vector3d step = A.partialPivLu().solve(-g_free).cwiseProduct(free);
      JointVector q_new = q;
      q_new.head<3>() += step;
      q_new = limits.Clamp(q_new);
      Eigen::Vector3d p_new;
      Eigen::Matrix3d J_new;
      tip(q_new, &p_new, &J_new);
      const Eigen::Vector3d r_new = p_new - target;
      const double cost_new = r_new.squaredNorm();
      if (cost_new < cost) {
        q = q_new;
        p = p_new;
        J = J_new;
        r = r_new;
        cost = cost_new;
        lambda = std::max(lambda * 0.1, 1e-12);
        improved = true;
        break;
      }
      lambda *= 10.0;
    }
    if (!improved) {
      // No feasible step lowers the distance: a (local) nearest point on the box.
      stationary = true;
      break;
    }
  }
  result.q = q;
  result.p_tip = p;
  result.error = std::sqrt(cost);
  result.iterations = it;
  if (result.error <= options.tolerance) {
    const bool on_limit = (q - limits.lower).head<3>().minCoeff() <= options.limit_tolerance ||
                          (limits.upper - q).head<3>().minCoeff() <= options.limit_tolerance;
    result.status = on_limit ? IkStatus::kAtLimit : IkStatus::kConverged;
  } else {
    result.status = stationary ? IkStatus::kUnreachable : IkStatus::kNotConverged;
  }
  return result;
}

}  // namespace sclera::internal
