// The learned-model path of the segmentation: an ONNX model run through OpenCV's dnn module,
// its per-row probabilities decoded by the same graph search as the classical path.
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/dnn.hpp>

#include "geometry/oct/segmentation.h"
#include "geometry/oct/segmentation_bscan.h"
#include "geometry/oct/segmentation_graph.h"

namespace sclera {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

std::string ShapeText(const cv::Mat& m) {
  std::string text;
  for (int d = 0; d < m.dims; ++d) text += (d ? " x " : "") + std::to_string(m.size[d]);
  return text.empty() ? "(empty)" : text;
}

void CheckOptions(const ModelSegmentationOptions& o) {
  if (!(o.min_probability > 0.0 && o.min_probability < 1.0)) {
    throw std::invalid_argument("model segmentation option min_probability is " +
                                std::to_string(o.min_probability) + ", expected a value in (0, 1)");
  }
  if (!(o.max_slope > 0.0) || !std::isfinite(o.max_slope)) {
    throw std::invalid_argument("model segmentation option max_slope is " +
                                std::to_string(o.max_slope) + ", expected a finite value > 0");
  }
  if (o.batch < 1) {
    throw std::invalid_argument("model segmentation option batch is " + std::to_string(o.batch) +
                                ", expected ≥ 1");
  }
  if (!(o.display_range_db > 0.0) || !std::isfinite(o.display_range_db)) {
    throw std::invalid_argument("model segmentation option display_range_db is " +
                                std::to_string(o.display_range_db) +
                                ", expected a finite value > 0");
  }
  for (const std::string& label : o.labels) {
    if (label.empty()) throw std::invalid_argument("model segmentation: a label is empty");
  }
}

// Sub-row position of a surface at row z of a probability column p[0 … rows − 1]: the centroid
// of the probability above the midpoint between its peak and the floor, over the contiguous
// rows around z (a plateau of equal values is centred, a single peak stays put).
float SubRow(const float* p, int rows, int z, float floor) {
  int peak = z;
  for (int k = std::max(0, z - 1); k <= std::min(rows - 1, z + 1); ++k) {
    if (p[k] > p[peak]) peak = k;
  }
  const float level = 0.5f * (p[peak] + floor);
  double weight = 0.0, moment = 0.0;
  for (int k = peak; k >= 0 && k >= peak - 4 && p[k] > level; --k) {
    weight += p[k] - level;
    moment += (p[k] - level) * k;
  }
  for (int k = peak + 1; k < rows && k <= peak + 4 && p[k] > level; ++k) {
    weight += p[k] - level;
    moment += (p[k] - level) * k;
  }
  return weight > 0.0 ? static_cast<float>(moment / weight) : static_cast<float>(z);
}

}  // namespace

std::vector<LabelledSurface> SegmentWithModel(const Volume& volume,
                                              const std::filesystem::path& model,
                                              const ModelSegmentationOptions& options) {
  CheckOptions(options);
  const internal::BScanLayout layout = internal::BScanLayout::Of(volume);
  const std::vector<std::string> labels =
      options.labels.empty() ? SurfaceLabels(options.kind) : options.labels;
  const int channels = static_cast<int>(labels.size());
  cv::dnn::Net net;
  try {
    net = cv::dnn::readNetFromONNX(model.string());
  } catch (const cv::Exception& e) {
    throw std::runtime_error(model.string() + ": cannot read the ONNX model: " + e.what());
  }
  if (net.empty()) throw std::runtime_error(model.string() + ": the ONNX model is empty");
  net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);

  // Intensities in [0, 1]: integer voxels over their type's range, float (dB) voxels over the
  // display range above their 1st percentile.
  internal::IntensityMap map;
  switch (volume.type()) {
    case VoxelType::kUInt8:
      map.scale = 1.0f / 255.0f;
      break;
    case VoxelType::kUInt16:
      map.scale = 1.0f / 65535.0f;
      break;
    case VoxelType::kFloat32:
      map.scale = static_cast<float>(1.0 / options.display_range_db);
      map.offset = static_cast<float>(internal::VoxelQuantile(volume, 0.01) * map.scale);
      break;
  }
  map.ceiling = 1.0f;

  std::vector<LabelledSurface> surfaces(labels.size());
  for (std::size_t c = 0; c < labels.size(); ++c) {
    surfaces[c].label = labels[c];
    surfaces[c].depth = internal::EmptyHeightMap(volume, layout);
  }
  const int rows = static_cast<int>(layout.rows), columns = static_cast<int>(layout.columns);
  PathSearchOptions search;
  search.max_jump = std::max(
      1,
      static_cast<int>(std::ceil(options.max_slope * layout.column_spacing / layout.row_spacing)));
  search.jump_penalty = 0.01;
  search.absent_reward = 0.0;
  search.restart_penalty = 1.0;
  const auto floor = static_cast<float>(options.min_probability);

  Eigen::MatrixXf bscan, score(rows, columns), probability(rows, columns);
  for (std::int64_t first = 0; first < layout.count; first += options.batch) {
    const int n = static_cast<int>(std::min<std::int64_t>(options.batch, layout.count - first));
    const int input_size[] = {n, 1, rows, columns};
    cv::Mat input(4, input_size, CV_32F);
    for (int i = 0; i < n; ++i) {
      internal::ReadBScan(volume, layout, first + i, map, &bscan);
      for (int z = 0; z < rows; ++z) {
        float* row = input.ptr<float>(i, 0, z);
        for (int x = 0; x < columns; ++x) row[x] = bscan(z, x);
      }
    }
    cv::Mat output;
    try {
      net.setInput(input);
      output = net.forward();
    } catch (const cv::Exception& e) {
      throw std::runtime_error(model.string() + ": the model failed on input " + ShapeText(input) +
                               ": " + e.what());
    }
    if (output.dims != 4 || output.size[0] != n || output.size[1] != channels ||
        output.size[2] != rows || output.size[3] != columns || output.type() != CV_32F) {
      throw std::runtime_error(model.string() + ": output is " + ShapeText(output) + ", expected " +
                               std::to_string(n) + " x " + std::to_string(channels) + " x " +
                               std::to_string(rows) + " x " + std::to_string(columns) +
                               " float (N x labels x H x W)");
    }
    for (int i = 0; i < n; ++i) {
      const std::int64_t j = first + i;
      std::vector<int> previous(static_cast<std::size_t>(columns), kAbsentRow);
      for (int c = 0; c < channels; ++c) {
        for (int z = 0; z < rows; ++z) {
          const float* row = output.ptr<float>(i, c, z);
          for (int x = 0; x < columns; ++x) {
            probability(z, x) = row[x];
            score(z, x) = std::isfinite(row[x]) ? row[x] - floor : kNaN;
          }
        }
        // Each surface below the previous one found in that column (channels in depth order).
        ColumnBand band = ColumnBand::Full(rows, columns);
        for (int x = 0; x < columns; ++x) {
          if (previous[x] != kAbsentRow) band.lo[x] = std::min(rows, previous[x] + 1);
        }
        const std::vector<int> path = FindBestPath(score, band, search);
        float* out = surfaces[c].depth.values.data() + j * columns;
        for (int x = 0; x < columns; ++x) {
          if (path[x] == kAbsentRow || !(probability(path[x], x) >= floor)) continue;
          previous[x] = path[x];
          out[x] = static_cast<float>(SubRow(probability.col(x).data(), rows, path[x], floor) *
                                      layout.row_spacing);
        }
      }
    }
  }
  return surfaces;
}

}  // namespace sclera
