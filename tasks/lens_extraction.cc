#include "tasks/lens_extraction.h"

#include "tasks/shape_fit.h"

#include <cmath>
#include <limits>
#include <numbers>
#include <optional>

#include <Eigen/Dense>

namespace sclera {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The scan's surface sampled at (x, y) in M: its depth along z_A at the grid point under
// (x, y) (the scans here are posed with z_A along z_M), in M; NaN where absent or outside.
double SurfaceDepth(const GeometricScan& scan, const GeometricSurface& s, double x, double y) {
  const Eigen::Vector3d p_A = scan.X_MA.inverse() * Eigen::Vector3d(x, y, 0.0);
  const double z_A = SurfaceDepthInA(scan, s, p_A.x(), p_A.y());
  return (scan.X_MA * Eigen::Vector3d(p_A.x(), p_A.y(), z_A)).z();
}

// A point the sweep may visit: inside the capsulorhexis, below the lens' front (where it is
// seen) and at least the margin inside the fitted posterior capsule (its sphere: the distance
// from inside is the radius less the distance from the centre).
bool InSweepRegion(const LensExtractionSpec& spec, const GeometricScan& scan,
                   const GeometricSurface& front_surface, const CapsuleFit& capsule,
                   const Eigen::Vector2d& axis_M, double capsule_margin, const Eigen::Vector3d& p) {
  if ((p.head<2>() - axis_M).norm() > spec.capsulorhexis_radius) return false;
  const double front = SurfaceDepth(scan, front_surface, p.x(), p.y());
  const double back = capsule.Depth(p.x(), p.y());
  return std::isfinite(front) && std::isfinite(back) && p.z() >= front && p.z() <= back &&
         capsule.Clearance(p) >= capsule_margin;
}

}  // namespace

double CapsuleFit::Depth(double x, double y) const {
  const double r2 =
      (x - centre_M.x()) * (x - centre_M.x()) + (y - centre_M.y()) * (y - centre_M.y());
  if (!ok || r2 > radius * radius) return kNaN;
  return centre_M.z() + std::sqrt(radius * radius - r2);
}

double CapsuleFit::Clearance(const Eigen::Vector3d& p_M) const {
  return ok ? radius - (p_M - centre_M).norm() : kNaN;
}

CapsuleFit FitPosteriorCapsule(const GeometricScan& scan, const Eigen::Vector2d& axis_M,
                               double radius) {
  CapsuleFit fit;
  const GeometricSurface* lp = scan.Find("lens_posterior");
  if (lp == nullptr) {
    fit.why = "the scan has no lens_posterior surface";
    return fit;
  }
  std::vector<Eigen::Vector3d> points;
  for (std::int64_t n = 0; n < scan.grid.size(); ++n) {
    if (!std::isfinite(lp->z[n])) continue;
    const Eigen::Vector3d p_M =
        scan.X_MA *
        Eigen::Vector3d(scan.grid.X(n % scan.grid.nx), scan.grid.Y(n / scan.grid.nx), lp->z[n]);
    if ((p_M.head<2>() - axis_M).norm() <= radius) points.push_back(p_M);
  }
  fit.samples = static_cast<int>(points.size());
  if (points.size() < 20) {
    fit.why = "only " + std::to_string(points.size()) +
              " posterior capsule samples within the capsulorhexis (at least 20 are needed)";
    return fit;
  }
  const std::optional<SphereFit> sphere = FitSphereGeometric(points);
  if (!sphere) {
    fit.why = "the posterior capsule samples fit no sphere";
    return fit;
  }
  fit.centre_M = sphere->centre;
  fit.radius = sphere->radius;
  fit.rms_residual = sphere->rms_residual;
  fit.max_residual = sphere->max_residual;
  // A posterior capsule bulges backward: the samples lie on the sphere's deeper half.
  if (!sphere->bowl) {
    fit.why = "the fitted sphere's centre is not in front of the posterior capsule (not a bowl)";
    return fit;
  }
  fit.ok = true;
  return fit;
}

