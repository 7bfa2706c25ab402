// The camera model: pinhole intrinsics, OpenCV lens distortion and the world→camera pose.
//
// Conventions (the same as OpenCV's):
//  * Camera frame: x right, y down, z forward (the optical axis). X_cam = R·X_world + t, with t in
//    metres (the rig's file unit is converted at the file boundary).
//  * Normalized coordinates (x, y) = (X_cam/Z_cam, Y_cam/Z_cam) before distortion; (x_d, y_d)
//    after distortion.
//  * Pixels: u = fx·x_d + skew·y_d + cx, v = fy·y_d + cy, with pixel centres at integer
//    coordinates ((0, 0) is the centre of the top-left pixel).
//  * Distortion models:
//      kRadialTangential (cv::projectPoints), coefficients in OpenCV order
//        (k1, k2, p1, p2[, k3[, k4, k5, k6]]), 4, 5 or 8 of them; r² = x² + y²,
//        g = (1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶),
//        x_d = x g + 2 p1 x y + p2 (r² + 2x²),  y_d = y g + p1 (r² + 2y²) + 2 p2 x y.
//      kFisheye (cv::fisheye, equidistant), coefficients (k1, k2, k3, k4); r = √(x² + y²),
//        θ = atan r, θ_d = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸), (x_d, y_d) = (θ_d / r)·(x, y).
//
// Points behind the camera (Z_cam ≤ 0) have no image: Project returns std::nullopt for them. So
// it does for points beyond the distortion's monotone radius (see monotone_radius()), where the
// radial map folds over and the polynomial sends far-off-axis points back into the image at
// meaningless places. Undistort returns std::nullopt for pixels that have no preimage on the
// monotone branch.
#pragma once

#include <Eigen/Core>

#include <cmath>
#include <limits>
#include <optional>
#include <string>
#include <vector>

namespace kt {

enum class DistortionModel {
  kRadialTangential,  // OpenCV's default model, 4, 5 or 8 coefficients
  kFisheye,           // OpenCV's fisheye (equidistant) model, 4 coefficients
};

// "radial_tangential" or "fisheye".
const char* ToString(DistortionModel model);

// True when `count` coefficients are valid for `model` (4, 5, 8 resp. 4).
bool IsValidDistortionCount(DistortionModel model, std::size_t count);

// ---------------------------------------------------------------------------------------------
// Scalar-generic projection math, usable with ceres::Jet for automatic differentiation. Only
// +, −, ×, ÷, comparisons, sqrt and atan (found by argument-dependent lookup) are used.

// Radial–tangential distortion of the normalized point (x, y). `d` holds `count` coefficients
// (4, 5 or 8) in OpenCV order; missing higher-order ones are zero.
template <typename T>
void DistortRadialTangential(const T* d, int count, const T& x, const T& y, T* xd, T* yd) {
  const T s = x * x + y * y;
  const T num =
      count >= 5 ? T(1.0) + s * (d[0] + s * (d[1] + s * d[4])) : T(1.0) + s * (d[0] + s * d[1]);
  const T den = count >= 8 ? T(1.0) + s * (d[5] + s * (d[6] + s * d[7])) : T(1.0);
  const T g = num / den;
  const T xy = x * y;
  *xd = x * g + T(2.0) * d[2] * xy + d[3] * (s + T(2.0) * x * x);
  *yd = y * g + d[2] * (s + T(2.0) * y * y) + T(2.0) * d[3] * xy;
}

// Fisheye distortion of the normalized point (x, y); `k` holds k1..k4. Smooth at (0, 0) (the
// ratio atan(r)/r is evaluated by its series there).
template <typename T>
void DistortFisheye(const T* k, const T& x, const T& y, T* xd, T* yd) {
  using std::atan;
  using std::sqrt;
  const T u = x * x + y * y;  // r²
  T a;                        // atan(r) / r = θ / r
  if (u < T(1e-4)) {
    a = T(1.0) + u * (T(-1.0 / 3.0) + u * (T(1.0 / 5.0) + u * (T(-1.0 / 7.0) + u * T(1.0 / 9.0))));
  } else {
    const T r = sqrt(u);
    a = atan(r) / r;
  }
  const T q = u * a * a;                                                           // θ²
  const T scale = a * (T(1.0) + q * (k[0] + q * (k[1] + q * (k[2] + q * k[3]))));  // θ_d / r
  *xd = x * scale;
  *yd = y * scale;
}

// Distortion of the normalized point (x, y) under `model` with `count` coefficients `d`.
template <typename T>
void DistortNormalized(DistortionModel model, const T* d, int count, const T& x, const T& y, T* xd,
                       T* yd) {
  if (model == DistortionModel::kFisheye) {
    DistortFisheye(d, x, y, xd, yd);
  } else {
    DistortRadialTangential(d, count, x, y, xd, yd);
  }
}

// Projects the camera-frame point `X_cam` (3 values) to `pixel` (2 values). `intrinsics` holds
// fx, fy, cx, cy, skew. Returns false (and leaves `pixel` untouched) when Z_cam ≤ 0.
template <typename T>
bool ProjectCameraPoint(const T* intrinsics, DistortionModel model, const T* d, int count,
                        const T* X_cam, T* pixel) {
  if (!(X_cam[2] > T(0.0))) return false;
  const T x = X_cam[0] / X_cam[2];
  const T y = X_cam[1] / X_cam[2];
  T xd, yd;
  DistortNormalized(model, d, count, x, y, &xd, &yd);
  pixel[0] = intrinsics[0] * xd + intrinsics[4] * yd + intrinsics[2];
  pixel[1] = intrinsics[1] * yd + intrinsics[3];
  return true;
}

// ---------------------------------------------------------------------------------------------

// A ray in world coordinates: origin (the camera centre, metres) and unit direction.
struct Ray {
  Eigen::Vector3d origin;
  Eigen::Vector3d direction;
};

// One calibrated camera. Every setter validates its arguments and throws kt::Error (kBadInput)
// when they are invalid, so a Camera built through them is always valid. A default-constructed
// Camera is an identity-pose pinhole camera with fx = fy = 1, no distortion (5 zero
// coefficients) and image size 0×0 (unknown); it is valid.
class Camera {
 public:
  Camera();

