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

/// Writes a synthetic recorded eye. Returns the exit code.
/// @throws UsageError on bad values.
int RunPhantom(const PhantomCliOptions& options, std::ostream& out, std::ostream& err);

}  // namespace sclera::cli