std::vector<SweepLayer> PlanLensSweep(const LensExtractionSpec& spec, const GeometricScan& scan,
                                      const CapsuleFit& capsule, const Eigen::Vector2d& axis_M,
                                      double capsule_margin) {
  std::vector<SweepLayer> layers;
  const GeometricSurface* la = scan.Find("lens_anterior");
  if (la == nullptr || !capsule.ok) return layers;
  const double R = spec.capsulorhexis_radius, h = spec.track_spacing;
  const auto inside = [&](const Eigen::Vector3d& p) {
    return InSweepRegion(spec, scan, *la, capsule, axis_M, capsule_margin, p);
  };
  // The track candidates of one layer, in sweep order.
  const auto track = [&](double z) {
    std::vector<Eigen::Vector3d> t;
    if (spec.pattern == SweepPattern::kSpiral) {
      // Archimedean, r = h θ / 2π, from the axis out; arc steps of at most h.
      for (double theta = 0.0;;) {
        const double r = h * theta / (2 * std::numbers::pi);
        if (r > R) break;
        t.emplace_back(axis_M.x() + r * std::cos(theta), axis_M.y() + r * std::sin(theta), z);
        // The arc's length per radian is hypot(r, h / 2π); near the axis that changes fast, so
        // the step is also held to a quarter radian.
        theta += std::min(h / std::hypot(r, h / (2 * std::numbers::pi)), 0.25);
      }
      // Closed by a ring a quarter of a spacing inside the capsulorhexis: between the last arm
      // and the edge lies up to a spacing the arms do not reach.
      const double ring = std::max(R - 0.25 * h, 0.0);
      const int n = std::max(8, static_cast<int>(std::ceil(2 * std::numbers::pi * ring / h)));
      for (int k = 0; k <= n; ++k) {
        const double a = 2 * std::numbers::pi * k / n;
        t.emplace_back(axis_M.x() + ring * std::cos(a), axis_M.y() + ring * std::sin(a), z);
      }
    } else {
      // Rows along x_M, h apart, alternating in direction.
      const int rows = static_cast<int>(std::floor(R / h));
      for (int k = -rows; k <= rows; ++k) {
        const double y = axis_M.y() + k * h;
        const double half = std::sqrt(std::max(R * R - (k * h) * (k * h), 0.0));
        const int n = std::max(1, static_cast<int>(std::ceil(2 * half / h)));
        for (int m = 0; m <= n; ++m) {
          const double f = static_cast<double>((k + rows) % 2 == 0 ? m : n - m) / n;
          t.emplace_back(axis_M.x() - half + 2 * half * f, y, z);
        }
      }
    }
    return t;
  };
  // The lens' front at the axis, and the capsule fit's back there.
  const double front = SurfaceDepth(scan, *la, axis_M.x(), axis_M.y());
  const double back = capsule.Depth(axis_M.x(), axis_M.y()) - capsule_margin;
  if (!std::isfinite(front) || !std::isfinite(back)) return layers;
  for (double z = front + 0.5 * spec.layer_thickness; z <= back; z += spec.layer_thickness) {
    SweepLayer layer;
    layer.depth = z;
    for (const Eigen::Vector3d& p : track(z)) {
      if (inside(p)) layer.waypoints.push_back(p);
    }
    if (!layer.waypoints.empty()) layers.push_back(std::move(layer));
  }
  return layers;
}

SweepCoverage MeasureSweepCoverage(const LensExtractionSpec& spec, const GeometricScan& scan,
                                   const CapsuleFit& capsule, const Eigen::Vector2d& axis_M,
                                   double capsule_margin, const std::vector<SweepLayer>& layers,
                                   double spacing) {
  std::vector<Eigen::Vector3d> points;
  for (const SweepLayer& layer : layers) {
    points.insert(points.end(), layer.waypoints.begin(), layer.waypoints.end());
  }
  return MeasureSweepCoverage(spec, scan, capsule, axis_M, capsule_margin, points, spacing);
}

