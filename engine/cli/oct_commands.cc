#include "engine/cli/oct_commands.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/cli/cli.h"
#include "engine/cli/eye_input.h"
#include "engine/cli/parse.h"
#include "geometry/anatomy/optical_correction.h"
#include "geometry/oct/eye_phantom.h"
#include "geometry/oct/recorded_eye.h"
#include "geometry/oct/segmentation.h"
#include "geometry/oct/tool_localization.h"
#include "geometry/oct/volume_io.h"

namespace sclera::cli {
namespace {

using Json = nlohmann::ordered_json;

std::array<std::int64_t, 3> ParseSize(const std::string& text) {
  std::array<std::int64_t, 3> size{};
  unsigned long long a = 0, b = 0, c = 0;
  char x1 = 0, x2 = 0, extra = 0;
  if (std::sscanf(text.c_str(), "%llu%c%llu%c%llu%c", &a, &x1, &b, &x2, &c, &extra) != 5 ||
      x1 != 'x' || x2 != 'x') {
    throw UsageError("--size: '" + text + "' is not NXxNYxND (e.g. 128x32x384)");
  }
  size = {static_cast<std::int64_t>(a), static_cast<std::int64_t>(b), static_cast<std::int64_t>(c)};
  for (const std::int64_t n : size) {
    if (n < 2 || n > 8192)
      throw UsageError("--size: '" + text + "': each count must lie in [2, 8192]");
  }
  return size;
}

// Progress on a terminal: "phantom: 42%" rewritten in place.
struct Progress {
  std::ostream& err;
  bool tty = ::isatty(STDERR_FILENO) != 0;
  int last = -1;
  void operator()(double fraction) {
    const int percent = static_cast<int>(std::floor(fraction * 100.0));
    if (!tty || percent == last) return;
    last = percent;
    err << "\rphantom: " << percent << "%" << std::flush;
    if (percent >= 100) err << "\n";
  }
};

Json Mm(const Eigen::Vector3d& p) { return Json::array({p.x() * 1e3, p.y() * 1e3, p.z() * 1e3}); }

}  // namespace

int RunLocalize(const LocalizeCliOptions& o, std::ostream& out) {
  ToolLocalizationOptions options;
  options.shaft_radius = ShaftRadius(o.tool, o.shaft_diameter_mm, true);
  // The kind does not matter to localization: a bare volume may come without one.
  const bool bare_volume = std::filesystem::is_regular_file(o.eye) &&
                           std::filesystem::path(o.eye).filename() != "eye.yaml";
  const EyeInput in =
      OpenEyeVolume(o.eye, o.kind.empty() && bare_volume ? "posterior" : o.kind, o.volume_index);
  ToolLocalization r = LocalizeTool(in.volume, options);
  std::vector<std::filesystem::path> pictures;
  if (!o.png.empty()) pictures = WriteLocalizationPictures(in.volume, r, o.png);
  const bool found = r.status == ToolLocalizationStatus::kOk;
  // A scan whose depth is optical path (or bent at the cornea): the tool was found in the
  // image; its pose in geometry follows the rays through the segmented media.
  const bool media = in.eye.media.depth_is_optical_path || in.eye.media.corneal_refraction;
  if (found && media) {
    SegmentationOptions seg;
    seg.kind = in.eye.kind;
    seg.axial_resolution = in.eye.scanner.axial_resolution;
    const ImageToGeometry map(SegmentSurfaces(in.volume, seg), in.volume, in.eye.kind,
                              in.eye.media);
    CorrectToolPose(map, &r.p_M_tip, &r.z_M_tool);
  }
  if (o.json) {
    Json j;
    j["status"] = std::string(ToString(r.status));
    if (found) {
      j["tip_mm"] = Mm(r.p_M_tip);
      j["axis"] = Json::array({r.z_M_tool.x(), r.z_M_tool.y(), r.z_M_tool.z()});
      j["rms_residual_um"] = r.rms_residual * 1e6;
    }
    j["frame"] = "M";
    j["media_corrected"] = found && media;
    j["points"] = r.point_count;
    j["message"] = r.message;
    if (!pictures.empty()) {
      Json files = Json::array();
      for (const auto& f : pictures) files.push_back(f.string());
      j["pictures"] = files;
    }
    out << j.dump() << "\n";
  } else if (found) {
    out << fmt::format(
        "tool tip ({:.4f}, {:.4f}, {:.4f}) mm in M, axis ({:.5f}, {:.5f}, {:.5f}), "
        "{} points, cylinder residual {:.1f} um\n",
        r.p_M_tip.x() * 1e3, r.p_M_tip.y() * 1e3, r.p_M_tip.z() * 1e3, r.z_M_tool.x(),
        r.z_M_tool.y(), r.z_M_tool.z(), r.point_count, r.rms_residual * 1e6);
  } else {
    out << fmt::format("no tool found ({}): {}\n", ToString(r.status), r.message);
  }
  return found ? kExitOk : kExitUnreachable;
}

int RunSegment(const SegmentCliOptions& o, std::ostream& out) {
  const EyeInput in = OpenEyeVolume(o.eye, o.kind, o.volume_index);
  std::vector<LabelledSurface> surfaces;
  if (o.model.empty()) {
    SegmentationOptions options;
    options.kind = in.eye.kind;
    options.axial_resolution = in.eye.scanner.axial_resolution;
    surfaces = SegmentSurfaces(in.volume, options);
  } else {
    if (!std::filesystem::exists(o.model))
      throw UsageError("--model: " + o.model + ": no such file");
    ModelSegmentationOptions options;
    options.kind = in.eye.kind;
    surfaces = SegmentWithModel(in.volume, o.model, options);
  }
  const std::vector<std::filesystem::path> files = WriteSegmentation(surfaces, o.out);
  std::vector<std::filesystem::path> pictures;
  if (!o.png.empty()) pictures = WriteSegmentationPictures(in.volume, surfaces, o.png);
  Json list = Json::array();
  std::string summary;
  for (std::size_t i = 0; i < surfaces.size(); ++i) {
    const auto& values = surfaces[i].depth.values;
    const auto found =
        std::count_if(values.begin(), values.end(), [](float v) { return !std::isnan(v); });
    const double fraction = values.empty() ? 0.0 : static_cast<double>(found) / values.size();
    list.push_back(
        {{"label", surfaces[i].label}, {"file", files[i].string()}, {"found_fraction", fraction}});
    summary +=
        fmt::format("{}{} {:.0f}%", summary.empty() ? "" : ", ", surfaces[i].label, 100 * fraction);
  }
  if (o.json) {
    Json j;
    j["kind"] = std::string(ToString(in.eye.kind));
    j["method"] = o.model.empty() ? "graph_search" : "onnx";
    j["surfaces"] = list;
    if (!pictures.empty()) {
      Json p = Json::array();
      for (const auto& f : pictures) p.push_back(f.string());
      j["pictures"] = p;
    }
    out << j.dump() << "\n";
  } else {
    out << fmt::format("{} surfaces written to {} (columns found: {})\n", surfaces.size(), o.out,
                       summary);
  }
  return kExitOk;
}

int RunPhantom(const PhantomCliOptions& o, std::ostream& out, std::ostream& err) {
  PhantomOptions p;
  try {
    p.kind = EyeKindFromString(o.kind);
  } catch (const std::invalid_argument& e) {
    throw UsageError(std::string("--kind: ") + e.what());
  }
  p.seed = o.seed;
  if (!o.size.empty()) p.size = ParseSize(o.size);
  if (!o.field_of_view.empty()) {
    const std::vector<double> f =
        ParseNumberList("--fov", o.field_of_view, 3, "x_mm,y_mm,depth_mm");
    for (double v : f) {
      if (!(v > 0.0 && v <= 50.0)) throw UsageError("--fov: each extent must lie in (0, 50] mm");
    }
    p.field_of_view = Eigen::Vector3d(f[0], f[1], f[2]) * 1e-3;
  }
  if (o.tool == "random") {
    p.random_tool = true;
  } else if (o.tool != "none") {
    const std::vector<double> t = ParseNumberList(
        "--tool", o.tool, 7,
        "tip_x_mm,tip_y_mm,tip_z_mm,axis_x,axis_y,axis_z,diameter_mm (or none, random)");
    PhantomTool tool;
    tool.tip = Eigen::Vector3d(t[0], t[1], t[2]) * 1e-3;
    tool.axis = Eigen::Vector3d(t[3], t[4], t[5]);
    if (!(tool.axis.norm() > 1e-9)) throw UsageError("--tool: the axis must not be zero");
    tool.axis.normalize();
    if (!(t[6] > 0.0)) throw UsageError("--tool: the diameter must be positive");
    tool.shaft_radius = 0.5e-3 * t[6];
    p.tool = tool;
  }
  p.optics = o.optics;
  p.depth_fastest = !o.depth_last;
  if (o.type == "uint8") {
    p.voxel_type = VoxelType::kUInt8;
  } else if (o.type == "uint16") {
    p.voxel_type = VoxelType::kUInt16;
  } else if (o.type == "float") {
    p.voxel_type = VoxelType::kFloat32;
  } else {
    throw UsageError("--type: '" + o.type + "' is not one of uint8, uint16, float");
  }
  Progress progress{err};
  p.progress = [&progress](double f) { progress(f); };
  const Phantom phantom = MakePhantom(p);
  const std::string description =
      fmt::format("synthetic {} pig eye, seed {}{}{}", ToString(p.kind), p.seed,
                  p.optics ? ", optical-path depth and corneal refraction" : "",
                  phantom.tool ? ", with a tool" : "");
  const RecordedEye eye = WritePhantomEye(phantom, o.out, description);

  const Volume& v = phantom.volume;
  if (o.json) {
    Json j;
    j["folder"] = eye.folder.string();
    j["kind"] = std::string(ToString(p.kind));
    j["volume"] = eye.volumes[0].file.string();
    j["sizes"] = {v.size(0), v.size(1), v.size(2)};
    j["spacing_mm"] = {v.spacing(0) * 1e3, v.spacing(1) * 1e3, v.spacing(2) * 1e3};
    j["depth_axis"] = v.depth_axis();
    j["optics"] = p.optics;
    if (phantom.tool) {
      j["tool"] = {
          {"tip_mm",
           {phantom.tool->tip.x() * 1e3, phantom.tool->tip.y() * 1e3, phantom.tool->tip.z() * 1e3}},
          {"axis", {phantom.tool->axis.x(), phantom.tool->axis.y(), phantom.tool->axis.z()}},
          {"shaft_diameter_mm", 2e3 * phantom.tool->shaft_radius}};
    }
    Json labels = Json::array();
    for (const SurfaceTruth& s : phantom.surfaces) labels.push_back(s.label);
    j["surfaces"] = labels;
    out << j.dump() << "\n";
  } else {
    out << fmt::format(
        "{}: {} ({}x{}x{} {}, {:.2f} x {:.2f} x {:.2f} mm){}\n", eye.folder.string(), description,
        v.size(0), v.size(1), v.size(2), ToString(v.type()), v.size(0) * v.spacing(0) * 1e3,
        v.size(1) * v.spacing(1) * 1e3, v.size(2) * v.spacing(2) * 1e3,
        phantom.tool
            ? fmt::format(", tool tip ({:.3f}, {:.3f}, {:.3f}) mm", phantom.tool->tip.x() * 1e3,
                          phantom.tool->tip.y() * 1e3, phantom.tool->tip.z() * 1e3)
            : "");
  }
  return kExitOk;
}

}  // namespace sclera::cli
