#include "engine/procedures/procedure_plan.h"

#include <cmath>
#include <fstream>
#include <iostream>
#include <numbers>
#include <random>
#include <regex>
#include <sstream>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "engine/procedures/procedure_execution.h"
#include "geometry/calibration/calibrate.h"
#include "geometry/kinematics/calibrated_arm.h"
#include "geometry/oct/eye_phantom.h"
#include "geometry/oct/recorded_eye.h"
#include "hw/simulated_arm.h"
#include "hw/simulated_stage.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3, kUm = 1e-6;

// A seeded synthetic posterior eye written as a recorded eye, `DIR/eye`; returns DIR.
std::filesystem::path PosteriorEye(std::uint64_t seed, const std::string& name) {
  PhantomOptions po;
  po.kind = EyeKind::kPosterior;
  po.seed = seed;
  const std::filesystem::path dir = test::TempDir(name);
  WritePhantomEye(MakePhantom(po), dir / "eye", "posterior eye");
  return dir;
}

// A true surface of the phantom at (x, y) of M, bilinear over its lateral samples: z in M.
double TrueDepth(const Phantom& phantom, const std::string& label, double x, double y) {
  for (const SurfaceTruth& s : phantom.surfaces) {
    if (s.label != label) continue;
    const HeightMap& h = s.geometric;
    const Eigen::Matrix2d D = h.directions.topRows<2>();
    const Eigen::Vector2d ij = D.inverse() * (Eigen::Vector2d(x, y) - h.origin.head<2>());
    const auto i = static_cast<std::int64_t>(std::floor(ij.x()));
    const auto j = static_cast<std::int64_t>(std::floor(ij.y()));
    if (i < 0 || j < 0 || i + 1 >= h.sizes[0] || j + 1 >= h.sizes[1]) return NAN;
    const double fu = ij.x() - i, fv = ij.y() - j;
    const double z = (1 - fv) * ((1 - fu) * h.at(i, j) + fu * h.at(i + 1, j)) +
                     fv * ((1 - fu) * h.at(i, j + 1) + fu * h.at(i + 1, j + 1));
    return h.origin.z() + z;
  }
  return NAN;
}

std::string TaskText(const std::filesystem::path& eye, const std::filesystem::path& robot,
                     double azimuth_deg, double from_limbus_mm, double x_mm, double y_mm,
                     const std::string& work_speed) {
  const std::filesystem::path data = test::DataDir();
  return fmt::format(R"(procedure: subretinal_injection
eye: {}
robot: {}
arm: right
calibration: nominal
tool: {}
incision: {{site: pars_plana, azimuth: {} deg, from_limbus: {} mm}}
speeds: {{work: {}}}
subretinal_injection:
  target: {{en_face: [{} mm, {} mm]}}
  injection: {{stroke: 0.1 mm, speed: 0.05 mm/s, hold: 2 s}}
)",
                     eye.string(), robot.string(),
                     (data / "tools" / "nanocannula_48g.yaml").string(), azimuth_deg,
                     from_limbus_mm, work_speed, x_mm, y_mm);
}

TaskSpec Task(const std::string& text, const std::string& label) {
  return ParseTaskFile(text, label, test::TempDir("task_" + label));
}

// Seeded synthetic posterior eyes (50 over the shards), each with its own incision azimuth
// and distance from the limbus and its own target: every plan is valid, every criterion holds
// in the model, and against the phantom's truth the final tip lies between the true ILM and
// the true RPE. At most one eye in ten may be refused, for a reason it gives (of these 50, one
// is: seed 7046, for reach). The near field steps
// at 0.1 mm/s (not the default 20 µm/s) to keep the suite's time: the steps and their checks are
// the same, only fewer samples lie between them.
class SubretinalOnSeededEyes : public testing::TestWithParam<int> {};

