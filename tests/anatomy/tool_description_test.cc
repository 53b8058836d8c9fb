#include "geometry/anatomy/tool_description.h"

#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "geometry/io/yaml_reader.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

using ::testing::ContainsRegex;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

constexpr double kMm = 1e-3;
constexpr double kDeg = std::numbers::pi / 180.0;

// Nominal outer diameters from the standard needle-gauge table, with a tolerance band wide
// enough for the tables' rounding (25 G 0.514 mm, 23 G 0.641 mm; the finest tabulated gauge,
// 34 G, is 0.165 mm).
constexpr double k25GaugeOdMin = 0.50 * kMm;
constexpr double k25GaugeOdMax = 0.52 * kMm;
constexpr double k23GaugeOdMin = 0.63 * kMm;
constexpr double k23GaugeOdMax = 0.65 * kMm;
constexpr double k34GaugeOd = 0.165 * kMm;

constexpr std::array<const char*, 4> kToolNames = {"nanocannula_48g", "forceps", "vitreous_cutter",
                                                   "ia_handpiece"};

std::filesystem::path ToolFile(const std::string& name) {
  return test::DataDir() / "tools" / (name + ".yaml");
}

// Radial distance of a point from the tool axis z_T.
double RadialDistance(const Eigen::Vector3d& p_T) { return std::hypot(p_T.x(), p_T.y()); }

TEST(ToolFiles, AllFourLoadWithTheShaftFirstEndingAtTheTip) {
  for (const char* name : kToolNames) {
    SCOPED_TRACE(name);
    const ToolDescription tool = LoadToolDescription(ToolFile(name));
    EXPECT_EQ(tool.name, name);
    EXPECT_FALSE(tool.description.empty());
    ASSERT_FALSE(tool.parts.empty());

    const ToolPrimitive& shaft = tool.parts[0];
    EXPECT_EQ(shaft.name, "shaft");
    EXPECT_EQ(shaft.shape, PrimitiveShape::kCylinder);
    EXPECT_EQ(shaft.to_T, Eigen::Vector3d::Zero());
    EXPECT_EQ(shaft.from_T, Eigen::Vector3d(0, 0, -tool.shaft_length));
    EXPECT_GT(tool.shaft_length, 0.0);
    EXPECT_GT(tool.shaft_radius, 0.0);
    EXPECT_EQ(shaft.radius, tool.shaft_radius);

    for (const ToolPrimitive& part : tool.parts) {
      SCOPED_TRACE(part.name);
      EXPECT_LE(part.DistalZ(), 1 * kMm);
      EXPECT_GT(part.BoundingRadius(), 0.0);
      EXPECT_GE(part.radius, 0.0);
      EXPECT_GE(part.radius_to, 0.0);
      if (part.shape == PrimitiveShape::kBox) {
        EXPECT_TRUE((part.box_size.array() > 0).all());
      }
      if (part.shape != PrimitiveShape::kBox && part.shape != PrimitiveShape::kCone) {
        EXPECT_GT(part.radius, 0.0);
      }
    }
    if (tool.aspiration_port) {
      EXPECT_LE(tool.aspiration_port->position_T.z(), 1 * kMm);
      EXPECT_NEAR(tool.aspiration_port->direction_T.norm(), 1.0, 1e-12);
    }
    // Intraocular instruments reach about 30–35 mm beyond their hub.
    EXPECT_GE(tool.TotalLength(), 30 * kMm);
    EXPECT_LE(tool.TotalLength(), 35 * kMm);
    EXPECT_GE(tool.function.travel, 0.0);
  }
}

