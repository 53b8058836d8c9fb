#include "geometry/oct/tool_localization.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>
#include <regex>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "geometry/oct/eye_phantom.h"
#include "geometry/oct/recorded_eye.h"
#include "geometry/oct/volume_io.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

constexpr double kUm = 1e-6;
constexpr double kMm = 1e-3;
constexpr double kDeg = std::numbers::pi / 180.0;

// Unit vectors completing a to an orthonormal basis, the first one toward −z (the beam-facing
// side of a shaft along a, when a is not vertical).
void BeamFacingBasis(const Eigen::Vector3d& a, Eigen::Vector3d* up, Eigen::Vector3d* side) {
  *up = -Eigen::Vector3d::UnitZ() + a.z() * a;
  up->normalize();
  *side = a.cross(*up);
}

// Where the vertical ray through lateral (x, y) first meets a flat-ended cylinder (the phantom's
// tool: shaft behind the tip, end disk at the tip facing away from the beam). False if it misses.
bool TopHit(const PhantomTool& tool, double x, double y, Eigen::Vector3d* p) {
  const Eigen::Vector3d o(x, y, -1.0), d = Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d& a = tool.axis;
  const Eigen::Vector3d w = o - tool.tip, d_perp = d - d.dot(a) * a, w_perp = w - w.dot(a) * a;
  const double A = d_perp.squaredNorm(), B = 2 * d_perp.dot(w_perp),
               C = w_perp.squaredNorm() - tool.shaft_radius * tool.shaft_radius;
  const double disc = B * B - 4 * A * C;
  if (disc < 0) return false;
  *p = o + (-B - std::sqrt(disc)) / (2 * A) * d;
  return (*p - tool.tip).dot(a) <= 0.0;
}

// How far back from the tip the shaft stays in view: its beam-facing top below the top of the
// depth range and its centerline inside the lateral field of view [m].
double VisibleShaftLength(const PhantomTool& tool, const Eigen::Vector3d& fov) {
  double visible = 0.0;
  for (double s = 0.0; s < 20 * kMm; s += 5 * kUm) {
    const Eigen::Vector3d c = tool.tip - s * tool.axis;
    if (c.z() - tool.shaft_radius < 0.0 || std::abs(c.x()) > 0.5 * fov.x() ||
        std::abs(c.y()) > 0.5 * fov.y()) {
      break;
    }
    visible = s;
  }
  return visible;
}

double AngleBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

std::string Describe(const ToolLocalization& r) {
  return std::string(ToString(r.status)) + ": " + r.message;
}

// ---------------------------------------------------------------------------------------------
// The pieces, on data with analytic truth.

TEST(FitLineByPca, RecoversALineFromASymmetricCloud) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::Vector3d c(u(rng) * kMm, u(rng) * kMm, u(rng) * kMm);
    const Eigen::Vector3d d = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
    Eigen::Vector3d e1, e2;
    BeamFacingBasis(d, &e1, &e2);
    // 101 stations t_j = −1 … 1 mm along d, each with a pair of points ±δ across the line:
    // the centroid is c, the principal direction d, its variance Σ t²/n exactly.
    std::vector<Eigen::Vector3d> points;
    double sum_t2 = 0.0;
    for (int j = -50; j <= 50; ++j) {
      const double t = j * 0.02 * kMm;
      const Eigen::Vector3d offset = 20 * kUm * (j % 3 == 0 ? e1 : e2);
      points.push_back(c + t * d + offset);
      points.push_back(c + t * d - offset);
      sum_t2 += 2 * t * t;
    }
    const LineFit fit = FitLineByPca(points);
    EXPECT_LT((fit.p_M_centroid - c).norm(), 1e-15);
    EXPECT_LT(AngleBetween(fit.direction_M, d.dot(fit.direction_M) >= 0 ? d : Eigen::Vector3d(-d)),
              1e-12);
    EXPECT_NEAR(fit.variances[0], sum_t2 / static_cast<double>(points.size()), 1e-18);
    EXPECT_GT(fit.variances[0], 100 * fit.variances[1]);
  }
}

TEST(FitLineByPca, RejectsFewerThanTwoPoints) {
  EXPECT_THROW((void)FitLineByPca({Eigen::Vector3d::Zero()}), std::invalid_argument);
}

