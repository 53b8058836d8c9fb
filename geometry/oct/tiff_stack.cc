#include "geometry/oct/tiff_stack.h"

#include <fcntl.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

namespace sclera {
namespace {

std::string DepthName(int depth) {
  switch (depth) {
    case CV_8U:
      return "8-bit unsigned";
    case CV_8S:
      return "8-bit signed";
    case CV_16U:
      return "16-bit unsigned";
    case CV_16S:
      return "16-bit signed";
    case CV_32S:
      return "32-bit signed";
    case CV_32F:
      return "32-bit float";
    case CV_64F:
      return "64-bit float";
    default:
      return "depth " + std::to_string(depth);
  }
}

}  // namespace

Eigen::Matrix3d TiffStackDirections(const TiffStackGeometry& g) {
  const std::array<double, 3> spacing = {g.column_spacing, g.row_spacing, g.page_spacing};
  for (const double s : spacing) {
    if (!std::isfinite(s) || !(s > 0.0)) {
      throw std::invalid_argument("TIFF stack spacings must be finite and positive, got " +
                                  std::to_string(s) + " m");
    }
  }
  if (!g.origin.allFinite()) throw std::invalid_argument("TIFF stack origin is not finite");
  const int depth = g.depth == TiffDepthAxis::kColumns ? 0
                    : g.depth == TiffDepthAxis::kRows  ? 1
                                                       : 2;
  Eigen::Matrix3d d = Eigen::Matrix3d::Zero();
  int lateral = 0;  // 0: +x_M, then 1: +y_M
  for (int a = 0; a < 3; ++a) {
    const int m_axis = a == depth ? 2 : lateral++;
    d(m_axis, a) = spacing[a];
  }
  return d;
}

Volume ReadTiffStack(const std::filesystem::path& file, const TiffStackGeometry& geometry) {
  const Eigen::Matrix3d directions = TiffStackDirections(geometry);
  const std::string label = file.string();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(file, ec)) {
    throw VolumeFileError(label, "file", "cannot open: no such file");
  }
  std::vector<cv::Mat> pages;
  bool ok = false;
  try {
    ok = cv::imreadmulti(file.string(), pages, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw VolumeFileError(label, "file", std::string("cannot read as TIFF: ") + e.what());
  }
  if (!ok || pages.empty()) {
    throw VolumeFileError(label, "file", "cannot read as a multi-page TIFF");
  }
  const cv::Mat& first = pages.front();
  for (std::size_t k = 0; k < pages.size(); ++k) {
    const cv::Mat& p = pages[k];
    const std::string where = "page " + std::to_string(k);
    if (p.channels() != 1) {
      throw VolumeFileError(
          label, where,
          std::to_string(p.channels()) + " channels (colour); expected single-channel grey pages");
    }
    if (p.depth() != CV_8U && p.depth() != CV_16U) {
      throw VolumeFileError(label, where,
                            DepthName(p.depth()) + " samples; expected 8-bit or 16-bit unsigned");
    }
    if (p.rows != first.rows || p.cols != first.cols || p.depth() != first.depth()) {
      throw VolumeFileError(label, where,
                            std::to_string(p.cols) + " x " + std::to_string(p.rows) + " " +
                                DepthName(p.depth()) + " differs from page 0's " +
                                std::to_string(first.cols) + " x " + std::to_string(first.rows) +
                                " " + DepthName(first.depth()));
    }
  }
  const VoxelType type = first.depth() == CV_8U ? VoxelType::kUInt8 : VoxelType::kUInt16;
  Volume v(type, {first.cols, first.rows, static_cast<std::int64_t>(pages.size())}, geometry.origin,
           directions);
  const std::size_t row_bytes = static_cast<std::size_t>(first.cols) * first.elemSize();
  std::uint8_t* out = v.mutable_bytes();
  for (const cv::Mat& p : pages) {
    for (int r = 0; r < p.rows; ++r) {
      std::memcpy(out, p.ptr(r), row_bytes);
      out += row_bytes;
    }
  }
  return v;
}

void WriteTiffStack(const Volume& volume, const std::filesystem::path& file) {
  if (volume.type() == VoxelType::kFloat32) {
    throw std::invalid_argument("TIFF stacks hold uint8 or uint16 volumes, not float");
  }
  if (volume.voxel_count() <= 0) throw std::invalid_argument("cannot write an empty volume");
  constexpr auto kMaxInt = static_cast<std::int64_t>(std::numeric_limits<int>::max());
  if (volume.size(0) > kMaxInt || volume.size(1) > kMaxInt) {
    throw std::invalid_argument("volume pages are too large for TIFF");
  }
  const int cv_type = volume.type() == VoxelType::kUInt8 ? CV_8UC1 : CV_16UC1;
  const auto cols = static_cast<int>(volume.size(0));
  const auto rows = static_cast<int>(volume.size(1));
  const std::size_t page_bytes = static_cast<std::size_t>(cols) * static_cast<std::size_t>(rows) *
                                 static_cast<std::size_t>(VoxelSize(volume.type()));
  std::vector<cv::Mat> pages;
  pages.reserve(static_cast<std::size_t>(volume.size(2)));
  // Pages wrap the volume's memory; imwritemulti only reads them.
  auto* data = const_cast<std::uint8_t*>(volume.bytes());
  for (std::int64_t k = 0; k < volume.size(2); ++k) {
    pages.emplace_back(rows, cols, cv_type, data + static_cast<std::size_t>(k) * page_bytes);
  }

  // OpenCV picks the encoder from the extension: the temporary name must end in .tif.
  static std::atomic<unsigned> counter{0};
  std::filesystem::path temp = file;
  temp.replace_filename("." + file.filename().string() + ".tmp-" + std::to_string(::getpid()) +
                        "-" + std::to_string(counter++) + ".tif");
  const std::string label = file.string();
  bool ok = false;
  try {
    ok = cv::imwritemulti(temp.string(), pages);
  } catch (const cv::Exception& e) {
    std::error_code ec;
    std::filesystem::remove(temp, ec);
    throw VolumeFileError(label, "file", std::string("cannot write TIFF: ") + e.what());
  }
  std::error_code ec;
  if (!ok) {
    std::filesystem::remove(temp, ec);
    throw VolumeFileError(label, "file", "cannot write TIFF (is the folder writable?)");
  }
  // Flush to disk before the rename makes the file visible under its name.
  if (const int fd = ::open(temp.c_str(), O_RDONLY); fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
  std::filesystem::rename(temp, file, ec);
  if (ec) {
    std::filesystem::remove(temp, ec);
    throw VolumeFileError(label, "file", "cannot rename the written file into place");
  }
}

}  // namespace sclera