TEST(ToolFiles, NanoCannulaHasABevelledFineTipOnA25GaugeTube) {
  const ToolDescription tool = LoadToolDescription(ToolFile("nanocannula_48g"));
  EXPECT_EQ(tool.function.kind, ToolFunctionKind::kInject);
  EXPECT_GT(tool.function.travel, 0.0);
  ASSERT_TRUE(tool.bevel.has_value());
  EXPECT_GT(tool.bevel->angle, 0.0);
  EXPECT_LT(tool.bevel->angle, 90 * kDeg);
  EXPECT_NEAR(tool.bevel->opening_T.norm(), 1.0, 1e-12);
  // The tip is finer than any tabulated gauge.
  EXPECT_LT(2 * tool.shaft_radius, k34GaugeOd);
  const ToolPrimitive* body = tool.part("body");
  ASSERT_NE(body, nullptr);
  EXPECT_GE(2 * body->BoundingRadius(), k25GaugeOdMin);
  EXPECT_LE(2 * body->BoundingRadius(), k25GaugeOdMax);
  EXPECT_FALSE(tool.aspiration_port.has_value());
}

TEST(ToolFiles, ForcepsHaveTwoClosedJawsAtTheEndOfA23GaugeTube) {
  const ToolDescription tool = LoadToolDescription(ToolFile("forceps"));
  EXPECT_EQ(tool.function.kind, ToolFunctionKind::kGrip);
  EXPECT_GT(tool.function.travel, 0.0);
  EXPECT_GE(2 * tool.shaft_radius, k23GaugeOdMin);
  EXPECT_LE(2 * tool.shaft_radius, k23GaugeOdMax);
  int jaws = 0;
  for (const ToolPrimitive& part : tool.parts) {
    if (part.name.rfind("jaw", 0) != 0) continue;
    ++jaws;
    SCOPED_TRACE(part.name);
    EXPECT_EQ(part.shape, PrimitiveShape::kBox);
    // Closed: the jaws' cross-section stays within the tube's, and they reach past its end.
    const Eigen::Vector3d half = 0.5 * part.box_size;
    for (const double sx : {-1.0, 1.0}) {
      for (const double sy : {-1.0, 1.0}) {
        EXPECT_LE(std::hypot(part.from_T.x() + sx * half.x(), part.from_T.y() + sy * half.y()),
                  tool.shaft_radius);
      }
    }
    EXPECT_GT(part.DistalZ(), 0.0);
    EXPECT_LT(part.ProximalZ(), 0.0);
  }
  EXPECT_EQ(jaws, 2);
}

// A rounded tip: a sphere of the shaft's radius centred on the end of the shaft.
bool HasRoundedTip(const ToolDescription& tool) {
  for (const ToolPrimitive& part : tool.parts) {
    if (part.shape == PrimitiveShape::kSphere && part.from_T.norm() < 1e-9 &&
        std::abs(part.radius - tool.shaft_radius) < 1e-9) {
      return true;
    }
  }
  return false;
}

// The port lies on the shaft's surface, faces radially outward, and lies wholly behind the
// end of the cylindrical shaft.
void ExpectSidePortOnTheShaft(const ToolDescription& tool) {
  ASSERT_TRUE(tool.aspiration_port.has_value());
  const AspirationPort& port = *tool.aspiration_port;
  EXPECT_NEAR(RadialDistance(port.position_T), tool.shaft_radius, 1e-9);
  EXPECT_NEAR(port.direction_T.z(), 0.0, 1e-12);
  EXPECT_GT(port.direction_T.dot(Eigen::Vector3d(port.position_T.x(), port.position_T.y(), 0)),
            0.0);
  EXPECT_LT(port.position_T.z() + 0.5 * port.diameter, 0.0);
  EXPECT_GT(port.position_T.z(), -1 * kMm);  // near the tip
  EXPECT_LT(port.diameter, 2 * tool.shaft_radius);
}

TEST(ToolFiles, VitreousCutterHasAPortSetBackFromItsRoundedTip) {
  const ToolDescription tool = LoadToolDescription(ToolFile("vitreous_cutter"));
  EXPECT_EQ(tool.function.kind, ToolFunctionKind::kCut);
  EXPECT_GE(2 * tool.shaft_radius, k25GaugeOdMin);
  EXPECT_LE(2 * tool.shaft_radius, k25GaugeOdMax);
  EXPECT_TRUE(HasRoundedTip(tool));
  ExpectSidePortOnTheShaft(tool);
  EXPECT_FALSE(tool.bevel.has_value());
}

