#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <numbers>
#include <optional>
#include <random>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/cli/cli.h"
#include "engine/cli/commands.h"
#include "engine/cli/parse.h"
#include "geometry/kinematics/calibrated_arm.h"
#include "geometry/kinematics/dh_chain.h"
#include "geometry/kinematics/spm_arm.h"
#include "geometry/robot/robot_description.h"
#include "hw/encoder.h"

namespace sclera::cli {
namespace {

using Json = nlohmann::ordered_json;
constexpr double kDeg = std::numbers::pi / 180.0;

Json Mm(const Eigen::Vector3d& p) { return Json::array({p.x() * 1e3, p.y() * 1e3, p.z() * 1e3}); }
Json Unit(const Eigen::Vector3d& u) { return Json::array({u.x(), u.y(), u.z()}); }

std::string FormatMm(const Eigen::Vector3d& p) {
  return fmt::format("({:.4f}, {:.4f}, {:.4f}) mm", p.x() * 1e3, p.y() * 1e3, p.z() * 1e3);
}
std::string FormatUnit(const Eigen::Vector3d& u) {
  return fmt::format("({:.6f}, {:.6f}, {:.6f})", u.x(), u.y(), u.z());
}
std::string FormatJoints(const JointVector& q) {
  return fmt::format("theta1 {:.4f} deg, theta2 {:.4f} deg, d3 {:.4f} mm, theta4 {:.4f} deg",
                     q[0] / kDeg, q[1] / kDeg, q[2] * 1e3, q[3] / kDeg);
}

// Robot, arm, optional calibration and stage reading shared by fk and ik.
struct Context {
  RobotDescription robot;
  const ArmDescription* arm = nullptr;
  std::optional<CalibratedArm> calibrated;
  Eigen::Vector3d stage = Eigen::Vector3d::Zero();
};

Context Load(const KinematicsOptions& o) {
  Context c;
  c.robot = LoadRobotDescription(o.robot_file);
  if (c.robot.arms.empty()) throw UsageError(o.robot_file + ": the robot file has no arm");
  std::string arm_name = o.arm.empty() ? c.robot.arms.front().name : o.arm;
  if (!o.calibration_file.empty()) {
    const Calibration calibration = LoadCalibration(o.calibration_file);
    if (!o.arm.empty() && calibration.arm != o.arm) {
      throw UsageError(fmt::format("--calibration {} is for arm '{}', not --arm '{}'",
                                   o.calibration_file, calibration.arm, o.arm));
    }
    arm_name = calibration.arm;
    c.calibrated.emplace(c.robot, calibration);
  }
  c.arm = &c.robot.arm(arm_name);
  c.stage = c.arm->stage.home;
  if (!o.stage.empty()) {
    c.stage = ParsePointMm("--stage", o.stage);
    if (!StageReadingInTravel(*c.arm, c.stage)) {
      throw UsageError(fmt::format("--stage: '{}' lies outside the stage travel [0, {}] mm",
                                   o.stage, c.arm->stage.travel.x() * 1e3));
    }
  }
  return c;
}

Json JointsJson(const JointVector& q) {
  Json j;
  j["theta1_deg"] = q[kTheta1] / kDeg;
  j["theta2_deg"] = q[kTheta2] / kDeg;
  j["d3_mm"] = q[kD3] * 1e3;
  j["theta4_deg"] = q[kTheta4] / kDeg;
  return j;
}

}  // namespace

int RunFk(const FkOptions& options, std::ostream& out) {
  const Context c = Load(options.common);
  const JointVector q = ParseJoints("--joints", options.joints, JointLimits::FromRobot(c.robot));
  RigidTransform X_BT;
  std::optional<RigidTransform> X_MT;
  if (c.calibrated) {
    X_BT = c.calibrated->ToolPoseInB(q);
    X_MT = c.calibrated->ToolPoseInM(q, c.stage);
  } else {
    X_BT = SpmArm::FromRobot(c.robot).ToolPose(q);
  }
  if (options.common.json) {
    Json j;
    j["frame"] = "B";
    j["tip_mm"] = Mm(X_BT.translation());
    j["axis"] = Unit(X_BT.rotation().col(2));
    if (X_MT) {
      j["tip_M_mm"] = Mm(X_MT->translation());
      j["axis_M"] = Unit(X_MT->rotation().col(2));
    }
    out << j.dump() << "\n";
  } else {
    out << fmt::format("tip {} in B, tool axis {}", FormatMm(X_BT.translation()),
                       FormatUnit(X_BT.rotation().col(2)));
    if (X_MT) {
      out << fmt::format("; in M: tip {}, axis {}", FormatMm(X_MT->translation()),
                         FormatUnit(X_MT->rotation().col(2)));
    }
    out << "\n";
  }
  return kExitOk;
}

int RunIk(const IkOptionsCli& options, std::ostream& out) {
  const Context c = Load(options.common);
  const JointLimits limits = JointLimits::FromRobot(c.robot);
  const Eigen::Vector3d target = ParsePointMm("--tip", options.tip);
  JointVector near = JointVector::Zero();
  if (!options.near.empty()) near = ParseJoints("--near", options.near, limits);
  if (options.frame == "M" && !c.calibrated) {
    throw UsageError("--frame M: a target in the OCT frame needs --calibration");
  }
  IkResult r;
  if (c.calibrated) {
    // The nearest closed-form solution of the nominal arm picks the branch; the calibrated
    // solver refines it.
    const Eigen::Vector3d p_B = options.frame == "M"
                                    ? Eigen::Vector3d(c.calibrated->X_MB().inverse() * target -
                                                      StageOffset(*c.arm, c.stage))
                                    : target;
    const IkResult guess = SpmArm::FromRobot(c.robot).InverseKinematics(p_B, near);
    const std::optional<JointVector> seed =
        Reached(guess.status) ? std::optional<JointVector>(guess.q) : std::nullopt;
    r = options.frame == "M"
            ? c.calibrated->InverseKinematicsInM(target, near[kTheta4], c.stage, seed)
            : c.calibrated->InverseKinematicsInB(target, near[kTheta4], seed);
  } else {
    r = SpmArm::FromRobot(c.robot).InverseKinematics(target, near);
  }
  const bool reached = Reached(r.status);
  if (options.common.json) {
    Json j;
    if (reached) {
      j["status"] = "ok";
      j["joints"] = JointsJson(r.q);
      j["at_limit"] = r.status == IkStatus::kAtLimit;
      j["error_mm"] = r.error * 1e3;
    } else {
      j["status"] = std::string(ToString(r.status));
      j["nearest_tip_mm"] = Mm(r.p_tip);
      j["nearest_joints"] = JointsJson(r.q);
      j["error_mm"] = r.error * 1e3;
    }
    j["frame"] = options.frame;
    out << j.dump() << "\n";
  } else if (reached) {
    out << fmt::format("ok: {}{}\n", FormatJoints(r.q),
                       r.status == IkStatus::kAtLimit ? " (a joint is on its limit)" : "");
  } else {
    out << fmt::format("{}: nearest reachable tip {} in {} is {:.4f} mm from the target, at {}\n",
                       ToString(r.status), FormatMm(r.p_tip), options.frame, r.error * 1e3,
                       FormatJoints(r.q));
  }
  if (reached) return kExitOk;
  return r.status == IkStatus::kUnreachable ? kExitUnreachable : kExitNotConverged;
}

int RunDemo(const DemoOptions& options, std::ostream& out) {
  const RobotDescription robot = LoadRobotDescription(options.robot_file);
  const SpmArm arm = SpmArm::FromRobot(robot);
  const DhChain chain = DhChain::Nominal(robot.link_angle);
  const JointLimits limits = arm.limits();
  const EncoderModel encoders(robot);
  std::mt19937_64 rng(20261213);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const auto random_q = [&]() {
    JointVector q;
    for (int j = 0; j < kNumArmJoints; ++j)
      q[j] = limits.lower[j] + unit(rng) * (limits.upper[j] - limits.lower[j]);
    return q;
  };

  // 1. A few configurations: closed-form FK, IK back, and the DH chain beside it.
  const std::array<JointVector, 5> samples = {
      JointVector(-10 * kDeg, -10 * kDeg, 0.0, 0.0),
      JointVector(-35 * kDeg, 20 * kDeg, 12e-3, 90 * kDeg),
      JointVector(-70 * kDeg, 40 * kDeg, 25e-3, -720 * kDeg),
      JointVector(-5 * kDeg, -40 * kDeg, 18e-3, 45 * kDeg),
      JointVector(-50 * kDeg, 5 * kDeg, -20e-3, 0.0)};
  Json rows = Json::array();
  for (const JointVector& q : samples) {
    const RigidTransform X_BT = arm.ToolPose(q);
    const IkResult back = arm.InverseKinematics(X_BT.translation(), q);
    const double dh_difference =
        (chain.ToolPose(q).GetAsMatrix4() - X_BT.GetAsMatrix4()).cwiseAbs().maxCoeff();
    Json row;
    row["joints"] = JointsJson(q);
    row["tip_mm"] = Mm(X_BT.translation());
    row["axis"] = Unit(X_BT.rotation().col(2));
    row["ik_status"] = std::string(ToString(back.status));
    row["ik_joint_error"] = (back.q - q).head<3>().cwiseAbs().maxCoeff();
    row["dh_vs_closed_form"] = dh_difference;
    row["rcm_error_mm"] =
        DistanceToLine(X_BT.translation(), X_BT.rotation().col(2), Eigen::Vector3d::Zero()) * 1e3;
    const auto counts = encoders.ToCounts(q);
    row["encoder_counts"] = Json::array({counts[0], counts[1], counts[2], counts[3]});
    rows.push_back(row);
  }

  // 2. A calibrated arm: assembly errors of the paper's scale (tool misalignment, offsets).
  Calibration calibration = Calibration::Nominal(robot, robot.arms.front().name);
  DhParameters::Vector& eta = calibration.eta.eta;
  eta[1] += 0.15 * kDeg;  // θ1 offset
  eta[3] += 0.2 * kDeg;   // α1
  eta[5] -= 0.1 * kDeg;   // θ2 offset
  eta[7] += 0.3 * kDeg;   // α2
  eta[8] += 0.25e-3;      // d3 offset
  eta[10] += 0.1e-3;      // a3: tool line off the insertion axis
  eta[14] -= 0.2e-3;      // b4: tool offset
  eta[15] += 0.4 * kDeg;  // β4: tool tilt
  eta[16] += 0.15e-3;     // a4
  const CalibratedArm calibrated(robot, calibration);
  const int n = 2000;
  int reached = 0;
  double max_error = 0.0, sum_sq_nominal = 0.0, sum_sq_rcm = 0.0;
  std::vector<int> iterations;
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < n; ++i) {
    const JointVector q = random_q();
    const Eigen::Vector3d target = calibrated.ToolPoseInB(q).translation();
    sum_sq_nominal += (arm.TipPosition(q) - target).squaredNorm();
    sum_sq_rcm += std::pow(
        calibrated.RcmError(q, calibrated.stage_home(), calibration.X_MB.translation()), 2);
    const IkResult r = calibrated.InverseKinematicsInB(target, q[kTheta4]);
    if (Reached(r.status)) {
      ++reached;
      max_error = std::max(max_error, r.error);
    }
    iterations.push_back(r.iterations);
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::nth_element(iterations.begin(), iterations.begin() + n / 2, iterations.end());

  Json summary;
  summary["robot"] = robot.name;
  summary["arm"] = robot.arms.front().name;
  summary["samples"] = rows;
  summary["calibrated_ik"] = {{"targets", n},
                              {"reached", reached},
                              {"max_error_nm", max_error * 1e9},
                              {"median_iterations", iterations[n / 2]},
                              {"mean_time_us", seconds / n * 1e6},
                              {"nominal_model_rms_error_mm", std::sqrt(sum_sq_nominal / n) * 1e3},
                              {"rcm_rms_error_mm", std::sqrt(sum_sq_rcm / n) * 1e3}};
  if (options.json) {
    out << summary.dump(2) << "\n";
    return kExitOk;
  }
  out << fmt::format("sclera kinematics demonstration: robot {}, arm {} (link angle {:.1f} deg)\n",
                     robot.name, robot.arms.front().name, robot.link_angle / kDeg);
  out << fmt::format(
      "limits: theta1 [{:.0f}, {:.0f}] deg, theta2 [{:.0f}, {:.0f}] deg, d3 [{:.0f}, {:.0f}] mm, "
      "theta4 [{:.0f}, {:.0f}] deg\n\n",
      limits.lower[0] / kDeg, limits.upper[0] / kDeg, limits.lower[1] / kDeg,
      limits.upper[1] / kDeg, limits.lower[2] * 1e3, limits.upper[2] * 1e3, limits.lower[3] / kDeg,
      limits.upper[3] / kDeg);
  out << "  theta1   theta2      d3   theta4 |            tip in B [mm]          |  axis z | IK "
         "back      | DH-closed form\n";
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const JointVector& q = samples[i];
    const Json& row = rows[i];
    const Eigen::Vector3d tip = arm.TipPosition(q);
    out << fmt::format(
        "{:8.2f} {:8.2f} {:7.2f} {:8.1f} | ({:9.4f}, {:9.4f}, {:9.4f}) | {:7.5f} | {:<12} | "
        "{:.1e}\n",
        q[0] / kDeg, q[1] / kDeg, q[2] * 1e3, q[3] / kDeg, tip.x() * 1e3, tip.y() * 1e3,
        tip.z() * 1e3, arm.ToolAxis(q).z(), row["ik_status"].get<std::string>(),
        row["dh_vs_closed_form"].get<double>());
  }
  out << fmt::format(
      "\ncalibrated arm (example assembly errors: joint offsets, axis misalignments, tool offset "
      "and tilt):\n"
      "  nominal model's tip error over {} random poses: {:.3f} mm RMS (why calibration matters)\n"
      "  calibrated tool axis misses the RCM by {:.3f} mm RMS\n"
      "  numeric IK (cold start): {}/{} targets reached, max error {:.2e} nm, median {} "
      "iterations, {:.1f} us each\n",
      n, summary["calibrated_ik"]["nominal_model_rms_error_mm"].get<double>(),
      summary["calibrated_ik"]["rcm_rms_error_mm"].get<double>(), reached, n, max_error * 1e9,
      iterations[n / 2], seconds / n * 1e6);
  out << "\nTry: sclera fk --joints -10,-10,5,0    sclera ik --tip 1,-0.5,8    (sclera --help)\n";
  return kExitOk;
}

}  // namespace sclera::cli
