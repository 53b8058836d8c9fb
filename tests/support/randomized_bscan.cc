#include "tests/support/randomized_bscan.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>

#include <Eigen/Geometry>

namespace sclera::test {
namespace {

constexpr double kUm = 1e-6;
constexpr double kMm = 1e-3;
constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// A B-scan wider than this would hold mostly fundus curving out of any 1.5–3.5 mm depth range
// (its radius is about 12 mm): the column count is drawn within it.
constexpr double kMaxWidth = 12 * kMm;
// The largest aiming error in azimuth, and the least shaft in view.
constexpr double kMaxAimError = 5 * kDeg;
constexpr double kMinShaftInView = 0.5 * kMm;
// The tip stays this far from either end of the B-scan, and the RPE this far above the bottom of
// the range (so that the tissue beneath the tip is in view).
constexpr double kEndClearance = 0.3 * kMm;
constexpr double kRpeClearance = 0.1 * kMm;

// Uniform draws from one generator, in a fixed order per seed.
struct Draw {
  std::mt19937_64 rng;
  double Uniform(double lo, double hi) {
    return lo + (hi - lo) * std::uniform_real_distribution<double>(0.0, 1.0)(rng);
  }
  double LogUniform(double lo, double hi) { return std::exp(Uniform(std::log(lo), std::log(hi))); }
  std::int64_t Integer(std::int64_t lo, std::int64_t hi) {
    return std::uniform_int_distribution<std::int64_t>(lo, hi)(rng);
  }
  bool Chance(double p) { return Uniform(0.0, 1.0) < p; }
};

// Geometric y of B-scan j's plane.
double PlaneY(const BScanConditions& c, int j) {
  return (j - 0.5 * (c.bscan_count - 1)) * c.bscan_spacing;
}

// The ILM and RPE of this anatomy over the strip of the fundus a tool along the B-scans can
// reach (the field's x, and in y the shaft's drift at the largest aiming error and offset, plus
// its radius), from a phantom render two samples deep: bilinear between nodes at most 25 µm
// apart along x and 20 µm along y (the fundus' curvature and wobble leave under 0.1 µm of
// interpolation error there). Used to search placements; the placement itself is evaluated
// exactly (SurfaceZAt).
class RetinaStrip {
 public:
  explicit RetinaStrip(const BScanConditions& c) {
    const double width = c.columns * c.lateral_pixel + 0.2 * kMm;
    const double band = 2 * (0.35 * kMm + std::tan(kMaxAimError) * width);
    PhantomOptions o;
    o.kind = EyeKind::kPosterior;
    o.seed = c.image.phantom_seed;
    o.randomize_anatomy = true;
    o.size = {static_cast<std::int64_t>(std::ceil(width / std::min(25 * kUm, width / 64))),
              static_cast<std::int64_t>(std::ceil(band / std::min(20 * kUm, band / 8))), 2};
    o.field_of_view = {width, band, c.depth_range};
    Phantom p = MakePhantom(o);
    ilm_ = std::move(p.surfaces[0].geometric);
    rpe_ = std::move(p.surfaces[1].geometric);
  }
  [[nodiscard]] double Ilm(double x, double y) const { return Z(ilm_, x, y); }
  [[nodiscard]] double Rpe(double x, double y) const { return Z(rpe_, x, y); }