TEST(FitCylinderOfKnownRadius, RecoversTheCenterlineFromTheBeamFacingHalf) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int trial = 0; trial < 100; ++trial) {
    const double r = (0.1 + 0.2 * u(rng)) * kMm;
    const double heading = 2 * std::numbers::pi * u(rng), pitch = (10 + 50 * u(rng)) * kDeg;
    const Eigen::Vector3d a(std::cos(heading) * std::cos(pitch),
                            std::sin(heading) * std::cos(pitch), std::sin(pitch));
    const Eigen::Vector3d c(u(rng) * kMm, u(rng) * kMm, (1 + u(rng)) * kMm);
    Eigen::Vector3d up, side;
    BeamFacingBasis(a, &up, &side);
    // Points exactly on the half of the surface facing the beam (±80° about the top).
    std::vector<Eigen::Vector3d> points;
    for (int i = 0; i < 400; ++i) {
      const double s = (u(rng) - 0.5) * 1.5 * kMm, phi = (u(rng) - 0.5) * 160 * kDeg;
      points.push_back(c + s * a + r * (std::cos(phi) * up + std::sin(phi) * side));
    }
    // Start as LocalizeTool does: the PCA line moved by a fraction of r away from the beam.
    const LineFit pca = FitLineByPca(points);
    const Eigen::Vector3d down =
        (Eigen::Vector3d::UnitZ() - pca.direction_M.z() * pca.direction_M).normalized();
    const CylinderFit fit = FitCylinderOfKnownRadius(points, pca.p_M_centroid + 0.7 * r * down,
                                                     pca.direction_M, r, 100);
    ASSERT_TRUE(fit.converged) << "trial " << trial;
    const Eigen::Vector3d fitted = fit.z_M_axis.dot(a) >= 0 ? fit.z_M_axis : -fit.z_M_axis;
    EXPECT_LT(AngleBetween(fitted, a), 1e-9) << "trial " << trial;
    // The true centre lies on the fitted centerline.
    const Eigen::Vector3d w = c - fit.p_M_axis;
    EXPECT_LT((w - w.dot(fitted) * fitted).norm(), 1e-9 * kMm) << "trial " << trial;
    EXPECT_LT(fit.rms_residual, 1e-12 * kMm);
  }
}

TEST(FitCylinderOfKnownRadius, RejectsBadArguments) {
  const std::vector<Eigen::Vector3d> five(5, Eigen::Vector3d::Zero());
  EXPECT_THROW(
      (void)FitCylinderOfKnownRadius(five, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX(), 0.0),
      std::invalid_argument);
  EXPECT_THROW((void)FitCylinderOfKnownRadius({Eigen::Vector3d::Zero()}, Eigen::Vector3d::Zero(),
                                              Eigen::Vector3d::UnitX(), 1e-4),
               std::invalid_argument);
}

TEST(CumulativePercentageEnd, IsExactForEvenlySpacedCoordinates) {
  // n points at the middles of n equal cells ending at `end`: the mid-rank line reaches 100 %
  // exactly at the end, whatever the points beyond the window.
  for (const int n : {3, 10, 257}) {
    const double end = 0.37 * kMm, window = 0.15 * kMm, h = window / n;
    std::vector<double> s;
    for (int j = 0; j < n; ++j) s.push_back(end - window + (j + 0.5) * h);
    for (int j = 1; j < 200; ++j) s.push_back(end - window - j * h);  // the shaft behind
    std::shuffle(s.begin(), s.end(), std::mt19937_64(n));
    EXPECT_NEAR(CumulativePercentageEnd(s, window), end, 1e-12 * kMm) << n;
  }
}

