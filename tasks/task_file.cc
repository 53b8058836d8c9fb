#include "tasks/task_file.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <numbers>
#include <sstream>
#include <stdexcept>

#include "geometry/anatomy/tool_description.h"
#include "geometry/io/yaml_reader.h"
#include "geometry/kinematics/calibrated_arm.h"
#include "geometry/oct/recorded_eye.h"
#include "geometry/robot/robot_description.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3, kUm = 1e-6, kDeg = std::numbers::pi / 180.0;

std::string Format(double value, double unit, std::string_view name) {
  std::ostringstream out;
  out << value / unit << " " << name;
  return out.str();
}

// Records a problem at `key` unless lo ≤ value ≤ hi (a NaN value was already recorded).
void InRange(const YamlField& parent, std::string_view key, double value, double lo, double hi,
             double unit, std::string_view unit_name) {
  if (std::isnan(value) || (value >= lo && value <= hi)) return;
  parent.Child(key).Fail("is " + Format(value, unit, unit_name) + ", expected " +
                         Format(lo, unit, unit_name) + " to " + Format(hi, unit, unit_name));
}

// Records a problem at `key` unless value > 0 and ≤ hi (`hi_is` says what hi is, if anything).
void Positive(const YamlField& parent, std::string_view key, double value, double hi, double unit,
              std::string_view unit_name, std::string_view hi_is = {}) {
  if (std::isnan(value) || (value > 0.0 && value <= hi)) return;
  parent.Child(key).Fail("is " + Format(value, unit, unit_name) +
                         ", expected more than 0 and at most " + Format(hi, unit, unit_name) +
                         (hi_is.empty() ? "" : " (" + std::string(hi_is) + ")"));
}

// A path field: resolved against the task file's folder; it must exist.
std::filesystem::path PathField(const YamlField& root, std::string_view key,
                                const std::filesystem::path& folder) {
  const std::string text = root.String(key);
  if (text.empty()) {
    if (root.Has(key)) root.Child(key).Fail("must not be empty");
    return {};
  }
  const std::filesystem::path path = std::filesystem::path(text).is_absolute()
                                         ? std::filesystem::path(text)
                                         : (folder / text).lexically_normal();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    root.Child(key).Fail("'" + text + "' does not exist (looked for " + path.string() + ")");
    return {};
  }
  return path;
}

// The first problem of a referenced file's own schema error, for a one-line message.
std::string FirstProblem(const SchemaError& e) {
  return e.problems().empty() ? std::string(e.what()) : e.problems().front();
}

IncisionSpec ReadIncision(const YamlField& field, Procedure procedure) {
  IncisionSpec incision;
  if (!field.IsMap()) {
    (void)field.ExpectMap({});
    return incision;
  }
  const std::string site = field.String("site", {"pars_plana", "limbus", "point"});
  if (site == "point") {
    (void)field.ExpectMap({"site", "point"});
    incision.site = IncisionSite::kPoint;
    const std::vector<double> p = field.QuantityList("point", 3, dim::kLength);
    if (p.size() == 3) incision.p_M = Eigen::Vector3d(p[0], p[1], p[2]);
    return incision;
  }
  (void)field.ExpectMap({"site", "azimuth", "from_limbus"});
  incision.site = site == "limbus" ? IncisionSite::kLimbus : IncisionSite::kParsPlana;
  incision.azimuth = field.Quantity("azimuth", dim::kAngle);
  InRange(field, "azimuth", incision.azimuth, -360 * kDeg, 360 * kDeg, kDeg, "deg");
  incision.from_limbus = field.Quantity("from_limbus", dim::kLength);
  if (site == "pars_plana") {
    // The pars plana lies 3–4 mm behind the limbus in the adult human eye (less in a pig's).
    InRange(field, "from_limbus", incision.from_limbus, 2 * kMm, 6 * kMm, kMm, "mm");
  } else if (site == "limbus") {
    InRange(field, "from_limbus", incision.from_limbus, -1.5 * kMm, 1.5 * kMm, kMm, "mm");
  }
  if (!site.empty()) {
    if (procedure == Procedure::kLensExtraction && site == "pars_plana") {
      field.Child("site").Fail(
          "is pars_plana; lens extraction enters through the cornea (limbus or point)");
    }
    if (procedure == Procedure::kSubretinalInjection && site == "limbus") {
      field.Child("site").Fail(
          "is limbus; subretinal injection enters through the sclera (pars_plana or point)");
    }
  }
  return incision;
}