TEST_P(SubretinalOnSeededEyes, PlansValidMotionsThatMeetTheCriteria) {
  const int shard = GetParam();
  int refused = 0;
  for (int k = 0; k < 10; ++k) {
    const std::uint64_t seed = 7000 + 10 * shard + k;
    SCOPED_TRACE(fmt::format("seed {}", seed));
    PhantomOptions po;
    po.kind = EyeKind::kPosterior;
    po.seed = seed;
    const Phantom phantom = MakePhantom(po);
    const std::filesystem::path eye = test::TempDir(fmt::format("eye_{}", seed)) / "eye";
    WritePhantomEye(phantom, eye, "seeded posterior eye");
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> azimuth(0.0, 360.0), from_limbus(3.0, 4.0),
        lateral(-1.5, 1.5);
    const double x = lateral(rng), y = lateral(rng);
    const TaskSpec task = Task(
        TaskText(eye, test::Iriss2RobotFile(), azimuth(rng), from_limbus(rng), x, y, "0.1 mm/s"),
        fmt::format("seeded_{}", seed));
    DryRunOptions options;
    options.build_octree = false;
    const std::unique_ptr<ProcedurePlan> plan = PlanProcedure(task, options);
    if (plan->status != ProcedureStatus::kPlanned) {
      // Two refusals are allowed, each for a reason the eye gives: the segmentation left a
      // column without a convincing ILM next to the target (the model calls it unknown, and the
      // near field will not pass within the unknown's margin of it); or a large globe puts the
      // target beyond the insertion's 25 mm from the pars plana (said before any planning).
      // Anything else fails; the dry run's files are kept for a person to look at.
      const std::filesystem::path out = eye.parent_path() / "plan";
      WriteProcedureFiles(*plan, out);
      const bool unseen = std::regex_search(
          plan->message, std::regex(R"(^near field: validation: .* unknown clearance)"));
      const bool unreachable =
          plan->status == ProcedureStatus::kUnreachable &&
          std::regex_search(plan->message,
                            std::regex(R"(of 2 targets out of reach; the worst [0-9.]+ mm)"));
      EXPECT_TRUE(unseen || unreachable) << plan->message << " (files in " << out.string() << ")";
      std::cout << "seed " << seed << " refused: " << plan->message << "\n";
      ++refused;
      continue;
    }
    ASSERT_EQ(plan->phases.size(), 4u);
    for (const ProcedurePhase& phase : plan->phases) {
      ASSERT_TRUE(phase.plan.ok()) << phase.name << ": " << phase.plan.message;
      for (const MotionSegment& s : phase.plan.segments) {
        EXPECT_TRUE(s.validation.valid) << phase.name << "/" << s.name;
        EXPECT_LE(s.validation.max_rcm_error, task.planner.rcm_bound);
      }
      if (phase.max_tip_speed > 0.0) {
        EXPECT_LE(phase.tip_speed, phase.max_tip_speed * (1 + 1e-6)) << phase.name;
      }
    }
    // In the model.
    ASSERT_TRUE(plan->subretinal_criteria.has_value());
    const SubretinalCriteria& c = *plan->subretinal_criteria;
    EXPECT_LE(std::abs(c.depth_error), 5 * kUm);
    EXPECT_TRUE(c.in_retina);
    EXPECT_GT(plan->rpe_clearance, 0.0);
    // The near field ends still; its last sample is where the criteria were judged.
    const ProcedurePhase& near = plan->phases[1];
    const TrajectorySamples& ns = near.plan.segments.back().samples;
    const Eigen::Vector3d tip = near.problem->ToolPose(ns.q.col(ns.size() - 1)).translation();
    EXPECT_LT((tip - plan->subretinal->p_M_final).norm(), 5 * kUm);
    EXPECT_LT(ns.v.col(ns.size() - 1).norm(), 1e-9);
    // Against the truth: between the true ILM and the true RPE (segmentation's error is what
    // separates the model from it).
    const double ilm = TrueDepth(phantom, "ilm", tip.x(), tip.y());
    const double rpe = TrueDepth(phantom, "rpe", tip.x(), tip.y());
    ASSERT_TRUE(std::isfinite(ilm) && std::isfinite(rpe));
    EXPECT_GT(tip.z(), ilm);
    EXPECT_LT(tip.z(), rpe);
    // The whole motion ends where it began, the plunger through its stroke.
    const std::vector<double> d5 = plan->D5();
    ASSERT_EQ(static_cast<int>(d5.size()), plan->Samples().size());
    EXPECT_DOUBLE_EQ(d5.front(), 0.0);
    EXPECT_NEAR(d5.back(), 0.1 * kMm, 1e-12);
  }
  EXPECT_LE(refused, 1) << "of 10 eyes";
}

