#include "tests/support/randomized_scan.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <random>
#include <stdexcept>
#include <vector>

#include <Eigen/Geometry>

namespace sclera::test {
namespace {

constexpr double kUm = 1e-6;
constexpr double kMm = 1e-3;
constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

// Lateral margin around the field of view over which the anatomy's truth is rendered to place
// the tool: a tip outside the field lies at most r + kOutside beyond its edge.
constexpr double kMargin = 1.8 * kMm;
constexpr double kOutside = 0.8 * kMm;

class Sampler {
 public:
  explicit Sampler(std::seed_seq& seq) : rng_(seq) {}
  double Uniform(double lo, double hi) { return lo + (hi - lo) * unit_(rng_); }
  double LogUniform(double lo, double hi) { return std::exp(Uniform(std::log(lo), std::log(hi))); }
  bool Chance(double p) { return unit_(rng_) < p; }
  int Integer(int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi)(rng_); }

 private:
  std::mt19937_64 rng_;
  std::uniform_real_distribution<double> unit_{0.0, 1.0};
};

// The tissue the tool must stay above and the fluid's ceiling, from the phantom's geometric
// truth over the field of view and a margin, as z in M [m]. Conservative within a grid cell:
// the floor is the highest of the cell's four nodes (and of the floor surfaces present there),
// the ceiling the deepest.
class TissueMap {
 public:
  explicit TissueMap(const ScanConditions& c) : kind_(c.kind) {
    PhantomOptions o;
    o.kind = c.kind;
    o.seed = c.phantom_seed;
    const Eigen::Vector3d box(c.field_of_view.x() + 2 * kMargin, c.field_of_view.y() + 2 * kMargin,
                              c.field_of_view.z());
    const double spacing = std::max({40 * kUm, box.x() / 300, box.y() / 300});
    o.size = {static_cast<std::int64_t>(std::ceil(box.x() / spacing)) + 1,
              static_cast<std::int64_t>(std::ceil(box.y() / spacing)) + 1, 2};
    o.field_of_view = box;
    const Phantom p = MakePhantom(o);
    const std::vector<int> floors =
        kind_ == EyeKind::kPosterior ? std::vector<int>{0} : std::vector<int>{2, 4};
    for (const int s : floors) floors_.push_back(p.surfaces[static_cast<std::size_t>(s)].geometric);
    if (kind_ == EyeKind::kAnterior) ceiling_ = p.surfaces[1].geometric;
  }

  // Highest tissue surface beneath (x, y); NaN where none or outside the map. Less 1 µm: a
  // dome's apex inside a cell rises above its nodes by curvature · cell² / 8 (< 0.1 µm here).
  [[nodiscard]] double Floor(double x, double y) const {
    double z = kNaN;
    for (const HeightMap& h : floors_) {
      for (const double v : Cell(h, x, y)) {
        if (!std::isnan(v) && !(v >= z)) z = v;
      }
    }
    return z - 1 * kUm;
  }
  // Deepest point of the fluid's ceiling over (x, y): the cornea's posterior surface in the
  // anterior segment (NaN where there is none), −∞ in the posterior (fluid above the range).
  [[nodiscard]] double Ceiling(double x, double y) const {
    if (kind_ == EyeKind::kPosterior) return -kInf;
    double z = kNaN;
    for (const double v : Cell(ceiling_, x, y)) {
      if (std::isnan(v)) return kNaN;
      if (!(v <= z)) z = v;
    }
    return z;
  }
  [[nodiscard]] bool Covers(double x, double y) const {
    const HeightMap& h = floors_.front();
    const double i = (x - h.origin.x()) / h.directions(0, 0);
    const double j = (y - h.origin.y()) / h.directions(1, 1);
    return i >= 0 && j >= 0 && i <= h.sizes[0] - 1 && j <= h.sizes[1] - 1;
  }