TEST(ToolFiles, IaHandpieceAspiratesThroughASidePortInFrontOfItsSleeve) {
  const ToolDescription tool = LoadToolDescription(ToolFile("ia_handpiece"));
  EXPECT_EQ(tool.function.kind, ToolFunctionKind::kAspirate);
  EXPECT_TRUE(HasRoundedTip(tool));
  ExpectSidePortOnTheShaft(tool);
  EXPECT_NEAR(tool.aspiration_port->diameter, 0.3 * kMm, 0.05 * kMm);
  const ToolPrimitive* sleeve = tool.part("sleeve");
  ASSERT_NE(sleeve, nullptr);
  EXPECT_GT(sleeve->BoundingRadius(), tool.shaft_radius);
  // The whole sleeve, its tapered end included, stays behind the port.
  for (const ToolPrimitive& part : tool.parts) {
    if (part.name.rfind("sleeve", 0) != 0) continue;
    EXPECT_LT(part.DistalZ(),
              tool.aspiration_port->position_T.z() - 0.5 * tool.aspiration_port->diameter);
  }
}

TEST(ToolPrimitive, BoundsAndExtentsFollowTheShape) {
  ToolPrimitive cylinder;
  cylinder.shape = PrimitiveShape::kCylinder;
  cylinder.to_T = Eigen::Vector3d(1 * kMm, 0, 1 * kMm);  // 45° to z_T
  cylinder.radius = cylinder.radius_to = 0.1 * kMm;
  EXPECT_DOUBLE_EQ(cylinder.BoundingRadius(), 0.1 * kMm);
  // The end discs reach r·sin 45° above and below their centres along z_T.
  EXPECT_NEAR(cylinder.ProximalZ(), -0.1 * kMm * std::sqrt(0.5), 1e-15);
  EXPECT_NEAR(cylinder.DistalZ(), 1 * kMm + 0.1 * kMm * std::sqrt(0.5), 1e-15);

  ToolPrimitive cone;
  cone.shape = PrimitiveShape::kCone;
  cone.from_T = Eigen::Vector3d(0, 0, -2 * kMm);
  cone.radius = 0.3 * kMm;
  cone.radius_to = 0.0;
  EXPECT_DOUBLE_EQ(cone.BoundingRadius(), 0.3 * kMm);
  EXPECT_DOUBLE_EQ(cone.ProximalZ(), -2 * kMm);
  EXPECT_DOUBLE_EQ(cone.DistalZ(), 0.0);

  ToolPrimitive box;
  box.shape = PrimitiveShape::kBox;
  box.from_T = box.to_T = Eigen::Vector3d(0, 0, 0.2 * kMm);
  box.box_size = Eigen::Vector3d(0.3 * kMm, 0.4 * kMm, 1 * kMm);
  EXPECT_DOUBLE_EQ(box.BoundingRadius(), 0.25 * kMm);  // half of the 0.3-0.4-0.5 diagonal
  const auto [a, b] = box.AxisSegment();
  EXPECT_NEAR((a - Eigen::Vector3d(0, 0, -0.3 * kMm)).norm(), 0.0, 1e-15);
  EXPECT_NEAR((b - Eigen::Vector3d(0, 0, 0.7 * kMm)).norm(), 0.0, 1e-15);
  EXPECT_NEAR(box.ProximalZ(), -0.3 * kMm, 1e-15);
  EXPECT_NEAR(box.DistalZ(), 0.7 * kMm, 1e-15);

  ToolPrimitive sphere;
  sphere.shape = PrimitiveShape::kSphere;
  sphere.radius = sphere.radius_to = 0.25 * kMm;
  EXPECT_DOUBLE_EQ(sphere.BoundingRadius(), 0.25 * kMm);
  EXPECT_DOUBLE_EQ(sphere.DistalZ(), 0.25 * kMm);
}

// ---- Malformed files ------------------------------------------------------------------------