SweepCoverage MeasureSweepCoverage(const LensExtractionSpec& spec, const GeometricScan& scan,
                                   const CapsuleFit& capsule, const Eigen::Vector2d& axis_M,
                                   double capsule_margin, std::span<const Eigen::Vector3d> points,
                                   double spacing,
                                   const std::function<bool(const Eigen::Vector3d&)>& counted) {
  SweepCoverage c;
  const GeometricSurface* la = scan.Find("lens_anterior");
  if (la == nullptr || !capsule.ok || !(spacing > 0.0)) return c;
  const double reach = std::hypot(0.5 * spec.track_spacing, 0.5 * spec.layer_thickness);
  const double front = SurfaceDepth(scan, *la, axis_M.x(), axis_M.y());
  const double back = capsule.Depth(axis_M.x(), axis_M.y());
  if (!std::isfinite(front) || !std::isfinite(back)) return c;
  // The lattice: x, y over the capsulorhexis' square, z from half a spacing below the front to
  // the capsule's back on the axis. A sample is swept when a point lies within `reach`: every
  // point marks the samples of the ball about it.
  const double R = spec.capsulorhexis_radius;
  const Eigen::Vector3d origin(axis_M.x() - R, axis_M.y() - R, front + 0.5 * spacing);
  const int nx = static_cast<int>(std::floor(2 * R / spacing)) + 1, ny = nx;
  const int nz = std::max(0, static_cast<int>(std::floor((back - origin.z()) / spacing)) + 1);
  if (nz == 0) return c;
  const auto index = [&](int i, int j, int k) {
    return (static_cast<std::size_t>(k) * ny + j) * nx + i;
  };
  std::vector<bool> swept(static_cast<std::size_t>(nx) * ny * nz, false);
  const int span = static_cast<int>(std::ceil(reach / spacing));
  for (const Eigen::Vector3d& w : points) {
    const Eigen::Vector3d g = (w - origin) / spacing;
    const int ci = static_cast<int>(std::lround(g.x())), cj = static_cast<int>(std::lround(g.y())),
              ck = static_cast<int>(std::lround(g.z()));
    for (int k = std::max(0, ck - span); k <= std::min(nz - 1, ck + span); ++k) {
      for (int j = std::max(0, cj - span); j <= std::min(ny - 1, cj + span); ++j) {
        for (int i = std::max(0, ci - span); i <= std::min(nx - 1, ci + span); ++i) {
          const Eigen::Vector3d q = origin + spacing * Eigen::Vector3d(i, j, k);
          if ((w - q).squaredNorm() <= reach * reach) swept[index(i, j, k)] = true;
        }
      }
    }
  }
  for (int k = 0; k < nz; ++k) {
    for (int j = 0; j < ny; ++j) {
      for (int i = 0; i < nx; ++i) {
        const Eigen::Vector3d q = origin + spacing * Eigen::Vector3d(i, j, k);
        if (!InSweepRegion(spec, scan, *la, capsule, axis_M, capsule_margin, q)) continue;
        ++c.region;
        if (counted && !counted(q)) continue;
        ++c.samples;
        c.swept += swept[index(i, j, k)] ? 1 : 0;
      }
    }
  }
  return c;
}

double PortFacingRoll(const CalibratedArm& arm, const JointVector& q,
                      const Eigen::Vector3d& stage_reading, const Eigen::Vector3d& port_direction_T,
                      const Eigen::Vector3d& toward_M) {
  // θ4 turns the tool about its own axis, so the port's direction in M is
  // axial + c cos θ4 + s sin θ4 (from θ4 = 0 and π/2, whichever way the chain turns it), and
  // its alignment with `toward_M` is A cos(θ4 − θ*) + const: one maximum per turn.
  const auto port_at = [&](double theta4) {
    JointVector x = q;
    x(3) = theta4;
    return Eigen::Vector3d(arm.ToolPoseInM(x, stage_reading).rotation() * port_direction_T);
  };
  const Eigen::Vector3d p0 = port_at(0.0), p1 = port_at(0.5 * std::numbers::pi);
  const Eigen::Vector3d axis = arm.ToolPoseInM(q, stage_reading).rotation().col(2);
  const Eigen::Vector3d c = p0 - p0.dot(axis) * axis, sn = p1 - p1.dot(axis) * axis;
  const double best = std::atan2(toward_M.dot(sn), toward_M.dot(c));
  const double lo = arm.limits().lower(3), hi = arm.limits().upper(3);
  // Of the turns of `best` within the limits, the one nearest the current roll; with none
  // there (limits narrower than a turn), the better limit.
  const double turn = 2 * std::numbers::pi;
  std::optional<double> chosen;
  for (double k = std::ceil((lo - best) / turn); best + k * turn <= hi; ++k) {
    const double candidate = best + k * turn;
    if (!chosen || std::abs(candidate - q(3)) < std::abs(*chosen - q(3))) chosen = candidate;
  }
  if (chosen) return *chosen;
  const auto alignment = [&](double t) { return port_at(t).dot(toward_M); };
  return alignment(lo) >= alignment(hi) ? lo : hi;
}

}  // namespace sclera