  // Builds and validates a camera (see Validate()).
  Camera(std::string name, int width, int height, double fx, double fy, double cx, double cy,
         double skew, DistortionModel model, std::vector<double> distortion,
         const Eigen::Matrix3d& rotation = Eigen::Matrix3d::Identity(),
         const Eigen::Vector3d& translation = Eigen::Vector3d::Zero());

  // --- Accessors.
  const std::string& name() const { return name_; }
  // Rolling-shutter line delay (s per row; 0 = global shutter), see set_line_delay.
  double line_delay_s() const { return line_delay_s_; }
  // The exposure time of image row position v (pixels) relative to the frame's time (s).
  double RowTimeOffset(double v) const { return (v - 0.5 * (height_ - 1)) * line_delay_s_; }
  // Image size in pixels; 0×0 when unknown (e.g. an intrinsics file without the size).
  int width() const { return width_; }
  int height() const { return height_; }
  double fx() const { return fx_; }
  double fy() const { return fy_; }
  double cx() const { return cx_; }
  double cy() const { return cy_; }
  double skew() const { return skew_; }
  // [[fx, skew, cx], [0, fy, cy], [0, 0, 1]].
  Eigen::Matrix3d K() const;
  DistortionModel model() const { return model_; }
  const std::vector<double>& distortion() const { return distortion_; }
  // World→camera rotation R and translation t (metres): X_cam = R·X_world + t.
  const Eigen::Matrix3d& rotation() const { return rotation_; }
  const Eigen::Vector3d& translation() const { return translation_; }
  // The camera centre in world coordinates, C = −Rᵀ t (metres).
  Eigen::Vector3d Centre() const;
  // The optical axis (the camera's +z) in world coordinates, unit length: the third row of R.
  Eigen::Vector3d OpticalAxis() const;

  // The undistorted normalized radius up to which the radial distortion map is strictly
  // increasing (radial–tangential: r ↦ r·g(r²) with the tangential terms ignored; fisheye:
  // θ ↦ θ_d with r = tan θ). Beyond it the model folds over. +∞ when the map is increasing up to
  // the search limit (r = 20, i.e. 87° off-axis, for radial–tangential; θ = 90° for fisheye).
  // Found by a scan in steps of 1e-3 (then bisection), done once by the setters.
  double monotone_radius() const { return monotone_radius_; }
  // The distorted normalized radius reached at monotone_radius(): pixels whose distorted
  // radius exceeds it have no valid preimage. When monotone_radius() is +∞ this is +∞ for
  // radial–tangential and θ_d(90°) for fisheye (the image of the camera's horizon).
  double max_distorted_radius() const { return max_distorted_radius_; }

