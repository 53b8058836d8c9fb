#pragma once

#include <string>

#include <Eigen/Core>

#include "geometry/anatomy/optical_correction.h"
#include "tasks/incision.h"
#include "tasks/task_file.h"

namespace sclera {

/// What a globe prior takes from porcine biometry where a posterior scan shows nothing: the
/// limbus, the eye wall at the pars plana and the lens. Sources (as the phantom's,
/// geometry/oct/eye_phantom.cc): [S11] Sanchez et al. 2011, The parameters of the porcine
/// eyeball (axial length ≈ 24 mm, central corneal thickness ≈ 0.9 mm, anterior chamber
/// ≈ 2.6 mm, lens ≈ 7.4 mm thick); [P] values commonly reported for porcine eyes (corneal
/// diameter ≈ 13–14 mm, lens diameter ≈ 10–11 mm, choroid ≈ 0.15 mm, sclera ≈ 0.9 mm).
struct GlobeOptions {
  double limbus_radius = 6.5e-3;       ///< the limbus about the optical axis [m] [P]
  double wall_thickness = 1.05e-3;     ///< choroid and sclera at the pars plana [m] [P]
  double apex_to_lens_back = 10.9e-3;  ///< corneal apex to the lens' posterior pole [m] [S11]
  double lens_radius = 5.25e-3;        ///< the lens' equatorial radius [m] [P]
  double lens_back_radius = 5.6e-3;    ///< curvature of its posterior surface [m] (the phantom's)
  /// The prior's surfaces are drawn this far toward the tool (the ILM inward, the wall inward,
  /// the lens backward): room for a globe that is not a sphere [m].
  double uncertainty = 0.3e-3;
  double spacing = 0.1e-3;  ///< the widened grid's node spacing [m]
};

/// The globe as a posterior scan shows it: the ILM fitted as a sphere (its centre in the scan's
/// grid frame A), the retina's median thickness, and the optical axis taken as the line through
/// the centre along z_A — the scan's beam through the pupil, so a scan about the posterior pole.
/// The corneal apex lies on that axis one radius in front of the centre (an axial length of
/// twice the fundus' radius [S11]).
struct GlobeFit {
  bool ok = false;
  std::string why;
  RigidTransform X_MA;  ///< the scan's grid frame
  Eigen::Vector3d centre_A = Eigen::Vector3d::Zero();
  double radius = 0.0;  ///< of the ILM [m]
  double rms_residual = 0.0;
  double max_residual = 0.0;
  int samples = 0;
  double retina_thickness = 0.0;  ///< median RPE − ILM along z_A [m]
  double thinnest_retina = 0.0;   ///< the 2nd percentile of RPE − ILM [m]
  [[nodiscard]] Eigen::Vector3d centre_M() const { return X_MA * centre_A; }
};

/// Fits the globe to a posterior scan's ILM (at most 20 000 samples spread evenly over the scan;
/// algebraic, then geometric). Not ok, saying why, with fewer than 100 ILM samples or a fit
/// whose centre is not in front of them.
[[nodiscard]] GlobeFit FitGlobe(const GeometricScan& scan);

/// A pars plana incision on the globe (IncisionSite::kParsPlana): the limbus the circle of
/// `limbus_radius` about the optical axis on the wall's mid-surface (the ILM sphere grown by
/// half the wall), the incision `from_limbus` behind it along that surface's meridian at
/// `azimuth` (about z_M, from +x_M toward +y_M), mid-way through the wall.
[[nodiscard]] IncisionPlacement PlaceParsPlanaIncision(const IncisionSpec& spec,
                                                       const GlobeFit& globe,
                                                       const GlobeOptions& options = {});

/// The scan widened over the globe for planning from a pars plana incision. Its grid covers the
/// globe at `spacing`, its window's top (z = 0 of its frame A', A moved along z_A) lies at the
/// incision's depth. Where the scan saw the fundus, its surfaces are resampled (bilinearly,
/// NaN where any node about a point is missing): where it found no ILM the vitreous ends at the
/// scan's own window with nothing known beneath; where it found the ILM but no RPE the retina
/// is taken as thick as the scan's thinnest (its 2nd percentile), nothing known beneath.
/// Elsewhere the prior: the vitreous begins at the globe's front wall (`window_top`) and ends
/// `uncertainty` inside the fitted ILM, beyond which nothing is known; the lens
/// (`lens_posterior`) hangs from the window within its radius. Nodes with no vitreous in the
/// prior are out of view. The model the tool travels in from the incision to the fundus; the
/// near field's tip is held to the scan's own model as well (its RPE and what it did not see).
/// @throws std::invalid_argument when the globe is not ok.
[[nodiscard]] GeometricScan WidenWithGlobe(const GeometricScan& scan, const GlobeFit& globe,
                                           const Eigen::Vector3d& p_M_incision,
                                           const GlobeOptions& options = {});

}  // namespace sclera