 private:
  // z in M of the four nodes around (x, y) (NaN outside the map).
  [[nodiscard]] static std::array<double, 4> Cell(const HeightMap& h, double x, double y) {
    std::array<double, 4> out;
    out.fill(kNaN);
    const double i = (x - h.origin.x()) / h.directions(0, 0);
    const double j = (y - h.origin.y()) / h.directions(1, 1);
    const auto i0 = static_cast<std::int64_t>(std::floor(i)),
               j0 = static_cast<std::int64_t>(std::floor(j));
    int n = 0;
    for (std::int64_t dj = 0; dj <= 1; ++dj) {
      for (std::int64_t di = 0; di <= 1; ++di, ++n) {
        const std::int64_t a = i0 + di, b = j0 + dj;
        if (a < 0 || b < 0 || a >= h.sizes[0] || b >= h.sizes[1]) continue;
        const float v = h.at(a, b);
        if (!std::isnan(v)) out[n] = h.origin.z() + v;
      }
    }
    return out;
  }

  EyeKind kind_;
  std::vector<HeightMap> floors_;
  HeightMap ceiling_;
};

// Whether the tool's surface stays above the tissue wherever the map covers it: rings of 16
// points around the axis every 20 µm from the distal end back.
bool ClearOfTissue(const PhantomTool& tool, const TissueMap& map) {
  const Eigen::Vector3d& a = tool.axis;
  Eigen::Vector3d u = a.unitOrthogonal();
  const Eigen::Vector3d w = a.cross(u);
  for (double s = 0.0;; s += 20 * kUm) {
    const Eigen::Vector3d c = tool.tip - s * a;
    if (!map.Covers(c.x(), c.y()) || c.z() + tool.shaft_radius < 0.0) return true;
    for (int k = 0; k < 16; ++k) {
      const double phi = 2 * std::numbers::pi * k / 16;
      const Eigen::Vector3d q = c + tool.shaft_radius * (std::cos(phi) * u + std::sin(phi) * w);
      const double floor = map.Floor(q.x(), q.y());
      if (!std::isnan(floor) && q.z() > floor) return false;
    }
  }
}

Eigen::Vector3d Axis(double elevation, double azimuth) {
  return {std::cos(elevation) * std::cos(azimuth), std::cos(elevation) * std::sin(azimuth),
          std::sin(elevation)};
}

// Places conditions->tool (radius, elevation, tip_in_field and placement drawn) against the
// anatomy's truth; redraws the tip's place (and for a tip outside the field, the azimuth) until
// the tool is clear of the tissue.
void PlaceTool(Sampler& draw, ScanConditions* c) {
  const TissueMap map(*c);
  const Eigen::Vector3d& fov = c->field_of_view;
  const double e = c->tool_elevation;
  for (int attempt = 0; attempt < 3000; ++attempt) {
    // A placement that keeps failing (a depth range too shallow to reach the tissue with the tip
    // in view) falls back to the free one; a tool too thick to fit between the top of the range
    // and the tissue, to a thinner one.
    if (attempt == 1000) c->placement = ToolPlacement::kFree;
    if (attempt >= 1500 && attempt % 100 == 0) {
      c->tool.shaft_radius = draw.Uniform(0.05 * kMm, c->tool.shaft_radius);
    }
    // Beyond a wide field there may be no fluid in range (a fundus curving above the top of the
    // range, the limbus): a tip out of the field may then lie above the range, and at last
    // goes into the field.
    const bool above_range_allowed = !c->tip_in_field && attempt >= 2000;
    if (attempt == 2500) c->tip_in_field = true;
    const double r = c->tool.shaft_radius;
    // In the field, the distal end (a disk of radius r) lies wholly inside the lateral box, one
    // lateral pixel clear of its edges; out of it, wholly outside, 50 µm clear. A field too
    // narrow for the tool's end has its tip outside.
    const Eigen::Vector2d room(0.5 * fov.x() - r - c->lateral_pixel,
                               0.5 * fov.y() - r - c->bscan_spacing);
    if (room.minCoeff() <= 0.0) c->tip_in_field = false;
    Eigen::Vector2d tip;
    if (c->tip_in_field) {
      tip = {draw.Uniform(-1.0, 1.0) * room.x(), draw.Uniform(-1.0, 1.0) * room.y()};
    } else {
      const int side = draw.Integer(0, 3);
      const double beyond = r + draw.Uniform(0.05 * kMm, kOutside);
      const double along = draw.Uniform(-0.5, 0.5);
      if (side < 2) {
        tip = {(side == 0 ? -1 : 1) * (0.5 * fov.x() + beyond), along * fov.y()};
      } else {
        tip = {along * fov.x(), (side == 2 ? -1 : 1) * (0.5 * fov.y() + beyond)};
      }
      // The shaft crosses the field: it comes from a point inside toward the tip.
      const Eigen::Vector2d inside(draw.Uniform(-0.4, 0.4) * fov.x(),
                                   draw.Uniform(-0.4, 0.4) * fov.y());
      c->tool_azimuth = std::atan2(tip.y() - inside.y(), tip.x() - inside.x());
    }
    const Eigen::Vector3d axis = Axis(e, c->tool_azimuth);
    const Eigen::Vector2d heading = axis.head<2>().normalized();
    // The lowest point of the distal end: r·(−sin e·heading, cos e) from the tip.
    const Eigen::Vector2d low = tip - r * std::sin(e) * heading;
    const double floor = map.Floor(low.x(), low.y());
    const double ceiling = map.Ceiling(tip.x(), tip.y());
    if (std::isnan(floor) || std::isnan(ceiling)) continue;
    // The tool's top at the tip below the fluid's ceiling (and in the range, posterior).
    const double lowest_tip =
        std::max(ceiling + 20 * kUm, above_range_allowed ? std::min(0.0, floor) - 0.5 * kMm : 0.0) +
        r * std::cos(e);
    const double deepest_tip = std::min(floor - 10 * kUm - r * std::cos(e), fov.z());
    double z = kNaN, gap = kNaN;
    switch (c->placement) {
      case ToolPlacement::kTouching:
        gap = draw.Uniform(0.0, 10 * kUm);
        break;
      case ToolPlacement::kNear:
        gap = draw.Uniform(10 * kUm, 250 * kUm);
        break;
      case ToolPlacement::kFree:
        if (deepest_tip <= lowest_tip) continue;
        z = draw.Uniform(lowest_tip, deepest_tip);
        gap = floor - z - r * std::cos(e);
        break;
    }
    if (std::isnan(z)) z = floor - gap - r * std::cos(e);
    if (z < lowest_tip || z + r * std::cos(e) > fov.z()) continue;
    c->tool.tip = {tip.x(), tip.y(), z};
    c->tool.axis = axis;
    c->tool_gap = gap;
    if (ClearOfTissue(c->tool, map)) return;
  }
  throw std::runtime_error("no place for the tool clear of the tissue in " + Describe(*c));
}

}  // namespace

