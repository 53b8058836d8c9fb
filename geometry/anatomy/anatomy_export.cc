// Files of the anatomy model for people and tools: OctoMap trees, PLY surfaces, PNG pictures.
// OctoMap and OpenCV types stay in this file.
#include "geometry/anatomy/anatomy_export.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>

#include <fmt/format.h>
#include <octomap/ColorOcTree.h>
#include <octomap/OcTree.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace sclera {
namespace {

// A ColorOcTree whose nodes we place directly at any depth: OctoMap's own setters (updateNode,
// setNodeColor) work at the finest depth only, and expanding a coarse leaf into finest voxels
// would multiply the nodes by up to 8^depth.
class LabelColourTree : public octomap::ColorOcTree {
 public:
  using octomap::ColorOcTree::ColorOcTree;

  // The node at `depth` on the path to `key`, created with its ancestors where missing.
  octomap::ColorOcTreeNode* NodeAt(const octomap::OcTreeKey& key, unsigned depth) {
    if (root == nullptr) {
      root = new octomap::ColorOcTreeNode();
      ++tree_size;
      size_changed = true;
    }
    octomap::ColorOcTreeNode* node = root;
    for (unsigned d = 0; d < depth; ++d) {
      const unsigned child = octomap::computeChildIdx(key, static_cast<int>(tree_depth - 1 - d));
      node =
          nodeChildExists(node, child) ? getNodeChild(node, child) : createNodeChild(node, child);
    }
    return node;
  }
};

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

// Writes through `write(stream)` into `file`, checking the stream after closing (a full disk
// shows only there).
template <typename Write>
void WriteFile(const std::filesystem::path& file, const char* what, const Write& write) {
  std::ofstream out(file, std::ios::binary | std::ios::trunc);
  if (!out)
    throw std::runtime_error(fmt::format("cannot open {} to write {}", file.string(), what));
  write(out);
  out.close();
  if (!out) throw std::runtime_error(fmt::format("cannot write {} to {}", what, file.string()));
}

// The tissue a geometric surface bounds (WritePly).
Tissue SurfaceTissue(std::string_view label) {
  if (label == "cornea_anterior" || label == "cornea_posterior") return Tissue::kCornea;
  if (label.starts_with("iris_")) return Tissue::kIris;
  if (label.starts_with("lens_")) return Tissue::kCapsule;
  if (label == "ilm") return Tissue::kRetina;
  if (label == "rpe") return Tissue::kChoroid;
  return Tissue::kUnknown;
}

void PutU32(std::ostream& out, std::uint32_t v) {
  const char bytes[4] = {static_cast<char>(v & 0xFFu), static_cast<char>((v >> 8) & 0xFFu),
                         static_cast<char>((v >> 16) & 0xFFu), static_cast<char>(v >> 24)};
  out.write(bytes, 4);
}

void PutF32(std::ostream& out, float v) { PutU32(out, std::bit_cast<std::uint32_t>(v)); }

// Triangles of grid quad (i, j) of a surface whose nodes map to vertex indices `index` (−1:
// absent), each (p, q, r) ordered so that (q − p) × (r − p) points along −z_A (up, toward the
// scanner): in A (right-handed, y = z × x) that is clockwise in the x–y plane.
template <typename Emit>
void QuadTriangles(const LateralGrid& grid, const std::vector<std::int32_t>& index, std::int64_t i,
                   std::int64_t j, const Emit& emit) {
  const std::int32_t a = index[grid.Index(i, j)], b = index[grid.Index(i + 1, j)],
                     c = index[grid.Index(i, j + 1)], d = index[grid.Index(i + 1, j + 1)];
  const int present = (a >= 0) + (b >= 0) + (c >= 0) + (d >= 0);
  if (present == 4) {
    emit(a, c, d);
    emit(a, d, b);
  } else if (present == 3) {
    if (a < 0) emit(b, c, d);
    if (b < 0) emit(a, c, d);
    if (c < 0) emit(a, d, b);
    if (d < 0) emit(a, c, b);
  }
}

// --- pictures ---

constexpr int kMinWidth = 600;
constexpr int kLine = 22;    // footer line height [px]
constexpr int kMargin = 8;   // footer margin [px]
constexpr int kSwatch = 14;  // legend swatch edge [px]
constexpr double kFont = 0.5;
const cv::Scalar kFooter(235, 235, 235);
const cv::Scalar kInk(20, 20, 20);

cv::Vec3b Bgr(Tissue t) {
  const std::array<std::uint8_t, 3> rgb = TissueColour(t);
  return {rgb[2], rgb[1], rgb[0]};
}

cv::Scalar BgrScalar(Tissue t) {
  const cv::Vec3b c = Bgr(t);
  return {static_cast<double>(c[0]), static_cast<double>(c[1]), static_cast<double>(c[2])};
}

// Labels sampled on a grid: cell (u, v), u across and v down, covers su × sv [m].
struct Raster {
  int cols = 0, rows = 0;
  double su = 1.0, sv = 1.0;
  std::vector<Tissue> labels;  // v * cols + u
  // Drawn over it, in raster units (u across columns, v down rows, cell centres at integers).
  std::vector<cv::Point2d> path;
  std::vector<std::pair<cv::Point2d, std::string>> points;
  std::vector<std::vector<cv::Point2d>> lines;  // drawn in white
};

int TextWidth(const std::string& text) {
  int base = 0;
  return cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, kFont, 1, &base).width;
}

