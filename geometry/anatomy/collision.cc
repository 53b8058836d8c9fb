#include "geometry/anatomy/collision.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <fcl/geometry/octree/octree.h>
#include <fcl/geometry/shape/capsule.h>
#include <fcl/narrowphase/collision.h>
#include <octomap/OcTree.h>

namespace sclera {

namespace {

// The step bound of every search along a line (see Coarse): √3. The model's distances are true
// distances (1-Lipschitz), but one asked only to decide validity may overstate by a tenth of its
// excess over the margin (HeightSlab's tolerance); from a value v, steps of v / √3 still land
// where the true value is at least v (1/1.1 − 1/√3) > 0.
constexpr double kLipschitz = 1.7320508075688772;
constexpr double kInf = std::numeric_limits<double>::infinity();

fcl::Transform3d ToFcl(const RigidTransform& X) {
  fcl::Transform3d t = fcl::Transform3d::Identity();
  t.linear() = X.rotation();
  t.translation() = X.translation();
  return t;
}

// Pose of an FCL capsule (centred, along its z) spanning the segment a–b.
fcl::Transform3d SegmentPose(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  fcl::Transform3d t = fcl::Transform3d::Identity();
  const Eigen::Vector3d d = b - a;
  const double length = d.norm();
  const Eigen::Vector3d z = length > 0.0 ? Eigen::Vector3d(d / length) : Eigen::Vector3d::UnitZ();
  t.linear() = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), z).toRotationMatrix();
  t.translation() = 0.5 * (a + b);
  return t;
}
}  // namespace

struct ToolCollisionChecker::Fcl {
  std::shared_ptr<fcl::OcTreed> tree;
};

ToolCollisionChecker::ToolCollisionChecker(const AnatomyModel& model, const ToolDescription& tool,
                                           std::optional<IncisionPort> port, TissueSet obstacles)
    : model_(model),
      tool_(tool),
      port_(port),
      obstacles_(obstacles),
      fcl_(std::make_unique<Fcl>()) {
  if (port_ && !(port_->radius >= 0.0 && std::isfinite(port_->radius))) {
    throw std::invalid_argument("incision port: the radius must be finite and ≥ 0");
  }
  for (std::size_t k = 0; k < tool_.parts.size(); ++k) {
    const ToolPrimitive& part = tool_.parts[k];
    const std::array<Eigen::Vector3d, 2> seg = part.AxisSegment();
    Capsule c;
    c.a_T = seg[0];
    c.b_T = seg[1];
    c.radius = part.BoundingRadius();
    c.part = static_cast<int>(k);
    c.on_axis = seg[0].head<2>().norm() < 1e-9 && seg[1].head<2>().norm() < 1e-9 &&
                part.shape != PrimitiveShape::kSphere;
    capsules_.push_back(c);
  }
  if (model_.octree()) fcl_->tree = std::make_shared<fcl::OcTreed>(model_.octree());
}

ToolCollisionChecker::~ToolCollisionChecker() = default;

int ToolCollisionChecker::Pieces(const Capsule& c, const RigidTransform& X_MT,
                                 Eigen::Vector3d (*ends)[2]) const {
  const Eigen::Vector3d a = X_MT * c.a_T, b = X_MT * c.b_T;
  if (!port_ || !c.on_axis) {
    ends[0][0] = a;
    ends[0][1] = b;
    return 1;
  }
  // The part of the capsule that reaches into the port's ball: where its axis comes within
  // r_port + r of the incision point, |a + t(b − a) − c|² ≤ (r_port + r)².
  const Eigen::Vector3d d = b - a, w = a - port_->p_M;
  const double reach = port_->radius + c.radius;
  const double A = d.squaredNorm(), B = 2.0 * d.dot(w), C = w.squaredNorm() - reach * reach;
  const double disc = B * B - 4.0 * A * C;
  if (A <= 0.0 || disc <= 0.0) {
    ends[0][0] = a;
    ends[0][1] = b;
    return 1;
  }
  const double s = std::sqrt(disc);
  double t0 = (-B - s) / (2.0 * A), t1 = (-B + s) / (2.0 * A);
  if (port_->exempt_outside) {
    // Everything proximal of the ball along the axis is outside the eye.
    if (c.a_T.z() <= c.b_T.z()) {
      t0 = -std::numeric_limits<double>::infinity();
    } else {
      t1 = std::numeric_limits<double>::infinity();
    }
  }
  t0 = std::max(0.0, t0);
  t1 = std::min(1.0, t1);
  if (t0 >= t1) {
    ends[0][0] = a;
    ends[0][1] = b;
    return 1;
  }
  int n = 0;
  if (t0 > 0.0) {
    ends[n][0] = a;
    ends[n][1] = a + t0 * d;
    ++n;
  }
  if (t1 < 1.0) {
    ends[n][0] = a + t1 * d;
    ends[n][1] = b;
    ++n;
  }
  return n;
}

