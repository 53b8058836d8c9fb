#include "tasks/subretinal_injection.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>
#include <sstream>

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
    if (!s) {
      g.why = "no retina below the en-face target [" +
              std::to_string(spec.target_en_face->x() * 1e3) + ", " +
              std::to_string(spec.target_en_face->y() * 1e3) + "] mm (outside the scan?)";
      return g;
    }
    target = top + *s * Eigen::Vector3d::UnitZ();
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
  double final_depth = depth;
  if (!spec.below_ilm && end_face_radius > 0.0) {
    // The tool's end face, not only its centre, keeps above_rpe from the RPE: where the axis
    // meets the RPE obliquely the face's rim reaches deeper than its centre.
    const auto excess = [&](double d) {
      return EndFaceClearance(model, {Tissue::kChoroid, Tissue::kUnknown}, g.p_M_ilm + d * g.axis_M,
                              g.axis_M, end_face_radius) -
             spec.above_rpe;
    };
    if (excess(depth) < 0.0) {
      if (!(excess(0.0) > 0.0)) {
        g.why = "the retina is " + Um(g.retina_thickness) + " thick along the axis at " +
                Mm(g.p_M_ilm) + ": a tool end of radius " + Um(end_face_radius) + " cannot keep " +
                Um(spec.above_rpe) + " from the RPE anywhere in it";
        return g;
      }
      double lo = 0.0, hi = depth;
      while (hi - lo > 0.1e-6) {
        const double mid = 0.5 * (lo + hi);
        (excess(mid) >= 0.0 ? lo : hi) = mid;
      }
      final_depth = lo;
    }
  }
  g.p_M_final = g.p_M_ilm + final_depth * g.axis_M;
  g.p_M_pre_injection = g.p_M_ilm - spec.pre_injection_height * g.axis_M;
  g.near_field_steps =
      static_cast<int>(std::ceil((g.p_M_final - g.p_M_pre_injection).norm() / spec.step - 1e-9));
  g.ok = true;
  return g;
}

SubretinalCriteria EvaluateSubretinalInjection(const SubretinalGeometry& geometry,
                                               const AnatomyModel& model,
                                               const Eigen::Vector3d& p_M_tip) {
  SubretinalCriteria c;
  const Eigen::Vector3d off = p_M_tip - geometry.p_M_final;
  c.depth_error = off.dot(geometry.axis_M);
  c.lateral_error = (off - c.depth_error * geometry.axis_M).norm();
  c.in_retina = model.LabelAt(p_M_tip) == Tissue::kRetina;
  c.rpe_clearance = model.SignedDistance(Tissue::kChoroid, p_M_tip).distance;
  return c;
}

}  // namespace sclera
