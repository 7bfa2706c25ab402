// Tests of the camera model: closed-form projections, an independent transcription of the
// OpenCV formulas, analytic Jacobians against finite differences and a forward-mode dual number,
// undistortion round trips over whole images, fold-over detection, validation, and Rodrigues.
#include "kinetrace/core/camera.h"

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/caliscope.h"
#include "kinetrace/core/io/opencv_yaml.h"
#include "kinetrace/core/rotation.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <vector>

namespace kt {
namespace {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;

Camera MakeCamera(DistortionModel model, std::vector<double> dist, double skew = 0.0,
                  const Vec3& rvec = Vec3::Zero(), const Vec3& t = Vec3::Zero()) {
  return Camera("test", 1280, 720, 900.0, 905.0, 641.5, 359.25, skew, model, std::move(dist),
                RotationFromRodrigues(rvec), t);
}

// ---------------------------------------------------------------------------------------------
// Closed forms.

TEST(CameraTest, PinholeProjectionIsFxXOverZPlusCx) {
  Camera cam("pin", 640, 480, 800.0, 820.0, 320.0, 240.0, 0.0, DistortionModel::kRadialTangential,
             {0, 0, 0, 0});
  const auto p = cam.Project(Vec3(0.1, -0.2, 2.0));
  ASSERT_TRUE(p.has_value());
  EXPECT_NEAR(p->x(), 800.0 * 0.05 + 320.0, 1e-12);
  EXPECT_NEAR(p->y(), 820.0 * -0.1 + 240.0, 1e-12);
}

TEST(CameraTest, OneRadialTermScalesByOnePlusK1RSquared) {
  Camera cam("k1", 640, 480, 800.0, 820.0, 320.0, 240.0, 0.0, DistortionModel::kRadialTangential,
             {0.1, 0, 0, 0, 0});
  const auto p = cam.Project(Vec3(0.1, -0.2, 2.0));
  ASSERT_TRUE(p.has_value());
  // x = 0.05, y = −0.1, r² = 0.0125, 1 + k1 r² = 1.00125.
  EXPECT_NEAR(p->x(), 360.05, 1e-10);
  EXPECT_NEAR(p->y(), 240.0 - 82.0 * 1.00125, 1e-10);
}

TEST(CameraTest, PoseMapsWorldToCamera) {
  // Camera at world (1, 2, 3) looking along world +z with no rotation: t = −C.
  Camera cam("pose", 640, 480, 500.0, 500.0, 320.0, 240.0, 0.0, DistortionModel::kRadialTangential,
             {0, 0, 0, 0}, Eigen::Matrix3d::Identity(), Vec3(-1.0, -2.0, -3.0));
  EXPECT_TRUE(cam.Centre().isApprox(Vec3(1.0, 2.0, 3.0)));
  const auto p = cam.Project(Vec3(1.5, 2.0, 5.0));  // (0.5, 0, 2) in the camera
  ASSERT_TRUE(p.has_value());
  EXPECT_NEAR(p->x(), 320.0 + 500.0 * 0.25, 1e-12);
  EXPECT_NEAR(p->y(), 240.0, 1e-12);
}

// The OpenCV formulas (cv::projectPoints, cv::fisheye::projectPoints), written out here with
// explicit powers, independently of the library's Horner-form templates.
Vec2 ReferenceRadTan(const double* c, double skew, double fx, double fy, double cx, double cy,
                     const Vec3& Xc) {
  const double x = Xc.x() / Xc.z(), y = Xc.y() / Xc.z();
  const double r2 = x * x + y * y, r4 = r2 * r2, r6 = r4 * r2;
  const double k1 = c[0], k2 = c[1], p1 = c[2], p2 = c[3], k3 = c[4], k4 = c[5], k5 = c[6],
               k6 = c[7];
  const double radial = (1 + k1 * r2 + k2 * r4 + k3 * r6) / (1 + k4 * r2 + k5 * r4 + k6 * r6);
  const double xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
  const double yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
  return {fx * xd + skew * yd + cx, fy * yd + cy};
}

Vec2 ReferenceFisheye(const double* k, double fx, double fy, double cx, double cy, const Vec3& Xc) {
  const double a = Xc.x() / Xc.z(), b = Xc.y() / Xc.z();
  const double r = std::sqrt(a * a + b * b);
  const double th = std::atan(r);
  const double th_d = th * (1 + k[0] * std::pow(th, 2) + k[1] * std::pow(th, 4) +
                            k[2] * std::pow(th, 6) + k[3] * std::pow(th, 8));
  const double xd = th_d / r * a, yd = th_d / r * b;
  return {fx * xd + cx, fy * yd + cy};
}

TEST(CameraTest, MatchesIndependentOpenCvFormulaRational8WithSkewAndPose) {
  const double c[8] = {0.12, -0.05, 0.001, -0.002, 0.01, 0.03, -0.004, 0.002};
  const Vec3 rvec(0.2, -0.3, 0.1), t(0.1, -0.05, 1.5);
  const Camera cam =
      MakeCamera(DistortionModel::kRadialTangential, std::vector<double>(c, c + 8), 0.7, rvec, t);
  const Eigen::Matrix3d R = RotationFromRodrigues(rvec);
  for (const Vec3& X : {Vec3(0.0, 0.0, 0.0), Vec3(0.3, -0.2, 0.4), Vec3(-0.5, 0.4, 1.0)}) {
    const auto p = cam.Project(X);
    ASSERT_TRUE(p.has_value());
    const Vec2 ref = ReferenceRadTan(c, 0.7, 900.0, 905.0, 641.5, 359.25, R * X + t);
    EXPECT_NEAR((*p - ref).norm(), 0.0, 1e-9) << X.transpose();
  }
}

TEST(CameraTest, MatchesIndependentOpenCvFormulaFisheye) {
  const double k[4] = {0.05, -0.01, 0.002, -0.0005};
  const Camera cam = MakeCamera(DistortionModel::kFisheye, std::vector<double>(k, k + 4));
  for (const Vec3& X : {Vec3(0.3, -0.2, 1.0), Vec3(-1.5, 0.9, 1.0), Vec3(2.0, 2.0, 0.5)}) {
    const auto p = cam.Project(X);
    ASSERT_TRUE(p.has_value());
    EXPECT_NEAR((*p - ReferenceFisheye(k, 900.0, 905.0, 641.5, 359.25, X)).norm(), 0.0, 1e-9);
  }
  // On the optical axis the series branch must give the principal point exactly.
  const auto centre = cam.Project(Vec3(0.0, 0.0, 3.0));
  ASSERT_TRUE(centre.has_value());
  EXPECT_DOUBLE_EQ(centre->x(), 641.5);
  EXPECT_DOUBLE_EQ(centre->y(), 359.25);
}

TEST(CameraTest, PointsBehindOrOnThePlaneOfTheCameraHaveNoImage) {
  const Camera cam = MakeCamera(DistortionModel::kRadialTangential, {0.1, 0, 0, 0});
  EXPECT_FALSE(cam.Project(Vec3(0.1, 0.1, -1.0)).has_value());
  EXPECT_FALSE(cam.Project(Vec3(0.1, 0.1, 0.0)).has_value());
  EXPECT_FALSE(cam.Project(Vec3(NAN, 0.1, 1.0)).has_value());
  EXPECT_TRUE(cam.Project(Vec3(0.1, 0.1, 1e-3)).has_value());
}

// ---------------------------------------------------------------------------------------------
// Jacobians.

std::vector<Camera> JacobianCameras() {
  const Vec3 rvec(0.3, -0.4, 0.25), t(0.2, -0.1, 2.0);
  return {
      MakeCamera(DistortionModel::kRadialTangential, {-0.2, 0.05, 0.001, -0.002}, 0.5, rvec, t),
      MakeCamera(DistortionModel::kRadialTangential,
                 {-0.3320992998866297, 0.04641968621160267, -0.004295771569519648,
                  0.004113240100199701, 0.0665682301495769},
                 0.0, rvec, t),
      MakeCamera(DistortionModel::kRadialTangential,
                 {0.12, -0.05, 0.001, -0.002, 0.01, 0.03, -0.004, 0.002}, 1.2, rvec, t),
      MakeCamera(DistortionModel::kFisheye, {0.05, -0.01, 0.002, -0.0005}, 0.0, rvec, t),
  };
}

TEST(CameraTest, AnalyticJacobianMatchesCentralDifferences) {
  const std::vector<Vec3> points = {Vec3(0.1, 0.2, 0.3), Vec3(-0.6, 0.4, -0.2),
                                    Vec3(0.5, -0.5, 0.8), Vec3(-0.2, 0.0, 0.0)};
  for (const Camera& cam : JacobianCameras()) {
    for (const Vec3& X : points) {
      Eigen::Matrix<double, 2, 3> J;
      const auto p = cam.Project(X, &J);
      ASSERT_TRUE(p.has_value());
      Eigen::Matrix<double, 2, 3> fd;
      const double h = 1e-6;
      for (int k = 0; k < 3; ++k) {
        Vec3 a = X, b = X;
        a[k] += h;
        b[k] -= h;
        fd.col(k) = (*cam.Project(a) - *cam.Project(b)) / (2.0 * h);
      }
      const double rel = (J - fd).norm() / J.norm();
      EXPECT_LE(rel, 1e-6) << ToString(cam.model()) << " at " << X.transpose();
    }
  }
}

// A minimal forward-mode dual number: proves the templates compile and differentiate with a
// non-double scalar (as ceres::Jet will) and checks the analytic Jacobian exactly.
struct Dual {
  double a = 0.0;
  double v[3] = {0.0, 0.0, 0.0};
  Dual() = default;
  explicit Dual(double x) : a(x) {}
};
Dual operator+(const Dual& x, const Dual& y) {
  Dual r(x.a + y.a);
  for (int i = 0; i < 3; ++i) r.v[i] = x.v[i] + y.v[i];
  return r;
}
Dual operator*(const Dual& x, const Dual& y) {
  Dual r(x.a * y.a);
  for (int i = 0; i < 3; ++i) r.v[i] = x.v[i] * y.a + x.a * y.v[i];
  return r;
}
Dual operator/(const Dual& x, const Dual& y) {
  Dual r(x.a / y.a);
  for (int i = 0; i < 3; ++i) r.v[i] = (x.v[i] * y.a - x.a * y.v[i]) / (y.a * y.a);
  return r;
}
bool operator<(const Dual& x, const Dual& y) { return x.a < y.a; }
bool operator>(const Dual& x, const Dual& y) { return x.a > y.a; }
Dual sqrt(const Dual& x) {
  Dual r(std::sqrt(x.a));
  for (int i = 0; i < 3; ++i) r.v[i] = x.v[i] / (2.0 * r.a);
  return r;
}
Dual atan(const Dual& x) {
  Dual r(std::atan(x.a));
  for (int i = 0; i < 3; ++i) r.v[i] = x.v[i] / (1.0 + x.a * x.a);
  return r;
}

TEST(CameraTest, TemplateDifferentiatesWithDualNumbersLikeTheAnalyticJacobian) {
  for (const Camera& cam : JacobianCameras()) {
    const Dual intr[5] = {Dual(cam.fx()), Dual(cam.fy()), Dual(cam.cx()), Dual(cam.cy()),
                          Dual(cam.skew())};
    std::vector<Dual> d;
    for (double c : cam.distortion()) d.emplace_back(c);
    // Includes the optical axis, where the fisheye template takes its series branch.
    for (const Vec3& Xc : {Vec3(0.3, -0.2, 1.1), Vec3(0.0, 0.0, 2.0), Vec3(-0.4, 0.3, 0.9)}) {
      Dual X[3] = {Dual(Xc.x()), Dual(Xc.y()), Dual(Xc.z())};
      for (int i = 0; i < 3; ++i) X[i].v[i] = 1.0;
      Dual px[2];
      ASSERT_TRUE(
          ProjectCameraPoint(intr, cam.model(), d.data(), static_cast<int>(d.size()), X, px));
      Eigen::Matrix<double, 2, 3> J;
      const auto p = cam.ProjectCamera(Xc, &J);
      ASSERT_TRUE(p.has_value());
      EXPECT_NEAR(px[0].a, p->x(), 1e-9);
      EXPECT_NEAR(px[1].a, p->y(), 1e-9);
      for (int k = 0; k < 3; ++k) {
        EXPECT_NEAR(px[0].v[k], J(0, k), 1e-9 * J.norm());
        EXPECT_NEAR(px[1].v[k], J(1, k), 1e-9 * J.norm());
      }
    }
    Dual behind[3] = {Dual(0.1), Dual(0.1), Dual(-1.0)};
    Dual px[2];
    EXPECT_FALSE(
        ProjectCameraPoint(intr, cam.model(), d.data(), static_cast<int>(d.size()), behind, px));
  }
}

// ---------------------------------------------------------------------------------------------
// Undistortion round trips over whole images.

// A dense grid over the image area [−0.5, w − 0.5] × [−0.5, h − 0.5] (every `step` px, plus the
// four borders and exact corners).
std::vector<Vec2> ImageGrid(const Camera& cam, double step) {
  std::vector<Vec2> out;
  const double x1 = cam.width() - 0.5, y1 = cam.height() - 0.5;
  for (double y = -0.5;; y += step) {
    const double yy = std::min(y, y1);
    for (double x = -0.5;; x += step) {
      out.emplace_back(std::min(x, x1), yy);
      if (x >= x1) break;
    }
    if (y >= y1) break;
  }
  return out;
}

// OpenCV's cv::undistortPoints iteration (fixed point x ← (x_d − Δ_tangential)/g, 5 iterations
// by default), to quantify how much better the Newton solve is.
Vec2 OpenCvFixedPointUndistort(const Camera& cam, const Vec2& pixel, int iterations) {
  double c[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  for (std::size_t i = 0; i < cam.distortion().size(); ++i) c[i] = cam.distortion()[i];
  const double yd = (pixel.y() - cam.cy()) / cam.fy();
  const double xd = (pixel.x() - cam.cx() - cam.skew() * yd) / cam.fx();
  double x = xd, y = yd;
  for (int it = 0; it < iterations; ++it) {
    const double r2 = x * x + y * y;
    const double icdist =
        (1 + ((c[7] * r2 + c[6]) * r2 + c[5]) * r2) / (1 + ((c[4] * r2 + c[1]) * r2 + c[0]) * r2);
    const double dx = 2 * c[2] * x * y + c[3] * (r2 + 2 * x * x);
    const double dy = c[2] * (r2 + 2 * y * y) + 2 * c[3] * x * y;
    x = (xd - dx) * icdist;
    y = (yd - dy) * icdist;
  }
  return {x, y};
}

struct RoundTrip {
  double max_error_px = 0.0;
  std::size_t failures = 0;
  std::size_t points = 0;
  double opencv_max_error_px = 0.0;
};

RoundTrip CheckRoundTrip(const Camera& cam) {
  RoundTrip r;
  for (const Vec2& p : ImageGrid(cam, 4.0)) {
    ++r.points;
    const auto n = cam.Undistort(p);
    if (!n) {
      ++r.failures;
      continue;
    }
    r.max_error_px = std::max(r.max_error_px, (cam.DistortToPixel(*n) - p).norm());
    if (cam.model() == DistortionModel::kRadialTangential) {
      const Vec2 cv = OpenCvFixedPointUndistort(cam, p, 5);
      r.opencv_max_error_px = std::max(r.opencv_max_error_px, (cam.DistortToPixel(cv) - p).norm());
    }
  }
  return r;
}

void ExpectRoundTrip(const Camera& cam, const std::string& label) {
  const RoundTrip r = CheckRoundTrip(cam);
  std::printf("  %-28s %zu pixels, max |Project(Undistort(p)) - p| = %.3g px", label.c_str(),
              r.points, r.max_error_px);
  if (cam.model() == DistortionModel::kRadialTangential) {
    std::printf(" (OpenCV's 5-iteration fixed point: %.3g px)", r.opencv_max_error_px);
  }
  std::printf("\n");
  EXPECT_EQ(r.failures, 0u) << label;
  EXPECT_LE(r.max_error_px, 1e-9) << label;
}

TEST(CameraTest, UndistortRoundTripOverWholeImageCaliscopeCameras) {
  const Rig rig =
      ReadCaliscopeCameras(testing::SharedData("camera/caliscope_4cam_charuco/camera_array.toml"));
  ASSERT_EQ(rig.size(), 4u);
  for (const Camera& cam : rig.cameras()) ExpectRoundTrip(cam, "caliscope " + cam.name());
}

TEST(CameraTest, UndistortRoundTripOverWholeImageOpenCvTutorialCamera) {
  const Camera cam = ReadOpenCvYamlCamera(
      testing::SharedData("camera/opencv_charuco_tutorial/tutorial_camera_charuco.yml"));
  ExpectRoundTrip(cam, "opencv tutorial (k3 = 2.95)");
}

TEST(CameraTest, UndistortRoundTripOverWholeImageSyntheticModels) {
  ExpectRoundTrip(MakeCamera(DistortionModel::kRadialTangential, {-0.25, 0.07, 0.002, -0.001}),
                  "4 coefficients");
  ExpectRoundTrip(MakeCamera(DistortionModel::kRadialTangential,
                             {2.5, 1.2, 0.0015, -0.001, 0.05, 2.8, 2.1, 0.3}, 0.8),
                  "8 coefficients (rational)");
  ExpectRoundTrip(MakeCamera(DistortionModel::kFisheye, {0.05, -0.01, 0.002, -0.0005}), "fisheye");
  // A wide fisheye: f = 500 px on 1280×720, corners ≈ 80° off-axis.
  ExpectRoundTrip(Camera("wide", 1280, 720, 500.0, 500.0, 640.0, 360.0, 0.0,
                         DistortionModel::kFisheye, {0.05, -0.01, 0.002, -0.0005}),
                  "wide fisheye");
}

TEST(CameraTest, UndistortedPixelLiesOnItsRay) {
  const Camera cam =
      MakeCamera(DistortionModel::kRadialTangential, {-0.3, 0.05, 0.001, -0.002, 0.06}, 0.0,
                 Vec3(0.1, 0.2, -0.3), Vec3(0.3, 0.1, 2.5));
  for (const Vec2& p : {Vec2(10.0, 700.0), Vec2(641.5, 359.25), Vec2(1200.0, 20.0)}) {
    const auto ray = cam.UndistortToRay(p);
    ASSERT_TRUE(ray.has_value());
    EXPECT_NEAR(ray->direction.norm(), 1.0, 1e-15);
    EXPECT_TRUE(ray->origin.isApprox(cam.Centre(), 1e-15));
    const auto back = cam.Project(ray->origin + 3.0 * ray->direction);
    ASSERT_TRUE(back.has_value());
    EXPECT_LE((*back - p).norm(), 1e-9);
  }
}

// ---------------------------------------------------------------------------------------------
// Fold-over.

TEST(CameraTest, DetectsRadialFoldOverAndRefusesPixelsBeyondIt) {
  // f(r) = r (1 − r²/2) increases up to r = √(2/3), where f = √(2/3)·2/3 ≈ 0.544; the image
  // corners sit at a distorted radius ≈ 1.22, so the far part of this image has no preimage.
  const Camera cam("fold", 1280, 720, 600.0, 600.0, 640.0, 360.0, 0.0,
                   DistortionModel::kRadialTangential, {-0.5, 0, 0, 0});
  EXPECT_NEAR(cam.monotone_radius(), std::sqrt(2.0 / 3.0), 1e-12);
  EXPECT_NEAR(cam.max_distorted_radius(), std::sqrt(2.0 / 3.0) * 2.0 / 3.0, 1e-12);
  EXPECT_FALSE(cam.Undistort(Vec2(0.0, 0.0)).has_value());       // corner: beyond the fold
  EXPECT_FALSE(cam.Undistort(Vec2(1279.5, 719.5)).has_value());  // corner
  const RoundTrip r = CheckRoundTrip(cam);
  std::printf("  fold-over camera: %zu of %zu grid pixels have no preimage\n", r.failures,
              r.points);
  EXPECT_GT(r.failures, r.points / 4);
  EXPECT_LT(r.failures, r.points);
  EXPECT_LE(r.max_error_px, 1e-9);  // every pixel that is inverted is inverted exactly
  // A point at r = 1.2 lies beyond the fold: the polynomial would put it at distorted radius
  // 0.336, well inside the image, but it is reported as having no image.
  EXPECT_FALSE(cam.Project(Vec3(1.2, 0.0, 1.0)).has_value());
  const auto inside = cam.Project(Vec3(0.8, 0.0, 1.0));
  ASSERT_TRUE(inside.has_value());
  EXPECT_NEAR(inside->x(), 640.0 + 600.0 * 0.8 * (1.0 - 0.5 * 0.64), 1e-9);
}

TEST(CameraTest, DetectsFisheyeFoldOver) {
  // θ_d' = 1 − 0.9 θ² vanishes at θ = 1/√0.9.
  const Camera cam("fishfold", 1280, 720, 300.0, 300.0, 640.0, 360.0, 0.0,
                   DistortionModel::kFisheye, {-0.3, 0, 0, 0});
  const double theta = 1.0 / std::sqrt(0.9);
  EXPECT_NEAR(cam.monotone_radius(), std::tan(theta), 1e-9);
  EXPECT_NEAR(cam.max_distorted_radius(), theta * (1.0 - 0.3 * theta * theta), 1e-12);
  EXPECT_FALSE(cam.Undistort(Vec2(0.0, 0.0)).has_value());
  EXPECT_FALSE(cam.Project(Vec3(std::tan(theta + 0.05), 0.0, 1.0)).has_value());
  EXPECT_TRUE(cam.Project(Vec3(std::tan(theta - 0.05), 0.0, 1.0)).has_value());
}

TEST(CameraTest, RealCamerasDoNotFoldInsideTheirImages) {
  // For the calibrated cameras, the fold (if any) lies outside the image: every corner's
  // distorted radius is below max_distorted_radius().
  const Rig rig =
      ReadCaliscopeCameras(testing::SharedData("camera/caliscope_4cam_charuco/camera_array.toml"));
  for (const Camera& cam : rig.cameras()) {
    const double xd = std::max(cam.cx() + 0.5, cam.width() - 0.5 - cam.cx()) / cam.fx();
    const double yd = std::max(cam.cy() + 0.5, cam.height() - 0.5 - cam.cy()) / cam.fy();
    std::printf("  %s: corner distorted radius %.3f, max distorted radius %.3f\n",
                cam.name().c_str(), std::hypot(xd, yd), cam.max_distorted_radius());
    EXPECT_LT(std::hypot(xd, yd), cam.max_distorted_radius()) << cam.name();
  }
}

// ---------------------------------------------------------------------------------------------
// Validation.

TEST(CameraTest, ValidationRejectsBadValues) {
  const auto make = [](double fx, std::vector<double> dist, DistortionModel model,
                       const Eigen::Matrix3d& R, const Vec3& t, int w = 640, int h = 480) {
    return Camera("bad", w, h, fx, 500.0, 320.0, 240.0, 0.0, model, std::move(dist), R, t);
  };
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  const auto rt = DistortionModel::kRadialTangential;
  EXPECT_NO_THROW(make(500.0, {0, 0, 0, 0}, rt, I, Vec3::Zero()));
  EXPECT_THROW(make(0.0, {0, 0, 0, 0}, rt, I, Vec3::Zero()), Error);
  EXPECT_THROW(make(-5.0, {0, 0, 0, 0}, rt, I, Vec3::Zero()), Error);
  EXPECT_THROW(make(NAN, {0, 0, 0, 0}, rt, I, Vec3::Zero()), Error);
  for (std::size_t n : {0u, 3u, 6u, 7u, 9u}) {
    EXPECT_THROW(make(500.0, std::vector<double>(n, 0.0), rt, I, Vec3::Zero()), Error) << n;
  }
  EXPECT_THROW(make(500.0, {0, 0, 0, 0, 0}, DistortionModel::kFisheye, I, Vec3::Zero()), Error);
  EXPECT_THROW(make(500.0, {0, NAN, 0, 0}, rt, I, Vec3::Zero()), Error);
  Eigen::Matrix3d scaled = 1.01 * I;
  EXPECT_THROW(make(500.0, {0, 0, 0, 0}, rt, scaled, Vec3::Zero()), Error);
  Eigen::Matrix3d mirror = I;
  mirror(2, 2) = -1.0;
  EXPECT_THROW(make(500.0, {0, 0, 0, 0}, rt, mirror, Vec3::Zero()), Error);
  EXPECT_THROW(make(500.0, {0, 0, 0, 0}, rt, I, Vec3(0, INFINITY, 0)), Error);
  EXPECT_THROW(make(500.0, {0, 0, 0, 0}, rt, I, Vec3::Zero(), 0, 480), Error);
  EXPECT_THROW(make(500.0, {0, 0, 0, 0}, rt, I, Vec3::Zero(), -1, -1), Error);
  try {
    make(0.0, {0, 0, 0, 0}, rt, I, Vec3::Zero());
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'bad'"), std::string::npos) << e.what();
    EXPECT_EQ(e.kind(), Error::Kind::kBadInput);
  }
  // A failed setter leaves the camera unchanged.
  Camera cam = make(500.0, {0.1, 0, 0, 0}, rt, I, Vec3::Zero());
  EXPECT_THROW(cam.set_distortion(rt, {1, 2, 3}), Error);
  EXPECT_EQ(cam.distortion().size(), 4u);
  EXPECT_THROW(cam.set_K(Eigen::Matrix3d::Zero()), Error);
  EXPECT_EQ(cam.fx(), 500.0);
}

// ---------------------------------------------------------------------------------------------
// Rodrigues.

TEST(RotationTest, RodriguesMatchesClosedFormAboutZ) {
  for (double theta : {0.0, 1e-9, 1e-5, 0.3, 2.0, std::numbers::pi}) {
    const Eigen::Matrix3d R = RotationFromRodrigues(Vec3(0, 0, theta));
    Eigen::Matrix3d expected;
    expected << std::cos(theta), -std::sin(theta), 0, std::sin(theta), std::cos(theta), 0, 0, 0, 1;
    EXPECT_LE((R - expected).cwiseAbs().maxCoeff(), 1e-15) << theta;
  }
}

TEST(RotationTest, RodriguesRoundTripIncludingNearZeroAndNearPi) {
  const Vec3 axes[] = {Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0, 0, 1), Vec3(1, 2, -3).normalized(),
                       Vec3(-0.3, 0.9, 0.1).normalized()};
  const double pi = std::numbers::pi;
  const double angles[] = {1e-15, 1e-12,  1e-8,          9.9e-5, 1.01e-4,   0.01,      0.5,
                           1.0,   pi / 2, pi / 2 + 1e-9, 2.5,    pi - 1e-3, pi - 1e-6, pi - 1e-9};
  for (const Vec3& axis : axes) {
    for (double angle : angles) {
      const Vec3 r = angle * axis;
      const Eigen::Matrix3d R = RotationFromRodrigues(r);
      EXPECT_TRUE(IsRotationMatrix(R, 1e-14));
      EXPECT_LE((R * axis - axis).norm(), 1e-15);
      const Vec3 back = RodriguesFromRotation(R);
      EXPECT_LE((back - r).norm(), 1e-14 * std::max(angle, 1e-3) + 1e-15 * angle)
          << "angle " << angle << " axis " << axis.transpose() << " got " << back.transpose();
      if (angle < 1e-4) {
        EXPECT_LE((back - r).norm(), 1e-14 * angle) << angle;  // relative accuracy near 0
      }
      EXPECT_LE((RotationFromRodrigues(back) - R).cwiseAbs().maxCoeff(), 1e-15);
    }
    // Exactly π: r and −r are the same rotation.
    const Eigen::Matrix3d R = RotationFromRodrigues(pi * axis);
    const Vec3 back = RodriguesFromRotation(R);
    EXPECT_NEAR(back.norm(), pi, 1e-14);
    EXPECT_NEAR(std::abs(back.normalized().dot(axis)), 1.0, 1e-14);
    EXPECT_LE((RotationFromRodrigues(back) - R).cwiseAbs().maxCoeff(), 1e-15);
  }
  EXPECT_EQ(RodriguesFromRotation(Eigen::Matrix3d::Identity()), Vec3::Zero());
}

}  // namespace
}  // namespace kt
