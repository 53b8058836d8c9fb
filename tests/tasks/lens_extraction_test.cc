#include "tasks/lens_extraction.h"

#include <cmath>
#include <functional>
#include <numbers>
#include <random>
#include <regex>
#include <string>

#include <gtest/gtest.h>

#include "geometry/robot/robot_description.h"
#include "tests/support/synthetic_scan.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

constexpr double kMm = 1e-3, kUm = 1e-6;

// A lens: its anterior surface the shallower cap of a sphere of 10 mm, apex 3 mm deep; its
// posterior capsule the deeper cap of a sphere of 6 mm centred at `c`, over 7 mm × 7 mm at
// 50 µm. `hide(x, y)` hides the posterior capsule there; `noise` is added to it.
struct Lens {
  Eigen::Vector3d c{0.1 * kMm, -0.05 * kMm, 1.0 * kMm};
  double R = 6 * kMm;
  GeometricScan scan;
  Lens(const std::function<bool(double, double)>& hide = nullptr, double noise = 0.0) {
    std::mt19937 rng(3);
    std::normal_distribution<double> n(0.0, noise);
    scan =
        test::MakeScan({{"lens_anterior",
                         [](double x, double y) {
                           return 3 * kMm + 10 * kMm - std::sqrt(100 * kMm * kMm - x * x - y * y);
                         }},
                        {"lens_posterior",
                         [&](double x, double y) {
                           const double r2 = (x - c.x()) * (x - c.x()) + (y - c.y()) * (y - c.y());
                           if ((hide && hide(x, y)) || r2 > R * R) return static_cast<double>(NAN);
                           return c.z() + std::sqrt(R * R - r2) + (noise > 0 ? n(rng) : 0.0);
                         }}},
                       LateralGrid{141, 141, -3.5 * kMm, -3.5 * kMm, 50 * kUm, 50 * kUm}, 9 * kMm);
  }
};

TEST(LensExtraction, TheCapsuleFitRecoversASphereAlsoWhereItIsHidden) {
  for (const bool hidden : {false, true}) {
    const Lens lens(
        hidden ? std::function<bool(double, double)>([](double x, double) { return x > 0.5 * kMm; })
               : nullptr);
    const CapsuleFit fit = FitPosteriorCapsule(lens.scan, Eigen::Vector2d::Zero(), 2.5 * kMm);
    ASSERT_TRUE(fit.ok) << fit.why;
    // Depths stored as floats (0.5 nm at 7 mm).
    EXPECT_NEAR(fit.radius, lens.R, 0.1 * kUm) << hidden;
    EXPECT_NEAR((fit.centre_M - lens.c).norm(), 0.0, 0.1 * kUm) << hidden;
    EXPECT_LT(fit.rms_residual, 0.01 * kUm);
    // Where the capsule is hidden, the fit stands in for it.
    const double x = 1.5 * kMm, y = 0.3 * kMm;
    EXPECT_NEAR(fit.Depth(x, y),
                lens.c.z() + std::sqrt(lens.R * lens.R - std::pow(x - lens.c.x(), 2) -
                                       std::pow(y - lens.c.y(), 2)),
                0.1 * kUm);
  }
}

TEST(LensExtraction, TheCapsuleFitsResidualIsTheSegmentationsNoise) {
  const Lens lens(nullptr, 5 * kUm);
  const CapsuleFit fit = FitPosteriorCapsule(lens.scan, Eigen::Vector2d::Zero(), 2.5 * kMm);
  ASSERT_TRUE(fit.ok) << fit.why;
  // The residual is the noise along the normal (the normal is within 25° of z here).
  EXPECT_NEAR(fit.rms_residual, 5 * kUm, 0.6 * kUm);
  EXPECT_NEAR(fit.radius, lens.R, 5 * kUm);
}

TEST(LensExtraction, TooFewCapsuleSamplesSayHowMany) {
  const Lens lens([](double, double) { return true; });
  const CapsuleFit fit = FitPosteriorCapsule(lens.scan, Eigen::Vector2d::Zero(), 2.5 * kMm);
  EXPECT_FALSE(fit.ok);
  EXPECT_TRUE(std::regex_search(fit.why, std::regex(R"(only 0 posterior capsule samples)")))
      << fit.why;
}

// The sweep of the tests: a 2.5 mm capsulorhexis, 0.25 mm layers, 0.3 mm tracks.
LensExtractionSpec Sweep(SweepPattern pattern) {
  LensExtractionSpec spec;
  spec.capsulorhexis_radius = 2.5 * kMm;
  spec.pattern = pattern;
  spec.layer_thickness = 0.25 * kMm;
  spec.track_spacing = 0.3 * kMm;
  return spec;
}