// A valid tool file using every field; the malformed cases edit it.
constexpr const char* kBaseTool = R"(name: test_tool
description: "a tool for tests"
shaft: {radius: 0.257 mm, length: 30 mm}
parts:
  - {name: cap, shape: sphere, center: [0 mm, 0 mm, 0 mm], radius: 0.257 mm}
  - {name: collar, shape: cone, from: [0 mm, 0 mm, -32 mm], to: [0 mm, 0 mm, -30 mm], radius: 0.5 mm, radius_to: 0.257 mm}
  - {name: jaw, shape: box, center: [0 mm, 0 mm, 0.2 mm], size: [0.1 mm, 0.2 mm, 0.6 mm]}
function: {kind: grip, travel: 1 mm}
bevel: {angle: 30 deg, opening: [2, 0, 0]}
aspiration_port: {position: [0.257 mm, 0 mm, -0.3 mm], direction: [0, 3, 0], diameter: 0.3 mm}
)";

// `text` with the first occurrence of `from` replaced by `to`.
std::string Edited(std::string text, const std::string& from, const std::string& to) {
  const auto at = text.find(from);
  EXPECT_NE(at, std::string::npos) << "fixture text not found: " << from;
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

// "line:column" (1-based) of the first occurrence of `needle` in `text`, moved `skip` characters
// to the right (to point into the needle).
std::string MarkOf(const std::string& text, const std::string& needle, std::size_t skip = 0) {
  std::istringstream in(text);
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (const auto col = line.find(needle); col != std::string::npos) {
      return std::to_string(n) + ":" + std::to_string(col + skip + 1);
    }
  }
  ADD_FAILURE() << "not in the text: " << needle;
  return "?:?";
}

std::string RegexEscape(const std::string& s) {
  static const std::regex kSpecial(R"([.^$|()\[\]{}*+?\\])");
  return std::regex_replace(s, kSpecial, R"(\$&)");
}

std::filesystem::path WriteTool(const std::string& file_name, const std::string& text) {
  const std::filesystem::path file = test::TempDir("tool_description") / file_name;
  std::ofstream(file) << text;
  return file;
}

// The problems reported when loading `file`; none when it loads.
std::vector<std::string> ProblemsOf(const std::filesystem::path& file) {
  try {
    (void)LoadToolDescription(file);
  } catch (const SchemaError& e) {
    return e.problems();
  }
  return {};
}

// A matcher for one problem: "<file>:<mark>: <field>: <message regex>".
::testing::Matcher<std::string> Problem(const std::filesystem::path& file, const std::string& mark,
                                        const std::string& field, const std::string& message) {
  return ContainsRegex("^" + RegexEscape(file.string()) + ":" + mark + ": " + RegexEscape(field) +
                       ": " + message);
}

TEST(ToolDescription, TheBaseFixtureLoadsAndNormalizesItsDirections) {
  const ToolDescription tool = LoadToolDescription(WriteTool("base.yaml", kBaseTool));
  ASSERT_EQ(tool.parts.size(), 4u);
  EXPECT_EQ(tool.parts[0].name, "shaft");
  EXPECT_EQ(tool.parts[1].name, "cap");
  EXPECT_EQ(tool.parts[2].shape, PrimitiveShape::kCone);
  EXPECT_DOUBLE_EQ(tool.parts[2].radius, 0.5 * kMm);
  EXPECT_DOUBLE_EQ(tool.parts[2].radius_to, 0.257 * kMm);
  EXPECT_EQ(tool.parts[3].box_size, Eigen::Vector3d(0.1 * kMm, 0.2 * kMm, 0.6 * kMm));
  EXPECT_EQ(tool.function.kind, ToolFunctionKind::kGrip);
  EXPECT_DOUBLE_EQ(tool.function.travel, 1 * kMm);
  ASSERT_TRUE(tool.bevel && tool.aspiration_port);
  EXPECT_DOUBLE_EQ(tool.bevel->angle, 30 * kDeg);
  EXPECT_EQ(tool.bevel->opening_T, Eigen::Vector3d::UnitX());
  EXPECT_EQ(tool.aspiration_port->direction_T, Eigen::Vector3d::UnitY());
  // From the collar's proximal end at -32 mm to the jaw's distal face at +0.5 mm.
  EXPECT_NEAR(tool.TotalLength(), 32.5 * kMm, 1e-12);
}

