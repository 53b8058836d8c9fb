#include "geometry/robot/robot_description.h"

#include <cmath>
#include <numbers>
#include <stdexcept>

#include "geometry/io/yaml_reader.h"

namespace sclera {
namespace {

constexpr std::array<std::string_view, kNumArmJoints> kJointNames = {"theta1", "theta2", "d3",
                                                                     "theta4"};
constexpr std::array<JointKind, kNumArmJoints> kJointKinds = {
    JointKind::kRevolute, JointKind::kRevolute, JointKind::kPrismatic, JointKind::kRevolute};

// Records a problem unless `value` is finite and strictly positive (NaN means the value was
// already reported as malformed).
void RequirePositive(const YamlField& parent, std::string_view key, double value) {
  if (std::isnan(value)) return;
  if (!(value > 0.0)) parent.Child(key).Fail("must be greater than zero");
}

JointDescription ReadJoint(const YamlField& field, std::string_view name, JointKind expected_kind) {
  JointDescription j;
  j.name = std::string(name);
  if (!field.ExpectMap({"kind", "min", "max", "actuator", "encoder_counts_per_rev", "gear_ratio",
                        "resolution", "bandwidth", "lead", "load", "max_speed", "max_acceleration",
                        "max_jerk"})) {
    return j;
  }
  const std::string kind = field.String("kind", {"revolute", "prismatic"});
  j.kind = kind == "prismatic" ? JointKind::kPrismatic : JointKind::kRevolute;
  if (!kind.empty() && j.kind != expected_kind) {
    field.Child("kind").Fail(std::string("joint ") + std::string(name) + " must be " +
                             (expected_kind == JointKind::kRevolute ? "revolute" : "prismatic"));
  }
  const bool revolute = expected_kind == JointKind::kRevolute;
  const Dimension position = revolute ? dim::kAngle : dim::kLength;
  j.min = field.Quantity("min", position);
  j.max = field.Quantity("max", position);
  if (std::isfinite(j.min) && std::isfinite(j.max) && !(j.min < j.max)) {
    field.Child("max").Fail("must be greater than min");
  }
  j.actuator = field.String("actuator");
  j.encoder_counts_per_rev = static_cast<int>(field.Integer("encoder_counts_per_rev", 1, 1 << 30));
  j.gear_ratio = field.Quantity("gear_ratio", dim::kDimensionless);
  RequirePositive(field, "gear_ratio", j.gear_ratio);
  j.resolution =
      field.Quantity("resolution", revolute ? dim::kAnglePerCount : dim::kLengthPerCount);
  RequirePositive(field, "resolution", j.resolution);
  j.bandwidth = field.OptionalQuantity("bandwidth", dim::kFrequency);
  if (j.bandwidth) RequirePositive(field, "bandwidth", *j.bandwidth);
  j.lead = field.OptionalQuantity("lead", dim::kLengthPerAngle);
  if (j.lead) {
    if (revolute) field.Child("lead").Fail("only a prismatic joint has a lead");
    RequirePositive(field, "lead", *j.lead);
  }
  j.load = field.OptionalQuantity("load", dim::kMass);
  if (j.load) RequirePositive(field, "load", *j.load);
  j.max_speed = field.Quantity("max_speed", revolute ? dim::kAngularSpeed : dim::kLinearSpeed);
  RequirePositive(field, "max_speed", j.max_speed);
  j.max_acceleration = field.Quantity(
      "max_acceleration", revolute ? dim::kAngularAcceleration : dim::kLinearAcceleration);
  RequirePositive(field, "max_acceleration", j.max_acceleration);
  j.max_jerk = field.Quantity("max_jerk", revolute ? dim::kAngularJerk : dim::kLinearJerk);
  RequirePositive(field, "max_jerk", j.max_jerk);
  return j;
}

Eigen::Vector3d ToVector3(const std::vector<double>& v) { return {v[0], v[1], v[2]}; }

ArmDescription ReadArm(const YamlField& field) {
  ArmDescription arm;
  if (!field.ExpectMap({"name", "base_in_world", "stage"})) return arm;
  arm.name = field.String("name");
  const YamlField base = field.Child("base_in_world");
  if (base.ExpectMap({"translation", "rotation_zyx"})) {
    arm.X_WB = RigidTransform(
        RotationFromZyx(ToVector3(base.QuantityList("rotation_zyx", 3, dim::kAngle))),
        ToVector3(base.QuantityList("translation", 3, dim::kLength)));
  }
  const YamlField stage = field.Child("stage");
  if (stage.ExpectMap({"travel", "home", "precision", "accuracy", "rotation_zyx_in_world"})) {
    arm.stage.travel = ToVector3(stage.QuantityList("travel", 3, dim::kLength));
    arm.stage.home = ToVector3(stage.QuantityList("home", 3, dim::kLength));
    for (int i = 0; i < 3; ++i) {
      if (std::isnan(arm.stage.travel[i]) || std::isnan(arm.stage.home[i])) continue;
      if (!(arm.stage.travel[i] > 0.0)) stage.Child("travel").Fail("travel must be positive");
      if (arm.stage.home[i] < 0.0 || arm.stage.home[i] > arm.stage.travel[i]) {
        stage.Child("home").Fail("home must lie within [0, travel] on every axis");
      }
    }
    arm.stage.precision = stage.Quantity("precision", dim::kLength);
    RequirePositive(stage, "precision", arm.stage.precision);
    arm.stage.accuracy = stage.Quantity("accuracy", dim::kLength);
    RequirePositive(stage, "accuracy", arm.stage.accuracy);
    arm.stage.R_WS =
        RotationFromZyx(ToVector3(stage.QuantityList("rotation_zyx_in_world", 3, dim::kAngle)));
  }
  return arm;
}

RobotDescription Read(const YamlReader& reader) {
  RobotDescription robot;
  const YamlField root = reader.root();
  if (root.ExpectMap({"name", "control_rate", "bus_latency_max", "tip_incremental_resolution",
                      "backlash_at_link", "backlash_at_tip", "spherical_mechanism", "joints",
                      "tool_drive", "arms"})) {
    robot.name = root.String("name");
    robot.control_rate = root.Quantity("control_rate", dim::kFrequency);
    RequirePositive(root, "control_rate", robot.control_rate);
    robot.bus_latency_max = root.Quantity("bus_latency_max", dim::kTime);
    RequirePositive(root, "bus_latency_max", robot.bus_latency_max);
    robot.tip_incremental_resolution = root.Quantity("tip_incremental_resolution", dim::kLength);
    RequirePositive(root, "tip_incremental_resolution", robot.tip_incremental_resolution);
    robot.backlash_at_link = root.Quantity("backlash_at_link", dim::kLength);
    robot.backlash_at_tip = root.Quantity("backlash_at_tip", dim::kLength);

    const YamlField spm = root.Child("spherical_mechanism");
    if (spm.ExpectMap({"link_angle"})) {
      robot.link_angle = spm.Quantity("link_angle", dim::kAngle);
      if (std::isfinite(robot.link_angle) &&
          !(robot.link_angle > 0.0 && robot.link_angle < std::numbers::pi / 2.0 + 1e-12)) {
        spm.Child("link_angle").Fail("must lie in (0, 90] deg");
      }
    }

    const YamlField joints = root.Child("joints");
    if (joints.ExpectMap({kJointNames[0], kJointNames[1], kJointNames[2], kJointNames[3]})) {
      for (int i = 0; i < kNumArmJoints; ++i) {
        robot.joints[i] = ReadJoint(joints.Child(kJointNames[i]), kJointNames[i], kJointKinds[i]);
      }
    }

    const YamlField drive = root.Child("tool_drive");
    if (drive.ExpectMap({"actuator", "encoder_counts_per_rev", "gear_ratio", "resolution"})) {
      robot.tool_drive.actuator = drive.String("actuator");
      robot.tool_drive.encoder_counts_per_rev =
          static_cast<int>(drive.Integer("encoder_counts_per_rev", 1, 1 << 30));
      robot.tool_drive.gear_ratio = drive.Quantity("gear_ratio", dim::kDimensionless);
      RequirePositive(drive, "gear_ratio", robot.tool_drive.gear_ratio);
      robot.tool_drive.resolution = drive.Quantity("resolution", dim::kAnglePerCount);
      RequirePositive(drive, "resolution", robot.tool_drive.resolution);
    }

    const YamlField arms = root.Child("arms");
    for (const YamlField& arm_field : arms.Elements()) {
      ArmDescription arm = ReadArm(arm_field);
      for (const ArmDescription& other : robot.arms) {
        if (!arm.name.empty() && other.name == arm.name) {
          arm_field.Child("name").Fail("arm name '" + arm.name + "' given twice");
        }
      }
      robot.arms.push_back(std::move(arm));
    }
    if (arms.present() && arms.node().IsSequence() && robot.arms.empty()) {
      arms.Fail("at least one arm is required");
    }
  }
  reader.ThrowIfErrors();
  return robot;
}

template <typename Getter>
JointVector Collect(const RobotDescription& robot, Getter get) {
  JointVector v;
  for (int i = 0; i < kNumArmJoints; ++i) v[i] = get(robot.joints[i]);
  return v;
}

}  // namespace

JointVector RobotDescription::lower_limits() const {
  return Collect(*this, [](const JointDescription& j) { return j.min; });
}
JointVector RobotDescription::upper_limits() const {
  return Collect(*this, [](const JointDescription& j) { return j.max; });
}
JointVector RobotDescription::max_speeds() const {
  return Collect(*this, [](const JointDescription& j) { return j.max_speed; });
}
JointVector RobotDescription::max_accelerations() const {
  return Collect(*this, [](const JointDescription& j) { return j.max_acceleration; });
}
JointVector RobotDescription::max_jerks() const {
  return Collect(*this, [](const JointDescription& j) { return j.max_jerk; });
}

const ArmDescription& RobotDescription::arm(std::string_view arm_name) const {
  std::string known;
  for (const ArmDescription& a : arms) {
    if (a.name == arm_name) return a;
    known += (known.empty() ? "" : ", ") + a.name;
  }
  throw std::invalid_argument("robot '" + name + "' has no arm '" + std::string(arm_name) +
                              "' (it has: " + known + ")");
}

RobotDescription LoadRobotDescription(const std::filesystem::path& file) {
  return Read(YamlReader(file));
}

RobotDescription ParseRobotDescription(std::string_view yaml_text, const std::string& file_label) {
  return Read(YamlReader(yaml_text, file_label));
}

Eigen::Vector3d StageOffset(const ArmDescription& arm, const Eigen::Vector3d& stage_reading) {
  return arm.R_BS() * (stage_reading - arm.stage.home);
}

bool StageReadingInTravel(const ArmDescription& arm, const Eigen::Vector3d& stage_reading) {
  return (stage_reading.array() >= 0.0).all() &&
         (stage_reading.array() <= arm.stage.travel.array()).all();
}

}  // namespace sclera