// White text outlined in black: reads on any label colour.
void OutlinedText(cv::Mat* image, const std::string& text, cv::Point at) {
  cv::putText(*image, text, at, cv::FONT_HERSHEY_SIMPLEX, kFont, cv::Scalar(0, 0, 0), 3,
              cv::LINE_AA);
  cv::putText(*image, text, at, cv::FONT_HERSHEY_SIMPLEX, kFont, cv::Scalar(255, 255, 255), 1,
              cv::LINE_AA);
}

// A label's name in its colour, on a dark box where the colour is light (the footer is light).
void LegendName(cv::Mat* image, Tissue t, cv::Point at) {
  const std::string name(ToString(t));
  const std::array<std::uint8_t, 3> rgb = TissueColour(t);
  const double luma = 0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2];
  if (luma > 120.0) {
    const cv::Rect box(at.x - 3, at.y - kLine + 9, TextWidth(name) + 6, kLine - 4);
    cv::rectangle(*image, box, cv::Scalar(40, 40, 40), cv::FILLED);
  }
  cv::putText(*image, name, at, cv::FONT_HERSHEY_SIMPLEX, kFont, BgrScalar(t), 1, cv::LINE_AA);
}

// `text` broken at spaces into lines no wider than `width` pixels (a longer word stays whole).
std::vector<std::string> Wrap(const std::string& text, int width) {
  std::vector<std::string> lines;
  std::string line, word;
  std::istringstream words(text);
  while (words >> word) {
    const std::string longer = line.empty() ? word : line + " " + word;
    if (!line.empty() && TextWidth(longer) > width) {
      lines.push_back(line);
      line = word;
    } else {
      line = longer;
    }
  }
  if (!line.empty()) lines.push_back(line);
  return lines;
}

// The longest of 1, 2, 5 × 10^k mm not longer than `max_mm`.
double NiceLength(double max_mm) {
  double best = std::pow(10.0, std::floor(std::log10(max_mm)));
  for (double m : {2.0, 5.0, 10.0}) {
    const double candidate = std::pow(10.0, std::floor(std::log10(max_mm))) * m;
    if (candidate <= max_mm) best = candidate;
  }
  return best;
}

