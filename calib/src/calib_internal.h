// Shared pieces of intrinsic and extrinsic calibration (private to kinetrace::calib).
#pragma once

#include "kinetrace/calib/board.h"
#include "kinetrace/calib/observations.h"
#include "kinetrace/core/camera.h"

#include <ceres/cost_function.h>
#include <ceres/rotation.h>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

namespace kt::calib::internal {

// Residual of one board corner: observed pixel − projection of the board point through
//   board pose (angle-axis + translation, board → reference frame),
//   camera pose (Eigen quaternion x y z w + translation, reference → camera),
//   intrinsics [fx, fy, cx, cy] (skew 0; with aspect > 0, fy = aspect · fx and intr[1] unused)
//   and 8 distortion slots of which the first `count` are used.
// The residual (px) of `observed` against the reference-frame point Xr seen by a camera of pose
// (Eigen quaternion x y z w, translation; reference → camera), focal lengths fx, fy, principal
// point c[0], c[1] (skew 0) and `count` distortion coefficients; false where the projection fails.
template <typename T>
bool ReferencePointResidual(const T* cam_q, const T* cam_t, const T* Xr, const T& fx, const T& fy,
                            const T* c, DistortionModel model, const T* dist, int count,
                            const Eigen::Vector2d& observed, T* residual) {
  const Eigen::Map<const Eigen::Quaternion<T>> q(cam_q);
  const Eigen::Matrix<T, 3, 1> Xc = q * Eigen::Matrix<T, 3, 1>(Xr[0], Xr[1], Xr[2]) +
                                    Eigen::Matrix<T, 3, 1>(cam_t[0], cam_t[1], cam_t[2]);
  const T k5[5] = {fx, fy, c[0], c[1], T(0.0)};
  T pixel[2];
  if (!ProjectCameraPoint(k5, model, dist, count, Xc.data(), pixel)) return false;
  residual[0] = pixel[0] - T(observed.x());
  residual[1] = pixel[1] - T(observed.y());
  return true;
}

struct BoardCornerCost {
  BoardCornerCost(const Eigen::Vector2d& observed, const Eigen::Vector3d& board_point,
                  DistortionModel model, int count, double aspect)
      : observed(observed), board_point(board_point), model(model), count(count), aspect(aspect) {}

  template <typename T>
  bool operator()(const T* cam_q, const T* cam_t, const T* board_pose, const T* intr, const T* dist,
                  T* residual) const {
    const T Xb[3] = {T(board_point.x()), T(board_point.y()), T(board_point.z())};
    T Xr[3];
    ceres::AngleAxisRotatePoint(board_pose, Xb, Xr);
    for (int k = 0; k < 3; ++k) Xr[k] += board_pose[3 + k];
    const T fy = aspect > 0.0 ? intr[0] * T(aspect) : intr[1];
    return ReferencePointResidual(cam_q, cam_t, Xr, intr[0], fy, intr + 2, model, dist, count,
                                  observed, residual);
  }

  Eigen::Vector2d observed;
  Eigen::Vector3d board_point;
  DistortionModel model;
  int count;
  double aspect;
};

// BoardCornerCost for a board moving during a rolling-shutter readout: the corner is seen
// `row_time_s` after the frame's time (its row's offset, kt::Camera::RowTimeOffset), when the
// board has moved by its motion (angular velocity ω, rad/s, then linear velocity v of the board
// origin, m/s; both in the reference frame), to first order:
//   X_ref = R·X + t + row_time_s · (ω × (R·X) + v).
// `board` holds 12 values: the pose (angle-axis, translation) and then ω, v.
struct MovingBoardCornerCost {
  MovingBoardCornerCost(const Eigen::Vector2d& observed, const Eigen::Vector3d& board_point,
                        DistortionModel model, int count, double row_time_s)
      : observed(observed),
        board_point(board_point),
        model(model),
        count(count),
        row_time_s(row_time_s) {}

  template <typename T>
  bool operator()(const T* cam_q, const T* cam_t, const T* board, const T* intr, const T* dist,
                  T* residual) const {
    const T* board_pose = board;
    const T* motion = board + 6;
    const T Xb[3] = {T(board_point.x()), T(board_point.y()), T(board_point.z())};
    T RX[3];
    ceres::AngleAxisRotatePoint(board_pose, Xb, RX);
    T turn[3];
    ceres::CrossProduct(motion, RX, turn);
    const T tau(row_time_s);
    T Xr[3];
    for (int k = 0; k < 3; ++k) Xr[k] = RX[k] + board_pose[3 + k] + tau * (turn[k] + motion[3 + k]);
    return ReferencePointResidual(cam_q, cam_t, Xr, intr[0], intr[1], intr + 2, model, dist, count,
                                  observed, residual);
  }