 private:
  // z in M, bilinear; NaN outside the strip or next to an absent node.
  static double Z(const HeightMap& h, double x, double y) {
    const double u = (x - h.origin.x()) / h.directions(0, 0);
    const double v = (y - h.origin.y()) / h.directions(1, 1);
    if (!(u >= 0 && v >= 0 && u <= h.sizes[0] - 1 && v <= h.sizes[1] - 1)) return kNaN;
    const auto i = std::min<std::int64_t>(static_cast<std::int64_t>(u), h.sizes[0] - 2);
    const auto j = std::min<std::int64_t>(static_cast<std::int64_t>(v), h.sizes[1] - 2);
    const double fu = u - i, fv = v - j;
    const double z = (1 - fv) * ((1 - fu) * h.at(i, j) + fu * h.at(i + 1, j)) +
                     fv * ((1 - fu) * h.at(i, j + 1) + fu * h.at(i + 1, j + 1));
    return h.origin.z() + z;  // NaN propagates
  }
  HeightMap ilm_, rpe_;
};

// The lowest point of the distal end (a disk of radius r perpendicular to the axis).
Eigen::Vector3d LowestPointOfTheEnd(const PhantomTool& tool) {
  const Eigen::Vector3d& a = tool.axis;
  const Eigen::Vector3d down = (Eigen::Vector3d::UnitZ() - a.z() * a).normalized();
  return tool.tip + tool.shaft_radius * down;
}

// Whether the shaft stays above the ILM over the B-scans' x extent: rings of 16 points around
// the axis every 10 µm back from the distal end; 1 µm of slack for the strip's interpolation.
bool ClearOfTheRetina(const PhantomTool& tool, const BScanConditions& c, const RetinaStrip& strip) {
  const Eigen::Vector3d& a = tool.axis;
  const Eigen::Vector3d u = (Eigen::Vector3d::UnitZ() - a.z() * a).normalized();
  const Eigen::Vector3d w = a.cross(u);
  const double half_width = 0.5 * c.columns * c.lateral_pixel;
  for (double s = 0.0;; s += 10 * kUm) {
    const Eigen::Vector3d centre = tool.tip - s * a;
    if (std::abs(centre.x()) > half_width + tool.shaft_radius) return true;
    for (int k = 0; k < 16; ++k) {
      const double phi = 2 * std::numbers::pi * k / 16;
      const Eigen::Vector3d q =
          centre + tool.shaft_radius * (std::cos(phi) * u + std::sin(phi) * w);
      const double ilm = strip.Ilm(q.x(), q.y());
      if (!std::isnan(ilm) && q.z() > ilm + 1 * kUm) return false;
    }
  }
}

double FieldWidth(const BScanConditions& c) { return c.columns * c.lateral_pixel; }

// Sets the B-scans' geometry into c->image (its sampling and field of view, as the phantom
// takes them).
void WriteGeometry(BScanConditions* c) {
  c->depth_range = c->rows * c->axial_pixel;
  ScanConditions& s = c->image;
  // One B-scan's "spacing" is nominal (the phantom takes size 1 along y as the plane y = 0):
  // a lateral pixel.
  const double spacing = c->bscan_count > 1 ? c->bscan_spacing : c->lateral_pixel;
  s.lateral_pixel = c->lateral_pixel;
  s.bscan_spacing = spacing;
  s.axial_pixel = c->axial_pixel;
  s.size = {c->columns, c->bscan_count, c->rows};
  s.field_of_view = {FieldWidth(*c), c->bscan_count * spacing, c->depth_range};
  s.drawn_field_of_view = s.field_of_view;
  s.shrunk = false;
}

// Places c->tool (radius, elevation, heading, aiming error, placement and its gap or fraction
// drawn): draws the tip's x and its offset from the plane until the tool fits — its distal end
// in the range, the RPE beneath it in view, ≥ 0.5 mm of shaft in view of the B-scans and, above
// the ILM, the shaft clear of the retina. A depth range that holds no such placement grows (a
// deeper range puts the phantom's fundus deeper); at 1024 rows the diameter and elevation are
// redrawn.
void PlaceTool(Draw& draw, BScanConditions* c) {
  // The aim a calibrated robot gives: the centerline within min(r/4, 25 µm) of a single B-scan's
  // plane (which cannot observe the offset), within min(r/2, 50 µm) of a cluster's middle plane
  // (which can).
  const auto max_offset = [&] {
    const double r = c->tool.shaft_radius;
    return c->bscan_count > 1 ? std::min(0.5 * r, 50 * kUm) : std::min(0.25 * r, 25 * kUm);
  };
  for (int round = 0; round < 40; ++round) {
    if (round > 0) {
      if (c->rows < 1024) {
        c->rows = std::min<std::int64_t>(1024, static_cast<std::int64_t>(c->rows * 1.15) + 1);
        c->range_grown = true;
        WriteGeometry(c);
      } else {
        c->tool.shaft_radius = 0.5 * draw.Uniform(0.1 * kMm, 0.6 * kMm);
        c->elevation = draw.Uniform(10 * kDeg, 60 * kDeg);
        c->tool_redrawn = true;
      }
    }
    const RetinaStrip strip(*c);
    const double r = c->tool.shaft_radius, e = c->elevation;
    const double azimuth = (c->heading > 0 ? 0.0 : std::numbers::pi) + c->aim_error;
    c->tool.axis = {std::cos(e) * std::cos(azimuth), std::cos(e) * std::sin(azimuth), std::sin(e)};
    const double reach = 0.5 * (c->columns - 1) * c->lateral_pixel - kEndClearance;
    if (reach <= 0.0) throw std::logic_error("B-scan narrower than its end clearances");
    for (int attempt = 0; attempt < 200; ++attempt) {
      PhantomTool& tool = c->tool;
      const double x = draw.Uniform(-reach, reach);
      const double offset = draw.Uniform(-1.0, 1.0) * max_offset();
      // The tool at (x, offset) as placed against the surfaces `ilm_at` and `rpe_at` (the strip's
      // interpolation to search, then the exact ones), if it fits there.
      const auto place = [&](auto&& ilm_at, auto&& rpe_at) {
        tool.tip = {x, offset, 0.0};
        if (c->placement == TipPlacement::kInserted) {
          const double ilm = ilm_at(x, offset);
          tool.tip.z() = ilm + c->fraction * (rpe_at(x, offset) - ilm);
        } else {
          const Eigen::Vector3d low = LowestPointOfTheEnd(tool);
          tool.tip.z() = ilm_at(low.x(), low.y()) - c->gap - low.z();
        }
        const double end_reach = r * std::cos(e);  // the distal end's extent in z about its centre
        return tool.tip.z() - end_reach >= 0.0 && tool.tip.z() + end_reach <= c->depth_range &&
               rpe_at(x, offset) <= c->depth_range - kRpeClearance &&
               ShaftInBScans(tool, *c) >= kMinShaftInView &&
               (c->placement == TipPlacement::kInserted || ClearOfTheRetina(tool, *c, strip));
      };
      if (!place([&](double px, double py) { return strip.Ilm(px, py); },
                 [&](double px, double py) { return strip.Rpe(px, py); })) {
        continue;
      }
      if (place([&](double px, double py) { return SurfaceZAt(*c, 0, px, py); },
                [&](double px, double py) { return SurfaceZAt(*c, 1, px, py); })) {
        c->plane_offset = offset;
        c->shaft_in_view = ShaftInBScans(tool, *c);
        return;
      }
    }
  }
  throw std::runtime_error("no place for the tool in " + Describe(*c));
}

}  // namespace

std::string_view ToString(TipPlacement placement) {
  switch (placement) {
    case TipPlacement::kTouching:
      return "touching";
    case TipPlacement::kNear:
      return "near";
    case TipPlacement::kFree:
      return "free";
    case TipPlacement::kInserted:
      return "inserted";
  }
  return "?";
}

double SurfaceZAt(const BScanConditions& c, int index, double x, double y) {
  // A 3 × 3 scan whose field is 3|x| × 3|y| has a column at (±|x|, ±|y|); the phantom's anatomy
  // depends on its seed and depth range only.
  PhantomOptions o;
  o.kind = EyeKind::kPosterior;
  o.seed = c.image.phantom_seed;
  o.randomize_anatomy = true;
  o.size = {3, 3, 2};
  o.field_of_view = {std::max(3 * std::abs(x), 1e-7), std::max(3 * std::abs(y), 1e-7),
                     c.depth_range};
  const Phantom p = MakePhantom(o);
  const HeightMap& h = p.surfaces[static_cast<std::size_t>(index)].geometric;
  return h.origin.z() + h.at(x < 0 ? 0 : 2, y < 0 ? 0 : 2);
}

double ShaftInBScans(const PhantomTool& tool, const BScanConditions& c) {
  const Eigen::Vector3d& a = tool.axis;
  const double r = tool.shaft_radius;
  const double horizontal = std::hypot(a.x(), a.y());
  if (horizontal < 1e-9) return 0.0;
  const double first_to_last = 0.5 * (c.columns - 1) * c.lateral_pixel;
  constexpr double kStep = 2 * kUm;
  double s = 0.0;
  for (;; s += kStep) {
    const Eigen::Vector3d centre = tool.tip - s * a;
    if (std::abs(centre.x()) > first_to_last || centre.z() - r / horizontal < 0.0) break;
    double nearest = std::numeric_limits<double>::infinity();
    for (int j = 0; j < c.bscan_count; ++j) {
      nearest = std::min(nearest, std::abs(centre.y() - PlaneY(c, j)));
    }
    // A plane at distance d along y from the axis line lies d·√(1 − a_y²) from it.
    if (nearest * std::sqrt(1.0 - a.y() * a.y()) > 0.5 * r) break;
  }
  return std::max(0.0, s - kStep);
}

BScanConditions SampleBScanConditions(std::uint64_t seed, ToolMode mode) {
  BScanConditions c;
  c.seed = seed;
  // The image formation as the volume sweeps draw it (their tool is placed and dropped: this
  // B-scan's tool is drawn below).
  c.image = SampleScanConditions(seed, EyeKind::kPosterior, ToolMode::kTool);
  c.image.has_tool = false;
  c.image.tool = {};
  c.image.tool_gap = kNaN;
  c.image.optics = false;
  c.image.motion_lateral_rms = c.image.motion_axial_rms = 0.0;  // no motion between B-scans

  // Both modes draw the same numbers, so that a tool-free B-scan is its seed's tool B-scan
  // without the tool.
  std::seed_seq seq{static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32),
                    0xb5ca4u};
  Draw draw{std::mt19937_64(seq)};
  c.lateral_pixel = draw.LogUniform(5 * kUm, 40 * kUm);
  c.columns = draw.Integer(
      256, std::min<std::int64_t>(1024, static_cast<std::int64_t>(kMaxWidth / c.lateral_pixel)));
  c.axial_pixel = draw.Uniform(3 * kUm, 12 * kUm);
  c.drawn_depth_range = draw.Uniform(1.5 * kMm, 3.5 * kMm);
  c.rows = std::clamp<std::int64_t>(std::lround(c.drawn_depth_range / c.axial_pixel), 512, 1024);
  if (draw.Chance(0.5)) {
    c.bscan_count = 5;
    c.bscan_spacing = draw.Uniform(5 * kUm, 30 * kUm);
  }
  WriteGeometry(&c);

