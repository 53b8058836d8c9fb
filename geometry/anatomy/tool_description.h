#pragma once

#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

namespace sclera {

/// Tool frame T: origin at the tip (the distal end of the tool's centerline, what OCT
/// localization reports), +z_T along the tool axis from shaft toward tip, so the instrument lies
/// at z_T <= 0 (jaws, a rounded cap or a bevel may reach slightly beyond). x_T is the roll
/// reference (θ4 = 0).
///
/// The shapes a tool's collision geometry is made of. Every shape is given in T; boxes are
/// aligned with the axes of T.
enum class PrimitiveShape { kCylinder, kCone, kSphere, kBox };

/// One solid of a tool's geometry, in the tool frame T. Units: m.
struct ToolPrimitive {
  std::string name;  ///< e.g. "shaft", "body", "jaw_left"; unique within a tool
  PrimitiveShape shape = PrimitiveShape::kCylinder;
  /// Cylinder and cone: the end points of the axis [m]. Sphere and box: the centre, in from_T
  /// (and to_T == from_T).
  Eigen::Vector3d from_T = Eigen::Vector3d::Zero();
  Eigen::Vector3d to_T = Eigen::Vector3d::Zero();
  /// Cylinder: its radius (radius_to == radius). Cone: the radius at from_T and at to_T, each
  /// >= 0, not both 0. Sphere: its radius (radius_to == radius). Box: unused (0) [m].
  double radius = 0;
  double radius_to = 0;
  /// Box: full extents along x_T, y_T, z_T [m]; zero for the other shapes.
  Eigen::Vector3d box_size = Eigen::Vector3d::Zero();

  /// The segment, in T, that BoundingRadius() is measured from: the axis of a cylinder or cone,
  /// the centre (twice) of a sphere, a box's centre line along z_T (its centre ± half its z_T
  /// extent) [m].
  [[nodiscard]] std::array<Eigen::Vector3d, 2> AxisSegment() const;
  /// Largest distance of the primitive's surface from AxisSegment(), so that the capsule of
  /// that segment and this radius encloses the primitive [m]: a cylinder's radius, a cone's
  /// larger radius, a sphere's radius, half a box's diagonal across x_T and y_T.
  [[nodiscard]] double BoundingRadius() const;
  /// The smallest and the largest z_T of the primitive's surface (exact for every shape, also
  /// for a tilted cylinder or cone axis) [m].
  [[nodiscard]] double ProximalZ() const;
  [[nodiscard]] double DistalZ() const;
};

/// What joint 5 (d5) does with a tool.
enum class ToolFunctionKind { kNone, kInject, kGrip, kCut, kAspirate };

/// A tool's function as driven by d5.
struct ToolFunction {
  ToolFunctionKind kind = ToolFunctionKind::kNone;
  double travel = 0;  ///< d5 stroke available to the function [m]; 0 when d5 does not drive it
  /// The file's free-text note on how the function is driven (e.g. "pneumatic, by the
  /// vitrectomy console"); empty when the file gives none.
  std::string unit_note;
};

/// The bevel of a needle or cannula tip.
struct Bevel {
  double angle = 0;  ///< between the bevel face and the tool axis, in (0, π/2) [rad]
  /// Unit normal of the bevel face, in T, pointing out of the lumen (where the opening faces);
  /// roughly perpendicular to z_T.
  Eigen::Vector3d opening_T = Eigen::Vector3d::UnitX();
};

/// A side port through which the tool aspirates (an I/A tip, a vitreous cutter).
struct AspirationPort {
  Eigen::Vector3d position_T = Eigen::Vector3d::Zero();    ///< centre of the port, in T [m]
  Eigen::Vector3d direction_T = Eigen::Vector3d::UnitX();  ///< unit, where the port faces, in T
  double diameter = 0;                                     ///< [m]
};

/// A surgical instrument as its tool file (`data/tools/*.yaml`) describes it, in its tool frame
/// T, SI units.
struct ToolDescription {
  std::string name;
  std::string description;
  /// Radius of the straight tube ending at the tip: what OCT localization fits [m].
  double shaft_radius = 0;
  /// The shaft tube runs from z_T = -shaft_length to 0 [m].
  double shaft_length = 0;
  /// The shaft tube first (name "shaft", a cylinder from (0, 0, -shaft_length) to the origin),
  /// then the file's other parts in file order.
  std::vector<ToolPrimitive> parts;
  ToolFunction function;
  std::optional<Bevel> bevel;
  std::optional<AspirationPort> aspiration_port;

  /// From the most proximal point of the parts to the most distal, along z_T [m].
  [[nodiscard]] double TotalLength() const;
  /// The part called `name`, or nullptr.
  [[nodiscard]] const ToolPrimitive* part(std::string_view part_name) const;
};

/// Parts and ports may reach at most this far distal of the tip, z_T <= kMaxDistalReach [m].
inline constexpr double kMaxDistalReach = 1e-3;

/// Reads and validates a tool file (format: see the comment at the top of data/tools/*.yaml).
/// Lengths carry length units, angles angle units; directions are plain numbers (normalized
/// here).
/// @throws SchemaError (a std::runtime_error) listing every problem at once as
///         "file:line:column: field: problem" — unknown or missing fields, missing or wrong
///         units, non-positive sizes, degenerate cones and axes, zero directions, parts or ports
///         more than 1 mm distal of the tip, duplicated part names, a bevel angle outside
///         (0, 90) deg, an unknown function kind, a negative travel; and when the file cannot be
///         read or is not valid YAML.
[[nodiscard]] ToolDescription LoadToolDescription(const std::filesystem::path& file);

/// The same from YAML text; `file_label` names it in messages.
/// @throws SchemaError as LoadToolDescription.
[[nodiscard]] ToolDescription ParseToolDescription(std::string_view yaml_text,
                                                   const std::string& file_label);

/// Resolves a --tool argument: an existing path, or a bare name (no folder; ".yaml" may be
/// left out) looked up as <data_dir>/tools/<name>.yaml.
/// @throws std::invalid_argument naming what was looked for (and the tools data_dir holds)
///         when neither exists.
[[nodiscard]] std::filesystem::path ResolveToolFile(const std::string& name_or_path,
                                                    const std::filesystem::path& data_dir);

/// "cylinder", "cone", "sphere", "box" (the file's spelling).
[[nodiscard]] std::string_view ToString(PrimitiveShape shape);
/// "none", "inject", "grip", "cut", "aspirate" (the file's spelling).
[[nodiscard]] std::string_view ToString(ToolFunctionKind kind);

}  // namespace sclera
