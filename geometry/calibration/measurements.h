#pragma once

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "geometry/robot/robot_description.h"

namespace sclera {

/// One measured pose (README "Calibration measurements"): the commanded joints and stage
/// reading, and the tool tip and axis OCT measured in M. SI units.
struct PoseMeasurement {
  std::string pose_id;      ///< may repeat: repeated measurements of one commanded pose
  bool validation = false;  ///< set `validation` (else `calibration`)
  JointVector q = JointVector::Zero();
  Eigen::Vector3d stage = Eigen::Vector3d::Zero();      ///< stage reading [m]
  Eigen::Vector3d p_M_tip = Eigen::Vector3d::Zero();    ///< [m]
  Eigen::Vector3d z_M_tool = Eigen::Vector3d::UnitZ();  ///< unit, from shaft toward tip
  int line = 0;  ///< where it stands in its file (1-based); 0 when made in memory
};

/// The CSV columns, in order.
[[nodiscard]] const std::vector<std::string>& MeasurementColumns();

/// Reads a measurement file: a header row with exactly MeasurementColumns() (in any order),
/// `#` comments and blank lines allowed, one row per pose; lengths in mm and angles in deg as
/// the column names say. Every problem is reported at once, each as "file:line:column: …"
/// (a wrong field count, a number that is not one or not finite, a set other than
/// calibration/validation, an axis more than 1e-3 from unit length; axes are normalized).
/// @throws SchemaError listing the problems; std::runtime_error when unreadable.
[[nodiscard]] std::vector<PoseMeasurement> LoadMeasurements(const std::filesystem::path& file);
/// The same from text; `file_label` names it in messages.
[[nodiscard]] std::vector<PoseMeasurement> ParseMeasurements(std::string_view text,
                                                             const std::string& file_label);
/// Writes measurements in the file format (17 significant digits).
/// @throws std::runtime_error when the file cannot be written.
void SaveMeasurements(const std::vector<PoseMeasurement>& measurements,
                      const std::filesystem::path& file);

}  // namespace sclera
