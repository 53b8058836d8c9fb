#include "geometry/kinematics/calibrated_arm.h"
#include "geometry/io/text_file.h"

#include <array>
#include <cmath>
#include <fstream>
#include <numbers>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>

#include "geometry/io/yaml_reader.h"
#include "geometry/kinematics/bounded_tip_solver.h"

namespace sclera {
namespace {

constexpr double kDegPerRad = 180.0 / std::numbers::pi;

struct LinkKeys {
  std::string_view name;
  int start;
  std::array<std::string_view, 6> keys;  // in vector order
  int count;
};
constexpr std::array<LinkKeys, 4> kLinks = {{
    {"link1", 0, {"d", "theta", "a", "alpha", "", ""}, 4},
    {"link2", 4, {"d", "theta", "a", "alpha", "", ""}, 4},
    {"link3", 8, {"d", "theta", "a", "alpha", "", ""}, 4},
    {"link4", 12, {"d", "theta", "b", "beta", "a", "alpha"}, 6},
}};

bool KeyIsAngle(std::string_view key) { return key == "theta" || key == "alpha" || key == "beta"; }

Calibration Read(const YamlReader& reader) {
  Calibration c;
  const YamlField root = reader.root();
  if (root.ExpectMap({"robot", "arm", "mode", "dh", "X_MB"})) {
    c.robot = root.String("robot");
    c.arm = root.String("arm");
    c.mode = root.String("mode", {"nominal", "ct", "ct+fk", "tool"});
    const YamlField dh = root.Child("dh");
    if (dh.ExpectMap({"link1", "link2", "link3", "link4"})) {
      for (const LinkKeys& link : kLinks) {
        const YamlField f = dh.Child(link.name);
        if (!f.present()) continue;
        bool ok = link.count == 4 ? f.ExpectMap({"d", "theta", "a", "alpha"})
                                  : f.ExpectMap({"d", "theta", "b", "beta", "a", "alpha"});
        if (!ok) continue;
        for (int k = 0; k < link.count; ++k) {
          c.eta.eta[link.start + k] =
              f.Quantity(link.keys[k], KeyIsAngle(link.keys[k]) ? dim::kAngle : dim::kLength);
        }
      }
    }
    const YamlField ct = root.Child("X_MB");
    if (ct.ExpectMap({"translation", "rotation_zyx"})) {
      const std::vector<double> p = ct.QuantityList("translation", 3, dim::kLength);
      const std::vector<double> r = ct.QuantityList("rotation_zyx", 3, dim::kAngle);
      c.X_MB = RigidTransform(RotationFromZyx({r[0], r[1], r[2]}), {p[0], p[1], p[2]});
    }
  }
  reader.ThrowIfErrors();
  return c;
}

}  // namespace

RigidTransform TransformFromCt(const CtParameters& t_mb) {
  return {RotationFromZyx(t_mb.tail<3>()), t_mb.head<3>()};
}

CtParameters CtFromTransform(const RigidTransform& X_MB) {
  CtParameters t;
  t.head<3>() = X_MB.translation();
  t.tail<3>() = ZyxFromRotation(X_MB.rotation());
  return t;
}

Calibration Calibration::Nominal(const RobotDescription& robot, const std::string& arm,
                                 const RigidTransform& X_MB) {
  Calibration c;
  c.robot = robot.name;
  c.arm = arm;
  c.mode = "nominal";
  c.eta = DhParameters::Nominal(robot.link_angle);
  c.X_MB = X_MB;
  return c;
}

Calibration LoadCalibration(const std::filesystem::path& file) { return Read(YamlReader(file)); }

Calibration ParseCalibration(std::string_view yaml_text, const std::string& file_label) {
  return Read(YamlReader(yaml_text, file_label));
}

std::string FormatCalibration(const Calibration& c) {
  std::string out;
  out += "# sclera calibration: FK parameters (paper's DH links 1-3 and six-parameter link 4)\n";
  out += "# and CT parameters X_MB (base B at stage home, in the OCT frame M).\n";
  out += fmt::format("robot: {}\narm: {}\nmode: {}\ndh:\n", c.robot, c.arm, c.mode);
  for (const LinkKeys& link : kLinks) {
    out += fmt::format("  {}: {{", link.name);
    for (int k = 0; k < link.count; ++k) {
      const double v = c.eta.eta[link.start + k];
      const bool angle = KeyIsAngle(link.keys[k]);
      out += fmt::format("{}{}: {:.17g} {}", k == 0 ? "" : ", ", link.keys[k],
                         angle ? v * kDegPerRad : v * 1e3, angle ? "deg" : "mm");
    }
    out += "}\n";
  }
  const CtParameters t = CtFromTransform(c.X_MB);
  out += "X_MB:\n";
  out += fmt::format("  translation: [{:.17g} mm, {:.17g} mm, {:.17g} mm]\n", t[0] * 1e3,
                     t[1] * 1e3, t[2] * 1e3);
  out += fmt::format("  rotation_zyx: [{:.17g} deg, {:.17g} deg, {:.17g} deg]\n", t[3] * kDegPerRad,
                     t[4] * kDegPerRad, t[5] * kDegPerRad);
  return out;
}

void SaveCalibration(const Calibration& calibration, const std::filesystem::path& file) {
  const std::string text = FormatCalibration(calibration);
  WriteTextFileAtomically(file, text);
}

CalibratedArm::CalibratedArm(const RobotDescription& robot, const Calibration& calibration)
    : robot_(robot),
      arm_(robot.arm(calibration.arm)),
      calibration_(calibration),
      chain_(calibration.eta, DhChain::Nominal(robot.link_angle).X_B0()),
      X_MB_(calibration.X_MB),
      limits_(JointLimits::FromRobot(robot)),
      nominal_(SpmArm::FromRobot(robot)) {
  if (calibration.robot != robot.name) {
    throw std::invalid_argument("calibration is for robot '" + calibration.robot + "', not '" +
                                robot.name + "'");
  }
}

RigidTransform CalibratedArm::ToolPoseInB(const JointVector& q) const { return chain_.ToolPose(q); }

RigidTransform CalibratedArm::ToolPoseInM(const JointVector& q,
                                          const Eigen::Vector3d& stage_reading) const {
  const RigidTransform X_BT = chain_.ToolPose(q);
  const RigidTransform X_B_Bs(StageOffset(arm_, stage_reading));
  return X_MB_ * X_B_Bs * X_BT;
}

ArmJacobian CalibratedArm::JointJacobianInM(const JointVector& q) const {
  DhFrames frames;
  chain_.ComputeFrames(q, &frames);
  ArmJacobian J = chain_.JointJacobian(frames);
  J.topRows<3>() = X_MB_.rotation() * J.topRows<3>();
  J.bottomRows<3>() = X_MB_.rotation() * J.bottomRows<3>();
  return J;
}

CalibrationJacobian CalibratedArm::ParameterJacobian(const JointVector& q,
                                                     const Eigen::Vector3d& stage_reading) const {
  DhFrames frames;
  chain_.ComputeFrames(q, &frames);
  const DhParameterJacobian J_eta = chain_.ParameterJacobian(frames);
  const Eigen::Matrix3d& R = X_MB_.rotation();
  CalibrationJacobian J = CalibrationJacobian::Zero();
  J.block<3, DhParameters::kSize>(0, 0) = R * J_eta.topRows<3>();
  J.block<3, DhParameters::kSize>(3, 0) = R * J_eta.bottomRows<3>();
  // p_M = R(r_mb)·v + p_mb with v = p_B_tip + stage offset; z_M = R(r_mb)·z_B.
  const Eigen::Vector3d Rv = R * (frames.X_BT.translation() + StageOffset(arm_, stage_reading));
  const Eigen::Vector3d Ru = R * frames.X_BT.rotation().col(2);
  constexpr int kCt = DhParameters::kSize;
  J.block<3, 3>(0, kCt) = Eigen::Matrix3d::Identity();
  // R = Rz(rz)·Ry(ry)·Rx(rx): ∂(R w)/∂rz = ẑ × Rw, ∂/∂ry = (Rz ŷ) × Rw, ∂/∂rx = (Rz Ry x̂) × Rw.
  const Eigen::Vector3d t = CtFromTransform(X_MB_).tail<3>();
  const Eigen::Vector3d axis_z = Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d axis_y = RotZ(t[0]) * Eigen::Vector3d::UnitY();
  const Eigen::Vector3d axis_x = RotZ(t[0]) * RotY(t[1]) * Eigen::Vector3d::UnitX();
  const std::array<Eigen::Vector3d, 3> axes = {axis_z, axis_y, axis_x};
  for (int k = 0; k < 3; ++k) {
    J.block<3, 1>(0, kCt + 3 + k) = axes[k].cross(Rv);
    J.block<3, 1>(3, kCt + 3 + k) = axes[k].cross(Ru);
  }
  return J;
}

IkResult CalibratedArm::InverseKinematicsInB(const Eigen::Vector3d& p_B_target, double theta4,
                                             const std::optional<JointVector>& seed,
                                             const IkOptions& options) const {
  const auto tip = [this](const JointVector& q, Eigen::Vector3d* p, Eigen::Matrix3d* J) {
    chain_.TipAndJacobian(q, p, J);
  };
  IkResult best;
  best.error = std::numeric_limits<double>::infinity();
  if (!p_B_target.allFinite() || !std::isfinite(theta4)) {
    best.status = IkStatus::kUnreachable;
    best.q = limits_.Clamp(seed.value_or(JointVector::Zero()));
    best.p_tip = chain_.TipPosition(best.q);
    return best;
  }
  const auto consider = [&](const JointVector& start) {
    JointVector q0 = start;
    q0[kTheta4] = theta4;
    const IkResult r = internal::SolveTipPositionBounded(tip, p_B_target, q0, limits_, options);
    const bool better = (Reached(r.status) && !Reached(best.status)) ||
                        (Reached(r.status) == Reached(best.status) && r.error < best.error);
    if (better) best = r;
    return Reached(r.status);
  };
  if (seed && consider(*seed)) return best;
  // Cold start (or a warm start that failed): the nominal closed-form solutions are within the
  // calibration's small deviations of the calibrated ones.
  JointVector reference = seed.value_or(0.5 * (limits_.lower + limits_.upper));
  reference[kTheta4] = theta4;
  const SpmIkCandidates candidates = nominal_.InverseKinematicsCandidates(p_B_target, reference);
  for (int i = 0; i < candidates.count; ++i) {
    if (limits_.Contains(candidates.q[i], 1e-9) && consider(candidates.q[i])) return best;
  }
  for (int i = 0; i < candidates.count; ++i) {
    if (!limits_.Contains(candidates.q[i], 1e-9) && consider(candidates.q[i])) return best;
  }
  // Last resort for targets far outside the workspace: a few spread starts.
  constexpr std::array<std::array<double, 3>, 4> kSpread = {
      {{0.25, 0.25, 0.5}, {0.75, 0.75, 0.5}, {0.25, 0.75, 0.9}, {0.75, 0.25, 0.1}}};
  for (const auto& f : kSpread) {
    JointVector q0 = reference;
    for (int i = 0; i < 3; ++i)
      q0[i] = limits_.lower[i] + f[i] * (limits_.upper[i] - limits_.lower[i]);
    if (consider(q0)) return best;
  }
  if (best.status == IkStatus::kNotConverged) best.status = IkStatus::kUnreachable;
  return best;
}

IkResult CalibratedArm::InverseKinematicsInM(const Eigen::Vector3d& p_M_target, double theta4,
                                             const Eigen::Vector3d& stage_reading,
                                             const std::optional<JointVector>& seed,
                                             const IkOptions& options) const {
  const Eigen::Vector3d offset = StageOffset(arm_, stage_reading);
  const Eigen::Vector3d p_B_target = X_MB_.inverse() * p_M_target - offset;
  IkResult r = InverseKinematicsInB(p_B_target, theta4, seed, options);
  r.p_tip = X_MB_ * (r.p_tip + offset);
  return r;
}

double CalibratedArm::RcmError(const JointVector& q, const Eigen::Vector3d& stage_reading,
                               const Eigen::Vector3d& p_M_incision) const {
  const RigidTransform X_MT = ToolPoseInM(q, stage_reading);
  return DistanceToLine(X_MT.translation(), X_MT.rotation().col(2), p_M_incision);
}

double DistanceToLine(const Eigen::Vector3d& p, const Eigen::Vector3d& u,
                      const Eigen::Vector3d& c) {
  const Eigen::Vector3d d = c - p;
  return (d - u.dot(d) * u).norm();
}

}  // namespace sclera
