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
  // The part of the segment inside the port's ball: |a + t(b − a) − c|² ≤ r².
  const Eigen::Vector3d d = b - a, w = a - port_->p_M;
  const double A = d.squaredNorm(), B = 2.0 * d.dot(w),
               C = w.squaredNorm() - port_->radius * port_->radius;
  const double disc = B * B - 4.0 * A * C;
  if (A <= 0.0 || disc <= 0.0) {
    ends[0][0] = a;
    ends[0][1] = b;
    return 1;
  }
  const double s = std::sqrt(disc);
  const double t0 = std::max(0.0, (-B - s) / (2.0 * A)), t1 = std::min(1.0, (-B + s) / (2.0 * A));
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

double ToolCollisionChecker::SegmentMinimum(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                            double radius, TissueSet labels, bool with_margin,
                                            double stop, Tissue* label, Eigen::Vector3d* point,
                                            Eigen::Vector3d* gradient) const {
  const double length = (b - a).norm();
  const Eigen::Vector3d dir =
      length > 0.0 ? Eigen::Vector3d((b - a) / length) : Eigen::Vector3d::Zero();
  Tissue only = Tissue::kUnknown;
  if (!with_margin) {
    for (Tissue x : kAllTissues) {
      if (labels.contains(x)) only = x;
    }
  }
  const auto f = [&](double arc, Tissue* t, Eigen::Vector3d* g) {
    const Eigen::Vector3d p = a + arc * dir;
    if (with_margin) return model_.MarginDistance(p, labels, t, g) - radius;
    const LabelDistance d = model_.SignedDistance(only, p);
    if (t != nullptr) *t = only;
    if (g != nullptr) *g = d.gradient_M;
    return d.distance - radius;
  };
  double best = kInf, best_arc = 0.0;
  Tissue best_label = Tissue::kUnknown;
  const bool validity = stop > -kInf;
  // The distance is 1-Lipschitz along the segment. For validity, sphere tracing: from a point
  // with value v ≥ stop nothing within v − stop of arc length can fall below stop. For the
  // minimum, steps that shrink where the value nears the best so far, then a golden-section
  // refinement around the best sample.
  constexpr double kMinStep = 0.25e-6, kMinSample = 10e-6;
  double arc = 0.0, last_step = 0.0;
  for (int guard = 0; guard < 1000000; ++guard) {
    Tissue t = Tissue::kUnknown;
    const double v = f(arc, &t, nullptr);
    if (v < best) {
      best = v;
      best_arc = arc;
      best_label = t;
    }
    if (!std::isfinite(v) || best < stop || arc >= length) break;
    last_step = validity ? std::max(v - stop, kMinStep)
                         : std::max(v - best, 0.0) + std::max(0.25 * v, kMinSample);
    arc = std::min(length, arc + last_step);
  }
  if (!validity && std::isfinite(best) && length > 0.0) {
    double lo = std::max(0.0, best_arc - std::max(last_step, kMinSample)),
           hi = std::min(length, best_arc + std::max(last_step, kMinSample));
    constexpr double kPhi = 0.6180339887498949;
    double x1 = hi - kPhi * (hi - lo), x2 = lo + kPhi * (hi - lo);
    double f1 = f(x1, nullptr, nullptr), f2 = f(x2, nullptr, nullptr);
    for (int it = 0; it < 20 && hi - lo > 0.1e-6; ++it) {
      if (f1 < f2) {
        hi = x2;
        x2 = x1;
        f2 = f1;
        x1 = hi - kPhi * (hi - lo);
        f1 = f(x1, nullptr, nullptr);
      } else {
        lo = x1;
        x1 = x2;
        f1 = f2;
        x2 = lo + kPhi * (hi - lo);
        f2 = f(x2, nullptr, nullptr);
      }
    }
    const double x = f1 < f2 ? x1 : x2;
    if (std::min(f1, f2) < best) {
      best = std::min(f1, f2);
      best_arc = x;
    }
  }
  if (label != nullptr) *label = best_label;
  if (point != nullptr) *point = a + best_arc * dir;
  if (gradient != nullptr) {
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    (void)f(best_arc, nullptr, &g);
    *gradient = g;
  }
  return best;
}