double ToolCollisionChecker::Value(const SegmentSearch& s, double arc, TissueSet labels,
                                   bool with_margin, Tissue* label,
                                   Eigen::Vector3d* gradient) const {
  const Eigen::Vector3d p = s.a + arc * s.dir;
  if (with_margin) return model_.MarginDistance(p, labels, label, gradient) - s.radius;
  // Exact where it may be the least so far; above it, within a tenth of the excess.
  const LabelDistance d = model_.SignedDistance(
      s.only, p, std::isfinite(s.value) ? std::max(s.value + s.radius, 0.0) : -1.0);
  if (label != nullptr) *label = s.only;
  if (gradient != nullptr) *gradient = d.gradient_M;
  return d.distance - s.radius;
}

double ToolCollisionChecker::IntervalBound(const SegmentSearch& s, double a0, double v0, double a1,
                                           double v1, TissueSet labels, bool with_margin) const {
  // Bisection until each piece's bound is above a quarter of the least value seen (or within
  // 1 µm of it): a long step the minimum search took where the tool is far from tissue then
  // leaves no bound far below anything there. (Near the least value its steps already give
  // about that.)
  struct Interval {
    double a0, v0, a1, v1;
  };
  Interval stack[48];
  int top = 0;
  stack[top++] = {a0, v0, a1, v1};
  double bound = kInf;
  while (top > 0) {
    const Interval iv = stack[--top];
    const double b = 0.5 * (iv.v0 + iv.v1 - kLipschitz * (iv.a1 - iv.a0));
    const double least = std::min({s.value, iv.v0, iv.v1});
    if (b >= least - std::max(0.75 * std::abs(least), 1e-6) || top + 2 > 48 ||
        iv.a1 - iv.a0 < 1e-7) {
      bound = std::min(bound, b);
      continue;
    }
    const double am = 0.5 * (iv.a0 + iv.a1);
    const double vm = Value(s, am, labels, with_margin, nullptr, nullptr);
    if (!std::isfinite(vm)) {
      bound = std::min(bound, b);
      continue;
    }
    stack[top++] = {iv.a0, iv.v0, am, vm};
    stack[top++] = {am, vm, iv.a1, iv.v1};
  }
  return bound;
}

