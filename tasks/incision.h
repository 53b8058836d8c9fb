#pragma once

#include <string>

#include <Eigen/Core>

#include "geometry/anatomy/optical_correction.h"
#include "tasks/task_file.h"

namespace sclera {

/// The limbus as the anterior scan shows it: the circle of the chamber angle, where the iris'
/// front meets the cornea's back, about the cornea's apex. In M [m].
struct LimbusFit {
  bool ok = false;
  std::string why;
  Eigen::Vector2d apex_M = Eigen::Vector2d::Zero();    ///< the cornea's apex (x, y)
  Eigen::Vector2d centre_M = Eigen::Vector2d::Zero();  ///< the angle circle's centre
  Eigen::Vector2d centre_A = Eigen::Vector2d::Zero();  ///< the same in the grid frame A
  double radius = 0.0;
  double rms_residual = 0.0;  ///< of the angle points' radial distances from the circle
  int points = 0;             ///< rays (of 72 about the apex) on which the angle was seen
};

/// Finds the limbus on an anterior scan (README "Incision"): the cornea's apex from a
/// paraboloid fitted to its front; along 72 rays from it, where the iris' front comes within
/// 60 µm of the cornea's back (or the iris ends within 0.3 mm of it); a circle fitted to those
/// points. Not ok, saying why, when the scan lacks the surfaces or fewer than 12 rays see the
/// angle (the field of view ends inside it).
[[nodiscard]] LimbusFit FindLimbus(const GeometricScan& scan);

struct IncisionPlacement {
  bool ok = false;
  std::string why;
  Eigen::Vector3d p_M = Eigen::Vector3d::Zero();  ///< the incision: the RCM's place [m]
};

/// The task's incision in M: an explicit point; or at the limbus (anterior scans): at
/// `azimuth` about the limbus' centre, `from_limbus` inside it, mid-way through the cornea
/// there; or at the pars plana (posterior scans): on the globe fitted to the retina
/// (PlaceParsPlanaIncision, tasks/globe.h). Not ok, saying why, for a site the scan's kind
/// cannot place or a scan that shows too little.
[[nodiscard]] IncisionPlacement PlaceIncision(const IncisionSpec& spec, const GeometricScan& scan,
                                              EyeKind kind);

}  // namespace sclera
