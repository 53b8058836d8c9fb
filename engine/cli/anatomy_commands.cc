#include "engine/cli/anatomy_commands.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <optional>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/cli/cli.h"
#include "engine/cli/eye_input.h"
#include "engine/cli/parse.h"
#include "geometry/anatomy/anatomy_export.h"
#include "geometry/anatomy/anatomy_model.h"
#include "geometry/oct/recorded_eye.h"
#include "geometry/oct/segmentation.h"
#include "geometry/oct/tool_localization.h"
#include "geometry/oct/volume_io.h"

namespace sclera::cli {
namespace {

using Json = nlohmann::ordered_json;

struct Built {
  RecordedEye eye;
  std::optional<AnatomyModel> model;
  std::optional<Occluder> tool;
};

// Below 5 µm (half the scanner's axial resolution) a tree would only grow, not sharpen.
void CheckResolution(double resolution) {
  if (!(resolution >= 5e-6) || !std::isfinite(resolution) || resolution > 1e-3) {
    throw UsageError(fmt::format("--resolution: {} um is not in [5, 1000]", resolution * 1e6));
  }
}

Built Build(const std::string& path, const std::string& kind_text, int index, double shaft_radius,
            double resolution, bool octree, std::ostream& err) {
  CheckResolution(resolution);
  EyeInput in = OpenEyeVolume(path, kind_text, index);
  Built b;
  b.eye = std::move(in.eye);
  const Volume& volume = in.volume;
  SegmentationOptions seg;
  seg.kind = b.eye.kind;
  seg.axial_resolution = b.eye.scanner.axial_resolution;
  AnatomyInput input;
  input.surfaces = SegmentSurfaces(volume, seg);
  input.volume = &volume;
  input.kind = b.eye.kind;
  input.media = b.eye.media;
  AnatomyOptions options;
  options.resolution = resolution;
  options.build_octree = octree;
  if (shaft_radius > 0.0) {
    ToolLocalizationOptions lo;
    lo.shaft_radius = shaft_radius;
    const ToolLocalization r = LocalizeTool(volume, lo);
    if (r.status == ToolLocalizationStatus::kOk) {
      Eigen::Vector3d tip = r.p_M_tip, axis = r.z_M_tool;
      if (input.media.depth_is_optical_path || input.media.corneal_refraction) {
        CorrectToolPose(ImageToGeometry(input.surfaces, volume, input.kind, input.media), &tip,
                        &axis);
      }
      b.tool = Occluder{tip, axis, lo.shaft_radius};
      options.occluders.push_back(*b.tool);
    } else {
      err << "sclera: no tool found (" << ToString(r.status)
          << "); shadows stay unknown from their top\n";
    }
  }
  b.model.emplace(BuildAnatomy(input, options));
  return b;
}

}  // namespace

int RunAnatomyBuild(const AnatomyBuildCliOptions& o, std::ostream& out, std::ostream& err) {
  if (o.out.empty()) throw UsageError("--out: an output folder is needed");
  // Every value is checked before anything is made or written.
  CheckResolution(o.resolution_um * 1e-6);
  const double shaft_radius = ShaftRadius(o.tool, o.shaft_diameter_mm, false);
  // Then the folder, before the work: it must be there or be made.
  std::error_code made;
  std::filesystem::create_directories(o.out, made);
  if (made || !std::filesystem::is_directory(o.out)) {
    throw UsageError(fmt::format("--out: {}: cannot make this folder{}", o.out,
                                 made ? " (" + made.message() + ")" : ""));
  }
  const auto start = std::chrono::steady_clock::now();
  const Built b =
      Build(o.eye, o.kind, o.volume_index, shaft_radius, o.resolution_um * 1e-6, true, err);
  const double build_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const std::filesystem::path dir(o.out);
  std::vector<std::filesystem::path> files = {dir / "anatomy.bt", dir / "anatomy.ot",
                                              dir / "anatomy.ply"};
  WriteOcTreeFile(*b.model, files[0]);
  WriteOcTreeFile(*b.model, files[1]);
  WritePly(*b.model, files[2]);
  for (const auto& f : WriteAnatomyPictures(*b.model, dir)) files.push_back(f);
  Json labels = Json::array();
  std::string names;
  for (Tissue t : b.model->labels()) {
    labels.push_back(std::string(ToString(t)));
    names += (names.empty() ? "" : ", ") + std::string(ToString(t));
  }
  if (o.json) {
    Json j;
    j["kind"] = std::string(ToString(b.eye.kind));
    j["resolution_um"] = o.resolution_um;
    j["labels"] = labels;
    j["leaves"] = b.model->octree_leaf_count();
    j["memory_bytes"] = b.model->octree_memory_bytes();
    j["build_s"] = build_s;
    j["tool_occluder"] = b.tool.has_value();
    Json list = Json::array();
    for (const auto& f : files) list.push_back(f.string());
    j["files"] = list;
    out << j.dump() << "\n";
  } else {
    out << fmt::format(
        "{} anatomy model ({}) at {} um: {} leaves, {:.1f} MB, built in {:.2f} s; "
        "written to {}\n",
        ToString(b.eye.kind), names, o.resolution_um, b.model->octree_leaf_count(),
        b.model->octree_memory_bytes() / 1e6, build_s, o.out);
  }
  return kExitOk;
}

int RunAnatomyQuery(const AnatomyQueryCliOptions& o, std::ostream& out, std::ostream& err) {
  if (o.points.empty()) throw UsageError("--point: at least one point x,y,z (mm) is needed");
  std::vector<Eigen::Vector3d> points;
  for (const std::string& p : o.points) points.push_back(ParsePointMm("--point", p));
  const Built b = Build(o.eye, o.kind, o.volume_index,
                        ShaftRadius(o.tool, o.shaft_diameter_mm, false), 20e-6, false, err);
  const std::vector<Tissue> labels = b.model->labels();
  Json list = Json::array();
  for (const Eigen::Vector3d& p : points) {
    Json d = Json::object();
    std::string text;
    for (Tissue t : labels) {
      const LabelDistance ld = b.model->SignedDistance(t, p);
      if (!std::isfinite(ld.distance)) continue;
      d[std::string(ToString(t))] = ld.distance * 1e3;
      text += fmt::format("{}{} {:+.4f}", text.empty() ? "" : ", ", ToString(t), ld.distance * 1e3);
    }
    const Tissue at = b.model->LabelAt(p);
    list.push_back({{"point_mm", Json::array({p.x() * 1e3, p.y() * 1e3, p.z() * 1e3})},
                    {"label", std::string(ToString(at))},
                    {"signed_distance_mm", d}});
    if (!o.json) {
      out << fmt::format("({:.4f}, {:.4f}, {:.4f}) mm: {}; signed distance [mm]: {}\n", p.x() * 1e3,
                         p.y() * 1e3, p.z() * 1e3, ToString(at), text);
    }
  }
  if (o.json) out << Json{{"points", list}}.dump() << "\n";
  return kExitOk;
}

}  // namespace sclera::cli
