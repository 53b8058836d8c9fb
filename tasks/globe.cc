#include "tasks/globe.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include <fmt/format.h>

#include "tasks/shape_fit.h"

namespace sclera {
namespace {

constexpr float kNaNf = std::numeric_limits<float>::quiet_NaN();

// The wall's mid-surface radius about the globe's centre.
double MidWallRadius(const GlobeFit& globe, const GlobeOptions& options) {
  return globe.radius + 0.5 * options.wall_thickness;
}

// Whether the four nodes about (x, y) of A are in the scan's view.
bool InFootprint(const GeometricScan& scan, double x, double y) {
  const LateralGrid& g = scan.grid;
  const double u = (x - g.x0) / g.dx, v = (y - g.y0) / g.dy;
  if (!(u >= 0.0 && v >= 0.0 && u <= static_cast<double>(g.nx - 1) &&
        v <= static_cast<double>(g.ny - 1))) {
    return false;
  }
  const std::int64_t i = std::min<std::int64_t>(static_cast<std::int64_t>(u), g.nx - 2);
  const std::int64_t j = std::min<std::int64_t>(static_cast<std::int64_t>(v), g.ny - 2);
  return scan.in_view[g.Index(i, j)] && scan.in_view[g.Index(i + 1, j)] &&
         scan.in_view[g.Index(i, j + 1)] && scan.in_view[g.Index(i + 1, j + 1)];
}

}  // namespace

GlobeFit FitGlobe(const GeometricScan& scan) {
  GlobeFit fit;
  fit.X_MA = scan.X_MA;
  const GeometricSurface* ilm = scan.Find("ilm");
  if (ilm == nullptr) {
    fit.why = "the scan has no ILM";
    return fit;
  }
  const LateralGrid& g = scan.grid;
  std::int64_t finite = 0;
  for (std::int64_t n = 0; n < g.size(); ++n) finite += std::isfinite(ilm->z[n]) ? 1 : 0;
  fit.samples = static_cast<int>(finite);
  if (finite < 100) {
    fit.why = fmt::format("only {} ILM samples (at least 100 are needed)", finite);
    return fit;
  }
  const std::int64_t stride = std::max<std::int64_t>(1, (finite + 19999) / 20000);
  std::vector<Eigen::Vector3d> points;
  std::int64_t k = 0;
  for (std::int64_t n = 0; n < g.size(); ++n) {
    if (!std::isfinite(ilm->z[n]) || k++ % stride != 0) continue;
    points.emplace_back(g.X(n % g.nx), g.Y(n / g.nx), ilm->z[n]);
  }
  const std::optional<SphereFit> sphere = FitSphereGeometric(points);
  if (!sphere) {
    fit.why = "the ILM samples fit no sphere";
    return fit;
  }
  fit.centre_A = sphere->centre;
  fit.radius = sphere->radius;
  fit.rms_residual = sphere->rms_residual;
  fit.max_residual = sphere->max_residual;
  if (!sphere->bowl) {
    fit.why = "the ILM's fitted sphere does not lie in front of it (not a fundus)";
    return fit;
  }
  if (const GeometricSurface* rpe = scan.Find("rpe")) {
    std::vector<float> thickness;
    for (std::int64_t n = 0; n < g.size(); ++n) {
      const float t = rpe->z[n] - ilm->z[n];
      if (std::isfinite(t) && t > 0.0f) thickness.push_back(t);
    }
    if (!thickness.empty()) {
      std::nth_element(thickness.begin(), thickness.begin() + thickness.size() / 2,
                       thickness.end());
      fit.retina_thickness = thickness[thickness.size() / 2];
      std::nth_element(thickness.begin(), thickness.begin() + thickness.size() / 50,
                       thickness.end());
      fit.thinnest_retina = thickness[thickness.size() / 50];
    }
  }
  fit.ok = true;
  return fit;
}

IncisionPlacement PlaceParsPlanaIncision(const IncisionSpec& spec, const GlobeFit& globe,
                                         const GlobeOptions& options) {
  IncisionPlacement out;
  if (!globe.ok) {
    out.why = "no globe: " + globe.why;
    return out;
  }
  const double r = MidWallRadius(globe, options);
  if (!(options.limbus_radius < r)) {
    out.why = fmt::format("a limbus of radius {:.2f} mm does not fit a globe of {:.2f} mm",
                          options.limbus_radius * 1e3, r * 1e3);
    return out;
  }
  // Polar angle from the anterior pole (−z_A from the centre): the limbus', then the
  // incision's along the meridian.
  const double polar = std::asin(options.limbus_radius / r) + spec.from_limbus / r;
  if (polar >= M_PI) {
    out.why = "the incision lies past the posterior pole";
    return out;
  }
  // The azimuth is about z_M; its direction taken across z_A.
  const Eigen::Matrix3d R_AM = globe.X_MA.rotation().transpose();
  Eigen::Vector3d d = R_AM * Eigen::Vector3d(std::cos(spec.azimuth), std::sin(spec.azimuth), 0.0);
  d.z() = 0.0;
  if (d.norm() < 1e-9) {
    out.why = "the scan looks across the optical axis: no azimuth is defined";
    return out;
  }
  d.normalize();
  const Eigen::Vector3d p_A =
      globe.centre_A + r * (std::sin(polar) * d - std::cos(polar) * Eigen::Vector3d::UnitZ());
  out.p_M = globe.X_MA * p_A;
  out.ok = true;
  return out;
}

GeometricScan WidenWithGlobe(const GeometricScan& scan, const GlobeFit& globe,
                             const Eigen::Vector3d& p_M_incision, const GlobeOptions& options) {
  if (!globe.ok) throw std::invalid_argument("WidenWithGlobe: the globe is not fitted");
  const Eigen::Vector3d c = globe.centre_A;
  const double R = globe.radius, u = options.uncertainty;
  const double z_window = (globe.X_MA.inverse() * p_M_incision).z();
  GeometricScan out;
  out.X_MA = globe.X_MA * RigidTransform(Eigen::Vector3d(0.0, 0.0, z_window));
  const double extent = R + options.wall_thickness;
  const double h = options.spacing;
  const auto n_side = static_cast<std::int64_t>(std::ceil(2.0 * extent / h)) + 1;
  out.grid = LateralGrid{n_side, n_side, c.x() - extent, c.y() - extent, h, h};
  const std::int64_t n_nodes = out.grid.size();
  out.in_view.assign(n_nodes, false);
  out.bottom.assign(n_nodes, kNaNf);
  GeometricSurface window{"window_top", std::vector<float>(n_nodes, kNaNf)};
  GeometricSurface lens{"lens_posterior", std::vector<float>(n_nodes, kNaNf)};
  GeometricSurface ilm{"ilm", std::vector<float>(n_nodes, kNaNf)};
  GeometricSurface rpe{"rpe", std::vector<float>(n_nodes, kNaNf)};
  const GeometricSurface *seen_ilm = scan.Find("ilm"), *seen_rpe = scan.Find("rpe");
  const GeometricSurface seen_bottom{"bottom", scan.bottom};
  const double lens_pole = c.z() - R + options.apex_to_lens_back;
  const double rl = options.lens_back_radius;
  for (std::int64_t j = 0; j < out.grid.ny; ++j) {
    for (std::int64_t i = 0; i < out.grid.nx; ++i) {
      const std::int64_t n = out.grid.Index(i, j);
      const double x = out.grid.X(i), y = out.grid.Y(j);
      const double r2 = (x - c.x()) * (x - c.x()) + (y - c.y()) * (y - c.y());
      const double inner = R - u;  // the prior's vitreous: inside the ILM drawn inward
      if (r2 >= inner * inner) continue;
      const double half = std::sqrt(inner * inner - r2);
      // The globe's front wall (or the window), in A'.
      const double top = std::max(0.0, c.z() - half - z_window);
      double vitreous_from = top;
      window.z[n] = static_cast<float>(top);
      if (r2 <= options.lens_radius * options.lens_radius) {
        const double back = lens_pole - (rl - std::sqrt(rl * rl - r2)) + u - z_window;
        if (back > top) {
          lens.z[n] = static_cast<float>(back);
          vitreous_from = back;
        }
      }
      if (InFootprint(scan, x, y)) {
        // What the scan saw (NaN where it did not: a shadow, an unfound surface).
        const auto seen = [&](const GeometricSurface* s) {
          return s == nullptr ? std::numeric_limits<double>::quiet_NaN()
                              : SurfaceDepthInA(scan, *s, x, y);
        };
        const double I = seen(seen_ilm), P = seen(seen_rpe), B = seen(&seen_bottom);
        // Where it saw no ILM, the vitreous the prior holds ends at the scan's window (the
        // column's ilm there, with no RPE below it): beneath, nothing is known.
        ilm.z[n] = static_cast<float>((std::isfinite(I) ? I : 0.0) - z_window);
        const double thinnest = globe.thinnest_retina > 0.0 ? globe.thinnest_retina : NAN;
        // Without an ILM nothing below the window is known, whatever else was found.
        const double R = std::isfinite(I) ? (std::isfinite(P) ? P : I + thinnest) : NAN;
        rpe.z[n] = static_cast<float>(R - z_window);
        out.bottom[n] =
            static_cast<float>((std::isfinite(I) && std::isfinite(P) ? B : NAN) - z_window);
      } else {
        ilm.z[n] = static_cast<float>(c.z() + half - z_window);
      }
      out.in_view[n] = std::isnan(ilm.z[n]) || ilm.z[n] > vitreous_from;
    }
  }
  out.surfaces = {window, lens, ilm, rpe};
  return out;
}

}  // namespace sclera