  c.tool.shaft_radius = 0.5 * draw.Uniform(0.1 * kMm, 0.6 * kMm);
  c.elevation = draw.Uniform(10 * kDeg, 60 * kDeg);
  c.heading = draw.Chance(0.5) ? 1 : -1;
  c.aim_error = draw.Uniform(-kMaxAimError, kMaxAimError);
  c.gap = c.fraction = kNaN;
  if (draw.Chance(0.5)) {
    c.placement = TipPlacement::kInserted;
    c.fraction = draw.Uniform(0.1, 0.9);
  } else {
    c.placement = std::array<TipPlacement, 3>{TipPlacement::kTouching, TipPlacement::kNear,
                                              TipPlacement::kFree}[draw.Integer(0, 2)];
    const std::array<double, 4> edges = {0.0, 10 * kUm, 100 * kUm, 300 * kUm};
    const auto bin = static_cast<std::size_t>(c.placement);
    c.gap = draw.Uniform(edges[bin], edges[bin + 1]);
  }
  PlaceTool(draw, &c);
  c.has_tool = mode == ToolMode::kTool;
  if (!c.has_tool) c.shaft_in_view = 0.0;
  return c;
}

PhantomOptions ToPhantomOptions(const BScanConditions& c) {
  PhantomOptions o = ToPhantomOptions(c.image);
  if (c.has_tool) o.tool = c.tool;
  return o;
}