TEST(ToolDescription, UnknownKeyIsNamedWithItsPosition) {
  const std::string text = Edited(kBaseTool, "radius: 0.257 mm}\n  - {name: collar",
                                  "radius: 0.257 mm, colour: red}\n  - {name: collar");
  const auto file = WriteTool("unknown_key.yaml", text);
  EXPECT_THAT(
      ProblemsOf(file),
      ElementsAre(Problem(file, MarkOf(text, "colour"), "parts[0].colour",
                          "unknown field \\(expected one of: name, shape, center, radius\\)")));
}

TEST(ToolDescription, MissingFieldIsNamed) {
  const std::string text = Edited(kBaseTool, "{kind: grip, travel: 1 mm}", "{kind: grip}");
  const auto file = WriteTool("missing_field.yaml", text);
  EXPECT_THAT(ProblemsOf(file),
              ElementsAre(Problem(file, "[0-9]+:[0-9]+", "function.travel", "missing field")));
}

TEST(ToolDescription, MissingUnitIsAnError) {
  const std::string text = Edited(kBaseTool, "length: 30 mm", "length: 30");
  const auto file = WriteTool("missing_unit.yaml", text);
  EXPECT_THAT(ProblemsOf(file), ElementsAre(Problem(file, MarkOf(text, "30}"), "shaft.length",
                                                    "'30' is a plain number, expected a length")));
}

TEST(ToolDescription, AnAngleWhereALengthIsExpectedIsAnError) {
  const std::string text = Edited(kBaseTool, "radius: 0.5 mm", "radius: 0.5 deg");
  const auto file = WriteTool("wrong_dimension.yaml", text);
  EXPECT_THAT(ProblemsOf(file),
              ElementsAre(Problem(file, MarkOf(text, "0.5 deg"), "parts[1].radius",
                                  "'0.5 deg' is an angle .*expected a length")));
}

TEST(ToolDescription, LengthsInDirectionsAndLengthsForAnglesAreErrors) {
  {
    const std::string text = Edited(kBaseTool, "opening: [2, 0, 0]", "opening: [2 mm, 0, 0]");
    const auto file = WriteTool("direction_unit.yaml", text);
    EXPECT_THAT(ProblemsOf(file),
                ElementsAre(Problem(file, MarkOf(text, "2 mm, 0, 0]"), "bevel.opening[0]",
                                    "'2 mm' is a length .*expected a plain number")));
  }
  {
    const std::string text = Edited(kBaseTool, "angle: 30 deg", "angle: 30 mm");
    const auto file = WriteTool("angle_unit.yaml", text);
    EXPECT_THAT(ProblemsOf(file),
                ElementsAre(Problem(file, MarkOf(text, "30 mm, opening"), "bevel.angle",
                                    "'30 mm' is a length .*expected an angle")));
  }
}