TEST(CumulativePercentageEnd, FindsTheTipOfAFlatEndedCylinderSampledOnALateralGrid) {
  // The beam-facing surface of a flat-ended cylinder, one point per A-scan of a lateral grid
  // (as a scan samples it), within ±69° of the top: the rim projects onto the axis at the tip,
  // s = 0. The estimate is unbiased; its scatter comes from where the grid happens to fall on
  // the rim, a fraction of the grid spacing.
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  constexpr int kTrials = 400;
  double sum = 0.0, sum_sq = 0.0, spacing_sq = 0.0;
  for (int trial = 0; trial < kTrials; ++trial) {
    PhantomTool tool;
    tool.shaft_radius = (0.12 + 0.18 * u(rng)) * kMm;
    const double heading = 2 * std::numbers::pi * u(rng), pitch = (15 + 40 * u(rng)) * kDeg;
    tool.axis = {std::cos(heading) * std::cos(pitch), std::sin(heading) * std::cos(pitch),
                 std::sin(pitch)};
    tool.tip = {u(rng) * 50 * kUm, u(rng) * 50 * kUm, 1 * kMm};
    const double dx = (10 + 10 * u(rng)) * kUm, dy = (20 + 20 * u(rng)) * kUm;
    Eigen::Vector3d up, side;
    BeamFacingBasis(tool.axis, &up, &side);
    std::vector<double> s;
    for (double x = -0.6 * kMm; x <= 0.6 * kMm; x += dx) {
      for (double y = -0.6 * kMm; y <= 0.6 * kMm; y += dy) {
        Eigen::Vector3d p;
        if (!TopHit(tool, x, y, &p)) continue;
        const Eigen::Vector3d v = p - tool.tip;
        const Eigen::Vector3d radial = v - v.dot(tool.axis) * tool.axis;
        if (std::abs(std::atan2(radial.dot(side), radial.dot(up))) > 1.2) continue;
        s.push_back(v.dot(tool.axis));
      }
    }
    ASSERT_GT(s.size(), 100u);
    const double end = CumulativePercentageEnd(s, 0.15 * kMm);
    ASSERT_LT(std::abs(end), 0.5 * std::max(dx, dy)) << "trial " << trial;
    sum += end;
    sum_sq += end * end;
    spacing_sq += dx * dy;
  }
  const double mean = sum / kTrials, rms = std::sqrt(sum_sq / kTrials);
  const double spacing = std::sqrt(spacing_sq / kTrials);  // rms geometric-mean pixel
  std::printf(
      "[ info ] cumulative-percentage tip on exact grids: mean %.3f um, rms %.3f um "
      "(pixels ~%.0f um)\n",
      mean / kUm, rms / kUm, spacing / kUm);
  EXPECT_LT(std::abs(mean), 0.02 * spacing);  // unbiased to a few tenths of a µm
  EXPECT_LT(rms, 0.15 * spacing);
}

TEST(CumulativePercentageEnd, ZeroWeightsDropPointsAndBadArgumentsThrow) {
  std::vector<double> s, w;
  for (int j = 0; j < 100; ++j) {
    s.push_back((j + 0.5) * kUm);  // evenly spread over [0, 100 µm]
    w.push_back(1.0);
  }
  for (int j = 0; j < 10; ++j) {
    s.push_back((120 + j) * kUm);  // beyond the end, weightless
    w.push_back(0.0);
  }
  EXPECT_NEAR(CumulativePercentageEnd(s, 0.15 * kMm, w), 100 * kUm, 1e-12 * kMm);
  EXPECT_TRUE(std::isnan(CumulativePercentageEnd({1.0, 2.0}, 0.15 * kMm)));
  EXPECT_THROW((void)CumulativePercentageEnd(s, 0.0), std::invalid_argument);
  EXPECT_THROW((void)CumulativePercentageEnd(s, 1.0, {1.0}), std::invalid_argument);
  w[3] = -1.0;
  EXPECT_THROW((void)CumulativePercentageEnd(s, 1.0, w), std::invalid_argument);
}

TEST(OrientTowardTip, PointsAwayFromTheEndAtTheBoundary) {
  const Eigen::Vector3d a = Eigen::Vector3d(1, 2, 0.5).normalized();
  std::vector<Eigen::Vector3d> points;
  std::vector<bool> shaft_at_low_end;
  for (int j = 0; j <= 100; ++j) {
    points.push_back(j * 10 * kUm * a);
    shaft_at_low_end.push_back(j < 3);
  }
  EXPECT_EQ(OrientTowardTip(points, shaft_at_low_end, Eigen::Vector3d::Zero(), a), +1);
  EXPECT_EQ(OrientTowardTip(points, shaft_at_low_end, Eigen::Vector3d::Zero(), -a), -1);
  std::vector<bool> both = shaft_at_low_end;
  both.back() = true;
  EXPECT_EQ(OrientTowardTip(points, both, Eigen::Vector3d::Zero(), a), 0);
  EXPECT_EQ(
      OrientTowardTip(points, std::vector<bool>(points.size(), false), Eigen::Vector3d::Zero(), a),
      0);
}

