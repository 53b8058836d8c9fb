#include "geometry/oct/recorded_eye.h"
#include "geometry/io/text_file.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <stdexcept>

#include <fmt/format.h>

#include "geometry/io/yaml_reader.h"
#include "geometry/oct/nrrd.h"
#include "geometry/oct/volume_io.h"

namespace sclera {
namespace {

constexpr char kManifestName[] = "eye.yaml";

std::filesystem::path ResolveExisting(const YamlField& parent, std::string_view key,
                                      const std::filesystem::path& folder) {
  const std::string name = parent.String(key);
  if (name.empty()) return {};
  const std::filesystem::path path = folder / name;
  if (!std::filesystem::exists(path)) parent.Child(key).Fail("file '" + name + "' does not exist");
  return path;
}

Eigen::Vector3d Vector3(const std::vector<double>& v) { return {v[0], v[1], v[2]}; }

std::string Relative(const std::filesystem::path& path, const std::filesystem::path& folder) {
  const std::filesystem::path rel = path.lexically_relative(folder);
  if (!rel.empty() && *rel.begin() != "..") return rel.generic_string();
  return path.generic_string();
}

}  // namespace

RecordedEye LoadRecordedEye(const std::filesystem::path& folder_or_manifest) {
  const bool is_dir = std::filesystem::is_directory(folder_or_manifest);
  const std::filesystem::path manifest =
      is_dir ? folder_or_manifest / kManifestName : folder_or_manifest;
  RecordedEye eye;
  eye.folder = manifest.parent_path();
  const YamlReader reader(manifest);
  const YamlField root = reader.root();
  if (root.ExpectMap({"kind", "description", "scanner", "media", "volumes", "bscan_stream"})) {
    const std::string kind = root.String("kind", {"anterior", "posterior"});
    if (!kind.empty()) eye.kind = EyeKindFromString(kind);
    if (root.Has("description")) eye.description = root.String("description");
    const YamlField scanner = root.Child("scanner");
    if (scanner.ExpectMap({"model", "axial_resolution", "lateral_resolution"})) {
      eye.scanner.model = scanner.String("model");
      eye.scanner.axial_resolution = scanner.Quantity("axial_resolution", dim::kLength);
      eye.scanner.lateral_resolution = scanner.Quantity("lateral_resolution", dim::kLength);
    }
    const YamlField media = root.Child("media");
    if (media.ExpectMap({"depth", "refraction", "group_index"})) {
      eye.media.depth_is_optical_path =
          media.String("depth", {"optical_path", "geometric"}) == "optical_path";
      eye.media.corneal_refraction = media.String("refraction", {"corneal", "none"}) == "corneal";
      const YamlField n = media.Child("group_index");
      if (n.ExpectMap(
              {"air", "cornea", "aqueous", "lens", "vitreous", "retina", "iris", "choroid"})) {
        OcularMedia& g = eye.media.group_index;
        for (auto [key, value] : {std::pair{"air", &g.air},
                                  {"cornea", &g.cornea},
                                  {"aqueous", &g.aqueous},
                                  {"lens", &g.lens},
                                  {"vitreous", &g.vitreous},
                                  {"retina", &g.retina},
                                  {"iris", &g.iris},
                                  {"choroid", &g.choroid}}) {
          // iris and choroid are optional (older manifests): the defaults stand.
          const bool optional =
              std::string_view(key) == "iris" || std::string_view(key) == "choroid";
          if (optional && !n.Has(key)) continue;
          *value = n.Quantity(key, dim::kDimensionless);
          if (std::isfinite(*value) && !(*value >= 1.0 && *value <= 2.0)) {
            n.Child(key).Fail("a group index must lie in [1, 2]");
          }
        }
      }
    }
    const std::vector<YamlField> volumes = root.Sequence("volumes");
    if (root.Has("volumes") && volumes.empty() && root.Child("volumes").node().IsSequence()) {
      root.Child("volumes").Fail("at least one volume is required");
    }
    for (const YamlField& v : volumes) {
      EyeVolume entry;
      if (!v.ExpectMap({"file", "time", "truth"})) continue;
      entry.file = ResolveExisting(v, "file", eye.folder);
      entry.time = v.Quantity("time", dim::kTime);
      if (v.Has("truth")) {
        const YamlField truth = v.Child("truth");
        if (truth.ExpectMap({"tool", "surfaces"})) {
          if (truth.Has("tool")) {
            const YamlField tool = truth.Child("tool");
            if (tool.ExpectMap({"tip", "axis", "shaft_diameter"})) {
              PhantomTool t;
              t.tip = Vector3(tool.QuantityList("tip", 3, dim::kLength));
              t.axis = Vector3(tool.QuantityList("axis", 3, dim::kDimensionless));
              t.shaft_radius = 0.5 * tool.Quantity("shaft_diameter", dim::kLength);
              if (t.axis.allFinite() && std::abs(t.axis.norm() - 1.0) > 1e-6) {
                tool.Child("axis").Fail("the tool axis must be a unit vector");
              }
              entry.tool_truth = t;
            }
          }
          if (truth.Has("surfaces")) {
            const YamlField surfaces = truth.Child("surfaces");
            if (surfaces.IsMap()) {
              for (const auto& item : surfaces.node()) {
                const std::string label = item.first.as<std::string>("");
                const auto& labels = SurfaceLabels(eye.kind);
                const YamlField s = surfaces.Child(label);
                if (std::find(labels.begin(), labels.end(), label) == labels.end()) {
                  s.Fail("not a surface label of a " + std::string(ToString(eye.kind)) + " eye");
                  continue;
                }
                if (!s.ExpectMap({"geometric", "image"})) continue;
                entry.surface_truth.push_back({label, ResolveExisting(s, "geometric", eye.folder),
                                               ResolveExisting(s, "image", eye.folder)});
              }
            } else {
              surfaces.Fail("expected a map of surface labels");
            }
          }
        }
      }
      eye.volumes.push_back(std::move(entry));
    }
    if (root.Has("bscan_stream")) {
      const YamlField b = root.Child("bscan_stream");
      if (b.ExpectMap({"file", "rate"})) {
        BScanStream stream;
        stream.file = ResolveExisting(b, "file", eye.folder);
        stream.rate = b.Quantity("rate", dim::kFrequency);
        if (std::isfinite(stream.rate) && !(stream.rate > 0.0))
          b.Child("rate").Fail("must be positive");
        eye.bscan_stream = stream;
      }
    }
  }
  reader.ThrowIfErrors();
  return eye;
}

void SaveRecordedEyeManifest(const RecordedEye& eye) {
  std::string out = "# sclera recorded eye\n";
  out += fmt::format("kind: {}\n", ToString(eye.kind));
  if (!eye.description.empty()) out += fmt::format("description: \"{}\"\n", eye.description);
  out += fmt::format(
      "scanner:\n  model: \"{}\"\n  axial_resolution: {:.6g} um\n  lateral_resolution: {:.6g} um\n",
      eye.scanner.model, eye.scanner.axial_resolution * 1e6, eye.scanner.lateral_resolution * 1e6);
  const OcularMedia& g = eye.media.group_index;
  out += fmt::format(
      "media:\n  depth: {}\n  refraction: {}\n  group_index: {{air: {}, cornea: {}, aqueous: {}, "
      "lens: {}, vitreous: {}, retina: {}, iris: {}, choroid: {}}}\n",
      eye.media.depth_is_optical_path ? "optical_path" : "geometric",
      eye.media.corneal_refraction ? "corneal" : "none", g.air, g.cornea, g.aqueous, g.lens,
      g.vitreous, g.retina, g.iris, g.choroid);
  out += "volumes:\n";
  for (const EyeVolume& v : eye.volumes) {
    out += fmt::format("  - file: {}\n    time: {:.9g} s\n", Relative(v.file, eye.folder), v.time);
    if (v.tool_truth || !v.surface_truth.empty()) out += "    truth:\n";
    if (v.tool_truth) {
      const PhantomTool& t = *v.tool_truth;
      out += fmt::format(
          "      tool: {{tip: [{:.17g} mm, {:.17g} mm, {:.17g} mm], axis: [{:.17g}, {:.17g}, "
          "{:.17g}], "
          "shaft_diameter: {:.17g} mm}}\n",
          t.tip.x() * 1e3, t.tip.y() * 1e3, t.tip.z() * 1e3, t.axis.x(), t.axis.y(), t.axis.z(),
          2e3 * t.shaft_radius);
    }
    if (!v.surface_truth.empty()) {
      out += "      surfaces:\n";
      for (const SurfaceTruthFiles& s : v.surface_truth) {
        out += fmt::format("        {}: {{geometric: {}, image: {}}}\n", s.label,
                           Relative(s.geometric, eye.folder), Relative(s.image, eye.folder));
      }
    }
  }
  if (eye.bscan_stream) {
    out += fmt::format("bscan_stream: {{file: {}, rate: {:.9g} Hz}}\n",
                       Relative(eye.bscan_stream->file, eye.folder), eye.bscan_stream->rate);
  }
  const std::filesystem::path file = eye.folder / kManifestName;
  WriteTextFileAtomically(file, out);
}

RecordedEye OpenEye(const std::filesystem::path& path, const std::optional<EyeKind>& kind) {
  if (std::filesystem::is_directory(path) || path.extension() == ".yaml") {
    RecordedEye eye = LoadRecordedEye(path);
    if (kind && *kind != eye.kind) {
      throw std::invalid_argument("--kind " + std::string(ToString(*kind)) + " contradicts " +
                                  (eye.folder / kManifestName).string() + ", which says " +
                                  std::string(ToString(eye.kind)));
    }
    return eye;
  }
  if (!kind) {
    throw std::invalid_argument(path.string() +
                                ": a single volume needs --kind anterior|posterior");
  }
  if (!std::filesystem::exists(path)) throw std::invalid_argument(path.string() + ": no such file");
  RecordedEye eye;
  eye.folder = path.parent_path();
  eye.kind = *kind;
  eye.description = "single volume " + path.filename().string();
  // A bare volume is taken as geometric: every index 1, no refraction.
  eye.media.group_index = {1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0};
  EyeVolume v;
  v.file = path;
  eye.volumes.push_back(v);
  return eye;
}

RecordedEye WritePhantomEye(const Phantom& phantom, const std::filesystem::path& folder,
                            const std::string& description) {
  std::filesystem::create_directories(folder / "truth");
  RecordedEye eye;
  eye.folder = folder;
  eye.kind = phantom.options.kind;
  eye.description = description;
  eye.scanner.model = "Telesto-class (synthetic)";
  eye.scanner.axial_resolution = phantom.options.scanner.axial_resolution;
  eye.scanner.lateral_resolution = phantom.options.scanner.lateral_resolution;
  eye.media.depth_is_optical_path = phantom.options.optics;
  eye.media.corneal_refraction =
      phantom.options.optics && phantom.options.kind == EyeKind::kAnterior;
  eye.media.group_index = phantom.options.media;
  EyeVolume v;
  v.file = folder / "volume.nrrd";
  WriteNrrd(phantom.volume, v.file);
  v.tool_truth = phantom.tool;
  for (const SurfaceTruth& s : phantom.surfaces) {
    SurfaceTruthFiles files{s.label, folder / "truth" / (s.label + "_geometric.nrrd"),
                            folder / "truth" / (s.label + "_image.nrrd")};
    WriteHeightMapNrrd(s.geometric, files.geometric);
    WriteHeightMapNrrd(s.image, files.image);
    v.surface_truth.push_back(files);
  }
  eye.volumes.push_back(v);
  SaveRecordedEyeManifest(eye);
  return eye;
}

}  // namespace sclera