TEST(ToolDescription, NonPositiveSizesAreErrors) {
  {
    const std::string text = Edited(kBaseTool, "radius: 0.257 mm}", "radius: -0.257 mm}");
    const auto file = WriteTool("negative_radius.yaml", text);
    EXPECT_THAT(ProblemsOf(file),
                ElementsAre(Problem(file, MarkOf(text, "-0.257 mm"), "parts[0].radius",
                                    "must be greater than zero")));
  }
  {
    const std::string text = Edited(kBaseTool, "radius_to: 0.257 mm", "radius_to: -0.1 mm");
    const auto file = WriteTool("negative_cone_radius.yaml", text);
    EXPECT_THAT(ProblemsOf(file),
                ElementsAre(Problem(file, MarkOf(text, "-0.1 mm"), "parts[1].radius_to",
                                    "must not be negative")));
  }
  {
    const std::string text = Edited(Edited(kBaseTool, "radius: 0.5 mm", "radius: 0 mm"),
                                    "radius_to: 0.257 mm", "radius_to: 0 um");
    const auto file = WriteTool("flat_cone.yaml", text);
    EXPECT_THAT(ProblemsOf(file),
                ElementsAre(Problem(file, MarkOf(text, "0 um"), "parts[1].radius_to",
                                    "a cone needs a radius greater than zero")));
  }
  {
    const std::string text =
        Edited(kBaseTool, "size: [0.1 mm, 0.2 mm, 0.6 mm]", "size: [0.1 mm, 0 mm, 0.6 mm]");
    const auto file = WriteTool("flat_box.yaml", text);
    EXPECT_THAT(ProblemsOf(file), ElementsAre(Problem(file, MarkOf(text, "[0.1 mm, 0 mm"),
                                                      "parts[2].size", "every extent must be")));
  }
  {
    const std::string text = Edited(kBaseTool, "diameter: 0.3 mm", "diameter: 0 mm");
    const auto file = WriteTool("zero_port.yaml", text);
    EXPECT_THAT(ProblemsOf(file),
                ElementsAre(Problem(file, MarkOf(text, "diameter: 0 mm", 10),
                                    "aspiration_port.diameter", "must be greater than zero")));
  }
}

TEST(ToolDescription, ZeroLengthAxisIsAnError) {
  const std::string text =
      Edited(kBaseTool, "to: [0 mm, 0 mm, -30 mm]", "to: [0 mm, 0 mm, -32 mm]");
  const auto file = WriteTool("zero_axis.yaml", text);
  EXPECT_THAT(ProblemsOf(file), ElementsAre(Problem(file, MarkOf(text, "[0 mm, 0 mm, -32 mm], r"),
                                                    "parts[1].to", "axis has zero length")));
}

TEST(ToolDescription, ZeroDirectionIsAnError) {
  const std::string text = Edited(kBaseTool, "direction: [0, 3, 0]", "direction: [0, 0, 0]");
  const auto file = WriteTool("zero_direction.yaml", text);
  EXPECT_THAT(ProblemsOf(file),
              ElementsAre(Problem(file, MarkOf(text, "[0, 0, 0]"), "aspiration_port.direction",
                                  "direction must not be zero")));
}

TEST(ToolDescription, NothingMayReachMoreThan1MmBeyondTheTip) {
  {
    // The sphere's centre is within 1 mm, its surface is not.
    const std::string text =
        Edited(kBaseTool, "center: [0 mm, 0 mm, 0 mm]", "center: [0 mm, 0 mm, 0.9 mm]");
    const auto file = WriteTool("beyond_tip_part.yaml", text);
    EXPECT_THAT(ProblemsOf(file),
                ElementsAre(Problem(file, MarkOf(text, "[0 mm, 0 mm, 0.9 mm]"), "parts[0].center",
                                    "the sphere reaches z_T = 1.157 mm, more than 1 mm distal")));
  }
  {
    const std::string text = Edited(kBaseTool, "position: [0.257 mm, 0 mm, -0.3 mm]",
                                    "position: [0.257 mm, 0 mm, 2 mm]");
    const auto file = WriteTool("beyond_tip_port.yaml", text);
    EXPECT_THAT(ProblemsOf(file),
                ElementsAre(Problem(file, MarkOf(text, "[0.257 mm, 0 mm, 2 mm]"),
                                    "aspiration_port.position", "the port reaches z_T = 2 mm")));
  }
}

TEST(ToolDescription, DuplicatedPartNamesAreErrors) {
  {
    const std::string text = Edited(kBaseTool, "name: jaw", "name: cap");
    const auto file = WriteTool("duplicate_part.yaml", text);
    EXPECT_THAT(ProblemsOf(file),
                ElementsAre(Problem(file, MarkOf(text, "cap, shape: box"), "parts[2].name",
                                    "part name 'cap' given twice")));
  }
  {
    const std::string text = Edited(kBaseTool, "name: cap", "name: shaft");
    const auto file = WriteTool("part_named_shaft.yaml", text);
    EXPECT_THAT(ProblemsOf(file),
                ElementsAre(Problem(file, MarkOf(text, "shaft, shape"), "parts[0].name",
                                    "part name 'shaft' is taken by the shaft tube")));
  }
}

