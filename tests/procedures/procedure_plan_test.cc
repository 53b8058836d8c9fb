#include "engine/procedures/procedure_plan.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <functional>
#include <iostream>
#include <limits>
#include <numbers>
#include <random>
#include <regex>
#include <sstream>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "engine/planning/path_planner.h"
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
constexpr double kInf = std::numeric_limits<double>::infinity();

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

// Every shipped task (data/tasks/) dry-run as `sclera plan` runs it (LoadTaskFile, PlanProcedure,
// WriteProcedureFiles): its trajectory file has one row per millisecond, every step exactly 1 ms
// to the file's printed precision (the times printed to the microsecond), across the joins of
// its phases and segments too.
TEST(ShippedTasks, WriteOneRowPerMillisecond) {
  std::vector<std::filesystem::path> tasks;
  for (const auto& entry : std::filesystem::directory_iterator(test::DataDir() / "tasks")) {
    if (entry.path().extension() == ".yaml") tasks.push_back(entry.path());
  }
  std::sort(tasks.begin(), tasks.end());
  ASSERT_GE(tasks.size(), 2u);
  for (const std::filesystem::path& file : tasks) {
    SCOPED_TRACE(file.filename().string());
    const TaskSpec task = LoadTaskFile(file, PlannerNames());
    DryRunOptions options;
    options.build_octree = false;
    const std::unique_ptr<ProcedurePlan> plan = PlanProcedure(task, options);
    ASSERT_EQ(plan->status, ProcedureStatus::kPlanned) << plan->message;
    const std::filesystem::path dir = test::TempDir("shipped_" + file.stem().string());
    WriteProcedureFiles(*plan, dir);
    std::string header;
    const std::vector<std::vector<double>> rows = test::ReadCsv(dir / "trajectory.csv", &header);
    ASSERT_GT(rows.size(), 1000u);
    EXPECT_EQ(rows.front()[0], 0.0);
    int off_grid = 0;
    for (std::size_t k = 1; k < rows.size(); ++k) {
      const double step = rows[k][0] - rows[k - 1][0];
      if (std::abs(step - 1e-3) > 0.5e-6) {
        if (++off_grid <= 5) {
          ADD_FAILURE() << "row " << k << " (t = " << rows[k][0] << " s): a step of " << step * 1e6
                        << " us";
        }
      }
    }
    EXPECT_EQ(off_grid, 0) << "steps off the 1 ms grid of " << rows.size() - 1;
    EXPECT_NEAR(rows.back()[0], 1e-3 * static_cast<double>(rows.size() - 1), 0.5e-6);
  }
}

// The least distance between a tool's end face (the disc of radius r about `tip`, normal to
// `axis`) and a height field z = f(x, y) of its frame, from the side where z < f (or z > f with
// `below`), by brute force: the disc's points on rings and the surface's on a lattice, 1 µm
// apart, every pair; then 0.1 µm apart about the nearest pair. Through the surface: minus how far
// (along z) the face reaches past it. +∞ where f is undefined under the face.
double BruteForceClearance(const std::function<double(double, double)>& f,
                           const Eigen::Vector3d& tip, const Eigen::Vector3d& axis, double r,
                           bool below) {
  const double sign = below ? -1.0 : 1.0;
  const Eigen::Vector3d n = axis.normalized();
  const Eigen::Vector3d e1 = Eigen::Vector3d::UnitX().cross(n).normalized(), e2 = n.cross(e1);
  const auto disc = [&](double step, const Eigen::Vector3d& about, double within) {
    std::vector<Eigen::Vector3d> points;
    const Eigen::Vector2d a((about - tip).dot(e1), (about - tip).dot(e2));
    for (double u = a.x() - within; u <= a.x() + within; u += step) {
      for (double v = a.y() - within; v <= a.y() + within; v += step) {
        if (std::hypot(u, v) <= r) points.push_back(tip + u * e1 + v * e2);
      }
    }
    for (int k = 0; k < 720; ++k) {  // the rim
      const Eigen::Vector3d p =
          tip + r * (std::cos(k * M_PI / 360) * e1 + std::sin(k * M_PI / 360) * e2);
      if ((p - about).norm() <= within * std::sqrt(2.0)) points.push_back(p);
    }
    return points;
  };
  const std::vector<Eigen::Vector3d> face = disc(1e-6, tip, r);
  double gap = kInf;
  for (const Eigen::Vector3d& p : face) {
    const double z = f(p.x(), p.y());
    if (std::isfinite(z)) gap = std::min(gap, sign * (z - p.z()));
  }
  if (!std::isfinite(gap) || gap <= 0.0) return gap;
  const auto surface = [&](double step, double x0, double x1, double y0, double y1) {
    std::vector<Eigen::Vector3d> points;
    for (double x = x0; x <= x1; x += step) {
      for (double y = y0; y <= y1; y += step) {
        const double z = f(x, y);
        if (std::isfinite(z)) points.push_back(Eigen::Vector3d(x, y, z));
      }
    }
    return points;
  };
  const double reach = r + gap + 1e-6;
  double best = gap;
  Eigen::Vector3d best_face = tip, best_surface = tip;
  const auto pairs = [&](const std::vector<Eigen::Vector3d>& a,
                         const std::vector<Eigen::Vector3d>& b) {
    for (const Eigen::Vector3d& p : a) {
      for (const Eigen::Vector3d& q : b) {
        const double d = (p - q).squaredNorm();
        if (d < best * best) {
          best = std::sqrt(d);
          best_face = p;
          best_surface = q;
        }
      }
    }
  };
  pairs(face, surface(1e-6, tip.x() - reach, tip.x() + reach, tip.y() - reach, tip.y() + reach));
  const Eigen::Vector3d s0 = best_surface, f0 = best_face;
  pairs(disc(0.1e-6, f0, 2e-6),
        surface(0.1e-6, s0.x() - 2e-6, s0.x() + 2e-6, s0.y() - 2e-6, s0.y() + 2e-6));
  return best;
}

