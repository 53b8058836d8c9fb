#include "engine/planning/path_planner.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <utility>

#include <fmt/format.h>
#include <ompl/base/ConstrainedSpaceInformation.h>
#include <ompl/base/Constraint.h>
#include <ompl/base/MotionValidator.h>
#include <ompl/base/PlannerTerminationCondition.h>
#include <ompl/base/ProblemDefinition.h>
#include <ompl/base/ProjectionEvaluator.h>
#include <ompl/base/StateValidityChecker.h>
#include <ompl/base/goals/GoalStates.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/base/spaces/constraint/ProjectedStateSpace.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/PathSimplifier.h>
#include <ompl/geometric/SimpleSetup.h>
#include <ompl/geometric/planners/est/BiEST.h>
#include <ompl/geometric/planners/est/EST.h>
#include <ompl/geometric/planners/est/ProjEST.h>
#include <ompl/geometric/planners/fmt/BFMT.h>
#include <ompl/geometric/planners/fmt/FMT.h>
#include <ompl/geometric/planners/informedtrees/ABITstar.h>
#include <ompl/geometric/planners/informedtrees/AITstar.h>
#include <ompl/geometric/planners/informedtrees/BITstar.h>
#include <ompl/geometric/planners/kpiece/BKPIECE1.h>
#include <ompl/geometric/planners/kpiece/KPIECE1.h>
#include <ompl/geometric/planners/kpiece/LBKPIECE1.h>
#include <ompl/geometric/planners/pdst/PDST.h>
#include <ompl/geometric/planners/prm/LazyPRM.h>
#include <ompl/geometric/planners/prm/LazyPRMstar.h>
#include <ompl/geometric/planners/prm/PRM.h>
#include <ompl/geometric/planners/prm/PRMstar.h>
#include <ompl/geometric/planners/prm/SPARS.h>
#include <ompl/geometric/planners/prm/SPARStwo.h>
#include <ompl/geometric/planners/rlrt/BiRLRT.h>
#include <ompl/geometric/planners/rlrt/RLRT.h>
#include <ompl/geometric/planners/rrt/BiTRRT.h>
#include <ompl/geometric/planners/rrt/InformedRRTstar.h>
#include <ompl/geometric/planners/rrt/LBTRRT.h>
#include <ompl/geometric/planners/rrt/LazyLBTRRT.h>
#include <ompl/geometric/planners/rrt/LazyRRT.h>
#include <ompl/geometric/planners/rrt/RRT.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/geometric/planners/rrt/RRTXstatic.h>
#include <ompl/geometric/planners/rrt/RRTsharp.h>
#include <ompl/geometric/planners/rrt/RRTstar.h>
#include <ompl/geometric/planners/rrt/TRRT.h>
#include <ompl/geometric/planners/sbl/SBL.h>
#include <ompl/geometric/planners/sst/SST.h>
#include <ompl/geometric/planners/stride/STRIDE.h>
#include <ompl/tools/benchmark/Benchmark.h>
#include <ompl/util/Console.h>
#include <ompl/util/Exception.h>
#include <ompl/util/RandomNumbers.h>
#include <Eigen/Dense>

#include "geometry/anatomy/tissue.h"

namespace sclera {
namespace {

namespace ob = ompl::base;
namespace og = ompl::geometric;

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

// The planners by name (SORRTstar is left out: in OMPL 1.5 its ordered informed sampling
// does not return to the termination condition on these problems and runs on past any time
// budget). OMPL names its default (k-nearest) BIT* "kBITstar"; constructed under
// that name it does not rename itself with a warning.
using PlannerFactory = ob::PlannerPtr (*)(const ob::SpaceInformationPtr&);

template <typename T>
ob::PlannerPtr Make(const ob::SpaceInformationPtr& si) {
  return std::make_shared<T>(si);
}

ob::PlannerPtr MakeBitStar(const ob::SpaceInformationPtr& si) {
  return std::make_shared<og::BITstar>(si, "kBITstar");
}

struct PlannerEntry {
  const char* name;
  PlannerFactory make;
};

const PlannerEntry kPlanners[] = {
    {"RRTConnect", &Make<og::RRTConnect>},
    {"RRT", &Make<og::RRT>},
    {"RRTstar", &Make<og::RRTstar>},
    {"InformedRRTstar", &Make<og::InformedRRTstar>},
    {"RRTsharp", &Make<og::RRTsharp>},
    {"RRTXstatic", &Make<og::RRTXstatic>},
    {"BiTRRT", &Make<og::BiTRRT>},
    {"TRRT", &Make<og::TRRT>},
    {"LBTRRT", &Make<og::LBTRRT>},
    {"LazyRRT", &Make<og::LazyRRT>},
    {"LazyLBTRRT", &Make<og::LazyLBTRRT>},
    {"PRM", &Make<og::PRM>},
    {"PRMstar", &Make<og::PRMstar>},
    {"LazyPRM", &Make<og::LazyPRM>},
    {"LazyPRMstar", &Make<og::LazyPRMstar>},
    {"SPARS", &Make<og::SPARS>},
    {"SPARStwo", &Make<og::SPARStwo>},
    {"KPIECE1", &Make<og::KPIECE1>},
    {"BKPIECE1", &Make<og::BKPIECE1>},
    {"LBKPIECE1", &Make<og::LBKPIECE1>},
    {"EST", &Make<og::EST>},
    {"BiEST", &Make<og::BiEST>},
    {"ProjEST", &Make<og::ProjEST>},
    {"SBL", &Make<og::SBL>},
    {"STRIDE", &Make<og::STRIDE>},
    {"PDST", &Make<og::PDST>},
    {"FMT", &Make<og::FMT>},
    {"BFMT", &Make<og::BFMT>},
    {"BITstar", &MakeBitStar},
    {"ABITstar", &Make<og::ABITstar>},
    {"AITstar", &Make<og::AITstar>},
    {"RLRT", &Make<og::RLRT>},
    {"BiRLRT", &Make<og::BiRLRT>},
    {"SST", &Make<og::SST>},
};

PlannerFactory FindPlanner(const std::string& name) {
  for (const PlannerEntry& e : kPlanners) {
    if (name == e.name) return e.make;
  }
  return nullptr;
}

std::string UnknownPlannerMessage(const std::string& name) {
  return fmt::format("unknown planner '{}'; one of: {}", name, fmt::join(PlannerNames(), ", "));
}

// OMPL's log level, output handler and random seed are process-global: one session at a time.
// While a session lives, OMPL's warnings and errors are collected (for the message of a failed
// plan) instead of printed.
class OmplSession : public ompl::msg::OutputHandler {
 public:
  explicit OmplSession(std::optional<std::uint64_t> seed)
      : lock_(Mutex()), level_(ompl::msg::getLogLevel()) {
    ompl::msg::useOutputHandler(this);
    ompl::msg::setLogLevel(ompl::msg::LOG_WARN);
    if (seed) {
      // OMPL 1.5 seeds every RNG it creates from one seed generator. setSeed() reseeds that
      // generator even after RNGs exist, complaining (an error message) that sampling will not
      // be deterministic: true for the RNGs already made, not for those made after it — and a
      // plan makes all of its own (space, samplers, planner, simplifier) after this point. So
      // the same seed gives the same sequence of samples in every plan of the process. Its
      // complaint is dropped. The generator takes 32 bits; seed 0 means "random" to OMPL.
      std::uint64_t s = *seed ^ (*seed >> 32);
      s &= 0xffffffffu;
      ompl::RNG::setSeed(static_cast<std::uint_fast32_t>(s == 0 ? 0x9e3779b9u : s));
      text_.clear();
    }
  }
  ~OmplSession() override {
    ompl::msg::restorePreviousOutputHandler();
    ompl::msg::setLogLevel(level_);
  }
  OmplSession(const OmplSession&) = delete;
  OmplSession& operator=(const OmplSession&) = delete;