INSTANTIATE_TEST_SUITE_P(Shards, SubretinalOnSeededEyes, testing::Range(0, 5));

// A robot whose insertion stops at 15 mm cannot reach the fundus from the pars plana: the dry
// run ends before any planning, saying by how much.
TEST(Subretinal, AnUnreachableTargetEndsWithItsReason) {
  const std::filesystem::path dir = PosteriorEye(3, "unreachable");
  std::ifstream in(test::Iriss2RobotFile());
  std::stringstream text;
  text << in.rdbuf();
  const std::string shorter =
      std::regex_replace(text.str(), std::regex(R"(\n    max: 25 mm)"), "\n    max: 15 mm");
  ASSERT_NE(shorter, text.str());
  std::ofstream(dir / "short.yaml") << shorter;
  const TaskSpec task =
      Task(TaskText(dir / "eye", dir / "short.yaml", 180.0, 3.5, 0.0, 0.0, "20 um/s"), "short");
  const std::unique_ptr<ProcedurePlan> plan = PlanProcedure(task);
  EXPECT_EQ(plan->status, ProcedureStatus::kUnreachable);
  EXPECT_TRUE(std::regex_search(
      plan->message,
      std::regex(R"(2 of 2 targets out of reach; the worst [0-9.]+ mm beyond the tip's reach)")))
      << plan->message;
  EXPECT_TRUE(plan->phases.empty());
}

// With a calibration file the arm is where the calibration says: here a robot with seeded link
// and tool errors (the docking at the incision exact), whose calibrated tool lines do not all
// pass through one point. The stage is planned too and keeps the RCM error within its bound;
// every phase is valid and the criteria hold.
TEST(Subretinal, PlansWithACalibratedArmAndTheStage) {
  const std::filesystem::path dir = PosteriorEye(5, "calibrated");
  const std::string text =
      TaskText(dir / "eye", test::Iriss2RobotFile(), 180.0, 3.5, 0.3, -0.2, "0.1 mm/s");
  const std::unique_ptr<ProcedurePlan> nominal = PlanProcedure(Task(text, "nominal"));
  ASSERT_EQ(nominal->status, ProcedureStatus::kPlanned) << nominal->message;
  // The true robot: the nominal docking with assembly errors in its links and tool, not in its
  // placement.
  SimulationOptions so;
  so.seed = 11;
  so.calibration_poses = so.validation_poses = 0;
  so.errors.ct_position = 0.0;
  so.errors.ct_angle = 0.0;
  Calibration truth = SimulateMeasurements(nominal->robot, nominal->arm->calibration(), so).truth;
  truth.mode = "ct+fk";  // as a calibration that found it exactly
  SaveCalibration(truth, dir / "calibration.yaml");
  const std::string calibrated =
      std::regex_replace(text, std::regex("calibration: nominal"),
                         "calibration: " + (dir / "calibration.yaml").string());
  const std::unique_ptr<ProcedurePlan> plan = PlanProcedure(Task(calibrated, "calibrated"));
  ASSERT_EQ(plan->status, ProcedureStatus::kPlanned) << plan->message;
  EXPECT_TRUE(plan->stage_dofs);
  for (const ProcedurePhase& phase : plan->phases) {
    ASSERT_TRUE(phase.plan.ok()) << phase.name;
    EXPECT_EQ(phase.problem->dofs(), kArmDofs + kStageDofs);
    for (const MotionSegment& s : phase.plan.segments) {
      EXPECT_TRUE(s.validation.valid) << phase.name << "/" << s.name;
      EXPECT_LE(s.validation.max_rcm_error, 0.1 * kMm);
    }
  }
  ASSERT_TRUE(plan->subretinal_criteria.has_value());
  EXPECT_TRUE(plan->subretinal_criteria->Met());

  // Executed on the simulated robot, the stage docked where the plan begins and moved as it
  // plans: completed, the tip within its bound, every measured sample's tool line within the
  // RCM bound of the incision (the calibrated model, the stage as read).
  const ExecutionPlan execution = ExecutionPlanOf(*plan);
  ASSERT_EQ(execution.samples.q.rows(), kArmDofs + kStageDofs);
  SimulatedArmOptions ao;
  for (int d = 0; d < kArmDofs; ++d) {
    ao.initial_position[static_cast<std::size_t>(d)] = execution.samples.q(d, 0);
  }
  ao.initial_position[kDriveD5] = execution.d5.front() / kDefaultD5Lead;
  SimulatedArm drives(plan->robot, ao);
  SimulatedStageOptions so_stage;
  so_stage.initial = execution.stage_reading;
  SimulatedStage stage(plan->arm->arm().stage, so_stage);
  ExecutorOptions eo;
  eo.realtime = false;
  Executor executor(plan->robot, *plan->arm, &drives, &stage, eo);
  const std::filesystem::path record = dir / "run.sqlite";
  std::filesystem::remove(record);
  RunRecorder recorder(record, RunInfo{});
  const ExecutionResult r = executor.Run(execution, &recorder);
  recorder.Finish(r.completed ? "completed" : "aborted", r.reason);
  ASSERT_TRUE(r.completed) << r.reason;
  EXPECT_LE(r.max_tip_tracking_error, 50e-6);
  const std::vector<RecordSample> rows = ReadRecordSamples(record);
  double worst = 0.0;
  for (std::size_t k = 0; k < rows.size(); k += 7) {
    const JointVector q(rows[k].measured[0], rows[k].measured[1], rows[k].measured[2],
                        rows[k].measured[3]);
    const Eigen::Vector3d stage_read(rows[k].measured[5], rows[k].measured[6], rows[k].measured[7]);
    worst = std::max(worst, plan->arm->RcmError(q, stage_read, plan->p_M_incision));
  }
  // The plan's bound, and the encoders' rounding at the RCM's lever (a count of θ1 or θ2 over
  // the shaft's few millimetres beyond the incision is well under a micrometre).
  EXPECT_LE(worst, plan->task.planner.rcm_bound + 2e-6);
  RecordProperty("worst_rcm_error_um", std::to_string(worst * 1e6));
}

