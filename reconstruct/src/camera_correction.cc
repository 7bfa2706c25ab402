// Joint estimate of small per-camera corrections (rotation, pixel offset, time offset) with the
// 3-D points free, in Ceres; covariance from the Schur complement of the points.
#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <memory>
#include <numbers>

#include "diagnose_internal.h"

namespace kt::reconstruct::internal {
namespace {

// Weak priors on rotation (rad) and offset (px) and the weight of the time gauge (1/s).
constexpr double kRotationPrior = 0.02;
constexpr double kOffsetPrior = 20.0;
constexpr double kTimePrior = 0.1;
constexpr double kTimeGaugeWeight = 1e6;

struct CorrectionCost {
  CorrectionCost(const Camera& cam, const Eigen::Vector2d& pixel, const Eigen::Vector2d& velocity,
                 double inv_sigma)
      : pixel(pixel), velocity(velocity), inv_sigma(inv_sigma), model(cam.model()) {
    intrinsics[0] = cam.fx();
    intrinsics[1] = cam.fy();
    intrinsics[2] = cam.cx();
    intrinsics[3] = cam.cy();
    intrinsics[4] = cam.skew();
    count = static_cast<int>(cam.distortion().size());
    for (int i = 0; i < 8; ++i) distortion[i] = i < count ? cam.distortion()[i] : 0.0;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) rotation[3 * r + c] = cam.rotation()(r, c);
      translation[r] = cam.translation()(r);
    }
  }

  template <typename T>
  bool operator()(const T* corr, const T* x, T* residual) const {
    T xc0[3];
    for (int r = 0; r < 3; ++r) {
      xc0[r] = T(rotation[3 * r]) * x[0] + T(rotation[3 * r + 1]) * x[1] +
               T(rotation[3 * r + 2]) * x[2] + T(translation[r]);
    }
    T xc[3];
    ceres::AngleAxisRotatePoint(corr, xc0, xc);
    T intr[5], d[8];
    for (int i = 0; i < 5; ++i) intr[i] = T(intrinsics[i]);
    for (int i = 0; i < 8; ++i) d[i] = T(distortion[i]);
    T px[2];
    if (!ProjectCameraPoint(intr, model, d, count, xc, px)) return false;
    residual[0] = (T(pixel.x()) - px[0] - corr[3] - T(velocity.x()) * corr[5]) * T(inv_sigma);
    residual[1] = (T(pixel.y()) - px[1] - corr[4] - T(velocity.y()) * corr[5]) * T(inv_sigma);
    return true;
  }

  Eigen::Vector2d pixel, velocity;
  double inv_sigma;
  DistortionModel model;
  int count = 0;
  double intrinsics[5];
  double distortion[8];
  double rotation[9];
  double translation[3];
};

// Weak prior pinning nearly unobservable rotation/offset combinations.
struct PriorCost {
  template <typename T>
  bool operator()(const T* corr, T* residual) const {
    for (int i = 0; i < 3; ++i) residual[i] = corr[i] / T(kRotationPrior);
    residual[3] = corr[3] / T(kOffsetPrior);
    residual[4] = corr[4] / T(kOffsetPrior);
    residual[5] = corr[5] / T(kTimePrior);
    return true;
  }
};

// Gauge: Σ δ_c = 0 (a common time offset is unobservable).
class TimeGaugeCost : public ceres::CostFunction {
 public:
  explicit TimeGaugeCost(int cameras) : cameras_(cameras) {
    set_num_residuals(1);
    for (int c = 0; c < cameras; ++c) mutable_parameter_block_sizes()->push_back(6);
  }
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    double s = 0.0;
    for (int c = 0; c < cameras_; ++c) s += parameters[c][5];
    residuals[0] = kTimeGaugeWeight * s;
    if (jacobians) {
      for (int c = 0; c < cameras_; ++c) {
        if (!jacobians[c]) continue;
        for (int i = 0; i < 6; ++i) jacobians[c][i] = i == 5 ? kTimeGaugeWeight : 0.0;
      }
    }
    return true;
  }

 private:
  int cameras_;
};