// ---------------------------------------------------------------------------------------------
// LocalizeTool on synthetic scans.

TEST(LocalizeTool, RejectsInvalidOptionsNamingTheField) {
  Volume volume(VoxelType::kUInt8, {8, 8, 8}, Eigen::Vector3d::Zero(),
                Eigen::Matrix3d::Identity() * 10 * kUm);
  const auto expect_throw = [&](ToolLocalizationOptions options, const std::string& pattern) {
    try {
      (void)LocalizeTool(volume, options);
      ADD_FAILURE() << "no exception for " << pattern;
    } catch (const std::invalid_argument& e) {
      EXPECT_TRUE(std::regex_search(e.what(), std::regex(pattern))) << e.what();
    }
  };
  ToolLocalizationOptions options;
  expect_throw(options, "shaft_radius = 0, expected a positive radius");
  options.shaft_radius = -0.1 * kMm;
  expect_throw(options, "shaft_radius = -0.0001, expected");
  options.shaft_radius = 0.15 * kMm;
  options.tip_window = 0.0;
  expect_throw(options, "tip_window");
  options.tip_window = 0.15 * kMm;
  options.threshold_fraction = 1.5;
  expect_throw(options, "threshold_fraction = 1.5, expected a fraction in \\(0, 1\\)");
  options.threshold_fraction = 0.6;
  options.tip_margin = 0.2 * kMm;
  expect_throw(options, "tip_margin = 0.0002");
  options.tip_margin = 40 * kUm;
  options.min_points = 2;
  expect_throw(options, "min_points");
}

TEST(LocalizeTool, ReportsNoToolInScansWithoutOne) {
  for (const EyeKind kind : {EyeKind::kPosterior, EyeKind::kAnterior}) {
    for (std::uint64_t seed = 1; seed <= 4; ++seed) {
      PhantomOptions o;
      o.kind = kind;
      o.seed = seed;
      o.size = {96, 24, 384};
      o.field_of_view = kind == EyeKind::kPosterior ? Eigen::Vector3d(2, 1.2, 2.5) * kMm
                                                    : Eigen::Vector3d(3, 1.8, 5) * kMm;
      const Phantom phantom = MakePhantom(o);
      ToolLocalizationOptions options;
      options.shaft_radius = 0.15 * kMm;
      const ToolLocalization r = LocalizeTool(phantom.volume, options);
      EXPECT_NE(r.status, ToolLocalizationStatus::kOk)
          << ToString(kind) << " seed " << seed << ": " << Describe(r);
    }
  }
  // A blank volume has nothing bright at all.
  const Volume blank(VoxelType::kUInt8, {64, 16, 16}, Eigen::Vector3d::Zero(),
                     Eigen::Matrix3d::Identity() * 10 * kUm);
  ToolLocalizationOptions options;
  options.shaft_radius = 0.15 * kMm;
  const ToolLocalization r = LocalizeTool(blank, options);
  EXPECT_EQ(r.status, ToolLocalizationStatus::kNoTool) << Describe(r);
  EXPECT_FALSE(r.message.empty());
}

// A posterior scan of a tool placed by hand: tip in the middle, heading as given.
Phantom HandPlacedTool(double heading, bool depth_fastest) {
  PhantomOptions o;
  o.kind = EyeKind::kPosterior;
  o.seed = 21;
  o.size = {128, 48, 384};
  o.field_of_view = Eigen::Vector3d(2.0, 1.6, 2.5) * kMm;
  o.depth_fastest = depth_fastest;
  PhantomTool tool;
  tool.shaft_radius = 0.15 * kMm;
  const double pitch = 25 * kDeg;
  tool.axis = {std::cos(heading) * std::cos(pitch), std::sin(heading) * std::cos(pitch),
               std::sin(pitch)};
  tool.tip = {0.1 * kMm * std::cos(heading), 0.1 * kMm * std::sin(heading), 0.75 * kMm};
  o.tool = tool;
  return MakePhantom(o);
}

