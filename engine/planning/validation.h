#pragma once

#include <array>
#include <string>
#include <vector>

#include "engine/planning/planning_problem.h"
#include "engine/planning/trajectory.h"
#include "geometry/anatomy/tissue.h"

namespace sclera {

/// One breach of the safety contract found in a sampled trajectory.
struct TrajectoryViolation {
  double t = 0.0;      ///< [s]
  std::string kind;    ///< "position", "velocity", "acceleration", "rcm", "clearance", "motion",
                       ///< "not_finite"
  std::string what;    ///< the DOF's file name ("d3_mm") or the label ("iris")
  double value = 0.0;  ///< in the file unit of `what` (deg, mm, deg/s, mm/s, …; mm for rcm and
                       ///< clearance)
  double limit = 0.0;  ///< the bound it broke, same unit
  /// "at t = 1.234 s: d3_mm velocity 15.9 > 15.36 mm/s".
  [[nodiscard]] std::string Describe() const;
};

/// The least clearance of the tool to one label over a trajectory.
struct LabelClearanceSummary {
  Tissue label = Tissue::kUnknown;
  double min_clearance = 0.0;  ///< [m]
  double margin = 0.0;         ///< [m]
  double t = 0.0;              ///< where [s]
};

/// What validation found: valid only when no violation.
struct ValidationResult {
  bool valid = true;
  std::vector<TrajectoryViolation> violations;     ///< the first of each kind and DOF/label
  double max_rcm_error = 0.0;                      ///< over the samples [m]
  std::vector<LabelClearanceSummary> clearance;    ///< every obstacle label present in the model
  Eigen::VectorXd max_velocity, max_acceleration;  ///< |·| per DOF over the samples (SI)
  int samples = 0;
};

/// How much of a trajectory validation looks at.
struct ValidationOptions {
  /// Stop once a violation is found: for a motion that is only tried (a straight move before a
  /// planned one, say), where what matters is whether it keeps the contract. The result then
  /// holds the violations of the earliest stretch of samples found breaking it (the same on
  /// every run) and no clearance summary. Off, every sample is checked and every kind of
  /// violation reported.
  bool stop_at_first = false;
};

/// The safety contract (DESIGN.md) at every sample: position, velocity and acceleration limits
/// (relative tolerance 1e-9), RCM error ≤ the problem's bound, every obstacle label's margin,
/// finite values; then the motion between consecutive samples. Margins are certified, not
/// sampled: a sample within a Lipschitz ball of an earlier one's certified clearance bound keeps
/// them (one distance search covers the samples while the tool stays that near), a sample
/// outside gets its own bound, and the exact check where a bound is negative; a chord between
/// samples no bound clears gets the continuous check (PlanningProblem::CheckMotion). Each
/// obstacle label's least clearance (a figure of the report; the margins are proven above) is
/// found on every 20th sample (64 in all over a long motion) and refined by golden section over the
/// samples about each of its coarse local minima within 20 µm of the least. The samples are
/// checked in fixed blocks on the machine's cores; the result does not depend on their number.
[[nodiscard]] ValidationResult ValidateTrajectory(const PlanningProblem& problem,
                                                  const TrajectorySamples& samples,
                                                  const ValidationOptions& options = {});

}  // namespace sclera