  void log(const std::string& text, ompl::msg::LogLevel /*level*/, const char* /*filename*/,
           int /*line*/) override {
    const std::lock_guard<std::mutex> lock(text_mutex_);
    constexpr std::size_t kMaxText = 2000;
    if (text_.size() >= kMaxText) return;
    if (!text_.empty()) text_ += "; ";
    text_ += text;
  }
  // "; OMPL: …" when OMPL said something, else "".
  [[nodiscard]] std::string Said() const {
    const std::lock_guard<std::mutex> lock(text_mutex_);
    return text_.empty() ? std::string() : "; OMPL: " + text_;
  }

 private:
  static std::mutex& Mutex() {
    static std::mutex m;
    return m;
  }
  std::lock_guard<std::mutex> lock_;
  ompl::msg::LogLevel level_;
  mutable std::mutex text_mutex_;
  std::string text_;
};

// OMPL's coordinate of each DOF is the time it takes to travel at the DOF's speed limit,
// y = x / v_max [s]: OMPL's Euclidean metric (nearest neighbours, ranges, path length, the
// simplifier's shortcuts) then weighs a radian of θ4 a sixth of one of θ1 (six times faster)
// and a millimetre of stage (1 mm/s) like a second of any joint, instead of mixing radians with
// metres, where d3's whole travel would be a twentieth of θ1's.
class Coordinates {
 public:
  explicit Coordinates(const PlanningProblem& problem) : speed_(problem.limits().velocity) {}
  [[nodiscard]] int size() const { return static_cast<int>(speed_.size()); }
  [[nodiscard]] Eigen::VectorXd ToOmpl(const Configuration& x) const {
    return x.cwiseQuotient(speed_);
  }
  [[nodiscard]] Configuration ToSi(const Eigen::Ref<const Eigen::VectorXd>& y) const {
    return y.cwiseProduct(speed_);
  }
  /// dx/dy (diagonal).
  [[nodiscard]] const Eigen::VectorXd& speed() const { return speed_; }

 private:
  Eigen::VectorXd speed_;
};

// Reads and writes the values of a state of the planning space (the joint space or the
// projected manifold over it: both keep the values contiguous).
class StateAccess {
 public:
  StateAccess(const ob::StateSpace* space, Coordinates coordinates)
      : space_(space), coordinates_(std::move(coordinates)) {}
  [[nodiscard]] Configuration Get(const ob::State* state) const {
    return coordinates_.ToSi(
        Eigen::Map<const Eigen::VectorXd>(space_->getValueAddressAtIndex(state, 0), size()));
  }
  void Set(const Configuration& x, ob::State* state) const {
    Eigen::Map<Eigen::VectorXd>(space_->getValueAddressAtIndex(state, 0), size()) =
        coordinates_.ToOmpl(x);
  }
  [[nodiscard]] const Coordinates& coordinates() const { return coordinates_; }
  [[nodiscard]] int size() const { return coordinates_.size(); }

 private:
  const ob::StateSpace* space_;
  Coordinates coordinates_;
};

// Two unit vectors perpendicular to the start's tool axis u_s. The RCM equality is taken as
// F = Eᵀ r = 0 with this FIXED basis rather than one turning with u: r ⟂ u always, so F = 0
// gives r ∥ u_s and r ⟂ u, hence r = 0 whenever u·u_s ≠ 0; the Jacobian is exactly Eᵀ dr/dx (no
// derivative of a moving basis to neglect), and at r = 0 its rank is 2 with smallest singular
// value |u·u_s| (dr ⟂ u there), the same 90° singularity a basis built from u × w would have.
// Off the manifold |r| ≤ |F| / |u·u_s|. Tool axes through an incision stay well within 60° of
// each other, so the factor is below 2.
Eigen::Matrix<double, 3, 2> RcmBasis(const PlanningProblem& problem) {
  const Eigen::Vector3d u = problem.ToolPose(problem.start()).rotation().col(2);
  const Eigen::Vector3d e1 = u.unitOrthogonal();
  Eigen::Matrix<double, 3, 2> E;
  E.col(0) = e1;
  E.col(1) = u.cross(e1);
  return E;
}

// The RCM as an equality (co-dimension 2) on OMPL's coordinates, for its ProjectedStateSpace.
class RcmConstraint : public ob::Constraint {
 public:
  RcmConstraint(const PlanningProblem& problem, Coordinates coordinates, double tolerance)
      : ob::Constraint(static_cast<unsigned int>(problem.dofs()), 2, tolerance),
        problem_(problem),
        coordinates_(std::move(coordinates)),
        E_(RcmBasis(problem)) {}

