#include "geometry/calibration/rcm.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>
#include <string>

#include <fmt/format.h>
#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "geometry/calibration/spread.h"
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
  std::vector<double> distances;
  for (const ToolLine& l : lines) distances.push_back(DistanceToLine(l.p_M, l.u_M, r.p_M_rcm));
  const Spread d = SpreadOf(distances);
  r.rms = d.rms;
  r.max = d.max;
  r.std = d.std;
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

Repeatability EstimateRepeatability(const std::vector<PoseMeasurement>& m) {
  std::map<std::string, std::vector<const PoseMeasurement*>> groups;
  for (const PoseMeasurement& p : m) groups[p.pose_id].push_back(&p);
  std::vector<double> dp, da;
  Repeatability r;
  for (const auto& [id, group] : groups) {
    if (group.size() < 2) continue;
    ++r.poses;
    Eigen::Vector3d tip = Eigen::Vector3d::Zero(), axis = Eigen::Vector3d::Zero();
    for (const PoseMeasurement* p : group) {
      tip += p->p_M_tip;
      axis += p->z_M_tool;
    }
    tip /= static_cast<double>(group.size());
    axis.normalize();
    for (const PoseMeasurement* p : group) {
      dp.push_back((p->p_M_tip - tip).norm());
      da.push_back(std::acos(std::clamp(p->z_M_tool.dot(axis), -1.0, 1.0)));
    }
  }
  if (r.poses == 0) {
    throw std::invalid_argument("repeatability needs a pose_id measured at least twice; none is");
  }
  r.measurements = static_cast<int>(dp.size());
  const Spread p = SpreadOf(dp), a = SpreadOf(da);
  r.position_rms = p.rms;
  r.position_max = p.max;
  r.position_std = p.std;
  r.orientation_rms = a.rms;
  r.orientation_max = a.max;
  r.orientation_std = a.std;
  return r;
}

}  // namespace sclera
