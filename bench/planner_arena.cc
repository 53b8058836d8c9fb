// OMPL benchmark logs (the format Planner Arena reads) comparing OMPL planners on the analytic
// anterior-segment scenes of the tests: a move around a post, and a move through a narrow gap
// between two posts. One log per scene in the given folder; turn them into a database with
// OMPL's ompl_benchmark_statistics.py and open it at plannerarena.org or a local Planner Arena.
//
//   build/bench/planner_arena OUT_DIR [RUNS]   (RUNS per planner, 20 by default)

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "engine/planning/path_planner.h"
#include "tests/support/planning_scenes.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3;

int Run(const std::filesystem::path& out, int runs) {
  std::filesystem::create_directories(out);
  struct Scene {
    std::string name;
    test::SceneOptions options;
    double from, to, reach;  // azimuths [rad] and reach [m] of the start's and goal's tips
  };
  std::vector<Scene> scenes(2);
  scenes[0] = {"post", {}, -0.36, 0.36, 4.3 * kMm};
  scenes[0].options.posts = {{-2.0 * kMm, 0.0, 0.4 * kMm}};
  // Two posts 2.5 mm in across the ray at 0.35 rad, 0.55 mm apart (the shaft and its margins
  // need 0.5 mm).
  {
    const double az = 0.35, gap = 0.55 * kMm, radius = 0.6 * kMm;
    const Eigen::Vector2d along(std::cos(az), std::sin(az)), across(-along.y(), along.x());
    const Eigen::Vector2d centre = Eigen::Vector2d(-5.0 * kMm, 0.0) + 2.5 * kMm * along;
    const Eigen::Vector2d p1 = centre + (0.5 * gap + radius) * across;
    const Eigen::Vector2d p2 = centre - (0.5 * gap + radius) * across;
    scenes[1] = {"gap", {}, az - 0.7, az, 4.0 * kMm};
    scenes[1].options.posts = {{p1.x(), p1.y(), radius}, {p2.x(), p2.y(), radius}};
  }
  for (const Scene& s : scenes) {
    const auto scene = test::MakeAnteriorScene(s.options);
    const std::optional<Eigen::Vector3d> a = test::TipOnRay(*scene, s.from, s.reach);
    const std::optional<Eigen::Vector3d> b = test::TipOnRay(*scene, s.to, s.reach);
    if (!a || !b) {
      std::fprintf(stderr, "planner_arena: no start or goal in the %s scene\n", s.name.c_str());
      return 1;
    }
    const PlanningProblem problem = scene->Problem(*test::LeavableReaching(*scene, *a), *b);
    PlannerBenchmarkOptions o;
    o.planners = {"RRTConnect", "KPIECE1", "BKPIECE1", "LazyPRM", "BiEST", "PRM"};
    o.runs = runs;
    o.time_budget = 1.0;
    o.experiment = "sclera anterior " + s.name;
    const std::filesystem::path log = out / ("anterior_" + s.name + ".log");
    std::fprintf(stderr, "planner_arena: %s scene, %zu planners x %d runs ...\n", s.name.c_str(),
                 o.planners.size(), runs);
    WriteOmplBenchmark(problem, o, log);
    std::printf("%s\n", log.string().c_str());
  }
  return 0;
}

}  // namespace
}  // namespace sclera

int main(int argc, char** argv) {
  if (argc < 2 || argc > 3) {
    std::fprintf(stderr, "usage: planner_arena OUT_DIR [RUNS]\n");
    return 2;
  }
  const int runs = argc == 3 ? std::atoi(argv[2]) : 20;
  if (runs < 1) {
    std::fprintf(stderr, "planner_arena: RUNS must be a positive integer, got '%s'\n", argv[2]);
    return 2;
  }
  try {
    return sclera::Run(argv[1], runs);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "planner_arena: %s\n", e.what());
    return 1;
  }
}
