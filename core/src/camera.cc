#include "kinetrace/core/camera.h"

#include "kinetrace/core/error.h"
#include "kinetrace/core/rotation.h"

#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <utility>

namespace kt {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// Radial–tangential models are scanned for a fold up to this undistorted radius (87°).
constexpr double kRadTanSearchRadius = 20.0;
constexpr double kScanStep = 1e-3;

std::string Num(double v) {
  std::ostringstream s;
  s.precision(17);
  s << v;
  return s.str();
}

// Coefficients padded to 8 (radial–tangential) or 4 (fisheye) values.
struct Coeffs {
  double d[8] = {0, 0, 0, 0, 0, 0, 0, 0};
};

Coeffs Pad(const std::vector<double>& c) {
  Coeffs out;
  for (std::size_t i = 0; i < c.size() && i < 8; ++i) out.d[i] = c[i];
  return out;
}

// Radial–tangential: g(s) = N(s)/D(s) and dg/ds.
struct RadialTerms {
  double g;
  double dg;
  double den;
};

RadialTerms Radial(const double* d, double s) {
  const double num = 1.0 + s * (d[0] + s * (d[1] + s * d[4]));
  const double dnum = d[0] + s * (2.0 * d[1] + s * 3.0 * d[4]);
  const double den = 1.0 + s * (d[5] + s * (d[6] + s * d[7]));
  const double dden = d[5] + s * (2.0 * d[6] + s * 3.0 * d[7]);
  return {num / den, (dnum * den - num * dden) / (den * den), den};
}

// Radial map f(r) = r g(r²) and its derivative f'(r) = g + 2 r² g'.
void RadialMap(const double* d, double r, double* f, double* df, double* den) {
  const RadialTerms t = Radial(d, r * r);
  *f = r * t.g;
  *df = t.g + 2.0 * r * r * t.dg;
  *den = t.den;
}

// Fisheye: θ_d(θ) and its derivative.
void FisheyeMap(const double* k, double theta, double* f, double* df) {
  const double q = theta * theta;
  *f = theta * (1.0 + q * (k[0] + q * (k[1] + q * (k[2] + q * k[3]))));
  *df = 1.0 + q * (3.0 * k[0] + q * (5.0 * k[1] + q * (7.0 * k[2] + q * 9.0 * k[3])));
}

// Distortion of (x, y) with its 2×2 Jacobian d(x_d, y_d)/d(x, y).
Eigen::Vector2d DistortWithJacobian(DistortionModel model, const double* d, double x, double y,
                                    Eigen::Matrix2d* J) {
  if (model == DistortionModel::kFisheye) {
    const double u = x * x + y * y;
    double a, da;  // atan(r)/r and its derivative with respect to u = r²
    if (u < 1e-4) {
      a = 1.0 + u * (-1.0 / 3.0 + u * (1.0 / 5.0 + u * (-1.0 / 7.0 + u / 9.0)));
      da = -1.0 / 3.0 + u * (2.0 / 5.0 + u * (-3.0 / 7.0 + u * 4.0 / 9.0));
    } else {
      const double r = std::sqrt(u);
      a = std::atan(r) / r;
      da = (1.0 / (1.0 + u) - a) / (2.0 * u);
    }
    const double q = u * a * a;  // θ²
    const double poly = 1.0 + q * (d[0] + q * (d[1] + q * (d[2] + q * d[3])));
    const double dpoly = d[0] + q * (2.0 * d[1] + q * (3.0 * d[2] + q * 4.0 * d[3]));
    const double dq = a * a + 2.0 * u * a * da;
    const double scale = a * poly;
    if (J) {
      const double dscale = da * poly + a * dpoly * dq;  // d scale / du
      (*J)(0, 0) = scale + 2.0 * x * x * dscale;
      (*J)(0, 1) = 2.0 * x * y * dscale;
      (*J)(1, 0) = (*J)(0, 1);
      (*J)(1, 1) = scale + 2.0 * y * y * dscale;
    }
    return {x * scale, y * scale};
  }
  const double s = x * x + y * y;
  const RadialTerms t = Radial(d, s);
  const double p1 = d[2], p2 = d[3];
  if (J) {
    (*J)(0, 0) = t.g + 2.0 * x * x * t.dg + 2.0 * p1 * y + 6.0 * p2 * x;
    (*J)(0, 1) = 2.0 * x * y * t.dg + 2.0 * p1 * x + 2.0 * p2 * y;
    (*J)(1, 0) = 2.0 * x * y * t.dg + 2.0 * p1 * x + 2.0 * p2 * y;
    (*J)(1, 1) = t.g + 2.0 * y * y * t.dg + 6.0 * p1 * y + 2.0 * p2 * x;
  }
  return {x * t.g + 2.0 * p1 * x * y + p2 * (s + 2.0 * x * x),
          y * t.g + p1 * (s + 2.0 * y * y) + 2.0 * p2 * x * y};
}

// Solves map(r) = target for r in [lo, hi], where map is increasing on the bracket and
// map(lo) ≤ target ≤ map(hi): Newton steps, falling back to bisection when a step leaves the
// bracket. `eval(r, &f, &df)`.
template <typename Eval>
double SolveIncreasing(const Eval& eval, double target, double lo, double hi, double start) {
  double r = std::clamp(start, lo, hi);
  for (int it = 0; it < 200; ++it) {
    double f, df;
    eval(r, &f, &df);
    const double res = f - target;
    if (res == 0.0) return r;
    if (res < 0.0) {
      lo = r;
    } else {
      hi = r;
    }
    double next = df > 0.0 ? r - res / df : 0.5 * (lo + hi);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (std::abs(next - r) <= 1e-17 * std::max(1.0, r) || hi - lo <= 1e-17 * std::max(1.0, r)) {
      return next;
    }
    r = next;
  }
  return r;
}

[[noreturn]] void Fail(const std::string& name, const std::string& what) {
  throw Error(Error::Kind::kBadInput, "camera '" + name + "': " + what);
}

}  // namespace