// Row marks (raster row, text) are drawn as ticks at both edges of the section.
cv::Mat Render(const Raster& r, const std::string& title,
               const std::vector<std::pair<double, std::string>>& marks) {
  const int k = (kMinWidth + r.cols - 1) / r.cols;
  const double pixel = r.su / k;  // [m]
  const int width = r.cols * k;
  const int height =
      std::max(1, static_cast<int>(std::lround(static_cast<double>(r.rows) * r.sv / pixel)));

  cv::Mat small(r.rows, r.cols, CV_8UC3);
  std::array<bool, kNumTissues> present{};
  for (int v = 0; v < r.rows; ++v) {
    for (int u = 0; u < r.cols; ++u) {
      const Tissue t = r.labels[static_cast<std::size_t>(v) * r.cols + u];
      small.at<cv::Vec3b>(v, u) = Bgr(t);
      present[static_cast<int>(t)] = true;
    }
  }
  cv::Mat section;
  cv::resize(small, section, cv::Size(width, height), 0, 0, cv::INTER_NEAREST);
  for (const auto& [row, text] : marks) {
    const int y = static_cast<int>(std::lround((row + 0.5) * r.sv / pixel));
    for (const int x0 : {0, width - 12}) {
      cv::line(section, {x0, y}, {x0 + 11, y}, cv::Scalar(0, 0, 0), 3);
      cv::line(section, {x0, y}, {x0 + 11, y}, cv::Scalar(255, 255, 255), 1);
    }
    OutlinedText(&section, text, {16, std::clamp(y + 5, 12, std::max(12, height - 2))});
  }

  // The overlay: the path as a yellow line outlined in black, the points as rings with names.
  const auto to_pixel = [&](const cv::Point2d& q) {
    return cv::Point(static_cast<int>(std::lround((q.x + 0.5) * k)),
                     static_cast<int>(std::lround((q.y + 0.5) * r.sv / pixel)));
  };
  if (r.path.size() >= 2) {
    std::vector<cv::Point> line;
    for (const cv::Point2d& q : r.path) line.push_back(to_pixel(q));
    cv::polylines(section, line, false, cv::Scalar(0, 0, 0), 4, cv::LINE_AA);
    cv::polylines(section, line, false, cv::Scalar(0, 230, 255), 2, cv::LINE_AA);
  }
  for (const std::vector<cv::Point2d>& polyline : r.lines) {
    std::vector<cv::Point> line;
    for (const cv::Point2d& q : polyline) line.push_back(to_pixel(q));
    cv::polylines(section, line, false, cv::Scalar(0, 0, 0), 4, cv::LINE_AA);
    cv::polylines(section, line, false, cv::Scalar(255, 255, 255), 2, cv::LINE_AA);
  }
  // Names alternate above and below their points, so that two points close together stay
  // readable.
  for (std::size_t k = 0; k < r.points.size(); ++k) {
    const auto& [q, text] = r.points[k];
    const cv::Point at = to_pixel(q);
    cv::circle(section, at, 6, cv::Scalar(0, 0, 0), 3, cv::LINE_AA);
    cv::circle(section, at, 6, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
    OutlinedText(&section, text, {at.x + 9, k % 2 == 0 ? at.y - 6 : at.y + 18});
  }

  // Legend layout: entries flow left to right and wrap.
  struct Entry {
    Tissue t;
    cv::Point at;
  };
  std::vector<Entry> entries;
  const std::vector<std::string> title_lines = Wrap(title, width - 2 * kMargin);
  const int legend_line = static_cast<int>(title_lines.size());
  int x = kMargin, line = legend_line;
  for (Tissue t : kAllTissues) {
    if (!present[static_cast<int>(t)]) continue;
    const int w = kSwatch + 8 + TextWidth(std::string(ToString(t))) + 18;
    if (x > kMargin && x + w > width - kMargin) {
      x = kMargin;
      ++line;
    }
    entries.push_back({t, {x, kMargin + line * kLine}});
    x += w;
  }
  const int scale_line = line + 1;
  const int footer_height = kMargin + (scale_line + 1) * kLine + kMargin;
  cv::Mat footer(footer_height, width, CV_8UC3, kFooter);
  const auto baseline = [](int top) { return top + kLine - 7; };
  for (std::size_t i = 0; i < title_lines.size(); ++i) {
    cv::putText(footer, title_lines[i], {kMargin, baseline(kMargin + static_cast<int>(i) * kLine)},
                cv::FONT_HERSHEY_SIMPLEX, kFont, kInk, 1, cv::LINE_AA);
  }
  for (const Entry& e : entries) {
    const cv::Rect swatch(e.at.x, e.at.y + (kLine - kSwatch) / 2 - 2, kSwatch, kSwatch);
    cv::rectangle(footer, swatch, BgrScalar(e.t), cv::FILLED);
    cv::rectangle(footer, swatch, kInk, 1);
    LegendName(&footer, e.t, {e.at.x + kSwatch + 8, baseline(e.at.y)});
  }
  // Scale bar: the picture is at its physical aspect, so one bar serves both directions.
  const double width_mm = width * pixel * 1e3;
  const double bar_mm = NiceLength(0.25 * width_mm);
  const int bar_px = std::max(1, static_cast<int>(std::lround(bar_mm * 1e-3 / pixel)));
  const int bar_top = kMargin + scale_line * kLine;
  cv::rectangle(footer, cv::Rect(kMargin, bar_top + 6, bar_px, 5), kInk, cv::FILLED);
  cv::putText(footer, fmt::format("{:g} mm", bar_mm), {kMargin + bar_px + 8, baseline(bar_top)},
              cv::FONT_HERSHEY_SIMPLEX, kFont, kInk, 1, cv::LINE_AA);

  cv::Mat picture;
  cv::vconcat(section, footer, picture);
  return picture;
}

void WritePng(const std::filesystem::path& file, const cv::Mat& image) {
  bool ok = false;
  try {
    ok = cv::imwrite(file.string(), image);
  } catch (const cv::Exception& e) {
    throw std::runtime_error("cannot write " + file.string() + ": " + e.what());
  }
  if (!ok) throw std::runtime_error("cannot write " + file.string());
}

}  // namespace

