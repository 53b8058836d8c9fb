#include "engine/cli/cli.h"

#include <exception>

#include <CLI/CLI.hpp>

#include "engine/cli/anatomy_commands.h"
#include "engine/cli/calibration_commands.h"
#include "engine/cli/commands.h"
#include "engine/cli/hw_commands.h"
#include "engine/cli/oct_commands.h"
#include "engine/cli/parse.h"
#include "engine/cli/plan_command.h"
#include "engine/cli/record_commands.h"
#include "engine/cli/run_command.h"
#include "geometry/io/yaml_reader.h"
#include "geometry/oct/nrrd.h"

namespace sclera::cli {
namespace {

void AddCommon(CLI::App* command, KinematicsOptions* o) {
  command->add_option("--robot", o->robot_file, "Robot file (YAML)")
      ->default_str(DefaultRobotFile().string());
  command->add_option("--arm", o->arm, "Arm name in the robot file (default: the first)");
  command->add_option("--calibration", o->calibration_file,
                      "Calibration file (YAML): calibrated FK and the OCT frame M");
  command->add_option("--stage", o->stage, "Stage reading x_mm,y_mm,z_mm (default: home)");
  command->add_flag("--json", o->json, "Machine-readable output");
}

}  // namespace

int RunCli(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  CLI::App app{"sclera: OCT-guided planning and execution for intraocular robots"};
  app.require_subcommand(0, 1);

  FkOptions fk;
  fk.common.robot_file = DefaultRobotFile().string();
  CLI::App* fk_cmd =
      app.add_subcommand("fk", "Forward kinematics: tip and tool axis of a configuration");
  AddCommon(fk_cmd, &fk.common);
  fk_cmd->add_option("--joints", fk.joints, "theta1_deg,theta2_deg,d3_mm,theta4_deg")->required();

  IkOptionsCli ik;
  ik.common.robot_file = DefaultRobotFile().string();
  CLI::App* ik_cmd = app.add_subcommand("ik", "Inverse kinematics: joints for a tip position");
  AddCommon(ik_cmd, &ik.common);
  ik_cmd->add_option("--tip", ik.tip, "Tip position x_mm,y_mm,z_mm")->required();
  ik_cmd
      ->add_option("--frame", ik.frame,
                   "Frame of --tip: B (arm base) or M (OCT; needs --calibration)")
      ->check(CLI::IsMember({"B", "M"}));
  ik_cmd->add_option("--near", ik.near,
                     "Current state theta1_deg,theta2_deg,d3_mm,theta4_deg: the solution "
                     "nearest it is chosen, theta4 is kept (default: all zero)");

  DemoOptions demo;
  demo.robot_file = DefaultRobotFile().string();
  CLI::App* demo_cmd = app.add_subcommand("demo", "Kinematics demonstration (the default job)");
  demo_cmd->add_option("--robot", demo.robot_file, "Robot file (YAML)");
  demo_cmd->add_flag("--json", demo.json, "Machine-readable output");

  PhantomCliOptions phantom;
  CLI::App* phantom_cmd = app.add_subcommand(
      "phantom", "Synthetic pig-eye OCT scan with truth, as a recorded-eye folder");
  phantom_cmd->add_option("--kind", phantom.kind, "anterior or posterior")->required();
  phantom_cmd->add_option("--seed", phantom.seed,
                          "Random seed (the scan is deterministic per seed)");
  phantom_cmd->add_option("--size", phantom.size, "Samples NXxNYxND: lateral x, lateral y, depth");
  phantom_cmd->add_option("--fov", phantom.field_of_view, "Field of view x_mm,y_mm,depth_mm");
  phantom_cmd->add_option("--tool", phantom.tool,
                          "none, random, or tip_x,tip_y,tip_z,axis_x,axis_y,axis_z,diameter (mm)");
  phantom_cmd->add_flag("--optics", phantom.optics,
                        "Depth as optical path and refraction at the cornea, as a real scan");
  phantom_cmd->add_flag("--depth-last", phantom.depth_last,
                        "Store the depth axis last (default: first, as scanners write)");
  phantom_cmd->add_option("--type", phantom.type, "Voxel type: uint8, uint16 or float (dB)");
  phantom_cmd->add_option("--out", phantom.out, "Output folder")->required();
  phantom_cmd->add_flag("--json", phantom.json, "Machine-readable output");

  CLI::App* oct_cmd = app.add_subcommand("oct", "OCT volumes: tool localization, segmentation");
  oct_cmd->require_subcommand(1);
  LocalizeCliOptions localize;
  CLI::App* localize_cmd = oct_cmd->add_subcommand(
      "localize", "Find the tool: tip and axis in M (paper, \"Tooltip Localization\")");
  localize_cmd->add_option("eye", localize.eye, "A volume file or a recorded-eye folder")
      ->required();
  localize_cmd->add_option("--shaft-diameter", localize.shaft_diameter_mm, "Shaft diameter [mm]");
  localize_cmd->add_option("--tool", localize.tool,
                           "A tool file, or a tool's name under data/tools (instead of "
                           "--shaft-diameter)");
  localize_cmd->add_option("--kind", localize.kind, "anterior or posterior (for a single volume)");
  localize_cmd->add_option("--volume", localize.volume_index,
                           "Which volume of a recorded eye (from 0)");
  localize_cmd->add_option("--png", localize.png, "Folder for pictures of what was found");
  localize_cmd->add_flag("--json", localize.json, "Machine-readable output");

  SegmentCliOptions segment;
  CLI::App* segment_cmd =
      oct_cmd->add_subcommand("segment", "Segment the anatomy surfaces into DIR/<label>.nrrd");
  segment_cmd->add_option("eye", segment.eye, "A volume file or a recorded-eye folder")->required();
  segment_cmd->add_option("--kind", segment.kind,
                          "anterior or posterior (required for a single volume)");
  segment_cmd->add_option("--volume", segment.volume_index,
                          "Which volume of a recorded eye (from 0)");
  segment_cmd->add_option("--out", segment.out, "Output folder")->required();
  segment_cmd->add_option("--model", segment.model,
                          "An ONNX model (default: classical graph search)");
  segment_cmd->add_option("--png", segment.png, "Folder for pictures of what was found");
  segment_cmd->add_flag("--json", segment.json, "Machine-readable output");

  CLI::App* anatomy_cmd =
      app.add_subcommand("anatomy", "Anatomy model: labelled occupancy, distances to tissue");
  anatomy_cmd->require_subcommand(1);
  AnatomyBuildCliOptions anatomy_build;
  CLI::App* build_cmd = anatomy_cmd->add_subcommand(
      "build", "Segment an eye and write its anatomy model (.bt, .ot, PLY, pictures)");
  build_cmd->add_option("eye", anatomy_build.eye, "A volume file or a recorded-eye folder")
      ->required();
  build_cmd->add_option("--kind", anatomy_build.kind,
                        "anterior or posterior (for a single volume)");
  build_cmd->add_option("--volume", anatomy_build.volume_index, "Which volume of a recorded eye");
  build_cmd->add_option("--out", anatomy_build.out, "Output folder")->required();
  build_cmd->add_option("--resolution", anatomy_build.resolution_um,
                        "Finest voxel of the occupancy tree [um] (default 20)");
  build_cmd->add_option(
      "--tool", anatomy_build.tool,
      "The tool in the scan (file or name under data/tools): only its shadow is unknown");
  build_cmd->add_option("--shaft-diameter", anatomy_build.shaft_diameter_mm,
                        "Find a tool of this shaft diameter [mm]: only its shadow is unknown");
  build_cmd->add_flag("--json", anatomy_build.json, "Machine-readable output");
  AnatomyQueryCliOptions anatomy_query;
  CLI::App* query_cmd =
      anatomy_cmd->add_subcommand("query", "Label at points and signed distance to every label");
  query_cmd->add_option("eye", anatomy_query.eye, "A volume file or a recorded-eye folder")
      ->required();
  query_cmd->add_option("--kind", anatomy_query.kind,
                        "anterior or posterior (for a single volume)");
  query_cmd->add_option("--volume", anatomy_query.volume_index, "Which volume of a recorded eye");
  query_cmd->add_option("--point", anatomy_query.points, "x,y,z in mm, in M (repeatable)")
      ->required();
  query_cmd->add_option(
      "--tool", anatomy_query.tool,
      "The tool in the scan (file or name under data/tools): only its shadow is unknown");
  query_cmd->add_option("--shaft-diameter", anatomy_query.shaft_diameter_mm,
                        "Find a tool of this shaft diameter [mm]: only its shadow is unknown");
  query_cmd->add_flag("--json", anatomy_query.json, "Machine-readable output");

  CalibrateCliOptions calibrate;
  CLI::App* calibrate_cmd = app.add_subcommand(
      "calibrate", "CT / CT+FK / tool calibration from OCT measurements (paper, Calibration)");
  calibrate_cmd->add_option("--robot", calibrate.robot_file, "Robot file (default: iriss2)");
  calibrate_cmd->add_option("--arm", calibrate.arm, "Arm (default: the robot's first)");
  calibrate_cmd->add_option("--measurements", calibrate.measurements, "Measurement CSV");
  calibrate_cmd->add_option("--mode", calibrate.mode, "ct, ct+fk (default) or tool");
  calibrate_cmd->add_option("--weight", calibrate.weight_mm,
                            "Weight of the axis residual [mm] (default 10)");
  calibrate_cmd->add_option("--base", calibrate.base,
                            "Calibration to start from (needed by --mode tool)");
  calibrate_cmd->add_option("--noise-position", calibrate.noise_position,
                            "Assumed RMS tip noise, for the parameters' std (default 15 um)");
  calibrate_cmd->add_option("--noise-axis", calibrate.noise_axis,
                            "Assumed RMS axis tilt (default 0.035 deg)");
  calibrate_cmd->add_option("--out", calibrate.out, "Calibration file to write");
  calibrate_cmd->add_flag("--json", calibrate.json, "Machine-readable output");
  SimulateCliOptions simulate;
  CLI::App* simulate_cmd = calibrate_cmd->add_subcommand(
      "simulate", "Measurements of a robot with assembly errors, as OCT would take them");
  simulate_cmd->add_option("--robot", simulate.robot_file, "Robot file (default: iriss2)");
  simulate_cmd->add_option("--arm", simulate.arm, "Arm (default: the robot's first)");
  simulate_cmd->add_option("--perturb", simulate.perturb, "Assembly errors (YAML)");
  simulate_cmd->add_option("--base", simulate.base, "Nominal calibration (its docking pose)");
  simulate_cmd->add_option("--poses", simulate.poses, "Calibration poses (default 30)");
  simulate_cmd->add_option("--validation-poses", simulate.validation_poses,
                           "Validation poses (default: as many)");
  simulate_cmd->add_option("--noise-position", simulate.noise_position,
                           "RMS tip noise (default 15 um)");
  simulate_cmd->add_option("--noise-axis", simulate.noise_axis,
                           "RMS axis tilt (default 0.035 deg)");
  simulate_cmd->add_option("--seed", simulate.seed, "Seed");
  simulate_cmd->add_option("--repeat", simulate.repeat,
                           "Precision measurements: each pose measured this often (default 1)");
  simulate_cmd->add_flag("--tool-exchange", simulate.tool_exchange,
                         "With --repeat: the tool remounted before each measurement");
  simulate_cmd->add_option("--out", simulate.out, "Measurement CSV to write")->required();
  simulate_cmd->add_option("--truth", simulate.truth, "Also write the true calibration here");
  simulate_cmd->add_flag("--json", simulate.json, "Machine-readable output");

  RcmCliOptions rcm;
  CLI::App* rcm_cmd = app.add_subcommand(
      "rcm", "The remote centre of motion from measured tool lines (paper, RCM evaluation)");
  rcm_cmd->add_option("--measurements", rcm.measurements, "Measurement CSV")->required();
  rcm_cmd->add_option("--calibration", rcm.calibration, "Also the calibrated model's RCM");
  rcm_cmd->add_option("--robot", rcm.robot_file, "Robot file (default: iriss2)");
  rcm_cmd->add_flag("--json", rcm.json, "Machine-readable output");

  PrecisionCliOptions precision;
  CLI::App* precision_cmd = app.add_subcommand(
      "precision", "Repeatability or tool-exchange error of repeated poses (paper, Precision)");
  precision_cmd->add_option("--measurements", precision.measurements, "Measurement CSV")
      ->required();
  precision_cmd->add_option("--kind", precision.kind,
                            "repeatability (default) or tool-exchange: what the repeats were");
  precision_cmd->add_flag("--json", precision.json, "Machine-readable output");

  PlanCliOptions plan;
  CLI::App* plan_cmd = app.add_subcommand(
      "plan", "Dry run of a task file: plan, optimize and validate every phase on a recorded eye");
  plan_cmd->add_option("task", plan.task, "The task file (YAML)")->required();
  plan_cmd->add_option("--eye", plan.eye, "A recorded-eye folder instead of the task's eye");
  plan_cmd->add_option("--out", plan.out, "Output folder")->required();
  plan_cmd->add_flag("--json", plan.json, "Machine-readable output (the report)");

  RunCliOptions run;
  CLI::App* run_cmd = app.add_subcommand(
      "run",
      "Plan a task, execute it on the (simulated) robot at 1 kHz with the safety monitor, record "
      "it");
  run_cmd->add_option("task", run.task, "The task file (YAML)")->required();
  run_cmd->add_option("--eye", run.eye, "A recorded-eye folder instead of the task's eye");
  run_cmd->add_option("--hw", run.hw, "Hardware: sim (the simulated robot; default)");
  run_cmd->add_option("--pace", run.pace, "realtime (default) or fast (as fast as possible)");
  run_cmd->add_option("--inject", run.inject,
                      "A fault KIND:JOINT@TIME_S[:MAGNITUDE], e.g. heartbeat_stop:d3@2.5 "
                      "(repeatable)");
  run_cmd->add_option("--seed", run.seed, "Seed of the simulated robot (default 1)");
  run_cmd->add_option("--out", run.out, "Output folder (a new run record)")->required();
  run_cmd->add_flag("--json", run.json, "Machine-readable output");

  CLI::App* hw_cmd = app.add_subcommand("hw", "Hardware layer: the simulated robot's drives");
  hw_cmd->require_subcommand(1);
  HwStepCliOptions hw_step;
  CLI::App* hw_step_cmd = hw_cmd->add_subcommand(
      "step",
      "Step one joint of the simulated robot; record it at 1 kHz and identify its "
      "closed-loop bandwidth (paper, Manipulator Dynamics)");
  hw_step_cmd->add_option("--robot", hw_step.robot_file, "Robot file (default: iriss2)");
  hw_step_cmd->add_option("--joint", hw_step.joint, "theta1, theta2, d3 or theta4")->required();
  hw_step_cmd
      ->add_option("--amplitude", hw_step.amplitude,
                   "Step size with its unit, e.g. '0.1 deg' or '0.05 mm'")
      ->required();
  hw_step_cmd->add_option("--duration", hw_step.duration, "Record length (default '1 s')");
  hw_step_cmd->add_option("--seed", hw_step.seed, "Seed of the bus jitter (default 1)");
  hw_step_cmd->add_option("--out", hw_step.out, "CSV to write: t_s, command, measured")->required();
  hw_step_cmd->add_flag("--json", hw_step.json, "Machine-readable output");

  CLI::App* record_cmd = app.add_subcommand("record", "Run records (RUN.sqlite): show, export");
  record_cmd->require_subcommand(1);
  RecordShowOptions record_show;
  CLI::App* record_show_cmd = record_cmd->add_subcommand(
      "show", "The run's outcome, samples, tracking and events, and the database's integrity");
  record_show_cmd->add_option("record", record_show.record, "The run record (RUN.sqlite)")
      ->required();
  record_show_cmd->add_flag("--json", record_show.json, "Machine-readable output");
  RecordExportOptions record_export;
  CLI::App* record_export_cmd = record_cmd->add_subcommand(
      "export", "Write the record's samples, events and run as CSV files (units in the names)");
  record_export_cmd->add_option("record", record_export.record, "The run record (RUN.sqlite)")
      ->required();
  record_export_cmd->add_option("--csv", record_export.csv_dir, "Folder for the CSV files")
      ->required();
  record_export_cmd->add_flag("--json", record_export.json, "Machine-readable output");

  std::vector<std::string> reversed(args.rbegin(), args.rend());
  try {
    app.parse(reversed);
  } catch (const CLI::CallForHelp&) {
    out << app.help();
    return kExitOk;
  } catch (const CLI::CallForAllHelp&) {
    out << app.help("", CLI::AppFormatMode::All);
    return kExitOk;
  } catch (const CLI::ParseError& e) {
    err << "sclera: " << e.what() << " (see sclera --help)\n";
    return kExitUsage;
  }

  try {
    if (fk_cmd->parsed()) return RunFk(fk, out);
    if (ik_cmd->parsed()) return RunIk(ik, out);
    if (phantom_cmd->parsed()) return RunPhantom(phantom, out, err);
    if (localize_cmd->parsed()) return RunLocalize(localize, out);
    if (segment_cmd->parsed()) return RunSegment(segment, out);
    if (build_cmd->parsed()) return RunAnatomyBuild(anatomy_build, out, err);
    if (simulate_cmd->parsed()) return RunSimulate(simulate, out);
    if (rcm_cmd->parsed()) return RunRcm(rcm, out);
    if (precision_cmd->parsed()) return RunPrecision(precision, out);
    if (calibrate_cmd->parsed()) return RunCalibrate(calibrate, out);
    if (query_cmd->parsed()) return RunAnatomyQuery(anatomy_query, out, err);
    if (plan_cmd->parsed()) return RunPlan(plan, out, err);
    if (run_cmd->parsed()) return RunRun(run, out, err);
    if (hw_step_cmd->parsed()) return RunHwStep(hw_step, out);
    if (record_show_cmd->parsed()) return RunRecordShow(record_show, out);
    if (record_export_cmd->parsed()) return RunRecordExport(record_export, out);
    return RunDemo(demo, out);
  } catch (const UsageError& e) {
    err << "sclera: " << e.what() << "\n";
    return kExitUsage;
  } catch (const SchemaError& e) {
    err << "sclera: " << e.what() << "\n";
    return kExitUsage;
  } catch (const VolumeFileError& e) {
    err << "sclera: " << e.what() << "\n";
    return kExitUsage;
  } catch (const std::invalid_argument& e) {
    err << "sclera: " << e.what() << "\n";
    return kExitUsage;
  } catch (const std::exception& e) {
    err << "sclera: internal error: " << e.what() << "\n";
    return kExitFailure;
  }
}

}  // namespace sclera::cli