const char* ToString(DistortionModel model) {
  return model == DistortionModel::kFisheye ? "fisheye" : "radial_tangential";
}

bool IsValidDistortionCount(DistortionModel model, std::size_t count) {
  if (model == DistortionModel::kFisheye) return count == 4;
  return count == 4 || count == 5 || count == 8;
}

Camera::Camera() : distortion_(5, 0.0) {}

Camera::Camera(std::string name, int width, int height, double fx, double fy, double cx, double cy,
               double skew, DistortionModel model, std::vector<double> distortion,
               const Eigen::Matrix3d& rotation, const Eigen::Vector3d& translation)
    : name_(std::move(name)),
      width_(width),
      height_(height),
      fx_(fx),
      fy_(fy),
      cx_(cx),
      cy_(cy),
      skew_(skew),
      model_(model),
      distortion_(std::move(distortion)),
      rotation_(rotation),
      translation_(translation) {
  Validate();
  UpdateMonotoneRadius();
}

Eigen::Matrix3d Camera::K() const {
  Eigen::Matrix3d k;
  k << fx_, skew_, cx_, 0.0, fy_, cy_, 0.0, 0.0, 1.0;
  return k;
}

Eigen::Vector3d Camera::Centre() const { return -(rotation_.transpose() * translation_); }

Eigen::Vector3d Camera::OpticalAxis() const { return rotation_.row(2).transpose(); }

void Camera::set_name(std::string name) { name_ = std::move(name); }

void Camera::set_image_size(int width, int height) {
  Camera c = *this;
  c.width_ = width;
  c.height_ = height;
  c.Validate();
  *this = std::move(c);
}

void Camera::set_intrinsics(double fx, double fy, double cx, double cy, double skew) {
  Camera c = *this;
  c.fx_ = fx;
  c.fy_ = fy;
  c.cx_ = cx;
  c.cy_ = cy;
  c.skew_ = skew;
  c.Validate();
  *this = std::move(c);
}

void Camera::set_K(const Eigen::Matrix3d& K) {
  if (!K.allFinite()) Fail(name_, "camera matrix has non-finite entries");
  if (std::abs(K(1, 0)) > 1e-12 || std::abs(K(2, 0)) > 1e-12 || std::abs(K(2, 1)) > 1e-12 ||
      std::abs(K(2, 2) - 1.0) > 1e-12) {
    Fail(name_, "camera matrix must have the form [[fx, skew, cx], [0, fy, cy], [0, 0, 1]]");
  }
  set_intrinsics(K(0, 0), K(1, 1), K(0, 2), K(1, 2), K(0, 1));
}

void Camera::set_distortion(DistortionModel model, std::vector<double> coefficients) {
  Camera c = *this;
  c.model_ = model;
  c.distortion_ = std::move(coefficients);
  c.Validate();
  c.UpdateMonotoneRadius();
  *this = std::move(c);
}

void Camera::set_pose(const Eigen::Matrix3d& rotation, const Eigen::Vector3d& translation) {
  Camera c = *this;
  c.rotation_ = rotation;
  c.translation_ = translation;
  c.Validate();
  *this = std::move(c);
}

void Camera::set_line_delay(double line_delay_s) {
  if (!std::isfinite(line_delay_s) || line_delay_s < 0.0 || line_delay_s > 1e-3) {
    Fail(name_, "rolling-shutter line delay must be 0–1000 µs per row, got " +
                    FormatNumber(1e6 * line_delay_s) + " µs");
  }
  line_delay_s_ = line_delay_s;
}