// Adds to `problem` one residual per observation (Huber-robust when huber_px > 0, in units of
// sigma_px) on the camera corrections `cams` (6 per camera) and points `pts` (3 per point, m),
// a prior per camera and the time gauge; returns the camera blocks in camera order.
std::vector<double*> AddCorrectionResiduals(const Rig& rig, const JointInput& input,
                                            double inv_sigma, std::vector<double>& cams,
                                            std::vector<double>& pts, ceres::Problem* problem) {
  const int nc = static_cast<int>(rig.size());
  for (const JointObservation& o : input.observations) {
    auto* cost = new ceres::AutoDiffCostFunction<CorrectionCost, 2, 6, 3>(
        new CorrectionCost(rig.camera(o.camera), o.pixel, o.velocity, inv_sigma));
    ceres::LossFunction* loss =
        input.huber_px > 0.0 ? new ceres::HuberLoss(input.huber_px * inv_sigma) : nullptr;
    problem->AddResidualBlock(cost, loss, &cams[6 * o.camera], &pts[3 * o.point]);
  }
  std::vector<double*> blocks;
  for (int c = 0; c < nc; ++c) {
    blocks.push_back(&cams[6 * c]);
    problem->AddResidualBlock(new ceres::AutoDiffCostFunction<PriorCost, 6, 6>(new PriorCost),
                              nullptr, &cams[6 * c]);
  }
  problem->AddResidualBlock(new TimeGaugeCost(nc), nullptr, blocks);
  return blocks;
}

// Solves `problem` (≤ 10 iterations, points eliminated first by the dense Schur solver) for
// the nc camera blocks in `cams` and np point blocks in `pts`; true when the solution is usable.
bool SolveCorrections(ceres::Problem* problem, std::vector<double>& cams, std::vector<double>& pts,
                      int nc, int np) {
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_SCHUR;
  so.num_threads = 1;
  so.max_num_iterations = 10;
  so.function_tolerance = 1e-12;
  so.gradient_tolerance = 1e-14;
  so.parameter_tolerance = 1e-12;
  so.logging_type = ceres::SILENT;
  auto* ordering = new ceres::ParameterBlockOrdering;
  for (int p = 0; p < np; ++p) ordering->AddElementToGroup(&pts[3 * p], 0);
  for (int c = 0; c < nc; ++c) ordering->AddElementToGroup(&cams[6 * c], 1);
  so.linear_solver_ordering.reset(ordering);
  ceres::Solver::Summary summary;
  ceres::Solve(so, problem, &summary);
  return summary.IsSolutionUsable();
}

// The Gauss-Newton normal matrix of the ncol = 6·nc camera parameters with the np points
// eliminated (Schur complement), from the Jacobian `jac` (columns: cameras, then points).
Eigen::MatrixXd CameraSchurComplement(const ceres::CRSMatrix& jac, int ncol, int np) {
  Eigen::MatrixXd hcc = Eigen::MatrixXd::Zero(ncol, ncol);
  std::vector<Eigen::Matrix3d> hpp(np, Eigen::Matrix3d::Zero());
  std::vector<Eigen::MatrixXd> hpc(np);
  Eigen::VectorXd a(ncol);
  for (int row = 0; row < jac.num_rows; ++row) {
    a.setZero();
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    int point = -1;
    for (int k = jac.rows[row]; k < jac.rows[row + 1]; ++k) {
      const int col = jac.cols[k];
      if (col < ncol) {
        a[col] = jac.values[k];
      } else {
        point = (col - ncol) / 3;
        b[(col - ncol) % 3] = jac.values[k];
      }
    }
    hcc.noalias() += a * a.transpose();
    if (point >= 0) {
      if (hpc[point].size() == 0) hpc[point] = Eigen::MatrixXd::Zero(3, ncol);
      hpp[point] += b * b.transpose();
      hpc[point].noalias() += b * a.transpose();
    }
  }
  Eigen::MatrixXd schur = hcc;
  for (int p = 0; p < np; ++p) {
    if (hpc[p].size() == 0) continue;
    const Eigen::Matrix3d inv = hpp[p].inverse();
    if (!inv.allFinite()) continue;
    schur.noalias() -= hpc[p].transpose() * (inv * hpc[p]);
  }
  return schur;
}

}  // namespace

