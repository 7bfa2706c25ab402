#include "calib_internal.h"

#include "kinetrace/core/error.h"
#include "kinetrace/core/rotation.h"

#include <ceres/autodiff_cost_function.h>
#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <type_traits>
#include <unordered_set>

namespace kt::calib::internal {

namespace {

template <int kCount>
ceres::CostFunction* NewSizedCost(const Eigen::Vector2d& observed,
                                  const Eigen::Vector3d& board_point, DistortionModel model,
                                  double aspect) {
  return new ceres::AutoDiffCostFunction<BoardCornerCost, 2, 4, 3, 6, 4, kCount>(
      new BoardCornerCost(observed, board_point, model, kCount, aspect));
}

template <int kCount>
ceres::CostFunction* NewSizedMovingCost(const Eigen::Vector2d& observed,
                                        const Eigen::Vector3d& board_point, DistortionModel model,
                                        double row_time_s) {
  return new ceres::AutoDiffCostFunction<MovingBoardCornerCost, 2, 4, 3, 12, 4, kCount>(
      new MovingBoardCornerCost(observed, board_point, model, kCount, row_time_s));
}

// make(std::integral_constant<int, count>{}) for the supported distortion counts 4, 5 and 8;
// kt::Error (kInternal) naming `what` for another.
template <typename Make>
ceres::CostFunction* ByDistortionCount(int count, const char* what, Make make) {
  switch (count) {
    case 4:
      return make(std::integral_constant<int, 4>{});
    case 5:
      return make(std::integral_constant<int, 5>{});
    case 8:
      return make(std::integral_constant<int, 8>{});
    default:
      throw Error::Internal(std::string(what) + ": unsupported distortion count " +
                            std::to_string(count));
  }
}

struct BoardMotionPrior {
  template <typename T>
  bool operator()(const T* board, T* residual) const {
    const T* motion = board + 6;
    for (int k = 0; k < 3; ++k) {
      residual[k] = motion[k] * T(1.0 / turn_sd);
      residual[3 + k] = motion[3 + k] * T(1.0 / speed_sd);
    }
    return true;
  }
  double turn_sd;
  double speed_sd;
};

}  // namespace

ceres::CostFunction* NewMovingBoardCornerCost(const Eigen::Vector2d& observed,
                                              const Eigen::Vector3d& board_point,
                                              DistortionModel model, int count, double row_time_s) {
  return ByDistortionCount(count, "moving board corner cost", [&](auto n) {
    return NewSizedMovingCost<decltype(n)::value>(observed, board_point, model, row_time_s);
  });
}

ceres::CostFunction* NewBoardMotionPrior(double turn_sd_rad_s, double speed_sd_m_s) {
  return new ceres::AutoDiffCostFunction<BoardMotionPrior, 6, 12>(
      new BoardMotionPrior{turn_sd_rad_s, speed_sd_m_s});
}

ceres::CostFunction* NewBoardCornerCost(const Eigen::Vector2d& observed,
                                        const Eigen::Vector3d& board_point, DistortionModel model,
                                        int count, double aspect) {
  return ByDistortionCount(count, "board corner cost", [&](auto n) {
    return NewSizedCost<decltype(n)::value>(observed, board_point, model, aspect);
  });
}

Pose PoseFromArray(const double* p) {
  Pose pose;
  pose.R = RotationFromRodrigues(Eigen::Vector3d(p[0], p[1], p[2]));
  pose.t = Eigen::Vector3d(p[3], p[4], p[5]);
  return pose;
}

void PoseToArray(const Pose& pose, double* p) {
  const Eigen::Vector3d r = RodriguesFromRotation(pose.R);
  for (int k = 0; k < 3; ++k) {
    p[k] = r[k];
    p[3 + k] = pose.t[k];
  }
}

double RotationAngleBetween(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const double c = std::clamp(((a * b.transpose()).trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c);
}

std::unordered_map<int, Eigen::Vector3d> CornerMap(const Board& board) {
  std::unordered_map<int, Eigen::Vector3d> map;
  for (const Board::Corner& c : board.Corners()) map.emplace(c.id, c.position);
  return map;
}

void ValidateView(const ViewObservation& view, const std::unordered_map<int, Eigen::Vector3d>& map,
                  int width, int height, const std::string& camera_name) {
  const std::string where = "camera " + camera_name + ", frame " + std::to_string(view.frame);
  if (view.corner_ids.size() != view.pixels.size()) {
    throw Error::BadInput({}, where + ": " + std::to_string(view.corner_ids.size()) +
                                  " corner ids but " + std::to_string(view.pixels.size()) +
                                  " pixels");
  }
  if ((view.image_width != 0 || view.image_height != 0) &&
      (view.image_width != width || view.image_height != height)) {
    throw Error::BadInput({}, where + ": observations are from a " +
                                  std::to_string(view.image_width) + "×" +
                                  std::to_string(view.image_height) + " image but the camera is " +
                                  std::to_string(width) + "×" + std::to_string(height));
  }
  std::unordered_set<int> seen;
  seen.reserve(view.corner_ids.size());
  for (std::size_t i = 0; i < view.corner_ids.size(); ++i) {
    const int id = view.corner_ids[i];
    if (map.find(id) == map.end()) {
      throw Error::BadInput({},
                            where + ": corner id " + std::to_string(id) + " is not on the board");
    }
    if (!seen.insert(id).second) {
      throw Error::BadInput({}, where + ": corner id " + std::to_string(id) + " appears twice");
    }
    const Eigen::Vector2d& p = view.pixels[i];
    if (!std::isfinite(p.x()) || !std::isfinite(p.y()) || p.x() < -0.5 || p.y() < -0.5 ||
        p.x() > width - 0.5 || p.y() > height - 0.5) {
      throw Error::BadInput({}, where + ": corner " + std::to_string(id) + " at (" +
                                    Fixed(p.x(), 2) + ", " + Fixed(p.y(), 2) +
                                    ") lies outside the " + std::to_string(width) + "×" +
                                    std::to_string(height) + " image (mismatched image size?)");
    }
  }
}

std::optional<Eigen::Matrix3d> PlaneHomography(const std::vector<Eigen::Vector2d>& plane,
                                               const std::vector<Eigen::Vector2d>& image) {
  const std::size_t n = plane.size();
  if (n < 4 || image.size() != n) return std::nullopt;
  // Hartley normalisation: centroid at the origin, mean distance √2.
  auto normaliser = [n](const std::vector<Eigen::Vector2d>& pts) -> std::optional<Eigen::Matrix3d> {
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (const auto& p : pts) mean += p;
    mean /= static_cast<double>(n);
    double dist = 0.0;
    for (const auto& p : pts) dist += (p - mean).norm();
    dist /= static_cast<double>(n);
    if (!(dist > 0.0) || !std::isfinite(dist)) return std::nullopt;
    const double s = std::sqrt(2.0) / dist;
    Eigen::Matrix3d T;
    T << s, 0, -s * mean.x(), 0, s, -s * mean.y(), 0, 0, 1;
    return T;
  };
  const auto Tp = normaliser(plane);
  const auto Ti = normaliser(image);
  if (!Tp || !Ti) return std::nullopt;
  Eigen::Matrix<double, 9, 9> M = Eigen::Matrix<double, 9, 9>::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d X = *Tp * plane[i].homogeneous();
    const Eigen::Vector3d u = *Ti * image[i].homogeneous();
    Eigen::Matrix<double, 9, 1> a, b;
    a << X.x(), X.y(), 1.0, 0.0, 0.0, 0.0, -u.x() * X.x(), -u.x() * X.y(), -u.x();
    b << 0.0, 0.0, 0.0, X.x(), X.y(), 1.0, -u.y() * X.x(), -u.y() * X.y(), -u.y();
    M += a * a.transpose() + b * b.transpose();
  }
  if (!M.allFinite()) return std::nullopt;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 9, 9>> eig(M);
  if (eig.info() != Eigen::Success) return std::nullopt;
  // Degenerate (e.g. collinear points): a second null direction.
  if (!(eig.eigenvalues()[1] > 1e-12 * eig.eigenvalues()[8])) return std::nullopt;
  const Eigen::Matrix<double, 9, 1> h = eig.eigenvectors().col(0);
  Eigen::Matrix3d Hn;
  Hn << h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8];
  Eigen::Matrix3d H = Ti->inverse() * Hn * *Tp;
  const double norm = H.norm();
  if (!(norm > 0.0) || !H.allFinite()) return std::nullopt;
  H /= norm;
  if (H(2, 2) < 0.0) H = -H;
  return H;
}