RandomizedBScan MakeRandomizedBScan(const BScanConditions& c) {
  RandomizedBScan out;
  out.conditions = c;
  out.phantom = MakePhantom(ToPhantomOptions(c));
  out.description = Describe(c);
  BScanTruth& t = out.truth;
  if (!c.has_tool) {
    t.rim_column = t.tip_depth = t.ilm_depth = t.rpe_depth = kNaN;
    t.tip_to_ilm = t.tip_to_rpe = t.depth_fraction = kNaN;
    return out;
  }
  const Volume& v = out.phantom.volume;
  const Eigen::Vector3d down = v.directions().col(v.depth_axis()).normalized();
  const auto depth = [&](const Eigen::Vector3d& p) { return (p - v.origin()).dot(down); };
  const std::array<int, 2> lateral = v.lateral_axes();
  const Eigen::Vector3d& tip = c.tool.tip;
  t.tip_bscan = static_cast<int>(
      std::clamp<long>(std::lround(v.MToIndex(tip)[lateral[1]]), 0, c.bscan_count - 1));
  const Eigen::Vector3d rim = 2 * tip - LowestPointOfTheEnd(c.tool);
  t.rim_column = v.MToIndex(rim)[lateral[0]];
  t.tip_depth = depth(tip);
  t.ilm_depth = depth({tip.x(), tip.y(), SurfaceZAt(c, 0, tip.x(), tip.y())});
  t.rpe_depth = depth({tip.x(), tip.y(), SurfaceZAt(c, 1, tip.x(), tip.y())});
  t.tip_to_ilm = t.ilm_depth - t.tip_depth;
  t.tip_to_rpe = t.rpe_depth - t.tip_depth;
  t.depth_fraction = (t.tip_depth - t.ilm_depth) / (t.rpe_depth - t.ilm_depth);
  return out;
}

