#pragma once

#include <filesystem>
#include <optional>
#include <string>

#include <Eigen/Core>

#include "geometry/kinematics/dh_chain.h"
#include "geometry/kinematics/ik_result.h"
#include "geometry/kinematics/joint_limits.h"
#include "geometry/kinematics/spm_arm.h"
#include "geometry/math/rigid_transform.h"
#include "geometry/robot/robot_description.h"

namespace sclera {

/// The CT parameters t_mb = [p_mb; r_mb] of the paper (OCT frame M ↔ base B): X_MB has rotation
/// RotationFromZyx(r_mb) and translation p_mb. Units: m, rad.
using CtParameters = Eigen::Matrix<double, 6, 1>;
[[nodiscard]] RigidTransform TransformFromCt(const CtParameters& t_mb);
[[nodiscard]] CtParameters CtFromTransform(const RigidTransform& X_MB);

/// What a calibration file holds: the FK parameters η of one arm and its CT parameters.
struct Calibration {
  std::string robot;  ///< robot name the calibration belongs to
  std::string arm;    ///< arm name
  std::string mode;   ///< how it was made: "nominal", "ct", "ct+fk", "tool"
  DhParameters eta;
  RigidTransform X_MB;  ///< the arm base B (at stage home) in the OCT frame M

  /// Nominal η for the robot's link angle, with X_MB as given.
  [[nodiscard]] static Calibration Nominal(const RobotDescription& robot, const std::string& arm,
                                           const RigidTransform& X_MB = RigidTransform());
};

/// Reads a calibration YAML file (strict schema; see README "Calibration file").
/// @throws SchemaError naming file, line and field for any problem.
[[nodiscard]] Calibration LoadCalibration(const std::filesystem::path& file);
/// The same from text; `file_label` names it in messages.
[[nodiscard]] Calibration ParseCalibration(std::string_view yaml_text,
                                           const std::string& file_label);
/// Writes a calibration as YAML that LoadCalibration reads back exactly (17 significant
/// digits). @throws std::runtime_error when the file cannot be written.
void SaveCalibration(const Calibration& calibration, const std::filesystem::path& file);
/// The YAML text SaveCalibration writes.
[[nodiscard]] std::string FormatCalibration(const Calibration& calibration);

/// Number of calibration parameters γ = [η; t_mb].
inline constexpr int kNumCalibrationParameters = DhParameters::kSize + 6;
/// Derivatives of p_M_tip (rows 0–2) and z_M_tool (rows 3–5) with respect to γ = [η; t_mb].
using CalibrationJacobian = Eigen::Matrix<double, 6, kNumCalibrationParameters>;

/// A calibrated arm: DH chain with calibrated η, CT transform X_MB, the arm's stage, and the
/// joint limits. Frames: B the arm base at stage home (the calibrated chain's base), M the OCT
/// frame. A stage reading s moves the base by StageOffset(arm, s), expressed in B.
class CalibratedArm {
 public:
  /// @throws std::invalid_argument when the calibration names another robot or an arm the
  ///         robot does not have.
  CalibratedArm(const RobotDescription& robot, const Calibration& calibration);

  [[nodiscard]] const DhChain& chain() const { return chain_; }
  [[nodiscard]] const RobotDescription& robot() const { return robot_; }
  [[nodiscard]] const RigidTransform& X_MB() const { return X_MB_; }
  [[nodiscard]] const JointLimits& limits() const { return limits_; }
  [[nodiscard]] const ArmDescription& arm() const { return arm_; }
  [[nodiscard]] const Calibration& calibration() const { return calibration_; }

  /// X_BT(q) with the calibrated chain, base at stage home.
  [[nodiscard]] RigidTransform ToolPoseInB(const JointVector& q) const;
  /// X_MT(q, s) = X_MB · Trans(StageOffset(s)) · X_BT(q).
  [[nodiscard]] RigidTransform ToolPoseInM(const JointVector& q,
                                           const Eigen::Vector3d& stage_reading) const;
  /// The stage reading at home (where X_MB holds).
  [[nodiscard]] const Eigen::Vector3d& stage_home() const { return arm_.stage.home; }

  /// Jacobian of p_M_tip and z_M_tool with respect to q.
  [[nodiscard]] ArmJacobian JointJacobianInM(const JointVector& q) const;
  /// Jacobian of p_M_tip and z_M_tool with respect to γ = [η; t_mb], at stage reading s.
  [[nodiscard]] CalibrationJacobian ParameterJacobian(const JointVector& q,
                                                      const Eigen::Vector3d& stage_reading) const;

  /// Numeric IK for a tip target in B (base at stage home), θ4 held at the seed's (or
  /// `theta4`'s) value. With a seed the solver warm-starts from it; without one it starts from
  /// the nominal closed-form solutions. Honours joint limits at every iterate. Never throws:
  /// an unreachable target gives kUnreachable with the in-limits q whose tip is nearest.
  [[nodiscard]] IkResult InverseKinematicsInB(const Eigen::Vector3d& p_B_target, double theta4,
                                              const std::optional<JointVector>& seed = {},
                                              const IkOptions& options = {}) const;
  /// The same for a target in M at stage reading s.
  [[nodiscard]] IkResult InverseKinematicsInM(const Eigen::Vector3d& p_M_target, double theta4,
                                              const Eigen::Vector3d& stage_reading,
                                              const std::optional<JointVector>& seed = {},
                                              const IkOptions& options = {}) const;

  /// The RCM error of configuration q: distance [m] from the incision point p_M_incision to
  /// the calibrated tool-axis line, at stage reading s.
  [[nodiscard]] double RcmError(const JointVector& q, const Eigen::Vector3d& stage_reading,
                                const Eigen::Vector3d& p_M_incision) const;

 private:
  RobotDescription robot_;
  ArmDescription arm_;
  Calibration calibration_;
  DhChain chain_;
  RigidTransform X_MB_;
  JointLimits limits_;
  SpmArm nominal_;
};

/// Distance [m] from point c to the line through p with unit direction u: |(I − u uᵀ)(c − p)|,
/// the paper's RCM error e_rcm (Sec. "RCM Evaluation").
[[nodiscard]] double DistanceToLine(const Eigen::Vector3d& p, const Eigen::Vector3d& u,
                                    const Eigen::Vector3d& c);

}  // namespace sclera