std::string_view ToString(ToolPlacement placement) {
  switch (placement) {
    case ToolPlacement::kTouching:
      return "touching";
    case ToolPlacement::kNear:
      return "near";
    case ToolPlacement::kFree:
      return "free";
  }
  return "?";
}

std::string_view ToString(BoxFace face) {
  switch (face) {
    case BoxFace::kNone:
      return "none";
    case BoxFace::kXMinus:
      return "x-";
    case BoxFace::kXPlus:
      return "x+";
    case BoxFace::kYMinus:
      return "y-";
    case BoxFace::kYPlus:
      return "y+";
    case BoxFace::kTop:
      return "top";
    case BoxFace::kBottom:
      return "bottom";
  }
  return "?";
}

ScanConditions SampleScanConditions(std::uint64_t seed, EyeKind kind, ToolMode mode,
                                    const GeneratorLimits& limits) {
  std::seed_seq seq{static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32),
                    static_cast<std::uint32_t>(kind), static_cast<std::uint32_t>(mode), 0x5c1e7a5u};
  Sampler draw(seq);
  ScanConditions c;
  c.seed = seed;
  c.kind = kind;
  c.phantom_seed = seed * 2 + (kind == EyeKind::kAnterior ? 1 : 0);

  c.lateral_pixel = draw.LogUniform(5 * kUm, 60 * kUm);
  c.bscan_spacing = draw.LogUniform(10 * kUm, 250 * kUm);
  c.axial_pixel = draw.Uniform(3 * kUm, 12 * kUm);
  c.drawn_field_of_view = {draw.LogUniform(1.5 * kMm, 16 * kMm),
                           draw.LogUniform(1.5 * kMm, 16 * kMm),
                           kind == EyeKind::kPosterior ? draw.Uniform(1.2 * kMm, 3.5 * kMm)
                                                       : draw.Uniform(3 * kMm, 13 * kMm)};
  // Sizes within the limits: first the depth samples, then the lateral field.
  std::int64_t nd = std::lround(c.drawn_field_of_view.z() / c.axial_pixel);
  std::int64_t nx =
      std::max<std::int64_t>(16, std::lround(c.drawn_field_of_view.x() / c.lateral_pixel));
  std::int64_t ny =
      std::max<std::int64_t>(3, std::lround(c.drawn_field_of_view.y() / c.bscan_spacing));
  nd = std::min(nd, limits.max_depth_samples);
  if (nx * ny * nd > limits.max_voxels) {
    const double scale = std::sqrt(static_cast<double>(limits.max_voxels) / (nx * ny * nd));
    const std::int64_t fx = std::max<std::int64_t>(16, static_cast<std::int64_t>(nx * scale));
    const std::int64_t fy = std::clamp<std::int64_t>(limits.max_voxels / (fx * nd), 3, ny);
    nx = std::clamp<std::int64_t>(limits.max_voxels / (fy * nd), 16, nx);
    ny = fy;
  }
  c.size = {nx, ny, nd};
  c.field_of_view = {nx * c.lateral_pixel, ny * c.bscan_spacing, nd * c.axial_pixel};
  // Rounding to whole pixels moves the field by under a pixel; the limits, by more.
  const Eigen::Vector3d pixel(c.lateral_pixel, c.bscan_spacing, c.axial_pixel);
  c.shrunk = ((c.drawn_field_of_view - c.field_of_view).array() > pixel.array()).any();
  c.voxel_type = std::array<VoxelType, 3>{VoxelType::kUInt8, VoxelType::kUInt16,
                                          VoxelType::kFloat32}[draw.Integer(0, 2)];
  c.depth_fastest = draw.Chance(0.5);
  c.optics = mode == ToolMode::kNoTool && draw.Chance(0.5);

  c.axial_resolution = draw.Uniform(4 * kUm, 12 * kUm);
  c.lateral_resolution = draw.Uniform(10 * kUm, 40 * kUm);
  c.sensitivity_db = draw.Uniform(40, 60);
  c.dynamic_range_db = draw.Uniform(35, 60);
  c.floor_db = draw.Uniform(0, 8);
  c.display_gamma = draw.LogUniform(0.6, 1.6);
  c.display_offset = draw.Chance(0.5) ? 0.0 : draw.Uniform(0.0, 0.15);
  c.saturation_db = draw.Chance(0.5) ? kInf : draw.Uniform(48, 58);
  c.speckle_grain = draw.Uniform(1.0, 2.5);
  c.rolloff_db = draw.Uniform(2, 12);
  c.attenuation_scale = draw.LogUniform(0.6, 1.6);

  if (draw.Chance(0.5)) {
    c.haze_db = draw.Uniform(-50, -30);
    c.haze_attenuation = draw.Uniform(0.0, 300.0);
  } else {
    c.haze_db = -kInf;
    c.haze_attenuation = 0.0;
  }
  if (draw.Chance(0.5)) {
    c.floater_count = draw.Integer(1, 6);
    c.floater_db = draw.Uniform(-42, -28);
    c.floater_shadow_db = draw.Uniform(1, 6);
  }
  if (draw.Chance(0.5)) {
    c.motion_lateral_rms = draw.Uniform(1 * kUm, 5 * kUm);
    c.motion_axial_rms = draw.Uniform(1 * kUm, 5 * kUm);
  }

  if (mode == ToolMode::kTool) {
    c.has_tool = true;
    c.tool.shaft_radius = 0.5 * draw.Uniform(0.1 * kMm, 0.9 * kMm);
    c.tool_elevation = draw.Uniform(10 * kDeg, 80 * kDeg);
    c.tool_azimuth = draw.Uniform(-std::numbers::pi, std::numbers::pi);
    c.tip_in_field = draw.Chance(0.75);
    c.placement = std::array<ToolPlacement, 3>{ToolPlacement::kTouching, ToolPlacement::kNear,
                                               ToolPlacement::kFree}[draw.Integer(0, 2)];
    PlaceTool(draw, &c);
  }
  return c;
}

