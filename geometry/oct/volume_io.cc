#include "geometry/oct/volume_io.h"

#include <string>

namespace sclera {

VolumeFormat VolumeFormatOf(const std::filesystem::path& file) {
  std::string ext = file.extension().string();
  for (char& c : ext) {
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  }
  if (ext == ".nrrd") return VolumeFormat::kNrrd;
  if (ext == ".nhdr") return VolumeFormat::kNrrdHeader;
  if (ext == ".tif" || ext == ".tiff") return VolumeFormat::kTiffStack;
  throw VolumeFileError(file.string(), "file name",
                        "unknown volume file extension \"" + file.extension().string() +
                            "\"; expected .nrrd, .nhdr, .tif or .tiff");
}

Volume LoadVolume(const std::filesystem::path& file, const VolumeLoadOptions& options) {
  switch (VolumeFormatOf(file)) {
    case VolumeFormat::kNrrd:
    case VolumeFormat::kNrrdHeader:
      return ReadNrrd(file);
    case VolumeFormat::kTiffStack:
      if (!options.tiff_geometry) {
        throw VolumeFileError(file.string(), "geometry",
                              "a TIFF stack holds no geometry; give its spacings and depth axis "
                              "(VolumeLoadOptions::tiff_geometry)");
      }
      return ReadTiffStack(file, *options.tiff_geometry);
  }
  throw VolumeFileError(file.string(), "file name", "unknown volume format");
}

void SaveVolume(const Volume& volume, const std::filesystem::path& file,
                const VolumeSaveOptions& options) {
  NrrdWriteOptions nrrd = options.nrrd;
  switch (VolumeFormatOf(file)) {
    case VolumeFormat::kNrrd:
      nrrd.detached = false;
      WriteNrrd(volume, file, nrrd);
      return;
    case VolumeFormat::kNrrdHeader:
      nrrd.detached = true;
      WriteNrrd(volume, file, nrrd);
      return;
    case VolumeFormat::kTiffStack:
      WriteTiffStack(volume, file);
      return;
  }
}

}  // namespace sclera
