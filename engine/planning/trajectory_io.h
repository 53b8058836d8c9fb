#pragma once

#include <filesystem>
#include <span>
#include <string>

#include <nlohmann/json.hpp>

#include "engine/planning/motion_planner.h"
#include "engine/planning/planning_problem.h"

namespace sclera {

/// Writes a motion's samples as the trajectory CSV (README, "Trajectory file"): a header, then
/// one row per sample (1 kHz): `t_s,theta1_deg,theta2_deg,d3_mm,theta4_deg,d5_mm`, then
/// `stage_x_mm,stage_y_mm,stage_z_mm` when the stage is planned, then the calibrated model's tool
/// line in M, `tip_x_mm,tip_y_mm,tip_z_mm,axis_x,axis_y,axis_z`. d5 (the tool function) is held
/// at `d5` [m]. Written beside the target and renamed, so a crash never leaves half a file.
/// @throws std::runtime_error when the file cannot be written.
void WriteTrajectoryCsv(const PlanningProblem& problem, const TrajectorySamples& samples,
                        const std::filesystem::path& file, double d5 = 0.0);
/// The same with d5 given at each sample [m] (the tool's function moving: an injection's
/// plunger, say).
/// @throws std::invalid_argument when `d5` does not hold one value per sample.
void WriteTrajectoryCsv(const PlanningProblem& problem, const TrajectorySamples& samples,
                        const std::filesystem::path& file, std::span<const double> d5);

/// The plan's report (README, "Plan report"): `status`, `message`, `trajectory` (the CSV's file
/// name), `duration_s`, `incision_M_mm`, `rcm_bound_mm`, `max_rcm_error_mm`, `clearance`
/// (`{"<label>": {"min_mm", "margin_mm", "t_s"}}`), `timing_s` (`plan`, `optimize`, `validate`,
/// `total`), `planner`, `optimizer_iterations`, `samples`, `max_velocity` and
/// `max_acceleration` per DOF in file units, `violations` (each described), `segments`.
[[nodiscard]] nlohmann::ordered_json PlanReport(const PlanningProblem& problem,
                                                const MotionPlan& plan,
                                                const std::string& trajectory_file);

}  // namespace sclera