PhantomOptions ToPhantomOptions(const ScanConditions& c) {
  PhantomOptions o;
  o.kind = c.kind;
  o.seed = c.phantom_seed;
  o.size = c.size;
  o.field_of_view = c.field_of_view;
  o.optics = c.optics;
  o.depth_fastest = c.depth_fastest;
  o.voxel_type = c.voxel_type;
  o.randomize_anatomy = true;
  if (c.has_tool) o.tool = c.tool;
  ScannerModel& s = o.scanner;
  s.axial_resolution = c.axial_resolution;
  s.lateral_resolution = c.lateral_resolution;
  s.sensitivity_db = c.sensitivity_db;
  s.dynamic_range_db = c.dynamic_range_db;
  s.floor_db = c.floor_db;
  s.display_gamma = c.display_gamma;
  s.display_offset = c.display_offset;
  s.saturation_db = c.saturation_db;
  s.speckle_grain = c.speckle_grain;
  s.rolloff_db = c.rolloff_db;
  o.attenuation_scale = c.attenuation_scale;
  o.fluid.haze_db = c.haze_db;
  o.fluid.haze_attenuation = c.haze_attenuation;
  o.fluid.floater_count = c.floater_count;
  o.fluid.floater_radius_min = c.floater_radius_min;
  o.fluid.floater_radius_max = c.floater_radius_max;
  o.fluid.floater_db = c.floater_db;
  o.fluid.floater_shadow_db = c.floater_shadow_db;
  o.motion.lateral_rms = c.motion_lateral_rms;
  o.motion.axial_rms = c.motion_axial_rms;
  return o;
}