// A scan's segmented surface as a height field of its grid frame A: bilinear where all four
// nodes of the square hold it.
std::function<double(double, double)> ScanSurface(const GeometricScan& scan,
                                                  const std::string& label) {
  const GeometricSurface* s = scan.Find(label);
  const LateralGrid grid = scan.grid;
  const std::vector<float> z = s != nullptr ? s->z : std::vector<float>{};
  return [grid, z](double x, double y) {
    if (z.empty()) return kInf;
    const double fx = (x - grid.x0) / grid.dx, fy = (y - grid.y0) / grid.dy;
    const auto i = static_cast<std::int64_t>(std::floor(fx));
    const auto j = static_cast<std::int64_t>(std::floor(fy));
    if (i < 0 || j < 0 || i + 1 >= grid.nx || j + 1 >= grid.ny) return kInf;
    const double u = fx - i, v = fy - j;
    const auto at = [&](std::int64_t a, std::int64_t b) { return double{z[grid.Index(a, b)]}; };
    const double h = (1 - v) * ((1 - u) * at(i, j) + u * at(i + 1, j)) +
                     v * ((1 - u) * at(i, j + 1) + u * at(i + 1, j + 1));
    return std::isfinite(h) ? h : kInf;
  };
}

// Seeded synthetic posterior eyes at three pixel sizes, each dry-run and its files written: the
// report's final tip is the trajectory's (the CSV's row where the near field ends, the deepest
// insertion, its joints through the calibrated arm here), its end face's clearance to the scan's
// RPE is what a brute-force measurement of that tip finds on the scan's segmented surface, its
// depth error and `met` follow from it, and the phantom's true RPE lies where the report says
// within the segmentation's accuracy (two depth pixels), the face above it.
TEST(Subretinal, TheReportAgreesWithTheTrajectoryAndTheTruth) {
  struct Case {
    std::uint64_t seed;
    std::array<std::int64_t, 3> size;
  };
  const std::vector<Case> cases = {{7101, {128, 32, 384}}, {7102, {128, 32, 384}},
                                   {7103, {96, 24, 512}},  {7104, {96, 24, 512}},
                                   {7105, {160, 40, 320}}, {7106, {160, 40, 320}}};
  double worst_agreement = 0.0, least_truth = kInf, most_truth = -kInf;
  int compared = 0;
  for (const Case& c : cases) {
    SCOPED_TRACE(fmt::format("seed {}, {}x{}x{}", c.seed, c.size[0], c.size[1], c.size[2]));
    PhantomOptions po;
    po.kind = EyeKind::kPosterior;
    po.seed = c.seed;
    po.size = c.size;
    const Phantom phantom = MakePhantom(po);
    const std::filesystem::path dir = test::TempDir(fmt::format("agree_{}", c.seed));
    WritePhantomEye(phantom, dir / "eye", "seeded posterior eye");
    std::mt19937_64 rng(c.seed);
    std::uniform_real_distribution<double> azimuth(0.0, 360.0), from_limbus(3.0, 4.0),
        lateral(-1.0, 1.0);
    const double x = lateral(rng), y = lateral(rng);
    const TaskSpec task = Task(TaskText(dir / "eye", test::Iriss2RobotFile(), azimuth(rng),
                                        from_limbus(rng), x, y, "0.1 mm/s"),
                               fmt::format("agree_{}", c.seed));
    DryRunOptions options;
    options.build_octree = false;
    const std::unique_ptr<ProcedurePlan> plan = PlanProcedure(task, options);
    if (!plan->subretinal_criteria) {
      std::cout << "seed " << c.seed << " not planned: " << plan->message << "\n";
      continue;
    }
    WriteProcedureFiles(*plan, dir / "plan");
    std::ifstream report_file(dir / "plan" / "report.json");
    const nlohmann::json report = nlohmann::json::parse(report_file);
    const nlohmann::json& criteria = report["criteria"];
    std::string header;
    const std::vector<std::vector<double>> rows =
        test::ReadCsv(dir / "plan" / "trajectory.csv", &header);
    ASSERT_GT(rows.size(), 10u);
    // The near field ends at the deepest insertion (d3, column 3), and the tip stays there
    // while the plunger moves.
    std::size_t last = 0;
    for (std::size_t k = 1; k < rows.size(); ++k) {
      if (rows[k][3] > rows[last][3]) last = k;
    }
    ASSERT_LT(last + 1, rows.size());
    const std::vector<double>& row = rows[last];
    const JointVector q(row[1] * M_PI / 180, row[2] * M_PI / 180, row[3] * 1e-3,
                        row[4] * M_PI / 180);
    ASSERT_FALSE(plan->stage_dofs);  // no stage columns: the stage at home
    const RigidTransform X_MT = plan->arm->ToolPoseInM(q, plan->arm->stage_home());
    const Eigen::Vector3d tip = X_MT.translation(), axis = X_MT.rotation().col(2);
    // The report's tip and axis are this row's.
    const Eigen::Vector3d reported(criteria["tip_M_mm"][0].get<double>() * kMm,
                                   criteria["tip_M_mm"][1].get<double>() * kMm,
                                   criteria["tip_M_mm"][2].get<double>() * kMm);
    EXPECT_LT((reported - tip).norm(), 0.01 * kUm);
    // The file's own tool line (columns 6–8) is this tip to its printed precision.
    EXPECT_LT((Eigen::Vector3d(row[6], row[7], row[8]) * kMm - tip).norm(), 0.01 * kUm);
    EXPECT_NEAR(criteria["axis_M"][2].get<double>(), axis.z(), 1e-9);
    // The end face against the scan's RPE, measured here on its own.
    const double r = plan->tool.shaft_radius;
    const RigidTransform X_AM = plan->model->scan().X_MA.inverse();
    const double rpe = BruteForceClearance(ScanSurface(plan->model->scan(), "rpe"), X_AM * tip,
                                           X_AM.rotation() * axis, r, false);
    const double ilm = BruteForceClearance(ScanSurface(plan->model->scan(), "ilm"), X_AM * tip,
                                           X_AM.rotation() * axis, r, true);
    ASSERT_TRUE(std::isfinite(rpe) && std::isfinite(ilm));
    const double reported_rpe = criteria["end_face_rpe_clearance_um"].get<double>() * kUm;
    const double reported_ilm = criteria["end_face_ilm_clearance_um"].get<double>() * kUm;
    // The brute force overstates by at most its sampling (0.1 µm); the report's 0.05 µm.
    EXPECT_NEAR(reported_rpe, rpe, 0.3 * kUm);
    EXPECT_NEAR(reported_ilm, ilm, 0.3 * kUm);
    worst_agreement = std::max(worst_agreement, std::abs(reported_rpe - rpe));
    // The depth error and the verdict from that.
    const double asked = task.subretinal_injection->above_rpe;
    EXPECT_NEAR(criteria["depth_asked_um"].get<double>() * kUm, asked, 1e-12);
    EXPECT_NEAR(criteria["depth_error_um"].get<double>() * kUm, std::abs(rpe - asked), 0.3 * kUm);
    const bool met =
        std::abs(rpe - asked) <= 5 * kUm && rpe > 0.0 && ilm > 0.0 && plan->rpe_clearance > 0.0;
    if (std::abs(std::abs(rpe - asked) - 5 * kUm) > 0.3 * kUm) {
      EXPECT_EQ(criteria["met"].get<bool>(), met);
    }
    EXPECT_EQ(criteria["met"].get<bool>(), plan->status == ProcedureStatus::kPlanned);
    // The truth: the face's clearance to the phantom's true RPE (in M).
    const double truth = BruteForceClearance(
        [&](double px, double py) {
          const double z = TrueDepth(phantom, "rpe", px, py);
          return std::isfinite(z) ? z : kInf;
        },
        tip, axis, r, false);
    ASSERT_TRUE(std::isfinite(truth));
    const double pixel = 2.5 * kMm / static_cast<double>(c.size[2]);
    EXPECT_GT(truth, 0.0);
    EXPECT_NEAR(truth, reported_rpe, 2 * pixel);
    least_truth = std::min(least_truth, truth - reported_rpe);
    most_truth = std::max(most_truth, truth - reported_rpe);
    ++compared;
    std::cout << fmt::format(
        "seed {} ({}x{}x{}, {:.1f} um depth pixels): {} asked {:.1f} um, report {:.2f} um, "
        "measured here {:.2f} um, true RPE {:.2f} um, ILM {:.1f} um\n",
        c.seed, c.size[0], c.size[1], c.size[2], pixel * 1e6, std::string(ToString(plan->status)),
        asked * 1e6, reported_rpe * 1e6, rpe * 1e6, truth * 1e6, reported_ilm * 1e6);
  }
  EXPECT_GE(compared, 4);
  RecordProperty("worst_agreement_um", std::to_string(worst_agreement * 1e6));
  RecordProperty("true_minus_report_um",
                 fmt::format("[{:.2f}, {:.2f}]", least_truth * 1e6, most_truth * 1e6));
  std::cout << fmt::format("agreement within {:.2g} um; true RPE − report in [{:.2f}, {:.2f}] um\n",
                           worst_agreement * 1e6, least_truth * 1e6, most_truth * 1e6);
}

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
  // The criteria judge the trajectory's final tip — the written file's deepest row (where the
  // near field ends), its joints and stage through the calibrated arm here — which a calibrated
  // tool puts off the planned axis, and its end face's clearance is the scan's RPE's there.
  {
    WriteProcedureFiles(*plan, dir / "plan");
    std::string header;
    const std::vector<std::vector<double>> rows =
        test::ReadCsv(dir / "plan" / "trajectory.csv", &header);
    ASSERT_TRUE(header.find("stage_x_mm") != std::string::npos) << header;
    std::size_t last = 0;
    for (std::size_t k = 1; k < rows.size(); ++k) {
      if (rows[k][3] > rows[last][3]) last = k;
    }
    const std::vector<double>& row = rows[last];
    const RigidTransform X_MT = plan->arm->ToolPoseInM(
        JointVector(row[1] * M_PI / 180, row[2] * M_PI / 180, row[3] * 1e-3, row[4] * M_PI / 180),
        Eigen::Vector3d(row[6], row[7], row[8]) * kMm);
    const SubretinalCriteria& c = *plan->subretinal_criteria;
    EXPECT_LT((c.p_M_tip - X_MT.translation()).norm(), 0.01 * kUm);
    const double off_plan = (X_MT.translation() - plan->subretinal->p_M_final).norm();
    RecordProperty("final_tip_off_the_planned_point_um", std::to_string(off_plan * 1e6));
    const RigidTransform X_AM = plan->model->scan().X_MA.inverse();
    const double rpe = BruteForceClearance(
        ScanSurface(plan->model->scan(), "rpe"), X_AM * X_MT.translation(),
        X_AM.rotation() * X_MT.rotation().col(2), plan->tool.shaft_radius, false);
    EXPECT_NEAR(c.end_face_rpe.distance, rpe, 0.3 * kUm);
    EXPECT_NEAR(c.depth_error, std::abs(rpe - c.depth_asked), 0.3 * kUm);
    EXPECT_LE(std::abs(rpe - c.depth_asked), 5 * kUm);
  }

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
