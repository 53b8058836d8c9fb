#pragma once

#include <cmath>
#include <limits>
#include <optional>
#include <utility>
#include <vector>

#include <Eigen/Dense>

#include "geometry/anatomy/optical_correction.h"

namespace sclera {

/// The sphere (N = 3) or circle (N = 2) fitted to points by algebraic least squares (Kåsa:
/// |p|² + a·p + b = 0, linear in a and b; centre −a/2, radius² = |a|²/4 − b), taken about the
/// points' mean for conditioning. Its centre and radius; nullopt when the points fit none.
template <int N>
[[nodiscard]] std::optional<std::pair<Eigen::Matrix<double, N, 1>, double>> FitSphere(
    const std::vector<Eigen::Matrix<double, N, 1>>& points) {
  using Vector = Eigen::Matrix<double, N, 1>;
  if (points.size() < N + 1) return std::nullopt;
  Vector mean = Vector::Zero();
  for (const Vector& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  Eigen::MatrixXd A(points.size(), N + 1);
  Eigen::VectorXd rhs(points.size());
  for (std::size_t k = 0; k < points.size(); ++k) {
    const Vector q = points[k] - mean;
    A.row(static_cast<Eigen::Index>(k)).template head<N>() = q.transpose();
    A(static_cast<Eigen::Index>(k), N) = 1.0;
    rhs(static_cast<Eigen::Index>(k)) = -q.squaredNorm();
  }
  const Eigen::VectorXd s = A.colPivHouseholderQr().solve(rhs);
  const Vector a = s.template head<N>();
  const double r2 = 0.25 * a.squaredNorm() - s(N);
  if (!(r2 > 0.0)) return std::nullopt;
  return std::make_pair(Vector(mean - 0.5 * a), std::sqrt(r2));
}

/// A sphere fitted to points in the geometric sense: FitSphere's algebraic fit refined by
/// Gauss–Newton on the residuals |p − c| − R, with the residuals' RMS and largest magnitude.
struct SphereFit {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double radius = 0.0;
  double rms_residual = 0.0;
  double max_residual = 0.0;
  /// At least 90 % of the points lie deeper (+z) than the centre: a bowl seen from its
  /// centre's side (a fundus, a posterior capsule), not a dome.
  bool bowl = false;
};
[[nodiscard]] inline std::optional<SphereFit> FitSphereGeometric(
    const std::vector<Eigen::Vector3d>& points) {
  const auto sphere = FitSphere<3>(points);
  if (!sphere) return std::nullopt;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  Eigen::Vector3d c = sphere->first - mean;
  double R = sphere->second;
  for (int iteration = 0; iteration < 10; ++iteration) {
    Eigen::MatrixXd J(points.size(), 4);
    Eigen::VectorXd e(points.size());
    for (std::size_t k = 0; k < points.size(); ++k) {
      const Eigen::Vector3d d = points[k] - mean - c;
      const double len = d.norm();
      e(static_cast<Eigen::Index>(k)) = len - R;
      J.row(static_cast<Eigen::Index>(k)) << -d.x() / len, -d.y() / len, -d.z() / len, -1.0;
    }
    const Eigen::Vector4d step = J.colPivHouseholderQr().solve(-e);
    c += step.head<3>();
    R += step(3);
    if (step.norm() < 1e-12) break;
  }
  SphereFit fit;
  fit.centre = c + mean;
  fit.radius = R;
  double sum2 = 0.0;
  for (const Eigen::Vector3d& p : points) {
    const double e = (p - fit.centre).norm() - R;
    sum2 += e * e;
    fit.max_residual = std::max(fit.max_residual, std::abs(e));
  }
  fit.rms_residual = std::sqrt(sum2 / static_cast<double>(points.size()));
  std::size_t deeper = 0;
  for (const Eigen::Vector3d& p : points) deeper += p.z() > fit.centre.z() ? 1 : 0;
  fit.bowl = deeper * 10 >= points.size() * 9;
  return fit;
}

/// A surface's depth at (x, y) of the scan's grid frame A, bilinear over the four nodes about it;
/// NaN where any of them is absent, or outside the grid.
[[nodiscard]] inline double SurfaceDepthInA(const GeometricScan& scan, const GeometricSurface& s,
                                            double x, double y) {
  const LateralGrid& g = scan.grid;
  const double u = (x - g.x0) / g.dx, v = (y - g.y0) / g.dy;
  if (!(u >= 0.0 && v >= 0.0 && u <= static_cast<double>(g.nx - 1) &&
        v <= static_cast<double>(g.ny - 1))) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  const std::int64_t i = std::min<std::int64_t>(static_cast<std::int64_t>(u), g.nx - 2);
  const std::int64_t j = std::min<std::int64_t>(static_cast<std::int64_t>(v), g.ny - 2);
  const double fu = u - static_cast<double>(i), fv = v - static_cast<double>(j);
  const double z00 = s.z[g.Index(i, j)], z10 = s.z[g.Index(i + 1, j)], z01 = s.z[g.Index(i, j + 1)],
               z11 = s.z[g.Index(i + 1, j + 1)];
  return (1 - fv) * ((1 - fu) * z00 + fu * z10) + fv * ((1 - fu) * z01 + fu * z11);
}

}  // namespace sclera
