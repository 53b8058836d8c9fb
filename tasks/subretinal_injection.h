#pragma once

#include <cmath>
#include <string>

#include <Eigen/Core>

#include "geometry/anatomy/anatomy_model.h"
#include "tasks/task_file.h"

namespace sclera {

/// Where a subretinal injection goes, along the tool axis through its target (README, "Subretinal
/// injection's geometry"). Points in M [m].
struct SubretinalGeometry {
  bool ok = false;
  std::string why;  ///< when not ok: what is missing, where, and by how much

  Eigen::Vector3d axis_M = Eigen::Vector3d::Zero();   ///< unit, from the incision toward the target
  Eigen::Vector3d p_M_ilm = Eigen::Vector3d::Zero();  ///< where the axis enters the retina
  Eigen::Vector3d p_M_rpe = Eigen::Vector3d::Zero();  ///< where it leaves it (the RPE)
  double retina_thickness = 0.0;                      ///< between the two, along the axis [m]
  /// The far field's end: pre_injection_height before the ILM on the axis.
  Eigen::Vector3d p_M_pre_injection = Eigen::Vector3d::Zero();
  /// The final tip: above_rpe before the RPE (or below_ilm past the ILM) on the axis.
  Eigen::Vector3d p_M_final = Eigen::Vector3d::Zero();
  int near_field_steps = 0;  ///< increments of at most `step` from the pre-injection point
};

/// The injection's geometry on a posterior anatomy model, approached from `p_M_incision`: the
/// target's point on the ILM (an en-face target: where the line along z_M through it enters the
/// retina; a point target: the point itself must lie in the retina or on it), the axis from the
/// incision through it, its crossings of the ILM and the RPE, the pre-injection and final points.
/// Not ok, saying why, when the axis or the en-face line meets no retina, or the retina is too
/// thin there for the depth asked.
/// With `end_face_radius` (the tool's shaft radius) > 0 and a depth above the RPE, the final tip
/// is drawn back along the axis until the tool's whole end face (EndFaceClearance), not only its
/// centre, keeps `above_rpe` from the RPE and from anything the scan did not see (to 0.1 µm):
/// where the axis meets the RPE obliquely the face's rim reaches deeper than its centre. Not ok
/// either when the retina along the axis ends into tissue the scan did not see.
[[nodiscard]] SubretinalGeometry PlaceSubretinalInjection(const SubretinalInjectionSpec& spec,
                                                          const AnatomyModel& model,
                                                          const Eigen::Vector3d& p_M_incision,
                                                          double end_face_radius = 0.0);

/// A lower bound on the least signed distance to `labels` of a tool's flat end face: the disc of
/// `radius` about `axis_M` at the tip, sampled on rings at most h = min(2 µm, radius / 4) apart
/// with points at most h apart along each, so that every point of the disc lies within h of a
/// sample; h and HeightSlab's absolute tolerance are taken off [m]. A bevel only takes material
/// away behind the face.
[[nodiscard]] double EndFaceClearance(const AnatomyModel& model, TissueSet labels,
                                      const Eigen::Vector3d& p_M_tip, const Eigen::Vector3d& axis_M,
                                      double radius);

/// The injection's success criteria (for the dry run's report), for where the
/// tip ended: its error against the planned final point along the axis and across it, whether it
/// lies in the retina (between the ILM and the RPE), and its clearance to the choroid (negative:
/// it touched the RPE or went through).
struct SubretinalCriteria {
  double depth_error = 0.0;    ///< along the axis, tip − planned final point (+ deeper) [m]
  double lateral_error = 0.0;  ///< across the axis [m]
  bool in_retina = false;
  double rpe_clearance = 0.0;  ///< the tip's signed distance to the choroid [m]
  /// Depth error within `tolerance` (5 µm), in the retina, clear of the RPE.
  [[nodiscard]] bool Met(double tolerance = 5e-6) const {
    return std::abs(depth_error) <= tolerance && in_retina && rpe_clearance > 0.0;
  }
};
[[nodiscard]] SubretinalCriteria EvaluateSubretinalInjection(const SubretinalGeometry& geometry,
                                                             const AnatomyModel& model,
                                                             const Eigen::Vector3d& p_M_tip);

}  // namespace sclera
