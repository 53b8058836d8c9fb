#include "tasks/subretinal_injection.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>
#include <sstream>

#include <Eigen/LU>

#include "geometry/anatomy/height_slab.h"

namespace sclera {
namespace {

// The first crossing along p(s) = a + s·u, s ∈ [0, length], from outside `label` to inside it
// (its signed distance from positive to ≤ 0): stepped by what the distance guarantees (no less
// than its value less its tolerance, HeightSlab's), so no part of the label is skipped, then
// bisected to 0.1 µm. With `leave`, from inside to outside.
std::optional<double> Crossing(const AnatomyModel& model, Tissue label, const Eigen::Vector3d& a,
                               const Eigen::Vector3d& u, double length, bool leave) {
  constexpr double kMinStep = 0.5e-6, kResolution = 0.1e-6;
  const auto f = [&](double s) {
    const double d = model.SignedDistance(label, a + s * u).distance;
    return leave ? -d : d;
  };
  double s = 0.0, v = f(0.0);
  if (!(v > 0.0)) return std::nullopt;  // starts where it should end
  while (s < length) {
    const double safe =
        std::min(v - HeightSlab::kAbsoluteTolerance, v / (1.0 + HeightSlab::kRelativeTolerance));
    const double next = std::min(length, s + std::max(safe, kMinStep));
    const double w = f(next);
    if (w <= 0.0) {
      double lo = s, hi = next;
      while (hi - lo > kResolution) {
        const double mid = 0.5 * (lo + hi);
        (f(mid) > 0.0 ? lo : hi) = mid;
      }
      return hi;
    }
    s = next;
    v = w;
  }
  return std::nullopt;
}

// A scan's segmented layer as the model's faces have it: z_A bilinear between the grid's nodes,
// over the squares whose nearest node holds the surface (an absent corner takes that node's
// depth, as the model's fill does next to a present node).
class LayerHeights {
 public:
  LayerHeights(const LateralGrid& grid, const std::vector<float>& z) : grid_(grid), z_(z) {}

  // The depth at (x, y) of A; false where the surface was not segmented or off the grid.
  bool At(double x, double y, double* depth) const {
    const double fx = (x - grid_.x0) / grid_.dx, fy = (y - grid_.y0) / grid_.dy;
    const auto ni = static_cast<std::int64_t>(std::lround(fx));
    const auto nj = static_cast<std::int64_t>(std::lround(fy));
    if (ni < 0 || nj < 0 || ni >= grid_.nx || nj >= grid_.ny) return false;
    const float nearest = z_[static_cast<std::size_t>(grid_.Index(ni, nj))];
    if (!std::isfinite(nearest)) return false;
    if (grid_.nx < 2 || grid_.ny < 2) {
      *depth = nearest;
      return true;
    }
    const std::int64_t i =
        std::clamp<std::int64_t>(static_cast<std::int64_t>(std::floor(fx)), 0, grid_.nx - 2);
    const std::int64_t j =
        std::clamp<std::int64_t>(static_cast<std::int64_t>(std::floor(fy)), 0, grid_.ny - 2);
    const double u = std::clamp(fx - static_cast<double>(i), 0.0, 1.0);
    const double v = std::clamp(fy - static_cast<double>(j), 0.0, 1.0);
    const auto node = [&](std::int64_t a, std::int64_t b) {
      const float value = z_[static_cast<std::size_t>(grid_.Index(a, b))];
      return std::isfinite(value) ? static_cast<double>(value) : static_cast<double>(nearest);
    };
    *depth = (1 - v) * ((1 - u) * node(i, j) + u * node(i + 1, j)) +
             v * ((1 - u) * node(i, j + 1) + u * node(i + 1, j + 1));
    return true;
  }