ToolCollisionChecker::SegmentSearch ToolCollisionChecker::Coarse(const Eigen::Vector3d& a,
                                                                 const Eigen::Vector3d& b,
                                                                 double radius, TissueSet labels,
                                                                 bool with_margin, double stop,
                                                                 bool certify) const {
  SegmentSearch s;
  s.a = a;
  s.length = (b - a).norm();
  s.dir = s.length > 0.0 ? Eigen::Vector3d((b - a) / s.length) : Eigen::Vector3d::Zero();
  s.radius = radius;
  if (!with_margin) {
    for (Tissue x : kAllTissues) {
      if (labels.contains(x)) s.only = x;
    }
  }
  // The margin distance along the segment is 1-Lipschitz, found within a tolerance; steps are
  // bounded with L = √3 (kLipschitz: room for the tolerance). From a sample of value v nothing
  // within arc length h is below v − L h (for a value overstated within the tolerance, nothing
  // there is below zero when that is positive). For validity (a finite `stop`) that is sphere
  // tracing: steps of (v − stop) / L. For the minimum, steps of (v − best) / L + max(|v| / 4, 1
  // µm): long where the value is far above the best so far, short near it. The certified lower
  // bound comes from consecutive samples: between arcs a0 < a1 with values v0, v1, an L-Lipschitz
  // function stays above (v0 + v1 − L (a1 − a0)) / 2.
  constexpr double kMinStep = 0.25e-6, kMinSample = 1e-6;
  const bool validity = stop > -kInf;
  double arc = 0.0, previous_arc = 0.0, previous = kInf;
  Tissue previous_label = Tissue::kUnknown;
  for (int guard = 0; guard < 1000000; ++guard) {
    Tissue t = Tissue::kUnknown;
    const double v = Value(s, arc, labels, with_margin, &t, nullptr);
    if (v < s.value) {
      s.value = v;
      s.arc = arc;
      s.label = t;
    }
    if (v < s.lower_bound) {
      s.lower_bound = v;
      s.bound_label = t;
    }
    if (std::isfinite(previous) && std::isfinite(v)) {
      const double b = certify
                           ? IntervalBound(s, previous_arc, previous, arc, v, labels, with_margin)
                           : 0.5 * (previous + v - kLipschitz * (arc - previous_arc));
      if (b < s.lower_bound) {
        s.lower_bound = b;
        s.bound_label = previous < v ? previous_label : t;
      }
    }
    if (!std::isfinite(v) || s.value < stop || arc >= s.length) break;
    const double step =
        std::min(s.length - arc, validity ? std::max((v - stop) / kLipschitz, kMinStep)
                                          : std::max(v - s.value, 0.0) / kLipschitz +
                                                std::max(0.25 * std::abs(v), kMinSample));
    if (arc == s.arc) s.bracket = step;
    previous = v;
    previous_arc = arc;
    previous_label = t;
    arc += step;
  }
  s.bracket = std::max(s.bracket, kMinSample);
  return s;
}

void ToolCollisionChecker::Refine(SegmentSearch* s, TissueSet labels, bool with_margin,
                                  Eigen::Vector3d* point, Eigen::Vector3d* gradient) const {
  Eigen::Vector3d g = Eigen::Vector3d::Zero();
  if (std::isfinite(s->value) && s->length > 0.0) {
    (void)Value(*s, s->arc, labels, with_margin, nullptr, &g);
    const double slope = g.dot(s->dir);
    const bool at_end = (s->arc <= 0.0 && slope >= 0.0) || (s->arc >= s->length && slope <= 0.0);
    if (!at_end) {
      double lo = std::max(0.0, s->arc - s->bracket), hi = std::min(s->length, s->arc + s->bracket);
      constexpr double kPhi = 0.6180339887498949;
      double x1 = hi - kPhi * (hi - lo), x2 = lo + kPhi * (hi - lo);
      double f1 = Value(*s, x1, labels, with_margin, nullptr, nullptr);
      double f2 = Value(*s, x2, labels, with_margin, nullptr, nullptr);
      for (int it = 0; it < 12 && hi - lo > 0.1e-6; ++it) {
        if (f1 < f2) {
          hi = x2;
          x2 = x1;
          f2 = f1;
          x1 = hi - kPhi * (hi - lo);
          f1 = Value(*s, x1, labels, with_margin, nullptr, nullptr);
        } else {
          lo = x1;
          x1 = x2;
          f1 = f2;
          x2 = lo + kPhi * (hi - lo);
          f2 = Value(*s, x2, labels, with_margin, nullptr, nullptr);
        }
      }
      const double best = std::min(f1, f2);
      if (best < s->value) {
        s->value = best;
        s->arc = f1 < f2 ? x1 : x2;
        s->value = Value(*s, s->arc, labels, with_margin, &s->label, &g);
      }
    }
  }
  if (point != nullptr) *point = s->a + s->arc * s->dir;
  if (gradient != nullptr) *gradient = g;
}

