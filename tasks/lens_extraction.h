#pragma once

#include <functional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "geometry/anatomy/optical_correction.h"
#include "geometry/kinematics/calibrated_arm.h"
#include "tasks/task_file.h"

namespace sclera {

/// The posterior capsule as a sphere fitted to the segmented lens_posterior surface (its deeper
/// cap: the capsule bulges backward), for margins where the capsule is hidden. In M [m].
struct CapsuleFit {
  bool ok = false;
  std::string why;
  Eigen::Vector3d centre_M = Eigen::Vector3d::Zero();
  double radius = 0.0;
  double rms_residual = 0.0;  ///< of the samples' distances from the sphere [m]
  double max_residual = 0.0;
  int samples = 0;
  /// Where the fitted capsule lies at (x, y) in M: the sphere's deeper cap (NaN beyond it).
  [[nodiscard]] double Depth(double x, double y) const;
  /// The distance from a point inside the sphere to it (negative outside) [m]: the clearance to
  /// the posterior capsule of a point above it.
  [[nodiscard]] double Clearance(const Eigen::Vector3d& p_M) const;
};

/// Least squares (algebraic, then refined geometrically by Gauss–Newton) over the scan's
/// lens_posterior samples within `radius` of `axis_M` (a point on the optical axis) laterally.
/// Not ok, saying why, with fewer than 20 samples or a fit that is not a bowl.
[[nodiscard]] CapsuleFit FitPosteriorCapsule(const GeometricScan& scan,
                                             const Eigen::Vector2d& axis_M, double radius);

/// One layer of the sweep: the tool-tip path at one depth, as waypoints in M [m].
struct SweepLayer {
  double depth = 0.0;  ///< z_M
  std::vector<Eigen::Vector3d> waypoints;
};

/// The lens sweep's layers, anterior to posterior: at depths from the lens' anterior surface
/// (its apex) in steps of layer_thickness, each a spiral about the axis or a raster along x_M
/// with track_spacing between tracks (waypoints at most track_spacing apart along them), kept
/// within the capsulorhexis radius, below the lens' anterior surface and at least
/// `capsule_margin` from the fitted posterior capsule (where that region clips a track,
/// consecutive waypoints may lie farther apart). Layers with nothing left are omitted.
[[nodiscard]] std::vector<SweepLayer> PlanLensSweep(const LensExtractionSpec& spec,
                                                    const GeometricScan& scan,
                                                    const CapsuleFit& capsule,
                                                    const Eigen::Vector2d& axis_M,
                                                    double capsule_margin);

/// How much of the lens the sweep reaches: the lens within the capsulorhexis, below its front
/// and at least the margin inside the fitted capsule (where the tip may go), sampled on a
/// lattice of `spacing`; a sample is swept when a waypoint lies within half a track cell's
/// diagonal, √((track_spacing/2)² + (layer_thickness/2)²), of it. The success criterion asks
/// ≥ 95 %.
struct SweepCoverage {
  int samples = 0;  ///< the region's lattice samples counted
  int swept = 0;    ///< of them, those a point reaches
  int region = 0;   ///< the region's lattice samples, counted or not
  [[nodiscard]] double fraction() const {
    return samples > 0 ? static_cast<double>(swept) / samples : 0.0;
  }
};
[[nodiscard]] SweepCoverage MeasureSweepCoverage(
    const LensExtractionSpec& spec, const GeometricScan& scan, const CapsuleFit& capsule,
    const Eigen::Vector2d& axis_M, double capsule_margin, const std::vector<SweepLayer>& layers,
    double spacing = 50e-6);
/// The same for any points the tip visits (a planned trajectory's tip, sampled more finely than
/// the reach), counting only the lens samples for which `counted` holds when it is given (the
/// lens the tool can reach).
[[nodiscard]] SweepCoverage MeasureSweepCoverage(
    const LensExtractionSpec& spec, const GeometricScan& scan, const CapsuleFit& capsule,
    const Eigen::Vector2d& axis_M, double capsule_margin, std::span<const Eigen::Vector3d> points,
    double spacing, const std::function<bool(const Eigen::Vector3d&)>& counted = {});

/// The tool roll θ4 that turns a port (its direction in the tool frame T, e.g. the I/A tip's
/// aspiration port) as nearly as it can toward `toward_M` — for lens extraction −z_M, away from
/// the posterior capsule — at the arm's other joints q(0..2) and stage reading; within θ4's
/// limits, nearest q(3) among equally good rolls. [rad]
[[nodiscard]] double PortFacingRoll(const CalibratedArm& arm, const JointVector& q,
                                    const Eigen::Vector3d& stage_reading,
                                    const Eigen::Vector3d& port_direction_T,
                                    const Eigen::Vector3d& toward_M);

}  // namespace sclera
