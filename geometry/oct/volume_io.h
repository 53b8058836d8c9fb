#pragma once

#include <filesystem>
#include <optional>

#include "geometry/oct/nrrd.h"
#include "geometry/oct/tiff_stack.h"
#include "geometry/oct/volume.h"

namespace sclera {

/// Volume file formats, told by the file name's extension (case-insensitive).
enum class VolumeFormat {
  kNrrd,        ///< ".nrrd": header and data in one file
  kNrrdHeader,  ///< ".nhdr": detached header, data in a file beside it
  kTiffStack,   ///< ".tif", ".tiff": multi-page TIFF (no geometry)
};

/// The format of `file` from its extension.
/// @throws VolumeFileError for another extension.
[[nodiscard]] VolumeFormat VolumeFormatOf(const std::filesystem::path& file);

/// How LoadVolume reads formats that need more than the file.
struct VolumeLoadOptions {
  /// The geometry of a TIFF stack, which the file does not hold; required for .tif/.tiff.
  std::optional<TiffStackGeometry> tiff_geometry;
};

/// Loads a volume from .nrrd/.nhdr (ReadNrrd) or .tif/.tiff (ReadTiffStack with
/// options.tiff_geometry). Frame M, units m.
/// @throws VolumeFileError for an unknown extension, a TIFF without options.tiff_geometry, or
///         any error of the format's reader.
[[nodiscard]] Volume LoadVolume(const std::filesystem::path& file,
                                const VolumeLoadOptions& options = {});

/// How SaveVolume writes NRRD files (the extension decides attached or detached).
struct VolumeSaveOptions {
  NrrdWriteOptions nrrd;  ///< `detached` is overridden: true for .nhdr, false for .nrrd
};

/// Saves a volume as .nrrd (attached header), .nhdr (detached header + "<stem>.raw[.gz]") or
/// .tif/.tiff (uint8/uint16 only; geometry is not kept).
/// @throws VolumeFileError for an unknown extension or a file that cannot be written.
/// @throws std::invalid_argument as WriteNrrd or WriteTiffStack.
void SaveVolume(const Volume& volume, const std::filesystem::path& file,
                const VolumeSaveOptions& options = {});

}  // namespace sclera
