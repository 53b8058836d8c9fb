#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "geometry/calibration/measurements.h"
#include "geometry/kinematics/calibrated_arm.h"
#include "geometry/robot/robot_description.h"

namespace sclera {

/// What a calibration estimates: the CT parameters t_mb only, the CT and the FK parameters η
/// together (the paper's CT+FK), or only the tool link (joint 4's six parameters) after a
/// tool exchange.
enum class CalibrationMode { kCt, kCtFk, kTool };
[[nodiscard]] std::string_view ToString(CalibrationMode mode);
/// @throws std::invalid_argument for anything but "ct", "ct+fk", "tool".
[[nodiscard]] CalibrationMode CalibrationModeFromString(std::string_view text);

/// Name of calibration parameter i of γ = [η; t_mb] ("d1", …, "alpha4", "p_mb_x", "p_mb_y",
/// "p_mb_z", "r_mb_z", "r_mb_y", "r_mb_x").
[[nodiscard]] std::string CalibrationParameterName(int i);

struct CalibrationOptions {
  CalibrationMode mode = CalibrationMode::kCtFk;
  /// Weight of the axis residual (a unit-vector difference) against the position residual:
  /// the paper's error vector [Δp; w·Δz] [m].
  double axis_weight = 10e-3;
  /// A parameter is unobservable when its column of the column-scaled Jacobian lies within
  /// this sine of the span of the parameters kept before it (its effect is, to this fraction,
  /// what those parameters can do already).
  double rank_tolerance = 1e-6;
  int max_evaluations = 400;
  /// The measurement noise assumed for the parameters' standard deviations: RMS magnitude of
  /// the OCT tip error [m] and RMS tilt of the measured axis [rad] (paper: 15 µm, 0.035°).
  double noise_position = 15e-6;
  double noise_axis = 0.035 * M_PI / 180.0;
};

/// One calibration parameter after the fit: its value and its standard deviation under the
/// assumed measurement noise (SI: m or rad; 0 for a parameter held fixed).
struct ParameterEstimate {
  std::string name;
  double value = 0.0;
  double start = 0.0;  ///< the value the fit started from (nominal, or the base calibration)
  double std = 0.0;
  bool estimated = false;
  bool angle = false;
};

/// Position and orientation errors of a model against measurements: RMS, max and standard
/// deviation of |Δp| [m] and of the angle between the axes [rad].
struct ErrorStatistics {
  int poses = 0;
  double position_rms = 0.0, position_max = 0.0, position_std = 0.0;
  double orientation_rms = 0.0, orientation_max = 0.0, orientation_std = 0.0;
};

/// The errors of `arm` on the measurements of one set.
[[nodiscard]] ErrorStatistics EvaluateCalibration(const CalibratedArm& arm,
                                                  const std::vector<PoseMeasurement>& measurements,
                                                  bool validation_set);

/// What Calibrate found, as the paper's tables report it.
struct CalibrationReport {
  Calibration calibration;
  ErrorStatistics calibration_set, validation_set;                  ///< after
  ErrorStatistics nominal_calibration_set, nominal_validation_set;  ///< before (the start)
  std::vector<std::string> estimated_parameters;
  std::vector<std::string> fixed_parameters;  ///< unobservable here: kept at the start value
  std::vector<double> singular_values;        ///< of the column-scaled Jacobian, descending
  /// Every parameter of the mode, in γ's order, with its standard deviation.
  std::vector<ParameterEstimate> parameters;
  /// The weighted residual square sum per degree of freedom at the solution under the assumed
  /// noise: near 1 when the model fits down to the noise; well above 1 means more noise than
  /// assumed or an error the model cannot represent (the standard deviations are then optimistic).
  double noise_factor = 0.0;
  int evaluations = 0;
};

/// Levenberg–Marquardt (Eigen's, on the analytic parameter Jacobian) on the mode's parameters
/// of `start` (for ct and ct+fk, its X_MB first replaced by the rigid fit of the model's tips
/// to the measured ones, so no CT guess is needed), minimizing the paper's error vector over the
/// calibration set. Observability first: the Jacobian at the start, each column scaled to unit
/// norm, is orthogonalized column by column in a fixed order (CT, then the links from the base);
/// a parameter whose column adds no new direction is fixed at its start value and reported. The
/// estimated parameters' covariance is that of the least-squares estimator under the assumed noise,
/// (JᵀJ)⁻¹ JᵀΣJ (JᵀJ)⁻¹ with Σ the residuals' covariance (isotropic tip noise; axis noise
/// perpendicular to the axis only), at the solution.
/// @throws std::invalid_argument when the calibration set is empty, or (mode tool) has fewer
///         than 5 poses (the message says how many are needed).
[[nodiscard]] CalibrationReport Calibrate(const RobotDescription& robot, const Calibration& start,
                                          const std::vector<PoseMeasurement>& measurements,
                                          const CalibrationOptions& options);

/// Assembly errors of a robot as standard deviations (SI): what SimulateMeasurements draws.
struct AssemblyErrors {
  double joint_offset = 0.5 * M_PI / 180.0;       ///< θ1, θ2, θ4 offsets and d3's zero [rad]
  double insertion_offset = 0.2e-3;               ///< d3's zero [m]
  double axis_misalignment = 0.3 * M_PI / 180.0;  ///< α, β of the links [rad]
  double link_offset = 0.2e-3;                    ///< d, a, b of the links [m]
  double tool_offset = 0.3e-3;                    ///< link 4's a4, b4, d4 [m]
  double ct_position = 1e-3;                      ///< [m]
  double ct_angle = 1.0 * M_PI / 180.0;           ///< [rad]
  /// How differently a tool sits each time it is mounted (the tool-exchange error): link 4's
  /// d4, b4, a4 [m] and its θ4 offset, β4, α4 [rad] change by these at every exchange.
  double mount_offset = 0.05e-3;
  double mount_tilt = 0.1 * M_PI / 180.0;
};

/// Reads assembly errors from YAML (every key optional, each a quantity with its unit:
/// joint_offset, axis_misalignment, ct_angle, mount_tilt (angles); insertion_offset,
/// link_offset, tool_offset, ct_position, mount_offset (lengths)); keys left out keep
/// AssemblyErrors' defaults.
/// @throws SchemaError naming file, line and field.
[[nodiscard]] AssemblyErrors LoadAssemblyErrors(const std::filesystem::path& file);

struct SimulationOptions {
  int calibration_poses = 30;
  int validation_poses = 30;
  double noise_position = 15e-6;  ///< RMS magnitude of the OCT tip noise (paper: 15 µm) [m]
  double noise_axis = 0.035 * M_PI / 180.0;  ///< RMS tilt of the measured axis [rad]
  AssemblyErrors errors;
  /// Insertion depth range of the poses (the tip must be where the OCT sees it) [m].
  double d3_min = 2e-3, d3_max = 8e-3;
  std::uint64_t seed = 1;
};

/// A "true" robot (`nominal` with seeded assembly errors) and what OCT would measure of it at
/// seeded poses spread over the joint limits (|θ2| ≥ 5°, away from the singularity), with
/// Gaussian tip noise and an axis tilted by Gaussian noise. Deterministic per seed.
struct Simulation {
  Calibration truth;
  std::vector<PoseMeasurement> measurements;
};
[[nodiscard]] Simulation SimulateMeasurements(const RobotDescription& robot,
                                              const Calibration& nominal,
                                              const SimulationOptions& options);
/// What OCT would measure of the arm `truth` at seeded poses (options' counts, ranges and
/// noise; its errors are not used).
[[nodiscard]] std::vector<PoseMeasurement> SimulatePoses(const RobotDescription& robot,
                                                         const Calibration& truth,
                                                         const SimulationOptions& options,
                                                         std::uint64_t seed);

/// Precision measurements (paper, Precision evaluation): each of `options`' calibration poses
/// commanded `repeats` times and measured with fresh OCT noise, all in the calibration set, every
/// measurement of a pose under its pose_id. With `tool_exchange`, the tool is removed and
/// mounted again before each measurement: link 4 of `truth` changes by `mount`'s mount_offset
/// and mount_tilt (drawn anew per exchange). Deterministic per seed.
[[nodiscard]] std::vector<PoseMeasurement> SimulatePrecision(const RobotDescription& robot,
                                                             const Calibration& truth,
                                                             const SimulationOptions& options,
                                                             int repeats, bool tool_exchange,
                                                             std::uint64_t seed);

}  // namespace sclera
