#include "tests/support/planning_scenes.h"

#include <cmath>
#include <limits>

#include "geometry/calibration/calibrate.h"
#include "tests/support/test_data.h"

namespace sclera::test {
namespace {

constexpr double kMm = 1e-3;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr float kNaNf = std::numeric_limits<float>::quiet_NaN();
// The posterior scene's globe: the ILM a sphere of radius kR, the window's top (z = 0) the plane
// of the pars plana ring of radius kRing, so its centre lies √(kR² − kRing²) below that plane.
constexpr double kR = 11.0 * kMm, kRing = 10.0 * kMm;
double GlobeCentreDepth() { return std::sqrt(kR * kR - kRing * kRing); }

// The retina's thickness in the posterior scene.
constexpr double kRetinaThickness = 0.25 * kMm;

// Posts rise from the iris to this far below the endothelium (a slit of aqueous the model
// needs between two surfaces): for the tool, a wall.
constexpr double kPostGap = 0.02 * kMm;
// The iris' thickness under a post (the model's hidden-iris thickness elsewhere).
constexpr double kIrisThickness = 0.45 * kMm;

// A node is a post's when it lies within the post's radius less `inset`: the model's solid is
// the union of its nodes' squares, each within half a cell's diagonal of its node, so an inset
// of half the diagonal keeps the whole obstacle within the post's circle, its wall within a
// diagonal of the circle.
bool InPost(const std::vector<Post>& posts, double x, double y, double inset) {
  for (const Post& p : posts) {
    if (std::hypot(x - p.x, y - p.y) <= p.radius - inset) return true;
  }
  return false;
}

// The model's options for a scene: no occupancy tree (the planner needs distances only) and
// the scene's margins for every label either scene has.
AnatomyOptions SceneAnatomy(const SceneOptions& options) {
  AnatomyOptions anatomy;
  anatomy.build_octree = false;
  const auto set = [&](Tissue t, double margin) { anatomy.margins[static_cast<int>(t)] = margin; };
  set(Tissue::kCornea, options.cornea_margin);
  set(Tissue::kIris, options.iris_margin);
  set(Tissue::kCapsule, options.capsule_margin);
  set(Tissue::kLens, options.capsule_margin);
  set(Tissue::kRetina, options.retina_margin);
  set(Tissue::kChoroid, options.retina_margin);
  set(Tissue::kUnknown, options.unknown_margin);
  return anatomy;
}

// The arm docked with its RCM on the scene's incision and the tool at rest along u0 (z_B along
// u0): joint 1 turns about z_B over 70°, so the base is turned about u0 to centre those sectors
// on the eye's lateral extent. With SceneOptions::assembly_error_seed, the true arm has link
// errors of the paper's scale and the calibration is the truth.
void Dock(PlanningScene* scene, const Eigen::Vector3d& u0) {
  scene->robot = LoadRobotDescription(Iriss2RobotFile());
  const Eigen::Matrix3d R_align =
      Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), u0).toRotationMatrix();
  const Eigen::Matrix3d R_MB = Eigen::AngleAxisd(0.6, u0).toRotationMatrix() * R_align;
  Calibration nominal =
      Calibration::Nominal(scene->robot, "left", RigidTransform(R_MB, scene->p_M_incision));
  if (scene->options.assembly_error_seed) {
    SimulationOptions o;
    o.seed = *scene->options.assembly_error_seed;
    o.calibration_poses = 0;
    o.validation_poses = 0;
    // Link errors only: the CT (the docking) is where the incision is, by construction.
    o.errors.ct_position = 0.0;
    o.errors.ct_angle = 0.0;
    nominal = SimulateMeasurements(scene->robot, nominal, o).truth;
  }
  scene->calibration = nominal;
  scene->arm = std::make_unique<CalibratedArm>(scene->robot, scene->calibration);
}

