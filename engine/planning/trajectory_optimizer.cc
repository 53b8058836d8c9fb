#include "engine/planning/trajectory_optimizer.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <Eigen/Cholesky>
#include <IpIpoptApplication.hpp>
#include <IpSolveStatistics.hpp>
#include <IpTNLP.hpp>

namespace sclera {
namespace {

using Ipopt::Index;
using Ipopt::Number;

// Beyond Ipopt's nlp_lower_bound_inf / nlp_upper_bound_inf (±1e19): no bound.
constexpr double kNoBound = 2e19;
// One unit of a clearance constraint [m], so that its values and gradients are O(1) like the
// others (a margin is ~0.1 mm; the gradient of the margin distance is a tool point's motion).
constexpr double kClearanceScale = 100e-6;
// The longest knot spacing a warm start gets [s].
constexpr double kMaxSpacing = 1.0;
// The curve's point at knot k is Σ_j w_j c_{k+j}.
constexpr double kKnotWeights[3] = {1.0 / 6.0, 4.0 / 6.0, 1.0 / 6.0};
// Forward differences: Δ^o c_k = Σ_j kDifference[o][j] c_{k+j}.
constexpr double kDifference[4][4] = {{1, 0, 0, 0}, {-1, 1, 0, 0}, {1, -2, 1, 0}, {-1, 3, -3, 1}};
// Violations (in the constraints' own normalized units) below this count as met: Ipopt's
// default constr_viol_tol.
constexpr double kViolationTolerance = 1e-4;

// Everything the NLP needs besides the problem.
struct Setup {
  SplineTrajectory warm;                 // c⁰ (with the fixed ends) and h₀
  Eigen::VectorXd scale;                 // s_i: variable z = (c − c⁰) / s_i
  Eigen::VectorXd range;                 // per-DOF scale of the deviation term
  Eigen::VectorXd trust;                 // how far a control point may leave the warm start
  Eigen::VectorXd jerk;                  // the jerk limits: the jerk term's per-DOF scale
  double jerk_norm = 1.0;                // the warm start's jerk term: the objective's unit
  double rcm_target = 0.0;               // ρ · bound [m]
  std::vector<double> clearance_target;  // per knot 0 … N − 3 [m] (ends unused)
  double path_weight = 0.0;
};

// RCM residual and margin distance at one knot, with their derivatives by the knot's point.
struct KnotValues {
  Eigen::Vector3d r = Eigen::Vector3d::Zero();
  Eigen::Matrix<double, 3, Eigen::Dynamic> J;
  Eigen::VectorXd rcm_gradient;  // d|r|²/dx = 2 Jᵀ r
  double distance = 0.0;
  Eigen::VectorXd distance_gradient;
  Tissue label = Tissue::kUnknown;
};

// Control points 0, 1, 2 and N − 3, N − 2, N − 1 are fixed; the knots strictly between the
// ends carry the RCM and clearance constraints.
[[nodiscard]] bool IsFree(int point, int points) { return point >= 3 && point <= points - 4; }
[[nodiscard]] int FirstKnot() { return 1; }
[[nodiscard]] int LastKnot(int points) { return points - 4; }

// The margin distance at x with its gradient: PlanningProblem::MarginDistance's, except where the
// least point lies inside a straight part parallel to the tool axis (the shaft, away from its
// ends and from the port's edge). There the minimum is over a line that slides along itself under
// any axial motion, so its derivative along the axis is zero (envelope theorem); the gradient at
// the least point the search settles on can keep an axial component there (up to 0.65 was seen
// beside the pupil's edge), which tells Ipopt that inserting or withdrawing the tool changes a
// clearance it does not change.
double MarginWithGradient(const PlanningProblem& problem, const Configuration& x, Tissue* label,
                          Eigen::VectorXd* gradient) {
  const ToolCollisionChecker& checker = problem.checker();
  const RigidTransform X = problem.ToolPose(x);
  LabelClearance least;
  const double value = checker.MarginDistance(X, label, &least);
  gradient->setZero(problem.dofs());
  if (!std::isfinite(value) || least.part < 0) return value;
  const Eigen::Vector3d p_T = X.inverse() * least.tool_point_M;
  const Eigen::Vector3d u = X.rotation().col(2);
  const ToolPrimitive& part = checker.tool().parts[least.part];
  const std::optional<IncisionPort>& port = checker.port();
  if (port) {
    // Where the port's exemption ends, the least point is the axis' crossing of the port's
    // sphere and slides along the axis (as in PlanningProblem::MarginDistance).
    const double reach = port->radius + part.BoundingRadius();
    const Eigen::Vector3d q = least.tool_point_M - port->p_M;
    if (std::abs(q.norm() - reach) < 1e-9 + 1e-7 * reach && std::abs(q.dot(u)) > 1e-9) {
      const Eigen::Matrix3d slide = Eigen::Matrix3d::Identity() - u * q.transpose() / q.dot(u);
      *gradient = (slide * problem.PointJacobian(x, Eigen::Vector3d(0, 0, p_T.z()))).transpose() *
                  least.gradient_M;
      return value;
    }
  }
  Eigen::Vector3d g = least.gradient_M;
  const std::array<Eigen::Vector3d, 2> ends = part.AxisSegment();
  const Eigen::Vector3d axis = ends[1] - ends[0];
  constexpr double kEnd = 1e-6;  // [m] closer than this to an end counts as at the end
  if (axis.norm() > kEnd && axis.head<2>().norm() < 1e-9 * axis.norm() &&
      p_T.z() > std::min(ends[0].z(), ends[1].z()) + kEnd &&
      p_T.z() < std::max(ends[0].z(), ends[1].z()) - kEnd) {
    g -= u * u.dot(g);
  }
  *gradient = problem.PointJacobian(x, p_T).transpose() * g;
  return value;
}

void EvaluateKnot(const PlanningProblem& problem, const Eigen::VectorXd& p, KnotValues* out) {
  out->r = problem.RcmResidual(p, &out->J);
  out->rcm_gradient = 2.0 * out->J.transpose() * out->r;
  out->distance = MarginWithGradient(problem, p, &out->label, &out->distance_gradient);
  if (!std::isfinite(out->distance) || !out->distance_gradient.allFinite()) {
    // No obstacle label at all (an empty model): nothing to keep clear of.
    out->distance = 1.0;
    out->distance_gradient.setZero(problem.dofs());
  }
}

// Σ over the spline's jerk differences of (Δ³c / j)² per DOF, the warm start's knot spacing
// left out (a constant factor at fixed spacing).
[[nodiscard]] double JerkSum(const Eigen::MatrixXd& control, const Eigen::VectorXd& jerk) {
  double sum = 0.0;
  for (Eigen::Index k = 0; k + 3 < control.cols(); ++k) {
    const Eigen::VectorXd d3 =
        -control.col(k) + 3.0 * control.col(k + 1) - 3.0 * control.col(k + 2) + control.col(k + 3);
    sum += d3.cwiseQuotient(jerk).squaredNorm();
  }
  return sum;
}

// The direct transcription for Ipopt, at fixed knot spacing: the geometry of the motion. Time
// is then set exactly (OptimizeTrajectory): the least spacing at which the control points'
// differences meet every velocity, acceleration and jerk limit. Variables x = [z_3 … z_{N−4}]:
// z_k = (c_k − c⁰_k) / s per DOF (the deviation from the warm start in units of one warm-start
// knot interval at the DOF's speed limit). Constraints per knot 1 … N − 4: the RCM row
// |r|² / (ρ b)² ≤ 1 and the clearance row d / kClearanceScale ≥ target / kClearanceScale.
class TrajectoryNlp final : public Ipopt::TNLP {
 public:
  TrajectoryNlp(const PlanningProblem& problem, const Setup& setup)
      : problem_(problem),
        setup_(setup),
        dofs_(setup.warm.dofs()),
        points_(setup.warm.points()),
        variables_((points_ - 6) * dofs_),
        control_(setup.warm.control) {
    // The Lagrangian Hessian's lower triangle: the same DOF up to three control points apart
    // (the jerk term), all DOF pairs up to two apart (a knot's RCM block).
    band_ = 3 * dofs_;
    hessian_slot_.assign(static_cast<std::size_t>(variables_) * (band_ + 1), -1);
    for (int v1 = 0; v1 < variables_; ++v1) {
      for (int v2 = std::max(0, v1 - band_); v2 <= v1; ++v2) {
        const int apart = v1 / dofs_ - v2 / dofs_;
        if (apart <= 2 || v1 % dofs_ == v2 % dofs_) {
          HessianSlot(v1, v2) = static_cast<int>(hessian_rows_.size());
          hessian_rows_.push_back(v1);
          hessian_cols_.push_back(v2);
        }
      }
    }
    knots_.resize(LastKnot(points_) + 1);
    for (KnotValues& v : knots_) {
      v.J.setZero(3, dofs_);
      v.rcm_gradient.setZero(dofs_);
      v.distance_gradient.setZero(dofs_);
    }
  }