ShaftView ShaftInView(const PhantomTool& tool, const Eigen::Vector3d& fov) {
  // The ray p(s) = tip − s·axis for s in [0, 1 m] (the shaft leaves any eye well before).
  const Eigen::Vector3d d = -tool.axis.normalized();
  const Eigen::Vector3d lo(-0.5 * fov.x(), -0.5 * fov.y(), 0.0),
      hi(0.5 * fov.x(), 0.5 * fov.y(), fov.z());
  const std::array<BoxFace, 3> lo_face = {BoxFace::kXMinus, BoxFace::kYMinus, BoxFace::kTop};
  const std::array<BoxFace, 3> hi_face = {BoxFace::kXPlus, BoxFace::kYPlus, BoxFace::kBottom};
  double s0 = 0.0, s1 = 1.0;
  BoxFace exit = BoxFace::kNone;
  for (int a = 0; a < 3; ++a) {
    const double p = tool.tip[a];
    if (std::abs(d[a]) < 1e-15) {
      if (p < lo[a] || p > hi[a]) return {};
      continue;
    }
    double t_lo = (lo[a] - p) / d[a], t_hi = (hi[a] - p) / d[a];
    BoxFace f_hi = hi_face[a];
    if (t_lo > t_hi) {
      std::swap(t_lo, t_hi);
      f_hi = lo_face[a];
    }
    s0 = std::max(s0, t_lo);
    if (t_hi < s1) {
      s1 = t_hi;
      exit = f_hi;
    }
  }
  if (s1 <= s0) return {};
  return {s1 - s0, exit};
}

