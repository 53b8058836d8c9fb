#include "engine/planning/trajectory.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace sclera {

void SplineTrajectory::Evaluate(double t, Eigen::VectorXd* q, Eigen::VectorXd* v,
                                Eigen::VectorXd* a, Eigen::VectorXd* j) const {
  const int spans = points() - 3;
  const double T = duration();
  const double tc = std::clamp(t, 0.0, T);
  int i = std::min(spans - 1, static_cast<int>(std::floor(tc / h)));
  i = std::max(i, 0);
  const double u = tc / h - i;
  const auto c0 = control.col(i), c1 = control.col(i + 1), c2 = control.col(i + 2),
             c3 = control.col(i + 3);
  if (q != nullptr) {
    const double u2 = u * u, u3 = u2 * u, w = 1.0 - u;
    *q = (w * w * w * c0 + (3 * u3 - 6 * u2 + 4) * c1 + (-3 * u3 + 3 * u2 + 3 * u + 1) * c2 +
          u3 * c3) /
         6.0;
  }
  if (v != nullptr) {
    // The quadratic B-spline of d_k = Δc_k / h.
    const double w = 1.0 - u;
    *v = (0.5 * w * w * (c1 - c0) + (-u * u + u + 0.5) * (c2 - c1) + 0.5 * u * u * (c3 - c2)) / h;
  }
  if (a != nullptr) {
    *a = ((1.0 - u) * (c2 - 2 * c1 + c0) + u * (c3 - 2 * c2 + c1)) / (h * h);
  }
  if (j != nullptr) *j = (c3 - 3 * c2 + 3 * c1 - c0) / (h * h * h);
}

Eigen::VectorXd SplineTrajectory::KnotPoint(int k) const {
  return (control.col(k) + 4.0 * control.col(k + 1) + control.col(k + 2)) / 6.0;
}

Eigen::VectorXd SplineTrajectory::VelocityBound() const {
  Eigen::VectorXd b = Eigen::VectorXd::Zero(dofs());
  for (int k = 0; k + 1 < points(); ++k) {
    b = b.cwiseMax((control.col(k + 1) - control.col(k)).cwiseAbs() / h);
  }
  return b;
}

Eigen::VectorXd SplineTrajectory::AccelerationBound() const {
  Eigen::VectorXd b = Eigen::VectorXd::Zero(dofs());
  for (int k = 0; k + 2 < points(); ++k) {
    b = b.cwiseMax((control.col(k + 2) - 2 * control.col(k + 1) + control.col(k)).cwiseAbs() /
                   (h * h));
  }
  return b;
}

Eigen::VectorXd SplineTrajectory::JerkBound() const {
  Eigen::VectorXd b = Eigen::VectorXd::Zero(dofs());
  for (int k = 0; k + 3 < points(); ++k) {
    b = b.cwiseMax(
        (control.col(k + 3) - 3 * control.col(k + 2) + 3 * control.col(k + 1) - control.col(k))
            .cwiseAbs() /
        (h * h * h));
  }
  return b;
}

SplineTrajectory SplineTrajectory::Through(const Eigen::MatrixXd& waypoints,
                                           const Eigen::VectorXd& scale, int points, double h) {
  if (waypoints.cols() < 2) throw std::invalid_argument("a trajectory needs ≥ 2 waypoints");
  if (points < 7) throw std::invalid_argument("a trajectory needs ≥ 7 control points");
  const int n = static_cast<int>(waypoints.cols());
  std::vector<double> s(n, 0.0);
  for (int k = 1; k < n; ++k) {
    s[k] = s[k - 1] + (waypoints.col(k) - waypoints.col(k - 1)).cwiseQuotient(scale).norm();
  }
  SplineTrajectory out;
  out.h = h;
  out.control.resize(waypoints.rows(), points);
  // Three at rest at each end; the others spread evenly in arc length.
  const int free = points - 5;  // control points 2 … points − 3 span the path
  for (int c = 0; c < points; ++c) {
    const int k = std::clamp(c - 2, 0, free);
    const double target = s.back() * static_cast<double>(k) / free;
    int seg = 0;
    while (seg + 1 < n - 1 && s[seg + 1] < target) ++seg;
    const double len = s[seg + 1] - s[seg];
    const double f = len > 0.0 ? std::clamp((target - s[seg]) / len, 0.0, 1.0) : 0.0;
    out.control.col(c) = (1.0 - f) * waypoints.col(seg) + f * waypoints.col(seg + 1);
  }
  return out;
}

TrajectorySamples Sample(const SplineTrajectory& trajectory, double rate) {
  TrajectorySamples s;
  const double T = trajectory.duration();
  // A last step shorter than a thousandth of the period (a duration a hair over a whole number
  // of periods, from the margins kept on limits) is merged into the one before: the last sample
  // sits at the end, at most that much more than a period after the one before it.
  const int n = static_cast<int>(std::ceil(T * rate - 1e-3)) + 1;
  s.t.resize(n);
  s.q.resize(trajectory.dofs(), n);
  s.v.resize(trajectory.dofs(), n);
  s.a.resize(trajectory.dofs(), n);
  Eigen::VectorXd q, v, a;
  for (int k = 0; k < n; ++k) {
    const double t = k + 1 == n ? T : std::min(T, k / rate);
    s.t[k] = t;
    trajectory.Evaluate(t, &q, &v, &a);
    s.q.col(k) = q;
    s.v.col(k) = v;
    s.a.col(k) = a;
  }
  return s;
}

double RoundUpToPeriods(SplineTrajectory* trajectory, double rate) {
  if (!(rate > 0.0)) throw std::invalid_argument("RoundUpToPeriods: the rate must be positive");
  const double periods = trajectory->duration() * rate;
  const double whole = std::max(1.0, std::ceil(periods - 1e-9));
  if (!(periods > 0.0)) return 1.0;
  const double k = whole / periods;
  // Set from the whole number itself, so that the duration is N / rate to the last bit or two.
  trajectory->h = whole / (rate * (trajectory->points() - 3));
  return k;
}

}  // namespace sclera
