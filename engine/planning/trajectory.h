#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

namespace sclera {

/// A trajectory in configuration space as a uniform cubic B-spline: control points c_0 … c_{m−1}
/// (columns of `control`, m ≥ 4) at knot spacing h, duration T = (m − 3) h. Position is C²,
/// jerk piecewise constant. Its derivatives are B-splines of the control points' differences —
/// velocity of d_k = Δc_k / h, acceleration of e_k = Δ²c_k / h², jerk Δ³c_k / h³ on span k — so
/// by the convex-hull property bounding those differences bounds the derivative at every
/// instant, not only at samples. With the first three and the last three control points equal,
/// it starts and ends at rest (zero velocity and acceleration).
struct SplineTrajectory {
  Eigen::MatrixXd control;  ///< dofs × m
  double h = 0.0;           ///< knot spacing [s]

  [[nodiscard]] int dofs() const { return static_cast<int>(control.rows()); }
  [[nodiscard]] int points() const { return static_cast<int>(control.cols()); }
  [[nodiscard]] double duration() const { return (points() - 3) * h; }
  /// Position, velocity, acceleration and jerk at time t ∈ [0, T] (clamped outside); any output
  /// may be null.
  void Evaluate(double t, Eigen::VectorXd* q, Eigen::VectorXd* v = nullptr,
                Eigen::VectorXd* a = nullptr, Eigen::VectorXd* j = nullptr) const;
  /// The curve's point at knot k (t = k h), k = 0 … m − 3: (c_k + 4 c_{k+1} + c_{k+2}) / 6.
  [[nodiscard]] Eigen::VectorXd KnotPoint(int k) const;

  /// Bounds of |velocity|, |acceleration| and |jerk| per DOF over the whole trajectory from the
  /// control points (convex hull): what the optimizer constrains.
  [[nodiscard]] Eigen::VectorXd VelocityBound() const;
  [[nodiscard]] Eigen::VectorXd AccelerationBound() const;
  [[nodiscard]] Eigen::VectorXd JerkBound() const;

  /// A trajectory at rest at both ends through `waypoints` (columns; ≥ 2), its control points
  /// spread along the polyline by arc length (per DOF scaled by `scale`) in `points` control
  /// points (≥ 7), with knot spacing h. The curve follows the polyline within the control
  /// polygon's smoothing; an initial guess for the optimizer.
  [[nodiscard]] static SplineTrajectory Through(const Eigen::MatrixXd& waypoints,
                                                const Eigen::VectorXd& scale, int points, double h);
};

/// Samples of a trajectory at a fixed rate (1 kHz for execution): time, and per DOF position,
/// velocity and acceleration. The last sample is at the trajectory's end (a last step shorter than
/// a thousandth of the period merged into the one before).
struct TrajectorySamples {
  std::vector<double> t;    ///< [s]
  Eigen::MatrixXd q, v, a;  ///< dofs × samples
  [[nodiscard]] int size() const { return static_cast<int>(t.size()); }
};
[[nodiscard]] TrajectorySamples Sample(const SplineTrajectory& trajectory, double rate = 1000.0);

/// The trajectory slowed uniformly until its duration is a whole number N ≥ 1 of periods of
/// `rate` (its knot spacing scaled by k = N / (T · rate) ≥ 1, which scales velocities by 1/k,
/// accelerations by 1/k², jerks by 1/k³ and leaves the path as it is: every limit and margin
/// it kept still holds). Its samples (Sample) then fall on the grid k / rate from 0 to its end,
/// so that segments joined end to end stay on one grid (the trajectory file's one row per
/// period). A duration within 1e-9 of a period of a whole number is taken as whole. Returns k.
/// @throws std::invalid_argument for a rate ≤ 0.
double RoundUpToPeriods(SplineTrajectory* trajectory, double rate = 1000.0);

}  // namespace sclera