  void function(const Eigen::Ref<const Eigen::VectorXd>& y,
                Eigen::Ref<Eigen::VectorXd> out) const override {
    out = E_.transpose() * problem_.RcmResidual(coordinates_.ToSi(y), nullptr);
  }
  void jacobian(const Eigen::Ref<const Eigen::VectorXd>& y,
                Eigen::Ref<Eigen::MatrixXd> out) const override {
    Eigen::Matrix<double, 3, Eigen::Dynamic> J;
    (void)problem_.RcmResidual(coordinates_.ToSi(y), &J);
    out = E_.transpose() * J * coordinates_.speed().asDiagonal();
  }
  // Newton's method with minimum-norm steps, as OMPL's own projection does; its solve goes
  // through an SVD whose unitaries Debian's OMPL 1.5 build does not ask for (Eigen asserts).
  // The 2 × n Jacobian has full row rank near the manifold: J⁺ f = Jᵀ (J Jᵀ)⁻¹ f.
  bool project(Eigen::Ref<Eigen::VectorXd> y) const override {
    Eigen::VectorXd f(2);
    Eigen::MatrixXd J(2, y.size());
    for (unsigned int k = 0; k < getMaxIterations(); ++k) {
      function(y, f);
      if (f.norm() <= getTolerance()) return true;
      jacobian(y, J);
      const Eigen::Matrix2d JJt = J * J.transpose();
      const Eigen::LDLT<Eigen::Matrix2d> ldlt(JJt);
      if (ldlt.info() != Eigen::Success || !(std::abs(JJt.determinant()) > 0.0)) return false;
      y -= J.transpose() * ldlt.solve(Eigen::Vector2d(f));
      if (!y.allFinite()) return false;
    }
    function(y, f);
    return f.norm() <= getTolerance();
  }

 private:
  const PlanningProblem& problem_;
  Coordinates coordinates_;
  Eigen::Matrix<double, 3, 2> E_;
};

// How exactly OMPL's projection puts states on the RCM [m] (a small part of the bound: the
// validity check still holds every state to the bound itself).
double ConstraintTolerance(const PlanningProblem& problem) {
  return std::min(1e-7, 0.01 * problem.rcm_bound());
}

// Manifold traversal step of the ProjectedStateSpace, in OMPL's coordinates [s of travel]: a
// chord between two projected states leaves the manifold by about its curvature times
// step² / 8, far below any RCM bound for this step (0.6° of θ1, 10 µm of stage).
constexpr double kManifoldDelta = 0.02;

// The cell of OMPL's default projection (the tip in M), for the projection-based planners
// (KPIECE, SBL, PDST, ProjEST, STRIDE) [m].
constexpr double kTipCell = 0.25e-3;

class TipProjection : public ob::ProjectionEvaluator {
 public:
  TipProjection(const ob::StateSpace* space, const PlanningProblem& problem, StateAccess access)
      : ob::ProjectionEvaluator(space), problem_(problem), access_(std::move(access)) {}
  [[nodiscard]] unsigned int getDimension() const override { return 3; }
  void project(const ob::State* state, Eigen::Ref<Eigen::VectorXd> projection) const override {
    projection = problem_.ToolPose(access_.Get(state)).translation();
  }

 private:
  const PlanningProblem& problem_;
  StateAccess access_;
};

class ValidityChecker : public ob::StateValidityChecker {
 public:
  ValidityChecker(ob::SpaceInformation* si, const PlanningProblem& problem, StateAccess access)
      : ob::StateValidityChecker(si), problem_(problem), access_(std::move(access)) {}
  [[nodiscard]] bool isValid(const ob::State* state) const override {
    return problem_.IsValid(access_.Get(state));
  }
  [[nodiscard]] double clearance(const ob::State* state) const override {
    return problem_.MarginDistance(access_.Get(state));
  }

 private:
  const PlanningProblem& problem_;
  StateAccess access_;
};

// The straight pieces OMPL's motion from s1 to s2 consists of, as configurations, both ends
// included: the motion itself in joint space; on the manifold, the chords between the states of
// the ProjectedStateSpace's discrete geodesic (OMPL's interpolation, so the simplifier's and the
// planners' intermediate states lie on these chords' ends). `reached` is false when the manifold
// traversal stopped short of s2 (the pieces then end where it stopped).
std::vector<Configuration> Pieces(const ob::ConstrainedStateSpace* manifold,
                                  const StateAccess& access, const ob::State* s1,
                                  const ob::State* s2, bool* reached) {
  std::vector<Configuration> out;
  *reached = true;
  if (manifold == nullptr) {
    out.push_back(access.Get(s1));
    out.push_back(access.Get(s2));
    return out;
  }
  std::vector<ob::State*> geodesic;
  *reached = manifold->discreteGeodesic(s1, s2, true, &geodesic);
  out.reserve(geodesic.size() + 1);
  for (ob::State* s : geodesic) {
    out.push_back(access.Get(s));
    manifold->freeState(s);
  }
  if (out.empty()) out.push_back(access.Get(s1));
  if (*reached) out.push_back(access.Get(s2));
  return out;
}

// Continuous and conservative: every piece by PlanningProblem::CheckMotion, every state reached
// (s2 too, as OMPL expects) by Check. The pieces are what the returned path's edges will be.
class MotionValidator : public ob::MotionValidator {
 public:
  MotionValidator(ob::SpaceInformation* si, const PlanningProblem& problem, StateAccess access,
                  const ob::ConstrainedStateSpace* manifold)
      : ob::MotionValidator(si),
        problem_(problem),
        access_(std::move(access)),
        manifold_(manifold) {}