TEST(ToolDescription, BevelAngleMustLieStrictlyBetween0And90Degrees) {
  for (const std::string angle : {"0 deg", "90 deg", "-10 deg", "1.6 rad"}) {
    SCOPED_TRACE(angle);
    const std::string text = Edited(kBaseTool, "angle: 30 deg", "angle: " + angle);
    const auto file = WriteTool("bevel_angle.yaml", text);
    EXPECT_THAT(ProblemsOf(file), ElementsAre(Problem(file, MarkOf(text, angle), "bevel.angle",
                                                      "must lie in \\(0, 90\\) deg")));
  }
  const std::string text = Edited(kBaseTool, "angle: 30 deg", "angle: 89.9 deg");
  EXPECT_NO_THROW((void)LoadToolDescription(WriteTool("bevel_ok.yaml", text)));
}

TEST(ToolDescription, FunctionKindAndTravelAreChecked) {
  {
    const std::string text = Edited(kBaseTool, "kind: grip", "kind: staple");
    const auto file = WriteTool("function_kind.yaml", text);
    EXPECT_THAT(ProblemsOf(file),
                ElementsAre(Problem(file, MarkOf(text, "staple"), "function.kind",
                                    "'staple' is not one of: none, inject, grip, cut, aspirate")));
  }
  {
    const std::string text = Edited(kBaseTool, "travel: 1 mm", "travel: -1 mm");
    const auto file = WriteTool("negative_travel.yaml", text);
    EXPECT_THAT(ProblemsOf(file), ElementsAre(Problem(file, MarkOf(text, "-1 mm"),
                                                      "function.travel", "must not be negative")));
  }
  {
    const std::string text = Edited(kBaseTool, "kind: grip", "kind: none");
    const auto file = WriteTool("none_with_travel.yaml", text);
    EXPECT_THAT(
        ProblemsOf(file),
        ElementsAre(Problem(file, MarkOf(text, "1 mm}"), "function.travel",
                            "a tool without a function \\(kind: none\\) has no d5 travel")));
  }
}

TEST(ToolDescription, UnknownShapeIsNamedAndItsKeysStillChecked) {
  const std::string text = Edited(kBaseTool, "shape: box", "shape: torus");
  const auto file = WriteTool("unknown_shape.yaml", text);
  EXPECT_THAT(ProblemsOf(file), ElementsAre(Problem(file, MarkOf(text, "torus"), "parts[2].shape",
                                                    "'torus' is not one of: cylinder, cone")));
  // Keys that belong to no shape are still reported.
  const std::string text2 = Edited(text, "size:", "extent:");
  const auto file2 = WriteTool("unknown_shape2.yaml", text2);
  EXPECT_THAT(ProblemsOf(file2), ::testing::Contains(Problem(file2, MarkOf(text2, "extent"),
                                                             "parts[2].extent", "unknown field")));
}

TEST(ToolDescription, ReportsEveryProblemAtOnce) {
  std::string text = kBaseTool;
  text = Edited(text, "description:", "colour: red\ndescription:");     // unknown key
  text = Edited(text, "length: 30 mm", "length: 30");                   // missing unit
  text = Edited(text, "radius: 0.5 mm", "radius: 0.5 deg");             // wrong dimension
  text = Edited(text, "radius: 0.257 mm}", "radius: -0.257 mm}");       // negative radius
  text = Edited(text, "direction: [0, 3, 0]", "direction: [0, 0, 0]");  // zero direction
  const auto file = WriteTool("many_errors.yaml", text);
  try {
    (void)LoadToolDescription(file);
    FAIL() << "accepted a broken tool file";
  } catch (const SchemaError& e) {
    EXPECT_THAT(
        e.problems(),
        ElementsAre(
            Problem(file, MarkOf(text, "colour"), "colour", "unknown field"),
            Problem(file, MarkOf(text, "30}"), "shaft.length", "'30' is a plain number"),
            Problem(file, MarkOf(text, "-0.257 mm"), "parts[0].radius", "must be greater"),
            Problem(file, MarkOf(text, "0.5 deg"), "parts[1].radius", "'0.5 deg' is an angle"),
            Problem(file, MarkOf(text, "[0, 0, 0]"), "aspiration_port.direction",
                    "direction must not be zero")));
    // what() lists them all, one per line.
    for (const std::string& p : e.problems()) EXPECT_THAT(e.what(), HasSubstr(p));
  }
}