RandomizedScan MakeRandomizedScan(const ScanConditions& conditions) {
  RandomizedScan out;
  out.conditions = conditions;
  out.phantom = MakePhantom(ToPhantomOptions(conditions));
  if (conditions.has_tool) out.shaft = ShaftInView(conditions.tool, conditions.field_of_view);
  out.description = Describe(conditions);
  return out;
}

std::string Describe(const ScanConditions& c) {
  char buffer[1024];
  int n = std::snprintf(
      buffer, sizeof buffer,
      "%s seed %llu: %.2fx%.2fx%.2f mm%s (%lldx%lldx%lld, %s, depth %s%s), pixels %.1f/%.1f/%.1f "
      "um, PSF %.1f/%.1f um, sens %.0f dB, range %.0f dB floor %.1f gamma %.2f offset %.2f "
      "sat %.0f dB, grain %.2f, roll-off %.1f dB, att x%.2f",
      std::string(ToString(c.kind)).c_str(), static_cast<unsigned long long>(c.seed),
      c.field_of_view.x() / kMm, c.field_of_view.y() / kMm, c.field_of_view.z() / kMm,
      c.shrunk ? " (shrunk)" : "", static_cast<long long>(c.size[0]),
      static_cast<long long>(c.size[1]), static_cast<long long>(c.size[2]),
      std::string(ToString(c.voxel_type)).c_str(), c.depth_fastest ? "fastest" : "last",
      c.optics ? ", optics" : "", c.lateral_pixel / kUm, c.bscan_spacing / kUm, c.axial_pixel / kUm,
      c.axial_resolution / kUm, c.lateral_resolution / kUm, c.sensitivity_db, c.dynamic_range_db,
      c.floor_db, c.display_gamma, c.display_offset, c.saturation_db, c.speckle_grain, c.rolloff_db,
      c.attenuation_scale);
  std::string text(buffer, static_cast<std::size_t>(std::min<int>(n, sizeof buffer - 1)));
  if (c.haze_db > -kInf) {
    std::snprintf(buffer, sizeof buffer, ", haze %.0f dB %.0f/m", c.haze_db, c.haze_attenuation);
    text += buffer;
  }
  if (c.floater_count > 0) {
    std::snprintf(buffer, sizeof buffer, ", %d floaters %.0f dB shadow %.1f dB", c.floater_count,
                  c.floater_db, c.floater_shadow_db);
    text += buffer;
  }
  if (c.motion_lateral_rms > 0 || c.motion_axial_rms > 0) {
    std::snprintf(buffer, sizeof buffer, ", motion %.1f/%.1f um", c.motion_lateral_rms / kUm,
                  c.motion_axial_rms / kUm);
    text += buffer;
  }
  if (c.has_tool) {
    const ShaftView view = ShaftInView(c.tool, c.field_of_view);
    std::snprintf(buffer, sizeof buffer,
                  ", tool d %.2f mm elev %.0f az %.0f deg, tip (%.3f, %.3f, %.3f) mm %s field, %s "
                  "(gap %.0f um), shaft %.2f mm in view via %s",
                  2 * c.tool.shaft_radius / kMm, c.tool_elevation / kDeg, c.tool_azimuth / kDeg,
                  c.tool.tip.x() / kMm, c.tool.tip.y() / kMm, c.tool.tip.z() / kMm,
                  c.tip_in_field ? "in" : "out of", std::string(ToString(c.placement)).c_str(),
                  c.tool_gap / kUm, view.length / kMm, std::string(ToString(view.exit)).c_str());
    text += buffer;
  } else {
    text += ", no tool";
  }
  return text;
}

