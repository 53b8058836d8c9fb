#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <random>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "engine/planning/planning_problem.h"
#include "geometry/anatomy/anatomy_model.h"
#include "geometry/anatomy/collision.h"
#include "geometry/anatomy/tool_description.h"
#include "geometry/kinematics/calibrated_arm.h"
#include "geometry/robot/robot_description.h"

namespace sclera::test {

/// A post standing on the iris up to (nearly) the endothelium: an obstacle the tool must go
/// around. Centre (x, y) in M and radius [m].
struct Post {
  double x = 0.0, y = 0.0, radius = 0.0;
};

/// An analytic anterior segment, truth known by construction (all in M = the grid frame):
/// corneal dome (apex 0.6 mm deep, radius 7.8 mm, 0.55 mm thick), an iris plane sloping up to
/// the periphery with a pupil of 2.5 mm radius, the lens' anterior capsule in the pupil, posts
/// on the iris, over a 14 mm × 14 mm field at 50 µm, depth range 6 mm.
struct SceneOptions {
  std::vector<Post> posts;
  /// Incision on the cornea at this distance from the apex, on the −x side [m].
  double incision_radius = 5.0e-3;
  double shaft_radius = 0.15e-3;
  /// Margins [m]: cornea (endothelium), iris and posts, capsule, unknown.
  double cornea_margin = 0.1e-3, iris_margin = 0.1e-3, capsule_margin = 0.2e-3,
         unknown_margin = 0.05e-3;
  /// The posterior scene's retina (and choroid) margin [m].
  double retina_margin = 0.2e-3;
  /// When set, the arm's true geometry has assembly errors of the paper's scale (seeded) and
  /// the calibration is the truth: its tool lines miss the nominal RCM by tenths of a mm.
  std::optional<std::uint64_t> assembly_error_seed;
};

/// Everything a planning problem refers to, owned in one place.
struct PlanningScene {
  RobotDescription robot;
  Calibration calibration;
  std::unique_ptr<CalibratedArm> arm;
  std::unique_ptr<AnatomyModel> model;
  ToolDescription tool;
  std::unique_ptr<ToolCollisionChecker> checker;
  Eigen::Vector3d p_M_incision = Eigen::Vector3d::Zero();
  SceneOptions options;

  /// The cornea's depths at lateral (x, y) [m].
  [[nodiscard]] static double CorneaAnterior(double x, double y);
  [[nodiscard]] static double CorneaPosterior(double x, double y);
  [[nodiscard]] static double IrisAnterior(double x, double y);  ///< NaN in the pupil
  /// The posterior scene's ILM depth at lateral (x, y) [m].
  [[nodiscard]] static double PosteriorIlm(double x, double y);
  /// A problem in this scene from `start` to a tip goal.
  [[nodiscard]] PlanningProblem Problem(const Configuration& start, const Eigen::Vector3d& goal,
                                        double rcm_bound = 50e-6, bool stage_dofs = false) const;
};

/// Builds the scene (the anatomy without its occupancy tree: the planner needs distances only).
[[nodiscard]] std::unique_ptr<PlanningScene> MakeAnteriorScene(const SceneOptions& options = {});

/// A posterior segment, truth known by construction: the ILM a sphere of radius 11 mm (the
/// globe's inner wall), the retina 0.25 mm thick on it, the scan's window from the plane of a
/// pars plana ring of radius 10 mm (z = 0) down; beyond the ring the wall, unknown. The incision
/// mid-wall at the ring on the −x side, the tool at rest toward the posterior pole; the vitreous
/// is ~15 mm deep and 20 mm across, room for 20 mm moves. Grid 22 mm × 22 mm at 0.1 mm.
[[nodiscard]] std::unique_ptr<PlanningScene> MakePosteriorScene(const SceneOptions& options = {});

/// A configuration whose tip lies in the eye with every margin kept (the RCM bound of
/// `problem`), drawn uniformly over the joint limits with d3 in [d3_min, d3_max] (the anterior
/// chamber's default: 1–9 mm); the stage at the problem's start. Gives up (nullopt) after
/// `tries`.
[[nodiscard]] std::optional<Configuration> RandomValidConfiguration(const PlanningProblem& problem,
                                                                    std::mt19937_64& rng,
                                                                    int tries = 20000,
                                                                    double d3_min = 1e-3,
                                                                    double d3_max = 9e-3);

/// A tip `depth` under the iris' anterior surface that the arm reaches (found along its tool
/// lines by forward kinematics, so an IK solution exists by construction), or nullopt.
[[nodiscard]] std::optional<Eigen::Vector3d> TipInIris(const PlanningProblem& problem,
                                                       double depth);

/// The two farthest apart tips among `count` seeded valid configurations
/// (RandomValidConfiguration with d3 in [d3_min, d3_max]) and their distance [m].
struct LongMove {
  Configuration from, to;
  double tip_distance = 0.0;
};
[[nodiscard]] LongMove LongestMove(const PlanningProblem& problem, std::mt19937_64& rng, int count,
                                   double d3_min, double d3_max);

/// A configuration putting the tip on p_M that the continuous check can leave (IK, both θ2
/// branches), or nullopt.
[[nodiscard]] std::optional<Configuration> LeavableReaching(const PlanningScene& scene,
                                                            const Eigen::Vector3d& p_M);

/// A tip on the horizontal ray from the incision at `azimuth` (rad from +x), `reach` from it,
/// at the first depth from 2.6 mm to 3.45 mm (50 µm steps) a leavable configuration reaches.
[[nodiscard]] std::optional<Eigen::Vector3d> TipOnRay(const PlanningScene& scene, double azimuth,
                                                      double reach);

/// Two valid configurations with their tips beyond a post at (−1 mm, 0), on either side of the
/// line from the incision through it (tips at x = 0.3 mm, y = ±1…2 mm, 2.7–3.3 mm deep): the
/// straight motion between them sweeps the shaft through the post (its midpoint breaks a
/// clearance). Nullopt when the scene has no such pair.
[[nodiscard]] std::optional<std::pair<Configuration, Configuration>> AcrossAPost(
    const PlanningScene& scene);

}  // namespace sclera::test