TEST(ToolDescription, UnreadableAndInvalidFilesNameTheFile) {
  try {
    (void)LoadToolDescription("/nonexistent/tool.yaml");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(e.what(), HasSubstr("/nonexistent/tool.yaml: cannot open file"));
  }
  const auto file = WriteTool("syntax.yaml", "name: [unclosed\n");
  try {
    (void)LoadToolDescription(file);
    FAIL();
  } catch (const SchemaError& e) {
    EXPECT_THAT(e.what(), ContainsRegex(RegexEscape(file.string()) + ":[0-9]+:[0-9]+: not valid"));
  }
  EXPECT_THAT(ProblemsOf(WriteTool("list.yaml", "[]\n")),
              ElementsAre(HasSubstr("expected a map of fields")));
}

// ---- Resolving --tool -----------------------------------------------------------------------

TEST(ResolveToolFile, FindsABareNameInTheDataFolder) {
  const std::filesystem::path expected = test::DataDir() / "tools" / "forceps.yaml";
  EXPECT_TRUE(std::filesystem::equivalent(ResolveToolFile("forceps", test::DataDir()), expected));
  EXPECT_TRUE(
      std::filesystem::equivalent(ResolveToolFile("forceps.yaml", test::DataDir()), expected));
  EXPECT_EQ(LoadToolDescription(ResolveToolFile("ia_handpiece", test::DataDir())).name,
            "ia_handpiece");
}

TEST(ResolveToolFile, TakesAnExistingPathAsIs) {
  const auto file = WriteTool("my_tool.yaml", kBaseTool);
  EXPECT_EQ(ResolveToolFile(file.string(), test::DataDir()), file);
  EXPECT_EQ(LoadToolDescription(ResolveToolFile(file.string(), test::DataDir())).name, "test_tool");
}

TEST(ResolveToolFile, AMissingToolNamesWhatWasLookedFor) {
  try {
    (void)ResolveToolFile("scalpel", test::DataDir());
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("'scalpel'"));
    EXPECT_THAT(e.what(), HasSubstr((test::DataDir() / "tools" / "scalpel.yaml").string()));
    EXPECT_THAT(e.what(), HasSubstr("forceps"));  // the tools that are there
  }
  try {
    (void)ResolveToolFile("/nonexistent/dir/tool.yaml", test::DataDir());
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("'/nonexistent/dir/tool.yaml' does not exist"));
  }
  EXPECT_THROW((void)ResolveToolFile("", test::DataDir()), std::invalid_argument);
}

TEST(ToolDescription, NamesAreTheFilesSpelling) {
  EXPECT_EQ(ToString(PrimitiveShape::kCylinder), "cylinder");
  EXPECT_EQ(ToString(PrimitiveShape::kCone), "cone");
  EXPECT_EQ(ToString(PrimitiveShape::kSphere), "sphere");
  EXPECT_EQ(ToString(PrimitiveShape::kBox), "box");
  EXPECT_EQ(ToString(ToolFunctionKind::kNone), "none");
  EXPECT_EQ(ToString(ToolFunctionKind::kInject), "inject");
  EXPECT_EQ(ToString(ToolFunctionKind::kGrip), "grip");
  EXPECT_EQ(ToString(ToolFunctionKind::kCut), "cut");
  EXPECT_EQ(ToString(ToolFunctionKind::kAspirate), "aspirate");
}

}  // namespace
}  // namespace sclera
