#include "geometry/calibration/measurements.h"

#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>

#include "geometry/io/yaml_reader.h"

namespace sclera {

const std::vector<std::string>& MeasurementColumns() {
  static const std::vector<std::string> columns = {
      "pose_id",    "set",        "theta1_deg", "theta2_deg", "d3_mm",
      "theta4_deg", "stage_x_mm", "stage_y_mm", "stage_z_mm", "tip_x_mm",
      "tip_y_mm",   "tip_z_mm",   "axis_x",     "axis_y",     "axis_z"};
  return columns;
}

namespace {

struct Field {
  std::string_view text;
  int column = 0;  // 1-based character column
};

std::vector<Field> Split(std::string_view line) {
  std::vector<Field> out;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = line.find(',', start);
    std::string_view f =
        line.substr(start, comma == std::string_view::npos ? line.size() - start : comma - start);
    int column = static_cast<int>(start) + 1;
    while (!f.empty() && (f.front() == ' ' || f.front() == '\t')) {
      f.remove_prefix(1);
      ++column;
    }
    while (!f.empty() && (f.back() == ' ' || f.back() == '\t' || f.back() == '\r')) {
      f.remove_suffix(1);
    }
    out.push_back({f, column});
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return out;
}

}  // namespace

std::vector<PoseMeasurement> ParseMeasurements(std::string_view text,
                                               const std::string& file_label) {
  std::vector<std::string> problems;
  const auto fail = [&](int line, int column, const std::string& message) {
    problems.push_back(fmt::format("{}:{}:{}: {}", file_label, line, column, message));
  };
  const std::vector<std::string>& names = MeasurementColumns();
  std::vector<int> index_of;  // file column → our column
  std::vector<PoseMeasurement> out;
  int line_number = 0;
  std::size_t pos = 0;
  bool header_seen = false;
  while (pos <= text.size()) {
    const std::size_t end = text.find('\n', pos);
    std::string_view line =
        text.substr(pos, end == std::string_view::npos ? text.size() - pos : end - pos);
    pos = end == std::string_view::npos ? text.size() + 1 : end + 1;
    ++line_number;
    std::string_view trimmed = line;
    while (!trimmed.empty() && (trimmed.front() == ' ' || trimmed.front() == '\t')) {
      trimmed.remove_prefix(1);
    }
    while (!trimmed.empty() && (trimmed.back() == '\r' || trimmed.back() == ' ')) {
      trimmed.remove_suffix(1);
    }
    if (trimmed.empty() || trimmed.front() == '#') continue;
    const std::vector<Field> fields = Split(line);
    if (!header_seen) {
      header_seen = true;
      index_of.assign(fields.size(), -1);
      std::vector<bool> found(names.size(), false);
      for (std::size_t k = 0; k < fields.size(); ++k) {
        const auto it = std::find(names.begin(), names.end(), fields[k].text);
        if (it == names.end()) {
          fail(line_number, fields[k].column,
               fmt::format("unknown column '{}'; expected {}", fields[k].text,
                           fmt::join(names, ",")));
          continue;
        }
        const int c = static_cast<int>(it - names.begin());
        if (found[c]) fail(line_number, fields[k].column, fmt::format("column '{}' twice", *it));
        found[c] = true;
        index_of[k] = c;
      }
      for (std::size_t c = 0; c < names.size(); ++c) {
        if (!found[c]) fail(line_number, 1, fmt::format("missing column '{}'", names[c]));
      }
      if (!problems.empty()) break;
      continue;
    }
    if (fields.size() != index_of.size()) {
      fail(line_number, 1, fmt::format("{} fields, expected {}", fields.size(), index_of.size()));
      continue;
    }
    PoseMeasurement m;
    m.line = line_number;
    std::array<double, 15> v{};
    bool ok = true;
    for (std::size_t k = 0; k < fields.size(); ++k) {
      const int c = index_of[k];
      const Field& f = fields[k];
      if (c == 0) {
        if (f.text.empty()) {
          fail(line_number, f.column, "pose_id: empty");
          ok = false;
        }
        m.pose_id = std::string(f.text);
      } else if (c == 1) {
        if (f.text == "calibration" || f.text == "validation") {
          m.validation = f.text == "validation";
        } else {
          fail(line_number, f.column,
               fmt::format("set: '{}' is neither calibration nor validation", f.text));
          ok = false;
        }
      } else {
        double x = 0.0;
        const auto [ptr, ec] = std::from_chars(f.text.data(), f.text.data() + f.text.size(), x);
        if (ec != std::errc() || ptr != f.text.data() + f.text.size() || !std::isfinite(x)) {
          fail(line_number, f.column,
               fmt::format("{}: '{}' is not a finite number", names[c], f.text));
          ok = false;
        }
        v[c] = x;
      }
    }
    if (!ok) continue;
    constexpr double kDeg = M_PI / 180.0, kMm = 1e-3;
    m.q = JointVector(v[2] * kDeg, v[3] * kDeg, v[4] * kMm, v[5] * kDeg);
    m.stage = Eigen::Vector3d(v[6], v[7], v[8]) * kMm;
    m.p_M_tip = Eigen::Vector3d(v[9], v[10], v[11]) * kMm;
    const Eigen::Vector3d axis(v[12], v[13], v[14]);
    if (std::abs(axis.norm() - 1.0) > 1e-3) {
      int column = 1;
      for (std::size_t k = 0; k < fields.size(); ++k) {
        if (index_of[k] == 12) column = fields[k].column;
      }
      fail(line_number, column,
           fmt::format("axis: length {:.6f} is more than 1e-3 from 1 (a unit vector is expected)",
                       axis.norm()));
      continue;
    }
    m.z_M_tool = axis.normalized();
    out.push_back(m);
  }
  if (!header_seen) fail(1, 1, "no header row (and no measurements)");
  if (problems.empty() && out.empty()) fail(line_number, 1, "no measurements");
  if (!problems.empty()) {
    std::string message = fmt::format("{}: {} problem(s):", file_label, problems.size());
    for (const std::string& p : problems) message += "\n  " + p;
    throw SchemaError(message, problems);
  }
  return out;
}

std::vector<PoseMeasurement> LoadMeasurements(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw std::runtime_error(fmt::format("{}: cannot be read", file.string()));
  std::ostringstream text;
  text << in.rdbuf();
  return ParseMeasurements(text.str(), file.string());
}

void SaveMeasurements(const std::vector<PoseMeasurement>& measurements,
                      const std::filesystem::path& file) {
  std::ofstream out(file, std::ios::trunc);
  if (!out) throw std::runtime_error(fmt::format("{}: cannot be written", file.string()));
  out << fmt::format("{}\n", fmt::join(MeasurementColumns(), ","));
  constexpr double kDeg = 180.0 / M_PI, kMm = 1e3;
  for (const PoseMeasurement& m : measurements) {
    out << fmt::format(
        "{},{},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},"
        "{:.17g},{:.17g},{:.17g}\n",
        m.pose_id, m.validation ? "validation" : "calibration", m.q[0] * kDeg, m.q[1] * kDeg,
        m.q[2] * kMm, m.q[3] * kDeg, m.stage.x() * kMm, m.stage.y() * kMm, m.stage.z() * kMm,
        m.p_M_tip.x() * kMm, m.p_M_tip.y() * kMm, m.p_M_tip.z() * kMm, m.z_M_tool.x(),
        m.z_M_tool.y(), m.z_M_tool.z());
  }
  if (!out) throw std::runtime_error(fmt::format("{}: cannot be written", file.string()));
}

}  // namespace sclera