// A lens extraction task on `eye`: layers 0.5 mm, tracks 1 mm, 25 mL/min while sweeping.
std::string LensTaskText(const std::filesystem::path& eye, double azimuth_deg,
                         double from_limbus_mm, double capsulorhexis_mm,
                         const std::string& pattern) {
  const std::filesystem::path data = test::DataDir();
  return fmt::format(R"(procedure: lens_extraction
eye: {}
robot: {}
arm: left
calibration: nominal
tool: {}
incision: {{site: limbus, azimuth: {} deg, from_limbus: {} mm}}
margins: {{capsule: 0.2 mm, iris: 0.2 mm, cornea: 0.2 mm}}
speeds: {{approach: 1 mm/s, work: 0.5 mm/s, retract: 1 mm/s}}
lens_extraction:
  capsulorhexis_radius: {} mm
  pattern: {}
  layer_thickness: 0.5 mm
  track_spacing: 1 mm
  aspiration: {{idle: 0 mL/min, sweep: 25 mL/min}}
)",
                     eye.string(), test::Iriss2RobotFile().string(),
                     (data / "tools" / "ia_handpiece.yaml").string(), azimuth_deg, from_limbus_mm,
                     capsulorhexis_mm, pattern);
}

// A deep synthetic anterior eye (13.5 mm, so that the lens' back is seen; a 14 mm field, so
// that the limbus is), with no instrument.
Phantom DeepAnteriorPhantom(std::uint64_t seed, const Eigen::Vector3i& size) {
  PhantomOptions po;
  po.kind = EyeKind::kAnterior;
  po.seed = seed;
  po.size = {size.x(), size.y(), size.z()};
  po.field_of_view = Eigen::Vector3d(14 * kMm, 14 * kMm, 13.5 * kMm);
  return MakePhantom(po);
}