std::optional<Pose> PoseFromPlaneHomography(const Eigen::Matrix3d& H) {
  const double n1 = H.col(0).norm(), n2 = H.col(1).norm();
  if (!(n1 > 0.0) || !(n2 > 0.0) || !H.allFinite()) return std::nullopt;
  double scale = 2.0 / (n1 + n2);
  // Depth of the plane origin (third column) must be positive.
  if (H(2, 2) < 0.0) scale = -scale;
  Eigen::Matrix3d R;
  R.col(0) = scale * H.col(0);
  R.col(1) = scale * H.col(1);
  R.col(2) = R.col(0).cross(R.col(1));
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d Rn = svd.matrixU() * svd.matrixV().transpose();
  if (Rn.determinant() < 0.0) {
    Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
    D(2, 2) = -1.0;
    Rn = svd.matrixU() * D * svd.matrixV().transpose();
  }
  Pose pose;
  pose.R = Rn;
  pose.t = scale * H.col(2);
  if (!pose.R.allFinite() || !pose.t.allFinite() || !(pose.t.z() > 0.0)) return std::nullopt;
  return pose;
}

double Rms(double sum_squared, int count) {
  return count > 0 ? std::sqrt(sum_squared / count) : 0.0;
}

std::string Fixed(double value, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, value);
  return buf;
}