void WriteOcTreeFile(const AnatomyModel& model, const std::filesystem::path& file) {
  const std::string ext = Lower(file.extension().string());
  if (ext != ".bt" && ext != ".ot") {
    throw std::runtime_error(
        fmt::format("{}: cannot write an occupancy tree as '{}'; expected the extension .bt or .ot",
                    file.string(), ext));
  }
  const std::shared_ptr<const octomap::OcTree> tree = model.octree();
  if (tree == nullptr) {
    throw std::invalid_argument(
        fmt::format("{}: the anatomy model has no occupancy tree (built with build_octree false)",
                    file.string()));
  }
  if (ext == ".bt") {
    WriteFile(file, "the occupancy tree (.bt)",
              [&](std::ostream& out) { tree->writeBinaryConst(out); });
    return;
  }
  LabelColourTree colour(tree->getResolution());
  for (auto it = tree->begin_leafs(), end = tree->end_leafs(); it != end; ++it) {
    octomap::ColorOcTreeNode* node = colour.NodeAt(it.getKey(), it.getDepth());
    node->setLogOdds(it->getLogOdds());
    const std::array<std::uint8_t, 3> rgb =
        TissueColour(AnatomyModel::DecodeLabel(it->getLogOdds()));
    node->setColor(rgb[0], rgb[1], rgb[2]);
  }
  colour.updateInnerOccupancy();
  WriteFile(file, "the colour occupancy tree (.ot)", [&](std::ostream& out) { colour.write(out); });
}

