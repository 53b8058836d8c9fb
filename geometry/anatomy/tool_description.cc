#include "geometry/anatomy/tool_description.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <set>
#include <stdexcept>
#include <system_error>

#include <fmt/format.h>

#include "geometry/io/units.h"
#include "geometry/io/yaml_reader.h"

namespace sclera {
namespace {

constexpr std::string_view kShaftName = "shaft";

bool AllFinite(const Eigen::Vector3d& v) { return v.allFinite(); }

Eigen::Vector3d ToVector3(const std::vector<double>& v) { return {v[0], v[1], v[2]}; }

std::string Millimetres(double metres) { return fmt::format("{:g} mm", metres * 1e3); }

// Records a problem unless `value` is strictly positive (NaN: already reported as malformed).
void RequirePositive(const YamlField& parent, std::string_view key, double value) {
  if (std::isnan(value)) return;
  if (!(value > 0.0)) parent.Child(key).Fail("must be greater than zero");
}

// How far a disc of radius r perpendicular to the unit axis u reaches along z_T on either side
// of its centre.
double DiscZExtent(const Eigen::Vector3d& from, const Eigen::Vector3d& to, double r) {
  const Eigen::Vector3d axis = to - from;
  const double length = axis.norm();
  if (!(length > 0.0)) return r;
  const double uz = axis.z() / length;
  return r * std::sqrt(std::max(0.0, 1.0 - uz * uz));
}

// The point list `key` in T, as lengths.
Eigen::Vector3d ReadPoint(const YamlField& field, std::string_view key) {
  return ToVector3(field.QuantityList(key, 3, dim::kLength));
}

// The direction `key` (plain numbers), normalized; records a zero vector.
Eigen::Vector3d ReadDirection(const YamlField& field, std::string_view key) {
  Eigen::Vector3d v = ToVector3(field.QuantityList(key, 3, dim::kDimensionless));
  if (!AllFinite(v)) return v;
  const double norm = v.norm();
  if (!(norm > 0.0)) {
    field.Child(key).Fail("direction must not be zero");
    return Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  }
  return v / norm;
}

// Records a problem at `field.key` when a point or surface at `z` lies further distal than the
// tip allows.
void RequireNotBeyondTip(const YamlField& field, std::string_view key, double z,
                         std::string_view what) {
  if (std::isnan(z) || z <= kMaxDistalReach) return;
  field.Child(key).Fail(
      fmt::format("{} reaches z_T = {}, more than {} distal of the tip (the tool lies at z_T <= 0)",
                  what, Millimetres(z), Millimetres(kMaxDistalReach)));
}

void ReadAxis(const YamlField& field, ToolPrimitive* part) {
  part->from_T = ReadPoint(field, "from");
  part->to_T = ReadPoint(field, "to");
  if (AllFinite(part->from_T) && AllFinite(part->to_T) &&
      !((part->to_T - part->from_T).norm() > 0.0)) {
    field.Child("to").Fail("axis has zero length (to equals from)");
  }
}

ToolPrimitive ReadPart(const YamlField& field) {
  ToolPrimitive part;
  if (!field.IsMap()) {
    (void)field.ExpectMap({});  // records "expected a map of fields"
    return part;
  }
  const std::string shape =
      field.Has("shape") ? field.String("shape", {"cylinder", "cone", "sphere", "box"}) : "";
  if (shape == "cylinder") {
    (void)field.ExpectMap({"name", "shape", "from", "to", "radius"});
    part.shape = PrimitiveShape::kCylinder;
  } else if (shape == "cone") {
    (void)field.ExpectMap({"name", "shape", "from", "to", "radius", "radius_to"});
    part.shape = PrimitiveShape::kCone;
  } else if (shape == "sphere") {
    (void)field.ExpectMap({"name", "shape", "center", "radius"});
    part.shape = PrimitiveShape::kSphere;
  } else if (shape == "box") {
    (void)field.ExpectMap({"name", "shape", "center", "size"});
    part.shape = PrimitiveShape::kBox;
  } else {
    // Shape missing or unknown: check the keys against every shape's, and name the shape.
    (void)field.ExpectMap({"name", "shape", "from", "to", "radius", "radius_to", "center", "size"});
    if (!field.Has("shape")) (void)field.Child("shape");  // records "missing field"
    part.name = field.String("name");
    return part;
  }
  part.name = field.String("name");
  if (part.name.empty() && field.Has("name")) field.Child("name").Fail("must not be empty");

  switch (part.shape) {
    case PrimitiveShape::kCylinder: {
      ReadAxis(field, &part);
      part.radius = field.Quantity("radius", dim::kLength);
      RequirePositive(field, "radius", part.radius);
      part.radius_to = part.radius;
      const double s = DiscZExtent(part.from_T, part.to_T, part.radius);
      const bool to_is_distal = part.to_T.z() >= part.from_T.z();
      RequireNotBeyondTip(field, to_is_distal ? "to" : "from",
                          std::max(part.from_T.z(), part.to_T.z()) + s, "the cylinder");
      break;
    }
    case PrimitiveShape::kCone: {
      ReadAxis(field, &part);
      part.radius = field.Quantity("radius", dim::kLength);
      part.radius_to = field.Quantity("radius_to", dim::kLength);
      if (!std::isnan(part.radius) && part.radius < 0.0) {
        field.Child("radius").Fail("must not be negative");
      }
      if (!std::isnan(part.radius_to) && part.radius_to < 0.0) {
        field.Child("radius_to").Fail("must not be negative");
      }
      if (part.radius == 0.0 && part.radius_to == 0.0) {
        field.Child("radius_to").Fail("a cone needs a radius greater than zero at one end");
      }
      const double z_from =
          part.from_T.z() + DiscZExtent(part.from_T, part.to_T, std::max(0.0, part.radius));
      const double z_to =
          part.to_T.z() + DiscZExtent(part.from_T, part.to_T, std::max(0.0, part.radius_to));
      RequireNotBeyondTip(field, z_to >= z_from ? "to" : "from", std::max(z_from, z_to),
                          "the cone");
      break;
    }
    case PrimitiveShape::kSphere: {
      part.from_T = ReadPoint(field, "center");
      part.to_T = part.from_T;
      part.radius = field.Quantity("radius", dim::kLength);
      RequirePositive(field, "radius", part.radius);
      part.radius_to = part.radius;
      RequireNotBeyondTip(field, "center", part.from_T.z() + std::max(0.0, part.radius),
                          "the sphere");
      break;
    }
    case PrimitiveShape::kBox: {
      part.from_T = ReadPoint(field, "center");
      part.to_T = part.from_T;
      part.box_size = ToVector3(field.QuantityList("size", 3, dim::kLength));
      if (AllFinite(part.box_size) && !(part.box_size.array() > 0.0).all()) {
        field.Child("size").Fail("every extent must be greater than zero");
      }
      RequireNotBeyondTip(field, "center", part.from_T.z() + std::max(0.0, 0.5 * part.box_size.z()),
                          "the box");
      break;
    }
  }
  return part;
}

ToolFunction ReadFunction(const YamlField& field) {
  ToolFunction function;
  if (!field.ExpectMap({"kind", "travel", "note"})) return function;
  const std::string kind = field.String("kind", {"none", "inject", "grip", "cut", "aspirate"});
  if (kind == "inject") function.kind = ToolFunctionKind::kInject;
  if (kind == "grip") function.kind = ToolFunctionKind::kGrip;
  if (kind == "cut") function.kind = ToolFunctionKind::kCut;
  if (kind == "aspirate") function.kind = ToolFunctionKind::kAspirate;
  function.travel = field.Quantity("travel", dim::kLength);
  if (!std::isnan(function.travel)) {
    if (function.travel < 0.0) {
      field.Child("travel").Fail("must not be negative");
    } else if (kind == "none" && function.travel > 0.0) {
      field.Child("travel").Fail("a tool without a function (kind: none) has no d5 travel");
    }
  }
  if (field.Has("note")) function.unit_note = field.String("note");
  return function;
}

Bevel ReadBevel(const YamlField& field) {
  Bevel bevel;
  if (!field.ExpectMap({"angle", "opening"})) return bevel;
  bevel.angle = field.Quantity("angle", dim::kAngle);
  if (!std::isnan(bevel.angle) && !(bevel.angle > 0.0 && bevel.angle < std::numbers::pi / 2.0)) {
    field.Child("angle").Fail("must lie in (0, 90) deg");
  }
  bevel.opening_T = ReadDirection(field, "opening");
  return bevel;
}

AspirationPort ReadPort(const YamlField& field) {
  AspirationPort port;
  if (!field.ExpectMap({"position", "direction", "diameter"})) return port;
  port.position_T = ReadPoint(field, "position");
  RequireNotBeyondTip(field, "position", port.position_T.z(), "the port");
  port.direction_T = ReadDirection(field, "direction");
  port.diameter = field.Quantity("diameter", dim::kLength);
  RequirePositive(field, "diameter", port.diameter);
  return port;
}

ToolDescription Read(const YamlReader& reader) {
  ToolDescription tool;
  const YamlField root = reader.root();
  if (root.ExpectMap(
          {"name", "description", "shaft", "parts", "function", "bevel", "aspiration_port"})) {
    tool.name = root.String("name");
    if (tool.name.empty() && root.Has("name")) root.Child("name").Fail("must not be empty");
    tool.description = root.String("description");

    const YamlField shaft = root.Child("shaft");
    if (shaft.ExpectMap({"radius", "length"})) {
      tool.shaft_radius = shaft.Quantity("radius", dim::kLength);
      RequirePositive(shaft, "radius", tool.shaft_radius);
      tool.shaft_length = shaft.Quantity("length", dim::kLength);
      RequirePositive(shaft, "length", tool.shaft_length);
    }
    ToolPrimitive shaft_part;
    shaft_part.name = std::string(kShaftName);
    shaft_part.shape = PrimitiveShape::kCylinder;
    shaft_part.from_T = Eigen::Vector3d(0.0, 0.0, -tool.shaft_length);
    shaft_part.to_T = Eigen::Vector3d::Zero();
    shaft_part.radius = tool.shaft_radius;
    shaft_part.radius_to = tool.shaft_radius;
    tool.parts.push_back(shaft_part);

    std::set<std::string> names = {std::string(kShaftName)};
    for (const YamlField& part_field : root.Sequence("parts")) {
      ToolPrimitive part = ReadPart(part_field);
      if (!part.name.empty() && !names.insert(part.name).second) {
        part_field.Child("name").Fail(
            part.name == kShaftName
                ? "part name 'shaft' is taken by the shaft tube (given by the shaft field)"
                : "part name '" + part.name + "' given twice");
      }
      tool.parts.push_back(std::move(part));
    }

    tool.function = ReadFunction(root.Child("function"));
    if (root.Has("bevel")) tool.bevel = ReadBevel(root.Child("bevel"));
    if (root.Has("aspiration_port")) {
      tool.aspiration_port = ReadPort(root.Child("aspiration_port"));
    }
  }
  reader.ThrowIfErrors();
  return tool;
}

std::string KnownTools(const std::filesystem::path& folder) {
  std::vector<std::string> names;
  std::error_code ec;
  for (std::filesystem::directory_iterator it(folder, ec), end; !ec && it != end;
       it.increment(ec)) {
    if (it->path().extension() == ".yaml") names.push_back(it->path().stem().string());
  }
  std::sort(names.begin(), names.end());
  std::string known;
  for (const std::string& n : names) known += (known.empty() ? "" : ", ") + n;
  return known.empty() ? "none" : known;
}

}  // namespace

std::array<Eigen::Vector3d, 2> ToolPrimitive::AxisSegment() const {
  if (shape == PrimitiveShape::kBox) {
    const Eigen::Vector3d half_z(0.0, 0.0, 0.5 * box_size.z());
    return {from_T - half_z, from_T + half_z};
  }
  if (shape == PrimitiveShape::kSphere) return {from_T, from_T};
  return {from_T, to_T};
}

double ToolPrimitive::BoundingRadius() const {
  switch (shape) {
    case PrimitiveShape::kCylinder:
    case PrimitiveShape::kSphere:
      return radius;
    case PrimitiveShape::kCone:
      return std::max(radius, radius_to);
    case PrimitiveShape::kBox:
      return 0.5 * std::hypot(box_size.x(), box_size.y());
  }
  return 0.0;
}

double ToolPrimitive::ProximalZ() const {
  switch (shape) {
    case PrimitiveShape::kCylinder:
    case PrimitiveShape::kCone:
      return std::min(from_T.z() - DiscZExtent(from_T, to_T, radius),
                      to_T.z() - DiscZExtent(from_T, to_T, radius_to));
    case PrimitiveShape::kSphere:
      return from_T.z() - radius;
    case PrimitiveShape::kBox:
      return from_T.z() - 0.5 * box_size.z();
  }
  return from_T.z();
}

double ToolPrimitive::DistalZ() const {
  switch (shape) {
    case PrimitiveShape::kCylinder:
    case PrimitiveShape::kCone:
      return std::max(from_T.z() + DiscZExtent(from_T, to_T, radius),
                      to_T.z() + DiscZExtent(from_T, to_T, radius_to));
    case PrimitiveShape::kSphere:
      return from_T.z() + radius;
    case PrimitiveShape::kBox:
      return from_T.z() + 0.5 * box_size.z();
  }
  return from_T.z();
}

double ToolDescription::TotalLength() const {
  if (parts.empty()) return 0.0;
  double proximal = std::numeric_limits<double>::infinity();
  double distal = -std::numeric_limits<double>::infinity();
  for (const ToolPrimitive& p : parts) {
    proximal = std::min(proximal, p.ProximalZ());
    distal = std::max(distal, p.DistalZ());
  }
  return distal - proximal;
}

const ToolPrimitive* ToolDescription::part(std::string_view part_name) const {
  for (const ToolPrimitive& p : parts) {
    if (p.name == part_name) return &p;
  }
  return nullptr;
}

ToolDescription LoadToolDescription(const std::filesystem::path& file) {
  return Read(YamlReader(file));
}

ToolDescription ParseToolDescription(std::string_view yaml_text, const std::string& file_label) {
  return Read(YamlReader(yaml_text, file_label));
}

std::filesystem::path ResolveToolFile(const std::string& name_or_path,
                                      const std::filesystem::path& data_dir) {
  namespace fs = std::filesystem;
  if (name_or_path.empty()) {
    throw std::invalid_argument(
        "empty tool name (expected a tool file or one of: " + KnownTools(data_dir / "tools") + ")");
  }
  const fs::path given(name_or_path);
  std::error_code ec;
  if (fs::is_regular_file(given, ec)) return given;
  if (fs::exists(given, ec)) {
    throw std::invalid_argument("tool '" + name_or_path + "' is not a file");
  }
  const bool bare = given.parent_path().empty() && name_or_path != "." && name_or_path != "..";
  if (!bare) {
    throw std::invalid_argument("tool file '" + name_or_path + "' does not exist");
  }
  const fs::path candidate =
      data_dir / "tools" /
      (given.extension() == ".yaml" ? given : fs::path(name_or_path + ".yaml"));
  if (fs::is_regular_file(candidate, ec)) return candidate;
  throw std::invalid_argument("tool '" + name_or_path + "': no such file, and no tool file '" +
                              candidate.string() + "' (tools in " + (data_dir / "tools").string() +
                              ": " + KnownTools(data_dir / "tools") + ")");
}

std::string_view ToString(PrimitiveShape shape) {
  switch (shape) {
    case PrimitiveShape::kCylinder:
      return "cylinder";
    case PrimitiveShape::kCone:
      return "cone";
    case PrimitiveShape::kSphere:
      return "sphere";
    case PrimitiveShape::kBox:
      return "box";
  }
  return "unknown";
}

std::string_view ToString(ToolFunctionKind kind) {
  switch (kind) {
    case ToolFunctionKind::kNone:
      return "none";
    case ToolFunctionKind::kInject:
      return "inject";
    case ToolFunctionKind::kGrip:
      return "grip";
    case ToolFunctionKind::kCut:
      return "cut";
    case ToolFunctionKind::kAspirate:
      return "aspirate";
  }
  return "unknown";
}

}  // namespace sclera