// A straight shaft 30 mm long (the part outside the eye is in air) and the checker, with the
// incision's wound a port of `port_radius`.
void AddShaftAndPort(PlanningScene* scene, double port_radius) {
  ToolDescription& t = scene->tool;
  t.name = "shaft";
  t.shaft_radius = scene->options.shaft_radius;
  t.shaft_length = 30 * kMm;
  ToolPrimitive p;
  p.name = "shaft";
  p.shape = PrimitiveShape::kCylinder;
  p.from_T = Eigen::Vector3d(0, 0, -t.shaft_length);
  p.to_T = Eigen::Vector3d::Zero();
  p.radius = p.radius_to = scene->options.shaft_radius;
  t.parts.push_back(p);
  const IncisionPort port{scene->p_M_incision, port_radius, true};
  scene->checker = std::make_unique<ToolCollisionChecker>(*scene->model, scene->tool, port);
}

}  // namespace

double PlanningScene::CorneaAnterior(double x, double y) {
  const double r2 = x * x + y * y;
  return 0.6 * kMm + r2 / (2.0 * 7.8 * kMm);
}

double PlanningScene::CorneaPosterior(double x, double y) {
  return CorneaAnterior(x, y) + 0.55 * kMm;
}

double PlanningScene::IrisAnterior(double x, double y) {
  const double r = std::hypot(x, y);
  if (r < 2.5 * kMm) return kNaN;
  // 3.4 mm deep at the pupil's edge, rising 0.12 mm per mm toward the periphery: the chamber
  // narrows to a wedge near the incision.
  return 3.4 * kMm - 0.12 * (r - 2.5 * kMm);
}

PlanningProblem PlanningScene::Problem(const Configuration& start, const Eigen::Vector3d& goal,
                                       double rcm_bound, bool stage_dofs) const {
  GoalSpec g;
  g.p_M_tip = goal;
  Configuration s = start;
  if (stage_dofs && s.size() == kArmDofs) {
    s.conservativeResize(kArmDofs + kStageDofs);
    s.tail<kStageDofs>() = arm->stage_home();
  }
  return PlanningProblem(*arm, *checker, p_M_incision, rcm_bound, s, g, stage_dofs);
}

std::unique_ptr<PlanningScene> MakeAnteriorScene(const SceneOptions& options) {
  auto scene = std::make_unique<PlanningScene>();
  scene->options = options;

  // The incision: mid-thickness of the cornea at `incision_radius` on the −x side.
  const double xi = -options.incision_radius;
  scene->p_M_incision = Eigen::Vector3d(
      xi, 0.0,
      0.5 * (PlanningScene::CorneaAnterior(xi, 0) + PlanningScene::CorneaPosterior(xi, 0)));
  // The arm docked with its RCM on the incision and the tool at rest pointing into the eye,
  // toward the pupil and down.
  Dock(scene.get(), Eigen::Vector3d(1.0, 0.0, 0.15).normalized());

  // The anatomy, surfaces sampled on the grid.
  GeometricScan scan;
  scan.grid = LateralGrid{281, 281, -7.0 * kMm, -7.0 * kMm, 0.05 * kMm, 0.05 * kMm};
  scan.in_view.assign(scan.grid.size(), true);
  scan.bottom.assign(scan.grid.size(), static_cast<float>(6.0 * kMm));
  GeometricSurface ca{"cornea_anterior", std::vector<float>(scan.grid.size())};
  GeometricSurface cp{"cornea_posterior", std::vector<float>(scan.grid.size())};
  GeometricSurface ia{"iris_anterior", std::vector<float>(scan.grid.size())};
  // A post is iris down to the iris' own posterior surface: one solid obstacle.
  GeometricSurface ip{
      "iris_posterior",
      std::vector<float>(scan.grid.size(), std::numeric_limits<float>::quiet_NaN())};
  GeometricSurface la{"lens_anterior", std::vector<float>(scan.grid.size())};
  for (std::int64_t j = 0; j < scan.grid.ny; ++j) {
    for (std::int64_t i = 0; i < scan.grid.nx; ++i) {
      const double x = scan.grid.X(i), y = scan.grid.Y(j);
      const std::int64_t n = scan.grid.Index(i, j);
      ca.z[n] = static_cast<float>(PlanningScene::CorneaAnterior(x, y));
      cp.z[n] = static_cast<float>(PlanningScene::CorneaPosterior(x, y));
      double iris = PlanningScene::IrisAnterior(x, y);
      if (InPost(options.posts, x, y, 0.5 * std::hypot(scan.grid.dx, scan.grid.dy))) {
        const double floor = std::isfinite(iris) ? iris : 3.4 * kMm;
        ip.z[n] = static_cast<float>(floor + kIrisThickness);
        iris = PlanningScene::CorneaPosterior(x, y) + kPostGap;
      }
      ia.z[n] = static_cast<float>(iris);
      const double r2 = x * x + y * y;
      la.z[n] = std::isfinite(iris) ? std::numeric_limits<float>::quiet_NaN()
                                    : static_cast<float>(3.5 * kMm + r2 / (2.0 * 10.0 * kMm));
    }
  }
  scan.surfaces = {ca, cp, ia, ip, la};
  scene->model = std::make_unique<AnatomyModel>(scan, EyeKind::kAnterior, SceneAnatomy(options));

  // The port: the incision's wound through the cornea's thickness.
  AddShaftAndPort(scene.get(), 0.8 * kMm);
  return scene;
}

