#include "geometry/calibration/calibrate.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>

#include <fmt/format.h>
#include <Eigen/Geometry>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <unsupported/Eigen/LevenbergMarquardt>

#include "geometry/calibration/spread.h"
#include "geometry/io/yaml_reader.h"

namespace sclera {

std::string_view ToString(CalibrationMode mode) {
  switch (mode) {
    case CalibrationMode::kCt:
      return "ct";
    case CalibrationMode::kCtFk:
      return "ct+fk";
    case CalibrationMode::kTool:
      return "tool";
  }
  return "ct+fk";
}

CalibrationMode CalibrationModeFromString(std::string_view text) {
  if (text == "ct") return CalibrationMode::kCt;
  if (text == "ct+fk") return CalibrationMode::kCtFk;
  if (text == "tool") return CalibrationMode::kTool;
  throw std::invalid_argument(
      fmt::format("'{}' is not a calibration mode (ct, ct+fk, tool)", text));
}

std::string CalibrationParameterName(int i) {
  static const char* kCt[6] = {"p_mb_x", "p_mb_y", "p_mb_z", "r_mb_z", "r_mb_y", "r_mb_x"};
  if (i < DhParameters::kSize) return DhParameters::Name(i);
  return kCt[i - DhParameters::kSize];
}

namespace {

using Gamma = Eigen::Matrix<double, kNumCalibrationParameters, 1>;

Gamma GammaOf(const Calibration& c) {
  Gamma g;
  g.head<DhParameters::kSize>() = c.eta.eta;
  g.tail<6>() = CtFromTransform(c.X_MB);
  return g;
}

Calibration WithGamma(Calibration c, const Gamma& g) {
  c.eta.eta = g.head<DhParameters::kSize>();
  c.X_MB = TransformFromCt(g.tail<6>());
  return c;
}

std::vector<int> ModeParameters(CalibrationMode mode) {
  std::vector<int> out;
  const int first = mode == CalibrationMode::kCt     ? DhParameters::kSize
                    : mode == CalibrationMode::kTool ? DhParameters::kLinkStart[3]
                                                     : 0;
  const int last = mode == CalibrationMode::kTool ? DhParameters::kSize : kNumCalibrationParameters;
  for (int i = first; i < last; ++i) out.push_back(i);
  return out;
}

// The residual functor for Eigen's LM over the free parameters.
struct Residuals : Eigen::DenseFunctor<double> {
  const RobotDescription& robot;
  const Calibration& start;
  const std::vector<const PoseMeasurement*>& poses;
  const std::vector<int>& free;
  double w;
  Gamma base;
  mutable int evaluations = 0;

  Residuals(const RobotDescription& r, const Calibration& s,
            const std::vector<const PoseMeasurement*>& p, const std::vector<int>& f, double weight)
      : Eigen::DenseFunctor<double>(static_cast<int>(f.size()), static_cast<int>(6 * p.size())),
        robot(r),
        start(s),
        poses(p),
        free(f),
        w(weight),
        base(GammaOf(s)) {}