  [[nodiscard]] int knot_rows() const { return 2 * (LastKnot(points_) - FirstKnot() + 1); }
  [[nodiscard]] bool finalized() const { return finalized_; }
  [[nodiscard]] SplineTrajectory solution() const { return {control_, setup_.warm.h}; }
  [[nodiscard]] double objective() const { return objective_; }

  bool get_nlp_info(Index& n, Index& m, Index& nnz_jac_g, Index& nnz_h_lag,
                    IndexStyleEnum& index_style) override {
    n = variables_;
    m = knot_rows();
    nnz_jac_g = 0;
    for (int q = FirstKnot(); q <= LastKnot(points_); ++q) {
      for (int j = 0; j < 3; ++j) nnz_jac_g += IsFree(q + j, points_) ? 2 * dofs_ : 0;
    }
    nnz_h_lag = static_cast<Index>(hessian_rows_.size());
    index_style = C_STYLE;
    return true;
  }

  bool get_bounds_info(Index, Number* x_l, Number* x_u, Index m, Number* g_l,
                       Number* g_u) override {
    const DofLimits& l = problem_.limits();
    for (int p = 3; p <= points_ - 4; ++p) {
      for (int i = 0; i < dofs_; ++i) {
        const double c0 = setup_.warm.control(i, p);
        const double reach = setup_.trust[i];
        x_l[Var(p, i)] = std::max(l.lower[i] - c0, -reach) / setup_.scale[i];
        x_u[Var(p, i)] = std::min(l.upper[i] - c0, reach) / setup_.scale[i];
      }
    }
    int row = 0;
    for (int q = FirstKnot(); q <= LastKnot(points_); ++q) {
      g_l[row] = -kNoBound;
      g_u[row] = 1.0;
      ++row;
      g_l[row] = setup_.clearance_target[q] / kClearanceScale;
      g_u[row] = kNoBound;
      ++row;
    }
    return row == m;
  }

