#pragma once

#include <array>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "geometry/anatomy/optical_correction.h"
#include "geometry/anatomy/surface_field.h"
#include "geometry/anatomy/tissue.h"
#include "geometry/math/rigid_transform.h"
#include "geometry/oct/eye_phantom.h"

namespace octomap {
class OcTree;
}

namespace sclera {

/// Something in the scan that casts a shadow: a tool's shaft, a cylinder of `radius` around
/// the line through `tip` along `axis` (unit, from shaft toward tip), from the tip back without
/// end (as OCT localization reports it), in M of the scan.
struct Occluder {
  Eigen::Vector3d tip = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  double radius = 0.0;
};

/// How an anatomy model is built.
struct AnatomyOptions {
  /// Edge of the occupancy tree's finest voxel [m].
  double resolution = 20e-6;
  /// Clearance each label must keep from the tool [m] (indexed by Tissue); free labels 0.
  std::array<double, kNumTissues> margins{};
  /// Capsule thicknesses where the segmentation gives only the capsule's outer surface (the
  /// lens surfaces): anterior ≫ posterior, as in the phantom's sources (eye_phantom.cc) [m].
  double anterior_capsule_thickness = 40e-6;
  double posterior_capsule_thickness = 12e-6;
  /// Where the iris' posterior surface is hidden by its own pigment (the usual case), the iris
  /// is taken this thick below its anterior surface and unknown below that (porcine iris
  /// ≈ 0.4–0.5 mm; eye_phantom.cc) [m].
  double hidden_iris_thickness = 0.45e-3;
  /// The anterior capsule opened (lens extraction's capsulorhexis): in the columns within
  /// `radius` of `centre_M` (x, y in M) there is no anterior capsule, and the lens begins at its
  /// anterior surface.
  struct Capsulorhexis {
    Eigen::Vector2d centre_M = Eigen::Vector2d::Zero();
    double radius = 0.0;  ///< [m]
  };
  std::optional<Capsulorhexis> capsulorhexis;
  /// Tools in the scan: in a column whose surfaces their shadow hides, the fluid above is
  /// known down to the tool's far side, and only what lies beneath is unknown.
  std::vector<Occluder> occluders;
  /// Labels marked occupied in the occupancy tree (FCL's yes/no collision). Default: every
  /// tissue and unknown.
  TissueSet occupied = TissueSet::Obstacles();
  /// Build the occupancy tree (the distance queries need only the surfaces).
  bool build_octree = true;
};

/// Signed distance to one label, with its gradient (unit where defined) in M.
struct LabelDistance {
  double distance = 0.0;  ///< [m] positive outside the label, negative inside; +∞: no such label
  Eigen::Vector3d gradient_M = Eigen::Vector3d::Zero();
};

/// The planner's world (DESIGN.md): which tissue is where, in M, geometric (corrected for the
/// media's group indices and corneal refraction), with the distance to every label.
///
/// Regions, not shells: each A-scan column of the scan is cut by its surfaces into pieces —
/// anterior: air, cornea, aqueous, iris, capsule, lens, capsule, vitreous; posterior: vitreous,
/// retina, choroid — and the part of the column the scan did not see (under a shadow, below a
/// hidden surface, beyond the depth range, outside the field of view; above a posterior scan's
/// window) is `kUnknown`. Each piece of a label is a solid between two height fields over a
/// region of the grid's nodes (HeightSlab), and its signed distance is the distance to the
/// solid's boundary (its faces over the region and its side walls where the region ends): a true
/// distance, 1-Lipschitz, beside steep walls and across islands alike. A label's distance is the
/// smallest over its pieces.
///
/// A posterior scan widened by a prior of the globe (tasks/globe.h: the vitreous between the
/// pars plana and the scan's window, which no posterior scan shows) may carry two more surfaces:
/// `window_top`, where the view of the vitreous begins in a column (z_A = 0 where it is absent),
/// and `lens_posterior`, the back of a lens (`kLens`) that hangs from there.
///
/// The model can be re-posed rigidly (the eye moved) without rebuilding: every query takes
/// points in the current M.
class AnatomyModel {
 public:
  /// Builds the model from a scan's geometric surfaces (CorrectOptics).
  /// @throws std::invalid_argument for a resolution ≤ 0 or a surface set the kind cannot use.
  AnatomyModel(const GeometricScan& scan, EyeKind kind, const AnatomyOptions& options);
  ~AnatomyModel();
  AnatomyModel(AnatomyModel&&) noexcept;
  AnatomyModel& operator=(AnatomyModel&&) noexcept;