void ReadMargins(const YamlField& field, std::array<double, kNumTissues>* margins) {
  if (!field.ExpectMap({"cornea", "iris", "capsule", "lens", "retina", "choroid", "unknown"})) {
    return;
  }
  for (const auto& entry : field.node()) {
    const std::string key = entry.first.as<std::string>("");
    const std::optional<Tissue> tissue = TissueFromString(key);
    if (!tissue || IsFree(*tissue)) continue;  // recorded by ExpectMap
    const double margin = field.Quantity(key, dim::kLength);
    InRange(field, key, margin, 0.0, 2 * kMm, kMm, "mm");
    if (!std::isnan(margin)) (*margins)[static_cast<int>(*tissue)] = margin;
  }
}

void ReadSpeeds(const YamlField& field, double max_speed, SpeedSpec* speeds) {
  if (!field.ExpectMap({"approach", "work", "retract"})) return;
  const auto read = [&](std::string_view key, double* value) {
    if (!field.Has(key)) return;
    *value = field.Quantity(key, dim::kLinearSpeed);
    Positive(field, key, *value, max_speed, kMm, "mm/s", "the insertion joint's speed limit");
  };
  read("approach", &speeds->approach);
  read("work", &speeds->work);
  read("retract", &speeds->retract);
}

void ReadPlanner(const YamlField& field, std::span<const std::string> planner_names,
                 PlannerSpec* planner) {
  if (!field.ExpectMap({"name", "time_budget", "rcm_bound", "seed"})) return;
  if (field.Has("name")) {
    planner->name = field.String("name");
    if (!planner_names.empty() && std::find(planner_names.begin(), planner_names.end(),
                                            planner->name) == planner_names.end()) {
      std::string names;
      for (const std::string& n : planner_names) names += (names.empty() ? "" : ", ") + n;
      field.Child("name").Fail("'" + planner->name +
                               "' is not an OMPL geometric planner (one of: " + names + ")");
    }
  }
  if (field.Has("time_budget")) {
    planner->time_budget = field.Quantity("time_budget", dim::kTime);
    Positive(field, "time_budget", planner->time_budget, 600.0, 1.0, "s");
  }
  if (field.Has("rcm_bound")) {
    planner->rcm_bound = field.Quantity("rcm_bound", dim::kLength);
    Positive(field, "rcm_bound", planner->rcm_bound, 1 * kMm, kMm, "mm");
  }
  if (field.Has("seed")) {
    planner->seed = static_cast<std::uint64_t>(field.Integer("seed", 0, 1LL << 62));
  }
}

LensExtractionSpec ReadLensExtraction(const YamlField& field) {
  LensExtractionSpec lens;
  if (!field.ExpectMap(
          {"capsulorhexis_radius", "pattern", "layer_thickness", "track_spacing", "aspiration"})) {
    return lens;
  }
  lens.capsulorhexis_radius = field.Quantity("capsulorhexis_radius", dim::kLength);
  InRange(field, "capsulorhexis_radius", lens.capsulorhexis_radius, 1 * kMm, 4.5 * kMm, kMm, "mm");
  const std::string pattern = field.String("pattern", {"spiral", "raster"});
  lens.pattern = pattern == "raster" ? SweepPattern::kRaster : SweepPattern::kSpiral;
  lens.layer_thickness = field.Quantity("layer_thickness", dim::kLength);
  InRange(field, "layer_thickness", lens.layer_thickness, 20 * kUm, 1 * kMm, kMm, "mm");
  lens.track_spacing = field.Quantity("track_spacing", dim::kLength);
  InRange(field, "track_spacing", lens.track_spacing, 20 * kUm, 1 * kMm, kMm, "mm");
  const YamlField aspiration = field.Child("aspiration");
  if (aspiration.ExpectMap({"idle", "sweep"})) {
    constexpr double kMlPerMin = 1e-6 / 60.0;
    lens.aspiration_idle = aspiration.Quantity("idle", dim::kVolumeFlow);
    InRange(aspiration, "idle", lens.aspiration_idle, 0.0, 60 * kMlPerMin, kMlPerMin, "mL/min");
    lens.aspiration_sweep = aspiration.Quantity("sweep", dim::kVolumeFlow);
    InRange(aspiration, "sweep", lens.aspiration_sweep, 0.0, 60 * kMlPerMin, kMlPerMin, "mL/min");
  }
  return lens;
}