std::vector<ConditionBin> ConditionBins(const ScanConditions& c) {
  std::vector<ConditionBin> out;
  const auto add = [&](const std::string& condition, int index, const std::string& bin) {
    out.push_back({{static_cast<int>(out.size()), index}, condition, bin});
  };
  // The bin of `value` among `edges` (the last bin closed), labelled in `unit` after dividing
  // by `scale`.
  const auto range = [&](const std::string& condition, double value,
                         const std::vector<double>& edges, const char* unit, double scale) {
    std::size_t i = 0;
    while (i + 2 < edges.size() && value >= edges[i + 1]) ++i;
    char buffer[64];
    std::snprintf(buffer, sizeof buffer, "%g–%g%s%s", edges[i] / scale, edges[i + 1] / scale,
                  *unit ? " " : "", unit);
    add(condition, static_cast<int>(i), buffer);
  };
  const auto on_off = [&](const std::string& condition, bool on) {
    add(condition, on ? 1 : 0, on ? "on" : "off");
  };
  add("eye", c.kind == EyeKind::kAnterior ? 0 : 1, std::string(ToString(c.kind)));
  range("lateral pixel", c.lateral_pixel, {5e-6, 10e-6, 20e-6, 40e-6, 60e-6}, "µm", kUm);
  range("B-scan spacing", c.bscan_spacing, {10e-6, 30e-6, 80e-6, 250e-6}, "µm", kUm);
  range("axial pixel", c.axial_pixel, {3e-6, 6e-6, 9e-6, 12e-6}, "µm", kUm);
  add("field of view", c.shrunk ? 1 : 0, c.shrunk ? "shrunk to the voxel cap" : "as drawn");
  add("voxel type", static_cast<int>(c.voxel_type), std::string(ToString(c.voxel_type)));
  add("axis order", c.depth_fastest ? 0 : 1, c.depth_fastest ? "depth fastest" : "depth last");
  on_off("optics", c.optics);
  on_off("haze", !std::isinf(c.haze_db));
  on_off("floaters", c.floater_count > 0);
  on_off("motion", c.motion_lateral_rms > 0 || c.motion_axial_rms > 0);
  on_off("saturation", !std::isinf(c.saturation_db));
  range("noise (sensitivity)", c.sensitivity_db, {40, 47, 54, 60}, "dB", 1.0);
  range("speckle grain", c.speckle_grain, {1.0, 1.5, 2.0, 2.5}, "× PSF", 1.0);
  range("display gamma", c.display_gamma, {0.6, 0.9, 1.2, 1.6}, "", 1.0);
  if (!c.has_tool) {
    add("tool", 0, "none");
    return out;
  }
  add("tool", 1, "present");
  range("tool diameter", 2 * c.tool.shaft_radius, {0.1e-3, 0.3e-3, 0.6e-3, 0.9e-3}, "mm", kMm);
  range("elevation", c.tool_elevation, {10 * kDeg, 30 * kDeg, 55 * kDeg, 80 * kDeg}, "°", kDeg);
  add("tip", c.tip_in_field ? 0 : 1, c.tip_in_field ? "in the field" : "out of the field");
  add("tool to tissue", static_cast<int>(c.placement), std::string(ToString(c.placement)));
  const BoxFace exit = ShaftInView(c.tool, c.field_of_view).exit;
  add("shaft leaves by", static_cast<int>(exit), std::string(ToString(exit)));
  return out;
}

}  // namespace sclera::test