void WritePly(const AnatomyModel& model, const std::filesystem::path& file) {
  const GeometricScan& scan = model.scan();
  const LateralGrid& grid = scan.grid;
  const RigidTransform X_MA = model.X_MScan() * scan.X_MA;
  const std::int64_t n_nodes = grid.size();

  // Counts first (the header precedes the data), then vertices, then faces.
  std::vector<std::int32_t> index(static_cast<std::size_t>(n_nodes));
  const auto build_index = [&](const GeometricSurface& s) {
    std::int32_t count = 0;
    for (std::int64_t n = 0; n < n_nodes; ++n) index[n] = std::isfinite(s.z[n]) ? count++ : -1;
    return count;
  };
  const auto count_faces = [&]() {
    std::int64_t faces = 0;
    for (std::int64_t j = 0; j + 1 < grid.ny; ++j) {
      for (std::int64_t i = 0; i + 1 < grid.nx; ++i) {
        QuadTriangles(grid, index, i, j,
                      [&](std::int32_t, std::int32_t, std::int32_t) { ++faces; });
      }
    }
    return faces;
  };
  std::vector<std::int64_t> vertices_of, faces_of;
  std::int64_t n_vertices = 0, n_faces = 0;
  std::string comments;
  for (std::size_t k = 0; k < scan.surfaces.size(); ++k) {
    const GeometricSurface& s = scan.surfaces[k];
    if (static_cast<std::int64_t>(s.z.size()) != n_nodes) {
      throw std::invalid_argument(fmt::format("{}: surface {} has {} values for a grid of {}",
                                              file.string(), s.label, s.z.size(), n_nodes));
    }
    vertices_of.push_back(build_index(s));
    faces_of.push_back(count_faces());
    comments +=
        fmt::format("comment surface {}: {}, bounds {}, vertices [{}, {}), faces [{}, {})\n", k,
                    s.label, ToString(SurfaceTissue(s.label)), n_vertices,
                    n_vertices + vertices_of.back(), n_faces, n_faces + faces_of.back());
    n_vertices += vertices_of.back();
    n_faces += faces_of.back();
  }
  if (n_vertices > std::numeric_limits<std::int32_t>::max()) {
    throw std::runtime_error(fmt::format("{}: {} vertices are too many for PLY's int indices",
                                         file.string(), n_vertices));
  }

  WriteFile(file, "the PLY surfaces", [&](std::ostream& out) {
    out << "ply\nformat binary_little_endian 1.0\n"
        << "comment sclera anatomy surfaces; units: mm; frame: the model's current OCT frame M\n"
        << comments << "element vertex " << n_vertices << "\n"
        << "property float x\nproperty float y\nproperty float z\n"
        << "property uchar red\nproperty uchar green\nproperty uchar blue\n"
        << "element face " << n_faces << "\n"
        << "property list uchar int vertex_indices\nend_header\n";
    for (const GeometricSurface& s : scan.surfaces) {
      const std::array<std::uint8_t, 3> rgb = TissueColour(SurfaceTissue(s.label));
      for (std::int64_t j = 0; j < grid.ny; ++j) {
        for (std::int64_t i = 0; i < grid.nx; ++i) {
          const float z = s.z[grid.Index(i, j)];
          if (!std::isfinite(z)) continue;
          const Eigen::Vector3d p_M = X_MA * Eigen::Vector3d(grid.X(i), grid.Y(j), z);
          for (int c = 0; c < 3; ++c) PutF32(out, static_cast<float>(p_M[c] * 1e3));
          out.write(reinterpret_cast<const char*>(rgb.data()), 3);
        }
      }
    }
    std::int64_t base = 0;
    for (std::size_t k = 0; k < scan.surfaces.size(); ++k) {
      build_index(scan.surfaces[k]);
      const auto offset = static_cast<std::int32_t>(base);
      for (std::int64_t j = 0; j + 1 < grid.ny; ++j) {
        for (std::int64_t i = 0; i + 1 < grid.nx; ++i) {
          QuadTriangles(grid, index, i, j, [&](std::int32_t a, std::int32_t b, std::int32_t c) {
            out.put(3);
            PutU32(out, static_cast<std::uint32_t>(offset + a));
            PutU32(out, static_cast<std::uint32_t>(offset + b));
            PutU32(out, static_cast<std::uint32_t>(offset + c));
          });
        }
      }
      base += vertices_of[k];
    }
  });
}

std::vector<std::filesystem::path> WriteAnatomyPictures(const AnatomyModel& model,
                                                        const std::filesystem::path& dir,
                                                        int bscans) {
  PictureOptions options;
  options.bscans = bscans;
  return WriteAnatomyPictures(model, dir, options);
}