std::optional<Pose> SolveBoardPose(const Camera& cam, const std::vector<Eigen::Vector3d>& object_in,
                                   const std::vector<Eigen::Vector2d>& pixels) {
  std::vector<Eigen::Vector3d> object;
  std::vector<Eigen::Vector2d> plane, image;
  for (std::size_t i = 0; i < object_in.size(); ++i) {
    const auto n = cam.Undistort(pixels[i]);
    if (!n) continue;
    object.push_back(object_in[i]);
    plane.push_back(object_in[i].head<2>());
    image.push_back(*n);
  }
  if (object.size() < 4) return std::nullopt;
  const std::optional<Eigen::Matrix3d> H = PlaneHomography(plane, image);
  if (!H) return std::nullopt;
  std::optional<Pose> pose = PoseFromPlaneHomography(*H);
  if (!pose) return std::nullopt;
  auto skew = [](const Eigen::Vector3d& v) {
    Eigen::Matrix3d S;
    S << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
    return S;
  };
  constexpr int kIterations = 8;
  for (int it = 0; it < kIterations; ++it) {
    Eigen::Matrix<double, 6, 6> JtJ = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> Jtr = Eigen::Matrix<double, 6, 1>::Zero();
    for (std::size_t i = 0; i < object.size(); ++i) {
      const Eigen::Vector3d RX = pose->R * object[i];
      const Eigen::Vector3d X = RX + pose->t;
      if (!(X.z() > 0.0)) return std::nullopt;
      const double iz = 1.0 / X.z();
      const Eigen::Vector2d r(X.x() * iz - image[i].x(), X.y() * iz - image[i].y());
      Eigen::Matrix<double, 2, 3> P;
      P << iz, 0.0, -X.x() * iz * iz, 0.0, iz, -X.y() * iz * iz;
      Eigen::Matrix<double, 2, 6> J;
      J.leftCols<3>() = -P * skew(RX);  // ∂/∂ω of exp(ω)·R·X
      J.rightCols<3>() = P;
      JtJ += J.transpose() * J;
      Jtr += J.transpose() * r;
    }
    const Eigen::Matrix<double, 6, 1> step = JtJ.ldlt().solve(-Jtr);
    if (!step.allFinite()) return std::nullopt;
    pose->R = RotationFromRodrigues(Eigen::Vector3d(step.head<3>())) * pose->R;
    pose->t += step.tail<3>();
  }
  if (!pose->R.allFinite() || !pose->t.allFinite() || !(pose->t.z() > 0.0)) return std::nullopt;
  double p[6];
  PoseToArray(*pose, p);
  return PoseFromArray(p);
}

std::unordered_map<int, Eigen::Vector2d> CornersById(const ViewObservation& view) {
  std::unordered_map<int, Eigen::Vector2d> m;
  for (std::size_t i = 0; i < view.corner_ids.size(); ++i) {
    m.emplace(view.corner_ids[i], view.pixels[i]);
  }
  return m;
}

double CornerExtent(const ViewObservation& view) {
  if (view.pixels.empty()) return 0.0;
  Eigen::Vector2d lo = view.pixels.front(), hi = view.pixels.front();
  for (const Eigen::Vector2d& p : view.pixels) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  return (hi - lo).norm();
}

void CubicLagrangeWeights(double u, double w[4], double dw[4]) {
  w[0] = -u * (u - 1.0) * (u - 2.0) / 6.0;
  w[1] = (u + 1.0) * (u - 1.0) * (u - 2.0) / 2.0;
  w[2] = -(u + 1.0) * u * (u - 2.0) / 2.0;
  w[3] = (u + 1.0) * u * (u - 1.0) / 6.0;
  if (dw == nullptr) return;
  dw[0] = -(3.0 * u * u - 6.0 * u + 2.0) / 6.0;
  dw[1] = (3.0 * u * u - 4.0 * u - 1.0) / 2.0;
  dw[2] = -(3.0 * u * u - 2.0 * u - 2.0) / 2.0;
  dw[3] = (3.0 * u * u - 1.0) / 6.0;
}

}  // namespace kt::calib::internal