double ToolCollisionChecker::MarginDistance(const RigidTransform& X_MT, Tissue* nearest) const {
  double best = kInf;
  Eigen::Vector3d ends[2][2];
  for (const Capsule& c : capsules_) {
    const int n = Pieces(c, X_MT, ends);
    for (int k = 0; k < n; ++k) {
      Tissue t = Tissue::kUnknown;
      const double d = SegmentMinimum(ends[k][0], ends[k][1], c.radius, obstacles_, true, -kInf, &t,
                                      nullptr, nullptr);
      if (d < best) {
        best = d;
        if (nearest != nullptr) *nearest = t;
      }
    }
  }
  return best;
}

bool ToolCollisionChecker::IsValid(const RigidTransform& X_MT, Tissue* violated) const {
  Eigen::Vector3d ends[2][2];
  for (const Capsule& c : capsules_) {
    const int n = Pieces(c, X_MT, ends);
    for (int k = 0; k < n; ++k) {
      Tissue t = Tissue::kUnknown;
      // Stop at the first point below the margin; otherwise march with steps of the clearance.
      const double d = SegmentMinimum(ends[k][0], ends[k][1], c.radius, obstacles_, true, 0.0, &t,
                                      nullptr, nullptr);
      if (d < 0.0) {
        if (violated != nullptr) *violated = t;
        return false;
      }
    }
  }
  return true;
}

void ToolCollisionChecker::Clearance(const RigidTransform& X_MT,
                                     std::array<LabelClearance, kNumTissues>* out) const {
  for (LabelClearance& c : *out) c = LabelClearance{};
  Eigen::Vector3d ends[2][2];
  for (Tissue label : kAllTissues) {
    LabelClearance& best = (*out)[static_cast<int>(label)];
    for (const Capsule& c : capsules_) {
      const int n = Pieces(c, X_MT, ends);
      for (int k = 0; k < n; ++k) {
        Eigen::Vector3d point, gradient;
        const double d = SegmentMinimum(ends[k][0], ends[k][1], c.radius, TissueSet{label}, false,
                                        -kInf, nullptr, &point, &gradient);
        if (d < best.clearance) {
          best.clearance = d;
          best.tool_point_M = point;
          best.gradient_M = gradient;
          best.tissue_point_M = point - (d + c.radius) * gradient;
          best.part = c.part;
        }
      }
    }
  }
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

MotionCheck ToolCollisionChecker::CheckMotion(const CalibratedArm& arm, const JointVector& q0,
                                              const JointVector& q1,
                                              const Eigen::Vector3d& stage_reading,
                                              double tolerance) const {
  MotionCheck out;
  const auto pose = [&](double s) { return arm.ToolPoseInM(q0 + s * (q1 - q0), stage_reading); };
  // Largest displacement of any capsule point between two poses: at a capsule's ends (the
  // displacement of a point under a rigid change is affine in the point), plus its radius'
  // share of the rotation.
  const auto displacement = [&](const RigidTransform& A, const RigidTransform& B) {
    double worst = 0.0;
    const double rotation = Eigen::AngleAxisd(A.rotation().transpose() * B.rotation()).angle();
    for (const Capsule& c : capsules_) {
      const double ends = std::max((A * c.a_T - B * c.a_T).norm(), (A * c.b_T - B * c.b_T).norm());
      worst = std::max(worst, ends + rotation * c.radius);
    }
    return worst;
  };
  double s = 0.0, step = 1.0 / 64.0;
  RigidTransform X = pose(0.0);
  for (int guard = 0; guard < 1000000; ++guard) {
    Tissue t = Tissue::kUnknown;
    const double d = MarginDistance(X, &t);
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
    const double allowed = 0.8 * (d - 0.5 * tolerance);
    step = std::min(2.0 * step, 1.0 - s);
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
