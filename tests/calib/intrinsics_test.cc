#include "kinetrace/calib/intrinsics.h"

#include "calib_synthetic.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/opencv_yaml.h"
#include "test_support.h"

#include <gtest/gtest.h>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <random>
#include <thread>
#include <vector>

namespace kt::calib {
namespace {

using testing::Observe;
using testing::SyntheticBoard;
using testing::Ypr;

// ~`count` views of `board` by `cam` (camera frame = world here: identity pose) at random poses
// in front of it: 1–2.5 m away, centred anywhere in the view, tilted up to ±40°.
std::vector<ViewObservation> IntrinsicViews(const Board& board, const Camera& cam, int count,
                                            double sigma, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<ViewObservation> views;
  const double deg = 3.14159265358979 / 180.0;
  for (int f = 0; views.size() < static_cast<std::size_t>(count) && f < 10 * count; ++f) {
    const double depth = 1.75 + 0.75 * u(rng);
    const Eigen::Vector3d centre(0.5 * u(rng) * depth, 0.28 * u(rng) * depth, depth);
    // Board facing the camera (its −z toward −camera z), tilted.
    const Eigen::Matrix3d R = Ypr(40 * deg * u(rng), 40 * deg * u(rng), 30 * deg * u(rng));
    const Eigen::Vector3d t =
        centre - R * Eigen::Vector3d(board.Width() / 2, board.Height() / 2, 0);
    ViewObservation v = Observe(board, cam, 0, f, R, t, sigma, &rng);
    if (v.corner_ids.size() >= 12) views.push_back(std::move(v));
  }
  return views;
}

TEST(CalibrateIntrinsics, SyntheticCamerasRecoverTheLens) {
  const Board board = SyntheticBoard();
  const double sigma = 0.2;
  int cam_index = 0;
  for (Camera truth : testing::RigCameras()) {
    truth.set_pose(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
    const auto views = IntrinsicViews(board, truth, 60, sigma, 100 + cam_index);
    ASSERT_EQ(views.size(), 60u);
    IntrinsicsOptions o;
    o.camera_name = truth.name();
    const auto t0 = std::chrono::steady_clock::now();
    const IntrinsicsResult r = CalibrateIntrinsics(board, 1280, 720, views, o);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    const Camera& c = r.camera;
    const int n = 2 * r.corners_used;
    const int p = 4 + 5 + 6 * r.views_used;
    std::printf(
        "[intrinsics %s] %d views used, %d corners, fx err %.4f%% (σ %.3f px), fy err "
        "%.4f%% (σ %.3f), cx err %.3f px (σ %.3f), cy err %.3f px (σ %.3f), k1 err %.5f "
        "(σ %.5f), rms %.4f px, σ̂ %.4f px, coverage %.2f, %.0f ms\n",
        truth.name().c_str(), r.views_used, r.corners_used,
        100 * (c.fx() - truth.fx()) / truth.fx(), r.stddev.fx,
        100 * (c.fy() - truth.fy()) / truth.fy(), r.stddev.fy, c.cx() - truth.cx(), r.stddev.cx,
        c.cy() - truth.cy(), r.stddev.cy, c.distortion()[0] - truth.distortion()[0],
        r.stddev.distortion[0], r.rms_px, r.sigma_px, r.coverage, ms);
    EXPECT_TRUE(r.verdict.ok) << (r.verdict.reasons.empty() ? "" : r.verdict.reasons[0]);
    EXPECT_EQ(r.views_used, 40);  // max_views
    EXPECT_NEAR(c.fx(), truth.fx(), 1e-3 * truth.fx());
    EXPECT_NEAR(c.fy(), truth.fy(), 1e-3 * truth.fy());
    EXPECT_NEAR(c.cx(), truth.cx(), 1.0);
    EXPECT_NEAR(c.cy(), truth.cy(), 1.0);
    // Per-axis RMS consistent with the noise: σ·√((n − p)/n), within 7 %.
    const double expected = sigma * std::sqrt(static_cast<double>(n - p) / n);
    EXPECT_NEAR(r.rms_px / std::sqrt(2.0), expected, 0.07 * expected);
    EXPECT_NEAR(r.sigma_px, sigma, 0.07 * sigma);
    // True errors within 3 standard deviations, and the deviations plausible (not huge).
    EXPECT_LT(std::abs(c.fx() - truth.fx()), 3 * r.stddev.fx);
    EXPECT_LT(std::abs(c.fy() - truth.fy()), 3 * r.stddev.fy);
    EXPECT_LT(std::abs(c.cx() - truth.cx()), 3 * r.stddev.cx);
    EXPECT_LT(std::abs(c.cy() - truth.cy()), 3 * r.stddev.cy);
    for (int k = 0; k < 4; ++k) {
      EXPECT_LT(std::abs(c.distortion()[k] - truth.distortion()[k]), 3 * r.stddev.distortion[k])
          << "coefficient " << k;
    }
    EXPECT_GT(r.stddev.fx, 0.05);
    EXPECT_LT(r.stddev.fx, 1.0);
    EXPECT_EQ(r.corners_rejected, 0);
    ++cam_index;
  }
}

// Every double of a result, as bits.
std::vector<std::uint64_t> ResultBits(const IntrinsicsResult& r) {
  std::vector<std::uint64_t> bits;
  testing::AppendCameraBits(&bits, r.camera);
  testing::AppendBits(&bits, {r.rms_px, r.initial_rms_px, r.coverage, r.sigma_px, r.stddev.fx,
                              r.stddev.fy, r.stddev.cx, r.stddev.cy});
  for (double d : r.stddev.distortion) testing::AppendBits(&bits, {d});
  for (const IntrinsicsViewReport& v : r.views) {
    testing::AppendBits(&bits, {v.rms_px, static_cast<double>(v.used)});
    for (int k = 0; k < 9; ++k) testing::AppendBits(&bits, {v.board_rotation(k)});
    for (int k = 0; k < 3; ++k) testing::AppendBits(&bits, {v.board_translation(k)});
  }
  for (const CornerResidual& c : r.residuals) {
    testing::AppendBits(&bits, {c.residual.x(), c.residual.y(), static_cast<double>(c.inlier)});
  }
  return bits;
}

TEST(CalibrateIntrinsics, BitwiseReproducibleOnAnyThreadAndHeapLayout) {
  // One Ceres thread, all parameters in one buffer, a closed-form initial estimate (not
  // cv::calibrateCamera, whose results moved in the last bits with the thread and allocation
  // history) and a covariance on Eigen (not SuiteSparse on the system BLAS): the same views
  // give the same bits on the calling thread, on other threads with fragmented heaps, and on
  // two threads at once (as CalibrateFootage runs the cameras). Outliers are planted so that
  // rejection rounds (problem rebuilds) take part.
  const Board board = SyntheticBoard();
  Camera truth = testing::RigCameras()[2];
  truth.set_pose(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  auto views = IntrinsicViews(board, truth, 45, 0.2, 21);
  views[5].pixels[2] += Eigen::Vector2d(7.0, -4.0);
  IntrinsicsOptions o;
  o.max_views = 30;  // selection takes part too
  auto run = [&] { return ResultBits(CalibrateIntrinsics(board, 1280, 720, views, o)); };
  const std::vector<std::uint64_t> reference = run();
  ASSERT_GT(reference.size(), 1000u);
  EXPECT_EQ(run(), reference);
  EXPECT_EQ(testing::OnOtherThreadWithFragmentedHeap(run), reference);
  std::vector<std::uint64_t> a, b;
  std::thread ta([&] { a = testing::OnOtherThreadWithFragmentedHeap(run); });
  std::thread tb([&] { b = testing::OnOtherThreadWithFragmentedHeap(run); });
  ta.join();
  tb.join();
  EXPECT_EQ(a, reference);
  EXPECT_EQ(b, reference);
  EXPECT_EQ(run(), reference);  // after the other threads changed the heap
}

// Largest image distance between where `truth` and `est` project the same rays, over the part
// of the view IntrinsicViews covers with board centres (x/z within ±0.5, y/z within ±0.28;
// beyond it a lens model only extrapolates).
double MaxProjectionDifferencePx(const Camera& truth, const Camera& est) {
  double worst = 0.0;
  for (int i = 0; i <= 20; ++i) {
    for (int j = 0; j <= 20; ++j) {
      const Eigen::Vector3d x(0.5 * (i - 10) / 10.0, 0.28 * (j - 10) / 10.0, 1.0);
      const auto pt = truth.ProjectCamera(x);
      const auto pe = est.ProjectCamera(x);
      if (!pt || pt->x() < 0 || pt->y() < 0 || pt->x() > 1279 || pt->y() > 719) continue;
      if (!pe) return std::numeric_limits<double>::infinity();
      worst = std::max(worst, (*pt - *pe).norm());
    }
  }
  return worst;
}

// The fisheye model (cv::fisheye::calibrate as the start, then the same refinement): a wide
// lens with all four equidistant coefficients, recovered from noisy synthetic views.
TEST(CalibrateIntrinsics, FisheyeLensIsRecovered) {
  const Board board = SyntheticBoard();
  const double sigma = 0.05;
  const Camera truth("F", 1280, 720, 600.0, 600.6, 642.1, 357.4, 0.0, DistortionModel::kFisheye,
                     {0.05, -0.02, 0.01, -0.003}, Eigen::Matrix3d::Identity(),
                     Eigen::Vector3d::Zero());
  const auto views = IntrinsicViews(board, truth, 60, sigma, 7);
  ASSERT_EQ(views.size(), 60u);
  IntrinsicsOptions o;
  o.model = DistortionModel::kFisheye;
  o.distortion_count = 4;
  const IntrinsicsResult r = CalibrateIntrinsics(board, 1280, 720, views, o);
  const Camera& c = r.camera;
  ASSERT_EQ(c.model(), DistortionModel::kFisheye);
  ASSERT_EQ(c.distortion().size(), 4u);
  const double diff = MaxProjectionDifferencePx(truth, c);
  std::printf(
      "[intrinsics fisheye] fx err %.4f%%, fy err %.4f%%, pp err %.3f px, rms %.4f px, "
      "projections within %.3f px\n",
      100 * (c.fx() / truth.fx() - 1), 100 * (c.fy() / truth.fy() - 1),
      std::hypot(c.cx() - truth.cx(), c.cy() - truth.cy()), r.rms_px, diff);
  EXPECT_TRUE(r.verdict.ok) << (r.verdict.reasons.empty() ? "" : r.verdict.reasons[0]);
  EXPECT_NEAR(c.fx(), truth.fx(), 1e-3 * truth.fx());
  EXPECT_NEAR(c.fy(), truth.fy(), 1e-3 * truth.fy());
  EXPECT_NEAR(c.cx(), truth.cx(), 1.0);
  EXPECT_NEAR(c.cy(), truth.cy(), 1.0);
  EXPECT_LT(std::abs(c.fx() - truth.fx()), 3 * r.stddev.fx);
  EXPECT_LT(std::abs(c.cx() - truth.cx()), 3 * r.stddev.cx);
  EXPECT_LT(std::abs(c.cy() - truth.cy()), 3 * r.stddev.cy);
  EXPECT_LT(diff, 0.4);
  // The noise estimate (per axis, from the residuals and the degrees of freedom) is σ.
  EXPECT_NEAR(r.sigma_px, sigma, 0.1 * sigma);
  // The radial–tangential model cannot follow this lens as well (the test can fail).
  IntrinsicsOptions rt;
  rt.distortion_count = 4;
  const IntrinsicsResult wrong = CalibrateIntrinsics(board, 1280, 720, views, rt);
  const double wrong_diff = MaxProjectionDifferencePx(truth, wrong.camera);
  std::printf("[intrinsics fisheye] radial-tangential fit of the same views: within %.3f px\n",
              wrong_diff);
  EXPECT_GT(wrong_diff, 2.0 * diff);
}

// fix_principal_point and fix_aspect_ratio hold exactly, also when the lens does not obey them,
// and leave a lens that does obey them as well recovered as the free fit.
TEST(CalibrateIntrinsics, PrincipalPointAndAspectRatioConstraints) {
  const Board board = SyntheticBoard();
  const double centre_x = (1280 - 1) / 2.0, centre_y = (720 - 1) / 2.0;
  const Camera obeying("P", 1280, 720, 900.0, 900.0, centre_x, centre_y, 0.0,
                       DistortionModel::kRadialTangential, {-0.2, 0.05, 0.0, 0.0, 0.0},
                       Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  IntrinsicsOptions fixed;
  fixed.fix_principal_point = true;
  fixed.fix_aspect_ratio = true;
  const auto views = IntrinsicViews(board, obeying, 60, 0.05, 11);
  ASSERT_EQ(views.size(), 60u);
  const IntrinsicsResult r = CalibrateIntrinsics(board, 1280, 720, views, fixed);
  EXPECT_EQ(r.camera.cx(), centre_x);
  EXPECT_EQ(r.camera.cy(), centre_y);
  EXPECT_DOUBLE_EQ(r.camera.fy(), r.camera.fx());
  EXPECT_NEAR(r.camera.fx(), 900.0, 0.5e-3 * 900.0);
  EXPECT_LT(MaxProjectionDifferencePx(obeying, r.camera), 0.15);
  const IntrinsicsResult free_fit = CalibrateIntrinsics(board, 1280, 720, views, {});
  EXPECT_NEAR(free_fit.camera.fx(), 900.0, 1e-3 * 900.0);
  EXPECT_LE(r.stddev.fx, free_fit.stddev.fx);  // fewer free parameters, no less certain
  // A lens off-centre by (1.8, −1.3) px with fy/fx = 1.001: the constraints still hold.
  Camera off = testing::RigCameras()[0];
  off.set_pose(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  const auto off_views = IntrinsicViews(board, off, 60, 0.2, 12);
  const IntrinsicsResult c = CalibrateIntrinsics(board, 1280, 720, off_views, fixed);
  EXPECT_EQ(c.camera.cx(), centre_x);
  EXPECT_EQ(c.camera.cy(), centre_y);
  EXPECT_DOUBLE_EQ(c.camera.fy(), c.camera.fx());
}

TEST(CalibrateIntrinsics, RejectsOutliersAndDegenerateViews) {
  const Board board = SyntheticBoard();
  Camera truth = testing::RigCameras()[0];
  truth.set_pose(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  auto views = IntrinsicViews(board, truth, 30, 0.2, 7);
  // Gross corner errors in two views.
  views[3].pixels[5] += Eigen::Vector2d(15.0, -9.0);
  views[11].pixels[0] += Eigen::Vector2d(-6.0, 8.0);
  // A duplicate (same pose, one corner less), a collinear view, a view with too few corners.
  ViewObservation dup = views[4];
  dup.frame = 1000;
  dup.corner_ids.pop_back();
  dup.pixels.pop_back();
  views.push_back(dup);
  ViewObservation line;
  line.frame = 1001;
  for (int c = 0; c < 8; ++c) {  // the first corner row only
    line.corner_ids.push_back(views[0].corner_ids.empty() ? c : c);
    line.pixels.push_back(Eigen::Vector2d(300 + 40 * c, 200 + 3 * c));
  }
  views.push_back(line);
  ViewObservation few;
  few.frame = 1002;
  few.corner_ids = {0, 1, 9};
  few.pixels = {{10, 10}, {20, 10}, {10, 20}};
  views.push_back(few);

  const IntrinsicsResult r = CalibrateIntrinsics(board, 1280, 720, views, {});
  EXPECT_EQ(r.corners_rejected, 2);
  for (const CornerResidual& cr : r.residuals) {
    const bool planted = (cr.view == 3 && cr.corner_id == views[3].corner_ids[5]) ||
                         (cr.view == 11 && cr.corner_id == views[11].corner_ids[0]);
    EXPECT_EQ(cr.inlier, !planted) << "view " << cr.view << " corner " << cr.corner_id;
  }
  EXPECT_EQ(r.views[30].reason, "near-duplicate of frame " + std::to_string(views[4].frame));
  EXPECT_EQ(r.views[31].reason, "near-collinear corners");
  EXPECT_EQ(r.views[32].reason, "too few corners: 3");
  EXPECT_NEAR(r.camera.fx(), truth.fx(), 2e-3 * truth.fx());
  EXPECT_LT(r.rms_px, 0.35);
}

TEST(CalibrateIntrinsics, TooFewViews) {
  const Board board = SyntheticBoard();
  Camera truth = testing::RigCameras()[1];
  truth.set_pose(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  auto views = IntrinsicViews(board, truth, 4, 0.2, 3);
  IntrinsicsOptions o;
  o.camera_name = "B";
  const IntrinsicsResult r = CalibrateIntrinsics(board, 1280, 720, views, o);
  EXPECT_FALSE(r.verdict.ok);
  ASSERT_FALSE(r.verdict.reasons.empty());
  EXPECT_EQ(r.verdict.reasons[0].rfind("too few views: 4 < 6", 0), 0u) << r.verdict.reasons[0];
  views.resize(2);
  try {
    CalibrateIntrinsics(board, 1280, 720, views, o);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("camera B: too few usable views (2 of 2"),
              std::string::npos)
        << e.what();
  }
  // Mismatched image size.
  views[0].image_width = 640;
  views[0].image_height = 480;
  EXPECT_THROW(CalibrateIntrinsics(board, 1280, 720, views, o), Error);
}

// OpenCV's ChArUco tutorial photos: detection with OpenCV's aruco module directly.
TEST(CalibrateIntrinsics, OpenCvCharucoTutorial) {
  Board board = CharucoBoard(7, 5, 0.04, 0.02);
  const auto dict = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_6X6_250);
  const auto cv_board = cv::aruco::CharucoBoard::create(5, 7, 0.04f, 0.02f, dict);
  const auto params = cv::aruco::DetectorParameters::create();
  std::vector<ViewObservation> views;
  for (int i = 0; i < 4; ++i) {
    const std::string path = kt::testing::SharedData("camera/opencv_charuco_tutorial/img_0" +
                                                     std::to_string(i) + ".jpg");
    const cv::Mat image = cv::imread(path, cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(image.empty()) << path;
    std::vector<std::vector<cv::Point2f>> marker_corners;
    std::vector<int> marker_ids;
    cv::aruco::detectMarkers(image, dict, marker_corners, marker_ids, params);
    std::vector<cv::Point2f> corners;
    std::vector<int> ids;
    cv::aruco::interpolateCornersCharuco(marker_corners, marker_ids, image, cv_board, corners, ids);
    ViewObservation v;
    v.frame = i;
    v.image_width = image.cols;
    v.image_height = image.rows;
    for (std::size_t k = 0; k < ids.size(); ++k) {
      v.corner_ids.push_back(ids[k]);
      // OpenCV 4.6's interpolateCornersCharuco is +0.5 px off (formats.md).
      v.pixels.emplace_back(corners[k].x - 0.5, corners[k].y - 0.5);
    }
    views.push_back(std::move(v));
  }
  const Camera ref = ReadOpenCvYamlCamera(
      kt::testing::SharedData("camera/opencv_charuco_tutorial/tutorial_camera_charuco.yml"));
  IntrinsicsOptions o;
  o.camera_name = "tutorial";
  const auto t0 = std::chrono::steady_clock::now();
  const IntrinsicsResult r = CalibrateIntrinsics(board, 640, 480, views, o);
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  std::printf(
      "[tutorial] %d views, %d corners (%d rejected), rms %.4f px (OpenCV init %.4f), "
      "fx %.2f (ref %.2f, %.3f%%), fy %.2f (ref %.2f, %.3f%%), cx %.2f cy %.2f, %.0f ms\n",
      r.views_used, r.corners_used, r.corners_rejected, r.rms_px, r.initial_rms_px, r.camera.fx(),
      ref.fx(), 100 * (r.camera.fx() - ref.fx()) / ref.fx(), r.camera.fy(), ref.fy(),
      100 * (r.camera.fy() - ref.fy()) / ref.fy(), r.camera.cx(), r.camera.cy(), ms);
  EXPECT_EQ(r.views_used, 4);
  EXPECT_LE(r.rms_px, 0.25);
  EXPECT_NEAR(r.camera.fx(), ref.fx(), 0.015 * ref.fx());
  EXPECT_NEAR(r.camera.fy(), ref.fy(), 0.015 * ref.fy());
  EXPECT_FALSE(r.verdict.ok);  // 4 views < min_views
}

// Pose2Sim's checkerboard frames (portrait 1088×1920, 4×7 inner corners, 60 mm squares).
TEST(CalibrateIntrinsics, Pose2SimCheckerboards) {
  Board board;
  board.type = Board::Type::kChessboard;
  board.cols = 5;  // 4 inner corners per row
  board.rows = 8;  // 7 inner corner rows
  board.square_size_m = 0.06;
  const double reference[2] = {1681.0, 1674.0};
  for (int cam = 1; cam <= 2; ++cam) {
    const std::string folder = kt::testing::SharedData("camera/pose2sim_checkerboards/int_cam0" +
                                                       std::to_string(cam) + "_img");
    std::vector<std::string> files;
    for (const auto& e : std::filesystem::directory_iterator(folder)) files.push_back(e.path());
    std::sort(files.begin(), files.end());
    std::vector<ViewObservation> views;
    int width = 0, height = 0;
    for (std::size_t i = 0; i < files.size(); ++i) {
      const cv::Mat image = cv::imread(files[i], cv::IMREAD_GRAYSCALE);
      ASSERT_FALSE(image.empty()) << files[i];
      width = image.cols;
      height = image.rows;
      std::vector<cv::Point2f> corners;
      if (!cv::findChessboardCorners(image, cv::Size(4, 7), corners,
                                     cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE)) {
        continue;
      }
      cv::cornerSubPix(image, corners, cv::Size(11, 11), cv::Size(-1, -1),
                       cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-3));
      ViewObservation v;
      v.frame = static_cast<int>(i);
      for (std::size_t k = 0; k < corners.size(); ++k) {
        v.corner_ids.push_back(static_cast<int>(k));
        v.pixels.emplace_back(corners[k].x, corners[k].y);
      }
      views.push_back(std::move(v));
    }
    IntrinsicsOptions o;
    o.camera_name = "cam0" + std::to_string(cam);
    const IntrinsicsResult r = CalibrateIntrinsics(board, width, height, views, o);
    const double f = reference[cam - 1];
    std::printf(
        "[pose2sim cam0%d] %zu of %zu images detected, %d views used, rms %.3f px, fx "
        "%.1f (%.2f%%), fy %.1f (%.2f%%), σ_fx %.1f px\n",
        cam, views.size(), files.size(), r.views_used, r.rms_px, r.camera.fx(),
        100 * (r.camera.fx() - f) / f, r.camera.fy(), 100 * (r.camera.fy() - f) / f, r.stddev.fx);
    EXPECT_GE(views.size(), 5u);
    EXPECT_NEAR(r.camera.fx(), f, 0.01 * f);
    EXPECT_NEAR(r.camera.fy(), f, 0.01 * f);
  }
}

}  // namespace
}  // namespace kt::calib