std::vector<std::filesystem::path> WriteAnatomyPictures(const AnatomyModel& model,
                                                        const std::filesystem::path& dir,
                                                        const PictureOptions& options) {
  const int bscans = options.bscans;
  if (bscans < 0) {
    throw std::invalid_argument(
        fmt::format("WriteAnatomyPictures: bscans is {}; expected 0 or more", bscans));
  }
  std::error_code error;
  std::filesystem::create_directories(dir, error);
  if (error) throw std::runtime_error("cannot create " + dir.string() + ": " + error.message());

  const GeometricScan& scan = model.scan();
  const LateralGrid& grid = scan.grid;
  const RigidTransform X_MA = model.X_MScan() * scan.X_MA;
  const double resolution = model.options().resolution;
  const auto label_at = [&](double x, double y, double z) {
    return model.LabelAt(X_MA * Eigen::Vector3d(x, y, z));
  };

  // Depth range of the surfaces, widened by 10 % on each side.
  double z_min = std::numeric_limits<double>::infinity(), z_max = -z_min;
  for (const GeometricSurface& s : scan.surfaces) {
    for (float z : s.z) {
      if (!std::isfinite(z)) continue;
      z_min = std::min(z_min, static_cast<double>(z));
      z_max = std::max(z_max, static_cast<double>(z));
    }
  }
  if (!(z_min <= z_max)) {
    // No surface at all: the window from its top to the deepest sample.
    z_min = 0.0;
    z_max = 0.0;
    for (float z : scan.bottom) {
      if (std::isfinite(z)) z_max = std::max(z_max, static_cast<double>(z));
    }
  }
  const double widen = z_max > z_min ? 0.1 * (z_max - z_min) : 5.0 * resolution;
  const double z_lo = z_min - widen, z_hi = z_max + widen;
  constexpr int kMaxRows = 4096;
  const int nz = std::clamp(static_cast<int>(std::ceil((z_hi - z_lo) / resolution)), 1, kMaxRows);
  const double dz = (z_hi - z_lo) / nz;

  std::vector<std::int64_t> rows;
  for (int k = 0; k < bscans; ++k) {
    const std::int64_t j = std::llround(static_cast<double>((k + 1) * (grid.ny - 1)) /
                                        static_cast<double>(bscans + 1));
    if (rows.empty() || rows.back() != j) rows.push_back(j);
  }
  const RigidTransform X_AM = X_MA.inverse();
  for (const Eigen::Vector3d& p_M : options.rows_through_M) {
    const double v = ((X_AM * p_M).y() - grid.y0) / grid.dy;
    if (!(v > -0.5 && v < static_cast<double>(grid.ny) - 0.5)) continue;
    rows.push_back(std::clamp<std::int64_t>(std::llround(v), 0, grid.ny - 1));
  }
  std::sort(rows.begin(), rows.end());
  rows.erase(std::unique(rows.begin(), rows.end()), rows.end());
  // The overlay in A; a long path thinned to at most 4000 points for drawing.
  std::vector<Eigen::Vector3d> path_A;
  const std::size_t stride = std::max<std::size_t>(1, options.overlay.path_M.size() / 4000);
  for (std::size_t k = 0; k < options.overlay.path_M.size(); k += stride) {
    path_A.push_back(X_AM * options.overlay.path_M[k]);
  }
  if (!options.overlay.path_M.empty()) path_A.push_back(X_AM * options.overlay.path_M.back());
  const auto overlay = [&](Raster* r, auto&& to_raster) {
    for (const Eigen::Vector3d& p : path_A) r->path.push_back(to_raster(p));
    for (const auto& [p_M, name] : options.overlay.points_M) {
      r->points.emplace_back(to_raster(X_AM * p_M), name);
    }
  };

  std::vector<std::filesystem::path> written;
  const int nx = static_cast<int>(grid.nx);
  for (const std::int64_t j : rows) {
    Raster r;
    r.cols = nx;
    r.rows = nz;
    r.su = grid.dx;
    r.sv = dz;
    r.labels.resize(static_cast<std::size_t>(nx) * nz);
    for (int v = 0; v < nz; ++v) {
      for (int u = 0; u < nx; ++u) {
        r.labels[static_cast<std::size_t>(v) * nx + u] =
            label_at(grid.X(u), grid.Y(j), z_lo + (v + 0.5) * dz);
      }
    }
    const std::string title =
        fmt::format("B-scan {} (y_A = {:.3f} mm): label at each point, z_A {:.3f} to {:.3f} mm", j,
                    grid.Y(j) * 1e3, z_lo * 1e3, z_hi * 1e3);
    overlay(&r, [&](const Eigen::Vector3d& p) {
      return cv::Point2d((p.x() - grid.x0) / grid.dx, (p.z() - z_lo) / dz - 0.5);
    });
    const std::filesystem::path file = dir / fmt::format("{}_bscan_{}.png", options.prefix, j);
    WritePng(file, Render(r, title, {}));
    written.push_back(file);
  }

  if (!options.enface) return written;
  // En face: the first label that is not free down each column from the window's top. Every
  // label's piece starts at a surface, at the column's bottom, or (unknown below a tool's
  // shadow) runs on without end; the surfaces and the bottom are tested just below their depth,
  // and the march at the model's resolution catches anything else.
  double z_end = 0.0;
  for (const GeometricSurface& s : scan.surfaces) {
    for (float z : s.z) {
      if (std::isfinite(z)) z_end = std::max(z_end, static_cast<double>(z));
    }
  }
  for (float z : scan.bottom) {
    if (std::isfinite(z)) z_end = std::max(z_end, static_cast<double>(z));
  }
  z_end += resolution;
  const auto steps = static_cast<std::int64_t>(std::ceil(z_end / resolution));
  constexpr double kJustBelow = 1e-9;  // [m]
  Raster r;
  r.cols = nx;
  r.rows = static_cast<int>(grid.ny);
  r.su = grid.dx;
  r.sv = grid.dy;
  r.labels.resize(static_cast<std::size_t>(grid.size()));
  std::vector<double> depths;
  for (std::int64_t j = 0; j < grid.ny; ++j) {
    for (std::int64_t i = 0; i < grid.nx; ++i) {
      const std::int64_t n = grid.Index(i, j);
      depths.clear();
      for (const GeometricSurface& s : scan.surfaces) {
        if (std::isfinite(s.z[n]) && s.z[n] >= 0.0f) depths.push_back(s.z[n] + kJustBelow);
      }
      if (std::isfinite(scan.bottom[n]) && scan.bottom[n] >= 0.0f) {
        depths.push_back(scan.bottom[n] + kJustBelow);
      }
      std::sort(depths.begin(), depths.end());
      const double x = grid.X(i), y = grid.Y(j);
      Tissue met = Tissue::kUnknown;
      std::size_t next = 0;
      for (std::int64_t step = 0; step <= steps; ++step) {
        const double z = std::min(static_cast<double>(step) * resolution, z_end);
        bool found = false;
        for (; next < depths.size() && depths[next] <= z && !found; ++next) {
          met = label_at(x, y, depths[next]);
          found = !IsFree(met);
        }
        if (found) break;
        met = label_at(x, y, z);
        if (!IsFree(met)) break;
      }
      r.labels[static_cast<std::size_t>(n)] = met;
    }
  }
  std::vector<std::pair<double, std::string>> marks;
  for (const std::int64_t j : rows) marks.emplace_back(static_cast<double>(j), std::to_string(j));
  overlay(&r, [&](const Eigen::Vector3d& p) {
    return cv::Point2d((p.x() - grid.x0) / grid.dx, (p.y() - grid.y0) / grid.dy);
  });
  const std::filesystem::path file = dir / (options.prefix + "_enface.png");
  WritePng(file,
           Render(r, "En face: first tissue met from above (z_A = 0 down); ticks: B-scans", marks));
  written.push_back(file);
  return written;
}