  [[nodiscard]] Gamma Full(const Eigen::VectorXd& x) const {
    Gamma g = base;
    for (std::size_t k = 0; k < free.size(); ++k) g[free[k]] = x[static_cast<Eigen::Index>(k)];
    return g;
  }
  int operator()(const Eigen::VectorXd& x, Eigen::VectorXd& f) const {
    ++evaluations;
    const CalibratedArm arm(robot, WithGamma(start, Full(x)));
    for (std::size_t k = 0; k < poses.size(); ++k) {
      const RigidTransform X = arm.ToolPoseInM(poses[k]->q, poses[k]->stage);
      f.segment<3>(6 * static_cast<Eigen::Index>(k)) = X.translation() - poses[k]->p_M_tip;
      f.segment<3>(6 * static_cast<Eigen::Index>(k) + 3) =
          w * (X.rotation().col(2) - poses[k]->z_M_tool);
    }
    return 0;
  }
  int df(const Eigen::VectorXd& x, Eigen::MatrixXd& J) const {
    const CalibratedArm arm(robot, WithGamma(start, Full(x)));
    for (std::size_t k = 0; k < poses.size(); ++k) {
      const CalibrationJacobian Jk = arm.ParameterJacobian(poses[k]->q, poses[k]->stage);
      for (std::size_t c = 0; c < free.size(); ++c) {
        J.block<3, 1>(6 * static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(c)) =
            Jk.block<3, 1>(0, free[c]);
        J.block<3, 1>(6 * static_cast<Eigen::Index>(k) + 3, static_cast<Eigen::Index>(c)) =
            w * Jk.block<3, 1>(3, free[c]);
      }
    }
    return 0;
  }
};

// The standard deviations of the free parameters at the solution x (into report->parameters,
// in the order of `r.free`) and the noise factor. The estimator minimizes |f|², so its
// covariance is the sandwich A⁻¹ (Jᵀ Σ J) A⁻¹ with A = JᵀJ; Σ per pose is σ_p² I for the tip
// (σ_p per component) and w² σ_a² (I − z zᵀ) for the axis, whose noise is a tilt.
void EstimateUncertainty(const Residuals& r, const Eigen::VectorXd& x,
                         const CalibrationOptions& options, CalibrationReport* report) {
  const auto n = static_cast<Eigen::Index>(r.free.size());
  const auto m = static_cast<Eigen::Index>(6 * r.poses.size());
  Eigen::MatrixXd J(m, n);
  Eigen::VectorXd f(m);
  r.df(x, J);
  r(x, f);
  const double sp2 = options.noise_position * options.noise_position / 3.0;
  const double sa2 = r.w * r.w * options.noise_axis * options.noise_axis / 2.0;
  Eigen::MatrixXd JtSJ = Eigen::MatrixXd::Zero(n, n);
  double chi2 = 0.0;
  const CalibratedArm arm(r.robot, WithGamma(r.start, r.Full(x)));
  for (std::size_t k = 0; k < r.poses.size(); ++k) {
    const auto row = static_cast<Eigen::Index>(6 * k);
    const Eigen::Vector3d z = arm.ToolPoseInM(r.poses[k]->q, r.poses[k]->stage).rotation().col(2);
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - z * z.transpose();
    const auto Jp = J.middleRows(row, 3);
    const auto Ja = J.middleRows(row + 3, 3);
    JtSJ.noalias() += sp2 * Jp.transpose() * Jp + sa2 * Ja.transpose() * P * Ja;
    const Eigen::Vector3d fa = f.segment<3>(row + 3);
    chi2 += f.segment<3>(row).squaredNorm() / sp2 + (P * fa).squaredNorm() / sa2;
  }
  const Eigen::MatrixXd A = J.transpose() * J;
  const Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> A_inv(A);
  const Eigen::MatrixXd C = A_inv.solve(A_inv.solve(JtSJ).transpose());
  report->parameters.clear();
  for (Eigen::Index k = 0; k < n; ++k) {
    ParameterEstimate e;
    e.std = std::sqrt(std::max(0.0, C(k, k)));
    report->parameters.push_back(e);
  }
  // Five independent residuals per pose (three tip components, two axis tilts).
  const double dof = 5.0 * static_cast<double>(r.poses.size()) - static_cast<double>(n);
  report->noise_factor = dof > 0.0 ? chi2 / dof : 0.0;
}

// What OCT measures of the true tool pose X: the tip with isotropic Gaussian noise of RMS
// magnitude noise_position, the axis tilted by noise of RMS noise_axis (two perpendicular
// components of σ = noise_axis / √2).
void MeasureByOct(const RigidTransform& X, const SimulationOptions& o, std::mt19937_64& rng,
                  PoseMeasurement* m) {
  std::normal_distribution<double> n(0.0, 1.0);
  const double sigma_p = o.noise_position / std::sqrt(3.0);
  m->p_M_tip = X.translation() + sigma_p * Eigen::Vector3d(n(rng), n(rng), n(rng));
  const Eigen::Vector3d z = X.rotation().col(2);
  const Eigen::Vector3d e1 = z.unitOrthogonal(), e2 = z.cross(e1);
  const double sigma_a = o.noise_axis / std::sqrt(2.0);
  m->z_M_tool = (z + sigma_a * n(rng) * e1 + sigma_a * n(rng) * e2).normalized();
}

}  // namespace

ErrorStatistics EvaluateCalibration(const CalibratedArm& arm,
                                    const std::vector<PoseMeasurement>& measurements,
                                    bool validation_set) {
  std::vector<double> dp, da;
  for (const PoseMeasurement& m : measurements) {
    if (m.validation != validation_set) continue;
    const RigidTransform X = arm.ToolPoseInM(m.q, m.stage);
    dp.push_back((X.translation() - m.p_M_tip).norm());
    da.push_back(std::acos(std::clamp(X.rotation().col(2).dot(m.z_M_tool), -1.0, 1.0)));
  }
  ErrorStatistics s;
  s.poses = static_cast<int>(dp.size());
  if (dp.empty()) return s;
  const Spread p = SpreadOf(dp), a = SpreadOf(da);
  s.position_rms = p.rms;
  s.position_max = p.max;
  s.position_std = p.std;
  s.orientation_rms = a.rms;
  s.orientation_max = a.max;
  s.orientation_std = a.std;
  return s;
}

CalibrationReport Calibrate(const RobotDescription& robot, const Calibration& start,
                            const std::vector<PoseMeasurement>& measurements,
                            const CalibrationOptions& options) {
  std::vector<const PoseMeasurement*> poses;
  for (const PoseMeasurement& m : measurements) {
    if (!m.validation) poses.push_back(&m);
  }
  constexpr std::size_t kToolMinimum = 5;
  if (options.mode == CalibrationMode::kTool && poses.size() < kToolMinimum) {
    throw std::invalid_argument(
        fmt::format("tool calibration needs at least {} calibration poses; {} given", kToolMinimum,
                    poses.size()));
  }
  if (poses.empty()) throw std::invalid_argument("calibration: no poses in the calibration set");
  const std::vector<int> mode_parameters = ModeParameters(options.mode);

  // A CT estimate to start from (unless only the tool is re-estimated): the rigid transform
  // that best maps the model's tips in B onto the measured tips in M (Umeyama, no scale), so
  // that the minimization starts near the truth whatever X_MB the start holds.
  Calibration initial = start;
  if (options.mode != CalibrationMode::kTool && poses.size() >= 3) {
    const CalibratedArm in_b(robot, [&] {
      Calibration c = start;
      c.X_MB = RigidTransform();
      return c;
    }());
    Eigen::Matrix3Xd b(3, poses.size()), m(3, poses.size());
    for (std::size_t k = 0; k < poses.size(); ++k) {
      b.col(static_cast<Eigen::Index>(k)) =
          in_b.ToolPoseInM(poses[k]->q, poses[k]->stage).translation();
      m.col(static_cast<Eigen::Index>(k)) = poses[k]->p_M_tip;
    }
    const Eigen::Matrix4d T = Eigen::umeyama(b, m, false);
    initial.X_MB = RigidTransform(T.topLeftCorner<3, 3>(), T.topRightCorner<3, 1>());
  }

  CalibrationReport report;
  const CalibratedArm start_arm(robot, start);
  report.nominal_calibration_set = EvaluateCalibration(start_arm, measurements, false);
  report.nominal_validation_set = EvaluateCalibration(start_arm, measurements, true);

  // Observability at the start: the Jacobian with each column scaled to unit norm.
  Residuals all(robot, initial, poses, mode_parameters, options.axis_weight);
  Eigen::VectorXd x0(mode_parameters.size());
  for (std::size_t k = 0; k < mode_parameters.size(); ++k)
    x0[static_cast<Eigen::Index>(k)] = all.base[mode_parameters[k]];
  Eigen::MatrixXd J(6 * poses.size(), mode_parameters.size());
  all.df(x0, J);
  Eigen::VectorXd scale = J.colwise().norm().transpose();
  for (Eigen::Index c = 0; c < scale.size(); ++c) {
    if (scale[c] > 0.0) J.col(c) /= scale[c];
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(J);
  for (Eigen::Index k = 0; k < svd.singularValues().size(); ++k) {
    report.singular_values.push_back(svd.singularValues()[k]);
  }
  // Which parameters to estimate: the columns in a fixed order of preference, each kept when
  // it adds a direction the kept ones do not span (its component orthogonal to them, a sine,
  // above the tolerance). CT first, since it changes with every docking; then the links from
  // the base to the tool. A redundant group thus always gives up the same member (d1 to the CT's
  // height, say), so the same campaign always reports the same fixed parameters.
  std::vector<Eigen::Index> order;
  for (std::size_t k = 0; k < mode_parameters.size(); ++k) {
    if (mode_parameters[k] >= DhParameters::kSize) order.push_back(static_cast<Eigen::Index>(k));
  }
  for (std::size_t k = 0; k < mode_parameters.size(); ++k) {
    if (mode_parameters[k] < DhParameters::kSize) order.push_back(static_cast<Eigen::Index>(k));
  }
  // A column of rounding-error size (θ4's offset with the tip on the roll axis: it moves
  // nothing) is no direction at all; scaled to unit norm it would look like a new one.
  const double negligible = options.rank_tolerance * scale.maxCoeff();
  std::vector<bool> is_free(mode_parameters.size(), false);
  Eigen::MatrixXd basis(J.rows(), 0);
  for (const Eigen::Index c : order) {
    if (!(scale[c] > negligible)) continue;
    Eigen::VectorXd v = J.col(c);
    for (int pass = 0; pass < 2; ++pass) v -= basis * (basis.transpose() * v);  // re-orthogonalized
    const double sine = v.norm();
    if (sine > options.rank_tolerance) {
      basis.conservativeResize(Eigen::NoChange, basis.cols() + 1);
      basis.col(basis.cols() - 1) = v / sine;
      is_free[static_cast<std::size_t>(c)] = true;
    }
  }
  std::vector<int> free;
  for (std::size_t k = 0; k < mode_parameters.size(); ++k) {
    if (is_free[k]) {
      free.push_back(mode_parameters[k]);
      report.estimated_parameters.push_back(CalibrationParameterName(mode_parameters[k]));
    } else {
      report.fixed_parameters.push_back(CalibrationParameterName(mode_parameters[k]));
    }
  }

  Residuals residuals(robot, initial, poses, free, options.axis_weight);
  Eigen::VectorXd x(free.size());
  for (std::size_t k = 0; k < free.size(); ++k)
    x[static_cast<Eigen::Index>(k)] = residuals.base[free[k]];
  Eigen::LevenbergMarquardt<Residuals> lm(residuals);
  lm.setMaxfev(options.max_evaluations);
  lm.setXtol(1e-12);
  lm.setFtol(1e-14);
  lm.minimize(x);
  report.evaluations = residuals.evaluations;
  report.calibration = WithGamma(initial, residuals.Full(x));
  EstimateUncertainty(residuals, x, options, &report);
  {
    const Gamma start_gamma = GammaOf(start), solution = GammaOf(report.calibration);
    std::vector<double> std_of(kNumCalibrationParameters, 0.0);
    for (std::size_t k = 0; k < free.size(); ++k) std_of[free[k]] = report.parameters[k].std;
    report.parameters.clear();
    for (const int i : mode_parameters) {
      ParameterEstimate e;
      e.name = CalibrationParameterName(i);
      e.value = solution[i];
      e.start = start_gamma[i];
      e.std = std_of[i];
      e.estimated = std::find(free.begin(), free.end(), i) != free.end();
      e.angle = i < DhParameters::kSize ? DhParameters::IsAngle(i) : i >= DhParameters::kSize + 3;
      report.parameters.push_back(e);
    }
  }
  report.calibration.mode = std::string(ToString(options.mode));
  const CalibratedArm arm(robot, report.calibration);
  report.calibration_set = EvaluateCalibration(arm, measurements, false);
  report.validation_set = EvaluateCalibration(arm, measurements, true);
  return report;
}

Simulation SimulateMeasurements(const RobotDescription& robot, const Calibration& nominal,
                                const SimulationOptions& o) {
  std::mt19937_64 rng(o.seed);
  std::normal_distribution<double> n(0.0, 1.0);
  Simulation sim;
  sim.truth = nominal;
  DhParameters::Vector& eta = sim.truth.eta.eta;
  const AssemblyErrors& e = o.errors;
  for (int link = 0; link < 4; ++link) {
    const int s = DhParameters::kLinkStart[link];
    eta[s + 0] += (link == 3 ? e.tool_offset : e.link_offset) * n(rng);  // d
    eta[s + 1] += e.joint_offset * n(rng);                               // θ offset
    if (link < 3) {
      eta[s + 2] += e.link_offset * n(rng);        // a
      eta[s + 3] += e.axis_misalignment * n(rng);  // α
    } else {
      eta[s + 2] += e.tool_offset * n(rng);        // b4
      eta[s + 3] += e.axis_misalignment * n(rng);  // β4
      eta[s + 4] += e.tool_offset * n(rng);        // a4
      eta[s + 5] += e.axis_misalignment * n(rng);  // α4
    }
  }
  eta[DhParameters::kLinkStart[2]] += e.insertion_offset * n(rng);  // d3's zero
  CtParameters t = CtFromTransform(nominal.X_MB);
  for (int k = 0; k < 3; ++k) t[k] += e.ct_position * n(rng);
  for (int k = 3; k < 6; ++k) t[k] += e.ct_angle * n(rng);
  sim.truth.X_MB = TransformFromCt(t);
  sim.truth.mode = "simulated truth";

  sim.measurements = SimulatePoses(robot, sim.truth, o, rng());
  return sim;
}

std::vector<PoseMeasurement> SimulatePoses(const RobotDescription& robot, const Calibration& truth,
                                           const SimulationOptions& o, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<PoseMeasurement> measurements;
  const CalibratedArm arm(robot, truth);
  const JointLimits& limits = arm.limits();
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double min_theta2 = 5.0 * M_PI / 180.0;
  const int total = o.calibration_poses + o.validation_poses;
  for (int k = 0; k < total; ++k) {
    PoseMeasurement m;
    m.pose_id = fmt::format("p{:03d}", k);
    m.validation = k >= o.calibration_poses;
    double theta2 = 0.0;
    do {
      theta2 = limits.lower[kTheta2] + u(rng) * (limits.upper[kTheta2] - limits.lower[kTheta2]);
    } while (std::abs(theta2) < min_theta2);
    m.q = JointVector(
        limits.lower[kTheta1] + u(rng) * (limits.upper[kTheta1] - limits.lower[kTheta1]), theta2,
        o.d3_min + u(rng) * (o.d3_max - o.d3_min), -M_PI + u(rng) * 2.0 * M_PI);
    m.stage = arm.stage_home();
    MeasureByOct(arm.ToolPoseInM(m.q, m.stage), o, rng, &m);
    measurements.push_back(m);
  }
  return measurements;
}

std::vector<PoseMeasurement> SimulatePrecision(const RobotDescription& robot,
                                               const Calibration& truth, const SimulationOptions& o,
                                               int repeats, bool tool_exchange,
                                               std::uint64_t seed) {
  if (repeats < 1) throw std::invalid_argument("precision: at least one repeat is needed");
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  SimulationOptions poses_only = o;
  poses_only.validation_poses = 0;
  const std::uint64_t pose_seed = rng();
  // The commanded poses, the same for every repeat.
  const std::vector<PoseMeasurement> commanded = SimulatePoses(robot, truth, poses_only, pose_seed);
  std::vector<PoseMeasurement> out;
  for (int r = 0; r < repeats; ++r) {
    Calibration mounted = truth;
    if (tool_exchange) {
      DhParameters::Vector& eta = mounted.eta.eta;
      const int l4 = DhParameters::kLinkStart[3];
      for (const int k : {0, 2, 4}) eta[l4 + k] += o.errors.mount_offset * n(rng);  // d4 b4 a4
      for (const int k : {1, 3, 5}) eta[l4 + k] += o.errors.mount_tilt * n(rng);    // θ4 β4 α4
    }
    const CalibratedArm arm(robot, mounted);
    for (PoseMeasurement m : commanded) {
      MeasureByOct(arm.ToolPoseInM(m.q, m.stage), o, rng, &m);
      out.push_back(m);
    }
  }
  return out;
}

AssemblyErrors LoadAssemblyErrors(const std::filesystem::path& file) {
  const YamlReader reader(file);
  const YamlField root = reader.root();
  AssemblyErrors e;
  if (root.ExpectMap({"joint_offset", "insertion_offset", "axis_misalignment", "link_offset",
                      "tool_offset", "ct_position", "ct_angle", "mount_offset", "mount_tilt"})) {
    const auto read = [&](const char* key, const Dimension& dimension, double* value) {
      if (const std::optional<double> v = root.OptionalQuantity(key, dimension)) {
        // NaN: already reported (a wrong unit); only a real negative value is new here.
        if (std::isfinite(*v) && *v < 0.0) root.Child(key).Fail("a standard deviation must be ≥ 0");
        *value = *v;
      }
    };
    read("joint_offset", dim::kAngle, &e.joint_offset);
    read("insertion_offset", dim::kLength, &e.insertion_offset);
    read("axis_misalignment", dim::kAngle, &e.axis_misalignment);
    read("link_offset", dim::kLength, &e.link_offset);
    read("tool_offset", dim::kLength, &e.tool_offset);
    read("ct_position", dim::kLength, &e.ct_position);
    read("ct_angle", dim::kAngle, &e.ct_angle);
    read("mount_offset", dim::kLength, &e.mount_offset);
    read("mount_tilt", dim::kAngle, &e.mount_tilt);
  }
  reader.ThrowIfErrors();
  return e;
}

}  // namespace sclera