  [[nodiscard]] bool checkMotion(const ob::State* s1, const ob::State* s2) const override {
    // Most motions a tree search tries are invalid: a few discrete checks along a straight
    // motion reject most of them at a fraction of the continuous check's cost. They only ever
    // reject (an invalid configuration on the motion makes it invalid); acceptance is the
    // continuous check's alone.
    if (manifold_ == nullptr) {
      const Configuration a = access_.Get(s1), b = access_.Get(s2);
      for (const double f : {0.5, 0.25, 0.75}) {
        if (!problem_.IsValid(a + f * (b - a))) {
          ++invalid_;
          return false;
        }
      }
    }
    return Motion(s1, s2, nullptr);
  }

  [[nodiscard]] bool checkMotion(const ob::State* s1, const ob::State* s2,
                                 std::pair<ob::State*, double>& last_valid) const override {
    return Motion(s1, s2, &last_valid);
  }

 private:
  // The motion's check; `last_valid` (when wanted) receives the last valid state before a
  // failure and its fraction of the motion.
  [[nodiscard]] bool Motion(const ob::State* s1, const ob::State* s2,
                            std::pair<ob::State*, double>* last_valid) const {
    bool reached = true;
    const std::vector<Configuration> pieces = Pieces(manifold_, access_, s1, s2, &reached);
    const int n = static_cast<int>(pieces.size()) - 1;
    // Every piece's end first (cheap, and what rejects most motions), then the pieces
    // continuously.
    int first_invalid = n;
    for (int k = 0; k < n; ++k) {
      if (!problem_.IsValid(pieces[k + 1])) {
        first_invalid = k;
        break;
      }
    }
    if (first_invalid < n && last_valid == nullptr) {
      ++invalid_;
      return false;
    }
    for (int k = 0; k < n; ++k) {
      double s = 0.0;  // how far along piece k the motion is known valid
      bool ok = k != first_invalid;
      if (ok) {
        const MotionCheck m = problem_.CheckMotion(pieces[k], pieces[k + 1]);
        ok = m.valid;
        s = m.s;
      }
      if (!ok) {
        if (last_valid != nullptr) SetLastValid(pieces, k, s, n + (reached ? 0 : 1), last_valid);
        ++invalid_;
        return false;
      }
    }
    if (!reached) {
      if (last_valid != nullptr) SetLastValid(pieces, n, 0.0, n + 1, last_valid);
      ++invalid_;
      return false;
    }
    ++valid_;
    return true;
  }

  // The last valid state before the failure at fraction s of piece k (of `count` pieces).
  void SetLastValid(const std::vector<Configuration>& pieces, int k, double s, int count,
                    std::pair<ob::State*, double>* last_valid) const {
    Configuration x = pieces[static_cast<std::size_t>(k)];
    if (manifold_ == nullptr && k + 1 < static_cast<int>(pieces.size()) && s > 0.0) {
      // Up to the failure the straight motion was proven (conservative advancement from its
      // start); step back a little from it and make sure.
      const Configuration& b = pieces[static_cast<std::size_t>(k) + 1];
      const Configuration y = x + 0.999 * s * (b - x);
      if (problem_.IsValid(y)) {
        x = y;
      } else {
        s = 0.0;
      }
    } else {
      s = 0.0;
    }
    last_valid->second = (k + 0.999 * s) / std::max(count, 1);
    if (last_valid->first != nullptr) access_.Set(x, last_valid->first);
  }