ToolCollisionChecker::SegmentSearch ToolCollisionChecker::Least(const RigidTransform& X_MT,
                                                                TissueSet labels, bool with_margin,
                                                                int* part, Eigen::Vector3d* point,
                                                                Eigen::Vector3d* gradient,
                                                                bool refine) const {
  SegmentSearch best;
  int best_part = -1;
  double lower_bound = kInf;
  Tissue bound_label = Tissue::kUnknown;
  Eigen::Vector3d ends[2][2];
  for (const Capsule& c : capsules_) {
    const int n = Pieces(c, X_MT, ends);
    for (int k = 0; k < n; ++k) {
      const SegmentSearch s =
          Coarse(ends[k][0], ends[k][1], c.radius, labels, with_margin, -kInf, !refine);
      if (s.lower_bound < lower_bound) {
        lower_bound = s.lower_bound;
        bound_label = s.bound_label;
      }
      if (s.value < best.value) {
        best = s;
        best_part = c.part;
      }
    }
  }
  if (refine) Refine(&best, labels, with_margin, point, gradient);
  if (lower_bound < best.value) {
    best.lower_bound = lower_bound;
    best.bound_label = bound_label;
  } else {
    best.lower_bound = best.value;
    best.bound_label = best.label;
  }
  if (part != nullptr) *part = best_part;
  return best;
}

double ToolCollisionChecker::MarginDistance(const RigidTransform& X_MT, Tissue* nearest) const {
  const SegmentSearch s = Least(X_MT, obstacles_, true, nullptr, nullptr, nullptr, true);
  if (nearest != nullptr) *nearest = s.label;
  return s.value;
}

double ToolCollisionChecker::MarginDistanceBound(const RigidTransform& X_MT) const {
  return Least(X_MT, obstacles_, true, nullptr, nullptr, nullptr, false).lower_bound;
}

double ToolCollisionChecker::MarginDistance(const RigidTransform& X_MT, Tissue* nearest,
                                            LabelClearance* least) const {
  int part = -1;
  Eigen::Vector3d point = Eigen::Vector3d::Zero(), gradient = Eigen::Vector3d::Zero();
  const SegmentSearch s = Least(X_MT, obstacles_, true, &part, &point, &gradient, true);
  if (nearest != nullptr) *nearest = s.label;
  if (least != nullptr) {
    *least = LabelClearance{};
    if (std::isfinite(s.value)) {
      least->clearance = s.value;
      least->tool_point_M = point;
      least->gradient_M = gradient;
      least->tissue_point_M = point - (s.value + model_.margin(s.label) + s.radius) * gradient;
      least->part = part;
    }
  }
  return s.value;
}

bool ToolCollisionChecker::IsValid(const RigidTransform& X_MT, Tissue* violated) const {
  Eigen::Vector3d ends[2][2];
  for (const Capsule& c : capsules_) {
    const int n = Pieces(c, X_MT, ends);
    for (int k = 0; k < n; ++k) {
      // Stop at the first point below the margin; otherwise march with steps of the clearance.
      const SegmentSearch s = Coarse(ends[k][0], ends[k][1], c.radius, obstacles_, true, 0.0);
      if (s.value < 0.0) {
        if (violated != nullptr) *violated = s.label;
        return false;
      }
    }
  }
  return true;
}

void ToolCollisionChecker::AreValid(std::span<const RigidTransform> poses,
                                    std::span<bool> valid) const {
  if (poses.size() != valid.size()) throw std::invalid_argument("AreValid: sizes differ");
  for (std::size_t k = 0; k < poses.size(); ++k) valid[k] = IsValid(poses[k]);
}

void ToolCollisionChecker::MarginDistances(std::span<const RigidTransform> poses,
                                           std::span<double> distance) const {
  if (poses.size() != distance.size()) throw std::invalid_argument("MarginDistances: sizes differ");
  for (std::size_t k = 0; k < poses.size(); ++k) distance[k] = MarginDistance(poses[k]);
}

LabelClearance ToolCollisionChecker::Clearance(const RigidTransform& X_MT, Tissue label) const {
  LabelClearance c;
  int part = -1;
  Eigen::Vector3d point, gradient;
  const SegmentSearch s = Least(X_MT, TissueSet{label}, false, &part, &point, &gradient, true);
  if (!std::isfinite(s.value)) return c;
  c.clearance = s.value;
  c.tool_point_M = point;
  c.gradient_M = gradient;
  c.tissue_point_M = point - (s.value + s.radius) * gradient;
  c.part = part;
  return c;
}