std::string Describe(const BScanConditions& c) {
  char buffer[512];
  if (c.bscan_count > 1) {
    std::snprintf(buffer, sizeof buffer, "B5 at %.1f um", c.bscan_spacing / kUm);
  } else {
    std::snprintf(buffer, sizeof buffer, "1 B-scan");
  }
  std::string text = buffer;
  std::snprintf(buffer, sizeof buffer,
                "B-scan seed %llu: %s, %lld x %lld (%s, depth %s), pixels %.1f/%.1f um, range "
                "%.2f mm",
                static_cast<unsigned long long>(c.seed), text.c_str(),
                static_cast<long long>(c.columns), static_cast<long long>(c.rows),
                std::string(ToString(c.image.voxel_type)).c_str(),
                c.image.depth_fastest ? "fastest" : "last", c.lateral_pixel / kUm,
                c.axial_pixel / kUm, c.depth_range / kMm);
  text = buffer;
  if (c.range_grown) text += " (grown)";
  // The image formation as the volume generator words it, from the PSF on (its sampling and
  // tool are this B-scan's, said above and below).
  std::string image = Describe(c.image);
  const std::size_t from = image.find(", PSF");
  const std::string no_tool = ", no tool";
  if (image.size() >= no_tool.size() &&
      image.compare(image.size() - no_tool.size(), no_tool.size(), no_tool) == 0) {
    image.resize(image.size() - no_tool.size());
  }
  if (from != std::string::npos) text += image.substr(from);
  if (!c.has_tool) return text + ", no tool";
  std::snprintf(buffer, sizeof buffer,
                ", tool d %.3f mm elev %.1f heading %sx aim %+.1f deg offset %+.1f um%s, tip "
                "(%.3f, %.4f, %.4f) mm, ",
                2 * c.tool.shaft_radius / kMm, c.elevation / kDeg, c.heading > 0 ? "+" : "-",
                c.aim_error / kDeg, c.plane_offset / kUm, c.tool_redrawn ? " (redrawn)" : "",
                c.tool.tip.x() / kMm, c.tool.tip.y() / kMm, c.tool.tip.z() / kMm);
  text += buffer;
  if (c.placement == TipPlacement::kInserted) {
    std::snprintf(buffer, sizeof buffer, "inserted at %.2f", c.fraction);
  } else {
    std::snprintf(buffer, sizeof buffer, "%s (gap %.1f um)",
                  std::string(ToString(c.placement)).c_str(), c.gap / kUm);
  }
  text += buffer;
  std::snprintf(buffer, sizeof buffer, ", shaft %.2f mm in view", c.shaft_in_view / kMm);
  return text + buffer;
}

std::vector<ConditionBin> BScanConditionBins(const BScanConditions& c) {
  // Each condition has its place in the table whichever of them a case has.
  static constexpr std::array<const char*, 16> kConditions = {
      "B-scans",       "lateral pixel", "axial pixel",   "voxel type",          "axis order",
      "haze",          "floaters",      "saturation",    "noise (sensitivity)", "speckle grain",
      "display gamma", "tool",          "tool diameter", "elevation",           "tip",
      "placement"};
  std::vector<ConditionBin> out;
  const auto add = [&](const std::string& condition, int bin, const std::string& label) {
    const auto place = std::find(kConditions.begin(), kConditions.end(), condition);
    if (place == kConditions.end()) return;
    out.push_back({{static_cast<int>(place - kConditions.begin()), bin}, condition, label});
  };
  add("B-scans", c.bscan_count > 1 ? 1 : 0, c.bscan_count > 1 ? "B5 cluster" : "one");
  // The volume generator's bins of what varies here (not the eye, the B-scan spacing, field,
  // optics or motion, nor its tool's placement and exit face, which are not this tool's).
  ScanConditions s = c.image;
  s.has_tool = c.has_tool;
  s.tool = c.tool;
  s.tool_elevation = c.elevation;
  for (const ConditionBin& b : ConditionBins(s)) {
    if (b.condition != "B-scans" && b.condition != "tip") add(b.condition, b.order[1], b.bin);
  }
  if (!c.has_tool) return out;
  const bool inserted = c.placement == TipPlacement::kInserted;
  add("tip", inserted ? 1 : 0, inserted ? "inserted" : "above the ILM");
  add("placement", static_cast<int>(c.placement), std::string(ToString(c.placement)));
  return out;
}

}  // namespace sclera::test