  [[nodiscard]] EyeKind kind() const { return kind_; }
  [[nodiscard]] const AnatomyOptions& options() const { return options_; }
  [[nodiscard]] const GeometricScan& scan() const { return scan_; }
  [[nodiscard]] double margin(Tissue t) const { return options_.margins[static_cast<int>(t)]; }

  /// Labels that occur in this model.
  [[nodiscard]] std::vector<Tissue> labels() const;

  /// The eye moved: X_M'M maps the model's current M to the new one. Composes.
  void Repose(const RigidTransform& X_MnewM);
  /// Pose of the scan's original M in the current M (identity until re-posed).
  [[nodiscard]] const RigidTransform& X_MScan() const { return X_M_scan_; }

  /// The label at a point (the column's pieces at its exact position).
  [[nodiscard]] Tissue LabelAt(const Eigen::Vector3d& p_M) const;

  /// Signed distance from p_M to `label` with its gradient. Exact to HeightSlab's absolute
  /// tolerance within the largest margin and a millimetre more of the label, or within
  /// `exact_within` when that is given and nearer; beyond, it may overstate by a tenth of the
  /// excess. No allocation.
  [[nodiscard]] LabelDistance SignedDistance(Tissue label, const Eigen::Vector3d& p_M,
                                             double exact_within = -1.0) const;
  /// All labels at once (indexed by Tissue). No allocation.
  void SignedDistances(const Eigen::Vector3d& p_M,
                       std::array<LabelDistance, kNumTissues>* out) const;
  /// min over `labels` of (signed distance − margin of that label) and the label attaining it;
  /// +∞ when none of them exists. What a validity check needs. No allocation.
  [[nodiscard]] double MarginDistance(const Eigen::Vector3d& p_M, TissueSet labels,
                                      Tissue* nearest = nullptr,
                                      Eigen::Vector3d* gradient_M = nullptr) const;

  /// The occupancy tree in the scan's original M (see X_MScan for where it is now); null when
  /// not built. Node values encode the label: EncodeLabel / DecodeLabel.
  [[nodiscard]] std::shared_ptr<const octomap::OcTree> octree() const { return octree_; }
  [[nodiscard]] static float EncodeLabel(Tissue t, bool occupied);
  [[nodiscard]] static Tissue DecodeLabel(float log_odds);
  /// Leaves of the tree and bytes it holds.
  [[nodiscard]] std::size_t octree_leaf_count() const;
  [[nodiscard]] std::size_t octree_memory_bytes() const;

  /// A piece of a label: between two height fields over a lateral region of the grid (frame A).
  struct Piece;

 private:
  void BuildPieces();
  void BuildOctree();

  GeometricScan scan_;
  EyeKind kind_;
  AnatomyOptions options_;
  std::vector<Piece> pieces_;
  std::array<std::vector<int>, kNumTissues> pieces_of_;
  RigidTransform X_M_scan_;  // original M in the current M
  RigidTransform X_AM_;      // current M → grid frame A
  std::shared_ptr<octomap::OcTree> octree_;
};

/// Everything BuildAnatomy needs beyond the surfaces.
struct AnatomyInput {
  std::vector<LabelledSurface> surfaces;  ///< image depths (SegmentSurfaces)
  const Volume* volume = nullptr;         ///< the segmented volume (its grid and pose)
  EyeKind kind = EyeKind::kPosterior;
  EyeMediaDescription media;  ///< a bare volume: geometric, indices 1
};

/// CorrectOptics, then the model.
[[nodiscard]] AnatomyModel BuildAnatomy(const AnatomyInput& input, const AnatomyOptions& options);

}  // namespace sclera
