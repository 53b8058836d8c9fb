#pragma once

#include <ostream>
#include <string>

namespace sclera::cli {

/// `sclera phantom` options, as given on the command line.
struct PhantomCliOptions {
  std::string kind;
  unsigned long long seed = 1;
  std::string size;           ///< "NXxNYxND"; empty: the default
  std::string field_of_view;  ///< "x_mm,y_mm,depth_mm"; empty: the kind's default
  std::string tool = "none";  ///< "none", "random", or "x,y,z,ax,ay,az,diameter" in mm
  bool optics = false;
  bool depth_last = false;
  std::string type = "uint8";
  std::string out;
  bool json = false;
};

/// `sclera oct localize` options.
struct LocalizeCliOptions {
  std::string eye;                 ///< a volume file or a recorded-eye folder
  std::string kind;                ///< needed for a single volume only
  int volume_index = 0;            ///< which volume of a recorded eye
  double shaft_diameter_mm = 0.0;  ///< or:
  std::string tool;                ///< a tool file, or a tool's name under data/tools
  std::string png;                 ///< folder for pictures; empty: none
  bool json = false;
};

/// `sclera oct segment` options.
struct SegmentCliOptions {
  std::string eye;
  std::string kind;
  int volume_index = 0;
  std::string out;
  std::string model;  ///< ONNX model; empty: the classical graph search
  std::string png;
  bool json = false;
};

/// Finds the tool in a volume (paper, "Tooltip Localization"). Exit 0 found, 3 not found.
/// @throws UsageError on bad values, VolumeFileError/SchemaError on bad files.
int RunLocalize(const LocalizeCliOptions& options, std::ostream& out);

/// Segments the anatomy surfaces of a volume into DIR/<label>.nrrd. Exit 0.
/// @throws UsageError on bad values, VolumeFileError/SchemaError on bad files.
int RunSegment(const SegmentCliOptions& options, std::ostream& out);

/// Writes a synthetic recorded eye. Returns the exit code.
/// @throws UsageError on bad values.
int RunPhantom(const PhantomCliOptions& options, std::ostream& out, std::ostream& err);

}  // namespace sclera::cli
