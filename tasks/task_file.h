#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "geometry/anatomy/tissue.h"
#include "tasks/faults.h"

namespace sclera {

/// What a task asks the robot to do.
enum class Procedure { kLensExtraction, kSubretinalInjection };
[[nodiscard]] std::string_view ToString(Procedure procedure);

/// Where the tool enters the eye.
enum class IncisionSite {
  kParsPlana,  ///< through the sclera, `from_limbus` posterior of the limbus
  kLimbus,  ///< through the cornea, `from_limbus` radially inside (+) or outside (−) the limbus
  kPoint,   ///< an explicit point in M
};
[[nodiscard]] std::string_view ToString(IncisionSite site);

struct IncisionSpec {
  IncisionSite site = IncisionSite::kParsPlana;
  /// About the eye's optical axis (z_M), from +x_M toward +y_M [rad] (kParsPlana, kLimbus).
  double azimuth = 0.0;
  double from_limbus = 0.0;                       ///< [m] (kParsPlana, kLimbus)
  Eigen::Vector3d p_M = Eigen::Vector3d::Zero();  ///< [m] (kPoint)
};

/// Tool-tip speeds for the phases [m/s].
struct SpeedSpec {
  double approach = 0.0;  ///< inserting and reaching the work (far field)
  double work = 0.0;      ///< sweeping the lens, or stepping to the injection depth
  double retract = 0.0;
};

struct PlannerSpec {
  std::string name = "RRTConnect";  ///< any OMPL geometric planner (PlannerNames())
  double time_budget = 1.0;         ///< per phase [s]
  double rcm_bound = 0.1e-3;        ///< largest distance from the incision to the tool line [m]
  std::uint64_t seed = 1;
};

enum class SweepPattern { kSpiral, kRaster };
[[nodiscard]] std::string_view ToString(SweepPattern pattern);

struct LensExtractionSpec {
  double capsulorhexis_radius = 0.0;  ///< the lens is swept within it, about the optical axis [m]
  SweepPattern pattern = SweepPattern::kSpiral;
  double layer_thickness = 0.0;  ///< between layers, anterior to posterior [m]
  double track_spacing = 0.0;    ///< between neighbouring tracks of a layer [m]
  /// The aspiration schedule [m³/s]: while inserting and retracting, and while sweeping.
  double aspiration_idle = 0.0;
  double aspiration_sweep = 0.0;
};

struct SubretinalInjectionSpec {
  /// The target: a point on the en-face view (x, y in M; the depth comes from the retina), or
  /// a point in M. Exactly one is set.
  std::optional<Eigen::Vector2d> target_en_face;
  std::optional<Eigen::Vector3d> target_M;
  /// The final tip depth: this far above the RPE, or (when set) this far below the ILM [m].
  double above_rpe = 10e-6;
  std::optional<double> below_ilm;
  double pre_injection_height = 1e-3;  ///< the far field's end above the ILM, on the axis [m]
  double step = 1e-6;                  ///< the near field's increments along the axis [m]
  double stroke = 0.0;                 ///< d5's travel to inject [m]
  double injection_speed = 0.0;        ///< d5's speed while injecting [m/s]
  double hold = 0.0;                   ///< the hold after injecting [s]
};

/// A task file, read with a strict schema (README "Task file"). Paths are resolved against the
/// task file's folder; the files they name exist.
struct TaskSpec {
  std::filesystem::path file;  ///< the task file itself
  Procedure procedure = Procedure::kSubretinalInjection;
  std::filesystem::path eye;                         ///< a recorded-eye folder
  std::filesystem::path robot;                       ///< a robot file
  std::string arm;                                   ///< an arm of the robot file
  std::optional<std::filesystem::path> calibration;  ///< none: the nominal model
  std::filesystem::path tool;                        ///< a tool file
  IncisionSpec incision;
  /// Clearance kept from each tissue [m] (indexed by Tissue; free labels 0): the file's values
  /// over the procedure's defaults (DefaultMargins).
  std::array<double, kNumTissues> margins{};
  SpeedSpec speeds;
  PlannerSpec planner;
  std::optional<LensExtractionSpec> lens_extraction;
  std::optional<SubretinalInjectionSpec> subretinal_injection;
  /// Faults for the simulated robot to inject, in file order (the optional `faults:` list;
  /// empty: none).
  std::vector<FaultSpec> faults;
};

/// Each procedure's margins where a task file gives none [m] (indexed by Tissue). Lens
/// extraction: posterior capsule 0.2 mm, iris and cornea (its endothelium) 0.2 mm, unknown
/// 0.1 mm, the lens itself 0 (it is what is swept). Subretinal injection: lens 0.5 mm, iris and
/// cornea 0.3 mm, unknown 0.1 mm, retina and choroid 0.05 mm (the near field's own contact with
/// the retina is the procedure's, not a clearance).
[[nodiscard]] std::array<double, kNumTissues> DefaultMargins(Procedure procedure);
/// Each procedure's tool-tip speeds where a task file gives none.
[[nodiscard]] SpeedSpec DefaultSpeeds(Procedure procedure);

/// Reads a task file.
/// @throws SchemaError listing every problem found, each "file:line:column: field: problem"
///         (unknown keys, missing fields, missing or wrong units, values out of range, files that
///         do not exist or do not fit: an arm the robot file lacks, a tool without the
///         procedure's function).
/// @param planner_names when not empty, the planner names a task may give (the engine's
///        PlannerNames(); this library does not see the planner).
[[nodiscard]] TaskSpec LoadTaskFile(const std::filesystem::path& file,
                                    std::span<const std::string> planner_names = {});
/// The same from text; relative paths are resolved against `folder`, and `file_label` names it
/// in messages.
[[nodiscard]] TaskSpec ParseTaskFile(std::string_view text, const std::string& file_label,
                                     const std::filesystem::path& folder,
                                     std::span<const std::string> planner_names = {});

}  // namespace sclera
