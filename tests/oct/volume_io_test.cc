#include "geometry/oct/volume_io.h"

#include <cstring>
#include <random>
#include <set>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/support/test_data.h"

namespace sclera {
namespace {

using ::testing::ContainsRegex;

namespace fs = std::filesystem;

Volume RandomUInt16Volume() {
  Eigen::Matrix3d D;
  D << 0, 10e-6, 0,  //
      0, 0, 30e-6,   //
      2.5e-6, 0, 0;
  Volume v(VoxelType::kUInt16, {20, 7, 3}, Eigen::Vector3d(1e-3, 0, 2e-3), D);
  std::mt19937 rng(9);
  for (std::size_t i = 0; i < v.byte_count(); ++i) v.mutable_bytes()[i] = rng() & 0xff;
  return v;
}

std::set<std::string> FilesIn(const fs::path& dir) {
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.insert(e.path().filename().string());
  return names;
}

TEST(VolumeIo, ExtensionChoosesFormat) {
  EXPECT_EQ(VolumeFormatOf("a/eye.nrrd"), VolumeFormat::kNrrd);
  EXPECT_EQ(VolumeFormatOf("eye.NRRD"), VolumeFormat::kNrrd);
  EXPECT_EQ(VolumeFormatOf("eye.nhdr"), VolumeFormat::kNrrdHeader);
  EXPECT_EQ(VolumeFormatOf("eye.tif"), VolumeFormat::kTiffStack);
  EXPECT_EQ(VolumeFormatOf("eye.TIFF"), VolumeFormat::kTiffStack);
  try {
    (void)VolumeFormatOf("eye.mha");
    ADD_FAILURE() << "expected a VolumeFileError";
  } catch (const VolumeFileError& e) {
    EXPECT_THAT(e.what(),
                ContainsRegex("^eye\\.mha: file name: unknown volume file extension \"\\.mha\""));
  }
}

TEST(VolumeIo, NrrdAttachedAndDetachedByExtension) {
  const fs::path dir = test::TempDir("volume_io_nrrd");
  const Volume v = RandomUInt16Volume();
  VolumeSaveOptions options;
  options.nrrd.detached = true;  // overridden by ".nrrd"
  SaveVolume(v, dir / "a.nrrd", options);
  options.nrrd.detached = false;  // overridden by ".nhdr"
  SaveVolume(v, dir / "b.nhdr", options);
  EXPECT_EQ(FilesIn(dir), (std::set<std::string>{"a.nrrd", "b.nhdr", "b.raw.gz"}));
  for (const char* name : {"a.nrrd", "b.nhdr"}) {
    const Volume r = LoadVolume(dir / name);
    ASSERT_EQ(r.sizes(), v.sizes());
    EXPECT_EQ(std::memcmp(r.bytes(), v.bytes(), v.byte_count()), 0) << name;
    EXPECT_TRUE(r.directions().isApprox(v.directions(), 1e-12)) << name;
    EXPECT_EQ(r.depth_axis(), 0);
  }
}

TEST(VolumeIo, TiffNeedsItsGeometry) {
  const fs::path dir = test::TempDir("volume_io_tiff");
  const Volume v = RandomUInt16Volume();
  SaveVolume(v, dir / "stack.tif");
  try {
    (void)LoadVolume(dir / "stack.tif");
    ADD_FAILURE() << "expected a VolumeFileError";
  } catch (const VolumeFileError& e) {
    EXPECT_THAT(e.what(), ContainsRegex("stack\\.tif: geometry: a TIFF stack holds no geometry"));
  }
  TiffStackGeometry g;
  g.column_spacing = 2.5e-6;  // axis 0: the A-scan, along the page columns
  g.row_spacing = 10e-6;
  g.page_spacing = 30e-6;
  g.depth = TiffDepthAxis::kColumns;
  g.origin = v.origin();
  VolumeLoadOptions options;
  options.tiff_geometry = g;
  const Volume r = LoadVolume(dir / "stack.tif", options);
  ASSERT_EQ(r.sizes(), v.sizes());
  EXPECT_EQ(std::memcmp(r.bytes(), v.bytes(), v.byte_count()), 0);
  EXPECT_TRUE(r.directions().isApprox(v.directions(), 1e-12));
}

}  // namespace
}  // namespace sclera
