#include "tasks/incision.h"

#include "tasks/globe.h"
#include "tasks/shape_fit.h"

#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

#include <Eigen/Dense>

namespace sclera {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

}  // namespace

LimbusFit FindLimbus(const GeometricScan& scan) {
  LimbusFit fit;
  const GeometricSurface* ca = scan.Find("cornea_anterior");
  const GeometricSurface* cp = scan.Find("cornea_posterior");
  const GeometricSurface* ia = scan.Find("iris_anterior");
  if (ca == nullptr || cp == nullptr || ia == nullptr) {
    fit.why = "the scan lacks the cornea's front or back or the iris' front";
    return fit;
  }
  const LateralGrid& g = scan.grid;
  // The apex: the vertex of z = a + b x + c y + d (x² + y²) fitted to the cornea's front, then
  // refitted twice over the samples within 3 mm of the vertex found (a dome is a paraboloid
  // only near its apex; a region centred on it keeps the fit unbiased).
  Eigen::Vector2d apex = Eigen::Vector2d::Zero();
  for (int pass = 0; pass < 3; ++pass) {
    std::vector<Eigen::Vector4d> rows;
    std::vector<double> z;
    for (std::int64_t n = 0; n < g.size(); ++n) {
      if (!std::isfinite(ca->z[n])) continue;
      const double x = g.X(n % g.nx), y = g.Y(n / g.nx);
      if (pass > 0 && std::hypot(x - apex.x(), y - apex.y()) > 3e-3) continue;
      rows.emplace_back(1.0, x, y, x * x + y * y);
      z.push_back(ca->z[n]);
    }
    if (rows.size() < 10) {
      fit.why = "too little of the cornea's front was seen to find its apex";
      return fit;
    }
    Eigen::MatrixXd A(rows.size(), 4);
    Eigen::VectorXd b(rows.size());
    for (std::size_t k = 0; k < rows.size(); ++k) {
      A.row(static_cast<Eigen::Index>(k)) = rows[k].transpose();
      b(static_cast<Eigen::Index>(k)) = z[k];
    }
    const Eigen::Vector4d p = A.colPivHouseholderQr().solve(b);
    if (!(p(3) > 0.0)) {
      fit.why = "the cornea's front is not a dome";
      return fit;
    }
    apex = Eigen::Vector2d(-p(1) / (2 * p(3)), -p(2) / (2 * p(3)));
  }
  // Along rays from the apex: the chamber angle.
  constexpr int kRays = 72;
  constexpr double kMeet = 60e-6, kEnd = 0.3e-3;
  const double step = 0.5 * std::min(g.dx, g.dy);
  std::vector<Eigen::Vector2d> angle;
  for (int k = 0; k < kRays; ++k) {
    const double phi = 2 * std::numbers::pi * k / kRays;
    const Eigen::Vector2d dir(std::cos(phi), std::sin(phi));
    bool iris_seen = false;
    double last_gap = kNaN, last_r = 0.0;
    for (double r = 0.5e-3;; r += step) {
      const Eigen::Vector2d q = apex + r * dir;
      const double back = SurfaceDepthInA(scan, *cp, q.x(), q.y());
      if (!std::isfinite(back)) break;  // out of the field (or the cornea unseen)
      const double iris = SurfaceDepthInA(scan, *ia, q.x(), q.y());
      if (std::isfinite(iris)) {
        iris_seen = true;
        last_gap = iris - back;
        last_r = r;
        if (last_gap <= kMeet) {
          angle.push_back(q);
          break;
        }
      } else if (iris_seen) {
        // The iris ended: at the angle if it had nearly met the cornea.
        if (last_gap <= kEnd) angle.push_back(apex + last_r * dir);
        break;
      }
    }
  }
  fit.apex_M = (scan.X_MA * Eigen::Vector3d(apex.x(), apex.y(), 0.0)).head<2>();
  fit.points = static_cast<int>(angle.size());
  if (angle.size() < 12) {
    fit.why = "the chamber angle was seen on only " + std::to_string(angle.size()) + " of " +
              std::to_string(kRays) + " rays from the apex (at least 12 are needed)";
    return fit;
  }
  const auto circle = FitSphere<2>(angle);
  if (!circle) {
    fit.why = "the chamber angle's points fit no circle";
    return fit;
  }
  const Eigen::Vector2d centre = circle->first;
  fit.radius = circle->second;
  double sum2 = 0.0;
  for (const Eigen::Vector2d& q : angle) {
    const double e = (q - centre).norm() - fit.radius;
    sum2 += e * e;
  }
  fit.rms_residual = std::sqrt(sum2 / static_cast<double>(angle.size()));
  fit.centre_A = centre;
  fit.centre_M = (scan.X_MA * Eigen::Vector3d(centre.x(), centre.y(), 0.0)).head<2>();
  fit.ok = true;
  return fit;
}

IncisionPlacement PlaceIncision(const IncisionSpec& spec, const GeometricScan& scan, EyeKind kind) {
  IncisionPlacement out;
  if (spec.site == IncisionSite::kPoint) {
    out.p_M = spec.p_M;
    out.ok = true;
    return out;
  }
  if (spec.site == IncisionSite::kParsPlana && kind == EyeKind::kPosterior) {
    return PlaceParsPlanaIncision(spec, FitGlobe(scan));
  }
  if (spec.site == IncisionSite::kParsPlana || kind != EyeKind::kAnterior) {
    out.why = std::string("a ") + std::string(ToString(spec.site)) + " incision is placed " +
              (kind == EyeKind::kAnterior
                   ? "on a posterior scan's globe; an anterior scan places limbus incisions"
                   : "from the limbus, which a posterior scan does not show; use pars_plana") +
              " or give the incision as a point (site: point)";
    return out;
  }
  const LimbusFit limbus = FindLimbus(scan);
  if (!limbus.ok) {
    out.why = "no limbus: " + limbus.why;
    return out;
  }
  // In A, where the limbus was fitted: the azimuth's direction (about z_M) taken into the
  // grid's lateral plane.
  const Eigen::Vector3d dir_A =
      scan.X_MA.rotation().transpose() *
      Eigen::Vector3d(std::cos(spec.azimuth), std::sin(spec.azimuth), 0.0);
  const Eigen::Vector2d dir = dir_A.head<2>().normalized();
  const double r = limbus.radius - spec.from_limbus;
  const double x = limbus.centre_A.x() + r * dir.x(), y = limbus.centre_A.y() + r * dir.y();
  const double front = SurfaceDepthInA(scan, *scan.Find("cornea_anterior"), x, y);
  const double back = SurfaceDepthInA(scan, *scan.Find("cornea_posterior"), x, y);
  if (!std::isfinite(front) || !std::isfinite(back)) {
    out.why = "the cornea was not seen at the incision's place";
    return out;
  }
  out.p_M = scan.X_MA * Eigen::Vector3d(x, y, 0.5 * (front + back));
  out.ok = true;
  return out;
}

}  // namespace sclera
