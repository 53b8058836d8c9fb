#pragma once

#include <array>
#include <memory>
#include <optional>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "geometry/anatomy/anatomy_model.h"
#include "geometry/anatomy/tissue.h"
#include "geometry/anatomy/tool_description.h"
#include "geometry/kinematics/calibrated_arm.h"
#include "geometry/math/rigid_transform.h"

namespace sclera {

/// The incision: a ball of `radius` around `p_M` on the eye wall. Where the tool's shaft (the
/// parts whose axis lies on the tool axis) reaches into it, that stretch of the shaft is exempt
/// from collision; everywhere else, and for every other part, tissue counts.
struct IncisionPort {
  Eigen::Vector3d p_M = Eigen::Vector3d::Zero();
  double radius = 0.0;
  /// The shaft proximal of the port is outside the eye (where the scan often does not reach,
  /// so its model says unknown): exempt too, whenever the tool line passes through the ball.
  /// What a tool held through its incision needs; off, only the ball's stretch is exempt.
  bool exempt_outside = false;
};

/// Clearance of the tool to one label: min over the tool of (signed distance − the part's
/// bounding radius), the margin not subtracted. +∞ when the label is absent.
struct LabelClearance {
  double clearance = std::numeric_limits<double>::infinity();  ///< [m]
  Eigen::Vector3d tool_point_M =
      Eigen::Vector3d::Zero();  ///< on the part's axis, where it is least
  /// Unit direction in M in which moving that tool point increases the clearance fastest.
  Eigen::Vector3d gradient_M = Eigen::Vector3d::Zero();
  /// The nearest point of the label (tool point − (clearance + radius) · gradient).
  Eigen::Vector3d tissue_point_M = Eigen::Vector3d::Zero();
  int part = -1;  ///< index into ToolDescription::parts
};

/// What a motion check found.
struct MotionCheck {
  bool valid = true;
  double s = 1.0;                   ///< where along the motion (0…1) it first failed
  Tissue label = Tissue::kUnknown;  ///< the label whose margin it broke
  double margin_distance = 0.0;     ///< clearance − margin there [m] (< 0)
  int evaluations = 0;              ///< poses evaluated
};

/// Collision and clearance of one tool against an anatomy model. Each tool part is bounded by
/// the capsule of its axis segment and BoundingRadius (a cylinder's flat end is rounded
/// outward: conservative by at most its radius beyond the end). Distances come from the model's
/// distance field (never optimistic); yes/no contact from FCL against the occupancy tree.
/// Construct once; the distance queries do not allocate, and all queries may run on several
/// threads at once.
class ToolCollisionChecker {
 public:
  /// @param obstacles labels the tool must not touch (and keep each label's margin from).
  ToolCollisionChecker(const AnatomyModel& model, const ToolDescription& tool,
                       std::optional<IncisionPort> port = std::nullopt,
                       TissueSet obstacles = TissueSet::Obstacles());
  ~ToolCollisionChecker();
  ToolCollisionChecker(const ToolCollisionChecker&) = delete;
  ToolCollisionChecker& operator=(const ToolCollisionChecker&) = delete;

  [[nodiscard]] const AnatomyModel& model() const { return model_; }
  [[nodiscard]] const ToolDescription& tool() const { return tool_; }
  [[nodiscard]] TissueSet obstacles() const { return obstacles_; }
  [[nodiscard]] const std::optional<IncisionPort>& port() const { return port_; }

  /// True when every part keeps at least each obstacle label's margin (the port exempting the
  /// shaft). `violated` receives the first label found too close. Early exit; no allocation.
  [[nodiscard]] bool IsValid(const RigidTransform& X_MT, Tissue* violated = nullptr) const;
  /// min over parts and obstacle labels of (clearance − margin) [m]; < 0 when invalid.
  [[nodiscard]] double MarginDistance(const RigidTransform& X_MT, Tissue* nearest = nullptr) const;
  /// The same with where it is least: `least` receives the tool point (on a part's axis), the
  /// direction in which moving it increases the distance fastest, the tissue point and the part
  /// (its `clearance` is the margin distance). What a gradient-based optimizer needs. No
  /// allocation.
  [[nodiscard]] double MarginDistance(const RigidTransform& X_MT, Tissue* nearest,
                                      LabelClearance* least) const;
  /// A certified lower bound of MarginDistance (the Lipschitz bound between the search's
  /// samples): no part comes closer than this to any obstacle label's margin. No allocation.
  [[nodiscard]] double MarginDistanceBound(const RigidTransform& X_MT) const;
  /// Batch forms for planners: `valid[k]` / `distance[k]` for `poses[k]` (spans of equal size).
  /// No allocation.
  /// @throws std::invalid_argument when the sizes differ.
  void AreValid(std::span<const RigidTransform> poses, std::span<bool> valid) const;
  void MarginDistances(std::span<const RigidTransform> poses, std::span<double> distance) const;
  /// Clearance to one label, with the nearest points and gradient. No allocation.
  [[nodiscard]] LabelClearance Clearance(const RigidTransform& X_MT, Tissue label) const;
  /// Clearance to every label (indexed by Tissue), with the nearest points and gradients.
  void Clearance(const RigidTransform& X_MT, std::array<LabelClearance, kNumTissues>* out) const;
  /// Geometric contact (no margin) between the tool's capsules and the occupied voxels of the
  /// model's tree (AnatomyOptions::occupied, not this checker's obstacles), by FCL. Voxels are
  /// labelled conservatively (a voxel touched by a tissue holds it), so contact may be reported
  /// up to a voxel early. `label` receives the label of a voxel touched. Needs the tree.
  /// FCL allocates a few small blocks per call (its traversal), unlike the distance queries.
  /// @throws std::logic_error when the model was built without its occupancy tree.
  [[nodiscard]] bool InCollision(const RigidTransform& X_MT, Tissue* label = nullptr) const;