SubretinalInjectionSpec ReadSubretinalInjection(const YamlField& field, double tool_travel) {
  SubretinalInjectionSpec s;
  if (!field.ExpectMap({"target", "depth", "pre_injection_height", "step", "injection"})) return s;
  const YamlField target = field.Child("target");
  if (target.ExpectMap({"en_face", "point"})) {
    if (target.Has("en_face") == target.Has("point")) {
      target.Fail("needs exactly one of en_face (x, y in M) and point (x, y, z in M)");
    } else if (target.Has("en_face")) {
      const std::vector<double> v = target.QuantityList("en_face", 2, dim::kLength);
      if (v.size() == 2) s.target_en_face = Eigen::Vector2d(v[0], v[1]);
    } else {
      const std::vector<double> v = target.QuantityList("point", 3, dim::kLength);
      if (v.size() == 3) s.target_M = Eigen::Vector3d(v[0], v[1], v[2]);
    }
  }
  if (field.Has("depth")) {
    const YamlField depth = field.Child("depth");
    if (depth.ExpectMap({"above_rpe", "below_ilm"})) {
      if (depth.Has("above_rpe") == depth.Has("below_ilm")) {
        depth.Fail("needs exactly one of above_rpe and below_ilm");
      } else if (depth.Has("above_rpe")) {
        s.above_rpe = depth.Quantity("above_rpe", dim::kLength);
        InRange(depth, "above_rpe", s.above_rpe, 0.0, 0.5 * kMm, kUm, "um");
      } else {
        s.below_ilm = depth.Quantity("below_ilm", dim::kLength);
        InRange(depth, "below_ilm", *s.below_ilm, 0.0, 0.5 * kMm, kUm, "um");
      }
    }
  }
  if (field.Has("pre_injection_height")) {
    s.pre_injection_height = field.Quantity("pre_injection_height", dim::kLength);
    InRange(field, "pre_injection_height", s.pre_injection_height, 0.1 * kMm, 5 * kMm, kMm, "mm");
  }
  if (field.Has("step")) {
    s.step = field.Quantity("step", dim::kLength);
    InRange(field, "step", s.step, 0.1 * kUm, 50 * kUm, kUm, "um");
  }
  const YamlField injection = field.Child("injection");
  if (injection.ExpectMap({"stroke", "speed", "hold"})) {
    s.stroke = injection.Quantity("stroke", dim::kLength);
    if (tool_travel > 0.0) {
      Positive(injection, "stroke", s.stroke, tool_travel, kMm, "mm", "the tool's d5 travel");
    }
    s.injection_speed = injection.Quantity("speed", dim::kLinearSpeed);
    Positive(injection, "speed", s.injection_speed, 1 * kMm, kMm, "mm/s");
    s.hold = injection.Quantity("hold", dim::kTime);
    InRange(injection, "hold", s.hold, 0.0, 600.0, 1.0, "s");
  }
  return s;
}

// One entry of `faults:`; nullopt after a recorded problem.
std::optional<FaultSpec> ReadFault(const YamlField& field) {
  if (!field.ExpectMap({"kind", "joint", "at", "magnitude"})) return std::nullopt;
  bool ok = true;
  FaultSpec fault;
  const std::string kind =
      field.String("kind", {"drive_loss", "heartbeat_stop", "stale_data", "encoder_jump",
                            "tracking_error", "stage_fault", "latency_spike"});
  const std::optional<FaultKind> parsed = FaultKindFromString(kind);
  if (parsed) fault.kind = *parsed;
  ok = ok && parsed.has_value();
  const std::string joint = field.String("joint");
  bool target_ok = false;
  if (parsed && field.Has("joint")) {
    const std::optional<std::string> problem =
        internal::FaultTargetProblem(fault.kind, joint, &fault.target);
    if (problem) field.Child("joint").Fail(*problem);
    target_ok = !problem;
  }
  ok = ok && target_ok;
  fault.t = field.Quantity("at", dim::kTime);
  if (!std::isnan(fault.t) && !(fault.t >= 0.0)) {
    field.Child("at").Fail("is " + Format(fault.t, 1.0, "s") +
                           ", expected a time from the start of execution, at least 0 s");
  }
  ok = ok && fault.t >= 0.0;
  if (field.Has("magnitude") && parsed && target_ok) {
    const std::optional<Dimension> dimension =
        internal::FaultMagnitudeDimension(fault.kind, fault.target);
    if (!dimension) {
      field.Child("magnitude").Fail(kind + " takes no magnitude");
      ok = false;
    } else {
      fault.magnitude = field.Quantity("magnitude", *dimension);
      if (std::isnan(*fault.magnitude)) {
        ok = false;
      } else if (const std::optional<std::string> problem =
                     internal::FaultMagnitudeProblem(fault.kind, fault.target, *fault.magnitude)) {
        field.Child("magnitude").Fail(*problem);
        ok = false;
      }
    }
  }
  if (!ok) return std::nullopt;
  return fault;
}