void Camera::Validate() const {
  if (width_ < 0 || height_ < 0 || ((width_ == 0) != (height_ == 0))) {
    Fail(name_, "image size must be positive (or 0×0 for unknown), got " + std::to_string(width_) +
                    "×" + std::to_string(height_));
  }
  if (!std::isfinite(fx_) || !std::isfinite(fy_) || !(fx_ > 0.0) || !(fy_ > 0.0)) {
    Fail(name_,
         "focal lengths must be positive and finite, got fx = " + Num(fx_) + ", fy = " + Num(fy_));
  }
  if (!std::isfinite(cx_) || !std::isfinite(cy_) || !std::isfinite(skew_)) {
    Fail(name_, "principal point and skew must be finite");
  }
  if (!IsValidDistortionCount(model_, distortion_.size())) {
    Fail(name_, std::string("the ") + ToString(model_) + " model takes " +
                    (model_ == DistortionModel::kFisheye ? "4" : "4, 5 or 8") +
                    " distortion coefficients, got " + std::to_string(distortion_.size()));
  }
  for (double v : distortion_) {
    if (!std::isfinite(v)) Fail(name_, "distortion coefficients must be finite");
  }
  if (!rotation_.allFinite() || !translation_.allFinite()) {
    Fail(name_, "rotation and translation must be finite");
  }
  if (!IsRotationMatrix(rotation_, 1e-6)) {
    Fail(name_, "rotation is not orthonormal with determinant +1 (tolerance 1e-6)");
  }
}

void Camera::UpdateMonotoneRadius() {
  const Coeffs c = Pad(distortion_);
  if (model_ == DistortionModel::kFisheye) {
    const double half_pi = 0.5 * std::numbers::pi;
    const int steps = static_cast<int>(std::ceil(half_pi / kScanStep));
    double f, df;
    for (int i = 1; i <= steps; ++i) {
      const double theta = std::min(half_pi, i * kScanStep);
      FisheyeMap(c.d, theta, &f, &df);
      if (!(df > 0.0)) {
        double lo = (i - 1) * kScanStep, hi = theta;
        for (int b = 0; b < 80; ++b) {
          const double mid = 0.5 * (lo + hi);
          FisheyeMap(c.d, mid, &f, &df);
          (df > 0.0 ? lo : hi) = mid;
        }
        FisheyeMap(c.d, lo, &f, &df);
        monotone_radius_ = std::tan(lo);
        max_distorted_radius_ = f;
        return;
      }
    }
    FisheyeMap(c.d, half_pi, &f, &df);
    monotone_radius_ = kInf;
    max_distorted_radius_ = f;
    return;
  }
  const int steps = static_cast<int>(std::ceil(kRadTanSearchRadius / kScanStep));
  double f, df, den;
  for (int i = 1; i <= steps; ++i) {
    const double r = i * kScanStep;
    RadialMap(c.d, r, &f, &df, &den);
    if (!(df > 0.0) || !(den > 0.0)) {
      double lo = (i - 1) * kScanStep, hi = r;
      for (int b = 0; b < 80; ++b) {
        const double mid = 0.5 * (lo + hi);
        RadialMap(c.d, mid, &f, &df, &den);
        (df > 0.0 && den > 0.0 ? lo : hi) = mid;
      }
      RadialMap(c.d, lo, &f, &df, &den);
      monotone_radius_ = lo;
      max_distorted_radius_ = f;
      return;
    }
  }
  monotone_radius_ = kInf;
  max_distorted_radius_ = kInf;
}

Eigen::Vector2d Camera::DistortToPixel(const Eigen::Vector2d& normalized,
                                       Eigen::Matrix2d* J) const {
  const Coeffs c = Pad(distortion_);
  Eigen::Matrix2d Jd;
  const Eigen::Vector2d nd =
      DistortWithJacobian(model_, c.d, normalized.x(), normalized.y(), J ? &Jd : nullptr);
  if (J) {
    Eigen::Matrix2d A;
    A << fx_, skew_, 0.0, fy_;
    *J = A * Jd;
  }
  return {fx_ * nd.x() + skew_ * nd.y() + cx_, fy_ * nd.y() + cy_};
}

std::optional<Eigen::Vector2d> Camera::ProjectCamera(const Eigen::Vector3d& X_cam,
                                                     Eigen::Matrix<double, 2, 3>* J_cam) const {
  if (!X_cam.allFinite() || !(X_cam.z() > 0.0)) return std::nullopt;
  const double iz = 1.0 / X_cam.z();
  const Eigen::Vector2d n(X_cam.x() * iz, X_cam.y() * iz);
  if (std::isfinite(monotone_radius_) && n.norm() > monotone_radius_) return std::nullopt;
  if (!J_cam) return DistortToPixel(n);
  Eigen::Matrix2d Jp;
  const Eigen::Vector2d pixel = DistortToPixel(n, &Jp);
  Eigen::Matrix<double, 2, 3> Jn;
  Jn << iz, 0.0, -n.x() * iz, 0.0, iz, -n.y() * iz;
  *J_cam = Jp * Jn;
  return pixel;
}

