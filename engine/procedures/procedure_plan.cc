#include "engine/procedures/procedure_plan.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numbers>

#include <fmt/format.h>

#include "engine/planning/trajectory_io.h"
#include "geometry/anatomy/anatomy_export.h"
#include "geometry/anatomy/optical_correction.h"
#include "geometry/io/text_file.h"
#include "geometry/oct/recorded_eye.h"
#include "geometry/oct/segmentation.h"
#include "geometry/oct/tool_localization.h"
#include "geometry/oct/volume_io.h"
#include "tasks/incision.h"

namespace sclera {
namespace {

using Clock = std::chrono::steady_clock;
using Json = nlohmann::ordered_json;

constexpr double kMm = 1e-3;
constexpr double kInf = std::numeric_limits<double>::infinity();

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

void Progress(const DryRunOptions& o, std::string_view step, double fraction) {
  if (o.progress) o.progress(step, fraction);
}

// The least end-face clearance (EndFaceClearance) to `labels` over the samples whose tip lies at
// least `along_from` past `origin` along `axis`, with the time it was found. A sample is
// evaluated again once the end face (which moves by at most the tip's displacement plus the
// radius times the axis' turn) may have covered half the clearance last found; so the result
// is the least over the samples evaluated, and its sign is certified over all of them: a
// positive result means no sample's end face touches the labels.
double LeastEndFaceClearance(const PlanningProblem& problem, const AnatomyModel& model,
                             TissueSet labels, const TrajectorySamples& samples, double r,
                             const Eigen::Vector3d& origin, const Eigen::Vector3d& axis,
                             double along_from, double* at_t) {
  double least = kInf;
  RigidTransform anchor;
  double anchor_value = -kInf;
  for (int k = 0; k < samples.size(); ++k) {
    const RigidTransform X = problem.ToolPose(samples.q.col(k));
    if ((X.translation() - origin).dot(axis) < along_from) continue;
    if (anchor_value > 0.0 && k + 1 < samples.size()) {
      const double turn =
          std::acos(std::clamp(X.rotation().col(2).dot(anchor.rotation().col(2)), -1.0, 1.0));
      const double moved = (X.translation() - anchor.translation()).norm() + r * turn;
      if (moved < 0.5 * anchor_value) continue;
    }
    anchor = X;
    anchor_value = EndFaceClearance(model, labels, X.translation(), X.rotation().col(2), r);
    if (anchor_value < least) {
      least = anchor_value;
      if (at_t != nullptr) *at_t = samples.t[k];
    }
  }
  return least;
}

// A segment validated on its problem, as a one-segment motion plan. It is first slowed to a
// whole number of sample periods (RoundUpToPeriods: the limits it kept still hold), so that the
// phases joined stay on the trajectory file's 1 ms grid and the samples validated here are the
// ones written.
MotionPlan SegmentPlan(const PlanningProblem& problem, std::string name,
                       SplineTrajectory trajectory, double rate,
                       const ValidationOptions& validation = {}) {
  MotionPlan plan;
  const Clock::time_point t0 = Clock::now();
  MotionSegment segment;
  segment.name = std::move(name);
  segment.trajectory = std::move(trajectory);
  RoundUpToPeriods(&segment.trajectory, rate);
  segment.samples = Sample(segment.trajectory, rate);
  segment.validation = ValidateTrajectory(problem, segment.samples, validation);
  segment.rcm_bound = problem.rcm_bound();
  plan.validate_time = Seconds(t0);
  plan.total_time = plan.validate_time;
  plan.planner = "none";
  plan.status = segment.validation.valid ? PlanStatus::kSolved : PlanStatus::kValidationFailed;
  if (!segment.validation.valid) {
    plan.message = "validation: " + segment.validation.violations.front().Describe();
  }
  plan.path = {segment.trajectory.KnotPoint(0),
               segment.trajectory.KnotPoint(segment.trajectory.points() - 3)};
  plan.segments.push_back(std::move(segment));
  return plan;
}

// Rest-to-rest steps from a to b along their segment, each at most `step` long: every control
// point of the uniform cubic B-spline repeated three times, so the curve stops at each step's
// end (at knots 3k it is there with zero velocity and acceleration) and moves between them
// within the segment (convex hull). The knot spacing keeps `speed` for the tip's motion along
// the segment of length `tip_length` (its velocity bound is a step per knot spacing) and every
// DOF's limits.
SplineTrajectory Staircase(const PlanningProblem& problem, const Configuration& a,
                           const Configuration& b, int steps, double tip_length, double speed) {
  SplineTrajectory s;
  s.control.resize(a.size(), 3 * (steps + 1));
  for (int k = 0; k <= steps; ++k) {
    const Configuration p = a + (b - a) * (static_cast<double>(k) / steps);
    for (int c = 0; c < 3; ++c) s.control.col(3 * k + c) = p;
  }
  // The control points' differences at h = 1 (velocity Δ, acceleration Δ², jerk Δ³ — twice a
  // step for the jerk, where a step starts right after another ends) scale as 1/h, 1/h², 1/h³.
  s.h = 1.0;
  const Eigen::VectorXd v = s.VelocityBound(), acc = s.AccelerationBound(), j = s.JerkBound();
  const DofLimits& l = problem.limits();
  double h = tip_length / steps / speed;
  for (int i = 0; i < a.size(); ++i) {
    h = std::max({h, v[i] / l.velocity[i], std::sqrt(acc[i] / l.acceleration[i]),
                  std::cbrt(j[i] / l.jerk[i])});
  }
  s.h = h * (1.0 + 1e-9);
  return s;
}

// The arm held at x for `duration` [s].
SplineTrajectory Hold(const Configuration& x, double duration) {
  SplineTrajectory s;
  s.control = x.replicate(1, 4);
  s.h = std::max(duration, 1e-3);
  return s;
}

// x with its insertion moved so that the tip advances `along` on the tool's own line.
Configuration Inserted(const Configuration& x, double along) {
  Configuration y = x;
  y[kD3] += along;
  return y;
}

// Where the wound ends along the ray from the incision through `toward`: the first point from
// which the ray keeps every obstacle's margin plus `radius` for 0.5 mm on (the eye's inside
// begins; what lies farther on is the planner's to avoid), within 5 mm; +∞ when there is none.
double WoundDepth(const AnatomyModel& model, const Eigen::Vector3d& incision,
                  const Eigen::Vector3d& toward, double radius) {
  const Eigen::Vector3d u = (toward - incision).normalized();
  constexpr double kStep = 0.02 * kMm, kRun = 0.5 * kMm, kReach = 5 * kMm;
  double clear_from = kInf;
  for (double s = 0.0; s <= kReach + kRun; s += kStep) {
    const bool clear = model.MarginDistance(incision + s * u, TissueSet::Obstacles()) > radius;
    if (!clear) {
      clear_from = kInf;
      if (s > kReach) break;
    } else if (clear_from == kInf) {
      clear_from = s;
    } else if (s - clear_from >= kRun) {
      return clear_from;
    }
  }
  return kInf;
}

struct Loaded {
  GeometricScan scan;
  std::vector<Occluder> occluders;
};

Loaded LoadScan(const TaskSpec& task, const DryRunOptions& options, const ToolDescription& tool,
                EyeKind* kind) {
  const RecordedEye eye = LoadRecordedEye(options.eye.value_or(task.eye));
  *kind = eye.kind;
  if (options.volume < 0 || options.volume >= static_cast<int>(eye.volumes.size())) {
    throw std::runtime_error(fmt::format("{}: no volume {} (it holds {})", eye.folder.string(),
                                         options.volume, eye.volumes.size()));
  }
  const Volume volume = LoadVolume(eye.volumes[static_cast<std::size_t>(options.volume)].file);
  Progress(options, "segmenting the scan", 0.1);
  SegmentationOptions seg;
  seg.kind = eye.kind;
  seg.axial_resolution = eye.scanner.axial_resolution;
  const std::vector<LabelledSurface> surfaces = SegmentSurfaces(volume, seg);
  Loaded out;
  // An instrument in the scan shadows what lies beneath it, no more.
  ToolLocalizationOptions lo;
  lo.shaft_radius = tool.shaft_radius;
  const ToolLocalization found = LocalizeTool(volume, lo);
  if (found.status == ToolLocalizationStatus::kOk) {
    Eigen::Vector3d tip = found.p_M_tip, axis = found.z_M_tool;
    if (eye.media.depth_is_optical_path || eye.media.corneal_refraction) {
      CorrectToolPose(ImageToGeometry(surfaces, volume, eye.kind, eye.media), &tip, &axis);
    }
    out.occluders.push_back(Occluder{tip, axis, tool.shaft_radius});
  }
  out.scan = CorrectOptics(surfaces, volume, eye.kind, eye.media);
  return out;
}

void Fail(ProcedurePlan* plan, ProcedureStatus status, std::string message) {
  plan->status = status;
  plan->message = std::move(message);
}

// The largest radius of the tool's parts along its axis: what passes through the wound.
double AxialRadius(const ToolDescription& tool) {
  double r = tool.shaft_radius;
  for (const ToolPrimitive& p : tool.parts) r = std::max(r, p.BoundingRadius());
  return r;
}

// The fastest the tip moves in a planned phase (for the report, beside the phase's limit).
void Finish(ProcedurePhase* phase) {
  phase->tip_speed = 0.0;
  for (const MotionSegment& s : phase->plan.segments) {
    phase->tip_speed = std::max(phase->tip_speed, MaxTipSpeed(*phase->problem, s.samples));
  }
}

// The straight motion from a to b slowed to `speed`, validated on `problem` from a.
MotionPlan StraightSegment(const PlanningProblem& problem, const Configuration& a,
                           const Configuration& b, std::string name, double speed, double rate,
                           const ValidationOptions& validation = {}) {
  const PlanningProblem from_a = problem.WithStart(a);
  SplineTrajectory t = StraightMotion(from_a, a, b);
  LimitTipSpeed(from_a, &t, speed, rate);
  return SegmentPlan(from_a, std::move(name), std::move(t), rate, validation);
}

// `next`'s segments after `plan`'s (its status and message when it failed), times added.
void Append(MotionPlan* plan, MotionPlan next) {
  if (!next.ok()) {
    plan->status = next.status;
    plan->message = std::move(next.message);
  }
  for (MotionSegment& s : next.segments) plan->segments.push_back(std::move(s));
  if (!next.path.empty()) plan->path.push_back(next.path.back());
  plan->plan_time += next.plan_time;
  plan->optimize_time += next.optimize_time;
  plan->validate_time += next.validate_time;
  plan->total_time += next.total_time;
  plan->optimizer_iterations += next.optimizer_iterations;
}

// The arm: nominal, docked with its RCM on the incision aimed at the targets (DockingPose), or
// where a calibration file says (the stage then planned too); then every target's reach, before
// any planning time is spent. False, with the status set, when fewer than `needed` targets (all
// of them by default) are within reach.
bool DockAndCheckReach(ProcedurePlan* plan, const std::vector<Eigen::Vector3d>& targets,
                       std::optional<int> needed = std::nullopt) {
  const TaskSpec& task = plan->task;
  const Calibration calibration =
      task.calibration
          ? LoadCalibration(*task.calibration)
          : Calibration::Nominal(plan->robot, task.arm,
                                 DockingPose(plan->robot, task.arm, plan->p_M_incision, targets));
  plan->arm = std::make_unique<CalibratedArm>(plan->robot, calibration);
  plan->stage_dofs = task.calibration.has_value();
  plan->reach = CheckReach(*plan->arm, targets);
  if (plan->reach.reachable < needed.value_or(plan->reach.targets)) {
    Fail(plan, ProcedureStatus::kUnreachable, "docked at the incision, " + plan->reach.Summary());
    return false;
  }
  return true;
}

// The phase appended to the plan, its tip speed found; false, with the status saying which
// phase failed and why, when it was not planned.
bool AddPhase(ProcedurePlan* plan, ProcedurePhase phase) {
  const bool ok = phase.plan.ok();
  if (ok) Finish(&phase);
  plan->phases.push_back(std::move(phase));
  const ProcedurePhase& p = plan->phases.back();
  if (!ok) {
    Fail(plan, ProcedureStatus::kPlanFailed,
         fmt::format("{}: {}: {}", p.name, ToString(p.plan.status), p.plan.message));
  }
  return ok;
}

// The wound: the port radius, the wound along the ray toward `toward` (WoundDepth, with the
// tool's largest radius) and 0.1 mm. False, with the status set, when the ray finds no free
// space.
bool PlaceWound(ProcedurePlan* plan, const AnatomyModel& model, const Eigen::Vector3d& toward,
                std::string_view what) {
  const double wound = WoundDepth(model, plan->p_M_incision, toward, AxialRadius(plan->tool));
  if (!std::isfinite(wound)) {
    Fail(plan, ProcedureStatus::kNoIncision,
         fmt::format("the incision at [{:.3f}, {:.3f}, {:.3f}] mm opens onto no free space "
                     "toward {} within 5 mm",
                     plan->p_M_incision.x() * 1e3, plan->p_M_incision.y() * 1e3,
                     plan->p_M_incision.z() * 1e3, what));
    return false;
  }
  plan->port_radius = wound + 0.1 * kMm;
  return true;
}

void PlanSubretinal(ProcedurePlan* plan, const DryRunOptions& options) {
  const TaskSpec& task = plan->task;
  const SubretinalInjectionSpec& spec = *task.subretinal_injection;
  constexpr double kRate = 1000.0;
  Progress(options, "placing the injection", 0.4);
  const SubretinalGeometry g =
      PlaceSubretinalInjection(spec, *plan->model, plan->p_M_incision, plan->tool.shaft_radius);
  plan->subretinal = g;
  if (!g.ok) return Fail(plan, ProcedureStatus::kNoTarget, g.why);
  // Whether the RPE under the final tip (within the end face and a node's diagonal) was bridged
  // rather than found.
  if (!plan->rpe_bridged.empty()) {
    const LateralGrid& grid = plan->scan.grid;
    const Eigen::Vector3d p_A = plan->scan.X_MA.inverse() * g.p_M_final;
    const double reach = plan->tool.shaft_radius + std::hypot(grid.dx, grid.dy);
    for (std::int64_t n = 0; n < grid.size(); ++n) {
      if (!plan->rpe_bridged[static_cast<std::size_t>(n)]) continue;
      if (std::hypot(grid.X(n % grid.nx) - p_A.x(), grid.Y(n / grid.nx) - p_A.y()) <= reach) {
        plan->final_over_bridged_rpe = true;
        break;
      }
    }
  }

  // Dock, then check the reach before any planning time is spent.
  const std::vector<Eigen::Vector3d> targets = {g.p_M_pre_injection, g.p_M_final};
  if (!DockAndCheckReach(plan, targets)) return;

  // The wound through the wall exempts the shaft; inside it, every obstacle counts. The near
  // field enters the retina (the procedure's target, not an obstacle) and keeps clear of the
  // RPE by its own check on the scan's model.
  const AnatomyModel& path_model = plan->path_model ? *plan->path_model : *plan->model;
  if (!PlaceWound(plan, path_model, g.p_M_pre_injection, "the target")) return;
  const IncisionPort port{plan->p_M_incision, plan->port_radius, true};
  plan->far_checker = std::make_unique<ToolCollisionChecker>(path_model, plan->tool, port);
  TissueSet near_obstacles = TissueSet::Obstacles();
  near_obstacles.erase(Tissue::kRetina);
  near_obstacles.erase(Tissue::kChoroid);
  plan->near_checker = std::make_unique<ToolCollisionChecker>(
      plan->near_path_model ? *plan->near_path_model : path_model, plan->tool, port,
      near_obstacles);

  // The start: the tool through the wound at the docking's joints (which aim it at the
  // targets), else on the injection's axis.
  const int dofs = kArmDofs + (plan->stage_dofs ? kStageDofs : 0);
  const double entry = plan->port_radius + 0.3 * kMm;
  Configuration x0 = Configuration::Zero(dofs);
  x0.head<kArmDofs>() = DockingJoints(plan->robot);
  x0[kD3] = entry;
  if (plan->stage_dofs) x0.tail<kStageDofs>() = plan->arm->stage_home();
  GoalSpec goal;
  goal.p_M_tip = g.p_M_pre_injection;
  goal.tolerance = 1e-6;
  PlanningProblem far(*plan->arm, *plan->far_checker, plan->p_M_incision, task.planner.rcm_bound,
                      x0, goal, plan->stage_dofs);
  // A calibrated arm's tool line misses the incision by its errors: the stage brings it back.
  if (plan->stage_dofs) {
    x0 = Recentred(far, x0);
    far = far.WithStart(x0);
  }
  if (!far.IsValid(x0)) {
    const IkResult ik = plan->arm->InverseKinematicsInM(plan->p_M_incision + entry * g.axis_M, 0.0,
                                                        plan->arm->stage_home());
    if (Reached(ik.status)) {
      x0.head<kArmDofs>() = ik.q;
      if (plan->stage_dofs) x0 = Recentred(far, x0);
      far = far.WithStart(x0);
    }
  }

  Progress(options, "planning the approach (far field)", 0.5);
  MotionPlannerOptions mo;
  mo.path.planner = task.planner.name;
  mo.path.time_budget = task.planner.time_budget;
  mo.path.seed = task.planner.seed;
  mo.max_tip_speed = task.speeds.approach;
  ProcedurePhase approach;
  approach.name = "approach";
  approach.problem = far;
  approach.plan = PlanMotion(far, mo);
  approach.max_tip_speed = task.speeds.approach;
  if (!AddPhase(plan, std::move(approach))) return;
  const TrajectorySamples& last = plan->phases.back().plan.segments.back().samples;
  const Configuration x_pre = last.q.col(last.size() - 1);

  // Near field: along the tool's own line (the far field's end puts it through the target),
  // in steps of at most `step`, stopping at each.
  Progress(options, "near field", 0.7);
  const RigidTransform X_pre = far.ToolPose(x_pre);
  const Eigen::Vector3d u = X_pre.rotation().col(2);
  // The final depth on the line the insertion moves the tip along (d3 alone: a straight line,
  // the tool's axis for the nominal tool; a calibrated tool may lean off it, and its line passes
  // within the RCM bound of the incision, not through it), by the placement's rule: the depth
  // asked is the end face's from the RPE (or the ILM), not a point on the planned axis. From
  // 50 µm before the ILM's level on it to 50 µm past the RPE's.
  const Eigen::Vector3d w =
      (far.ToolPose(Inserted(x_pre, 1e-3)).translation() - X_pre.translation()) / 1e-3;
  const double entry_along = (g.p_M_ilm - X_pre.translation()).dot(w) / w.squaredNorm() - 50e-6;
  const std::optional<double> final_depth =
      FinalTipDepth(spec, *plan->model, X_pre.translation() + entry_along * w, w, u,
                    g.retina_thickness + 100e-6, plan->tool.shaft_radius);
  const double along = final_depth ? entry_along + *final_depth / w.norm()
                                   : (g.p_M_final - X_pre.translation()).dot(u);
  const int steps = std::max(1, static_cast<int>(std::ceil(along / spec.step - 1e-9)));
  const Configuration x_final = Inserted(x_pre, along);
  const PlanningProblem near =
      PlanningProblem(*plan->arm, *plan->near_checker, plan->p_M_incision, task.planner.rcm_bound,
                      x_pre, goal, plan->stage_dofs);
  ProcedurePhase near_field;
  near_field.name = "near_field";
  near_field.problem = near;
  near_field.max_tip_speed = task.speeds.work;
  near_field.plan = SegmentPlan(
      near, "steps", Staircase(near, x_pre, x_final, steps, along, task.speeds.work), kRate);
  const bool near_ok = near_field.plan.ok();
  if (near_ok) Finish(&near_field);
  plan->phases.push_back(std::move(near_field));
  if (!near_ok) {
    return Fail(plan, ProcedureStatus::kPlanFailed,
                "near field: " + plan->phases.back().plan.message);
  }
  double rpe_t = 0.0;
  // The end face against the scan's own RPE over the whole near field, and against what the
  // scan did not see once it reaches the retina (the path's model holds the retina where the
  // RPE was not found as thick as the thinnest seen; here nothing unseen may be touched).
  const TrajectorySamples& steps_samples = plan->phases.back().plan.segments.front().samples;
  const double r_tip = plan->tool.shaft_radius;
  double unseen_t = 0.0;
  plan->rpe_clearance = LeastEndFaceClearance(near, *plan->model, {Tissue::kChoroid}, steps_samples,
                                              r_tip, g.p_M_ilm, u, -kInf, &rpe_t);
  const double unseen = LeastEndFaceClearance(near, *plan->model, {Tissue::kUnknown}, steps_samples,
                                              r_tip, g.p_M_ilm, u, -r_tip, &unseen_t);
  if (!(plan->rpe_clearance > 0.0) || !(unseen > 0.0)) {
    const bool rpe = !(plan->rpe_clearance > 0.0);
    return Fail(plan, ProcedureStatus::kPlanFailed,
                fmt::format("near field: validation: at t = {:.3f} s the tool's end face reaches "
                            "{} ({:.1f} um)",
                            rpe ? rpe_t : unseen_t, rpe ? "the RPE" : "tissue the scan did not see",
                            (rpe ? plan->rpe_clearance : unseen) * 1e6));
  }

  // Inject: d5 driven through the stroke, then held; the arm still. The plunger's spline has its
  // control points evenly along the stroke (at rest at both ends), its knot spacing the largest
  // step over the injection speed: it moves at that speed between the ramps and never faster.
  Progress(options, "injection and retraction", 0.85);
  SplineTrajectory plunger = SplineTrajectory::Through(Eigen::RowVector2d(0.0, spec.stroke),
                                                       Eigen::VectorXd::Ones(1), 24, 1.0);
  plunger.h = plunger.VelocityBound()[0] / spec.injection_speed;
  ProcedurePhase inject;
  inject.name = "inject";
  inject.problem = near.WithStart(x_final);
  inject.plan = SegmentPlan(*inject.problem, "inject_and_hold",
                            Hold(x_final, plunger.duration() + spec.hold), kRate);
  for (double t : inject.plan.segments.front().samples.t) {
    Eigen::VectorXd d;
    plunger.Evaluate(std::min(t, plunger.duration()), &d);
    inject.d5.push_back(d[0]);
  }
  const bool inject_ok = inject.plan.ok();
  if (inject_ok) Finish(&inject);
  plan->phases.push_back(std::move(inject));
  if (!inject_ok) {
    return Fail(plan, ProcedureStatus::kPlanFailed, "inject: " + plan->phases.back().plan.message);
  }

  // Retract along the axis: out of the retina to the pre-injection point (the near field's
  // obstacles), then back to where the approach began on this line (every obstacle again).
  ProcedurePhase retract;
  retract.name = "retract";
  retract.d5_start = spec.stroke;
  retract.max_tip_speed = task.speeds.retract;
  retract.problem = near.WithStart(x_final);
  // (A calibrated insertion need not run exactly along the calibrated tool line: the stage,
  // when planned, brings the line back through the incision at the end.)
  Configuration x_out = Inserted(x_pre, entry - x_pre[kD3]);
  if (plan->stage_dofs) x_out = Recentred(far, x_out);
  retract.plan = StraightSegment(near, x_final, x_pre, "out_of_retina", task.speeds.retract, kRate);
  if (retract.plan.ok()) {
    Append(&retract.plan,
           StraightSegment(far, x_pre, x_out, "to_the_wound", task.speeds.retract, kRate));
  }
  const bool retract_ok = retract.plan.ok();
  if (retract_ok) Finish(&retract);
  plan->phases.push_back(std::move(retract));
  if (!retract_ok) {
    return Fail(plan, ProcedureStatus::kPlanFailed, "retract: " + plan->phases.back().plan.message);
  }

  // The criteria, where the trajectory puts the tip: the near field's last sample (the inject
  // phase holds it there), its tool line by the calibrated arm and the stage, the end face
  // measured on the scan's own surfaces.
  const TrajectorySamples& near_samples = plan->phases[1].plan.segments.back().samples;
  const RigidTransform X_MT = near.ToolPose(near_samples.q.col(near_samples.size() - 1));
  plan->subretinal_criteria = EvaluateSubretinalInjection(spec, g, *plan->model, X_MT.translation(),
                                                          X_MT.rotation().col(2), r_tip);
  const SubretinalCriteria& c = *plan->subretinal_criteria;
  if (!c.Met()) {
    return Fail(
        plan, ProcedureStatus::kCriteriaNotMet,
        fmt::format("the planned tip's end face ends {:.1f} um {} the {} ({:.1f} um asked, "
                    "{:.1f} um tolerated){}",
                    c.depth_measured * 1e6, c.from_ilm ? "below" : "above",
                    c.from_ilm ? "ILM" : "RPE", c.depth_asked * 1e6, c.depth_tolerance * 1e6,
                    c.in_retina ? "" : ", not wholly in the retina"));
  }
  plan->status = ProcedureStatus::kPlanned;
  plan->message.clear();
}

// The lens' apex (its anterior surface's shallowest node; x, y in M): the capsulorhexis' centre
// when the limbus cannot be found.
Eigen::Vector2d LensApex(const GeometricScan& scan) {
  const GeometricSurface* la = scan.Find("lens_anterior");
  Eigen::Vector2d apex = Eigen::Vector2d::Zero();
  if (la == nullptr) return apex;
  float best = std::numeric_limits<float>::infinity();
  for (std::int64_t n = 0; n < scan.grid.size(); ++n) {
    if (!(la->z[n] < best)) continue;
    best = la->z[n];
    apex = (scan.X_MA *
            Eigen::Vector3d(scan.grid.X(n % scan.grid.nx), scan.grid.Y(n / scan.grid.nx), best))
               .head<2>();
  }
  return apex;
}

// How far inside every margin the sweep's configurations keep the tool [m].
constexpr double kSweepRoom = 50e-6;

// The configuration that puts the tip at p (the calibrated arm's IK, warm-started from `seed`;
// the stage held at the seed's), with the aspiration port turned as nearly as it can toward −z_M,
// away from the posterior capsule; none when p is out of reach or the configuration breaks the
// safety contract (its joint limits, the RCM bound, a margin with kSweepRoom to spare).
std::optional<Configuration> TipConfiguration(const PlanningProblem& problem,
                                              const Eigen::Vector3d& p, const Configuration& seed,
                                              const std::optional<AspirationPort>& port) {
  const CalibratedArm& arm = problem.arm();
  const Eigen::Vector3d stage = problem.Stage(seed);
  Configuration x = seed;
  for (int pass = 0; pass < 2; ++pass) {
    // The roll may move a calibrated tip a little: solved again with the roll chosen.
    IkResult ik = arm.InverseKinematicsInM(p, x[kTheta4], stage, problem.Joints(x));
    if (!Reached(ik.status)) ik = arm.InverseKinematicsInM(p, x[kTheta4], stage);
    if (!Reached(ik.status)) return std::nullopt;
    x.head<kArmDofs>() = ik.q;
    if (!port) break;
    x[kTheta4] = PortFacingRoll(arm, ik.q, stage, port->direction_T, -Eigen::Vector3d::UnitZ());
  }
  // With room to spare: the sweep between such points, and its validation, stay off the margins.
  if (!problem.IsValid(x) || problem.MarginDistance(x) < kSweepRoom) return std::nullopt;
  return x;
}

// The sweep's tip path through configurations: a layer's track (its waypoints in order, and
// points at most `spacing` apart between them), each point with its own configuration; a run
// is a stretch of consecutive points the tool can take. A run ends where a point cannot be taken
// (out of reach, or the tool would break a margin there: the shaft against the iris or the
// cornea, the tip against the capsule). Counts the waypoints taken.
using SweepRun = std::vector<Configuration>;
struct SweepRunPoints {
  std::vector<SweepRun> runs;
  std::vector<Eigen::Vector3d> tips;  ///< of every configuration in the runs
};
void AddSweepRuns(const PlanningProblem& problem, std::span<const Eigen::Vector3d> track,
                  Configuration* seed, const std::optional<AspirationPort>& port, double spacing,
                  SweepRunPoints* out, int* waypoints_taken) {
  SweepRun run;
  const auto close = [&] {
    if (!run.empty()) out->runs.push_back(std::move(run));
    run.clear();
  };
  const auto take = [&](const Eigen::Vector3d& p) {
    const std::optional<Configuration> x =
        TipConfiguration(problem, p, run.empty() ? *seed : run.back(), port);
    if (!x) {
      close();
      return false;
    }
    *seed = *x;
    run.push_back(*x);
    out->tips.push_back(p);
    return true;
  };
  for (std::size_t w = 0; w < track.size(); ++w) {
    if (w > 0) {
      const Eigen::Vector3d a = track[w - 1], b = track[w];
      const int n = static_cast<int>(std::ceil((b - a).norm() / spacing - 1e-9));
      for (int k = 1; k < n; ++k) take(a + (b - a) * (static_cast<double>(k) / n));
    }
    if (take(track[w]) && waypoints_taken != nullptr) ++*waypoints_taken;
  }
  close();
}

// The part of a layer the tool can reach that its runs leave unswept (the band beside the edge
// of what it can reach, between the last track it takes and that edge): the points of `fill`
// (points of the layer the tool can take, on a finer lattice) farther than `reach` from every
// run's tip.
// They are covered greedily, nearest first from where the sweep stands: each point taken covers
// the open points within `reach` of it. The points taken, in that order, are swept as one more
// track (its runs end where the tool cannot take the tip between two of them).
void AddFillRuns(const PlanningProblem& problem, std::span<const Eigen::Vector3d> fill,
                 Configuration* seed, const std::optional<AspirationPort>& port, double spacing,
                 double reach, SweepRunPoints* out) {
  std::vector<Eigen::Vector3d> open;
  for (const Eigen::Vector3d& p : fill) {
    bool near = false;
    for (const Eigen::Vector3d& t : out->tips) {
      if ((t - p).squaredNorm() <= reach * reach) {
        near = true;
        break;
      }
    }
    if (!near) open.push_back(p);
  }
  std::vector<Eigen::Vector3d> track;
  Eigen::Vector3d at = problem.ToolPose(*seed).translation();
  while (!open.empty()) {
    const auto next = std::min_element(open.begin(), open.end(), [&](const auto& a, const auto& b) {
      return (a - at).squaredNorm() < (b - at).squaredNorm();
    });
    at = *next;
    track.push_back(at);
    std::erase_if(open, [&](const Eigen::Vector3d& p) { return (p - at).norm() <= reach; });
  }
  AddSweepRuns(problem, track, seed, port, spacing, out, nullptr);
}

// A run swept at `speed`: its configurations as the control points of the uniform cubic
// B-spline (the first and the last three times, so it starts and ends at rest). The points lie
// `spacing` apart along the tip's path, so the knot spacing spacing / speed moves the tip at
// about `speed`; it grows where a DOF's velocity, acceleration or jerk limit needs it (the
// control points' differences bound them over the whole curve), and LimitTipSpeed keeps the
// tip's speed at the samples.
SplineTrajectory SweepTrajectory(const PlanningProblem& problem, const SweepRun& run,
                                 double spacing, double speed, double rate) {
  SplineTrajectory s;
  const int n = static_cast<int>(run.size());
  s.control.resize(run.front().size(), n + 4);
  s.control.col(0) = s.control.col(1) = run.front();
  for (int k = 0; k < n; ++k) s.control.col(k + 2) = run[static_cast<std::size_t>(k)];
  s.control.col(n + 2) = s.control.col(n + 3) = run.back();
  s.h = 1.0;
  const Eigen::VectorXd v = s.VelocityBound(), acc = s.AccelerationBound(), j = s.JerkBound();
  const DofLimits& l = problem.limits();
  double h = spacing / speed;
  for (int i = 0; i < s.dofs(); ++i) {
    h = std::max({h, v[i] / l.velocity[i], std::sqrt(acc[i] / l.acceleration[i]),
                  std::cbrt(j[i] / l.jerk[i])});
  }
  s.h = h * (1.0 + 1e-9);
  LimitTipSpeed(problem.WithStart(run.front()), &s, speed, rate);
  return s;
}

// The motion from a to b: straight in configuration space when that keeps the contract (the
// joint box is convex: it stays within the limits), else planned and optimized to b's tip and
// roll, then straight onto b itself. At most `speed` at the tip.
MotionPlan MoveTo(const PlanningProblem& problem, const Configuration& a, const Configuration& b,
                  std::string name, double speed, const MotionPlannerOptions& planner,
                  double rate) {
  // Only tried: its validation stops at the first violation (when it passes, it checked all).
  MotionPlan straight =
      StraightSegment(problem, a, b, name, speed, rate, ValidationOptions{.stop_at_first = true});
  if (straight.ok()) return straight;
  GoalSpec goal;
  goal.p_M_tip = problem.ToolPose(b).translation();
  goal.tolerance = 1e-6;
  goal.theta4 = b[kTheta4];
  const PlanningProblem to_b(problem.arm(), problem.checker(), problem.p_M_incision(),
                             problem.rcm_bound(), a, goal, problem.stage_dofs());
  MotionPlannerOptions o = planner;
  o.max_tip_speed = speed;
  MotionPlan planned = PlanMotion(to_b, o);
  if (!planned.ok()) return planned;
  const TrajectorySamples& last = planned.segments.back().samples;
  const Configuration end = last.q.col(last.size() - 1);
  if ((end - b).cwiseAbs().maxCoeff() > 1e-9) {
    Append(&planned, StraightSegment(problem, end, b, name + "_onto", speed, rate));
  }
  return planned;
}

// Lens extraction: the posterior capsule fitted, the sweep laid out and its coverage measured,
// the arm docked and the reach of every waypoint checked; then the phases — insert (the tool
// from the wound into the lens), one per layer (the sweep's runs, and the moves between them),
// retract — each validated at 1 kHz against every obstacle but the lens, and the criteria: the
// fraction of the lens the tool can reach that the planned tip sweeps, and its least clearance
// to the posterior capsule.
void PlanLens(ProcedurePlan* plan, const DryRunOptions& options) {
  const TaskSpec& task = plan->task;
  const LensExtractionSpec& spec = *task.lens_extraction;
  ProcedurePlan::LensGeometry& lens = *plan->lens;
  constexpr double kRate = 1000.0;
  constexpr double kPathSpacing = 0.1 * kMm;  // between the sweep's configurations
  Progress(options, "fitting the posterior capsule and laying out the sweep", 0.4);
  lens.capsule = FitPosteriorCapsule(plan->scan, lens.axis_M, spec.capsulorhexis_radius);
  if (!lens.capsule.ok) return Fail(plan, ProcedureStatus::kNoTarget, lens.capsule.why);
  // The margin is the tool's: the tip's centre keeps it plus the tip's radius from the capsule.
  lens.capsule_margin = task.margins[static_cast<int>(Tissue::kCapsule)];
  const double tip_margin = lens.capsule_margin + plan->tool.shaft_radius;
  lens.layers = PlanLensSweep(spec, plan->scan, lens.capsule, lens.axis_M, tip_margin);
  if (lens.layers.empty()) {
    return Fail(plan, ProcedureStatus::kNoTarget,
                "no lens to sweep within the capsulorhexis above the capsule's margin");
  }
  lens.coverage =
      MeasureSweepCoverage(spec, plan->scan, lens.capsule, lens.axis_M, tip_margin, lens.layers);
  std::vector<Eigen::Vector3d> targets;
  for (const SweepLayer& layer : lens.layers) {
    targets.insert(targets.end(), layer.waypoints.begin(), layer.waypoints.end());
  }
  // Docked for the most of the lens; what lies beyond the arm's cone is reported, and refused
  // only when none of it is within reach.
  if (!DockAndCheckReach(plan, targets, 1)) return;

  // The wound toward the lens' front in the capsulorhexis' centre (through the pupil); inside
  // it every obstacle but the lens counts.
  const Eigen::Vector3d centre(lens.axis_M.x(), lens.axis_M.y(),
                               lens.layers.front().depth - 0.5 * spec.layer_thickness);
  if (!PlaceWound(plan, *plan->model, centre, "the lens")) return;
  TissueSet obstacles = TissueSet::Obstacles();
  obstacles.erase(Tissue::kLens);
  plan->far_checker = std::make_unique<ToolCollisionChecker>(
      *plan->model, plan->tool, IncisionPort{plan->p_M_incision, plan->port_radius, true},
      obstacles);
  const int dofs = kArmDofs + (plan->stage_dofs ? kStageDofs : 0);
  Configuration seed = Configuration::Zero(dofs);
  seed.head<kArmDofs>() = DockingJoints(plan->robot);
  if (plan->stage_dofs) seed.tail<kStageDofs>() = plan->arm->stage_home();
  const PlanningProblem sweep(*plan->arm, *plan->far_checker, plan->p_M_incision,
                              task.planner.rcm_bound, seed, GoalSpec{}, plan->stage_dofs);
  const std::optional<AspirationPort>& port = plan->tool.aspiration_port;

  // Every layer's runs: where the tool can take the tip along the layer's track, then the band
  // its tracks leave beside the edge of what it can reach (on a lattice of a quarter track
  // spacing, in two planes a quarter layer above and below the layer: the reach of what the tool
  // can take changes with depth).
  Progress(options, "solving the sweep's configurations", 0.5);
  // The lens the tool can reach: a lattice of 0.25 mm over the sweep's region, each node solved
  // as a waypoint is (when first asked). A node counts when it can be taken, keeps the capsule's
  // margin and lies within a node of the capsulorhexis (the nearest node of a lens sample at the
  // region's edge may lie just outside it, above the lens' front, say); a lens sample counts
  // when its nearest node does. The fill of each layer: the nodes within half a layer of it that
  // count.
  constexpr double kReachSpacing = 0.25 * kMm;
  const double R = spec.capsulorhexis_radius;
  const double front = lens.layers.front().depth - 0.5 * spec.layer_thickness;
  const double back = lens.layers.back().depth + 0.5 * spec.layer_thickness;
  const Eigen::Vector3d origin(lens.axis_M.x() - R, lens.axis_M.y() - R, front);
  const int nxy = static_cast<int>(std::floor(2 * R / kReachSpacing)) + 1;
  const int nz = static_cast<int>(std::floor((back - front) / kReachSpacing)) + 1;
  std::vector<std::int8_t> reachable(static_cast<std::size_t>(nxy) * nxy * nz, -1);
  Configuration node_seed = seed;
  const auto node = [&](int i, int j, int k) {
    return Eigen::Vector3d(origin + kReachSpacing * Eigen::Vector3d(i, j, k));
  };
  const auto can_take = [&](int i, int j, int k) {
    std::int8_t& r = reachable[(static_cast<std::size_t>(k) * nxy + j) * nxy + i];
    if (r < 0) {
      const std::optional<Configuration> x =
          TipConfiguration(sweep, node(i, j, k), node_seed, port);
      r = x ? 1 : 0;
      if (x) node_seed = *x;
    }
    return r == 1;
  };
  const auto counts = [&](int i, int j, int k) {
    const Eigen::Vector3d p = node(i, j, k);
    return (p.head<2>() - lens.axis_M).norm() <= R + kReachSpacing &&
           lens.capsule.Clearance(p) >= tip_margin && can_take(i, j, k);
  };
  // A tip within `cover` of a node sweeps every lens sample whose nearest node it is: the
  // coverage's reach less the node cell's half diagonal, and 20 µm for the curve's smoothing.
  const double cover = std::hypot(0.5 * spec.track_spacing, 0.5 * spec.layer_thickness) -
                       0.5 * std::sqrt(3.0) * kReachSpacing - 20e-6;
  std::vector<std::vector<SweepRun>> layer_runs;
  Configuration warm = seed;
  lens.valid_waypoints = 0;
  for (std::size_t l = 0; l < lens.layers.size(); ++l) {
    SweepRunPoints points;
    AddSweepRuns(sweep, lens.layers[l].waypoints, &warm, port, kPathSpacing, &points,
                 &lens.valid_waypoints);
    std::vector<Eigen::Vector3d> fill;
    for (int k = 0; k < nz; ++k) {
      const double dz = node(0, 0, k).z() - lens.layers[l].depth;
      if (dz < -0.5 * spec.layer_thickness || dz >= 0.5 * spec.layer_thickness) continue;
      for (int j = 0; j < nxy; ++j) {
        for (int i = 0; i < nxy; ++i) {
          const Eigen::Vector3d p = node(i, j, k);
          if (counts(i, j, k)) {
            fill.push_back(p);
          }
        }
      }
    }
    AddFillRuns(sweep, fill, &warm, port, kPathSpacing, cover, &points);
    layer_runs.push_back(std::move(points.runs));
  }
  MotionPlannerOptions mo;
  mo.path.planner = task.planner.name;
  mo.path.time_budget = task.planner.time_budget;
  mo.path.seed = task.planner.seed;
  // Insert: from the wound to the first run's start.
  Progress(options, "planning the insertion", 0.6);
  const Configuration* first = nullptr;
  for (const auto& runs : layer_runs) {
    if (!runs.empty()) {
      first = &runs.front().front();
      break;
    }
  }
  if (first == nullptr) {
    return Fail(plan, ProcedureStatus::kUnreachable,
                "docked at the incision, the tool can take no point of the sweep within the arm's "
                "limits and the margins (" +
                    plan->reach.Summary() + ")");
  }
  // The start: the tool through the wound on the line to the sweep's first point (the same
  // direction, so the same joints but the insertion), its port up.
  const Eigen::Vector3d p_first = sweep.ToolPose(*first).translation();
  const double entry = plan->port_radius + 0.3 * kMm;
  const std::optional<Configuration> x0 = TipConfiguration(
      sweep, plan->p_M_incision + entry * (p_first - plan->p_M_incision).normalized(), *first,
      port);
  if (!x0) {
    return Fail(plan, ProcedureStatus::kNoIncision,
                "the tool cannot stand in the wound toward the sweep's first point within its "
                "limits and margins");
  }
  ProcedurePhase insert;
  insert.name = "insert";
  insert.problem = sweep.WithStart(*x0);
  insert.max_tip_speed = task.speeds.approach;
  insert.aspiration = spec.aspiration_idle;
  insert.plan = MoveTo(sweep, *x0, *first, "into_the_lens", task.speeds.approach, mo, kRate);
  if (!AddPhase(plan, std::move(insert))) return;

  // Each layer: to its first run, along every run, between them. A run the tool cannot move to
  // is left out (the criteria count what the planned tip sweeps).
  Configuration at = *first;
  for (std::size_t l = 0; l < layer_runs.size(); ++l) {
    if (layer_runs[l].empty()) continue;
    Progress(options, fmt::format("planning layer {} of {}", l + 1, layer_runs.size()),
             0.6 + 0.3 * static_cast<double>(l) / layer_runs.size());
    ProcedurePhase phase;
    phase.name = fmt::format("layer_{}", l + 1);
    phase.problem = sweep.WithStart(at);
    phase.max_tip_speed = task.speeds.work;
    phase.aspiration = spec.aspiration_sweep;
    phase.plan.status = PlanStatus::kSolved;
    phase.plan.planner = "none";
    for (const SweepRun& run : layer_runs[l]) {
      if ((run.front() - at).cwiseAbs().maxCoeff() > 1e-12) {
        MotionPlan move = MoveTo(sweep, at, run.front(), "to_run", task.speeds.work, mo, kRate);
        if (!move.ok()) {
          ++lens.runs_left_out;
          continue;
        }
        Append(&phase.plan, std::move(move));
      }
      {
        // A run of one point is a dwell there, as long as the sweep takes over a point's spacing.
        MotionPlan along =
            run.size() >= 2
                ? SegmentPlan(sweep.WithStart(run.front()), "sweep",
                              SweepTrajectory(sweep, run, kPathSpacing, task.speeds.work, kRate),
                              kRate)
                : SegmentPlan(sweep.WithStart(run.front()), "dwell",
                              Hold(run.front(), kPathSpacing / task.speeds.work), kRate);
        if (!along.ok()) {
          // The straight-in-configuration pieces kept the contract at their ends; between them
          // the curve did not: the run is left out (the tool stays where it was moved to).
          ++lens.runs_left_out;
          at = run.front();
          continue;
        }
        Append(&phase.plan, std::move(along));
      }
      at = run.back();
    }
    if (phase.plan.segments.empty()) continue;
    Finish(&phase);
    plan->phases.push_back(std::move(phase));
  }

  // Retract: back to where the insertion began.
  Progress(options, "planning the retraction", 0.9);
  ProcedurePhase retract;
  retract.name = "retract";
  retract.problem = sweep.WithStart(at);
  retract.max_tip_speed = task.speeds.retract;
  retract.aspiration = spec.aspiration_idle;
  retract.plan = MoveTo(sweep, at, *x0, "to_the_wound", task.speeds.retract, mo, kRate);
  if (!AddPhase(plan, std::move(retract))) return;

  // The criteria over the sweep's samples (every layer's), the tip every 10 µm or closer.
  Progress(options, "measuring the sweep", 0.95);
  std::vector<Eigen::Vector3d> tips;
  lens.capsule_clearance = kInf;
  for (const ProcedurePhase& phase : plan->phases) {
    if (phase.name.rfind("layer_", 0) != 0) continue;
    for (const MotionSegment& segment : phase.plan.segments) {
      const int stride = std::max(1, static_cast<int>(10e-6 / task.speeds.work * kRate));
      for (int k = 0; k < segment.samples.size(); k += stride) {
        const Eigen::Vector3d tip = sweep.ToolPose(segment.samples.q.col(k)).translation();
        tips.push_back(tip);
        lens.capsule_clearance =
            std::min(lens.capsule_clearance, lens.capsule.Clearance(tip) - plan->tool.shaft_radius);
      }
    }
  }
  const auto counted = [&](const Eigen::Vector3d& q) {
    const Eigen::Vector3d g = (q - origin) / kReachSpacing;
    return counts(std::clamp(static_cast<int>(std::lround(g.x())), 0, nxy - 1),
                  std::clamp(static_cast<int>(std::lround(g.y())), 0, nxy - 1),
                  std::clamp(static_cast<int>(std::lround(g.z())), 0, nz - 1));
  };
  lens.swept = MeasureSweepCoverage(spec, plan->scan, lens.capsule, lens.axis_M, tip_margin, tips,
                                    0.1 * kMm, counted);
  if (!lens.Met()) {
    return Fail(
        plan, ProcedureStatus::kCriteriaNotMet,
        fmt::format("the planned sweep covers {:.1f} % of the lens the tool can reach (95 % "
                    "asked), its least clearance to the posterior capsule {:.3f} mm "
                    "({:.3f} mm asked)",
                    100.0 * lens.swept.fraction(), lens.capsule_clearance * 1e3,
                    lens.capsule_margin * 1e3));
  }
  plan->status = ProcedureStatus::kPlanned;
  plan->message.clear();
}

// The segments of the phases that planned, in order: what Samples() joins and D5() follows.
std::vector<std::pair<const ProcedurePhase*, const MotionSegment*>> PlannedSegments(
    const ProcedurePlan& plan) {
  std::vector<std::pair<const ProcedurePhase*, const MotionSegment*>> out;
  for (const ProcedurePhase& phase : plan.phases) {
    if (!phase.plan.ok()) continue;
    for (const MotionSegment& s : phase.plan.segments) out.emplace_back(&phase, &s);
  }
  return out;
}

}  // namespace

std::string_view ToString(ProcedureStatus status) {
  switch (status) {
    case ProcedureStatus::kPlanned:
      return "planned";
    case ProcedureStatus::kCriteriaNotMet:
      return "criteria_not_met";
    case ProcedureStatus::kNoIncision:
      return "no_incision";
    case ProcedureStatus::kNoTarget:
      return "no_target";
    case ProcedureStatus::kUnreachable:
      return "unreachable";
    case ProcedureStatus::kPlanFailed:
      return "plan_failed";
  }
  return "unknown";
}

int ProcedurePlan::LensGeometry::waypoints() const {
  int n = 0;
  for (const SweepLayer& layer : layers) n += static_cast<int>(layer.waypoints.size());
  return n;
}

MotionPlan ProcedurePlan::Combined() const {
  MotionPlan all;
  all.status = PlanStatus::kSolved;
  for (const ProcedurePhase& phase : phases) {
    if (!phase.plan.ok() && all.ok()) {
      all.status = phase.plan.status;
      all.message = phase.name + ": " + phase.plan.message;
    }
    for (const MotionSegment& s : phase.plan.segments) {
      MotionSegment named;  // the samples left out: Samples() joins them
      named.name = phase.name + "/" + s.name;
      named.trajectory = s.trajectory;
      named.validation = s.validation;
      named.rcm_bound = s.rcm_bound;
      all.segments.push_back(std::move(named));
    }
    all.plan_time += phase.plan.plan_time;
    all.optimize_time += phase.plan.optimize_time;
    all.validate_time += phase.plan.validate_time;
    all.total_time += phase.plan.total_time;
    all.optimizer_iterations += phase.plan.optimizer_iterations;
    if (all.planner.empty() && phase.plan.planner != "none") all.planner = phase.plan.planner;
  }
  if (phases.empty()) {
    all.status = PlanStatus::kTimeout;
    all.message = message;
  }
  return all;
}

TrajectorySamples ProcedurePlan::Samples() const {
  std::vector<const MotionSegment*> planned;
  for (const auto& [phase, segment] : PlannedSegments(*this)) planned.push_back(segment);
  return JoinSamples(planned);
}

const PlanningProblem* ProcedurePlan::FirstProblem() const {
  for (const ProcedurePhase& p : phases) {
    if (p.problem) return &*p.problem;
  }
  return nullptr;
}

std::vector<double> ProcedurePlan::D5() const {
  // The same samples as Samples(): every later segment's first sample repeats the one before.
  std::vector<double> d5;
  const ProcedurePhase* current = nullptr;
  std::size_t offset = 0;  // into the phase's d5: its segments' samples, each counted
  bool first_segment = true;
  for (const auto& [phase, segment] : PlannedSegments(*this)) {
    if (phase != current) {
      current = phase;
      offset = 0;
    }
    for (int i = 0; i < segment->samples.size(); ++i) {
      if (i == 0 && !first_segment) continue;
      const std::size_t k = offset + static_cast<std::size_t>(i);
      d5.push_back(k < phase->d5.size() ? phase->d5[k] : phase->d5_start);
    }
    offset += static_cast<std::size_t>(segment->samples.size());
    first_segment = false;
  }
  return d5;
}

std::unique_ptr<ProcedurePlan> PlanProcedure(const TaskSpec& task, const DryRunOptions& options) {
  const Clock::time_point t0 = Clock::now();
  auto plan = std::make_unique<ProcedurePlan>();
  plan->task = task;
  Progress(options, "loading the eye", 0.0);
  plan->robot = LoadRobotDescription(task.robot);
  plan->tool = LoadToolDescription(task.tool);
  Loaded loaded = LoadScan(task, options, plan->tool, &plan->kind);
  const EyeKind wanted =
      task.procedure == Procedure::kSubretinalInjection ? EyeKind::kPosterior : EyeKind::kAnterior;
  if (plan->kind != wanted) {
    throw std::invalid_argument(fmt::format(
        "{}: {} needs {} eye; this one is {}", options.eye.value_or(task.eye).string(),
        ToString(task.procedure), wanted == EyeKind::kAnterior ? "an anterior" : "a posterior",
        ToString(plan->kind)));
  }
  plan->scan = std::move(loaded.scan);
  // The retina's layers are continuous: a gap the segmentation left in one (no convincing edge
  // in a few columns, between columns where it found it) is bridged when it is at most
  // `bridge_gaps` wide; wider gaps stay unknown. The report counts the nodes bridged.
  if (plan->kind == EyeKind::kPosterior && options.bridge_gaps > 0.0) {
    plan->rpe_bridged.assign(static_cast<std::size_t>(plan->scan.grid.size()), false);
    plan->bridged += BridgeGaps(&plan->scan, "ilm", options.bridge_gaps, nullptr);
    plan->bridged += BridgeGaps(&plan->scan, "rpe", options.bridge_gaps, &plan->rpe_bridged);
  }
  if (plan->kind == EyeKind::kAnterior && options.bridge_gaps > 0.0) {
    // So are the cornea's and the lens' surfaces (not the iris': its gap is the pupil).
    for (const char* surface :
         {"cornea_anterior", "cornea_posterior", "lens_anterior", "lens_posterior"}) {
      plan->bridged += BridgeGaps(&plan->scan, surface, options.bridge_gaps, nullptr);
    }
  }
  plan->timing.load = Seconds(t0);

  Progress(options, "building the anatomy model", 0.25);
  const Clock::time_point t_model = Clock::now();
  AnatomyOptions ao;
  ao.resolution = options.resolution;
  ao.margins = task.margins;
  ao.occluders = loaded.occluders;
  ao.build_octree = options.build_octree;
  if (task.procedure == Procedure::kLensExtraction) {
    // The capsulorhexis about the limbus' centre (else the lens' apex): the anterior capsule
    // is open there, the lens swept through it.
    plan->lens.emplace();
    const LimbusFit limbus = FindLimbus(plan->scan);
    plan->lens->axis_M = limbus.ok ? limbus.centre_M : LensApex(plan->scan);
    ao.capsulorhexis = AnatomyOptions::Capsulorhexis{plan->lens->axis_M,
                                                     task.lens_extraction->capsulorhexis_radius};
  }
  plan->model = std::make_unique<AnatomyModel>(plan->scan, plan->kind, ao);
  // A posterior eye's globe: fitted once, for the pars plana incision and the widened model.
  if (plan->kind == EyeKind::kPosterior) {
    const GlobeFit globe = FitGlobe(plan->scan);
    if (globe.ok) plan->globe = globe;
  }
  const IncisionPlacement incision =
      plan->kind == EyeKind::kPosterior && task.incision.site == IncisionSite::kParsPlana
          ? PlaceParsPlanaIncision(task.incision, plan->globe.value_or(FitGlobe(plan->scan)),
                                   options.globe)
          : PlaceIncision(task.incision, plan->scan, plan->kind);
  if (!incision.ok) {
    Fail(plan.get(), ProcedureStatus::kNoIncision, incision.why);
    plan->timing.total = Seconds(t0);
    return plan;
  }
  plan->p_M_incision = incision.p_M;
  if (plan->globe) {
    ao.build_octree = false;
    const GeometricScan wide =
        WidenWithGlobe(plan->scan, *plan->globe, plan->p_M_incision, options.globe);
    plan->path_model = std::make_unique<AnatomyModel>(wide, plan->kind, ao);
    ao.margins[static_cast<int>(Tissue::kUnknown)] = 0.0;
    plan->near_path_model = std::make_unique<AnatomyModel>(wide, plan->kind, ao);
  }
  plan->timing.model = Seconds(t_model);

  const Clock::time_point t_plan = Clock::now();
  if (task.procedure == Procedure::kSubretinalInjection) {
    PlanSubretinal(plan.get(), options);
  } else {
    PlanLens(plan.get(), options);
  }
  plan->timing.plan = Seconds(t_plan);
  plan->timing.total = Seconds(t0);
  Progress(options, "planned", 1.0);
  return plan;
}

namespace {

Json Mm(const Eigen::Vector3d& p) { return {p.x() * 1e3, p.y() * 1e3, p.z() * 1e3}; }

}  // namespace

nlohmann::ordered_json ProcedureReport(const ProcedurePlan& plan,
                                       const std::string& trajectory_file) {
  Json j;
  j["status"] = std::string(ToString(plan.status));
  j["message"] = plan.message;
  j["procedure"] = std::string(ToString(plan.task.procedure));
  j["task"] = plan.task.file.string();
  j["incision_M_mm"] = Mm(plan.p_M_incision);
  j["port_radius_mm"] = plan.port_radius * 1e3;
  j["bridged_nodes"] = plan.bridged;
  if (plan.globe) {
    j["globe"] = {{"centre_M_mm", Mm(plan.globe->centre_M())},
                  {"radius_mm", plan.globe->radius * 1e3},
                  {"rms_residual_um", plan.globe->rms_residual * 1e6},
                  {"retina_thickness_um", plan.globe->retina_thickness * 1e6}};
  }
  j["reach"] = {{"targets", plan.reach.targets},
                {"reachable", plan.reach.reachable},
                {"worst_miss_mm", plan.reach.worst_miss * 1e3},
                {"summary", plan.reach.Summary()}};
  if (plan.subretinal && plan.subretinal->ok) {
    const SubretinalGeometry& g = *plan.subretinal;
    j["geometry"] = {{"axis_M", {g.axis_M.x(), g.axis_M.y(), g.axis_M.z()}},
                     {"ilm_M_mm", Mm(g.p_M_ilm)},
                     {"rpe_M_mm", Mm(g.p_M_rpe)},
                     {"retina_thickness_um", g.retina_thickness * 1e6},
                     {"pre_injection_M_mm", Mm(g.p_M_pre_injection)},
                     {"final_M_mm", Mm(g.p_M_final)},
                     {"near_field_steps", g.near_field_steps}};
  }
  if (plan.lens) {
    const ProcedurePlan::LensGeometry& l = *plan.lens;
    Json layers = Json::array();
    for (const SweepLayer& layer : l.layers) {
      layers.push_back({{"depth_mm", layer.depth * 1e3},
                        {"waypoints", static_cast<int>(layer.waypoints.size())}});
    }
    j["lens"] = {{"capsulorhexis_centre_M_mm", {l.axis_M.x() * 1e3, l.axis_M.y() * 1e3}},
                 {"capsule_margin_mm", l.capsule_margin * 1e3},
                 {"capsule",
                  {{"ok", l.capsule.ok},
                   {"centre_M_mm", Mm(l.capsule.centre_M)},
                   {"radius_mm", l.capsule.radius * 1e3},
                   {"rms_residual_um", l.capsule.rms_residual * 1e6},
                   {"max_residual_um", l.capsule.max_residual * 1e6},
                   {"samples", l.capsule.samples}}},
                 {"layers", layers},
                 {"waypoints", l.waypoints()},
                 {"coverage", l.coverage.fraction()},
                 {"valid_waypoints", l.valid_waypoints},
                 {"runs_left_out", l.runs_left_out},
                 {"reachable_fraction", l.reachable_fraction()}};
  }
  if (plan.subretinal_criteria) {
    const SubretinalCriteria& c = *plan.subretinal_criteria;
    // Unmeasured (no surface under the face): null.
    const auto um = [](bool found, double metres) { return found ? Json(metres * 1e6) : Json(); };
    j["criteria"] = {
        {"depth_from", c.from_ilm ? "below_ilm" : "above_rpe"},
        {"depth_asked_um", c.depth_asked * 1e6},
        {"depth_measured_um", um(std::isfinite(c.depth_measured), c.depth_measured)},
        {"depth_error_um", um(std::isfinite(c.depth_error), c.depth_error)},
        {"depth_tolerance_um", c.depth_tolerance * 1e6},
        {"lateral_error_um", c.lateral_error * 1e6},
        {"in_retina", c.in_retina},
        {"tip_M_mm", Mm(c.p_M_tip)},
        {"axis_M", {c.z_M_tool.x(), c.z_M_tool.y(), c.z_M_tool.z()}},
        {"tip_rpe_clearance_um", um(std::isfinite(c.rpe_clearance), c.rpe_clearance)},
        {"end_face_rpe_clearance_um", um(c.end_face_rpe.found, c.end_face_rpe.distance)},
        {"end_face_ilm_clearance_um", um(c.end_face_ilm.found, c.end_face_ilm.distance)},
        {"near_field_end_face_rpe_clearance_um", plan.rpe_clearance * 1e6},
        {"final_over_bridged_rpe", plan.final_over_bridged_rpe},
        {"met", c.Met() && plan.rpe_clearance > 0.0}};
  } else if (plan.lens && plan.lens->swept.samples > 0) {
    const ProcedurePlan::LensGeometry& l = *plan.lens;
    j["criteria"] = {{"swept_fraction_of_reachable", l.swept.fraction()},
                     {"swept_fraction_asked", 0.95},
                     {"reachable_fraction", l.reachable_fraction()},
                     {"capsule_clearance_mm", l.capsule_clearance * 1e3},
                     {"capsule_margin_mm", l.capsule_margin * 1e3},
                     {"met", l.Met()}};
  } else {
    j["criteria"] = nullptr;
  }
  const PlanningProblem* any = plan.FirstProblem();
  j["plan"] = any != nullptr ? PlanReport(*any, plan.Combined(), trajectory_file) : Json(nullptr);
  Json phases = Json::array();
  for (const ProcedurePhase& p : plan.phases) {
    Json e;
    e["name"] = p.name;
    e["status"] = std::string(ToString(p.plan.status));
    e["duration_s"] = p.plan.duration();
    e["tip_speed_limit_mm_s"] = p.max_tip_speed * 1e3;
    e["max_tip_speed_mm_s"] = p.tip_speed * 1e3;
    e["d5_mm"] = {(p.d5.empty() ? p.d5_start : p.d5.front()) * 1e3,
                  (p.d5.empty() ? p.d5_start : p.d5.back()) * 1e3};
    e["aspiration_ml_min"] = p.aspiration * 6e7;
    e["plan"] = p.problem ? PlanReport(*p.problem, p.plan, trajectory_file) : Json(nullptr);
    phases.push_back(std::move(e));
  }
  j["phases"] = phases;
  j["timing_s"] = {{"load", plan.timing.load},
                   {"model", plan.timing.model},
                   {"plan", plan.timing.plan},
                   {"total", plan.timing.total}};
  return j;
}

namespace {

// The final tip's close-up: the section through the tool axis and the beam (the plane in which
// the end face's tilt shows), the scan's labels, the shaft's outline ending in its end face (the
// disc seen edge-on), and the end face's least distance to the surface the depth was asked from
// (the RPE, or the ILM) as a line between the two nearest points, with its length in the title.
void WriteTipPicture(const AnatomyModel& model, const SubretinalCriteria& c,
                     const std::filesystem::path& file) {
  const Eigen::Vector3d z = Eigen::Vector3d::UnitZ();
  Eigen::Vector3d across = c.z_M_tool - c.z_M_tool.dot(z) * z;  // the axis' lateral part
  if (across.norm() < 1e-6) across = Eigen::Vector3d::UnitX();
  const Eigen::Vector3d u = across.normalized();
  const double r = c.face_radius;
  const double width = std::max(0.25e-3, 10.0 * r);
  const double height = 0.75 * width;
  // In the plane, the end face's edge-on segment: the tip ± r along the in-plane normal.
  // (A vertical axis has no such normal of its own: the picture's horizontal then.)
  const Eigen::Vector3d tilt = z - z.dot(c.z_M_tool) * c.z_M_tool;
  const Eigen::Vector3d n = tilt.norm() < 1e-6 ? u : tilt.normalized();
  const Eigen::Vector3d back = -c.z_M_tool * width;  // far enough to leave the picture
  SectionDrawing drawing;
  drawing.lines_M.push_back(
      {c.p_M_tip + r * n + back, c.p_M_tip + r * n, c.p_M_tip - r * n, c.p_M_tip - r * n + back});
  // The surface the depth was asked from.
  const SurfaceClearance& f = c.from_ilm ? c.end_face_ilm : c.end_face_rpe;
  const char* surface = c.from_ilm ? "ILM" : "RPE";
  std::string clearance = fmt::format("the {} was not found under the end face", surface);
  if (f.found) {
    drawing.lines_M.push_back({f.p_M_face, f.p_M_surface});
    drawing.points_M.emplace_back(f.p_M_surface, fmt::format("{} nearest", surface));
    clearance = fmt::format("the end face's least distance to the {} is {:.1f} um", surface,
                            f.distance * 1e6);
  }
  const std::string title = fmt::format(
      "Final tip: section through the tool axis and the beam. The shaft ({:.0f} um across) ends "
      "in its end face, a flat disc normal to the axis; {} ({} {:.1f} um asked, {:.1f} um "
      "tolerated).",
      2.0 * r * 1e6, clearance, c.from_ilm ? "below_ilm" : "above_rpe", c.depth_asked * 1e6,
      c.depth_tolerance * 1e6);
  WriteSectionPicture(model, file, c.p_M_tip, u, z, width, height, width / 300.0, drawing, title);
}

}  // namespace

std::vector<std::filesystem::path> WriteProcedureFiles(const ProcedurePlan& plan,
                                                       const std::filesystem::path& dir) {
  std::error_code error;
  std::filesystem::create_directories(dir, error);
  if (error) throw std::runtime_error("cannot create " + dir.string() + ": " + error.message());
  std::vector<std::filesystem::path> files;
  const PlanningProblem* any = plan.FirstProblem();
  const TrajectorySamples samples = plan.Samples();
  PictureOptions pictures;
  pictures.bscans = 0;
  pictures.prefix = "plan";
  const bool planned =
      plan.status == ProcedureStatus::kPlanned || plan.status == ProcedureStatus::kCriteriaNotMet;
  if (planned && any != nullptr && samples.size() > 0) {
    const std::filesystem::path csv = dir / "trajectory.csv";
    WriteTrajectoryCsv(*any, samples, csv, plan.D5());
    files.push_back(csv);
    for (int k = 0; k < samples.size(); k += 10) {
      pictures.overlay.path_M.push_back(any->ToolPose(samples.q.col(k)).translation());
    }
  }
  pictures.overlay.points_M.emplace_back(plan.p_M_incision, "incision");
  if (plan.subretinal && plan.subretinal->ok) {
    pictures.overlay.points_M.emplace_back(plan.subretinal->p_M_pre_injection, "pre-injection");
    pictures.overlay.points_M.emplace_back(plan.subretinal->p_M_final, "target");
    pictures.rows_through_M.push_back(plan.subretinal->p_M_final);
  }
  if (plan.lens && pictures.overlay.path_M.empty()) {
    // The sweep's waypoints, layer after layer (when no phase was planned).
    for (const SweepLayer& layer : plan.lens->layers) {
      pictures.overlay.path_M.insert(pictures.overlay.path_M.end(), layer.waypoints.begin(),
                                     layer.waypoints.end());
    }
    if (!plan.lens->layers.empty() && !plan.lens->layers.front().waypoints.empty()) {
      pictures.rows_through_M.push_back(plan.lens->layers.front().waypoints.front());
    }
  }
  for (const auto& f : WriteAnatomyPictures(*plan.model, dir, pictures)) files.push_back(f);
  if (plan.path_model) {
    // The widened model seen from above shows its window's unknown only: B-scans alone.
    pictures.prefix = "globe";
    pictures.enface = false;
    pictures.rows_through_M.push_back(plan.p_M_incision);
    for (const auto& f : WriteAnatomyPictures(*plan.path_model, dir, pictures)) {
      files.push_back(f);
    }
  }
  if (plan.subretinal_criteria) {
    const std::filesystem::path tip = dir / "plan_tip.png";
    WriteTipPicture(*plan.model, *plan.subretinal_criteria, tip);
    files.push_back(tip);
  }
  if (plan.model->octree() != nullptr) {
    WriteOcTreeFile(*plan.model, dir / "anatomy.bt");
    files.push_back(dir / "anatomy.bt");
  }
  const std::filesystem::path report = dir / "report.json";
  Json j = ProcedureReport(plan, "trajectory.csv");
  Json list = Json::array();
  for (const auto& f : files) list.push_back(f.filename().string());
  list.push_back("report.json");
  j["files"] = list;
  WriteTextFileAtomically(report, j.dump(2) + "\n");
  files.push_back(report);
  return files;
}

}  // namespace sclera