void ToolCollisionChecker::Clearance(const RigidTransform& X_MT,
                                     std::array<LabelClearance, kNumTissues>* out) const {
  for (Tissue label : kAllTissues) (*out)[static_cast<int>(label)] = Clearance(X_MT, label);
}

bool ToolCollisionChecker::InCollision(const RigidTransform& X_MT, Tissue* label) const {
  if (!fcl_->tree)
    throw std::logic_error("InCollision: the model was built without its occupancy tree");
  const fcl::Transform3d X_M_tree = ToFcl(model_.X_MScan());
  Eigen::Vector3d ends[2][2];
  for (const Capsule& c : capsules_) {
    const int n = Pieces(c, X_MT, ends);
    for (int k = 0; k < n; ++k) {
      const double length = (ends[k][1] - ends[k][0]).norm();
      const fcl::Capsuled shape(c.radius, length);
      fcl::CollisionRequestd request(1, label != nullptr);
      fcl::CollisionResultd result;
      fcl::collide(&shape, SegmentPose(ends[k][0], ends[k][1]), fcl_->tree.get(), X_M_tree, request,
                   result);
      if (!result.isCollision()) continue;
      if (label != nullptr) {
        *label = Tissue::kUnknown;
        if (result.numContacts() > 0) {
          // The contact lies on the tool's surface; the voxel it touches holds the label.
          const Eigen::Vector3d p_scan = model_.X_MScan().inverse() * result.getContact(0).pos;
          const octomap::OcTreeNode* node =
              model_.octree()->search(p_scan.x(), p_scan.y(), p_scan.z());
          if (node != nullptr) *label = AnatomyModel::DecodeLabel(node->getLogOdds());
        }
      }
      return true;
    }
  }
  return false;
}

double ToolCollisionChecker::MaxDisplacement(const RigidTransform& A,
                                             const RigidTransform& B) const {
  // At a capsule's ends (the displacement of a point under a rigid change is affine in the
  // point), plus its radius' share of the rotation.
  double worst = 0.0;
  const double rotation = Eigen::AngleAxisd(A.rotation().transpose() * B.rotation()).angle();
  for (const Capsule& c : capsules_) {
    const double ends = std::max((A * c.a_T - B * c.a_T).norm(), (A * c.b_T - B * c.b_T).norm());
    worst = std::max(worst, ends + rotation * c.radius);
  }
  return worst;
}

MotionCheck ToolCollisionChecker::CheckMotion(const CalibratedArm& arm, const JointVector& q0,
                                              const JointVector& q1,
                                              const Eigen::Vector3d& stage_reading,
                                              double tolerance) const {
  MotionCheck out;
  const auto pose = [&](double s) { return arm.ToolPoseInM(q0 + s * (q1 - q0), stage_reading); };
  const auto displacement = [&](const RigidTransform& A, const RigidTransform& B) {
    return MaxDisplacement(A, B);
  };
  double s = 0.0, step = 1.0;
  RigidTransform X = pose(0.0);
  for (int guard = 0; guard < 1000000; ++guard) {
    // A certified lower bound of the clearance left (never the sampled minimum, which may
    // overstate it between samples).
    const SegmentSearch least = Least(X, obstacles_, true, nullptr, nullptr, nullptr, false);
    const double d = least.lower_bound;
    const Tissue t = least.bound_label;
    ++out.evaluations;
    if (d < tolerance) {
      out.valid = false;
      out.s = s;
      out.label = t;
      out.margin_distance = d;
      return out;
    }
    if (s >= 1.0) break;
    // The next pose may move no part farther than the clearance left (25 % kept for the
    // path's curvature between the two poses).
    // A part moving by δ changes the distance field by up to L δ (Coarse).
    const double allowed = 0.8 * (d - 0.5 * tolerance) / kLipschitz;
    // As far as the clearance allows: from the rest of the motion, halved until it fits
    // (poses are cheap; clearance evaluations are not).
    step = 1.0 - s;
    RigidTransform next = pose(s + step);
    while (displacement(X, next) > allowed && step > 1e-9) {
      step *= 0.5;
      next = pose(s + step);
    }
    s += step;
    X = next;
  }
  out.s = 1.0;
  return out;
}

}  // namespace sclera