  bool get_starting_point(Index n, bool init_x, Number* x, bool init_z, Number*, Number*, Index,
                          bool init_lambda, Number*) override {
    if (!init_x || init_z || init_lambda) return false;
    std::fill(x, x + n, 0.0);
    return true;
  }

  bool eval_f(Index, const Number* x, bool, Number& obj_value) override {
    Update(x);
    double deviation = 0.0;
    for (int p = 3; p <= points_ - 4; ++p) {
      deviation +=
          (control_.col(p) - setup_.warm.control.col(p)).cwiseQuotient(setup_.range).squaredNorm();
    }
    obj_value = JerkSum(control_, setup_.jerk) / setup_.jerk_norm + setup_.path_weight * deviation;
    return true;
  }

  bool eval_grad_f(Index n, const Number* x, bool, Number* grad_f) override {
    Update(x);
    std::fill(grad_f, grad_f + n, 0.0);
    const Eigen::VectorXd& jerk = setup_.jerk;
    for (int k = 0; k + 3 < points_; ++k) {
      const Eigen::VectorXd d3 = Difference(3, k);
      for (int i = 0; i < dofs_; ++i) {
        const double t = 2.0 * d3[i] / (jerk[i] * jerk[i] * setup_.jerk_norm);
        for (int j = 0; j < 4; ++j) {
          if (IsFree(k + j, points_)) {
            grad_f[Var(k + j, i)] += t * kDifference[3][j] * setup_.scale[i];
          }
        }
      }
    }
    for (int p = 3; p <= points_ - 4; ++p) {
      for (int i = 0; i < dofs_; ++i) {
        const double r = setup_.range[i];
        grad_f[Var(p, i)] += 2.0 * setup_.path_weight *
                             (control_(i, p) - setup_.warm.control(i, p)) * setup_.scale[i] /
                             (r * r);
      }
    }
    return true;
  }

  bool eval_g(Index, const Number* x, bool, Index m, Number* g) override {
    Update(x);
    EvaluateKnots();
    int row = 0;
    const double rcm2 = setup_.rcm_target * setup_.rcm_target;
    for (int q = FirstKnot(); q <= LastKnot(points_); ++q) {
      g[row++] = knots_[q].r.squaredNorm() / rcm2;
      g[row++] = knots_[q].distance / kClearanceScale;
    }
    return row == m;
  }

  bool eval_jac_g(Index, const Number* x, bool, Index, Index nele_jac, Index* iRow, Index* jCol,
                  Number* values) override {
    int e = 0;
    if (values == nullptr) {
      int row = 0;
      for (int q = FirstKnot(); q <= LastKnot(points_); ++q) {
        for (int c = 0; c < 2; ++c) {
          for (int j = 0; j < 3; ++j) {
            if (!IsFree(q + j, points_)) continue;
            for (int i = 0; i < dofs_; ++i) {
              iRow[e] = row;
              jCol[e++] = Var(q + j, i);
            }
          }
          ++row;
        }
      }
      return e == nele_jac;
    }
    Update(x);
    EvaluateKnots();
    const double rcm2 = setup_.rcm_target * setup_.rcm_target;
    for (int q = FirstKnot(); q <= LastKnot(points_); ++q) {
      const KnotValues& v = knots_[q];
      for (int c = 0; c < 2; ++c) {
        const Eigen::VectorXd& gradient = c == 0 ? v.rcm_gradient : v.distance_gradient;
        const double unit = c == 0 ? rcm2 : kClearanceScale;
        for (int j = 0; j < 3; ++j) {
          if (!IsFree(q + j, points_)) continue;
          for (int i = 0; i < dofs_; ++i) {
            values[e++] = kKnotWeights[j] * gradient[i] * setup_.scale[i] / unit;
          }
        }
      }
    }
    return e == nele_jac;
  }

