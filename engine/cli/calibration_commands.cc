#include "engine/cli/calibration_commands.h"

#include <cmath>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/cli/cli.h"
#include "engine/cli/parse.h"
#include "geometry/calibration/calibrate.h"
#include "geometry/calibration/rcm.h"
#include "geometry/io/units.h"

namespace sclera::cli {
namespace {

using Json = nlohmann::ordered_json;

struct RobotAndStart {
  RobotDescription robot;
  Calibration start;
};

RobotAndStart Open(const std::string& robot_file, const std::string& arm, const std::string& base) {
  RobotAndStart r;
  r.robot = LoadRobotDescription(robot_file.empty() ? DefaultRobotFile()
                                                    : std::filesystem::path(robot_file));
  if (r.robot.arms.empty()) throw UsageError(robot_file + ": the robot file has no arm");
  if (!base.empty()) {
    r.start = LoadCalibration(base);
    if (!arm.empty() && r.start.arm != arm) {
      throw UsageError(
          fmt::format("--base {} is for arm '{}', not --arm '{}'", base, r.start.arm, arm));
    }
  } else {
    const std::string name = arm.empty() ? r.robot.arms.front().name : arm;
    try {
      (void)r.robot.arm(name);
    } catch (const std::exception&) {
      throw UsageError(fmt::format("--arm: the robot has no arm '{}'", name));
    }
    r.start = Calibration::Nominal(r.robot, name);
  }
  return r;
}

Json Stats(const ErrorStatistics& s) {
  constexpr double kMm = 1e3, kDeg = 180.0 / M_PI;
  return Json{{"poses", s.poses},
              {"position_rms_mm", s.position_rms * kMm},
              {"position_max_mm", s.position_max * kMm},
              {"position_std_mm", s.position_std * kMm},
              {"orientation_rms_deg", s.orientation_rms * kDeg},
              {"orientation_max_deg", s.orientation_max * kDeg},
              {"orientation_std_deg", s.orientation_std * kDeg}};
}

double Quantity(const char* option, const std::string& text, const Dimension& dimension) {
  try {
    const double v = ParseQuantityAs(text, dimension);
    if (!(v >= 0.0) || !std::isfinite(v)) throw std::invalid_argument("must be finite and ≥ 0");
    return v;
  } catch (const std::exception& e) {
    throw UsageError(fmt::format("{}: '{}': {}", option, text, e.what()));
  }
}

}  // namespace

int RunCalibrate(const CalibrateCliOptions& o, std::ostream& out) {
  if (o.measurements.empty()) throw UsageError("--measurements: a measurement file is needed");
  if (o.out.empty()) throw UsageError("--out: a file for the calibration is needed");
  CalibrationOptions options;
  try {
    options.mode = CalibrationModeFromString(o.mode);
  } catch (const std::invalid_argument& e) {
    throw UsageError(std::string("--mode: ") + e.what());
  }
  if (options.mode == CalibrationMode::kTool && o.base.empty()) {
    throw UsageError(
        "--mode tool: --base CALIBRATION (the calibration before the exchange) is needed");
  }
  if (!(o.weight_mm > 0.0) || !std::isfinite(o.weight_mm)) {
    throw UsageError(fmt::format("--weight: {} mm is not a positive weight", o.weight_mm));
  }
  options.axis_weight = o.weight_mm * 1e-3;
  options.noise_position = Quantity("--noise-position", o.noise_position, dim::kLength);
  options.noise_axis = Quantity("--noise-axis", o.noise_axis, dim::kAngle);
  const RobotAndStart r = Open(o.robot_file, o.arm, o.base);
  const std::vector<PoseMeasurement> measurements = LoadMeasurements(o.measurements);
  CalibrationReport report;
  try {
    report = Calibrate(r.robot, r.start, measurements, options);
  } catch (const std::invalid_argument& e) {
    throw UsageError(fmt::format("{}: {}", o.measurements, e.what()));
  }
  SaveCalibration(report.calibration, o.out);
  if (o.json) {
    Json j;
    j["mode"] = std::string(ToString(options.mode));
    j["calibration"] = Stats(report.calibration_set);
    j["validation"] = Stats(report.validation_set);
    j["nominal"] = {{"calibration", Stats(report.nominal_calibration_set)},
                    {"validation", Stats(report.nominal_validation_set)}};
    j["fixed_parameters"] = report.fixed_parameters;
    j["estimated_parameters"] = report.estimated_parameters;
    j["singular_values"] = report.singular_values;
    // Each parameter in the calibration file's units (mm or deg), with its standard deviation
    // under the assumed noise (0 when fixed).
    Json parameters = Json::array();
    for (const ParameterEstimate& p : report.parameters) {
      const double k = p.angle ? 180.0 / M_PI : 1e3;
      parameters.push_back({{"name", p.name},
                            {"unit", p.angle ? "deg" : "mm"},
                            {"value", p.value * k},
                            {"start", p.start * k},
                            {"std", p.std * k},
                            {"estimated", p.estimated}});
    }
    j["parameters"] = parameters;
    j["noise_factor"] = report.noise_factor;
    j["file"] = o.out;
    out << j.dump() << "\n";
  } else {
    out << fmt::format(
        "{} calibration from {} poses: validation position RMS {:.4f} mm (before {:.4f}), "
        "orientation RMS {:.4f} deg; {} parameters fixed as unobservable; residuals {:.2f}x "
        "the assumed noise; written to {}\n",
        ToString(options.mode), report.calibration_set.poses,
        report.validation_set.position_rms * 1e3, report.nominal_validation_set.position_rms * 1e3,
        report.validation_set.orientation_rms * 180.0 / M_PI, report.fixed_parameters.size(),
        std::sqrt(report.noise_factor), o.out);
  }
  return kExitOk;
}

int RunSimulate(const SimulateCliOptions& o, std::ostream& out) {
  if (o.out.empty()) throw UsageError("--out: a file for the measurements is needed");
  if (o.poses < 1 || o.poses > 100000) {
    throw UsageError(fmt::format("--poses: {} is not in [1, 100000]", o.poses));
  }
  if (o.validation_poses < -1 || o.validation_poses > 100000) {
    throw UsageError(
        fmt::format("--validation-poses: {} is not in [0, 100000]", o.validation_poses));
  }
  SimulationOptions options;
  options.calibration_poses = o.poses;
  options.validation_poses = o.validation_poses < 0 ? o.poses : o.validation_poses;
  options.noise_position = Quantity("--noise-position", o.noise_position, dim::kLength);
  options.noise_axis = Quantity("--noise-axis", o.noise_axis, dim::kAngle);
  options.seed = o.seed;
  if (!o.perturb.empty()) options.errors = LoadAssemblyErrors(o.perturb);
  const RobotAndStart r = Open(o.robot_file, o.arm, o.base);
  Calibration nominal = r.start;
  if (o.base.empty()) {
    // A docking pose: the OCT 10 mm above the RCM, looking down the tool axis at rest.
    nominal.X_MB = RigidTransform(RotX(M_PI), Eigen::Vector3d(0.0, 0.0, 10e-3));
  }
  if (o.repeat < 1 || o.repeat > 10000) {
    throw UsageError(fmt::format("--repeat: {} is not in [1, 10000]", o.repeat));
  }
  if (o.tool_exchange && o.repeat < 2) {
    throw UsageError("--tool-exchange: needs --repeat of at least 2 (the exchanges)");
  }
  Simulation sim = SimulateMeasurements(r.robot, nominal, options);
  if (o.repeat > 1) {
    // Precision measurements of the same (simulated true) robot: the poses repeated.
    SimulationOptions precision = options;
    precision.validation_poses = 0;
    sim.measurements =
        SimulatePrecision(r.robot, sim.truth, precision, o.repeat, o.tool_exchange, o.seed + 1);
    options.validation_poses = 0;
  }
  SaveMeasurements(sim.measurements, o.out);
  if (!o.truth.empty()) SaveCalibration(sim.truth, o.truth);
  if (o.json) {
    out << Json{{"poses", options.calibration_poses},
                {"validation_poses", options.validation_poses},
                {"repeat", o.repeat},
                {"tool_exchange", o.tool_exchange},
                {"file", o.out},
                {"truth", o.truth}}
               .dump()
        << "\n";
  } else {
    if (o.repeat > 1) {
      out << fmt::format("{} poses measured {} times each{} written to {}\n",
                         options.calibration_poses, o.repeat,
                         o.tool_exchange ? " (the tool remounted before each)" : "", o.out);
    } else {
      out << fmt::format("{} calibration and {} validation poses written to {}\n",
                         options.calibration_poses, options.validation_poses, o.out);
    }
  }
  return kExitOk;
}

namespace {

Json RepeatabilityJson(const Repeatability& rep) {
  constexpr double kDeg = 180.0 / M_PI;
  return Json{{"poses", rep.poses},
              {"measurements", rep.measurements},
              {"position_rms_mm", rep.position_rms * 1e3},
              {"position_max_mm", rep.position_max * 1e3},
              {"position_std_mm", rep.position_std * 1e3},
              {"orientation_rms_deg", rep.orientation_rms * kDeg},
              {"orientation_max_deg", rep.orientation_max * kDeg},
              {"orientation_std_deg", rep.orientation_std * kDeg}};
}

}  // namespace

int RunPrecision(const PrecisionCliOptions& o, std::ostream& out) {
  if (o.kind != "repeatability" && o.kind != "tool-exchange") {
    throw UsageError(fmt::format("--kind: '{}' is not repeatability or tool-exchange", o.kind));
  }
  const std::vector<PoseMeasurement> measurements = LoadMeasurements(o.measurements);
  Repeatability rep;
  try {
    rep = EstimateRepeatability(measurements);
  } catch (const std::invalid_argument& e) {
    throw UsageError(fmt::format("{}: {}", o.measurements, e.what()));
  }
  // The computation is the same; what the repeats were (the same command sent again, or the
  // tool removed and mounted again at a fixed pose) decides what the spread measures.
  const std::string what = o.kind == "repeatability" ? "repeatability" : "tool-exchange error";
  if (o.json) {
    Json j{{"kind", o.kind}};
    j.update(RepeatabilityJson(rep));
    out << j.dump() << "\n";
  } else {
    out << fmt::format(
        "{} over {} poses ({} measurements): position RMS {:.4f} mm, max {:.4f} mm, std {:.4f} "
        "mm; orientation RMS {:.4f} deg, max {:.4f} deg, std {:.4f} deg\n",
        what, rep.poses, rep.measurements, rep.position_rms * 1e3, rep.position_max * 1e3,
        rep.position_std * 1e3, rep.orientation_rms * 180.0 / M_PI,
        rep.orientation_max * 180.0 / M_PI, rep.orientation_std * 180.0 / M_PI);
  }
  return kExitOk;
}

int RunRcm(const RcmCliOptions& o, std::ostream& out) {
  if (o.measurements.empty()) throw UsageError("--measurements: a measurement file is needed");
  const std::vector<PoseMeasurement> measurements = LoadMeasurements(o.measurements);
  const auto json_of = [](const RcmEstimate& r) {
    return Json{{"rcm_M_mm", {r.p_M_rcm.x() * 1e3, r.p_M_rcm.y() * 1e3, r.p_M_rcm.z() * 1e3}},
                {"rms_mm", r.rms * 1e3},
                {"max_mm", r.max * 1e3},
                {"std_mm", r.std * 1e3},
                {"lines", r.lines}};
  };
  RcmEstimate measured;
  try {
    measured = EstimateRcm(MeasuredToolLines(measurements));
  } catch (const std::invalid_argument& e) {
    throw UsageError(fmt::format("{}: {}", o.measurements, e.what()));
  }
  Json j = json_of(measured);
  std::string model_text;
  if (!o.calibration.empty()) {
    const RobotAndStart r = Open(o.robot_file, "", o.calibration);
    const RcmEstimate model =
        EstimateRcm(ModelToolLines(CalibratedArm(r.robot, r.start), measurements));
    j["estimated"] = json_of(model);
    model_text =
        fmt::format("; the calibrated model's at ({:.4f}, {:.4f}, {:.4f}) mm",
                    model.p_M_rcm.x() * 1e3, model.p_M_rcm.y() * 1e3, model.p_M_rcm.z() * 1e3);
  }
  // Repeatability, when some pose was measured more than once.
  std::string repeat_text;
  bool repeated = false;
  for (std::size_t a = 0; a < measurements.size() && !repeated; ++a) {
    for (std::size_t b = a + 1; b < measurements.size() && !repeated; ++b) {
      repeated = measurements[a].pose_id == measurements[b].pose_id;
    }
  }
  if (repeated) {
    const Repeatability rep = EstimateRepeatability(measurements);
    constexpr double kDeg = 180.0 / M_PI;
    j["repeatability"] = RepeatabilityJson(rep);
    repeat_text = fmt::format("; repeatability over {} repeated poses: {:.4f} mm, {:.4f} deg RMS",
                              rep.poses, rep.position_rms * 1e3, rep.orientation_rms * kDeg);
  }
  if (o.json) {
    out << j.dump() << "\n";
  } else {
    out << fmt::format(
        "RCM at ({:.4f}, {:.4f}, {:.4f}) mm in M from {} tool lines: error RMS {:.4f} mm, max "
        "{:.4f} mm, std {:.4f} mm{}\n",
        measured.p_M_rcm.x() * 1e3, measured.p_M_rcm.y() * 1e3, measured.p_M_rcm.z() * 1e3,
        measured.lines, measured.rms * 1e3, measured.max * 1e3, measured.std * 1e3,
        model_text + repeat_text);
  }
  return kExitOk;
}

}  // namespace sclera::cli