std::optional<Eigen::Vector2d> Camera::Project(const Eigen::Vector3d& X_world,
                                               Eigen::Matrix<double, 2, 3>* J_world) const {
  if (!J_world) return ProjectCamera(WorldToCamera(X_world));
  Eigen::Matrix<double, 2, 3> J_cam;
  const auto pixel = ProjectCamera(WorldToCamera(X_world), &J_cam);
  if (pixel) *J_world = J_cam * rotation_;
  return pixel;
}

std::optional<Eigen::Vector2d> Camera::Undistort(const Eigen::Vector2d& pixel) const {
  if (!pixel.allFinite()) return std::nullopt;
  const double yd = (pixel.y() - cy_) / fy_;
  const double xd = (pixel.x() - cx_ - skew_ * yd) / fx_;
  const double rd = std::hypot(xd, yd);
  if (rd == 0.0) return Eigen::Vector2d::Zero();
  if (!(rd < max_distorted_radius_)) return std::nullopt;
  const Coeffs c = Pad(distortion_);

  if (model_ == DistortionModel::kFisheye) {
    const double theta_hi =
        std::isfinite(monotone_radius_) ? std::atan(monotone_radius_) : 0.5 * std::numbers::pi;
    const double theta = SolveIncreasing(
        [&](double t, double* f, double* df) { FisheyeMap(c.d, t, f, df); }, rd, 0.0, theta_hi, rd);
    if (!(theta < 0.5 * std::numbers::pi)) return std::nullopt;
    const double r = std::tan(theta);
    const Eigen::Vector2d n(xd * r / rd, yd * r / rd);
    const Eigen::Vector2d check = DistortWithJacobian(model_, c.d, n.x(), n.y(), nullptr);
    if (!((check - Eigen::Vector2d(xd, yd)).norm() <= 1e-12 * std::max(1.0, rd))) {
      return std::nullopt;
    }
    return n;
  }

  // Radial part first: r on the monotone branch with f(r) = rd.
  double hi = monotone_radius_;
  if (!std::isfinite(hi)) {
    hi = std::max(1.0, 2.0 * rd);
    double f, df, den;
    RadialMap(c.d, hi, &f, &df, &den);
    while (f < rd && hi < 1e8) {
      hi *= 2.0;
      RadialMap(c.d, hi, &f, &df, &den);
    }
    if (!(f >= rd)) return std::nullopt;
  }
  const double r = SolveIncreasing(
      [&](double rr, double* f, double* df) {
        double den;
        RadialMap(c.d, rr, f, df, &den);
      },
      rd, 0.0, hi, rd);
  Eigen::Vector2d n(xd * r / rd, yd * r / rd);

  // Then 2-D Newton for the tangential terms, with step halving on a residual increase.
  const Eigen::Vector2d target(xd, yd);
  Eigen::Matrix2d J;
  Eigen::Vector2d res = DistortWithJacobian(model_, c.d, n.x(), n.y(), &J) - target;
  for (int it = 0; it < 100; ++it) {
    const double det = J.determinant();
    if (!(std::abs(det) > 1e-300)) break;
    const Eigen::Vector2d step = J.inverse() * res;
    double lambda = 1.0;
    Eigen::Vector2d next;
    Eigen::Matrix2d J_next;
    Eigen::Vector2d res_next;
    for (int h = 0; h < 40; ++h) {
      next = n - lambda * step;
      res_next = DistortWithJacobian(model_, c.d, next.x(), next.y(), &J_next) - target;
      if (res_next.norm() <= res.norm()) break;
      lambda *= 0.5;
    }
    const bool tiny = (next - n).norm() <= 1e-16 * std::max(1.0, n.norm());
    const bool stalled = !(res_next.norm() < res.norm());
    if (res_next.norm() <= res.norm()) {
      n = next;
      J = J_next;
      res = res_next;
    }
    if (tiny || stalled || res.norm() == 0.0) break;
  }
  if (!(res.norm() <= 1e-12 * std::max(1.0, rd))) return std::nullopt;
  if (std::isfinite(monotone_radius_) && n.norm() > monotone_radius_ * (1.0 + 1e-9)) {
    return std::nullopt;
  }
  if (!(J.determinant() > 0.0)) return std::nullopt;
  return n;
}

std::optional<Ray> Camera::UndistortToRay(const Eigen::Vector2d& pixel) const {
  const auto n = Undistort(pixel);
  if (!n) return std::nullopt;
  const Eigen::Vector3d dir_cam = Eigen::Vector3d(n->x(), n->y(), 1.0).normalized();
  return Ray{Centre(), rotation_.transpose() * dir_cam};
}

}  // namespace kt
