#include "geometry/calibration/rcm.h"

#include <cmath>
#include <stdexcept>

#include <fmt/format.h>
#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "geometry/kinematics/calibrated_arm.h"

namespace sclera {

RcmEstimate EstimateRcm(const std::vector<ToolLine>& lines) {
  if (lines.size() < 2) {
    throw std::invalid_argument(
        fmt::format("the RCM needs at least 2 tool lines; {} given", lines.size()));
  }
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const ToolLine& l : lines) {
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - l.u_M * l.u_M.transpose();
    A += P;
    b += P * l.p_M;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(A);
  const double lo = eig.eigenvalues().minCoeff(), hi = eig.eigenvalues().maxCoeff();
  if (!(lo > hi * 1e-10)) {
    throw std::invalid_argument("the tool lines are (nearly) parallel: they fix no RCM point");
  }
  RcmEstimate r;
  r.p_M_rcm = A.ldlt().solve(b);
  r.lines = static_cast<int>(lines.size());
  double sum = 0.0, sum2 = 0.0;
  for (const ToolLine& l : lines) {
    const double d = DistanceToLine(l.p_M, l.u_M, r.p_M_rcm);
    sum += d;
    sum2 += d * d;
    r.max = std::max(r.max, d);
  }
  const double n = static_cast<double>(lines.size());
  r.rms = std::sqrt(sum2 / n);
  r.std = std::sqrt(std::max(0.0, sum2 / n - (sum / n) * (sum / n)));
  return r;
}

std::vector<ToolLine> MeasuredToolLines(const std::vector<PoseMeasurement>& m) {
  std::vector<ToolLine> out;
  for (const PoseMeasurement& p : m) out.push_back({p.p_M_tip, p.z_M_tool});
  return out;
}

std::vector<ToolLine> ModelToolLines(const CalibratedArm& arm,
                                     const std::vector<PoseMeasurement>& m) {
  std::vector<ToolLine> out;
  for (const PoseMeasurement& p : m) {
    const RigidTransform X = arm.ToolPoseInM(p.q, p.stage);
    out.push_back({X.translation(), X.rotation().col(2)});
  }
  return out;
}

}  // namespace sclera