  /// The largest displacement of any point of the tool's capsules from pose A to pose B [m]. A
  /// margin distance changes by at most that; the searches allow L = √3 times it (room for the
  /// distances' tolerance, see HeightSlab).
  [[nodiscard]] double MaxDisplacement(const RigidTransform& A, const RigidTransform& B) const;
  /// Continuous check of the joint-space motion q(s) = q0 + s·(q1 − q0), s ∈ [0, 1], at a fixed
  /// stage reading: conservative advancement — from each checked pose the next is at most as
  /// far (largest displacement of any part's capsule, with 25 % to spare for the path's
  /// curvature) as the clearance left above the margin, so no membrane thinner than a step can
  /// be crossed unseen. Fails where clearance − margin drops below `tolerance`.
  [[nodiscard]] MotionCheck CheckMotion(const CalibratedArm& arm, const JointVector& q0,
                                        const JointVector& q1, const Eigen::Vector3d& stage_reading,
                                        double tolerance = 0.5e-6) const;

 private:
  struct Capsule {
    Eigen::Vector3d a_T, b_T;  // axis segment in T
    double radius = 0.0;
    int part = 0;
    bool on_axis = false;  // part of the shaft: the port exempts it
  };
  // The capsule's segment in M after the port's exemption: up to two pieces.
  int Pieces(const Capsule& c, const RigidTransform& X_MT, Eigen::Vector3d (*ends)[2]) const;
  // One segment's search for the least (distance − radius) over `labels` (with their margins
  // subtracted when `with_margin`, else the single label's plain signed distance).
  struct SegmentSearch {
    Eigen::Vector3d a, dir;
    double length = 0.0, radius = 0.0;
    double value = std::numeric_limits<double>::infinity();  // least sampled value
    double arc = 0.0;                                        // where
    double bracket = 0.0;  // the step around it within which the true minimum may lie
    double lower_bound = std::numeric_limits<double>::infinity();  // certified: ≤ the minimum
    Tissue label = Tissue::kUnknown;
    Tissue bound_label = Tissue::kUnknown;  // the label near where the lower bound is least
    Tissue only = Tissue::kUnknown;  // the label, when a single one's plain distance is sought
  };
  double Value(const SegmentSearch& s, double arc, TissueSet labels, bool with_margin,
               Tissue* label, Eigen::Vector3d* gradient) const;
  // Samples the segment (L-Lipschitz steps); stops early once a value falls below `stop`. With
  // `certify`, the lower bound between samples is tightened by bisection (IntervalBound).
  SegmentSearch Coarse(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double radius,
                       TissueSet labels, bool with_margin, double stop, bool certify = false) const;
  // A certified lower bound of the value over arcs [a0, a1] from the values at its ends.
  double IntervalBound(const SegmentSearch& s, double a0, double v0, double a1, double v1,
                       TissueSet labels, bool with_margin) const;
  // Narrows the sampled minimum down (golden section, unless it lies at an end and the slope
  // there says so) and returns the point and gradient there.
  void Refine(SegmentSearch* s, TissueSet labels, bool with_margin, Eigen::Vector3d* point,
              Eigen::Vector3d* gradient) const;
  // The least value over every part (after the port's exemption), refined where it is least
  // when `refine` (the certified lower bound needs no refinement).
  SegmentSearch Least(const RigidTransform& X_MT, TissueSet labels, bool with_margin, int* part,
                      Eigen::Vector3d* point, Eigen::Vector3d* gradient, bool refine) const;

  const AnatomyModel& model_;
  ToolDescription tool_;
  std::optional<IncisionPort> port_;
  TissueSet obstacles_;
  std::vector<Capsule> capsules_;
  struct Fcl;
  std::unique_ptr<Fcl> fcl_;
};

}  // namespace sclera