TEST(LocalizeTool, OrientsTheAxisFromTheShaftTowardTheTip) {
  for (int octant = 0; octant < 8; ++octant) {
    const Phantom phantom = HandPlacedTool(octant * 45 * kDeg + 10 * kDeg, octant % 2 == 0);
    ToolLocalizationOptions options;
    options.shaft_radius = phantom.tool->shaft_radius;
    const ToolLocalization r = LocalizeTool(phantom.volume, options);
    ASSERT_EQ(r.status, ToolLocalizationStatus::kOk) << "octant " << octant << ": " << Describe(r);
    EXPECT_GT(r.z_M_tool.dot(phantom.tool->axis), std::cos(1 * kDeg)) << "octant " << octant;
    EXPECT_LT((r.p_M_tip - phantom.tool->tip).norm(), 20 * kUm) << "octant " << octant;
  }
}

// The same scan with its axes stored in another order (slow lateral axis first, depth second,
// fast lateral axis last): the same voxels at the same places in M.
Volume Reordered(const Volume& v) {
  const int d = v.depth_axis();
  const auto lateral = v.lateral_axes();
  const std::array<int, 3> order = {lateral[1], d, lateral[0]};  // new axis i is old axis order[i]
  Eigen::Matrix3d directions;
  Volume::Sizes sizes;
  for (int i = 0; i < 3; ++i) {
    directions.col(i) = v.directions().col(order[i]);
    sizes[i] = v.size(order[i]);
  }
  Volume out(v.type(), sizes, v.origin(), directions);
  std::array<std::int64_t, 3> old{};
  for (std::int64_t i2 = 0; i2 < sizes[2]; ++i2) {
    for (std::int64_t i1 = 0; i1 < sizes[1]; ++i1) {
      for (std::int64_t i0 = 0; i0 < sizes[0]; ++i0) {
        old[order[0]] = i0;
        old[order[1]] = i1;
        old[order[2]] = i2;
        out.SetValue(out.Offset(i0, i1, i2), v.ValueAt(old[0], old[1], old[2]));
      }
    }
  }
  return out;
}

TEST(LocalizeTool, GivesTheSameResultWhateverTheAxisOrderAndVoxelType) {
  const Phantom phantom = HandPlacedTool(30 * kDeg, true);
  ToolLocalizationOptions options;
  options.shaft_radius = phantom.tool->shaft_radius;
  const ToolLocalization reference = LocalizeTool(phantom.volume, options);
  ASSERT_EQ(reference.status, ToolLocalizationStatus::kOk) << Describe(reference);
  const ToolLocalization reordered = LocalizeTool(Reordered(phantom.volume), options);
  ASSERT_EQ(reordered.status, ToolLocalizationStatus::kOk) << Describe(reordered);
  EXPECT_LT((reordered.p_M_tip - reference.p_M_tip).norm(), 1e-9 * kMm);
  EXPECT_LT(AngleBetween(reordered.z_M_tool, reference.z_M_tool), 1e-9);
  EXPECT_EQ(reordered.point_count, reference.point_count);

  // The same scan rendered as 16-bit and as float (dB) voxels.
  for (const VoxelType type : {VoxelType::kUInt16, VoxelType::kFloat32}) {
    PhantomOptions o = phantom.options;
    o.voxel_type = type;
    const Phantom other = MakePhantom(o);
    const ToolLocalization r = LocalizeTool(other.volume, options);
    ASSERT_EQ(r.status, ToolLocalizationStatus::kOk) << ToString(type) << ": " << Describe(r);
    EXPECT_LT((r.p_M_tip - phantom.tool->tip).norm(), 10 * kUm) << ToString(type);
    EXPECT_LT(AngleBetween(r.z_M_tool, phantom.tool->axis), 0.1 * kDeg) << ToString(type);
  }
}

bool IsPng(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  char signature[8] = {};
  in.read(signature, sizeof signature);
  return in && std::string(signature, 8) == std::string("\x89PNG\r\n\x1a\n", 8) &&
         std::filesystem::file_size(path) > 10'000;
}