  Eigen::Vector2d observed;
  Eigen::Vector3d board_point;
  DistortionModel model;
  int count;
  double row_time_s;
};

// The Ceres cost of one MovingBoardCornerCost: blocks sized 4, 3, 12 (board pose and motion), 4
// and `count` (4, 5 or 8; else kt::Error kInternal). The caller owns the cost.
ceres::CostFunction* NewMovingBoardCornerCost(const Eigen::Vector2d& observed,
                                              const Eigen::Vector3d& board_point,
                                              DistortionModel model, int count, double row_time_s);

// A zero-mean Gaussian prior on a board's motion (the 12-value block of MovingBoardCornerCost):
// residuals ω / turn_sd_rad_s and v / speed_sd_m_s (both sd > 0). The caller owns the cost.
ceres::CostFunction* NewBoardMotionPrior(double turn_sd_rad_s, double speed_sd_m_s);

// The Ceres cost of one BoardCornerCost, with parameter blocks sized 4 (camera quaternion),
// 3 (camera translation), 6 (board pose), 4 (intrinsics) and `count` (distortion: exactly the
// model's coefficients, 4, 5 or 8). Sizing the distortion block to the active coefficients
// instead of padding it to 8 and freezing the rest with a ceres::SubsetManifold keeps manifolds
// off that block: Debian's prebuilt Ceres 2.1 covariance code performs a bad free under
// AddressSanitizer with a SubsetManifold there. Throws kt::Error (kInternal) for another count.
// The caller owns the returned cost (usually by handing it to ceres::Problem).
ceres::CostFunction* NewBoardCornerCost(const Eigen::Vector2d& observed,
                                        const Eigen::Vector3d& board_point, DistortionModel model,
                                        int count, double aspect);

// A rigid transform X_out = R·X_in + t.
struct Pose {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();

  Pose Inverse() const { return {R.transpose(), -(R.transpose() * t)}; }
  Pose operator*(const Pose& o) const { return {R * o.R, R * o.t + t}; }
};

// The homography H (‖H‖_F = 1, sign with H(2,2) ≥ 0) mapping plane points (x, y) to image points:
// image ≃ H·(x, y, 1). Linear (DLT) on Hartley-normalised points, solved as the smallest
// eigenvector of a fixed-size 9×9 normal matrix: a pure function of its input, bit for bit (no
// iteration counts or tolerances that tiny differences could flip; OpenCV's estimators are not
// bitwise reproducible across threads and allocation histories). nullopt for fewer than 4
// points, a degenerate configuration or non-finite input.
std::optional<Eigen::Matrix3d> PlaneHomography(const std::vector<Eigen::Vector2d>& plane,
                                               const std::vector<Eigen::Vector2d>& image);

// The pose (board → camera) of a plane z = 0 whose points map to normalised image coordinates
// (x/z, y/z) through the homography H (as from PlaneHomography on normalised points): rotation
// columns r1, r2 ∝ H's first two columns, translation ∝ the third, scaled by the mean norm of
// r1 and r2, sign chosen for a positive depth, rotation projected onto SO(3) (fixed-size SVD).
// nullopt for a degenerate H.
std::optional<Pose> PoseFromPlaneHomography(const Eigen::Matrix3d& H);

// The board pose (board → camera) from corners at board points `object` seen at raw pixels
// `pixels` by `cam`: undistorted, the plane homography's pose (PoseFromPlaneHomography), then
// Gauss–Newton on the normalised reprojection error (rotation updated on the left, fixed-size
// 6×6 normal equations) for a fixed number of iterations; returned through the angle-axis form
// the bundle adjustment starts from. A pure function of its input, bit for bit, unlike
// cv::solvePnP with cv::solvePnPRefineLM (their iterations end on tolerances, and their results
// moved in the last bits with the thread and allocation history). std::nullopt when fewer than
// 4 corners undistort or it fails.
std::optional<Pose> SolveBoardPose(const Camera& cam, const std::vector<Eigen::Vector3d>& object,
                                   const std::vector<Eigen::Vector2d>& pixels);

// The pixels of one view by corner id.
std::unordered_map<int, Eigen::Vector2d> CornersById(const ViewObservation& view);

// The diagonal of the bounding box of a view's corners (px; 0 without corners).
double CornerExtent(const ViewObservation& view);

// Lagrange weights w (and, when dw is not null, their derivatives d/du) of the cubic through the
// nodes −1, 0, 1, 2 at u (typically in [0, 1)).
void CubicLagrangeWeights(double u, double w[4], double dw[4]);

// Angle-axis + translation (6 values) ↔ Pose.
Pose PoseFromArray(const double* p);
void PoseToArray(const Pose& pose, double* p);

// The rotation angle (radians) of R_a·R_bᵀ.
double RotationAngleBetween(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b);

// Id → board position of every corner.
std::unordered_map<int, Eigen::Vector3d> CornerMap(const Board& board);

// Checks one view against the corner map and the image size (throws kt::Error kBadInput naming
// `camera_name` and the frame).
void ValidateView(const ViewObservation& view, const std::unordered_map<int, Eigen::Vector3d>& map,
                  int width, int height, const std::string& camera_name);

// Root mean square of the residual norms (0 for none).
double Rms(double sum_squared, int count);

// "1.23" style formatting for reasons.
std::string Fixed(double value, int decimals);

}  // namespace kt::calib::internal
