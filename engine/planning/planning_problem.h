#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "geometry/anatomy/collision.h"
#include "geometry/kinematics/calibrated_arm.h"
#include "geometry/math/rigid_transform.h"
#include "geometry/robot/robot_description.h"

namespace sclera {

inline constexpr int kArmDofs = 4;
inline constexpr int kStageDofs = 3;

/// A configuration of the planned degrees of freedom: the arm joints [θ1, θ2, d3, θ4] (rad, rad,
/// m, rad), followed, when the stage moves, by the stage reading [s_x, s_y, s_z] (m).
using Configuration = Eigen::VectorXd;

/// Position, velocity, acceleration and jerk limits of every planned degree of freedom (SI).
struct DofLimits {
  Eigen::VectorXd lower, upper, velocity, acceleration, jerk;
  [[nodiscard]] int size() const { return static_cast<int>(lower.size()); }
};

/// Limits of the stage when it moves during a plan. The robot file gives its travel; speed,
/// acceleration and jerk are operating limits of ours for fine compensation moves (a precision
/// stage moved while the tool is in the eye), not the stage's catalogue maxima.
struct StageMotionLimits {
  double velocity = 1e-3;       ///< [m/s]
  double acceleration = 10e-3;  ///< [m/s²]
  double jerk = 100e-3;         ///< [m/s³]
  /// How far the stage may move from the start of the plan in each axis [m].
  double range = 2e-3;
};

/// Where the tool tip is to go: within `tolerance` of `p_M_tip`, with the tool roll θ4 at
/// `theta4` when given (else any roll; the start's is kept).
struct GoalSpec {
  Eigen::Vector3d p_M_tip = Eigen::Vector3d::Zero();
  double tolerance = 10e-6;  ///< [m]
  std::optional<double> theta4;
};

/// A planning problem (DESIGN.md: PlanningProblem): the calibrated arm, the tool against the
/// anatomy (its checker, with the incision port and the obstacle labels and margins), the
/// incision point the tool axis must keep within `rcm_bound` of, the start and the goal, and the
/// limits. Frames: everything in M, the anatomy model's current frame. A value; the arm and the
/// checker it refers to must outlive it.
class PlanningProblem {
 public:
  /// @param stage_dofs plan the stage's three axes too (compensation when the calibrated tool
  ///        line misses the incision, or the eye moved); else the stage stays at the start's.
  /// @throws std::invalid_argument when the start's size does not match the degrees of
  ///         freedom, the RCM bound is not positive, or a limit is not positive.
  PlanningProblem(const CalibratedArm& arm, const ToolCollisionChecker& checker,
                  const Eigen::Vector3d& p_M_incision, double rcm_bound, Configuration start,
                  GoalSpec goal, bool stage_dofs,
                  const StageMotionLimits& stage_limits = StageMotionLimits{});

  [[nodiscard]] const CalibratedArm& arm() const { return *arm_; }
  [[nodiscard]] const ToolCollisionChecker& checker() const { return *checker_; }
  [[nodiscard]] const Eigen::Vector3d& p_M_incision() const { return p_M_incision_; }
  [[nodiscard]] double rcm_bound() const { return rcm_bound_; }
  [[nodiscard]] const Configuration& start() const { return start_; }
  [[nodiscard]] const GoalSpec& goal() const { return goal_; }
  [[nodiscard]] bool stage_dofs() const { return stage_dofs_; }
  /// 4, or 7 with the stage.
  [[nodiscard]] int dofs() const { return static_cast<int>(start_.size()); }
  [[nodiscard]] const DofLimits& limits() const { return limits_; }

  /// The arm joints of x.
  [[nodiscard]] JointVector Joints(const Configuration& x) const;
  /// The stage reading of x (the start's when the stage does not move).
  [[nodiscard]] Eigen::Vector3d Stage(const Configuration& x) const;
  /// X_MT(x) by the calibrated model.
  [[nodiscard]] RigidTransform ToolPose(const Configuration& x) const;
  /// The RCM error: distance from the incision point to the calibrated tool line [m].
  [[nodiscard]] double RcmError(const Configuration& x) const;
  /// The RCM residual r = (I − u uᵀ)(c − p) (|r| is the RCM error; c the incision, p the tip,
  /// u the tool axis) and, when `J` is given, its Jacobian dr/dx (3 × dofs, exact).
  [[nodiscard]] Eigen::Vector3d RcmResidual(const Configuration& x,
                                            Eigen::Matrix<double, 3, Eigen::Dynamic>* J) const;
  /// Jacobian (3 × dofs) of the point fixed in the tool frame at p_T, in M. Exact for points on
  /// the tool axis; central differences of the calibrated model (h = 1e-7) otherwise.
  [[nodiscard]] Eigen::Matrix<double, 3, Eigen::Dynamic> PointJacobian(
      const Configuration& x, const Eigen::Vector3d& p_T) const;
  /// Jacobian (3 × dofs) of the tip in M.
  [[nodiscard]] Eigen::Matrix<double, 3, Eigen::Dynamic> TipJacobian(const Configuration& x) const;

