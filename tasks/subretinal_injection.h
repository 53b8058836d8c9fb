#pragma once

#include <cmath>
#include <optional>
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
/// retina, or, where the segmentation left the ILM out in that column, where the line meets the
/// plane fitted to the segmented ILM within 0.15 mm of it; a point target: the point itself must
/// lie in the retina or on it), the axis from the incision through it, its crossings of the ILM
/// and the RPE, the pre-injection and final points. Not ok, saying why, when no ILM was
/// segmented within 0.15 mm of an en-face target, the axis meets no retina, or the retina is too
/// thin there for the depth asked.
/// The depth asked is the tool's end face's — the disc of `end_face_radius` (the tool's shaft
/// radius; 0: the tip's centre) about the axis at the tip — least distance to the surface it is
/// asked from, so along that surface's normal: the final tip is the deepest on the axis at which
/// the whole face keeps `above_rpe` from the RPE and from anything the scan did not see
/// (EndFaceClearance, a lower bound: never nearer than asked, at most its slack farther), or
/// the shallowest at which the whole face lies `below_ilm` under the ILM. Where the axis meets
/// the RPE obliquely the face's rim reaches deeper than its centre. Not ok either when the
/// retina along the axis ends into tissue the scan did not see.
[[nodiscard]] SubretinalGeometry PlaceSubretinalInjection(const SubretinalInjectionSpec& spec,
                                                          const AnatomyModel& model,
                                                          const Eigen::Vector3d& p_M_incision,
                                                          double end_face_radius = 0.0);

/// The final tip's depth along the line p(s) = p_M_entry + s·line_M (unit after normalizing),
/// s ∈ [0, length] (the line the tip is inserted along, from about where it enters the retina to
/// past the RPE), the end face normal to `axis_M` (the tool axis: the line itself for a nominal
/// tool; a calibrated tool may lean a little off its insertion), by the rule
/// PlaceSubretinalInjection places the tip with: the deepest s at which the whole end face of
/// `end_face_radius` keeps above_rpe from the RPE and from anything the scan did not see, or
/// (below_ilm) the shallowest at which it lies below_ilm beneath the ILM and clear of the RPE
/// (EndFaceClearance's lower bound, stepped by 5 µm from that end and bisected to 0.1 µm). None
/// when no s does.
[[nodiscard]] std::optional<double> FinalTipDepth(const SubretinalInjectionSpec& spec,
                                                  const AnatomyModel& model,
                                                  const Eigen::Vector3d& p_M_entry,
                                                  const Eigen::Vector3d& line_M,
                                                  const Eigen::Vector3d& axis_M, double length,
                                                  double end_face_radius);

/// A lower bound on the least signed distance to `labels` of a tool's flat end face: the disc of
/// `radius` about `axis_M` at the tip, sampled on rings at most h = min(2 µm, radius / 4) apart
/// with points at most h apart along each, so that every point of the disc lies within h of a
/// sample; h and HeightSlab's absolute tolerance are taken off [m]. A bevel only takes material
/// away behind the face.
[[nodiscard]] double EndFaceClearance(const AnatomyModel& model, TissueSet labels,
                                      const Eigen::Vector3d& p_M_tip, const Eigen::Vector3d& axis_M,
                                      double radius);

/// Which side of a layer surface the tool's end face must lie on.
enum class SurfaceSide {
  kAbove,  ///< shallower than the surface (smaller z_A): above the RPE
  kBelow,  ///< deeper than the surface: below the ILM
};

/// A tool end face measured against one of the scan's segmented layer surfaces.
struct SurfaceClearance {
  bool found = false;  ///< the surface was segmented under (or beside) the face
  /// The least distance between the face and the surface [m] — so along the surface's normal at
  /// the nearest point when that lies inside the surface — positive when the whole face lies on
  /// the side asked; otherwise ≤ 0: minus how far (along the A-scan) its farthest point is past
  /// the surface.
  double distance = 0.0;
  Eigen::Vector3d p_M_face = Eigen::Vector3d::Zero();     ///< the face's nearest point
  Eigen::Vector3d p_M_surface = Eigen::Vector3d::Zero();  ///< the surface's nearest point
};

/// The clearance of a tool's flat end face — the disc of `radius` (0: the tip's centre alone)
/// about `p_M_tip`, normal to `axis_M` — to the scan's surface `label` ("ilm", "rpe") of
/// `model`, measured on the surface itself (its height field z_A = s(x_A, y_A), bilinear between
/// the nodes where it was segmented, over the squares whose nearest node holds it; the model
/// re-posed as it is), not through the model's distance field. The surface is sampled on a
/// lateral lattice of 1 µm over the face's footprint widened by its least vertical gap, then of
/// 0.05 µm about the nearest sample, each sample's distance to the disc in closed form: exact to
/// about 0.05 µm. No allocation beyond the result.
[[nodiscard]] SurfaceClearance MeasureEndFaceClearance(const AnatomyModel& model,
                                                       const std::string& label, SurfaceSide side,
                                                       const Eigen::Vector3d& p_M_tip,
                                                       const Eigen::Vector3d& axis_M,
                                                       double radius);

/// The injection's success criteria (for the dry run's report), judged where the tip ended:
/// the tool's pose there (forward kinematics of the trajectory's final joints), its end face
/// measured against the scan's RPE and ILM (MeasureEndFaceClearance), the depth asked (above_rpe
/// from the RPE, or below_ilm from the ILM, both the whole end face's least distance to that
/// surface) against the depth measured, the lateral error against the planned final point.
struct SubretinalCriteria {
  Eigen::Vector3d p_M_tip = Eigen::Vector3d::Zero();    ///< the final tip's centre
  Eigen::Vector3d z_M_tool = Eigen::Vector3d::UnitZ();  ///< the tool axis there, unit
  double face_radius = 0.0;                             ///< the end face's radius [m]
  bool from_ilm = false;          ///< the depth asked is below_ilm (else above_rpe)
  double depth_asked = 0.0;       ///< [m]
  double depth_measured = 0.0;    ///< the end face's clearance to the RPE (or the ILM) [m]
  double depth_error = 0.0;       ///< |depth_measured − depth_asked| [m]
  double depth_tolerance = 5e-6;  ///< [m]
  double lateral_error = 0.0;     ///< across the axis, against the planned final point [m]
  /// The whole end face between the ILM and the RPE (both clearances positive).
  bool in_retina = false;
  SurfaceClearance end_face_rpe;  ///< the end face above the RPE
  SurfaceClearance end_face_ilm;  ///< the end face below the ILM
  double rpe_clearance = 0.0;     ///< the tip's centre above the RPE (radius 0) [m]
  /// Depth error within the tolerance, and the whole end face in the retina.
  [[nodiscard]] bool Met() const { return depth_error <= depth_tolerance && in_retina; }
};
/// The criteria for the tool posed at `p_M_tip` along `axis_M` with an end face of `radius`.
[[nodiscard]] SubretinalCriteria EvaluateSubretinalInjection(const SubretinalInjectionSpec& spec,
                                                             const SubretinalGeometry& geometry,
                                                             const AnatomyModel& model,
                                                             const Eigen::Vector3d& p_M_tip,
                                                             const Eigen::Vector3d& axis_M,
                                                             double radius);

}  // namespace sclera
