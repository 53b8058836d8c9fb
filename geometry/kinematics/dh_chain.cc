#include "geometry/kinematics/dh_chain.h"

#include <cmath>
#include <numbers>

namespace sclera {
namespace {

// Trans_z(d)·Rot_z(θ)·Trans_x(a)·Rot_x(α) with cos/sin given.
inline void StandardLink(double d, double ct, double st, double a, double ca, double sa,
                         Eigen::Matrix3d* R, Eigen::Vector3d* p) {
  *R << ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca;
  *p << a * ct, a * st, d;
}

// X_parent_child composed in place: X = X · (R, p).
inline void Compose(const RigidTransform& X, const Eigen::Matrix3d& R, const Eigen::Vector3d& p,
                    RigidTransform* out) {
  out->set_translation(X.rotation() * p + X.translation());
  out->set_rotation(X.rotation() * R);
}

enum Param : int {
  kD1 = 0,
  kT1,
  kA1,
  kAl1,
  kD2,
  kT2,
  kA2,
  kAl2,
  kD3p,
  kT3,
  kA3,
  kAl3,
  kD4,
  kT4,
  kB4,
  kBe4,
  kA4,
  kAl4
};

}  // namespace

DhParameters DhParameters::Nominal(double link_angle) {
  DhParameters p;
  p.eta[kAl1] = std::numbers::pi - link_angle;
  p.eta[kAl2] = link_angle;
  return p;
}

const std::string& DhParameters::Name(int i) {
  static const std::array<std::string, kSize> kNames = {
      "d1",     "theta1", "a1",     "alpha1", "d2",     "theta2", "a2",    "alpha2", "d3",
      "theta3", "a3",     "alpha3", "d4",     "theta4", "b4",     "beta4", "a4",     "alpha4"};
  return kNames.at(static_cast<std::size_t>(i));
}

bool DhParameters::IsAngle(int i) {
  const std::string& n = Name(i);
  return n.rfind("theta", 0) == 0 || n.rfind("alpha", 0) == 0 || n.rfind("beta", 0) == 0;
}

DhChain::DhChain(const DhParameters& parameters, const RigidTransform& X_B0,
                 const RigidTransform& X_4T)
    : parameters_(parameters), X_B0_(X_B0), X_4T_(X_4T) {
  const auto& e = parameters_.eta;
  ca1_ = std::cos(e[kAl1]);
  sa1_ = std::sin(e[kAl1]);
  ca2_ = std::cos(e[kAl2]);
  sa2_ = std::sin(e[kAl2]);
  ca3_ = std::cos(e[kAl3]);
  sa3_ = std::sin(e[kAl3]);
  ct3_ = std::cos(e[kT3]);
  st3_ = std::sin(e[kT3]);
  cb4_ = std::cos(e[kBe4]);
  sb4_ = std::sin(e[kBe4]);
  ca4_ = std::cos(e[kAl4]);
  sa4_ = std::sin(e[kAl4]);
}

DhChain DhChain::Nominal(double link_angle) {
  // Frame 0 has z0 = −z_B, so that θ1 turns about −z_B (DESIGN "Nominal kinematics").
  return DhChain(DhParameters::Nominal(link_angle),
                 RigidTransform(RotX(std::numbers::pi), Eigen::Vector3d::Zero()));
}

void DhChain::ComputeFrames(const JointVector& q, DhFrames* f) const {
  const auto& e = parameters_.eta;
  Eigen::Matrix3d R;
  Eigen::Vector3d p;
  f->X_Bj[0] = X_B0_;
  const double t1 = q[kTheta1] + e[kT1];
  StandardLink(e[kD1], std::cos(t1), std::sin(t1), e[kA1], ca1_, sa1_, &R, &p);
  Compose(f->X_Bj[0], R, p, &f->X_Bj[1]);
  const double t2 = q[kTheta2] + e[kT2];
  StandardLink(e[kD2], std::cos(t2), std::sin(t2), e[kA2], ca2_, sa2_, &R, &p);
  Compose(f->X_Bj[1], R, p, &f->X_Bj[2]);
  StandardLink(q[kD3] + e[kD3p], ct3_, st3_, e[kA3], ca3_, sa3_, &R, &p);
  Compose(f->X_Bj[2], R, p, &f->X_Bj[3]);

  // Link 4: Trans_z(d4)·Rot_z(θ4) → frame 4a; Trans_y(b4)·Rot_y(β4) → 4b; Trans_x(a4)·Rot_x(α4).
  const double t4 = q[kTheta4] + e[kT4];
  const double c4 = std::cos(t4), s4 = std::sin(t4);
  const RigidTransform& X3 = f->X_Bj[3];
  const Eigen::Vector3d o4a = X3.translation() + e[kD4] * X3.rotation().col(2);
  // R_B4a = R_B3 · Rz(θ4)
  const Eigen::Vector3d x4a = c4 * X3.rotation().col(0) + s4 * X3.rotation().col(1);
  const Eigen::Vector3d y4a = -s4 * X3.rotation().col(0) + c4 * X3.rotation().col(1);
  const Eigen::Vector3d z4a = X3.rotation().col(2);
  f->y_B_4a = y4a;
  f->p_B_4b = o4a + e[kB4] * y4a;
  // R_B4b = R_B4a · Ry(β4): x' = cβ x + (−sβ) z? Ry columns: (cβ,0,−sβ), (0,1,0), (sβ,0,cβ).
  const Eigen::Vector3d x4b = cb4_ * x4a - sb4_ * z4a;
  const Eigen::Vector3d z4b = sb4_ * x4a + cb4_ * z4a;
  f->x_B_4c = x4b;
  const Eigen::Vector3d o4 = f->p_B_4b + e[kA4] * x4b;
  // R_B4 = R_B4b · Rx(α4): columns x, cα y + sα z, −sα y + cα z.
  Eigen::Matrix3d R4;
  R4.col(0) = x4b;
  R4.col(1) = ca4_ * y4a + sa4_ * z4b;
  R4.col(2) = -sa4_ * y4a + ca4_ * z4b;
  f->X_Bj[4] = RigidTransform(R4, o4);
  f->X_BT = f->X_Bj[4] * X_4T_;
}

RigidTransform DhChain::ToolPose(const JointVector& q) const {
  DhFrames frames;
  ComputeFrames(q, &frames);
  return frames.X_BT;
}

Eigen::Vector3d DhChain::TipPosition(const JointVector& q) const {
  return ToolPose(q).translation();
}

ArmJacobian DhChain::JointJacobian(const DhFrames& f) const {
  const Eigen::Vector3d& p = f.X_BT.translation();
  const Eigen::Vector3d u = f.X_BT.rotation().col(2);
  ArmJacobian J;
  // Joints 1, 2 rotate about z of frames 0, 1; joint 3 slides along z of frame 2; joint 4
  // rotates about z of frame 3.
  const int frame_of[4] = {0, 1, 2, 3};
  for (int j = 0; j < kNumArmJoints; ++j) {
    const RigidTransform& X = f.X_Bj[frame_of[j]];
    const Eigen::Vector3d z = X.rotation().col(2);
    if (j == kD3) {
      J.block<3, 1>(0, j) = z;
      J.block<3, 1>(3, j).setZero();
    } else {
      J.block<3, 1>(0, j) = z.cross(p - X.translation());
      J.block<3, 1>(3, j) = z.cross(u);
    }
  }
  return J;
}

void DhChain::TipAndJacobian(const JointVector& q, Eigen::Vector3d* p_B_tip,
                             Eigen::Matrix3d* J) const {
  DhFrames f;
  ComputeFrames(q, &f);
  const Eigen::Vector3d& p = f.X_BT.translation();
  *p_B_tip = p;
  J->col(0) = f.X_Bj[0].rotation().col(2).cross(p - f.X_Bj[0].translation());
  J->col(1) = f.X_Bj[1].rotation().col(2).cross(p - f.X_Bj[1].translation());
  J->col(2) = f.X_Bj[2].rotation().col(2);
}

DhParameterJacobian DhChain::ParameterJacobian(const DhFrames& f) const {
  const Eigen::Vector3d& p = f.X_BT.translation();
  const Eigen::Vector3d u = f.X_BT.rotation().col(2);
  DhParameterJacobian J = DhParameterJacobian::Zero();
  const auto translation = [&J](int col, const Eigen::Vector3d& axis) {
    J.block<3, 1>(0, col) = axis;
  };
  const auto rotation = [&J, &p, &u](int col, const Eigen::Vector3d& axis,
                                     const Eigen::Vector3d& centre) {
    J.block<3, 1>(0, col) = axis.cross(p - centre);
    J.block<3, 1>(3, col) = axis.cross(u);
  };
  for (int link = 0; link < 3; ++link) {
    const RigidTransform& before = f.X_Bj[link];
    const RigidTransform& after = f.X_Bj[link + 1];
    const int s = DhParameters::kLinkStart[link];
    const Eigen::Vector3d z = before.rotation().col(2);
    const Eigen::Vector3d x = after.rotation().col(0);
    translation(s + 0, z);                     // d_j
    rotation(s + 1, z, before.translation());  // θ_j
    translation(s + 2, x);                     // a_j
    rotation(s + 3, x, after.translation());   // α_j
  }
  const RigidTransform& X3 = f.X_Bj[3];
  const Eigen::Vector3d z3 = X3.rotation().col(2);
  translation(kD4, z3);
  rotation(kT4, z3, X3.translation());
  translation(kB4, f.y_B_4a);
  rotation(kBe4, f.y_B_4a, f.p_B_4b);
  translation(kA4, f.x_B_4c);
  rotation(kAl4, f.x_B_4c, f.X_Bj[4].translation());
  return J;
}

}  // namespace sclera