std::unique_ptr<PlanningScene> MakePosteriorScene(const SceneOptions& options) {
  auto scene = std::make_unique<PlanningScene>();
  scene->options = options;
  // The globe: the ILM a sphere of radius 11 mm about (0, 0, z_c), the window's top (z = 0) the
  // plane of the pars plana ring of radius 10 mm, so z_c = √(11² − 10²) mm. Within the ring the
  // scan sees the vitreous down to the retina; beyond it (the wall) is unknown.
  const double zc = GlobeCentreDepth();
  // The incision mid-wall at the ring, the tool at rest toward the posterior pole.
  scene->p_M_incision = Eigen::Vector3d(-kRing - 0.2 * kMm, 0.0, -0.2 * kMm);
  Dock(scene.get(), (Eigen::Vector3d(0.0, 0.0, zc + kR) - scene->p_M_incision).normalized());

  GeometricScan scan;
  scan.grid = LateralGrid{221, 221, -11.0 * kMm, -11.0 * kMm, 0.1 * kMm, 0.1 * kMm};
  scan.in_view.assign(scan.grid.size(), false);
  scan.bottom.assign(scan.grid.size(), std::numeric_limits<float>::quiet_NaN());
  GeometricSurface ilm{"ilm", std::vector<float>(scan.grid.size(), kNaNf)};
  GeometricSurface rpe{"rpe", std::vector<float>(scan.grid.size(), kNaNf)};
  for (std::int64_t j = 0; j < scan.grid.ny; ++j) {
    for (std::int64_t i = 0; i < scan.grid.nx; ++i) {
      const double x = scan.grid.X(i), y = scan.grid.Y(j);
      const std::int64_t n = scan.grid.Index(i, j);
      const double r = std::hypot(x, y);
      if (r > kRing) continue;
      const double z = PlanningScene::PosteriorIlm(x, y);
      scan.in_view[n] = true;
      ilm.z[n] = static_cast<float>(z);
      rpe.z[n] = static_cast<float>(z + kRetinaThickness);
      scan.bottom[n] = static_cast<float>(z + kRetinaThickness + 0.5 * kMm);
    }
  }
  scan.surfaces = {ilm, rpe};
  scene->model = std::make_unique<AnatomyModel>(scan, EyeKind::kPosterior, SceneAnatomy(options));
  // The port: the wound through the sclera's thickness at the pars plana.
  AddShaftAndPort(scene.get(), 0.8 * kMm);
  return scene;
}

double PlanningScene::PosteriorIlm(double x, double y) {
  const double zc = GlobeCentreDepth();
  return zc + std::sqrt(std::max(kR * kR - x * x - y * y, 0.0));
}

std::optional<Configuration> RandomValidConfiguration(const PlanningProblem& problem,
                                                      std::mt19937_64& rng, int tries,
                                                      double d3_min, double d3_max) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const DofLimits& l = problem.limits();
  for (int k = 0; k < tries; ++k) {
    Configuration x = problem.start();
    for (int i = 0; i < kArmDofs; ++i) {
      double lo = l.lower[i], hi = l.upper[i];
      if (i == kD3) lo = d3_min, hi = d3_max;
      if (i == kTheta4) lo = -M_PI, hi = M_PI;
      x[i] = lo + u(rng) * (hi - lo);
    }
    if (problem.IsValid(x)) return x;
  }
  return std::nullopt;
}