  // The objective's Hessian (constant: the jerk and deviation terms are quadratic); for the
  // RCM rows the Gauss–Newton term 2 JᵀJ (their residual is below the bound, tens of µm, so
  // the rest is small); none for the clearance rows (a distance field has no useful second
  // derivative). What is left out only slows Ipopt's convergence near active rows.
  bool eval_h(Index, const Number* x, bool, Number obj_factor, Index, const Number* lambda, bool,
              Index nele_hess, Index* iRow, Index* jCol, Number* values) override {
    if (values == nullptr) {
      for (std::size_t e = 0; e < hessian_rows_.size(); ++e) {
        iRow[e] = hessian_rows_[e];
        jCol[e] = hessian_cols_[e];
      }
      return nele_hess == static_cast<Index>(hessian_rows_.size());
    }
    Update(x);
    std::fill(values, values + nele_hess, 0.0);
    const Eigen::VectorXd& jerk = setup_.jerk;
    for (int k = 0; k + 3 < points_; ++k) {
      for (int i = 0; i < dofs_; ++i) {
        const double s = setup_.scale[i];
        const double w = obj_factor * 2.0 * s * s / (jerk[i] * jerk[i] * setup_.jerk_norm);
        for (int a = 0; a < 4; ++a) {
          if (!IsFree(k + a, points_)) continue;
          for (int b = 0; b <= a; ++b) {
            if (!IsFree(k + b, points_)) continue;
            AddHessian(values, Var(k + a, i), Var(k + b, i),
                       w * kDifference[3][a] * kDifference[3][b]);
          }
        }
      }
    }
    for (int p = 3; p <= points_ - 4; ++p) {
      for (int i = 0; i < dofs_; ++i) {
        const double s = setup_.scale[i], r = setup_.range[i];
        AddHessian(values, Var(p, i), Var(p, i),
                   obj_factor * 2.0 * setup_.path_weight * s * s / (r * r));
      }
    }
    EvaluateKnots();
    const double rcm2 = setup_.rcm_target * setup_.rcm_target;
    int row = 0;
    for (int q = FirstKnot(); q <= LastKnot(points_); ++q, row += 2) {
      const double l = lambda[row];
      if (l == 0.0) continue;
      const Eigen::MatrixXd JtJ = knots_[q].J.transpose() * knots_[q].J;
      for (int a = 0; a < 3; ++a) {
        if (!IsFree(q + a, points_)) continue;
        for (int b = 0; b <= a; ++b) {
          if (!IsFree(q + b, points_)) continue;
          for (int i = 0; i < dofs_; ++i) {
            for (int j = 0; j < dofs_; ++j) {
              const int va = Var(q + a, i), vb = Var(q + b, j);
              if (vb > va) continue;
              // For a > b every entry lies below the diagonal and its mirror (b, a) above:
              // the lower triangle takes each once.
              AddHessian(values, va, vb,
                         l * 2.0 * kKnotWeights[a] * kKnotWeights[b] * setup_.scale[i] *
                             setup_.scale[j] * JtJ(i, j) / rcm2);
            }
          }
        }
      }
    }
    return true;
  }

  void finalize_solution(Ipopt::SolverReturn, Index, const Number* x, const Number*, const Number*,
                         Index, const Number*, const Number*, Number obj_value,
                         const Ipopt::IpoptData*, Ipopt::IpoptCalculatedQuantities*) override {
    Update(x);
    objective_ = obj_value;
    finalized_ = true;
  }

 private:
  [[nodiscard]] int Var(int point, int dof) const { return (point - 3) * dofs_ + dof; }

  // Where entry (v1, v2), v1 ≥ v2, of the Hessian's lower triangle is kept.
  int& HessianSlot(int v1, int v2) {
    return hessian_slot_[static_cast<std::size_t>(v1) * (band_ + 1) + (v1 - v2)];
  }
  void AddHessian(Number* values, int v1, int v2, double value) {
    values[HessianSlot(v1, v2)] += value;
  }

  [[nodiscard]] Eigen::VectorXd Difference(int order, int k) const {
    Eigen::VectorXd d = Eigen::VectorXd::Zero(dofs_);
    for (int j = 0; j <= order; ++j) d += kDifference[order][j] * control_.col(k + j);
    return d;
  }

  // Control points from x; the knots' values go stale when x changed. Compared by value:
  // Ipopt's new_x says the same, but this does not depend on which call saw it first.
  void Update(const Number* x) {
    if (!last_x_.empty() && std::equal(last_x_.begin(), last_x_.end(), x)) return;
    last_x_.assign(x, x + variables_);
    for (int p = 3; p <= points_ - 4; ++p) {
      for (int i = 0; i < dofs_; ++i) {
        control_(i, p) = setup_.warm.control(i, p) + setup_.scale[i] * x[Var(p, i)];
      }
    }
    knots_fresh_ = false;
  }

  // Value and gradient of each knot's RCM residual and margin distance, once per x.
  void EvaluateKnots() {
    if (knots_fresh_) return;
    for (int q = FirstKnot(); q <= LastKnot(points_); ++q) {
      point_ = kKnotWeights[0] * control_.col(q) + kKnotWeights[1] * control_.col(q + 1) +
               kKnotWeights[2] * control_.col(q + 2);
      EvaluateKnot(problem_, point_, &knots_[q]);
    }
    knots_fresh_ = true;
  }

