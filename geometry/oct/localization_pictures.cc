// WriteLocalizationPictures (declared in tool_localization.h): OpenCV stays in this file.
#include "geometry/oct/tool_localization.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace sclera {
namespace {

// Colours (BGR) that read at a glance on a grey scan.
const cv::Scalar kFitted(60, 220, 60);   // green
const cv::Scalar kOther(0, 150, 255);    // orange
const cv::Scalar kAxis(255, 230, 0);     // cyan
const cv::Scalar kTip(40, 40, 255);      // red
const cv::Scalar kSlice(255, 120, 60);   // blue
const cv::Scalar kSurface(0, 230, 255);  // yellow
const cv::Scalar kText(255, 255, 255);

// A picture of a 2-D grid of samples at its physical aspect ratio: grid cell (u, v) — u across,
// v down — covers a rectangle of `du` × `dv` picture pixels.
struct Canvas {
  cv::Mat image;
  double du = 1.0, dv = 1.0;
  [[nodiscard]] cv::Point2d At(double u, double v) const {
    return {(u + 0.5) * du, (v + 0.5) * dv};
  }
};

// Grey picture of values[v * nu + u], stretched between the 1st and the 99.9th percentile, at
// the physical aspect of steps su × sv [m], scaled so that its longer side is about 900 pixels
// and it is at least 760 wide (room for the legend).
Canvas Render(const std::vector<float>& values, int nu, int nv, double su, double sv) {
  std::vector<float> sorted = values;
  const auto at = [&](double q) {
    const auto k = static_cast<std::ptrdiff_t>(q * static_cast<double>(sorted.size() - 1));
    std::nth_element(sorted.begin(), sorted.begin() + k, sorted.end());
    return static_cast<double>(sorted[static_cast<std::size_t>(k)]);
  };
  const double lo = at(0.01), hi = std::max(at(0.999), lo + 1e-12);
  cv::Mat grey(nv, nu, CV_8UC1);
  for (int v = 0; v < nv; ++v) {
    for (int u = 0; u < nu; ++u) {
      const double t = (values[static_cast<std::size_t>(v) * nu + u] - lo) / (hi - lo);
      grey.at<std::uint8_t>(v, u) = static_cast<std::uint8_t>(std::clamp(t, 0.0, 1.0) * 255.0);
    }
  }
  const double width = nu * su, height = nv * sv;  // [m]
  const double pixel = std::min(std::max(width, height) / 900.0, width / 760.0);
  Canvas canvas;
  const int w = std::max(1, static_cast<int>(std::lround(width / pixel)));
  const int h = std::max(1, static_cast<int>(std::lround(height / pixel)));
  cv::Mat big;
  cv::resize(grey, big, cv::Size(w, h), 0, 0, cv::INTER_LINEAR);
  cv::cvtColor(big, canvas.image, cv::COLOR_GRAY2BGR);
  canvas.du = static_cast<double>(w) / nu;
  canvas.dv = static_cast<double>(h) / nv;
  return canvas;
}

// Where the line o + t·beam first meets the fitted shaft (a cylinder of `radius` about the
// centerline, behind the tip).
bool TopOfCylinder(const ToolLocalization& r, double radius, const Eigen::Vector3d& o,
                   const Eigen::Vector3d& beam, Eigen::Vector3d* q) {
  const Eigen::Vector3d& a = r.z_M_tool;
  const Eigen::Vector3d w = o - r.p_M_tip, d_perp = beam - beam.dot(a) * a,
                        w_perp = w - w.dot(a) * a;
  const double A = d_perp.squaredNorm(), B = 2.0 * d_perp.dot(w_perp),
               C = w_perp.squaredNorm() - radius * radius;
  const double disc = B * B - 4.0 * A * C;
  if (!(A > 0.0) || disc < 0.0) return false;
  *q = o + (-B - std::sqrt(disc)) / (2.0 * A) * beam;
  return (*q - r.p_M_tip).dot(a) <= 0.0;
}

void Legend(cv::Mat* image, const std::vector<std::string>& lines) {
  constexpr double kScale = 0.5;
  constexpr int kLine = 18;
  int width = 0;
  for (const std::string& line : lines) {
    int base = 0;
    width =
        std::max(width, cv::getTextSize(line, cv::FONT_HERSHEY_SIMPLEX, kScale, 1, &base).width);
  }
  const cv::Rect box(4, 4, std::min(width + 12, image->cols - 8),
                     std::min(static_cast<int>(lines.size()) * kLine + 8, image->rows - 8));
  cv::Mat roi = (*image)(box);
  cv::Mat dark(roi.size(), roi.type(), cv::Scalar(0, 0, 0));
  cv::addWeighted(roi, 0.35, dark, 0.65, 0.0, roi);
  for (std::size_t i = 0; i < lines.size(); ++i) {
    cv::putText(*image, lines[i], {10, 18 + static_cast<int>(i) * kLine}, cv::FONT_HERSHEY_SIMPLEX,
                kScale, kText, 1, cv::LINE_AA);
  }
}

std::string Format(const char* format, double a, double b, double c) {
  char buffer[160];
  std::snprintf(buffer, sizeof buffer, format, a, b, c);
  return buffer;
}

std::vector<std::string> Numbers(const ToolLocalization& r) {
  std::vector<std::string> lines;
  lines.push_back(
      "status " + std::string(ToString(r.status)) + ", " + std::to_string(r.point_count) + " of " +
      std::to_string(r.p_M_cloud.size()) + " points fitted" +
      (std::isfinite(r.rms_residual) ? Format(", rms %.2f um", r.rms_residual * 1e6, 0, 0)
                                     : std::string()));
  if (r.status == ToolLocalizationStatus::kOk) {
    const Eigen::Vector3d& t = r.p_M_tip;
    const Eigen::Vector3d& a = r.z_M_tool;
    lines.push_back(
        Format("tip (%.4f, %.4f, %.4f) mm in M", t.x() * 1e3, t.y() * 1e3, t.z() * 1e3));
    lines.push_back(Format("axis (%.4f, %.4f, %.4f)", a.x(), a.y(), a.z()));
    lines.push_back(Format("pitch %.2f deg below horizontal, heading %.2f deg",
                           std::asin(std::clamp(a.z(), -1.0, 1.0)) * 180 / std::numbers::pi,
                           std::atan2(a.y(), a.x()) * 180 / std::numbers::pi, 0));
  } else {
    lines.push_back(r.message.substr(0, 90));
  }
  lines.push_back("green fitted, orange other points; cyan axis, red tip; yellow fitted surface");
  return lines;
}

void Write(const cv::Mat& image, const std::filesystem::path& path) {
  bool ok = false;
  try {
    ok = cv::imwrite(path.string(), image);
  } catch (const cv::Exception& e) {
    throw std::runtime_error("cannot write " + path.string() + ": " + e.what());
  }
  if (!ok) throw std::runtime_error("cannot write " + path.string());
}

}  // namespace