 private:
  const LateralGrid& grid_;
  const std::vector<float>& z_;
};

// The distance from q to the disc of `radius` about c normal to the unit n, and the disc's
// nearest point (closed form: the foot of q on the disc's plane, pulled onto the rim when it
// lies beyond it).
double DiscDistance(const Eigen::Vector3d& c, const Eigen::Vector3d& n, double radius,
                    const Eigen::Vector3d& q, Eigen::Vector3d* nearest) {
  const Eigen::Vector3d v = q - c;
  const double along = v.dot(n);
  const Eigen::Vector3d in_plane = v - along * n;
  const double rho = in_plane.norm();
  if (rho <= radius) {
    if (nearest != nullptr) *nearest = c + in_plane;
    return std::abs(along);
  }
  if (nearest != nullptr) *nearest = c + in_plane * (radius / rho);
  return std::hypot(along, rho - radius);
}

// How far from an en-face target the segmented ILM may be taken from when its own column has
// none.
constexpr double kIlmNeighbourhood = 0.15e-3;

// The ILM under the line along z_M from `top` where the model's retina has a hole (the
// segmentation found no ILM in that column): the least-squares plane z_A = a + b x_A + c y_A
// through the segmented ILM's nodes within kIlmNeighbourhood (and two node spacings) of the
// line, met by the line; their mean depth where they do not fix a plane. None when no node
// holds the ILM there.
std::optional<Eigen::Vector3d> IlmFromNeighbourhood(const AnatomyModel& model,
                                                    const Eigen::Vector3d& top) {
  const GeometricScan& scan = model.scan();
  const GeometricSurface* ilm = scan.Find("ilm");
  if (ilm == nullptr) return std::nullopt;
  const LateralGrid& grid = scan.grid;
  const RigidTransform X_MA = model.X_MScan() * scan.X_MA;
  const RigidTransform X_AM = X_MA.inverse();
  const Eigen::Vector3d a = X_AM * top;
  const Eigen::Vector3d d = X_AM.rotation() * Eigen::Vector3d::UnitZ();
  if (!(d.z() > 1e-6)) return std::nullopt;
  const double radius = std::max(kIlmNeighbourhood, 2.0 * std::max(grid.dx, grid.dy));
  // The line's lateral position moves with depth only by the A-scan's tilt: two passes.
  double s = 0.0;
  bool any = false;
  for (int pass = 0; pass < 3; ++pass) {
    const Eigen::Vector3d p = a + s * d;
    const auto ci = static_cast<std::int64_t>(std::lround((p.x() - grid.x0) / grid.dx));
    const auto cj = static_cast<std::int64_t>(std::lround((p.y() - grid.y0) / grid.dy));
    const auto ki = static_cast<std::int64_t>(std::ceil(radius / grid.dx));
    const auto kj = static_cast<std::int64_t>(std::ceil(radius / grid.dy));
    Eigen::Matrix3d normal = Eigen::Matrix3d::Zero();
    Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
    int count = 0;
    double sum = 0.0;
    for (std::int64_t j = std::max<std::int64_t>(0, cj - kj); j <= std::min(grid.ny - 1, cj + kj);
         ++j) {
      for (std::int64_t i = std::max<std::int64_t>(0, ci - ki); i <= std::min(grid.nx - 1, ci + ki);
           ++i) {
        const float z = ilm->z[static_cast<std::size_t>(grid.Index(i, j))];
        if (!std::isfinite(z)) continue;
        const double x = grid.X(i) - p.x(), y = grid.Y(j) - p.y();
        if (std::hypot(x, y) > radius) continue;
        const Eigen::Vector3d row(1.0, x, y);
        normal += row * row.transpose();
        rhs += row * static_cast<double>(z);
        sum += z;
        ++count;
      }
    }
    if (count == 0) return std::nullopt;
    any = true;
    // The plane about p: z = c0 + c1 (x − p_x) + c2 (y − p_y); the line moves by s' − s.
    Eigen::Vector3d coef(sum / count, 0.0, 0.0);
    const Eigen::FullPivLU<Eigen::Matrix3d> lu(normal);
    if (count >= 3 && lu.rank() == 3) coef = lu.solve(rhs);
    const double slope = d.z() - coef[1] * d.x() - coef[2] * d.y();
    if (!(std::abs(slope) > 1e-9)) return std::nullopt;
    s += (coef[0] - p.z()) / slope;
  }
  if (!any) return std::nullopt;
  return X_MA * (a + s * d);
}

std::string Um(double metres) {
  std::ostringstream out;
  out.precision(4);
  out << metres * 1e6 << " um";
  return out.str();
}

std::string Mm(const Eigen::Vector3d& p) {
  std::ostringstream out;
  out.precision(4);
  out << "[" << p.x() * 1e3 << ", " << p.y() * 1e3 << ", " << p.z() * 1e3 << "] mm";
  return out.str();
}

}  // namespace

double EndFaceClearance(const AnatomyModel& model, TissueSet labels, const Eigen::Vector3d& p_M_tip,
                        const Eigen::Vector3d& axis_M, double radius) {
  const auto distance = [&](const Eigen::Vector3d& p) {
    double d = std::numeric_limits<double>::infinity();
    for (Tissue t : kAllTissues) {
      if (labels.contains(t)) d = std::min(d, model.SignedDistance(t, p).distance);
    }
    return d;
  };
  // The disc sampled on rings h apart (the rim the outermost), each ring's points at most h
  // apart along it: every point of the disc lies within h of a sample (h/2 across the rings,
  // h/2 along them), and the distance is 1-Lipschitz and exact to HeightSlab's tolerance.
  const double h = radius > 0.0 ? std::min(2e-6, radius / 4.0) : 0.0;
  double least = distance(p_M_tip);
  if (radius > 0.0) {
    const Eigen::Vector3d u = axis_M.normalized();
    const Eigen::Vector3d e1 =
        (std::abs(u.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY())
            .cross(u)
            .normalized();
    const Eigen::Vector3d e2 = u.cross(e1);
    for (double rho = radius; rho > 0.25 * h; rho -= h) {
      const int n = std::max(6, static_cast<int>(std::ceil(2.0 * std::numbers::pi * rho / h)));
      for (int k = 0; k < n; ++k) {
        const double phi = 2.0 * std::numbers::pi * k / n;
        least =
            std::min(least, distance(p_M_tip + rho * (std::cos(phi) * e1 + std::sin(phi) * e2)));
      }
    }
  }
  return least - h - HeightSlab::kAbsoluteTolerance;
}

SurfaceClearance MeasureEndFaceClearance(const AnatomyModel& model, const std::string& label,
                                         SurfaceSide side, const Eigen::Vector3d& p_M_tip,
                                         const Eigen::Vector3d& axis_M, double radius) {
  SurfaceClearance out;
  const GeometricScan& scan = model.scan();
  const GeometricSurface* surface = scan.Find(label);
  if (surface == nullptr || radius < 0.0) return out;
  const RigidTransform X_MA = model.X_MScan() * scan.X_MA;
  const RigidTransform X_AM = X_MA.inverse();
  const LayerHeights heights(scan.grid, surface->z);
  const Eigen::Vector3d c = X_AM * p_M_tip;
  const Eigen::Vector3d n = (X_AM.rotation() * axis_M).normalized();
  const Eigen::Vector3d e1 =
      (std::abs(n.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY())
          .cross(n)
          .normalized();
  const Eigen::Vector3d e2 = n.cross(e1);
  const double sign = side == SurfaceSide::kAbove ? 1.0 : -1.0;

  // Which side each point of the face lies on, along the A-scan: the disc on rings 0.5 µm apart
  // (and its centre). The least gap bounds the distance from above.
  constexpr double kRing = 0.5e-6;
  double least_gap = std::numeric_limits<double>::infinity();
  Eigen::Vector3d deepest = c;
  const auto gap_at = [&](const Eigen::Vector3d& p) {
    double h = 0.0;
    if (!heights.At(p.x(), p.y(), &h)) return;
    const double gap = sign * (h - p.z());
    if (gap < least_gap) {
      least_gap = gap;
      deepest = p;
    }
  };
  gap_at(c);
  for (double rho = radius; rho > 0.25 * kRing; rho -= kRing) {
    const int count =
        std::max(6, static_cast<int>(std::ceil(2.0 * std::numbers::pi * rho / kRing)));
    for (int k = 0; k < count; ++k) {
      const double phi = 2.0 * std::numbers::pi * k / count;
      gap_at(c + rho * (std::cos(phi) * e1 + std::sin(phi) * e2));
    }
  }
  if (!std::isfinite(least_gap)) return out;
  out.found = true;
  if (least_gap <= 0.0) {
    // Through the surface: how far its farthest point is past it, along the A-scan.
    double h = 0.0;
    (void)heights.At(deepest.x(), deepest.y(), &h);
    out.distance = least_gap;
    out.p_M_face = X_MA * deepest;
    out.p_M_surface = X_MA * Eigen::Vector3d(deepest.x(), deepest.y(), h);
    return out;
  }
  // Any surface point nearer the face than the least gap lies within it laterally of the face's
  // footprint: the surface sampled there at 1 µm, then at 0.05 µm about the nearest sample.
  double best = least_gap;
  Eigen::Vector3d best_surface(deepest.x(), deepest.y(), deepest.z() + sign * least_gap);
  Eigen::Vector3d best_face = deepest;
  const auto scan_lattice = [&](double x_lo, double x_hi, double y_lo, double y_hi, double step) {
    Eigen::Vector3d face;
    for (double y = y_lo; y <= y_hi; y += step) {
      for (double x = x_lo; x <= x_hi; x += step) {
        double h = 0.0;
        if (!heights.At(x, y, &h)) continue;
        const Eigen::Vector3d q(x, y, h);
        const double d = DiscDistance(c, n, radius, q, &face);
        if (d < best) {
          best = d;
          best_surface = q;
          best_face = face;
        }
      }
    }
  };
  constexpr double kCoarse = 1e-6, kFine = 0.05e-6;
  const double reach = radius + least_gap + kCoarse;
  scan_lattice(c.x() - reach, c.x() + reach, c.y() - reach, c.y() + reach, kCoarse);
  const Eigen::Vector3d around = best_surface;
  scan_lattice(around.x() - 2 * kCoarse, around.x() + 2 * kCoarse, around.y() - 2 * kCoarse,
               around.y() + 2 * kCoarse, kFine);
  out.distance = best;
  out.p_M_face = X_MA * best_face;
  out.p_M_surface = X_MA * best_surface;
  return out;
}

std::optional<double> FinalTipDepth(const SubretinalInjectionSpec& spec, const AnatomyModel& model,
                                    const Eigen::Vector3d& p_M_entry, const Eigen::Vector3d& line_M,
                                    const Eigen::Vector3d& axis_M, double length,
                                    double end_face_radius) {
  const double r = std::max(0.0, end_face_radius);
  const Eigen::Vector3d w = line_M.normalized(), u = axis_M.normalized();
  const auto from_rpe = [&](double d) {
    return EndFaceClearance(model, {Tissue::kChoroid, Tissue::kUnknown}, p_M_entry + d * w, u, r) -
           spec.above_rpe;
  };
  // Stepped by 5 µm from one end (the RPE's for above_rpe, the ILM's for below_ilm), then
  // bisected to 0.1 µm between the last step that fails and the first that holds.
  constexpr double kStep = 5e-6;
  const auto first_holding = [&](const auto& holds, double from,
                                 double to) -> std::optional<double> {
    const double dir = to > from ? 1.0 : -1.0;
    double fails = from;
    for (double d = from;; d += dir * kStep) {
      const double at = dir > 0 ? std::min(d, to) : std::max(d, to);
      if (holds(at)) {
        double a = fails, b = at;  // fails at a, holds at b
        while (std::abs(b - a) > 0.1e-6) {
          const double mid = 0.5 * (a + b);
          (holds(mid) ? b : a) = mid;
        }
        return b;
      }
      fails = at;
      if (at == to) return std::nullopt;
    }
  };
  if (!spec.below_ilm) {
    return first_holding([&](double d) { return from_rpe(d) >= 0.0; }, length, 0.0);
  }
  const auto from_ilm = [&](double d) {
    return EndFaceClearance(model, {Tissue::kVitreous}, p_M_entry + d * w, u, r) - *spec.below_ilm;
  };
  const std::optional<double> d =
      first_holding([&](double x) { return from_ilm(x) >= 0.0; }, 0.0, length);
  if (!d || !(from_rpe(*d) + spec.above_rpe > 0.0)) return std::nullopt;
  return d;
}

SubretinalGeometry PlaceSubretinalInjection(const SubretinalInjectionSpec& spec,
                                            const AnatomyModel& model,
                                            const Eigen::Vector3d& p_M_incision,
                                            double end_face_radius) {
  SubretinalGeometry g;
  constexpr double kReach = 40e-3;  // longer than any eye
  // The target's point on the ILM.
  Eigen::Vector3d target;
  if (spec.target_en_face) {
    // Down the line along z_M through the en-face point, from above the incision (which lies
    // in front of the retina).
    const Eigen::Vector3d top(spec.target_en_face->x(), spec.target_en_face->y(),
                              p_M_incision.z() - 1e-3);
    const std::optional<double> s =
        Crossing(model, Tissue::kRetina, top, Eigen::Vector3d::UnitZ(), kReach, false);
    // Where the segmentation left the ILM out in the target's own column (the model's retina
    // has a hole there), the ILM is taken from the surface about it.
    const std::optional<Eigen::Vector3d> nearby =
        s ? std::nullopt : IlmFromNeighbourhood(model, top);
    if (!s && !nearby) {
      g.why = "no retina below the en-face target [" +
              std::to_string(spec.target_en_face->x() * 1e3) + ", " +
              std::to_string(spec.target_en_face->y() * 1e3) + "] mm: no ILM segmented within " +
              Um(kIlmNeighbourhood) + " of it (outside the scan?)";
      return g;
    }
    target = s ? Eigen::Vector3d(top + *s * Eigen::Vector3d::UnitZ()) : *nearby;
  } else if (spec.target_M) {
    target = *spec.target_M;
  } else {
    g.why = "no target";
    return g;
  }
  const Eigen::Vector3d to_target = target - p_M_incision;
  if (to_target.norm() < 1e-6) {
    g.why = "the target lies on the incision";
    return g;
  }
  g.axis_M = to_target.normalized();
  // Along the axis from the incision: into the retina, then out of it through the RPE.
  const std::optional<double> in =
      Crossing(model, Tissue::kRetina, p_M_incision, g.axis_M, kReach, false);
  if (!in) {
    g.why = "the axis from the incision through " + Mm(target) + " meets no retina";
    return g;
  }
  g.p_M_ilm = p_M_incision + *in * g.axis_M;
  const std::optional<double> out =
      Crossing(model, Tissue::kRetina, g.p_M_ilm + 1e-7 * g.axis_M, g.axis_M, 2e-3, true);
  if (!out) {
    g.why = "the retina along the axis does not end within 2 mm of the ILM at " + Mm(g.p_M_ilm);
    return g;
  }
  g.p_M_rpe = g.p_M_ilm + (1e-7 + *out) * g.axis_M;
  if (model.LabelAt(g.p_M_rpe + 1e-6 * g.axis_M) != Tissue::kChoroid) {
    g.why = "the retina along the axis ends at " + Mm(g.p_M_rpe) +
            " into tissue the scan did not see (no RPE found there)";
    return g;
  }
  g.retina_thickness = (g.p_M_rpe - g.p_M_ilm).norm();
  const double depth =
      spec.below_ilm ? *spec.below_ilm : g.retina_thickness - spec.above_rpe;  // past the ILM
  if (!(depth > 0.0) || depth >= g.retina_thickness) {
    g.why = "the retina is " + Um(g.retina_thickness) + " thick along the axis at " +
            Mm(g.p_M_ilm) + "; " +
            (spec.below_ilm ? Um(*spec.below_ilm) + " below the ILM"
                            : Um(spec.above_rpe) + " above the RPE") +
            " leaves no depth between the ILM and the RPE";
    return g;
  }
  const double r = std::max(0.0, end_face_radius);
  const std::optional<double> final_depth =
      FinalTipDepth(spec, model, g.p_M_ilm, g.axis_M, g.axis_M, g.retina_thickness, r);
  if (!final_depth) {
    g.why = "the retina is " + Um(g.retina_thickness) + " thick along the axis at " +
            Mm(g.p_M_ilm) + ": a tool end of radius " + Um(r) + " cannot keep " +
            (spec.below_ilm ? Um(*spec.below_ilm) + " below the ILM clear of the RPE"
                            : Um(spec.above_rpe) + " from the RPE") +
            " anywhere in it";
    return g;
  }
  g.p_M_final = g.p_M_ilm + *final_depth * g.axis_M;
  g.p_M_pre_injection = g.p_M_ilm - spec.pre_injection_height * g.axis_M;
  g.near_field_steps =
      static_cast<int>(std::ceil((g.p_M_final - g.p_M_pre_injection).norm() / spec.step - 1e-9));
  g.ok = true;
  return g;
}

SubretinalCriteria EvaluateSubretinalInjection(const SubretinalInjectionSpec& spec,
                                               const SubretinalGeometry& geometry,
                                               const AnatomyModel& model,
                                               const Eigen::Vector3d& p_M_tip,
                                               const Eigen::Vector3d& axis_M, double radius) {
  SubretinalCriteria c;
  c.p_M_tip = p_M_tip;
  c.z_M_tool = axis_M.normalized();
  c.face_radius = radius;
  const Eigen::Vector3d off = p_M_tip - geometry.p_M_final;
  c.lateral_error = (off - off.dot(geometry.axis_M) * geometry.axis_M).norm();
  c.end_face_rpe =
      MeasureEndFaceClearance(model, "rpe", SurfaceSide::kAbove, p_M_tip, c.z_M_tool, radius);
  c.end_face_ilm =
      MeasureEndFaceClearance(model, "ilm", SurfaceSide::kBelow, p_M_tip, c.z_M_tool, radius);
  const SurfaceClearance centre =
      MeasureEndFaceClearance(model, "rpe", SurfaceSide::kAbove, p_M_tip, c.z_M_tool, 0.0);
  c.rpe_clearance = centre.found ? centre.distance : -std::numeric_limits<double>::infinity();
  c.in_retina = c.end_face_rpe.found && c.end_face_ilm.found && c.end_face_rpe.distance > 0.0 &&
                c.end_face_ilm.distance > 0.0;
  c.from_ilm = spec.below_ilm.has_value();
  c.depth_asked = c.from_ilm ? *spec.below_ilm : spec.above_rpe;
  const SurfaceClearance& measured = c.from_ilm ? c.end_face_ilm : c.end_face_rpe;
  c.depth_measured = measured.found ? measured.distance : -std::numeric_limits<double>::infinity();
  c.depth_error = std::abs(c.depth_measured - c.depth_asked);
  return c;
}

}  // namespace sclera
