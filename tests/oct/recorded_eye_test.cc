#include "geometry/oct/recorded_eye.h"

#include <fstream>
#include <regex>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "geometry/io/yaml_reader.h"
#include "geometry/oct/nrrd.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

using ::testing::ContainsRegex;
using ::testing::HasSubstr;

std::string Slurp(const std::filesystem::path& file) {
  std::ifstream in(file);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

Phantom SmallPhantom(EyeKind kind, bool tool) {
  PhantomOptions o;
  o.kind = kind;
  o.seed = 21;
  o.size = {48, 6, 128};
  o.random_tool = tool;
  o.optics = kind == EyeKind::kAnterior;
  return MakePhantom(o);
}

TEST(RecordedEye, PhantomFolderRoundTrip) {
  const std::filesystem::path dir = test::TempDir("eye_roundtrip");
  const Phantom phantom = SmallPhantom(EyeKind::kAnterior, true);
  (void)WritePhantomEye(phantom, dir, "round trip");
  const RecordedEye eye = LoadRecordedEye(dir);
  EXPECT_EQ(eye.kind, EyeKind::kAnterior);
  EXPECT_EQ(eye.description, "round trip");
  EXPECT_TRUE(eye.media.depth_is_optical_path);
  EXPECT_TRUE(eye.media.corneal_refraction);
  EXPECT_DOUBLE_EQ(eye.media.group_index.cornea, 1.376);
  EXPECT_DOUBLE_EQ(eye.scanner.axial_resolution, 9.2e-6);
  ASSERT_EQ(eye.volumes.size(), 1u);
  // The volume file holds the phantom's voxels and geometry.
  const Volume v = ReadNrrd(eye.volumes[0].file);
  ASSERT_EQ(v.sizes(), phantom.volume.sizes());
  EXPECT_TRUE(std::equal(v.bytes(), v.bytes() + v.byte_count(), phantom.volume.bytes()));
  EXPECT_LT((v.directions() - phantom.volume.directions()).cwiseAbs().maxCoeff(), 1e-15);
  // The tool's truth survives to the last digit that matters (17 significant digits written).
  ASSERT_TRUE(eye.volumes[0].tool_truth.has_value());
  EXPECT_LT((eye.volumes[0].tool_truth->tip - phantom.tool->tip).norm(), 1e-15);
  EXPECT_LT((eye.volumes[0].tool_truth->axis - phantom.tool->axis).norm(), 1e-15);
  EXPECT_NEAR(eye.volumes[0].tool_truth->shaft_radius, phantom.tool->shaft_radius, 1e-18);
  // Every surface label has both truth maps, equal to the phantom's (float, in mm in the file).
  ASSERT_EQ(eye.volumes[0].surface_truth.size(), phantom.surfaces.size());
  for (std::size_t s = 0; s < phantom.surfaces.size(); ++s) {
    EXPECT_EQ(eye.volumes[0].surface_truth[s].label, phantom.surfaces[s].label);
    const HeightMap image = ReadHeightMapNrrd(eye.volumes[0].surface_truth[s].image);
    ASSERT_EQ(image.values.size(), phantom.surfaces[s].image.values.size());
    for (std::size_t i = 0; i < image.values.size(); ++i) {
      const float a = image.values[i], b = phantom.surfaces[s].image.values[i];
      ASSERT_EQ(std::isnan(a), std::isnan(b));
      if (!std::isnan(a)) {
        ASSERT_NEAR(a, b, 1e-9);
      }
    }
  }
}

TEST(RecordedEye, ManifestErrorsNameLineAndField) {
  const std::filesystem::path dir = test::TempDir("eye_errors");
  (void)WritePhantomEye(SmallPhantom(EyeKind::kPosterior, false), dir, "errors");
  const std::string good = Slurp(dir / "eye.yaml");
  const auto error_of = [&](const std::string& text) -> std::string {
    std::ofstream(dir / "eye.yaml") << text;
    try {
      (void)LoadRecordedEye(dir);
    } catch (const SchemaError& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_THAT(error_of(std::regex_replace(good, std::regex("kind: posterior"), "kind: sideways")),
              ContainsRegex("eye\\.yaml:2:7: kind: 'sideways' is not one of: anterior, posterior"));
  EXPECT_THAT(
      error_of(std::regex_replace(good, std::regex("file: volume.nrrd"), "file: missing.nrrd")),
      ContainsRegex(
          "eye\\.yaml:[0-9]+:[0-9]+: volumes\\[0\\]\\.file: file 'missing.nrrd' does not exist"));
  EXPECT_THAT(error_of(std::regex_replace(good, std::regex("time: 0 s"), "time: 0")),
              ContainsRegex("volumes\\[0\\]\\.time: .*expected a time"));
  EXPECT_THAT(error_of(std::regex_replace(good, std::regex("cornea: 1.376"), "cornea: 3.2")),
              ContainsRegex("media\\.group_index\\.cornea: a group index must lie in \\[1, 2\\]"));
  EXPECT_THAT(error_of(good + "colour: red\n"),
              ContainsRegex("eye\\.yaml:[0-9]+:1: colour: unknown field"));
  EXPECT_THAT(error_of(std::regex_replace(good, std::regex("ilm:"), "cornea_anterior:")),
              HasSubstr("not a surface label of a posterior eye"));
}

TEST(RecordedEye, OpenEyeTakesAFolderOrASingleVolumeWithItsKind) {
  const std::filesystem::path dir = test::TempDir("eye_open");
  (void)WritePhantomEye(SmallPhantom(EyeKind::kPosterior, false), dir, "open");
  EXPECT_EQ(OpenEye(dir, std::nullopt).kind, EyeKind::kPosterior);
  EXPECT_EQ(OpenEye(dir / "eye.yaml", EyeKind::kPosterior).kind, EyeKind::kPosterior);
  EXPECT_THROW((void)OpenEye(dir, EyeKind::kAnterior), std::invalid_argument);
  // A bare volume needs its kind and is taken as geometric.
  EXPECT_THROW((void)OpenEye(dir / "volume.nrrd", std::nullopt), std::invalid_argument);
  const RecordedEye single = OpenEye(dir / "volume.nrrd", EyeKind::kPosterior);
  EXPECT_FALSE(single.media.depth_is_optical_path);
  EXPECT_DOUBLE_EQ(single.media.group_index.vitreous, 1.0);
  ASSERT_EQ(single.volumes.size(), 1u);
  EXPECT_EQ(single.volumes[0].file, dir / "volume.nrrd");
}

TEST(RecordedEye, ShippedEyesLoad) {
  for (const char* name : {"anterior_tool", "posterior_tool"}) {
    const std::filesystem::path dir = test::DataDir() / "eyes" / name;
    ASSERT_TRUE(std::filesystem::exists(dir / "eye.yaml")) << dir;
    const RecordedEye eye = LoadRecordedEye(dir);
    ASSERT_FALSE(eye.volumes.empty());
    const Volume v = ReadNrrd(eye.volumes[0].file);
    EXPECT_GT(v.voxel_count(), 100000);
    EXPECT_TRUE(eye.volumes[0].tool_truth.has_value());
  }
}

}  // namespace
}  // namespace sclera
