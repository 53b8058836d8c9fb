#pragma once

#include <vector>

#include <Eigen/Core>

#include "geometry/calibration/measurements.h"
#include "geometry/kinematics/calibrated_arm.h"

namespace sclera {

/// A tool line: a point on it and its unit direction, in M.
struct ToolLine {
  Eigen::Vector3d p_M;
  Eigen::Vector3d u_M;
};

/// The remote centre of motion as the point nearest all tool lines in the least-squares sense
/// (paper, "RCM evaluation"): c minimizing Σ |(I − u uᵀ)(c − p)|², and the statistics of the
/// distances from c to the lines (the RCM error).
struct RcmEstimate {
  Eigen::Vector3d p_M_rcm = Eigen::Vector3d::Zero();
  double rms = 0.0, max = 0.0, std = 0.0;  ///< of the distances to the lines [m]
  int lines = 0;
};

/// @throws std::invalid_argument for fewer than 2 lines, or lines too nearly parallel to meet
///         (the normal matrix' condition beyond 1e10).
[[nodiscard]] RcmEstimate EstimateRcm(const std::vector<ToolLine>& lines);

/// The measured tool lines (tip and axis of every measurement, both sets).
[[nodiscard]] std::vector<ToolLine> MeasuredToolLines(const std::vector<PoseMeasurement>& m);
/// The model's tool lines at the measured joints and stage readings.
[[nodiscard]] std::vector<ToolLine> ModelToolLines(const CalibratedArm& arm,
                                                   const std::vector<PoseMeasurement>& m);

/// Repeatability from repeated measurements of the same commanded poses (paper's precision
/// tables): for every pose_id measured at least twice, each measurement's distance to that
/// pose's mean tip and angle to its mean axis; their RMS, max and std over all such poses.
struct Repeatability {
  int poses = 0;         ///< pose_ids measured at least twice
  int measurements = 0;  ///< measurements of those
  double position_rms = 0.0, position_max = 0.0, position_std = 0.0;           ///< [m]
  double orientation_rms = 0.0, orientation_max = 0.0, orientation_std = 0.0;  ///< [rad]
};
/// @throws std::invalid_argument when no pose_id is measured twice.
[[nodiscard]] Repeatability EstimateRepeatability(const std::vector<PoseMeasurement>& m);

}  // namespace sclera