std::vector<FaultSpec> ReadFaults(const YamlField& field) {
  std::vector<FaultSpec> faults;
  for (const YamlField& entry : field.Elements()) {
    if (std::optional<FaultSpec> fault = ReadFault(entry)) faults.push_back(*fault);
  }
  return faults;
}

TaskSpec Read(const YamlReader& reader, const std::filesystem::path& folder,
              std::span<const std::string> planner_names) {
  TaskSpec task;
  const YamlField root = reader.root();
  if (!root.IsMap()) {
    (void)root.ExpectMap({});
    reader.ThrowIfErrors();
  }
  const std::string procedure =
      root.String("procedure", {"lens_extraction", "subretinal_injection"});
  const bool lens = procedure == "lens_extraction";
  const bool known = lens || procedure == "subretinal_injection";
  task.procedure = lens ? Procedure::kLensExtraction : Procedure::kSubretinalInjection;
  const std::string params = lens ? "lens_extraction" : "subretinal_injection";
  if (known) {
    (void)root.ExpectMap({"procedure", "eye", "robot", "arm", "calibration", "tool", "incision",
                          "margins", "speeds", "planner", params, "faults"});
  }

  // The referenced files: each must exist and fit the task.
  task.eye = PathField(root, "eye", folder);
  if (!task.eye.empty() && known) {
    try {
      const RecordedEye eye = LoadRecordedEye(task.eye);
      const EyeKind want = lens ? EyeKind::kAnterior : EyeKind::kPosterior;
      if (eye.kind != want) {
        root.Child("eye").Fail(
            std::string("is ") + (eye.kind == EyeKind::kAnterior ? "an anterior" : "a posterior") +
            " eye; " + procedure + " needs " + (lens ? "an anterior" : "a posterior") + " one");
      }
    } catch (const SchemaError& e) {
      root.Child("eye").Fail("is not a valid recorded eye: " + FirstProblem(e));
    }
  }
  task.robot = PathField(root, "robot", folder);
  task.arm = root.String("arm");
  double max_speed = 20 * kMm;
  if (!task.robot.empty()) {
    try {
      const RobotDescription robot = LoadRobotDescription(task.robot);
      max_speed = robot.max_speeds()[2];  // d3, the insertion joint
      const bool has_arm = std::any_of(robot.arms.begin(), robot.arms.end(),
                                       [&](const ArmDescription& a) { return a.name == task.arm; });
      if (!has_arm && root.Has("arm")) {
        std::string names;
        for (const ArmDescription& a : robot.arms) names += (names.empty() ? "" : ", ") + a.name;
        root.Child("arm").Fail("'" + task.arm + "' is not an arm of " +
                               task.robot.filename().string() + " (it has: " + names + ")");
      }
    } catch (const SchemaError& e) {
      root.Child("robot").Fail("is not a valid robot file: " + FirstProblem(e));
    }
  }
  if (root.Has("calibration") && root.String("calibration") != "nominal") {
    task.calibration = PathField(root, "calibration", folder);
    if (task.calibration->empty()) {
      task.calibration.reset();
    } else {
      try {
        (void)LoadCalibration(*task.calibration);
      } catch (const SchemaError& e) {
        root.Child("calibration").Fail("is not a valid calibration file: " + FirstProblem(e));
      }
    }
  } else if (!root.Has("calibration")) {
    (void)root.Child("calibration");  // records "missing field": `nominal` must be said
  }
  task.tool = PathField(root, "tool", folder);
  double tool_travel = 0.0;
  if (!task.tool.empty() && known) {
    try {
      const ToolDescription tool = LoadToolDescription(task.tool);
      tool_travel = tool.function.travel;
      const ToolFunctionKind want = lens ? ToolFunctionKind::kAspirate : ToolFunctionKind::kInject;
      if (tool.function.kind != want) {
        root.Child("tool").Fail("'" + tool.name + "' does not " + (lens ? "aspirate" : "inject") +
                                "; " + procedure + " needs a tool that does");
      }
    } catch (const SchemaError& e) {
      root.Child("tool").Fail("is not a valid tool file: " + FirstProblem(e));
    }
  }

  if (known) task.incision = ReadIncision(root.Child("incision"), task.procedure);
  task.margins = DefaultMargins(task.procedure);
  if (root.Has("margins")) ReadMargins(root.Child("margins"), &task.margins);
  task.speeds = DefaultSpeeds(task.procedure);
  if (root.Has("speeds")) ReadSpeeds(root.Child("speeds"), max_speed, &task.speeds);
  if (root.Has("planner")) ReadPlanner(root.Child("planner"), planner_names, &task.planner);
  if (known) {
    const YamlField p = root.Child(params);
    if (lens) {
      task.lens_extraction = ReadLensExtraction(p);
    } else {
      task.subretinal_injection = ReadSubretinalInjection(p, tool_travel);
    }
  }
  if (root.Has("faults")) task.faults = ReadFaults(root.Child("faults"));
  reader.ThrowIfErrors();
  return task;
}

}  // namespace

