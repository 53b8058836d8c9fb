#pragma once

#include <ostream>
#include <string>
#include <vector>

namespace sclera::cli {

/// `sclera anatomy build` options.
struct AnatomyBuildCliOptions {
  std::string eye;   ///< a volume file or a recorded-eye folder
  std::string kind;  ///< needed for a single volume only
  int volume_index = 0;
  std::string out;
  double resolution_um = 20.0;
  double shaft_diameter_mm = 0.0;  ///< > 0: find the tool and treat its shadow as such
  std::string tool;                ///< or the tool's file / name under data/tools
  bool json = false;
};

/// `sclera anatomy query` options.
struct AnatomyQueryCliOptions {
  std::string eye;
  std::string kind;
  int volume_index = 0;
  std::vector<std::string> points;  ///< "x,y,z" in mm, in M
  double shaft_diameter_mm = 0.0;
  std::string tool;
  bool json = false;
};

/// Segments the eye, builds its anatomy model and writes DIR/anatomy.bt, DIR/anatomy.ot,
/// DIR/anatomy.ply and labelled pictures. Exit 0.
/// @throws UsageError on bad values, VolumeFileError/SchemaError on bad files.
int RunAnatomyBuild(const AnatomyBuildCliOptions& options, std::ostream& out, std::ostream& err);

/// The label at each point and the signed distance to every label of the model. Exit 0.
int RunAnatomyQuery(const AnatomyQueryCliOptions& options, std::ostream& out, std::ostream& err);

}  // namespace sclera::cli