  const PlanningProblem& problem_;
  StateAccess access_;
  const ob::ConstrainedStateSpace* manifold_;
};

// The OMPL side of a problem: the space, its information, the start and the goal states.
struct OmplProblem {
  std::shared_ptr<ob::ProjectedStateSpace> manifold;  // with the stage, else null
  ob::SpaceInformationPtr si;
  std::unique_ptr<StateAccess> access;
  std::shared_ptr<ob::GoalStates> goal;
  std::vector<Configuration> goals;
};

// Bounds of the search (see PlanPath's documentation): the problem's limits, d3 from
// min(0, start, goals), θ4 within π of the start's and the goals' roll.
void SearchBounds(const PlanningProblem& problem, const std::vector<Configuration>& goals,
                  Eigen::VectorXd* lower, Eigen::VectorXd* upper) {
  const DofLimits& l = problem.limits();
  *lower = l.lower;
  *upper = l.upper;
  double d3 = std::min(0.0, problem.start()[kD3]);
  double roll_lo = problem.start()[kTheta4], roll_hi = roll_lo;
  for (const Configuration& g : goals) {
    d3 = std::min(d3, g[kD3]);
    roll_lo = std::min(roll_lo, g[kTheta4]);
    roll_hi = std::max(roll_hi, g[kTheta4]);
  }
  (*lower)[kD3] = std::max(l.lower[kD3], d3);
  (*lower)[kTheta4] = std::max(l.lower[kTheta4], roll_lo - M_PI);
  (*upper)[kTheta4] = std::min(l.upper[kTheta4], roll_hi + M_PI);
}

std::unique_ptr<OmplProblem> MakeOmplProblem(const PlanningProblem& problem,
                                             const std::vector<Configuration>& goals,
                                             double check_resolution) {
  auto out = std::make_unique<OmplProblem>();
  const Coordinates coordinates(problem);
  const int n = problem.dofs();
  auto joints = std::make_shared<ob::RealVectorStateSpace>(static_cast<unsigned int>(n));
  Eigen::VectorXd lower, upper;
  SearchBounds(problem, goals, &lower, &upper);
  const Eigen::VectorXd lo = coordinates.ToOmpl(lower), hi = coordinates.ToOmpl(upper);
  ob::RealVectorBounds bounds(static_cast<unsigned int>(n));
  for (int i = 0; i < n; ++i) {
    bounds.setLow(static_cast<unsigned int>(i), lo[i]);
    bounds.setHigh(static_cast<unsigned int>(i), hi[i]);
    // Named for what OMPL's coordinate is: the DOF in seconds of travel at its speed limit.
    const std::string file = PlanningProblem::DofFileName(i);
    joints->setDimensionName(static_cast<unsigned int>(i), file.substr(0, file.rfind('_')) + "_s");
  }
  joints->setBounds(bounds);

  ob::StateSpacePtr space = joints;
  if (problem.stage_dofs()) {
    auto constraint =
        std::make_shared<RcmConstraint>(problem, coordinates, ConstraintTolerance(problem));
    out->manifold = std::make_shared<ob::ProjectedStateSpace>(joints, constraint);
    out->manifold->setDelta(kManifoldDelta);
    space = out->manifold;
    out->si = std::make_shared<ob::ConstrainedSpaceInformation>(space);
  } else {
    out->si = std::make_shared<ob::SpaceInformation>(space);
  }
  out->access = std::make_unique<StateAccess>(space.get(), coordinates);

  auto projection = std::make_shared<TipProjection>(space.get(), problem, *out->access);
  // Set by us, so that the space's setup keeps this projection as its default.
  projection->setCellSizes(std::vector<double>(3, kTipCell));
  ob::RealVectorBounds tip_bounds(3);
  for (unsigned int k = 0; k < 3; ++k) {
    tip_bounds.setLow(k, problem.p_M_incision()[k] - 0.04);
    tip_bounds.setHigh(k, problem.p_M_incision()[k] + 0.04);
  }
  projection->setBounds(tip_bounds);
  space->registerDefaultProjection(projection);

  out->si->setStateValidityChecker(
      std::make_shared<ValidityChecker>(out->si.get(), problem, *out->access));
  out->si->setMotionValidator(
      std::make_shared<MotionValidator>(out->si.get(), problem, *out->access, out->manifold.get()));
  out->si->setStateValidityCheckingResolution(check_resolution);
  out->si->setup();

  out->goals = goals;
  out->goal = std::make_shared<ob::GoalStates>(out->si);
  ob::State* state = out->si->allocState();
  for (const Configuration& g : goals) {
    out->access->Set(g, state);
    out->goal->addState(state);
  }
  out->si->freeState(state);
  return out;
}

void AddStart(const OmplProblem& p, const Configuration& start, ob::ProblemDefinition* pdef) {
  ob::State* state = p.si->allocState();
  p.access->Set(start, state);
  pdef->addStartState(state);
  p.si->freeState(state);
}

// What is wrong with x, for messages: "clearance (iris, 12.3 um inside its margin)".
std::string DescribeViolation(const PlanningProblem& problem, const Configuration& x) {
  Tissue label = Tissue::kUnknown;
  int joint = -1;
  const PlanningProblem::Violation v = problem.Check(x, &label, &joint);
  const std::string_view what = ToString(v);
  switch (v) {
    case PlanningProblem::Violation::kJointLimit:
      return fmt::format("{} ({} = {:.4g}, limits [{:.4g}, {:.4g}])", what,
                         PlanningProblem::DofFileName(joint),
                         PlanningProblem::DofToFileUnits(joint, x[joint]),
                         PlanningProblem::DofToFileUnits(joint, problem.limits().lower[joint]),
                         PlanningProblem::DofToFileUnits(joint, problem.limits().upper[joint]));
    case PlanningProblem::Violation::kRcm:
      return fmt::format("{} (RCM error {:.2f} um > bound {:.2f} um)", what,
                         problem.RcmError(x) * 1e6, problem.rcm_bound() * 1e6);
    case PlanningProblem::Violation::kClearance:
      return fmt::format("{} ({}, margin distance {:.1f} um)", what, ToString(label),
                         problem.MarginDistance(x) * 1e6);
    case PlanningProblem::Violation::kNone:
    case PlanningProblem::Violation::kNotFinite:
      break;
  }
  return std::string(what);
}

std::string FormatMm(const Eigen::Vector3d& p) {
  return fmt::format("({:.3f}, {:.3f}, {:.3f}) mm", 1e3 * p.x(), 1e3 * p.y(), 1e3 * p.z());
}

// Every edge of a path must pass PlanningProblem::CheckMotion, whose conservative advancement
// fails at once where the checker's certified lower bound of the clearance is below its
// tolerance, however large the clearance Check measures (the bound can be far below it). A
// configuration where even the motion of length zero fails can be neither left nor reached:
// "" when it can, else why not.
std::string Unleavable(const PlanningProblem& problem, const Configuration& x) {
  const MotionCheck m = problem.CheckMotion(x, x);
  if (m.valid) return {};
  return fmt::format(
      "the continuous motion check cannot move from it (certified clearance bound {:.1f} um to "
      "{} below its tolerance, though Check passes with margin distance {:.1f} um)",
      m.margin_distance * 1e6, ToString(m.label), problem.MarginDistance(x) * 1e6);
}

// IK solutions putting the tip on the goal at the start's stage and the goal's roll (else the
// start's), both θ2 branches, unfiltered (PlanningProblem::GoalConfigurations' search without its
// validity filter). `nearest` receives the smallest tip error of any attempt.
std::vector<Configuration> ReachingConfigurations(const PlanningProblem& problem, double* nearest) {
  const JointVector q0 = problem.Joints(problem.start());
  const double roll = problem.goal().theta4.value_or(q0[kTheta4]);
  const Eigen::Vector3d stage = problem.Stage(problem.start());
  std::vector<Configuration> reached;
  *nearest = std::numeric_limits<double>::infinity();
  const auto add = [&](const std::optional<JointVector>& seed) {
    const IkResult ik =
        problem.arm().InverseKinematicsInM(problem.goal().p_M_tip, roll, stage, seed);
    *nearest = std::min(*nearest, ik.error);
    if (!Reached(ik.status)) return;
    Configuration x = problem.start();
    x.head<kArmDofs>() = ik.q;
    for (const Configuration& y : reached) {
      if ((y - x).norm() < 1e-6) return;
    }
    reached.push_back(x);
  };
  add(std::nullopt);
  add(q0);
  for (std::size_t k = 0, n = reached.size(); k < n; ++k) {
    JointVector mirror = problem.Joints(reached[k]);
    mirror[kTheta2] = -mirror[kTheta2];
    add(mirror);
  }
  return reached;
}

// With the stage planned: x (tip on the goal at the start's stage) brought towards the RCM by
// moving the stage and the arm in turn — the stage onto the incision with the joints held
// (Recentred), then the arm back onto the goal at that stage (IK seeded from x's joints) —
// until the RCM error is far below its bound or the stage is at its limits. Each half keeps the
// arm on x's branch; OntoRcm's joint-and-stage steps alone need not: with the tip near the RCM
// a turn of θ1 barely moves either, and the minimum-norm steps can take it half a turn, out of
// its limits.
Configuration Alternated(const PlanningProblem& problem, Configuration x) {
  const double roll = x[kTheta4];
  for (int round = 0; round < 6 && problem.RcmError(x) > 1e-3 * problem.rcm_bound(); ++round) {
    x = Recentred(problem, x);
    const IkResult ik = problem.arm().InverseKinematicsInM(problem.goal().p_M_tip, roll,
                                                           problem.Stage(x), problem.Joints(x));
    if (!Reached(ik.status)) break;
    x.head<kArmDofs>() = ik.q;
  }
  return x;
}

// With the stage planned: x (tip on the goal at the start's stage) moved onto the RCM, the tip
// held on the goal. Gauss–Newton on [p_tip − goal; Eᵀ r] (5 equations) over θ1, θ2, d3 and the
// stage (θ4 held at the goal's roll), minimum-norm steps in OMPL's coordinates (the quickest
// compensation to first order). nullopt when it does not converge.
std::optional<Configuration> OntoRcm(const PlanningProblem& problem, const Coordinates& c,
                                     Configuration x) {
  const Eigen::Matrix<double, 3, 2> E = RcmBasis(problem);
  const double tip_tolerance = 0.01 * problem.goal().tolerance;
  const double rcm_tolerance = ConstraintTolerance(problem);
  constexpr int kFree[] = {kTheta1, kTheta2, kD3, kArmDofs, kArmDofs + 1, kArmDofs + 2};
  for (int iteration = 0; iteration < 30; ++iteration) {
    Eigen::Matrix<double, 3, Eigen::Dynamic> Jr;
    const Eigen::Vector3d r = problem.RcmResidual(x, &Jr);
    const Eigen::Vector3d e = problem.ToolPose(x).translation() - problem.goal().p_M_tip;
    if (e.norm() <= tip_tolerance && (E.transpose() * r).norm() <= rcm_tolerance) return x;
    const Eigen::Matrix<double, 3, Eigen::Dynamic> Jp = problem.TipJacobian(x);
    Eigen::Matrix<double, 5, 6> J;
    for (int k = 0; k < 6; ++k) {
      const int i = kFree[k];
      J.block<3, 1>(0, k) = Jp.col(i) * c.speed()[i];
      J.block<2, 1>(3, k) = E.transpose() * Jr.col(i) * c.speed()[i];
    }
    Eigen::Matrix<double, 5, 1> f;
    f << e, E.transpose() * r;
    const Eigen::Matrix<double, 6, 1> dy = J.completeOrthogonalDecomposition().solve(f);
    for (int k = 0; k < 6; ++k) x[kFree[k]] -= dy[k] * c.speed()[kFree[k]];
    if (!x.allFinite()) return std::nullopt;
  }
  return std::nullopt;
}

// The goal configurations to plan to, or the status and message saying why there are none.
struct Goals {
  std::vector<Configuration> configurations;
  PlanStatus status = PlanStatus::kSolved;
  std::string message;
};

Goals FindGoals(const PlanningProblem& problem) {
  Goals out;
  double nearest = 0.0;
  const std::vector<Configuration> reached = ReachingConfigurations(problem, &nearest);
  std::vector<Configuration> candidates;
  if (problem.stage_dofs()) {
    const Coordinates c(problem);
    for (const Configuration& x : reached) {
      const std::optional<Configuration> y = OntoRcm(problem, c, Alternated(problem, x));
      if (y && problem.IsValid(*y) && problem.SatisfiesGoal(*y) &&
          Unleavable(problem, *y).empty()) {
        out.configurations.push_back(*y);
      }
      candidates.push_back(y.value_or(x));
    }
    std::sort(out.configurations.begin(), out.configurations.end(),
              [&](const Configuration& a, const Configuration& b) {
                return c.ToOmpl(a - problem.start()).norm() < c.ToOmpl(b - problem.start()).norm();
              });
  } else {
    for (Configuration& x : problem.GoalConfigurations()) {
      if (Unleavable(problem, x).empty()) out.configurations.push_back(std::move(x));
    }
    candidates = reached;
  }
  if (!out.configurations.empty()) return out;
  if (reached.empty()) {
    out.status = PlanStatus::kGoalUnreachable;
    out.message = fmt::format(
        "goal unreachable: no configuration within the joint limits puts the tip on {} (the "
        "nearest tip is {:.3f} mm from it)",
        FormatMm(problem.goal().p_M_tip), nearest * 1e3);
    return out;
  }
  out.status = PlanStatus::kGoalInvalid;
  std::vector<std::string> why;
  for (const Configuration& x : candidates) {
    if (!problem.IsValid(x)) {
      why.push_back(DescribeViolation(problem, x));
    } else if (problem.stage_dofs() && !problem.SatisfiesGoal(x)) {
      why.push_back("the stage cannot restore the RCM with the tip on the goal");
    } else {
      const std::string stuck = Unleavable(problem, x);
      why.push_back(stuck.empty() ? std::string("the stage cannot restore the RCM") : stuck);
    }
  }
  out.message = fmt::format(
      "goal invalid: each of the {} configuration(s) putting the tip on {} breaks the safety "
      "contract: {}",
      candidates.size(), FormatMm(problem.goal().p_M_tip), fmt::join(why, "; "));
  return out;
}

// The configurations along `path`, each edge one straight piece (on the manifold: the chords of
// its traversal), start exactly the problem's and the end exactly a goal configuration.
std::vector<Configuration> Waypoints(const OmplProblem& p, const og::PathGeometric& path,
                                     const Configuration& start) {
  std::vector<Configuration> out;
  const std::size_t n = path.getStateCount();
  for (std::size_t k = 0; k + 1 < n; ++k) {
    bool reached = true;
    std::vector<Configuration> pieces =
        Pieces(p.manifold.get(), *p.access, path.getState(k), path.getState(k + 1), &reached);
    // A traversal that fails here failed in the planner's check too: the re-check below then
    // fails on the jump to the next vertex.
    if (!reached) pieces.push_back(p.access->Get(path.getState(k + 1)));
    for (std::size_t i = out.empty() ? 0 : 1; i < pieces.size(); ++i) {
      out.push_back(std::move(pieces[i]));
    }
  }
  if (out.empty() && n > 0) out.push_back(p.access->Get(path.getState(0)));
  if (!out.empty()) {
    out.front() = start;
    for (const Configuration& g : p.goals) {
      if ((g - out.back()).norm() < 1e-9) out.back() = g;
    }
  }
  return out;
}

// "" when every waypoint passes Check and every edge CheckMotion; else what failed.
std::string Recheck(const PlanningProblem& problem, const std::vector<Configuration>& w) {
  for (std::size_t k = 0; k < w.size(); ++k) {
    if (!problem.IsValid(w[k])) {
      return fmt::format("waypoint {}: {}", k, DescribeViolation(problem, w[k]));
    }
    if (k + 1 < w.size()) {
      const MotionCheck m = problem.CheckMotion(w[k], w[k + 1]);
      if (!m.valid) {
        return fmt::format("edge {} → {}: fails at {:.3f} of it ({})", k, k + 1, m.s,
                           ToString(m.label));
      }
    }
  }
  return {};
}

// Reduced vertices, shortcuts (joint space only: OMPL's shortcuts need a metric space), a closer
// goal, collapsed vertices, in rounds until nothing changes or the budget is spent (each step
// starts only within the budget, the first always). No B-spline smoothing: the trajectory optimizer
// smooths, and starts best from few corners. Deterministic for a seed as long as the budget is not
// what stops it.
void Simplify(const OmplProblem& p, double budget, og::PathGeometric* path) {
  if (!(budget > 0.0)) return;
  og::PathSimplifier simplifier(p.si, p.goal);
  const ob::PlannerTerminationCondition ptc = ob::timedPlannerTerminationCondition(budget);
  const bool metric = p.manifold == nullptr;
  bool first = true;
  // Each step runs when the budget is not spent yet (the very first always).
  const auto more = [&] {
    const bool go = first || !ptc();
    first = false;
    return go;
  };
  for (int round = 0; round < 8; ++round) {
    bool changed = false;
    if (more()) changed = simplifier.reduceVertices(*path) || changed;
    if (metric && more()) changed = simplifier.shortcutPath(*path) || changed;
    if (metric && more()) changed = simplifier.findBetterGoal(*path, ptc) || changed;
    if (more()) changed = simplifier.collapseCloseVertices(*path) || changed;
    if (!changed || ptc()) break;
  }
}

void CheckOptions(const PathPlannerOptions& o) {
  if (!(o.time_budget > 0.0) || !std::isfinite(o.time_budget)) {
    throw std::invalid_argument(
        fmt::format("path planner: time_budget {} s must be > 0", o.time_budget));
  }
  if (!(o.simplify_budget >= 0.0) || !std::isfinite(o.simplify_budget)) {
    throw std::invalid_argument(
        fmt::format("path planner: simplify_budget {} s must be >= 0", o.simplify_budget));
  }
  if (!(o.range >= 0.0) || !std::isfinite(o.range)) {
    throw std::invalid_argument(fmt::format("path planner: range {} must be >= 0", o.range));
  }
  if (!(o.check_resolution > 0.0 && o.check_resolution <= 1.0)) {
    throw std::invalid_argument(
        fmt::format("path planner: check_resolution {} must be in (0, 1]", o.check_resolution));
  }
}

std::string StartViolation(const PlanningProblem& problem) {
  if (!problem.IsValid(problem.start())) {
    return "invalid start: " + DescribeViolation(problem, problem.start());
  }
  if (const std::string stuck = Unleavable(problem, problem.start()); !stuck.empty()) {
    return "invalid start: " + stuck;
  }
  return {};
}

}  // namespace

std::string_view ToString(PlanStatus status) {
  switch (status) {
    case PlanStatus::kSolved:
      return "solved";
    case PlanStatus::kInvalidStart:
      return "invalid_start";
    case PlanStatus::kGoalUnreachable:
      return "goal_unreachable";
    case PlanStatus::kGoalInvalid:
      return "goal_invalid";
    case PlanStatus::kTimeout:
      return "timeout";
    case PlanStatus::kUnknownPlanner:
      return "unknown_planner";
    case PlanStatus::kOptimizerFailed:
      return "optimizer_failed";
    case PlanStatus::kValidationFailed:
      return "validation_failed";
  }
  return "timeout";
}

const std::vector<std::string>& PlannerNames() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> v;
    for (const PlannerEntry& e : kPlanners) v.emplace_back(e.name);
    return v;
  }();
  return names;
}