std::vector<std::filesystem::path> WriteLocalizationPictures(const Volume& volume,
                                                             const ToolLocalization& localization,
                                                             const std::filesystem::path& dir) {
  if (volume.voxel_count() == 0) {
    throw std::invalid_argument("WriteLocalizationPictures: the volume is empty");
  }
  std::error_code error;
  std::filesystem::create_directories(dir, error);
  if (error) {
    throw std::runtime_error("cannot create " + dir.string() + ": " + error.message());
  }
  const int d = volume.depth_axis();
  const auto [la, lb] = volume.lateral_axes();
  const auto nd = static_cast<int>(volume.size(d)), na = static_cast<int>(volume.size(la)),
             nb = static_cast<int>(volume.size(lb));
  const auto value = [&](int k, int a, int b) {
    std::array<std::int64_t, 3> i{};
    i[d] = k;
    i[la] = a;
    i[lb] = b;
    return static_cast<float>(volume.ValueAt(i[0], i[1], i[2]));
  };
  const bool found = localization.status == ToolLocalizationStatus::kOk &&
                     std::isfinite(localization.shaft_radius);
  const double radius = found ? localization.shaft_radius : 0.0;
  // The slow-axis index of the B-scan: through the tip, else the cloud, else the middle.
  Eigen::Vector3d centre = volume.IndexToM(
      0.5 * Eigen::Vector3d(volume.size(0) - 1.0, volume.size(1) - 1.0, volume.size(2) - 1.0));
  if (found) {
    centre = localization.p_M_tip;
  } else if (!localization.p_M_cloud.empty()) {
    centre.setZero();
    for (const Eigen::Vector3d& p : localization.p_M_cloud) centre += p;
    centre /= static_cast<double>(localization.p_M_cloud.size());
  }
  const int slice =
      std::clamp(static_cast<int>(std::lround(volume.MToIndex(centre)[lb])), 0, nb - 1);
  // The fitted centerline from where it leaves the volume to the tip, as volume indices.
  std::vector<Eigen::Vector3d> axis;
  if (found) {
    // Longer than any line through the volume.
    const double length = volume.spacing(0) * volume.size(0) + volume.spacing(1) * volume.size(1) +
                          volume.spacing(2) * volume.size(2);
    for (int i = 0; i <= 400; ++i) {
      const Eigen::Vector3d p = localization.p_M_tip - (length * i / 400.0) * localization.z_M_tool;
      const Eigen::Vector3d index = volume.MToIndex(p);
      if ((index.array() < -0.5).any() ||
          (index.array() > Eigen::Array3d(volume.size(0), volume.size(1), volume.size(2)) - 0.5)
              .any()) {
        break;
      }
      axis.push_back(index);
    }
  }
  const std::vector<std::string> legend = Numbers(localization);

  // The B-scan: depth down, the fast lateral axis across.
  const std::filesystem::path b_scan = dir / "tool_b_scan.png";
  const std::filesystem::path en_face = dir / "tool_en_face.png";
  {
    std::vector<float> values(static_cast<std::size_t>(nd) * na);
    for (int k = 0; k < nd; ++k) {
      for (int a = 0; a < na; ++a)
        values[static_cast<std::size_t>(k) * na + a] = value(k, a, slice);
    }
    Canvas c = Render(values, na, nd, volume.spacing(la), volume.spacing(d));
    for (std::size_t i = 0; i < localization.p_M_cloud.size(); ++i) {
      const Eigen::Vector3d index = volume.MToIndex(localization.p_M_cloud[i]);
      if (std::abs(index[lb] - slice) > 0.5) continue;
      const bool fitted = i < localization.fitted.size() && localization.fitted[i];
      cv::circle(c.image, c.At(index[la], index[d]), 2, fitted ? kFitted : kOther, cv::FILLED,
                 cv::LINE_AA);
    }
    // The centerline: bold within a radius of the B-scan's plane, thin where projected from
    // farther away.
    const double near_slice = radius / volume.spacing(lb);
    for (std::size_t i = 1; i < axis.size(); ++i) {
      const bool near = std::abs(axis[i][lb] - slice) <= near_slice;
      cv::line(c.image, c.At(axis[i - 1][la], axis[i - 1][d]), c.At(axis[i][la], axis[i][d]), kAxis,
               near ? 2 : 1, cv::LINE_AA);
    }
    // The fitted cylinder's beam-facing surface where this B-scan's A-scans meet it.
    if (found) {
      const Eigen::Vector3d beam = volume.directions().col(d).normalized();
      cv::Point2d previous;
      bool drawn = false;
      for (int a = 0; a < na; ++a) {
        Eigen::Vector3d index;
        index[d] = 0.0;
        index[la] = a;
        index[lb] = slice;
        Eigen::Vector3d q;
        const bool hit = TopOfCylinder(localization, radius, volume.IndexToM(index), beam, &q);
        if (hit) {
          const Eigen::Vector3d qi = volume.MToIndex(q);
          const cv::Point2d point = c.At(qi[la], qi[d]);
          if (drawn) cv::line(c.image, previous, point, kSurface, 1, cv::LINE_AA);
          previous = point;
        }
        drawn = hit;
      }
      const Eigen::Vector3d tip = volume.MToIndex(localization.p_M_tip);
      cv::drawMarker(c.image, c.At(tip[la], tip[d]), kTip, cv::MARKER_CROSS, 14, 2, cv::LINE_AA);
      cv::circle(c.image, c.At(tip[la], tip[d]), 8, kTip, 1, cv::LINE_AA);
    }
    std::vector<std::string> lines = legend;
    lines.insert(lines.begin(), "B-scan through the tip: slow-axis index " + std::to_string(slice) +
                                    " (axis projected into the plane)");
    Legend(&c.image, lines);
    Write(c.image, b_scan);
  }

  // En face: the maximum along depth, the fast lateral axis across, the slow one down.
  {
    std::vector<float> values(static_cast<std::size_t>(nb) * na,
                              -std::numeric_limits<float>::infinity());
    for (int b = 0; b < nb; ++b) {
      for (int a = 0; a < na; ++a) {
        float& m = values[static_cast<std::size_t>(b) * na + a];
        for (int k = 0; k < nd; ++k) m = std::max(m, value(k, a, b));
      }
    }
    Canvas c = Render(values, na, nb, volume.spacing(la), volume.spacing(lb));
    cv::line(c.image, c.At(-0.5, slice), c.At(na - 0.5, slice), kSlice, 1, cv::LINE_AA);
    for (std::size_t i = 0; i < localization.p_M_cloud.size(); ++i) {
      const Eigen::Vector3d index = volume.MToIndex(localization.p_M_cloud[i]);
      const bool fitted = i < localization.fitted.size() && localization.fitted[i];
      cv::circle(c.image, c.At(index[la], index[lb]), 1, fitted ? kFitted : kOther, cv::FILLED);
    }
    for (std::size_t i = 1; i < axis.size(); ++i) {
      cv::line(c.image, c.At(axis[i - 1][la], axis[i - 1][lb]), c.At(axis[i][la], axis[i][lb]),
               kAxis, 2, cv::LINE_AA);
    }
    if (found) {
      const Eigen::Vector3d tip = volume.MToIndex(localization.p_M_tip);
      cv::drawMarker(c.image, c.At(tip[la], tip[lb]), kTip, cv::MARKER_CROSS, 16, 2, cv::LINE_AA);
      cv::circle(c.image, c.At(tip[la], tip[lb]), 9, kTip, 2, cv::LINE_AA);
    }
    std::vector<std::string> lines = legend;
    lines.insert(lines.begin(), "en face, maximum along depth (blue: the B-scan)");
    Legend(&c.image, lines);
    Write(c.image, en_face);
  }
  return {b_scan, en_face};
}

}  // namespace sclera
