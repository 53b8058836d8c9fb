// Pictures of a segmentation for people: B-scans with the surfaces drawn, en-face maps.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "geometry/oct/segmentation.h"
#include "geometry/oct/segmentation_bscan.h"

namespace sclera {
namespace {

// Distinct colours (BGR) per label, in SurfaceLabels order for both kinds of eye.
const cv::Scalar kColours[] = {{60, 60, 255},  {60, 220, 60},  {255, 140, 40}, {0, 220, 255},
                               {255, 60, 255}, {255, 255, 60}, {40, 140, 255}, {200, 200, 200}};

cv::Scalar ColourOf(std::size_t i) {
  return kColours[i % (sizeof(kColours) / sizeof(kColours[0]))];
}

void Write(const std::filesystem::path& file, const cv::Mat& image,
           std::vector<std::filesystem::path>* files) {
  if (!cv::imwrite(file.string(), image)) {
    throw std::runtime_error(file.string() + ": cannot write the picture");
  }
  files->push_back(file);
}

void CheckGrid(const internal::BScanLayout& layout, const LabelledSurface& s) {
  if (s.depth.sizes[0] != layout.columns || s.depth.sizes[1] != layout.count ||
      s.depth.values.size() != static_cast<std::size_t>(layout.columns * layout.count)) {
    throw std::invalid_argument(
        "surface '" + s.label + "' has a " + std::to_string(s.depth.sizes[0]) + " × " +
        std::to_string(s.depth.sizes[1]) + " grid, expected the volume's lateral grid " +
        std::to_string(layout.columns) + " × " + std::to_string(layout.count));
  }
}

// The gray B-scan with 8-bit display levels, scaled so that a pixel is about as wide as tall in
// millimetres would suggest but never below the data's resolution nor above ~1400 pixels.
struct Canvas {
  cv::Mat image;
  double sx = 1.0, sy = 1.0;  // canvas pixels per column / per row
};

Canvas DrawBScan(const Volume& volume, const internal::BScanLayout& layout, std::int64_t j,
                 const internal::IntensityMap& map, double range) {
  Eigen::MatrixXf db;
  internal::ReadBScan(volume, layout, j, map, &db);
  cv::Mat gray(static_cast<int>(layout.rows), static_cast<int>(layout.columns), CV_8UC1);
  for (int z = 0; z < gray.rows; ++z) {
    for (int x = 0; x < gray.cols; ++x) {
      gray.at<std::uint8_t>(z, x) =
          static_cast<std::uint8_t>(std::clamp(db(z, x) / range * 255.0, 0.0, 255.0));
    }
  }
  Canvas c;
  const double width_mm = layout.columns * layout.column_spacing * 1e3;
  const double depth_mm = layout.rows * layout.row_spacing * 1e3;
  // Aim at ~1000 px across; keep the physical aspect within a factor of 4 of square pixels.
  c.sx = std::clamp(1000.0 / static_cast<double>(layout.columns), 1.0, 8.0);
  const double wanted_sy = c.sx * (depth_mm / layout.rows) / (width_mm / layout.columns);
  c.sy = std::clamp(wanted_sy, 1.0, 4.0);
  if (layout.rows * c.sy > 1400) c.sy = std::max(1.0, 1400.0 / static_cast<double>(layout.rows));
  cv::Mat big;
  cv::resize(gray, big, cv::Size(), c.sx, c.sy, cv::INTER_NEAREST);
  cv::cvtColor(big, c.image, cv::COLOR_GRAY2BGR);
  return c;
}

// Polyline of one surface over B-scan j; dotted draws every other segment in a thinner line.
void DrawSurface(Canvas* c, const internal::BScanLayout& layout, const HeightMap& depth,
                 std::int64_t j, const cv::Scalar& colour, bool dotted) {
  cv::Point prev;
  bool have_prev = false;
  for (std::int64_t x = 0; x < layout.columns; ++x) {
    const float d = depth.at(x, j);
    if (std::isnan(d)) {
      have_prev = false;
      continue;
    }
    // Row r (sample centre) is drawn at the middle of its canvas pixel band.
    const cv::Point p(static_cast<int>((x + 0.5) * c->sx),
                      static_cast<int>((d / layout.row_spacing + 0.5) * c->sy));
    if (dotted) {
      if (x % 2 == 0) cv::circle(c->image, p, 1, colour, cv::FILLED);
    } else if (have_prev) {
      cv::line(c->image, prev, p, colour, 1, cv::LINE_AA);
    } else {
      cv::circle(c->image, p, 0, colour, cv::FILLED);
    }
    prev = p;
    have_prev = true;
  }
}

// A colour-coded map (values in `unit` after scaling) with NaN grey and its range written on.
cv::Mat ColourMap(const HeightMap& map, double scale, const std::string& title,
                  const std::string& unit) {
  const int w = static_cast<int>(map.sizes[0]), h = static_cast<int>(map.sizes[1]);
  float lo = std::numeric_limits<float>::infinity(), hi = -lo;
  for (const float v : map.values) {
    if (std::isnan(v)) continue;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  cv::Mat levels(h, w, CV_8UC1, cv::Scalar(0));
  cv::Mat absent(h, w, CV_8UC1, cv::Scalar(0));
  for (int j = 0; j < h; ++j) {
    for (int i = 0; i < w; ++i) {
      const float v = map.at(i, j);
      if (std::isnan(v)) {
        absent.at<std::uint8_t>(j, i) = 255;
      } else {
        levels.at<std::uint8_t>(j, i) =
            static_cast<std::uint8_t>(hi > lo ? 255.0 * (v - lo) / (hi - lo) : 128.0);
      }
    }
  }
  cv::Mat colour;
  cv::applyColorMap(levels, colour, cv::COLORMAP_VIRIDIS);
  colour.setTo(cv::Scalar(90, 90, 90), absent);
  const double sx = std::clamp(768.0 / w, 1.0, 16.0);
  const double sy =
      std::clamp(sx * (map.directions.col(1).norm() / map.directions.col(0).norm()), 1.0, 32.0);
  cv::Mat big;
  cv::resize(colour, big, cv::Size(), sx, sy, cv::INTER_NEAREST);
  cv::Mat out(big.rows + 40, std::max(big.cols, 420), CV_8UC3, cv::Scalar(0, 0, 0));
  big.copyTo(out(cv::Rect(0, 40, big.cols, big.rows)));
  char text[160];
  if (std::isfinite(lo)) {
    std::snprintf(text, sizeof(text), "%s: %.3f (dark) .. %.3f (yellow) %s, grey: none",
                  title.c_str(), lo * scale, hi * scale, unit.c_str());
  } else {
    std::snprintf(text, sizeof(text), "%s: nothing found", title.c_str());
  }
  cv::putText(out, text, cv::Point(6, 26), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(255, 255, 255),
              1, cv::LINE_AA);
  return out;
}

const LabelledSurface* Find(const std::vector<LabelledSurface>& surfaces,
                            const std::string& label) {
  for (const LabelledSurface& s : surfaces) {
    if (s.label == label) return &s;
  }
  return nullptr;
}

bool AnyPresent(const HeightMap& map) {
  return std::any_of(map.values.begin(), map.values.end(), [](float v) { return !std::isnan(v); });
}

}  // namespace

std::vector<std::filesystem::path> WriteSegmentationPictures(
    const Volume& volume, const std::vector<LabelledSurface>& surfaces,
    const std::filesystem::path& dir, const SegmentationPictureOptions& options) {
  const internal::BScanLayout layout = internal::BScanLayout::Of(volume);
  for (const LabelledSurface& s : surfaces) CheckGrid(layout, s);
  for (const LabelledSurface& s : options.truth) CheckGrid(layout, s);
  std::vector<std::int64_t> bscans = options.bscans;
  if (bscans.empty()) {
    for (const std::int64_t k : {1, 2, 3}) {
      const std::int64_t j = std::min(layout.count - 1, k * layout.count / 4);
      if (std::find(bscans.begin(), bscans.end(), j) == bscans.end()) bscans.push_back(j);
    }
  }
  for (const std::int64_t j : bscans) {
    if (j < 0 || j >= layout.count) {
      throw std::invalid_argument("picture B-scan index " + std::to_string(j) +
                                  " is out of range [0, " + std::to_string(layout.count - 1) + "]");
    }
  }
  std::filesystem::create_directories(dir);
  std::vector<std::filesystem::path> files;
  const double range = 48.0;
  const internal::IntensityMap map = internal::DecibelMap(volume, range);

  for (const std::int64_t j : bscans) {
    Canvas c = DrawBScan(volume, layout, j, map, range);
    for (std::size_t s = 0; s < surfaces.size(); ++s) {
      if (const LabelledSurface* t = Find(options.truth, surfaces[s].label)) {
        DrawSurface(&c, layout, t->depth, j, ColourOf(s) * 0.7, true);
      }
    }
    for (std::size_t s = 0; s < surfaces.size(); ++s) {
      DrawSurface(&c, layout, surfaces[s].depth, j, ColourOf(s), false);
    }
    // Legend: found surfaces as lines, the truth (when given) dotted.
    int y = 18;
    for (std::size_t s = 0; s < surfaces.size(); ++s, y += 18) {
      cv::line(c.image, cv::Point(6, y - 5), cv::Point(26, y - 5), ColourOf(s), 2);
      cv::putText(c.image, surfaces[s].label, cv::Point(32, y), cv::FONT_HERSHEY_SIMPLEX, 0.45,
                  ColourOf(s), 1, cv::LINE_AA);
    }
    std::string caption = "B-scan " + std::to_string(j) + " of " + std::to_string(layout.count);
    if (!options.truth.empty()) caption += "   lines: found, dots: truth";
    cv::putText(c.image, caption, cv::Point(6, c.image.rows - 8), cv::FONT_HERSHEY_SIMPLEX, 0.45,
                cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
    Write(dir / ("bscan_" + std::to_string(j) + ".png"), c.image, &files);
  }

  // En face: depth of one surface.
  const LabelledSurface* shown =
      options.enface_label.empty() ? nullptr : Find(surfaces, options.enface_label);
  if (!options.enface_label.empty() && shown == nullptr) {
    throw std::invalid_argument("picture en-face label '" + options.enface_label +
                                "' is not among the surfaces");
  }
  for (const LabelledSurface& s : surfaces) {
    if (shown == nullptr && AnyPresent(s.depth)) shown = &s;
  }
  if (shown != nullptr) {
    Write(dir / "enface_depth.png", ColourMap(shown->depth, 1e3, shown->label + " depth", "mm"),
          &files);
  }
  // En face: thickness between the two surfaces that bound a tissue.
  for (const auto& [top, bottom, name] :
       {std::tuple<const char*, const char*, const char*>{"ilm", "rpe", "retina (ILM-RPE)"},
        {"cornea_anterior", "cornea_posterior", "cornea"}}) {
    const LabelledSurface* a = Find(surfaces, top);
    const LabelledSurface* b = Find(surfaces, bottom);
    if (a == nullptr || b == nullptr) continue;
    HeightMap thickness = a->depth;
    for (std::size_t i = 0; i < thickness.values.size(); ++i) {
      thickness.values[i] = b->depth.values[i] - a->depth.values[i];
    }
    Write(dir / "enface_thickness.png",
          ColourMap(thickness, 1e6, std::string(name) + " thickness (image)", "um"), &files);
    break;
  }
  // En face: mean intensity along each A-scan (shadows dark), contrast-stretched between its
  // 1st and 99th percentiles.
  {
    Eigen::MatrixXf db;
    Eigen::MatrixXf mean(layout.count, layout.columns);
    for (std::int64_t j = 0; j < layout.count; ++j) {
      internal::ReadBScan(volume, layout, j, map, &db);
      mean.row(j) = db.colwise().mean();
    }
    std::vector<float> sorted(mean.data(), mean.data() + mean.size());
    std::sort(sorted.begin(), sorted.end());
    const float lo = sorted[sorted.size() / 100], hi = sorted[sorted.size() * 99 / 100];
    cv::Mat projection(static_cast<int>(layout.count), static_cast<int>(layout.columns), CV_8UC1);
    for (int j = 0; j < projection.rows; ++j) {
      for (int x = 0; x < projection.cols; ++x) {
        const double v = hi > lo ? (mean(j, x) - lo) / (hi - lo) : 0.5;
        projection.at<std::uint8_t>(j, x) =
            static_cast<std::uint8_t>(std::clamp(v * 255.0, 0.0, 255.0));
      }
    }
    const double sx = std::clamp(768.0 / static_cast<double>(layout.columns), 1.0, 16.0);
    const double sy =
        std::clamp(sx * volume.spacing(layout.lateral_axes[1]) / layout.column_spacing, 1.0, 32.0);
    cv::Mat big;
    cv::resize(projection, big, cv::Size(), sx, sy, cv::INTER_NEAREST);
    Write(dir / "enface_mean.png", big, &files);
  }
  return files;
}

}  // namespace sclera