TEST(LensExtraction, TheSweepStaysInTheLensAndCoversEachLayer) {
  const Lens lens;
  const CapsuleFit fit = FitPosteriorCapsule(lens.scan, Eigen::Vector2d::Zero(), 2.5 * kMm);
  ASSERT_TRUE(fit.ok);
  for (const SweepPattern pattern : {SweepPattern::kSpiral, SweepPattern::kRaster}) {
    const LensExtractionSpec spec = Sweep(pattern);
    const double margin = 0.2 * kMm;
    const std::vector<SweepLayer> layers =
        PlanLensSweep(spec, lens.scan, fit, Eigen::Vector2d::Zero(), margin);
    // The lens on the axis: 3 mm (front) to 7 mm (back), less the margin: 15 layers of 0.25 mm.
    ASSERT_EQ(layers.size(), 15u);
    const auto front = [](double x, double y) {
      return 3 * kMm + 10 * kMm - std::sqrt(100 * kMm * kMm - x * x - y * y);
    };
    const auto back = [&](double x, double y) {
      return lens.c.z() +
             std::sqrt(lens.R * lens.R - std::pow(x - lens.c.x(), 2) - std::pow(y - lens.c.y(), 2));
    };
    for (std::size_t k = 0; k < layers.size(); ++k) {
      if (k > 0) {
        EXPECT_NEAR(layers[k].depth - layers[k - 1].depth, spec.layer_thickness, 1e-12);
      }
      for (const Eigen::Vector3d& p : layers[k].waypoints) {
        ASSERT_LE(p.head<2>().norm(), spec.capsulorhexis_radius + 1e-12);
        ASSERT_GE(p.z(), front(p.x(), p.y()) - 1e-9);
        ASSERT_LE(p.z(), back(p.x(), p.y()) - margin + 0.1 * kUm);
      }
      // Every point of the layer's region a track spacing inside its edge is within 0.75 of a
      // track spacing of a waypoint (spiral arms or rows h apart, waypoints h apart along them).
      const double z = layers[k].depth;
      for (double x = -2.5 * kMm; x <= 2.5 * kMm; x += 0.11 * kMm) {
        for (double y = -2.5 * kMm; y <= 2.5 * kMm; y += 0.13 * kMm) {
          const Eigen::Vector3d q(x, y, z);
          bool interior = std::hypot(x, y) <= spec.capsulorhexis_radius - spec.track_spacing;
          for (const double dx : {-1.0, 1.0}) {
            for (const double dy : {-1.0, 1.0}) {
              const double xe = x + dx * spec.track_spacing, ye = y + dy * spec.track_spacing;
              interior = interior && z >= front(xe, ye) && z <= back(xe, ye) - margin;
            }
          }
          if (!interior) continue;
          double nearest = INFINITY;
          for (const Eigen::Vector3d& p : layers[k].waypoints) {
            nearest = std::min(nearest, (p - q).norm());
          }
          ASSERT_LE(nearest, 0.75 * spec.track_spacing)
              << ToString(pattern) << " layer " << k << " at " << x / kMm << ", " << y / kMm;
        }
      }
    }
  }
}

TEST(LensExtraction, TheSweepCoversTheReachableLens) {
  const Lens lens;
  const CapsuleFit fit = FitPosteriorCapsule(lens.scan, Eigen::Vector2d::Zero(), 2.5 * kMm);
  ASSERT_TRUE(fit.ok);
  for (const SweepPattern pattern : {SweepPattern::kSpiral, SweepPattern::kRaster}) {
    const LensExtractionSpec spec = Sweep(pattern);
    std::vector<SweepLayer> layers =
        PlanLensSweep(spec, lens.scan, fit, Eigen::Vector2d::Zero(), 0.2 * kMm);
    const SweepCoverage all = MeasureSweepCoverage(spec, lens.scan, fit, Eigen::Vector2d::Zero(),
                                                   0.2 * kMm, layers, 0.1 * kMm);
    ASSERT_GT(all.samples, 10000);
    EXPECT_GE(all.fraction(), 0.95)
        << ToString(pattern) << ": " << all.swept << " of " << all.samples;
    RecordProperty(std::string(ToString(pattern)) + "_coverage", std::to_string(all.fraction()));
    // Without a middle layer the samples about it (a layer's thickness of a lens about 4 mm
    // thick) are not reached: the fraction falls by about a sixteenth.
    layers.erase(layers.begin() + 7);
    const SweepCoverage gap = MeasureSweepCoverage(spec, lens.scan, fit, Eigen::Vector2d::Zero(),
                                                   0.2 * kMm, layers, 0.1 * kMm);
    EXPECT_EQ(gap.samples, all.samples);
    EXPECT_LT(gap.fraction(), all.fraction() - 0.03) << ToString(pattern);
  }
}

TEST(LensExtraction, ThePortFacesAwayFromThePosteriorCapsule) {
  const RobotDescription robot = LoadRobotDescription(test::Iriss2RobotFile());
  const CalibratedArm arm(robot, Calibration::Nominal(robot, "left"));
  const Eigen::Vector3d port_T = Eigen::Vector3d(1.0, 0.3, 0.2).normalized();
  const Eigen::Vector3d away = -Eigen::Vector3d::UnitZ();
  std::mt19937 rng(9);
  const JointVector lo = robot.lower_limits(), hi = robot.upper_limits();
  for (int k = 0; k < 20; ++k) {
    JointVector q;
    for (int j = 0; j < 3; ++j) q(j) = std::uniform_real_distribution<double>(lo(j), hi(j))(rng);
    q(3) = std::uniform_real_distribution<double>(-6.0, 6.0)(rng);
    const double roll = PortFacingRoll(arm, q, arm.stage_home(), port_T, away);
    ASSERT_GE(roll, lo(3));
    ASSERT_LE(roll, hi(3));
    // No roll over a whole turn (every 0.5°) faces the port better.
    const auto facing = [&](double t) {
      JointVector x = q;
      x(3) = t;
      return (arm.ToolPoseInM(x, arm.stage_home()).rotation() * port_T).dot(away);
    };
    const double got = facing(roll);
    for (double t = -std::numbers::pi; t < std::numbers::pi; t += std::numbers::pi / 360) {
      ASSERT_LE(facing(t), got + 1e-12) << k;
    }
    // The turn of it nearest the current roll.
    EXPECT_LE(std::abs(roll - q(3)), std::numbers::pi + 1e-9) << k;
  }
}

}  // namespace
}  // namespace sclera