TEST(WriteLocalizationPictures, WritesTheBScanAndTheEnFaceView) {
  const Phantom phantom = HandPlacedTool(30 * kDeg, false);
  ToolLocalizationOptions options;
  options.shaft_radius = phantom.tool->shaft_radius;
  const ToolLocalization found = LocalizeTool(phantom.volume, options);
  ASSERT_EQ(found.status, ToolLocalizationStatus::kOk) << Describe(found);
  const std::filesystem::path dir = test::TempDir("tool_localization_pictures") / "found";
  const std::vector<std::filesystem::path> pictures =
      WriteLocalizationPictures(phantom.volume, found, dir);
  ASSERT_EQ(pictures.size(), 2u);
  EXPECT_EQ(pictures[0], dir / "tool_b_scan.png");
  EXPECT_EQ(pictures[1], dir / "tool_en_face.png");
  EXPECT_TRUE(IsPng(pictures[0]));
  EXPECT_TRUE(IsPng(pictures[1]));

  // Without a tool there is still a picture, with the reason in its legend.
  ToolLocalization none;
  none.message = "no tool";
  const std::vector<std::filesystem::path> empty =
      WriteLocalizationPictures(phantom.volume, none, dir.parent_path() / "none");
  ASSERT_EQ(empty.size(), 2u);
  EXPECT_TRUE(IsPng(empty[0]));

  // A folder that cannot be made names itself in the error.
  std::ofstream(dir.parent_path() / "a_file") << "x";
  try {
    (void)WriteLocalizationPictures(phantom.volume, found, dir.parent_path() / "a_file" / "sub");
    ADD_FAILURE() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_TRUE(std::regex_search(e.what(), std::regex("a_file"))) << e.what();
  }
}

// ---------------------------------------------------------------------------------------------
// Accuracy against truth over seeded random tools (paper, Table "Error of the localization
// method": 15 µm and 0.035° rms repeatability on a real handpiece).

struct SweepScan {
  std::array<std::int64_t, 3> size;  // lateral x, lateral y, depth
  Eigen::Vector3d field_of_view;     // [m]
};

struct SweepResult {
  int volumes = 0, skipped = 0;
  double tip_rms = 0.0, tip_max = 0.0, axis_rms = 0.0, axis_max = 0.0;
};

// Localizes the tool in `count` scans of random tools whose shaft is in view over at least
// `min_visible` (truth by construction; the rest are counted as skipped, not scanned), cycling
// through `scans`.
SweepResult Sweep(EyeKind kind, bool depth_fastest, const std::vector<SweepScan>& scans, int count,
                  std::uint64_t first_seed, double min_visible) {
  SweepResult out;
  double tip_sq = 0.0, axis_sq = 0.0;
  for (std::uint64_t seed = first_seed; out.volumes < count; ++seed) {
    const SweepScan& scan = scans[static_cast<std::size_t>(out.volumes) % scans.size()];
    PhantomOptions o;
    o.kind = kind;
    o.seed = seed;
    o.random_tool = true;
    o.field_of_view = scan.field_of_view;
    o.depth_fastest = depth_fastest;
    // The tool (and anatomy) depend on the seed and field of view only: a 2×2×2 scan shows
    // where it is before the full one is rendered.
    o.size = {2, 2, 2};
    const PhantomTool tool = *MakePhantom(o).tool;
    if (VisibleShaftLength(tool, scan.field_of_view) < min_visible) {
      ++out.skipped;
      continue;
    }
    o.size = scan.size;
    const Phantom phantom = MakePhantom(o);
    EXPECT_LT((phantom.tool->tip - tool.tip).norm(), 1e-15);
    ToolLocalizationOptions options;
    options.shaft_radius = tool.shaft_radius;
    const ToolLocalization r = LocalizeTool(phantom.volume, options);
    ++out.volumes;
    if (r.status != ToolLocalizationStatus::kOk) {
      ADD_FAILURE() << ToString(kind) << " seed " << seed << ": " << Describe(r);
      continue;
    }
    const double tip = (r.p_M_tip - tool.tip).norm();
    const double axis = AngleBetween(r.z_M_tool, tool.axis);
    tip_sq += tip * tip;
    axis_sq += axis * axis;
    out.tip_max = std::max(out.tip_max, tip);
    out.axis_max = std::max(out.axis_max, axis);
  }
  out.tip_rms = std::sqrt(tip_sq / out.volumes);
  out.axis_rms = std::sqrt(axis_sq / out.volumes);
  std::printf(
      "[ info ] %s, depth %s: %d volumes (%d random tools with under %.1f mm of shaft in view "
      "skipped): tip rms %.2f um (max %.2f), axis rms %.4f deg (max %.4f)\n",
      std::string(ToString(kind)).c_str(), depth_fastest ? "fastest" : "last", out.volumes,
      out.skipped, min_visible / kMm, out.tip_rms / kUm, out.tip_max / kUm, out.axis_rms / kDeg,
      out.axis_max / kDeg);
  return out;
}

