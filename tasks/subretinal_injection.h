#pragma once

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
[[nodiscard]] SubretinalGeometry PlaceSubretinalInjection(const SubretinalInjectionSpec& spec,
                                                          const AnatomyModel& model,
                                                          const Eigen::Vector3d& p_M_incision);

}  // namespace sclera
