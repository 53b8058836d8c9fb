#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "geometry/oct/eye_phantom.h"
#include "geometry/oct/volume.h"

namespace sclera {

/// Truth files of one labelled surface (synthetic eyes): 2-D NRRD height maps over the
/// volume's lateral axes, in mm from sample 0's centre — geometric, and as the image shows it.
struct SurfaceTruthFiles {
  std::string label;
  std::filesystem::path geometric;
  std::filesystem::path image;
};

/// One volume of a recorded eye.
struct EyeVolume {
  std::filesystem::path file;  ///< resolved against the eye's folder
  double time = 0.0;           ///< acquisition time from the start of the recording [s]
  std::optional<PhantomTool> tool_truth;
  std::vector<SurfaceTruthFiles> surface_truth;
};

/// What the depth axis of the volumes measures, and the media's group indices, so that the
/// anatomy model can turn image depth into geometry.
struct EyeMediaDescription {
  bool depth_is_optical_path = false;  ///< false: depth is already geometric
  bool corneal_refraction = false;     ///< rays were bent at the corneal surfaces
  OcularMedia group_index;
};

/// The scanner that recorded the eye.
struct ScannerDescription {
  std::string model = "unknown";
  double axial_resolution = 9.2e-6;   ///< [m]
  double lateral_resolution = 25e-6;  ///< [m]
};

/// An intra-operative B-scan stream: a 3-D volume file whose last axis is time.
struct BScanStream {
  std::filesystem::path file;
  double rate = 0.0;  ///< [Hz]
};

/// A recorded eye: a folder with an `eye.yaml` manifest and its volumes (README "Recorded eye").
struct RecordedEye {
  std::filesystem::path folder;
  EyeKind kind = EyeKind::kPosterior;
  std::string description;
  ScannerDescription scanner;
  EyeMediaDescription media;
  std::vector<EyeVolume> volumes;
  std::optional<BScanStream> bscan_stream;
};

/// Reads `folder/eye.yaml` (or a manifest path) with a strict schema; referenced files must exist.
/// @throws SchemaError naming file, line and field.
[[nodiscard]] RecordedEye LoadRecordedEye(const std::filesystem::path& folder_or_manifest);

/// Writes `eye.folder/eye.yaml`, with file paths relative to the folder when they lie inside it.
/// @throws std::runtime_error when it cannot be written.
void SaveRecordedEyeManifest(const RecordedEye& eye);

/// What every command that takes an eye accepts: a recorded-eye folder (or its manifest), or a
/// single volume file, which then needs `kind` and is taken as geometric (all indices 1).
/// @throws std::invalid_argument when a single volume comes without a kind, or `kind`
///         contradicts the folder's manifest; SchemaError for a bad manifest.
[[nodiscard]] RecordedEye OpenEye(const std::filesystem::path& path,
                                  const std::optional<EyeKind>& kind);

/// Writes a synthetic eye as a recorded-eye folder: `volume.nrrd` (gzip),
/// `truth/<label>_geometric.nrrd` and `truth/<label>_image.nrrd`, and `eye.yaml` with the tool's
/// truth. Returns the manifest.
/// @throws VolumeFileError or std::runtime_error when files cannot be written.
RecordedEye WritePhantomEye(const Phantom& phantom, const std::filesystem::path& folder,
                            const std::string& description);

}  // namespace sclera
