#pragma once

#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "geometry/math/rigid_transform.h"

namespace sclera {

/// Index of each arm joint in a JointVector q = (θ1, θ2, d3, θ4).
enum JointIndex : int { kTheta1 = 0, kTheta2 = 1, kD3 = 2, kTheta4 = 3 };
inline constexpr int kNumArmJoints = 4;

/// Arm joint values q = (θ1, θ2, d3, θ4). Units: rad, rad, m, rad.
using JointVector = Eigen::Vector4d;

enum class JointKind { kRevolute, kPrismatic };

/// One arm joint as the robot file describes it. SI units: rad or m for positions (by kind),
/// per second, per second² and per second³ for the derivatives.
struct JointDescription {
  std::string name;
  JointKind kind = JointKind::kRevolute;
  double min = 0.0;  ///< lower position limit [rad | m]
  double max = 0.0;  ///< upper position limit [rad | m]
  std::string actuator;
  int encoder_counts_per_rev = 0;
  double gear_ratio = 0.0;
  double resolution = 0.0;          ///< printed resolution per encoder count [rad | m]
  std::optional<double> bandwidth;  ///< closed-loop tracking bandwidth [Hz]
  std::optional<double> lead;       ///< lead screw travel per turn [m/rad] (prismatic)
  std::optional<double> load;       ///< rated load [kg]
  double max_speed = 0.0;           ///< [rad/s | m/s]
  double max_acceleration = 0.0;    ///< [rad/s² | m/s²]
  double max_jerk = 0.0;            ///< [rad/s³ | m/s³]
};

/// The tool-function drive (joint 5); its stroke belongs to each tool.
struct ToolDriveDescription {
  std::string actuator;
  int encoder_counts_per_rev = 0;
  double gear_ratio = 0.0;
  double resolution = 0.0;  ///< [rad] per count at the drive's output shaft
};

/// An arm's XYZ stage. Positions are stage readings along the stage axes S [m].
struct StageDescription {
  Eigen::Vector3d travel = Eigen::Vector3d::Zero();    ///< full travel per axis [m]
  Eigen::Vector3d home = Eigen::Vector3d::Zero();      ///< reading at which X_WB holds [m]
  double precision = 0.0;                              ///< [m]
  double accuracy = 0.0;                               ///< [m]
  Eigen::Matrix3d R_WS = Eigen::Matrix3d::Identity();  ///< stage axes in the world frame
};

/// One arm: where its base (nominal RCM) sits at stage home, and its stage.
struct ArmDescription {
  std::string name;
  RigidTransform X_WB;  ///< base frame B in the world (table) frame W, at stage home
  StageDescription stage;

  /// Stage axes expressed in this arm's base frame B: R_BS = R_WB⁻¹ · R_WS.
  [[nodiscard]] Eigen::Matrix3d R_BS() const { return X_WB.rotation().transpose() * stage.R_WS; }
};

/// The robot file (`data/robots/*.yaml`): joints shared by both arms, the nominal geometry of
/// the spherical mechanism, and each arm on its stage. All values in SI.
struct RobotDescription {
  std::string name;
  double control_rate = 0.0;                ///< [Hz]
  double bus_latency_max = 0.0;             ///< [s]
  double tip_incremental_resolution = 0.0;  ///< [m]
  double backlash_at_link = 0.0;            ///< [m]
  double backlash_at_tip = 0.0;             ///< [m]
  /// Angle between joint 1's and joint 2's axes, and between joint 2's axis and the tool
  /// axis [rad] (60° on the IRISS arm).
  double link_angle = 0.0;
  std::array<JointDescription, kNumArmJoints> joints;
  ToolDriveDescription tool_drive;
  std::vector<ArmDescription> arms;

  /// Lower and upper position limits of (θ1, θ2, d3, θ4).
  [[nodiscard]] JointVector lower_limits() const;
  [[nodiscard]] JointVector upper_limits() const;
  /// Per-joint speed, acceleration and jerk limits.
  [[nodiscard]] JointVector max_speeds() const;
  [[nodiscard]] JointVector max_accelerations() const;
  [[nodiscard]] JointVector max_jerks() const;

  /// The arm called `name`.
  /// @throws std::invalid_argument naming the arms the file has, when there is none.
  [[nodiscard]] const ArmDescription& arm(std::string_view name) const;
};

/// Reads and validates a robot file.
/// @throws SchemaError listing every problem as "file:line:column: field: problem" — unknown
///         or missing fields, values without or with the wrong units, inconsistent limits.
[[nodiscard]] RobotDescription LoadRobotDescription(const std::filesystem::path& file);

/// The same from YAML text; `file_label` names it in messages.
[[nodiscard]] RobotDescription ParseRobotDescription(std::string_view yaml_text,
                                                     const std::string& file_label);

/// The stage's offset of the arm base for a stage reading s (S axes) [m]: how far, in B at
/// stage home, the base and its RCM have moved: p_B_offset = R_BS · (s − home).
[[nodiscard]] Eigen::Vector3d StageOffset(const ArmDescription& arm,
                                          const Eigen::Vector3d& stage_reading);

/// True when every stage axis reading lies within [0, travel].
[[nodiscard]] bool StageReadingInTravel(const ArmDescription& arm,
                                        const Eigen::Vector3d& stage_reading);

}  // namespace sclera