PathResult PlanPath(const PlanningProblem& problem, const PathPlannerOptions& options) {
  CheckOptions(options);
  PathResult result;
  result.planner = options.planner;
  const PlannerFactory make = FindPlanner(options.planner);
  if (make == nullptr) {
    result.status = PlanStatus::kUnknownPlanner;
    result.message = UnknownPlannerMessage(options.planner);
    return result;
  }
  if (std::string why = StartViolation(problem); !why.empty()) {
    result.status = PlanStatus::kInvalidStart;
    result.message = std::move(why);
    return result;
  }
  if (problem.SatisfiesGoal(problem.start())) {
    result.status = PlanStatus::kSolved;
    result.waypoints = {problem.start()};
    return result;
  }
  Goals goals = FindGoals(problem);
  if (goals.configurations.empty()) {
    result.status = goals.status;
    result.message = std::move(goals.message);
    return result;
  }

  // The straight motion first: when it keeps the contract to a goal configuration, no search
  // can do better than that one edge.
  for (const Configuration& g : goals.configurations) {
    if (!options.straight_first) break;
    const Clock::time_point t_direct = Clock::now();
    if (problem.CheckMotion(problem.start(), g).valid) {
      result.plan_time = Seconds(t_direct);
      result.status = PlanStatus::kSolved;
      result.waypoints = {problem.start(), g};
      return result;
    }
  }

  OmplSession session(options.seed);
  try {
    const std::unique_ptr<OmplProblem> p =
        MakeOmplProblem(problem, goals.configurations, options.check_resolution);
    auto pdef = std::make_shared<ob::ProblemDefinition>(p->si);
    AddStart(*p, problem.start(), pdef.get());
    pdef->setGoal(p->goal);
    const ob::PlannerPtr planner = make(p->si);
    planner->setProblemDefinition(pdef);
    if (options.range > 0.0 && planner->params().hasParam("range")) {
      planner->params().setParam("range",
                                 fmt::format("{:.17g}", options.range * p->si->getMaximumExtent()));
    }
    planner->setup();

    const Clock::time_point t_plan = Clock::now();
    const ob::PlannerStatus status = planner->solve(options.time_budget);
    result.plan_time = Seconds(t_plan);
    if (status != ob::PlannerStatus::EXACT_SOLUTION || !pdef->hasExactSolution()) {
      result.status = PlanStatus::kTimeout;
      result.message = fmt::format("no path within {} s by {} ({}){}", options.time_budget,
                                   options.planner, status.asString(), session.Said());
      return result;
    }
    const og::PathGeometric raw = *pdef->getSolutionPath()->as<og::PathGeometric>();

    const Clock::time_point t_simplify = Clock::now();
    og::PathGeometric simplified = raw;
    Simplify(*p, options.simplify_budget, &simplified);
    result.waypoints = Waypoints(*p, simplified, problem.start());
    std::string failed = Recheck(problem, result.waypoints);
    if (!failed.empty()) {
      // The simplified path broke the contract somewhere the planner's checks did not look:
      // fall back to the planner's own path.
      result.waypoints = Waypoints(*p, raw, problem.start());
      const std::string raw_failed = Recheck(problem, result.waypoints);
      if (!raw_failed.empty()) {
        result.status = PlanStatus::kValidationFailed;
        result.message = fmt::format("the planner's path fails the continuous re-check: {}{}",
                                     raw_failed, session.Said());
        result.waypoints.clear();
        result.simplify_time = Seconds(t_simplify);
        return result;
      }
    }
    result.simplify_time = Seconds(t_simplify);
    result.status = PlanStatus::kSolved;
    return result;
  } catch (const ompl::Exception& e) {
    result.status = PlanStatus::kTimeout;
    result.message =
        fmt::format("{} could not plan: {}{}", options.planner, e.what(), session.Said());
    result.waypoints.clear();
    return result;
  }
}

