#include "engine/cli/eye_input.h"

#include <optional>

#include <fmt/format.h>

#include "engine/cli/parse.h"
#include "geometry/oct/volume_io.h"

namespace sclera::cli {

EyeInput OpenEyeVolume(const std::string& path, const std::string& kind_text, int index) {
  std::optional<EyeKind> kind;
  if (!kind_text.empty()) {
    try {
      kind = EyeKindFromString(kind_text);
    } catch (const std::invalid_argument& e) {
      throw UsageError(std::string("--kind: ") + e.what());
    }
  }
  EyeInput in;
  try {
    in.eye = OpenEye(path, kind);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
  if (index < 0 || index >= static_cast<int>(in.eye.volumes.size())) {
    throw UsageError(fmt::format("--volume: {} is out of range; the eye has {} volume(s)", index,
                                 in.eye.volumes.size()));
  }
  in.volume = LoadVolume(in.eye.volumes[static_cast<std::size_t>(index)].file);
  return in;
}

}  // namespace sclera::cli