// Telesto-like volume scans of an instrument: 15–20 µm pixels along the fast lateral axis,
// 30–40 µm along the slow one, 6–10 µm along depth; a posterior depth range holding the retina,
// an anterior one holding cornea to lens.
const std::vector<SweepScan> kPosteriorScans = {
    {{128, 40, 384}, Eigen::Vector3d(2.0, 1.2, 2.5) * kMm},
    {{112, 48, 448}, Eigen::Vector3d(1.8, 1.4, 3.0) * kMm},
};
const std::vector<SweepScan> kAnteriorScans = {
    {{160, 48, 512}, Eigen::Vector3d(3.0, 1.8, 5.0) * kMm},
    {{128, 48, 512}, Eigen::Vector3d(2.4, 1.8, 5.0) * kMm},
};
constexpr double kMinVisible = 0.5 * kMm;
constexpr double kTipRms = 10 * kUm;
constexpr double kAxisRms = 0.05 * kDeg;

TEST(LocalizeToolAccuracy, PosteriorDepthFastest) {
  const SweepResult r = Sweep(EyeKind::kPosterior, true, kPosteriorScans, 25, 1000, kMinVisible);
  EXPECT_LE(r.tip_rms, kTipRms);
  EXPECT_LE(r.axis_rms, kAxisRms);
}

TEST(LocalizeToolAccuracy, PosteriorDepthLast) {
  const SweepResult r = Sweep(EyeKind::kPosterior, false, kPosteriorScans, 25, 2000, kMinVisible);
  EXPECT_LE(r.tip_rms, kTipRms);
  EXPECT_LE(r.axis_rms, kAxisRms);
}

TEST(LocalizeToolAccuracy, AnteriorDepthFastest) {
  const SweepResult r = Sweep(EyeKind::kAnterior, true, kAnteriorScans, 25, 3000, kMinVisible);
  EXPECT_LE(r.tip_rms, kTipRms);
  EXPECT_LE(r.axis_rms, kAxisRms);
}

TEST(LocalizeToolAccuracy, AnteriorDepthLast) {
  const SweepResult r = Sweep(EyeKind::kAnterior, false, kAnteriorScans, 25, 4000, kMinVisible);
  EXPECT_LE(r.tip_rms, kTipRms);
  EXPECT_LE(r.axis_rms, kAxisRms);
}

}  // namespace
}  // namespace sclera