  // --- Setters (each validates; throws kt::Error and leaves the camera unchanged on failure).
  void set_name(std::string name);
  void set_image_size(int width, int height);
  void set_intrinsics(double fx, double fy, double cx, double cy, double skew = 0.0);
  // Sets fx, fy, cx, cy, skew from K; K(1,0), K(2,0), K(2,1) must be 0 and K(2,2) 1 (within
  // 1e-12).
  void set_K(const Eigen::Matrix3d& K);
  void set_distortion(DistortionModel model, std::vector<double> coefficients);
  // R must be a rotation matrix (IsRotationMatrix, tolerance 1e-6); t in metres, finite.
  void set_pose(const Eigen::Matrix3d& rotation, const Eigen::Vector3d& translation);
  // Rolling shutter: row r of a frame is exposed (r − (height − 1)/2) · line_delay_s after the
  // frame's time (the exposure centre of the middle row); 0 = global shutter. Seconds per row,
  // finite, 0 … 1e-3.
  void set_line_delay(double line_delay_s);

  // Checks every invariant: finite values, fx, fy > 0, width, height ≥ 0 and both zero or both
  // positive, coefficient count valid for the model, R orthonormal with det +1 (tolerance 1e-6).
  // Throws kt::Error (kBadInput) naming the camera and the problem.
  void Validate() const;

  // --- Projection.

  // World → camera frame.
  Eigen::Vector3d WorldToCamera(const Eigen::Vector3d& X_world) const {
    return rotation_ * X_world + translation_;
  }

  // Normalized undistorted (x, y) → pixel (applies distortion and K). `J`, when given, receives
  // d pixel / d (x, y).
  Eigen::Vector2d DistortToPixel(const Eigen::Vector2d& normalized,
                                 Eigen::Matrix2d* J = nullptr) const;

  // Camera-frame point → pixel; std::nullopt when Z ≤ 0, a value is not finite, or the point
  // lies beyond monotone_radius(). `J_cam`, when given and a pixel is returned, receives
  // d pixel / d X_cam.
  std::optional<Eigen::Vector2d> ProjectCamera(const Eigen::Vector3d& X_cam,
                                               Eigen::Matrix<double, 2, 3>* J_cam = nullptr) const;

  // World point (metres) → pixel; std::nullopt as ProjectCamera. `J_world`, when given and a
  // pixel is returned, receives the analytic Jacobian d pixel / d X_world (px per metre).
  std::optional<Eigen::Vector2d> Project(const Eigen::Vector3d& X_world,
                                         Eigen::Matrix<double, 2, 3>* J_world = nullptr) const;

  // Pixel → normalized undistorted (x/z, y/z): inverts K, then the distortion by a safeguarded
  // 1-D Newton solve for the radius (bracketed on the monotone branch) followed by 2-D Newton
  // iterations with the analytic Jacobian for the tangential terms; converges to ≤ 1e-12 in
  // normalized units (in practice to rounding, ~1e-16). std::nullopt when the pixel is not
  // finite or has no preimage on the monotone branch (its distorted radius exceeds
  // max_distorted_radius(), or Newton does not converge there).
  std::optional<Eigen::Vector2d> Undistort(const Eigen::Vector2d& pixel) const;

  // Pixel → world ray from the camera centre (unit direction); std::nullopt as Undistort.
  std::optional<Ray> UndistortToRay(const Eigen::Vector2d& pixel) const;

 private:
  void UpdateMonotoneRadius();

  std::string name_;
  double line_delay_s_ = 0.0;
  int width_ = 0;
  int height_ = 0;
  double fx_ = 1.0;
  double fy_ = 1.0;
  double cx_ = 0.0;
  double cy_ = 0.0;
  double skew_ = 0.0;
  DistortionModel model_ = DistortionModel::kRadialTangential;
  std::vector<double> distortion_;
  Eigen::Matrix3d rotation_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation_ = Eigen::Vector3d::Zero();
  double monotone_radius_ = std::numeric_limits<double>::infinity();
  double max_distorted_radius_ = std::numeric_limits<double>::infinity();
};

}  // namespace kt