void WriteOmplBenchmark(const PlanningProblem& problem, const PlannerBenchmarkOptions& options,
                        const std::filesystem::path& log_file) {
  if (options.planners.empty()) {
    throw std::invalid_argument("planner benchmark: no planners given");
  }
  std::vector<PlannerFactory> makers;
  for (const std::string& name : options.planners) {
    const PlannerFactory make = FindPlanner(name);
    if (make == nullptr) {
      throw std::invalid_argument("planner benchmark: " + UnknownPlannerMessage(name));
    }
    makers.push_back(make);
  }
  if (options.runs < 1) {
    throw std::invalid_argument(
        fmt::format("planner benchmark: runs {} must be >= 1", options.runs));
  }
  if (!(options.time_budget > 0.0) || !std::isfinite(options.time_budget)) {
    throw std::invalid_argument(
        fmt::format("planner benchmark: time_budget {} s must be > 0", options.time_budget));
  }
  if (std::string why = StartViolation(problem); !why.empty()) {
    throw std::invalid_argument("planner benchmark: " + why);
  }
  const Goals goals = FindGoals(problem);
  if (goals.configurations.empty()) {
    throw std::invalid_argument("planner benchmark: " + goals.message);
  }

  OmplSession session(std::nullopt);
  const std::unique_ptr<OmplProblem> p =
      MakeOmplProblem(problem, goals.configurations, PathPlannerOptions{}.check_resolution);
  og::SimpleSetup setup(p->si);
  AddStart(*p, problem.start(), setup.getProblemDefinition().get());
  setup.setGoal(p->goal);
  ompl::tools::Benchmark benchmark(setup,
                                   options.experiment.empty() ? "sclera" : options.experiment);
  for (const PlannerFactory make : makers) {
    benchmark.addPlannerAllocator(
        [make](const ob::SpaceInformationPtr& si) -> ob::PlannerPtr { return make(si); });
  }
  // No console files (their names hold spaces and colons, in the working directory), no
  // progress bar on stdout.
  const ompl::tools::Benchmark::Request request(
      options.time_budget, /*maxMem=*/4096.0, static_cast<unsigned int>(options.runs),
      /*timeBetweenUpdates=*/0.05, /*displayProgress=*/false, /*saveConsoleOutput=*/false,
      /*simplify=*/true);
  benchmark.benchmark(request);
  if (!benchmark.saveResultsToFile(log_file.string().c_str())) {
    throw std::runtime_error(fmt::format("planner benchmark: cannot write the log {}{}",
                                         log_file.string(), session.Said()));
  }
}

}  // namespace sclera
