#include "engine/cli/oct_commands.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/cli/cli.h"
#include "engine/cli/parse.h"
#include "geometry/oct/eye_phantom.h"
#include "geometry/oct/recorded_eye.h"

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

}  // namespace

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