// What every planned lens extraction must show: every phase (insert, each layer, retract)
// planned and valid at 1 kHz within its tip speed, the layers with the sweep's aspiration and
// the others idle; the criteria (the planned tip sweeps ≥ 95 % of the lens the tool can reach,
// and keeps the margin from the fitted capsule); and against the phantom's truth, every sampled
// tip of the layers lies at least the margin and the tip's radius above the true lens back (a
// vertical distance, never less than the true one; less the fit's 10 µm) and outside the true
// iris.
void ExpectAPlannedSweep(const ProcedurePlan& plan, const Phantom& phantom) {
  ASSERT_TRUE(plan.lens.has_value());
  const ProcedurePlan::LensGeometry& lens = *plan.lens;
  ASSERT_GE(plan.phases.size(), 3u);
  EXPECT_EQ(plan.phases.front().name, "insert");
  EXPECT_EQ(plan.phases.back().name, "retract");
  const double sweep_rate = 25.0 / 6e7;  // 25 mL/min in m³/s
  for (const ProcedurePhase& phase : plan.phases) {
    ASSERT_TRUE(phase.plan.ok()) << phase.name << ": " << phase.plan.message;
    for (const MotionSegment& s : phase.plan.segments) {
      EXPECT_TRUE(s.validation.valid) << phase.name << "/" << s.name;
      EXPECT_LE(s.validation.max_rcm_error, plan.task.planner.rcm_bound);
    }
    EXPECT_LE(phase.tip_speed, phase.max_tip_speed * (1 + 1e-3)) << phase.name;
    const bool layer = phase.name.rfind("layer_", 0) == 0;
    EXPECT_NEAR(phase.aspiration, layer ? sweep_rate : 0.0, 1e-15) << phase.name;
  }
  EXPECT_GE(lens.swept.fraction(), 0.95);
  EXPECT_GT(lens.reachable_fraction(), 0.0);
  EXPECT_LE(lens.reachable_fraction(), 1.0);
  EXPECT_GE(lens.capsule_clearance, lens.capsule_margin);
  int checked = 0;
  const PlanningProblem& problem = *plan.FirstProblem();
  for (const ProcedurePhase& phase : plan.phases) {
    if (phase.name.rfind("layer_", 0) != 0) continue;
    for (const MotionSegment& s : phase.plan.segments) {
      for (int k = 0; k < s.samples.size(); k += 50) {
        const Eigen::Vector3d tip = problem.ToolPose(s.samples.q.col(k)).translation();
        const double back = TrueDepth(phantom, "lens_posterior", tip.x(), tip.y());
        if (std::isfinite(back)) {
          EXPECT_GE(back - tip.z(), lens.capsule_margin + plan.tool.shaft_radius - 10 * kUm);
          ++checked;
        }
        const double front = TrueDepth(phantom, "iris_anterior", tip.x(), tip.y());
        const double rear = TrueDepth(phantom, "iris_posterior", tip.x(), tip.y());
        if (std::isfinite(front) && std::isfinite(rear)) {
          EXPECT_FALSE(tip.z() >= front && tip.z() <= rear) << "the tip inside the true iris";
        }
      }
    }
  }
  EXPECT_GT(checked, 10);
}

// Lens extraction on a deep synthetic anterior scan from a clear-corneal incision 1.5 mm inside
// the limbus:
// - the posterior capsule is fitted: the phantom's true lens back lies on the fitted sphere
//   within 10 µm RMS;
// - the layout covers ≥ 95 % of the lens inside the capsulorhexis;
// - the planned sweep (ExpectAPlannedSweep).
// The I/A tool's sleeve over the iris leaves only part of a deep lens within reach from the
// limbus: the report says how much.
TEST(LensExtraction, PlansEveryPhaseAndSweepsTheLensTheToolCanReach) {
  const Phantom phantom = DeepAnteriorPhantom(3, {256, 64, 1024});
  const std::filesystem::path dir = test::TempDir("lens");
  WritePhantomEye(phantom, dir / "eye", "deep anterior eye");
  DryRunOptions options;
  options.build_octree = false;
  const std::unique_ptr<ProcedurePlan> plan =
      PlanProcedure(Task(LensTaskText(dir / "eye", 180.0, 1.5, 2.5, "spiral"), "lens"), options);
  ASSERT_TRUE(plan->lens.has_value());
  const ProcedurePlan::LensGeometry& lens = *plan->lens;
  ASSERT_TRUE(lens.capsule.ok) << lens.capsule.why;
  // The truth: the phantom's lens back within the capsulorhexis, against the fitted sphere.
  double sum2 = 0.0;
  int n = 0;
  for (double x = -2.0; x <= 2.0; x += 0.25) {
    for (double y = -2.0; y <= 2.0; y += 0.25) {
      const double px = lens.axis_M.x() + x * kMm, py = lens.axis_M.y() + y * kMm;
      if (std::hypot(x, y) > 2.4) continue;
      const double z = TrueDepth(phantom, "lens_posterior", px, py);
      if (!std::isfinite(z)) continue;
      const double e =
          (Eigen::Vector3d(px, py, z) - lens.capsule.centre_M).norm() - lens.capsule.radius;
      sum2 += e * e;
      ++n;
    }
  }
  ASSERT_GT(n, 100);
  EXPECT_LT(std::sqrt(sum2 / n), 10 * kUm);
  EXPECT_GE(lens.coverage.fraction(), 0.95);
  EXPECT_GT(lens.layers.size(), 5u);
  EXPECT_EQ(plan->reach.targets, lens.waypoints());
  ASSERT_EQ(plan->status, ProcedureStatus::kPlanned) << plan->message;
  ExpectAPlannedSweep(*plan, phantom);
  EXPECT_LT(lens.reachable_fraction(), 1.0);
}

