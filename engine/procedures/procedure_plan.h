#pragma once

#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/planning/motion_planner.h"
#include "engine/planning/planning_problem.h"
#include "geometry/anatomy/anatomy_model.h"
#include "geometry/anatomy/collision.h"
#include "geometry/anatomy/tool_description.h"
#include "geometry/kinematics/calibrated_arm.h"
#include "geometry/robot/robot_description.h"
#include "tasks/docking.h"
#include "tasks/globe.h"
#include "tasks/lens_extraction.h"
#include "tasks/subretinal_injection.h"
#include "tasks/task_file.h"

namespace sclera {

/// How a procedure's dry run ends.
enum class ProcedureStatus {
  kPlanned,         ///< every phase planned and validated, and the success criteria hold
  kCriteriaNotMet,  ///< every phase planned and validated, but a success criterion fails
  kNoIncision,      ///< the incision cannot be placed on this eye
  kNoTarget,        ///< the target cannot be placed (no retina there, too thin, no lens)
  kUnreachable,     ///< a target lies outside the docked arm's reach
  kPlanFailed,      ///< a phase found no valid motion
};
/// "planned", "criteria_not_met", "no_incision", "no_target", "unreachable", "plan_failed".
[[nodiscard]] std::string_view ToString(ProcedureStatus status);

/// One phase of a procedure: its validated motion (segments in order, against the phase's
/// problem) and what the tool's function does meanwhile.
struct ProcedurePhase {
  std::string name;  ///< "approach", "near_field", "inject", "retract", …
  /// The problem the phase was planned and validated on (its checker's obstacles are the
  /// phase's: the near field's exclude the retina it enters).
  std::optional<PlanningProblem> problem;
  MotionPlan plan;
  /// d5 at each sample of the phase's segments in order, every segment's samples counted [m];
  /// empty (or short): held at `d5_start`.
  std::vector<double> d5;
  double d5_start = 0.0;
  double aspiration = 0.0;     ///< [m³/s] while the phase runs
  double max_tip_speed = 0.0;  ///< the task's limit for it [m/s]
  double tip_speed = 0.0;      ///< the fastest the tip moves in it [m/s]
};

/// How a dry run goes.
struct DryRunOptions {
  std::optional<std::filesystem::path> eye;  ///< instead of the task's eye
  int volume = 0;                            ///< which volume of the recorded eye
  double resolution = 20e-6;                 ///< of the occupancy tree [m]
  bool build_octree = true;                  ///< for the `.bt` file
  GlobeOptions globe;
  /// Gaps in the ILM and the RPE (a posterior eye), in the cornea's and the lens' surfaces (an
  /// anterior eye), at most this wide along a grid row or column, between nodes where the
  /// segmentation found them, are bridged linearly (those surfaces are continuous); wider ones
  /// stay unknown [m]. 0: none.
  double bridge_gaps = 0.12e-3;
  /// Told what is being done and how far along it is (0…1), from the calling thread.
  std::function<void(std::string_view step, double fraction)> progress;
};

/// A procedure planned on a recorded eye (`sclera plan`): everything the plan was made from
/// (the eye's anatomy, the docked arm, the tool, the checkers), the phases and the criteria.
/// Not copyable (the problems point into it).
struct ProcedurePlan {
  TaskSpec task;
  ProcedureStatus status = ProcedureStatus::kPlanFailed;
  std::string message;  ///< why, when not planned

  RobotDescription robot;
  ToolDescription tool;
  std::unique_ptr<CalibratedArm> arm;
  EyeKind kind = EyeKind::kPosterior;
  GeometricScan scan;
  std::int64_t bridged = 0;       ///< surface nodes bridged (DryRunOptions::bridge_gaps)
  std::vector<bool> rpe_bridged;  ///< per grid node: the RPE there was bridged
  /// The RPE under the final tip (its end face and a node's diagonal) was bridged, not found.
  bool final_over_bridged_rpe = false;
  /// The scan's own model: the near field, the criteria, the pictures and the `.bt`.
  std::unique_ptr<AnatomyModel> model;
  /// The model the tool travels in from the incision: the scan widened over the globe (a
  /// posterior eye whose fundus fits a globe), else the scan's own.
  std::unique_ptr<AnatomyModel> path_model;
  /// The same for the near field: the unknown's margin 0 (the tip works beside tissue within a
  /// margin; it must not touch what the scan did not see), the other margins the task's.
  std::unique_ptr<AnatomyModel> near_path_model;
  std::optional<GlobeFit> globe;
  std::unique_ptr<ToolCollisionChecker> far_checker, near_checker;
  Eigen::Vector3d p_M_incision = Eigen::Vector3d::Zero();
  double port_radius = 0.0;  ///< the wound exempting the shaft [m]
  bool stage_dofs = false;
  ReachReport reach;