Camera RotatedCamera(const Camera& camera, const Eigen::Vector3d& omega) {
  const double angle = omega.norm();
  const Eigen::Matrix3d d = angle > 0.0 ? Eigen::AngleAxisd(angle, omega / angle).toRotationMatrix()
                                        : Eigen::Matrix3d::Identity();
  Camera out = camera;
  out.set_pose(d * camera.rotation(), d * camera.translation());
  return out;
}

Camera CorrectedCamera(const Camera& camera, const Eigen::Matrix<double, 6, 1>& correction) {
  Camera out = RotatedCamera(camera, correction.head<3>());
  out.set_intrinsics(out.fx(), out.fy(), out.cx() + correction[3], out.cy() + correction[4],
                     out.skew());
  return out;
}

JointEstimate EstimateCameraCorrections(const Rig& rig, const JointInput& input) {
  JointEstimate out;
  const int nc = static_cast<int>(rig.size());
  const int np = static_cast<int>(input.points.size());
  const int no = static_cast<int>(input.observations.size());
  out.correction.assign(nc, Eigen::Matrix<double, 6, 1>::Zero());
  out.covariance = Eigen::MatrixXd::Zero(6 * nc, 6 * nc);
  out.residual_px.assign(no, Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN()));
  out.points = input.points;
  if (nc < 2 || np == 0 || no < 2 * np) return out;
  const double inv_sigma = 1.0 / input.sigma_px;

  std::vector<double> cams(6 * nc, 0.0);
  std::vector<double> pts(3 * np);
  for (int p = 0; p < np; ++p) {
    for (int k = 0; k < 3; ++k) pts[3 * p + k] = input.points[p][k];
  }
  ceres::Problem::Options po;
  ceres::Problem problem(po);
  const std::vector<double*> blocks =
      AddCorrectionResiduals(rig, input, inv_sigma, cams, pts, &problem);
  if (!SolveCorrections(&problem, cams, pts, nc, np)) return out;

  // Residuals and Jacobian at the solution: columns = cameras (6 each), then points (3 each).
  ceres::Problem::EvaluateOptions eo;
  eo.parameter_blocks = blocks;
  for (int p = 0; p < np; ++p) eo.parameter_blocks.push_back(&pts[3 * p]);
  eo.num_threads = 1;
  std::vector<double> residuals;
  ceres::CRSMatrix jac;
  problem.Evaluate(eo, nullptr, &residuals, nullptr, &jac);
  const int ncol = 6 * nc;
  double rss = 0.0;
  for (int i = 0; i < 2 * no; ++i) rss += residuals[i] * residuals[i];
  const Eigen::MatrixXd schur = CameraSchurComplement(jac, ncol, np);
  const double dof = std::max(1.0, 2.0 * no - 3.0 * np - 6.0 * nc + 1.0);
  out.reduced_chi2 = rss / dof;
  out.sigma_px = input.sigma_px * std::sqrt(out.reduced_chi2);
  out.covariance = schur.ldlt().solve(Eigen::MatrixXd::Identity(ncol, ncol)) * out.reduced_chi2;
  for (int c = 0; c < nc; ++c) {
    for (int k = 0; k < 6; ++k) out.correction[c][k] = cams[6 * c + k];
  }
  for (int p = 0; p < np; ++p)
    out.points[p] = Eigen::Vector3d(pts[3 * p], pts[3 * p + 1], pts[3 * p + 2]);
  for (int i = 0; i < no; ++i) {
    out.residual_px[i] = Eigen::Vector2d(residuals[2 * i], residuals[2 * i + 1]) * input.sigma_px;
  }
  out.ok = out.covariance.allFinite();
  return out;
}

}  // namespace kt::reconstruct::internal
