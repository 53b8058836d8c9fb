#pragma once

#include <ostream>
#include <string>

namespace sclera::cli {

/// `sclera calibrate` options.
struct CalibrateCliOptions {
  std::string robot_file;
  std::string arm;
  std::string measurements;
  std::string mode = "ct+fk";
  double weight_mm = 10.0;               ///< axis residual weight [mm per unit of axis difference]
  std::string base;                      ///< a calibration to start from (required for --mode tool)
  std::string noise_position = "15 um";  ///< assumed OCT noise, for the parameters' std
  std::string noise_axis = "0.035 deg";
  std::string out;
  bool json = false;
};

/// `sclera calibrate simulate` options.
struct SimulateCliOptions {
  std::string robot_file;
  std::string arm;
  std::string perturb;  ///< assembly errors (YAML); empty: the defaults
  std::string base;     ///< the nominal calibration (its X_MB: the docking pose); empty: nominal
  int poses = 30;
  int validation_poses = -1;  ///< −1: as many as --poses
  std::string noise_position = "15 um";
  std::string noise_axis = "0.035 deg";
  unsigned long long seed = 1;
  int repeat = 1;              ///< >1: precision measurements, each pose measured this often
  bool tool_exchange = false;  ///< with repeat: the tool is remounted before each measurement
  std::string out;
  std::string truth;  ///< where to write the simulated true calibration; empty: nowhere
  bool json = false;
};

/// `sclera rcm` options.
struct RcmCliOptions {
  std::string measurements;
  std::string calibration;  ///< optional: also the model's RCM
  std::string robot_file;
  bool json = false;
};

/// `sclera precision` options.
struct PrecisionCliOptions {
  std::string measurements;
  std::string kind = "repeatability";  ///< or "tool-exchange"
  bool json = false;
};

/// Repeatability or tool-exchange error (paper's precision tables) of repeated poses. Exit 0.
int RunPrecision(const PrecisionCliOptions& options, std::ostream& out);

/// The least-squares RCM point of the measured tool lines and its error statistics. Exit 0.
int RunRcm(const RcmCliOptions& options, std::ostream& out);

/// Calibrates from a measurement file and writes the calibration. Exit 0.
int RunCalibrate(const CalibrateCliOptions& options, std::ostream& out);
/// Writes simulated measurements of a robot with assembly errors. Exit 0.
int RunSimulate(const SimulateCliOptions& options, std::ostream& out);

}  // namespace sclera::cli