  std::vector<ProcedurePhase> phases;
  std::optional<SubretinalGeometry> subretinal;
  std::optional<SubretinalCriteria> subretinal_criteria;
  /// Lens extraction: the capsulorhexis' centre (the limbus' centre, else the lens' apex; x, y
  /// in M), the fitted posterior capsule, the sweep's layers and their coverage, and what the
  /// planned sweep achieves.
  struct LensGeometry {
    Eigen::Vector2d axis_M = Eigen::Vector2d::Zero();
    CapsuleFit capsule;
    double capsule_margin = 0.0;  ///< the task's, the tool's to the capsule [m]
    std::vector<SweepLayer> layers;
    SweepCoverage coverage;  ///< of the sweep region, by the layers' waypoints
    /// The waypoints the tool can take: within the docked arm's limits, with the margins kept.
    int valid_waypoints = 0;
    int runs_left_out = 0;  ///< runs of waypoints no valid motion reached
    /// The lens the tool can reach (the sweep region's lattice samples at which it can stand, of
    /// `swept.region`), and how much of it the planned tip sweeps: the first criterion, ≥ 95 %.
    SweepCoverage swept;
    /// The tool's least clearance to the fitted posterior capsule over the sweep (its tip's
    /// clearance less the tip's radius) [m]: the second criterion, ≥ capsule_margin.
    double capsule_clearance = 0.0;
    [[nodiscard]] int waypoints() const;
    /// The part of the sweep region within the tool's reach.
    [[nodiscard]] double reachable_fraction() const {
      return swept.region > 0 ? static_cast<double>(swept.samples) / swept.region : 0.0;
    }
    [[nodiscard]] bool Met() const {
      return swept.samples > 0 && swept.fraction() >= 0.95 && capsule_clearance >= capsule_margin;
    }
  };
  std::optional<LensGeometry> lens;
  /// The tool's least clearance to the choroid over the near field, at the tip's end face [m].
  double rpe_clearance = 0.0;
  struct Timing {
    double load = 0.0, model = 0.0, plan = 0.0, total = 0.0;  ///< [s]
  } timing;

  ProcedurePlan() = default;
  ProcedurePlan(const ProcedurePlan&) = delete;
  ProcedurePlan& operator=(const ProcedurePlan&) = delete;

  [[nodiscard]] bool ok() const { return status == ProcedureStatus::kPlanned; }
  /// The planned phases' samples in one, times running on (a phase that failed is left out).
  [[nodiscard]] TrajectorySamples Samples() const;
  /// d5 at each of Samples() [m].
  [[nodiscard]] std::vector<double> D5() const;
  /// All phases' segments as one motion plan, their samples left out (for the planning
  /// report's whole-plan figures; Samples() joins the samples).
  [[nodiscard]] MotionPlan Combined() const;
  /// The first phase's problem (its DOFs and tool line name the trajectory's columns); null
  /// when no phase was planned.
  [[nodiscard]] const PlanningProblem* FirstProblem() const;
};

/// The dry run of a task (README "Dry run"): loads the eye, segments it, builds the anatomy
/// model, places the incision and the procedure's targets, docks the arm and checks its reach,
/// then plans, optimizes and validates every phase at 1 kHz. Expected failures are statuses with
/// a message, not exceptions.
/// @throws SchemaError, VolumeFileError or std::runtime_error for files that cannot be read;
///         std::invalid_argument for an eye of the wrong kind for the procedure.
[[nodiscard]] std::unique_ptr<ProcedurePlan> PlanProcedure(const TaskSpec& task,
                                                           const DryRunOptions& options = {});

/// The dry run's report: status, message, procedure, incision, reach, the criteria, the whole
/// plan's figures (PlanReport over every phase's segments) and one entry per phase.
[[nodiscard]] nlohmann::ordered_json ProcedureReport(const ProcedurePlan& plan,
                                                     const std::string& trajectory_file);

/// Writes the dry run's files into `dir` (created when missing): `trajectory.csv` (all phases,
/// 1 kHz, d5 as the tool's function moves it), `report.json`, pictures of the anatomy with the
/// planned tip path (`plan_bscan_<j>.png`, `plan_enface.png`; for a widened posterior eye also
/// `globe_bscan_<j>.png` through the target and the incision) and `anatomy.bt`. Returns the files
/// written.
std::vector<std::filesystem::path> WriteProcedureFiles(const ProcedurePlan& plan,
                                                       const std::filesystem::path& dir);

}  // namespace sclera