void WriteSectionPicture(const AnatomyModel& model, const std::filesystem::path& file,
                         const Eigen::Vector3d& p_M_centre, const Eigen::Vector3d& u_M,
                         const Eigen::Vector3d& v_M, double width, double height, double pixel,
                         const SectionDrawing& drawing, const std::string& title) {
  constexpr double kTolerance = 1e-9;
  if (std::abs(u_M.norm() - 1.0) > kTolerance || std::abs(v_M.norm() - 1.0) > kTolerance ||
      std::abs(u_M.dot(v_M)) > kTolerance) {
    throw std::invalid_argument("WriteSectionPicture: u_M and v_M must be orthonormal");
  }
  const auto samples = [&](double length, const char* name) {
    const double n = length / pixel;
    if (!(pixel > 0.0) || !(length > 0.0) || !std::isfinite(n) || n < 2.0 || n > 4096.0) {
      throw std::invalid_argument(
          fmt::format("WriteSectionPicture: {} {} m at a pixel of {} m gives {} samples; "
                      "expected 2 to 4096",
                      name, length, pixel, n));
    }
    return static_cast<int>(std::lround(n));
  };
  Raster r;
  r.cols = samples(width, "width");
  r.rows = samples(height, "height");
  r.su = r.sv = pixel;
  // Sample (u, v)'s centre lies at the corner + (u + ½, v + ½) pixels.
  const Eigen::Vector3d corner =
      p_M_centre - 0.5 * r.cols * pixel * u_M - 0.5 * r.rows * pixel * v_M;
  r.labels.resize(static_cast<std::size_t>(r.cols) * r.rows);
  for (int v = 0; v < r.rows; ++v) {
    for (int u = 0; u < r.cols; ++u) {
      r.labels[static_cast<std::size_t>(v) * r.cols + u] =
          model.LabelAt(corner + ((u + 0.5) * pixel) * u_M + ((v + 0.5) * pixel) * v_M);
    }
  }
  const auto to_raster = [&](const Eigen::Vector3d& p_M) {
    const Eigen::Vector3d d = p_M - corner;
    return cv::Point2d(d.dot(u_M) / pixel - 0.5, d.dot(v_M) / pixel - 0.5);
  };
  for (const std::vector<Eigen::Vector3d>& line : drawing.lines_M) {
    std::vector<cv::Point2d> projected;
    for (const Eigen::Vector3d& p : line) projected.push_back(to_raster(p));
    r.lines.push_back(std::move(projected));
  }
  for (const auto& [p_M, name] : drawing.points_M) r.points.emplace_back(to_raster(p_M), name);
  WritePng(file, Render(r, title, {}));
}

}  // namespace sclera