// Seeded deep anterior eyes (128×32×768 over the same field), each with its own incision
// azimuth and distance inside the limbus (1.2–1.5 mm), capsulorhexis and pattern, until ten in
// each shard have planned (50 in all): every one plans (ExpectAPlannedSweep), or is refused for
// a reason the eye gives (from its incision the tool can take no point of the sweep, or the
// wound opens onto no free space), at most four in a shard.
class LensOnSeededEyes : public testing::TestWithParam<int> {};

TEST_P(LensOnSeededEyes, PlansValidSweepsThatMeetTheCriteria) {
  const int shard = GetParam();
  int refused = 0, planned = 0;
  for (int k = 0; planned < 10 && k < 14; ++k) {
    const std::uint64_t seed = 8000 + 20 * shard + k;
    SCOPED_TRACE(fmt::format("seed {}", seed));
    const Phantom phantom = DeepAnteriorPhantom(seed, {128, 32, 768});
    const std::filesystem::path eye = test::TempDir(fmt::format("lens_eye_{}", seed)) / "eye";
    WritePhantomEye(phantom, eye, "seeded deep anterior eye");
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> azimuth(0.0, 360.0), from_limbus(1.2, 1.5),
        rhexis(2.2, 2.8);
    const double a = azimuth(rng), f = from_limbus(rng), r = rhexis(rng);
    const TaskSpec task = Task(LensTaskText(eye, a, f, r, k % 2 == 0 ? "spiral" : "raster"),
                               fmt::format("lens_{}", seed));
    DryRunOptions options;
    options.build_octree = false;
    const std::unique_ptr<ProcedurePlan> plan = PlanProcedure(task, options);
    std::cout << fmt::format(
        "seed {}: {} ({:.1f} % of the lens within reach) {}\n", seed, ToString(plan->status),
        plan->lens ? 100.0 * plan->lens->reachable_fraction() : 0.0, plan->message);
    if (plan->status != ProcedureStatus::kPlanned) {
      // Refused, for a reason the eye gives: no waypoint within the tool's reach from this
      // incision (said before the phases are planned), or an incision that opens onto no free
      // space. Anything else fails; the dry run's files are kept for a person to look at.
      const std::filesystem::path out = eye.parent_path() / "plan";
      WriteProcedureFiles(*plan, out);
      const bool eye_reason = plan->status == ProcedureStatus::kUnreachable ||
                              plan->status == ProcedureStatus::kNoIncision;
      EXPECT_TRUE(eye_reason) << plan->message << " (files in " << out.string() << ")";
      ++refused;
      continue;
    }
    ExpectAPlannedSweep(*plan, phantom);
    ++planned;
  }
  // Ten planned eyes in each shard (50 in all), with at most four refused on the way.
  EXPECT_EQ(planned, 10);
  EXPECT_LE(refused, 4);
}

INSTANTIATE_TEST_SUITE_P(Shards, LensOnSeededEyes, testing::Range(0, 5));

}  // namespace
}  // namespace sclera