  const PlanningProblem& problem_;
  const Setup& setup_;
  const int dofs_, points_, variables_;
  Eigen::MatrixXd control_;
  std::vector<double> last_x_;
  std::vector<KnotValues> knots_;
  int band_ = 0;
  std::vector<int> hessian_slot_, hessian_rows_, hessian_cols_;
  Eigen::VectorXd point_;
  bool knots_fresh_ = false;
  bool finalized_ = false;
  double objective_ = 0.0;
};

[[nodiscard]] std::string StatusWords(Ipopt::ApplicationReturnStatus status) {
  switch (status) {
    case Ipopt::Solve_Succeeded:
      return "solve_succeeded";
    case Ipopt::Solved_To_Acceptable_Level:
      return "solved_to_acceptable_level";
    case Ipopt::Infeasible_Problem_Detected:
      return "infeasible_problem_detected";
    case Ipopt::Search_Direction_Becomes_Too_Small:
      return "search_direction_becomes_too_small";
    case Ipopt::Diverging_Iterates:
      return "diverging_iterates";
    case Ipopt::User_Requested_Stop:
      return "user_requested_stop";
    case Ipopt::Feasible_Point_Found:
      return "feasible_point_found";
    case Ipopt::Maximum_Iterations_Exceeded:
      return "maximum_iterations_exceeded";
    case Ipopt::Restoration_Failed:
      return "restoration_failed";
    case Ipopt::Error_In_Step_Computation:
      return "error_in_step_computation";
    case Ipopt::Maximum_CpuTime_Exceeded:
      return "maximum_cpu_time_exceeded";
    case Ipopt::Not_Enough_Degrees_Of_Freedom:
      return "not_enough_degrees_of_freedom";
    case Ipopt::Invalid_Problem_Definition:
      return "invalid_problem_definition";
    case Ipopt::Invalid_Option:
      return "invalid_option";
    case Ipopt::Invalid_Number_Detected:
      return "invalid_number_detected";
    case Ipopt::Unrecoverable_Exception:
      return "unrecoverable_exception";
    case Ipopt::NonIpopt_Exception_Thrown:
      return "non_ipopt_exception_thrown";
    case Ipopt::Insufficient_Memory:
      return "insufficient_memory";
    case Ipopt::Internal_Error:
      return "internal_error";
  }
  return "unknown_status";
}

[[nodiscard]] std::string Spaced(std::string words) {
  std::replace(words.begin(), words.end(), '_', ' ');
  return words;
}

// "theta1" and "deg" from "theta1_deg".
[[nodiscard]] std::pair<std::string, std::string> DofNameAndUnit(int i) {
  const std::string file = PlanningProblem::DofFileName(i);
  const std::size_t cut = file.rfind('_');
  return {file.substr(0, cut), file.substr(cut + 1)};
}

// The most violated constraint of a trajectory, in the constraints' normalized units (> 0:
// violated), and what it is in words.
struct Violation {
  double amount = -std::numeric_limits<double>::infinity();
  std::string what;
};

// Against the optimizer's own targets (`strict` false: RCM ≤ ρ b, clearance ≥ the buffered
// target) or the safety contract (`strict` true: RCM ≤ b, margin distance ≥ 0, every limit
// within 1e-6 relative).
[[nodiscard]] Violation WorstViolation(const PlanningProblem& problem, const Setup& setup,
                                       const SplineTrajectory& trajectory, bool strict) {
  Violation worst;
  const auto consider = [&worst](double amount, auto describe) {
    if (amount > worst.amount) {
      worst.amount = amount;
      worst.what = describe();
    }
  };
  const DofLimits& l = problem.limits();
  const int dofs = trajectory.dofs(), points = trajectory.points();
  const Eigen::VectorXd bounds[4] = {Eigen::VectorXd(), trajectory.VelocityBound(),
                                     trajectory.AccelerationBound(), trajectory.JerkBound()};
  static const char* const kKinds[4] = {"", "velocity", "acceleration", "jerk"};
  static const char* const kPerTime[4] = {"", "/s", "/s²", "/s³"};
  const double slack = strict ? 1e-6 : 0.0;
  for (int order = 1; order <= 3; ++order) {
    for (int i = 0; i < dofs; ++i) {
      const double limit = order == 1 ? l.velocity[i] : order == 2 ? l.acceleration[i] : l.jerk[i];
      consider(bounds[order][i] / limit - 1.0 - slack, [&] {
        const auto [name, unit] = DofNameAndUnit(i);
        return fmt::format(
            "the {} limit of {} is exceeded ({:.4g} {}{} > {:.4g} {}{})", kKinds[order], name,
            PlanningProblem::DofToFileUnits(i, bounds[order][i]), unit, kPerTime[order],
            PlanningProblem::DofToFileUnits(i, limit), unit, kPerTime[order]);
      });
    }
  }
  for (int p = 0; p < points; ++p) {
    for (int i = 0; i < dofs; ++i) {
      const double c = trajectory.control(i, p);
      const double outside = std::max(l.lower[i] - c, c - l.upper[i]);
      consider(outside / setup.range[i], [&] {
        const auto [name, unit] = DofNameAndUnit(i);
        return fmt::format("{} leaves its limits [{:.4g}, {:.4g}] {} at control point {} ({:.4g})",
                           name, PlanningProblem::DofToFileUnits(i, l.lower[i]),
                           PlanningProblem::DofToFileUnits(i, l.upper[i]), unit, p,
                           PlanningProblem::DofToFileUnits(i, c));
      });
    }
  }
  KnotValues v;
  const double rcm_limit = strict ? problem.rcm_bound() : setup.rcm_target;
  for (int q = FirstKnot(); q <= LastKnot(points); ++q) {
    EvaluateKnot(problem, trajectory.KnotPoint(q), &v);
    const double rcm = v.r.norm();
    consider(rcm / rcm_limit - 1.0, [&] {
      return fmt::format("the RCM error cannot be kept within {:.1f} µm at knot {} ({:.1f} µm)",
                         rcm_limit * 1e6, q, rcm * 1e6);
    });
    const double needed = strict ? 0.0 : setup.clearance_target[q];
    consider((needed - v.distance) / kClearanceScale, [&] {
      return fmt::format(
          "clearance to {} cannot be kept at knot {} (margin distance {:.1f} µm, {:.1f} µm "
          "needed)",
          ToString(v.label), q, v.distance * 1e6, needed * 1e6);
    });
  }
  return worst;
}

[[nodiscard]] double SpacingForLimits(const SplineTrajectory& trajectory, const DofLimits& l);

// The trajectory at the least knot spacing that meets every limit (SpacingForLimits).
[[nodiscard]] SplineTrajectory Timed(SplineTrajectory t, const DofLimits& l) {
  t.h = std::max(SpacingForLimits(t, l) * (1.0 + 1e-9), 1e-6);
  return t;
}

// Knot spacing at which a trajectory with these control points meets every velocity,
// acceleration and jerk limit exactly (the bounds scale as 1/h, 1/h², 1/h³).
[[nodiscard]] double SpacingForLimits(const SplineTrajectory& trajectory, const DofLimits& l) {
  SplineTrajectory unit = trajectory;
  unit.h = 1.0;
  const Eigen::VectorXd v = unit.VelocityBound(), a = unit.AccelerationBound(),
                        j = unit.JerkBound();
  double h = 0.0;
  for (int i = 0; i < unit.dofs(); ++i) {
    h = std::max({h, v[i] / l.velocity[i], std::sqrt(a[i] / l.acceleration[i]),
                  std::cbrt(j[i] / l.jerk[i])});
  }
  return h;
}

void CheckArguments(const PlanningProblem& problem, const std::vector<Configuration>& path,
                    const OptimizerOptions& options) {
  if (path.size() < 2) {
    throw std::invalid_argument(fmt::format(
        "trajectory optimizer: the path has {} configurations; at least 2 expected", path.size()));
  }
  for (std::size_t k = 0; k < path.size(); ++k) {
    if (path[k].size() != problem.dofs()) {
      throw std::invalid_argument(
          fmt::format("trajectory optimizer: path configuration {} has {} values; {} expected (the "
                      "problem's degrees of freedom)",
                      k, path[k].size(), problem.dofs()));
    }
    if (!path[k].allFinite()) {
      throw std::invalid_argument(
          fmt::format("trajectory optimizer: path configuration {} is not finite", k));
    }
  }
  if (options.control_points != 0 && options.control_points < 8) {
    throw std::invalid_argument(fmt::format(
        "trajectory optimizer: control_points = {}; 0 (automatic) or at least 8 expected",
        options.control_points));
  }
  if (!(options.rcm_fraction > 0.0 && options.rcm_fraction <= 1.0)) {
    throw std::invalid_argument(fmt::format(
        "trajectory optimizer: rcm_fraction = {}; expected in (0, 1]", options.rcm_fraction));
  }
  if (!(options.clearance_buffer >= 0.0) || !(options.path_weight >= 0.0)) {
    throw std::invalid_argument(fmt::format(
        "trajectory optimizer: clearance_buffer = {} m, path_weight = {}; each expected ≥ 0",
        options.clearance_buffer, options.path_weight));
  }
  if (!(options.tolerance > 0.0) || !(options.max_time > 0.0) || options.max_iterations < 0) {
    throw std::invalid_argument(
        fmt::format("trajectory optimizer: tolerance = {}, max_time = {} s, max_iterations = {}; "
                    "positive values expected",
                    options.tolerance, options.max_time, options.max_iterations));
  }
}

}  // namespace

int AutomaticControlPoints(const std::vector<Configuration>& path) {
  // A straight joint-space line keeps its shape: the control points only time it, and a few do
  // that as well as many (the 18 mm posterior move: 1.39 s with 16, 1.65 s with 100).
  constexpr int kLeast = 16;
  if (path.size() <= 2) return kLeast;
  double motion = 0.0;
  for (std::size_t k = 1; k < path.size(); ++k) motion += ToolMotionBound(path[k] - path[k - 1]);
  // Three fixed points at each end, one more per kKnotMotion of the path's tool-point motion
  // bound, and at least two per waypoint interval (the corners need room).
  constexpr double kKnotMotion = 0.25e-3;  // [m]
  const double wanted = 6.0 + std::ceil(motion / kKnotMotion);
  const double corners = 6.0 + 2.0 * static_cast<double>(path.size() - 1);
  return static_cast<int>(std::clamp(std::max(wanted, corners), double{kLeast}, 100.0));
}

namespace {

// The optimizer's inputs: warm start, variable scales, limits and per-knot targets.
[[nodiscard]] Setup MakeSetup(const PlanningProblem& problem,
                              const std::vector<Configuration>& path,
                              const OptimizerOptions& options) {
  const DofLimits& l = problem.limits();
  const int dofs = problem.dofs();
  const int points =
      options.control_points > 0 ? options.control_points : AutomaticControlPoints(path);
  Eigen::MatrixXd waypoints(dofs, static_cast<Eigen::Index>(path.size()));
  for (std::size_t k = 0; k < path.size(); ++k)
    waypoints.col(static_cast<Eigen::Index>(k)) = path[k];
  Setup s;
  // Arc length in seconds at each DOF's speed limit: the control points spread by time.
  s.warm = SplineTrajectory::Through(waypoints, l.velocity, points, 1.0);
  // The ends at rest exactly on the path's ends: three equal control points each (Through puts
  // only two at the end).
  for (int c = 0; c < 3; ++c) {
    s.warm.control.col(c) = path.front();
    s.warm.control.col(points - 1 - c) = path.back();
  }
  const double h_limits = SpacingForLimits(s.warm, l);
  // A path that does not move: any short spacing (the solution's is set by the limits anyway).
  s.warm.h = std::clamp(h_limits, 1e-3, std::max(kMaxSpacing, h_limits));
  // One unit of z is what the DOF moves in one warm-start knot interval at its speed limit: the
  // velocity rows' derivatives are then O(1), the others a few.
  s.scale = l.velocity * s.warm.h;
  // θ4 turns ±720°: its full range would make its deviation count for nothing.
  s.range = (l.upper - l.lower).cwiseMin(2.0 * std::numbers::pi);
  s.jerk = l.jerk;
  // A trust region about the planner's path, which is collision-free: the optimizer smooths
  // it, it does not re-plan it. 0.1 rad moves a tool point 1 mm at 10 mm from the RCM;
  // insertion and stage 1 mm.
  s.trust.resize(dofs);
  for (int i = 0; i < dofs; ++i) s.trust[i] = (i == kD3 || i >= kArmDofs) ? 1e-3 : 0.1;
  s.jerk_norm = std::max(JerkSum(s.warm.control, s.jerk), 1e-300);
  s.rcm_target = options.rcm_fraction * problem.rcm_bound();
  s.path_weight = options.path_weight;
  // Each knot keeps the buffer above its margin, or half the margin distance the warm start
  // has there where that is less (near a fixed end, or where the planner's path passes an
  // obstacle closely): the warm start then meets every row, and Ipopt starts feasible. The
  // path's edges were checked continuously, so along them the motion is valid; validation
  // checks the optimized curve between the knots.
  const double buffer = options.clearance_buffer;
  s.clearance_target.assign(points - 2, buffer);
  for (int q = FirstKnot(); q <= LastKnot(points); ++q) {
    const double warm = problem.MarginDistance(s.warm.KnotPoint(q));
    if (std::isfinite(warm)) s.clearance_target[q] = std::clamp(0.5 * warm, 0.0, buffer);
  }
  return s;
}

// The warm start at its least spacing when it meets the safety contract and is faster than
// `than` (or whenever it meets it, for a null `than`); else nullopt.
[[nodiscard]] std::optional<SplineTrajectory> FasterWarmStart(const PlanningProblem& problem,
                                                              const Setup& setup,
                                                              const SplineTrajectory* than) {
  SplineTrajectory warm = Timed(setup.warm, problem.limits());
  if (than != nullptr && warm.duration() >= than->duration()) return std::nullopt;
  if (WorstViolation(problem, setup, warm, true).amount > 0.0) return std::nullopt;
  return warm;
}

// A straight path's motion on its line a → b: the control points c_p = a + s_p (b − a), the
// objective the NLP's restricted to the line — with d = b − a, the jerk term α Σ (Δ³s)², α =
// Σ_i (d_i / j_i)² / (the warm start's jerk term), and the deviation term w β Σ (s − s⁰)², β =
// Σ_i (d_i / range_i)² — a quadratic in the free s_3 … s_{N−4} (the ends fixed at 0 and 1),
// minimized exactly by its normal equations. No constraint row is needed: a curve whose control
// points lie on the segment stays on it (convex hull), and the planner checked the segment
// continuously against the whole contract. nullopt when some s_p leaves [0, 1] (the curve would
// leave the segment), for the NLP to solve instead.
[[nodiscard]] std::optional<SplineTrajectory> TimedOnTheLine(const Setup& setup,
                                                             const Configuration& a,
                                                             const Configuration& b) {
  const Eigen::VectorXd d = b - a;
  const double length2 = d.squaredNorm();
  if (!(length2 > 0.0)) return std::nullopt;
  const int points = setup.warm.points(), free = points - 6;
  const double alpha = d.cwiseQuotient(setup.jerk).squaredNorm() / setup.jerk_norm;
  const double beta = setup.path_weight * d.cwiseQuotient(setup.range).squaredNorm();
  // s⁰: the warm start's control points on the line.
  Eigen::VectorXd s0(points);
  for (int p = 0; p < points; ++p) s0[p] = d.dot(setup.warm.control.col(p) - a) / length2;
  // F(s) = α Σ_k (Σ_j D_j s_{k+j})² + β Σ_free (s_p − s⁰_p)²; ∇F = 0 over the free s.
  Eigen::MatrixXd H = Eigen::MatrixXd::Identity(free, free) * beta;
  Eigen::VectorXd g = beta * s0.segment(3, free);
  for (int k = 0; k + 3 < points; ++k) {
    double fixed = 0.0;  // the fixed points' share of this third difference
    for (int j = 0; j < 4; ++j) {
      if (!IsFree(k + j, points)) fixed += kDifference[3][j] * (k + j < 3 ? 0.0 : 1.0);
    }
    for (int j = 0; j < 4; ++j) {
      if (!IsFree(k + j, points)) continue;
      const int row = k + j - 3;
      g[row] -= alpha * kDifference[3][j] * fixed;
      for (int l = 0; l < 4; ++l) {
        if (IsFree(k + l, points)) {
          H(row, k + l - 3) += alpha * kDifference[3][j] * kDifference[3][l];
        }
      }
    }
  }
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(H);
  if (ldlt.info() != Eigen::Success) return std::nullopt;
  const Eigen::VectorXd s_free = ldlt.solve(g);
  if (!s_free.allFinite() || s_free.minCoeff() < 0.0 || s_free.maxCoeff() > 1.0) {
    return std::nullopt;
  }
  SplineTrajectory out = setup.warm;
  for (int p = 0; p < points; ++p) {
    const double sp = p < 3 ? 0.0 : p > points - 4 ? 1.0 : s_free[p - 3];
    out.control.col(p) = p < 3 ? a : p > points - 4 ? b : Configuration(a + sp * d);
  }
  return out;
}

}  // namespace

OptimizerResult OptimizeTrajectory(const PlanningProblem& problem,
                                   const std::vector<Configuration>& path,
                                   const OptimizerOptions& options) {
  const auto started = std::chrono::steady_clock::now();
  CheckArguments(problem, path, options);
  const Setup setup = MakeSetup(problem, path, options);

  OptimizerResult result;
  result.trajectory = setup.warm;
  if (options.straight_lines && path.size() == 2) {
    if (std::optional<SplineTrajectory> line = TimedOnTheLine(setup, path.front(), path.back())) {
      SplineTrajectory t = Timed(*line, problem.limits());
      if (WorstViolation(problem, setup, t, true).amount <= 0.0) {
        result.success = true;
        result.status = "timed_on_the_line";
        // Never slower than the warm start (on the line too).
        if (std::optional<SplineTrajectory> warm = FasterWarmStart(problem, setup, &t)) {
          t = std::move(*warm);
          result.message = "the warm start is faster than the smoothest timing on the line";
        }
        result.trajectory = std::move(t);
        result.time =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
        return result;
      }
    }
  }

  auto* nlp = new TrajectoryNlp(problem, setup);
  const Ipopt::SmartPtr<Ipopt::TNLP> owner = nlp;  // Ipopt's reference count owns it
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app = IpoptApplicationFactory();
  Ipopt::SmartPtr<Ipopt::OptionsList> o = app->Options();
  o->SetIntegerValue("print_level", options.verbose ? 5 : 0);
  o->SetStringValue("sb", "yes");
  o->SetStringValue("hessian_approximation", options.limited_memory ? "limited-memory" : "exact");
  o->SetStringValue("mu_strategy", "adaptive");
  o->SetStringValue("linear_solver", "mumps");
  o->SetIntegerValue("max_iter", options.max_iterations);
  o->SetNumericValue("tol", options.tolerance);
  o->SetNumericValue("max_cpu_time", options.max_time);
  // Near-optimal is enough: the trajectory's safety is its constraints, not its optimality.
  o->SetNumericValue("acceptable_tol", 1e-3);
  o->SetIntegerValue("acceptable_iter", 3);

  // Initialize("") so that an ipopt.opt in the working directory cannot override the options.
  Ipopt::ApplicationReturnStatus status = app->Initialize("");
  if (status == Ipopt::Solve_Succeeded) {
    status = app->OptimizeTNLP(owner);
  }
  result.status = StatusWords(status);
  if (Ipopt::IsValid(app->Statistics())) result.iterations = app->Statistics()->IterationCount();
  if (nlp->finalized()) {
    result.trajectory = nlp->solution();
    result.objective = nlp->objective();
  }
  SplineTrajectory& t = result.trajectory;
  const DofLimits& l = problem.limits();
  // Honour the position limits exactly (Ipopt keeps bounds within its tolerance), then time:
  // the least knot spacing at which the control points' differences meet every velocity,
  // acceleration and jerk limit — by the convex hull, everywhere on the curve. Scaling time
  // changes no point of the curve (so no knot's RCM error or clearance), only the speeds.
  for (int p = 0; p < t.points(); ++p) {
    t.control.col(p) = t.control.col(p).cwiseMax(l.lower).cwiseMin(l.upper);
  }
  t = Timed(std::move(t), l);
  const bool converged =
      status == Ipopt::Solve_Succeeded || status == Ipopt::Solved_To_Acceptable_Level;
  // Stopped by its iteration or time budget, Ipopt's last iterate is still a trajectory: when
  // it meets every constraint of the contract it is used (smooth, if not the smoothest).
  const bool stopped =
      status == Ipopt::Maximum_Iterations_Exceeded || status == Ipopt::Maximum_CpuTime_Exceeded;
  Violation contract = WorstViolation(problem, setup, t, true);
  if ((converged || (stopped && nlp->finalized())) && contract.amount <= 0.0) {
    result.success = true;
    if (!converged) {
      result.message =
          "Ipopt: " + Spaced(result.status) + " — its last iterate meets every constraint";
    }
  }
  // Never slower than the warm start when that meets the contract too (a solution that bends
  // hard around an obstacle must go slowly, and the spline through the path's corners may be
  // the better trajectory then), and the warm start rather than nothing when Ipopt fails.
  if (std::optional<SplineTrajectory> warm =
          FasterWarmStart(problem, setup, result.success ? &t : nullptr)) {
    result.message = result.success
                         ? "the warm start is faster than Ipopt's solution and meets every "
                           "constraint"
                         : "Ipopt: " + Spaced(result.status) +
                               " — the warm start (the spline through the path) meets every "
                               "constraint and is used";
    result.success = true;
    t = std::move(*warm);
  } else if (!result.success && converged) {
    result.message = "the solution breaks a constraint: " + contract.what;
  } else if (!result.success) {
    const Violation target = WorstViolation(problem, setup, t, false);
    result.message = "Ipopt: " + Spaced(result.status) + " — ";
    if (target.amount > kViolationTolerance) {
      result.message += target.what;
    } else {
      result.message += "the last iterate meets every constraint but did not converge";
    }
  }
  result.time = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  return result;
}

}  // namespace sclera