LongMove LongestMove(const PlanningProblem& problem, std::mt19937_64& rng, int count, double d3_min,
                     double d3_max) {
  std::vector<Configuration> valid;
  for (int k = 0; k < count; ++k) {
    if (auto x = RandomValidConfiguration(problem, rng, 20000, d3_min, d3_max)) valid.push_back(*x);
  }
  LongMove move;
  for (const Configuration& a : valid) {
    for (const Configuration& b : valid) {
      const double d =
          (problem.ToolPose(a).translation() - problem.ToolPose(b).translation()).norm();
      if (d > move.tip_distance) move = {a, b, d};
    }
  }
  return move;
}

std::optional<Eigen::Vector3d> TipInIris(const PlanningProblem& problem, double depth) {
  // θ1 and θ2 over their limits; along each tool line the first d3 (10 µm steps) whose tip is
  // `depth` under the iris' anterior surface, at least 0.3 mm outside the pupil's edge.
  const DofLimits& l = problem.limits();
  Configuration x = problem.start();
  constexpr int kSteps = 24;
  for (int a = 0; a <= kSteps; ++a) {
    for (int b = 0; b <= kSteps; ++b) {
      x[kTheta1] = l.lower[kTheta1] + (l.upper[kTheta1] - l.lower[kTheta1]) * a / kSteps;
      x[kTheta2] = l.lower[kTheta2] + (l.upper[kTheta2] - l.lower[kTheta2]) * b / kSteps;
      for (double d3 = 1e-3; d3 < 12e-3; d3 += 10e-6) {
        x[kD3] = d3;
        const Eigen::Vector3d p = problem.ToolPose(x).translation();
        const double iris = PlanningScene::IrisAnterior(p.x(), p.y());
        if (std::hypot(p.x(), p.y()) < 2.8e-3 || !std::isfinite(iris)) continue;
        if (p.z() < iris + depth) continue;
        // Only the tip in the iris: the same tool line 0.5 mm shallower keeps every margin.
        Configuration shallower = x;
        shallower[kD3] -= 0.5e-3;
        if (problem.IsValid(shallower)) return p;
        break;
      }
    }
  }
  return std::nullopt;
}

std::optional<Configuration> LeavableReaching(const PlanningScene& scene,
                                              const Eigen::Vector3d& p_M) {
  const PlanningProblem problem = scene.Problem(Configuration::Zero(4), p_M);
  for (const Configuration& x : problem.GoalConfigurations()) {
    if (problem.CheckMotion(x, x).valid) return x;
  }
  return std::nullopt;
}

std::optional<Eigen::Vector3d> TipOnRay(const PlanningScene& scene, double azimuth, double reach) {
  const Eigen::Vector3d& c = scene.p_M_incision;
  for (double z = 2.6 * kMm; z < 3.45 * kMm; z += 0.05 * kMm) {
    const Eigen::Vector3d p(c.x() + reach * std::cos(azimuth), c.y() + reach * std::sin(azimuth),
                            z);
    if (LeavableReaching(scene, p)) return p;
  }
  return std::nullopt;
}

std::optional<std::pair<Configuration, Configuration>> AcrossAPost(const PlanningScene& scene) {
  const PlanningProblem sampler = scene.Problem(Configuration::Zero(4), Eigen::Vector3d::Zero());
  for (double side = 1.0 * kMm; side <= 2.0 * kMm; side += 0.1 * kMm) {
    for (double z = 2.7 * kMm; z <= 3.3 * kMm; z += 0.1 * kMm) {
      const std::vector<Configuration> a =
          scene.Problem(Configuration::Zero(4), Eigen::Vector3d(0.3 * kMm, side, z))
              .GoalConfigurations();
      const std::vector<Configuration> b =
          scene.Problem(Configuration::Zero(4), Eigen::Vector3d(0.3 * kMm, -side, z))
              .GoalConfigurations();
      if (a.empty() || b.empty()) continue;
      if (sampler.Check(0.5 * (a.front() + b.front())) == PlanningProblem::Violation::kClearance) {
        return std::pair{a.front(), b.front()};
      }
    }
  }
  return std::nullopt;
}

}  // namespace sclera::test