  /// min over the tool's parts and the obstacle labels of (clearance − margin) [m] (< 0 when a
  /// margin is broken), the label attaining it, and, when `gradient` is given, its gradient with
  /// respect to x (the nearest tool point's Jacobian along the distance field's gradient).
  [[nodiscard]] double MarginDistance(const Configuration& x, Tissue* label = nullptr,
                                      Eigen::VectorXd* gradient = nullptr) const;

  /// Why a configuration is not allowed.
  enum class Violation { kNone, kJointLimit, kRcm, kClearance, kNotFinite };
  /// The safety contract at one configuration: position limits, RCM error ≤ bound, every
  /// obstacle label's margin, finite values. `label` receives the label too close; `joint` the
  /// first joint out of its limits.
  [[nodiscard]] Violation Check(const Configuration& x, Tissue* label = nullptr,
                                int* joint = nullptr) const;
  [[nodiscard]] bool IsValid(const Configuration& x) const { return Check(x) == Violation::kNone; }

  /// Continuous check of the straight motion from a to b in configuration space: the anatomy's
  /// conservative advancement (ToolCollisionChecker::CheckMotion, per stage-constant piece) and
  /// the RCM error, by bisection until a Lipschitz bound of the tool line's motion proves each
  /// piece within the bound.
  [[nodiscard]] MotionCheck CheckMotion(const Configuration& a, const Configuration& b) const;

  /// Configurations that reach the goal (IK of the calibrated model, both θ2 branches, from the
  /// start's stage and roll) and pass Check, nearest the start first. Empty when none does.
  [[nodiscard]] std::vector<Configuration> GoalConfigurations() const;
  /// True when x's tip lies within the goal's tolerance (and its roll matches, if given).
  [[nodiscard]] bool SatisfiesGoal(const Configuration& x) const;

  /// Name of degree of freedom i in files ("theta1_deg", "d3_mm", "stage_x_mm", …).
  [[nodiscard]] static std::string DofFileName(int i);
  /// SI value of DOF i → its file unit (deg or mm).
  [[nodiscard]] static double DofToFileUnits(int i, double value);

  /// The same problem with another start (re-planning from where the tool now is).
  /// @throws std::invalid_argument when its size is not dofs().
  [[nodiscard]] PlanningProblem WithStart(Configuration start) const;
  /// The same problem with another RCM bound [m] (> 0).
  [[nodiscard]] PlanningProblem WithRcmBound(double rcm_bound) const;
  /// The same problem after the eye moved by X_M'M: incision and goal tip moved with it.
  [[nodiscard]] PlanningProblem Moved(const RigidTransform& X_MnewM) const;

 private:
  const CalibratedArm* arm_;
  const ToolCollisionChecker* checker_;
  Eigen::Vector3d p_M_incision_;
  double rcm_bound_;
  Configuration start_;
  GoalSpec goal_;
  bool stage_dofs_;
  StageMotionLimits stage_limits_;
  DofLimits limits_;
  Eigen::Vector3d start_stage_;
};

[[nodiscard]] std::string_view ToString(PlanningProblem::Violation v);

/// x with the stage moved, the joints held, so that its tool line passes as near the incision as
/// the stage's limits allow (through it when they allow that). The stage translates the tool
/// line, so the RCM residual is affine in the stage reading s, with a Jacobian J_s of rank 2 (its
/// null direction the tool axis): the step is the least-squares one within the limits (the
/// shortest of those, so perpendicular to the axis when the limits allow). Since every fraction
/// of it is within the limits too, the RCM error only falls along the straight stage move from x
/// to the result. x must hold the stage (stage_dofs()).
[[nodiscard]] Configuration Recentred(const PlanningProblem& problem, Configuration x);

/// An upper bound on how far any tool point inside the eye — and the tool line's distance from
/// a fixed point — moves over a straight motion by `delta`: rotations by their angle times a
/// lever of 50 mm (far more than any intraocular distance from the RCM), insertion and stage
/// moves by their length [m].
[[nodiscard]] double ToolMotionBound(const Eigen::VectorXd& delta);

}  // namespace sclera
