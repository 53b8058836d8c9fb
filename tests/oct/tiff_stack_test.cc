#include "geometry/oct/tiff_stack.h"

#include <cstring>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "tests/support/test_data.h"

namespace sclera {
namespace {

using ::testing::ContainsRegex;

namespace fs = std::filesystem;

TiffStackGeometry BScanGeometry() {
  TiffStackGeometry g;
  g.column_spacing = 12e-6;
  g.row_spacing = 3.5e-6;
  g.page_spacing = 40e-6;
  g.origin = Eigen::Vector3d(1e-3, -2e-3, 0.5e-3);
  return g;
}

// Pixel value of page k, row r, column c in the stacks written below.
int Pattern(int k, int r, int c) { return (k * 977 + r * 131 + c * 7) % 65536; }

void WritePagesWithOpenCv(const fs::path& file, int pages, int rows, int cols, int type) {
  std::vector<cv::Mat> mats;
  for (int k = 0; k < pages; ++k) {
    cv::Mat m(rows, cols, type);
    for (int r = 0; r < rows; ++r) {
      for (int c = 0; c < cols; ++c) {
        if (type == CV_8UC1) {
          m.at<std::uint8_t>(r, c) = static_cast<std::uint8_t>(Pattern(k, r, c) & 0xff);
        } else {
          m.at<std::uint16_t>(r, c) = static_cast<std::uint16_t>(Pattern(k, r, c));
        }
      }
    }
    mats.push_back(m);
  }
  ASSERT_TRUE(cv::imwritemulti(file.string(), mats));
}

std::string ErrorOf(const fs::path& file) {
  try {
    (void)ReadTiffStack(file, BScanGeometry());
  } catch (const VolumeFileError& e) {
    return e.what();
  }
  return "";
}

TEST(TiffStack, PagesAreBScansWithDepthDownTheRows) {
  const fs::path dir = test::TempDir("tiff_layout");
  for (const int type : {CV_8UC1, CV_16UC1}) {
    WritePagesWithOpenCv(dir / "stack.tif", 4, 9, 13, type);
    const Volume v = ReadTiffStack(dir / "stack.tif", BScanGeometry());
    ASSERT_EQ(v.type(), type == CV_8UC1 ? VoxelType::kUInt8 : VoxelType::kUInt16);
    ASSERT_EQ(v.sizes(), (Volume::Sizes{13, 9, 4}));  // columns, rows, pages
    for (int k = 0; k < 4; ++k) {
      for (int r = 0; r < 9; ++r) {
        for (int c = 0; c < 13; ++c) {
          const int expected = type == CV_8UC1 ? Pattern(k, r, c) & 0xff : Pattern(k, r, c);
          ASSERT_EQ(v.ValueAt(c, r, k), expected) << k << " " << r << " " << c;
        }
      }
    }
    // Rows run down the A-scan (+z_M), columns along +x_M, pages along +y_M.
    EXPECT_EQ(v.depth_axis(), 1);
    EXPECT_EQ(v.lateral_axes(), (std::array<int, 2>{0, 2}));
    Eigen::Matrix3d expected;
    expected << 12e-6, 0, 0,  //
        0, 0, 40e-6,          //
        0, 3.5e-6, 0;
    EXPECT_TRUE(v.directions().isApprox(expected, 1e-15));
    EXPECT_EQ(v.origin(), BScanGeometry().origin);
    EXPECT_TRUE(v.IndexToM(Eigen::Vector3d(0, 2, 0))
                    .isApprox(BScanGeometry().origin + Eigen::Vector3d(0, 0, 7e-6)));
  }
}

TEST(TiffStack, OtherDepthAxes) {
  TiffStackGeometry g = BScanGeometry();
  g.depth = TiffDepthAxis::kColumns;
  Eigen::Matrix3d columns;
  columns << 0, 3.5e-6, 0,  //
      0, 0, 40e-6,          //
      12e-6, 0, 0;
  EXPECT_TRUE(TiffStackDirections(g).isApprox(columns, 1e-15));
  g.depth = TiffDepthAxis::kPages;
  Eigen::Matrix3d pages;
  pages << 12e-6, 0, 0,  //
      0, 3.5e-6, 0,      //
      0, 0, 40e-6;
  EXPECT_TRUE(TiffStackDirections(g).isApprox(pages, 1e-15));
  g.row_spacing = 0.0;
  EXPECT_THROW((void)TiffStackDirections(g), std::invalid_argument);
}

TEST(TiffStack, RoundTripsEightAndSixteenBit) {
  const fs::path dir = test::TempDir("tiff_round_trip");
  std::mt19937 rng(5);
  for (const VoxelType type : {VoxelType::kUInt8, VoxelType::kUInt16}) {
    Volume v(type, {31, 17, 6}, BScanGeometry().origin, TiffStackDirections(BScanGeometry()));
    for (std::size_t i = 0; i < v.byte_count(); ++i) v.mutable_bytes()[i] = rng() & 0xff;
    WriteTiffStack(v, dir / "stack.tiff");
    const Volume r = ReadTiffStack(dir / "stack.tiff", BScanGeometry());
    ASSERT_EQ(r.type(), type);
    ASSERT_EQ(r.sizes(), v.sizes());
    EXPECT_EQ(std::memcmp(r.bytes(), v.bytes(), v.byte_count()), 0);
    EXPECT_TRUE(r.directions().isApprox(v.directions()));
  }
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  EXPECT_EQ(names, std::vector<std::string>{"stack.tiff"}) << "no temporary file left";
}

TEST(TiffStack, RejectsColourOtherDepthsAndMixedPages) {
  const fs::path dir = test::TempDir("tiff_errors");
  ASSERT_TRUE(
      cv::imwrite((dir / "colour.tif").string(), cv::Mat(4, 5, CV_8UC3, cv::Scalar(1, 2, 3))));
  EXPECT_THAT(ErrorOf(dir / "colour.tif"), ContainsRegex("colour\\.tif: page 0: 3 channels"));
  ASSERT_TRUE(cv::imwrite((dir / "float.tif").string(), cv::Mat(4, 5, CV_32FC1, cv::Scalar(0.5))));
  EXPECT_THAT(ErrorOf(dir / "float.tif"),
              ContainsRegex("float\\.tif: page 0: 32-bit float samples; expected 8-bit or 16-bit"));
  std::vector<cv::Mat> mixed = {cv::Mat(4, 5, CV_8UC1, cv::Scalar(1)),
                                cv::Mat(4, 6, CV_8UC1, cv::Scalar(2))};
  ASSERT_TRUE(cv::imwritemulti((dir / "mixed.tif").string(), mixed));
  EXPECT_THAT(ErrorOf(dir / "mixed.tif"),
              ContainsRegex("mixed\\.tif: page 1: 6 x 4 .* differs from page 0's 5 x 4"));
  std::ofstream(dir / "garbage.tif") << "not a tiff at all";
  EXPECT_THAT(ErrorOf(dir / "garbage.tif"), ContainsRegex("garbage\\.tif: file: cannot read"));
  EXPECT_THAT(ErrorOf(dir / "absent.tif"),
              ContainsRegex("absent\\.tif: file: cannot open: no such file"));
}

TEST(TiffStack, WriterRejectsFloatAndEmptyVolumes) {
  const fs::path dir = test::TempDir("tiff_writer_errors");
  const Volume f(VoxelType::kFloat32, {2, 2, 2}, Eigen::Vector3d::Zero(),
                 Eigen::Matrix3d::Identity());
  EXPECT_THROW(WriteTiffStack(f, dir / "f.tif"), std::invalid_argument);
  EXPECT_THROW(WriteTiffStack(Volume(), dir / "e.tif"), std::invalid_argument);
  const Volume u(VoxelType::kUInt8, {2, 2, 2}, Eigen::Vector3d::Zero(),
                 Eigen::Matrix3d::Identity());
  EXPECT_THROW(WriteTiffStack(u, dir / "missing" / "u.tif"), VolumeFileError);
}

}  // namespace
}  // namespace sclera
