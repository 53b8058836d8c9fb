#pragma once

#include <string>

#include "geometry/oct/recorded_eye.h"
#include "geometry/oct/volume.h"

namespace sclera::cli {

/// The eye and the volume a command works on.
struct EyeInput {
  RecordedEye eye;
  Volume volume;
};

/// Opens `path` (a recorded-eye folder or a single volume, which needs `kind_text`) and loads
/// its volume number `index`.
/// @throws UsageError for a bad kind, a kind the manifest contradicts, or an index out of range;
///         SchemaError / VolumeFileError for bad files.
[[nodiscard]] EyeInput OpenEyeVolume(const std::string& path, const std::string& kind_text,
                                     int index);

}  // namespace sclera::cli