std::string_view ToString(Procedure procedure) {
  return procedure == Procedure::kLensExtraction ? "lens_extraction" : "subretinal_injection";
}

std::string_view ToString(IncisionSite site) {
  switch (site) {
    case IncisionSite::kParsPlana:
      return "pars_plana";
    case IncisionSite::kLimbus:
      return "limbus";
    case IncisionSite::kPoint:
      return "point";
  }
  return "pars_plana";
}

std::string_view ToString(SweepPattern pattern) {
  return pattern == SweepPattern::kRaster ? "raster" : "spiral";
}

std::array<double, kNumTissues> DefaultMargins(Procedure procedure) {
  std::array<double, kNumTissues> m{};
  const auto set = [&](Tissue t, double v) { m[static_cast<int>(t)] = v; };
  if (procedure == Procedure::kLensExtraction) {
    set(Tissue::kCapsule, 0.2 * kMm);
    set(Tissue::kIris, 0.2 * kMm);
    set(Tissue::kCornea, 0.2 * kMm);
    set(Tissue::kUnknown, 0.1 * kMm);
  } else {
    set(Tissue::kLens, 0.5 * kMm);
    set(Tissue::kCapsule, 0.5 * kMm);
    set(Tissue::kIris, 0.3 * kMm);
    set(Tissue::kCornea, 0.3 * kMm);
    set(Tissue::kUnknown, 0.1 * kMm);
    set(Tissue::kRetina, 0.05 * kMm);
    set(Tissue::kChoroid, 0.05 * kMm);
  }
  return m;
}

SpeedSpec DefaultSpeeds(Procedure procedure) {
  // Approach and retraction at 1 mm/s; the sweep at 0.5 mm/s; the near field's micrometre
  // steps at 20 µm/s.
  return procedure == Procedure::kLensExtraction ? SpeedSpec{1 * kMm, 0.5 * kMm, 1 * kMm}
                                                 : SpeedSpec{1 * kMm, 20 * kUm, 1 * kMm};
}

TaskSpec LoadTaskFile(const std::filesystem::path& file,
                      std::span<const std::string> planner_names) {
  const YamlReader reader(file);
  TaskSpec task = Read(reader, file.parent_path(), planner_names);
  task.file = file;
  return task;
}

TaskSpec ParseTaskFile(std::string_view text, const std::string& file_label,
                       const std::filesystem::path& folder,
                       std::span<const std::string> planner_names) {
  const YamlReader reader(text, file_label);
  TaskSpec task = Read(reader, folder, planner_names);
  task.file = folder / file_label;
  return task;
}

}  // namespace sclera