namespace sclera {
namespace {

// Coarse scans: a beam either meets the shaft or not, so the tip is known only to lie between
// the last A-scan that meets it and the first beyond that does not. Along the axis the estimate
// must stay within half that gap (√3 × the reported standard uncertainty of a uniform spread)
// plus the lateral resolution's blur of the rim; across it, the shaft's fit holds it.
// The reported uncertainty is the code's own figure: it is held, in turn, to the grid's. Along
// the shaft's beam-facing strip (about a radius wide) a grid step crosses the strip at least
// every other step, so the bracket is no wider than two of the largest steps between A-scans
// over the axis' horizontal part.
void ExpectWithinTheSamplingBound(const ToolLocalization& r, const PhantomTool& tool,
                                  const Volume& volume, const std::string& what) {
  ASSERT_EQ(r.status, ToolLocalizationStatus::kOk) << what << ": " << Describe(r);
  ASSERT_TRUE(std::isfinite(r.tip_uncertainty)) << what;
  const std::array<int, 2> lateral = volume.lateral_axes();
  const double step = std::max(volume.spacing(lateral[0]), volume.spacing(lateral[1]));
  const double horizontal = std::hypot(tool.axis.x(), tool.axis.y());
  EXPECT_LE(std::sqrt(12.0) * r.tip_uncertainty, 2.0 * step / horizontal) << what;
  const Eigen::Vector3d error = r.p_M_tip - tool.tip;
  const double along = error.dot(tool.axis);
  EXPECT_LE(std::abs(along), std::sqrt(3.0) * r.tip_uncertainty + 25 * kUm)
      << what << ": along " << along / kUm << " um, uncertainty " << r.tip_uncertainty / kUm;
  EXPECT_LE((error - along * tool.axis).norm(), 10 * kUm) << what;
  EXPECT_LE(AngleBetween(r.z_M_tool, tool.axis), 0.5 * kDeg) << what;
}

TEST(LocalizeToolCoarse, TheShippedPosteriorEyeWithItsInstrument) {
  // 47 µm between A-scans, 187.5 µm between B-scans: 16 A-scans of the shaft lie in the range.
  const std::filesystem::path eye = test::DataDir() / "eyes" / "posterior_tool";
  const RecordedEye recorded = LoadRecordedEye(eye);
  ASSERT_TRUE(recorded.volumes.front().tool_truth.has_value());
  const PhantomTool truth = *recorded.volumes.front().tool_truth;
  ToolLocalizationOptions options;
  options.shaft_radius = truth.shaft_radius;
  const Volume volume = LoadVolume(recorded.volumes.front().file);
  ExpectWithinTheSamplingBound(LocalizeTool(volume, options), truth, volume, "posterior_tool");
}

TEST(LocalizeToolCoarse, TheShippedAnteriorEyeGetsNoInventedTip) {
  // Optical-path depth: the shaft is seen partly above the cornea and partly through it, bent
  // and stretched in the image, so no straight cylinder holds both parts. The part above the
  // cornea ends where the shaft enters it, 1.5 mm short of the tip: that end must not be
  // reported as the tip. Either the tip within its sampling bound, or tip_not_visible.
  const RecordedEye recorded = LoadRecordedEye(test::DataDir() / "eyes" / "anterior_tool");
  ASSERT_TRUE(recorded.volumes.front().tool_truth.has_value());
  const PhantomTool truth = *recorded.volumes.front().tool_truth;
  ToolLocalizationOptions options;
  options.shaft_radius = truth.shaft_radius;
  const Volume volume = LoadVolume(recorded.volumes.front().file);
  const ToolLocalization r = LocalizeTool(volume, options);
  if (r.status == ToolLocalizationStatus::kOk) {
    ExpectWithinTheSamplingBound(r, truth, volume, "anterior_tool");
  } else {
    EXPECT_EQ(r.status, ToolLocalizationStatus::kTipNotVisible) << Describe(r);
    EXPECT_LE(AngleBetween(r.z_M_tool, truth.axis), 1.0 * kDeg) << Describe(r);
  }
}

TEST(LocalizeToolCoarse, FindsRandomToolsOnAScannersSparseGrid) {
  // Telesto-class survey scans: 40–50 µm between A-scans, 120–190 µm between B-scans.
  int volumes = 0;
  for (std::uint64_t seed = 500; volumes < 8; ++seed) {
    PhantomOptions o;
    o.kind = EyeKind::kPosterior;
    o.seed = seed;
    o.random_tool = true;
    o.field_of_view = Eigen::Vector3d(4.0, 3.0, 2.5) * kMm;
    o.size = {2, 2, 2};
    const PhantomTool tool = *MakePhantom(o).tool;
    if (VisibleShaftLength(tool, o.field_of_view) < 0.5 * kMm) continue;
    o.size = {static_cast<std::int64_t>(80 + 20 * (seed % 2)), 16 + 8 * (seed % 3 == 0), 384};
    const Phantom phantom = MakePhantom(o);
    ToolLocalizationOptions options;
    options.shaft_radius = tool.shaft_radius;
    ExpectWithinTheSamplingBound(LocalizeTool(phantom.volume, options), tool, phantom.volume,
                                 "seed " + std::to_string(seed));
    ++volumes;
  }
}

}  // namespace
}  // namespace sclera
