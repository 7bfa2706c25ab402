// Board detection and intrinsic calibration on the real board photos of ../shared/data/camera/
// that the other suites do not use (their reference values: ../shared/data/README.md):
//   * aprilgrid_photos/ — Kalibr AprilGrids with 2-cell tag borders (family tag36h11b2, ids from
//     the bottom-left), against the README's counts and an independent detector (OpenCV's ArUco,
//     2 border bits);
//   * boofcv_mono_checkerboards/ — intrinsics against BoofCV's (pinhole and fisheye);
//   * pycamset_charuco_3cam/ — a 20 × 20 ChArUco board in OpenCV's legacy (pre-4.6) layout,
//     which kinetrace rejects (Board::Validate: even rows).
// Measured numbers: bench/README.md, "Real board data".
#include <gtest/gtest.h>

#include <opencv2/aruco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include "kinetrace/calib/board.h"
#include "kinetrace/calib/detection.h"
#include "kinetrace/calib/intrinsics.h"
#include "kinetrace/core/error.h"
#include "kinetrace/vision/apriltag_detector.h"
#include "test_support.h"

namespace kt::calib {
namespace {

// ---------------------------------------------------------------------------------------------
// AprilGrid photos.

// An 8-bit grey copy of an AprilGrid photo. The 16-bit PNGs hold 12-bit data in the top bits
// (every sample a multiple of 16, maximum 65520), so >> 8 maps them onto 0…255 without
// clipping; it equals scaling by the image maximum (65520 → 255) to within 1 DN. Colour images
// are converted to grey by OpenCV. Fails the test (empty Mat) when the file is unreadable or a
// 16-bit sample is not a multiple of 16.
cv::Mat ReadGrey8(const std::string& path) {
  const cv::Mat raw = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (raw.empty()) {
    ADD_FAILURE() << "cannot read " << path;
    return {};
  }
  if (raw.depth() != CV_16U) return cv::imread(path, cv::IMREAD_GRAYSCALE);
  EXPECT_EQ(raw.channels(), 1) << path;
  cv::Mat low_bits;
  cv::bitwise_and(raw, cv::Scalar(15), low_bits);
  EXPECT_EQ(cv::countNonZero(low_bits), 0) << path << ": not 12-bit data in 16 bits";
  double max = 0.0;
  cv::minMaxLoc(raw, nullptr, &max);
  EXPECT_EQ(max, 65520.0) << path;
  cv::Mat grey;
  raw.convertTo(grey, CV_8U, 1.0 / 256.0);
  return grey;
}

struct GridPhoto {
  const char* file;
  int rows, cols, first_id;
  int tags;          // tags the data README lists (its upstream tests' expectation)
  int opencv_found;  // tags OpenCV 4.6's ArUco detector finds with 2 border bits (measured)
  int kt_decoded;    // grid tags the 1-cell tag36h11 decodes anyway (measured; all at 2 bit errors)
  int kt_found;      // grid tags DetectBoard finds as tag36h11b2 (measured)
  bool distorted;    // a strongly distorting lens: the homography check must be relaxed
};

// Layouts (rows × cols, ids row-major from first_id) read off the tag ids and positions that the
// ArUco detector reports; the counts in `tags` are the data README's.
constexpr GridPhoto kGridPhotos[] = {
    {"EuRoC.png", 6, 6, 0, 36, 26, 1, 36, false},
    {"TUM_VI.png", 6, 6, 0, 36, 28, 0, 36, true},
    {"right.png", 6, 6, 0, 36, 18, 0, 16, true},
    {"r45.png", 6, 6, 0, 36, 35, 0, 28, true},
    {"top.png", 6, 6, 0, 36, 14, 0, 27, true},
    {"iphone.png", 6, 11, 0, 66, 66, 0, 66, true},  // homography RMS 2.16 px
    // ids 0…35 and 36…71: a second grid, first_id 36; each DetectBoard finds one grid.
    {"two_boards.png", 6, 6, 0, 72, 71, 2, 36, false},
    {"t36h11_2bit_margin.jpg", 6, 6, 0, 36, 36, 0, 36, false},
};

// Kalibr prints its tags with a black border two cells wide (a 10-cell black square around the
// 6 × 6 data bits) and numbers them from the bottom-left tag upwards: kinetrace's family
// "tag36h11b2" with id_origin bottom-left. Read as libapriltag's tag36h11 (1-cell border, 8
// cells) the data bits are sampled in the wrong cells and no board is found. OpenCV's ArUco
// detector with DICT_APRILTAG_36h11 and markerBorderBits = 2 — the same code words behind the
// wider border — is the independent check that the images (16-bit ones scaled as ReadGrey8 says)
// show the grids with the ids and layouts of kGridPhotos. libapriltag still decodes a few of the
// wrongly sampled tags, each only at the largest correction it allows (2 bit errors) and too few
// for a board. As tag36h11b2, kinetrace finds every tag of the sharp photos and more than OpenCV
// on three of the fisheye frames (kt_found, measured; OpenCV's counts in opencv_found).
TEST(RealBoards, KalibrAprilGridPhotos) {
  const auto dict = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_APRILTAG_36h11);
  const vision::AprilTagDetector detector("tag36h11", {.min_white_black_diff = 5});
  for (const GridPhoto& p : kGridPhotos) {
    const std::string path = testing::SharedData(std::string("camera/aprilgrid_photos/") + p.file);
    const cv::Mat grey = ReadGrey8(path);
    ASSERT_FALSE(grey.empty()) << path;

    int found[2] = {0, 0};  // ArUco tags with 1 and 2 border bits whose ids belong to the grid(s)
    int outside = 0;        // 2-bit ArUco tags with other ids
    for (int bits = 1; bits <= 2; ++bits) {
      const auto params = cv::aruco::DetectorParameters::create();
      params->markerBorderBits = bits;
      std::vector<std::vector<cv::Point2f>> corners;
      std::vector<int> ids;
      cv::aruco::detectMarkers(grey, dict, corners, ids, params);
      for (int id : ids) {
        if (id >= p.first_id && id < p.first_id + p.tags) {
          ++found[bits - 1];
        } else if (bits == 2) {
          ++outside;
        }
      }
    }

    // kinetrace's own detector: libapriltag with the lowest contrast threshold, and DetectBoard.
    int kt_grid_tags = 0;
    for (const auto& t : detector.Detect(grey.data, grey.cols, grey.rows, grey.step)) {
      if (t.id < p.first_id || t.id >= p.first_id + p.tags) continue;
      ++kt_grid_tags;
      EXPECT_EQ(t.hamming, 2) << p.file << ": tag " << t.id;
    }
    Board board;
    board.rows = p.rows;
    board.cols = p.cols;
    board.first_id = p.first_id;
    const auto obs = DetectBoard(board, grey.data, grey.cols, grey.rows, grey.step);
    // As Kalibr prints them: tag36h11b2, ids from the bottom-left tag upwards. Through a
    // distorting lens a plane's image is no homography: the check is relaxed to 15 px there.
    Board kalibr = board;
    kalibr.family = "tag36h11b2";
    kalibr.ids_from_bottom = true;
    DetectionOptions relaxed;
    if (p.distorted) relaxed.max_homography_rms_px = 15.0;
    const auto wide = DetectBoard(kalibr, grey.data, grey.cols, grey.rows, grey.step, relaxed);
    ASSERT_TRUE(wide.has_value()) << p.file;
    EXPECT_GE(wide->markers_detected, p.kt_found) << p.file;
    if (!p.distorted) {
      EXPECT_LT(wide->homography_rms_px, 2.0) << p.file;
      Board top_ids = kalibr;  // ids from the top-left: the layout does not fit
      top_ids.ids_from_bottom = false;
      EXPECT_FALSE(DetectBoard(top_ids, grey.data, grey.cols, grey.rows, grey.step)) << p.file;
    }
    std::printf("  %s: kinetrace tag36h11b2 %d tags (homography RMS %.2f px)\n", p.file,
                wide->markers_detected, wide->homography_rms_px);
    std::printf(
        "  %s (%d×%d): README %d tags; OpenCV ArUco 2-bit border %d (1-bit %d); kinetrace "
        "libapriltag %d, DetectBoard %s\n",
        p.file, grey.cols, grey.rows, p.tags, found[1], found[0], kt_grid_tags,
        obs ? std::to_string(obs->markers_detected).c_str() : "none");

    EXPECT_GE(found[1], p.opencv_found) << p.file;
    EXPECT_LE(found[1], p.tags) << p.file;
    EXPECT_EQ(outside, 0) << p.file;
    EXPECT_EQ(found[0], 0) << p.file << ": a 1-bit-border reading of a 2-bit tag";
    EXPECT_EQ(kt_grid_tags, p.kt_decoded) << p.file;
    EXPECT_FALSE(obs.has_value()) << p.file;
  }
}

// ---------------------------------------------------------------------------------------------
// BoofCV checkerboards: 5 × 7 squares (4 × 6 inner corners) of 30 mm.

Board BoofCvChessboard() {
  Board b;
  b.type = Board::Type::kChessboard;
  b.cols = 5;
  b.rows = 7;
  b.square_size_m = 0.03;
  return b;
}

// The board views found in frames `first`…`last` of the data folder `folder` (file names from
// `name_format`), with each view's homography RMS (px), the image size and the frames read.
struct DetectedFrames {
  std::vector<ViewObservation> views;
  std::vector<double> homography_rms_px;
  int width = 0, height = 0, total = 0;
};

DetectedFrames DetectFrames(const Board& board, const std::string& folder, const char* name_format,
                            int first, int last, const DetectionOptions& options) {
  DetectedFrames d;
  for (int i = first; i <= last; ++i) {
    char name[64];
    std::snprintf(name, sizeof name, name_format, i);
    const std::string path = testing::SharedData(folder + name);
    const cv::Mat img = cv::imread(path, cv::IMREAD_GRAYSCALE);
    if (img.empty()) {
      ADD_FAILURE() << "cannot read " << path;
      continue;
    }
    ++d.total;
    d.width = img.cols;
    d.height = img.rows;
    const auto obs = DetectBoard(board, img.data, img.cols, img.rows, img.step, options);
    if (!obs) continue;
    ViewObservation v;
    v.frame = i;
    v.image_width = img.cols;
    v.image_height = img.rows;
    v.corner_ids = obs->corner_ids;
    v.pixels = obs->pixels;
    d.views.push_back(std::move(v));
    d.homography_rms_px.push_back(obs->homography_rms_px);
  }
  return d;
}

// The board corners of `views` as OpenCV's calibration input.
void ToOpenCv(const Board& board, const std::vector<ViewObservation>& views,
              std::vector<std::vector<cv::Point3f>>* object,
              std::vector<std::vector<cv::Point2f>>* image) {
  const auto corners = board.Corners();
  for (const auto& v : views) {
    object->emplace_back();
    image->emplace_back();
    for (std::size_t k = 0; k < v.corner_ids.size(); ++k) {
      const Eigen::Vector3d& X = corners[v.corner_ids[k]].position;
      object->back().emplace_back(X.x(), X.y(), X.z());
      image->back().emplace_back(v.pixels[k].x(), v.pixels[k].y());
    }
  }
}

// BoofCV's reference (intrinsic.yaml): fx 701.01, fy 698.65, cx 308.46, cy 246.84, k1 −0.2556,
// k2 0.1000, fitted with 2 radial and no tangential coefficients. kinetrace's smallest
// radial–tangential model is k1 k2 p1 p2, whose free tangential terms (p2 ≈ 0.003) trade off
// against the focal lengths and k2. Two independent checks therefore:
//  * OpenCV's calibrateCamera on the same corners with the same model (k1 k2 p1 p2): the same
//    optimum, focal lengths and principal point within 0.05 px, k1 k2 within 1e-3;
//  * BoofCV's values: fx, fy within 1.5 % (kinetrace is ≈ 1 % above: OpenCV with BoofCV's model
//    on these corners gives fx 700.9, fy 698.5, so the gap is the model, not the corners), the
//    principal point within 5 px (σ ≈ 1.3–2 px), k1 within 0.02, k2 within 0.08 (BoofCV's model
//    in OpenCV: 0.123; with tangential terms free: 0.160).
TEST(RealBoards, BoofCvSonyChessboardIntrinsics) {
  const Board board = BoofCvChessboard();
  const DetectedFrames d =
      DetectFrames(board, "camera/boofcv_mono_checkerboards/mono_Sony_DSC-HX5V_Chess/",
                   "frame%02d.jpg", 1, 13, {});
  ASSERT_EQ(d.total, 13);
  EXPECT_EQ(d.width, 640);
  EXPECT_EQ(d.height, 480);
  ASSERT_EQ(d.views.size(), 13u);
  for (const auto& v : d.views) EXPECT_EQ(v.corner_ids.size(), 24u) << "frame " << v.frame;

  IntrinsicsOptions o;
  o.camera_name = "sony";
  o.distortion_count = 4;
  const IntrinsicsResult r = CalibrateIntrinsics(board, d.width, d.height, d.views, o);
  const Camera& c = r.camera;
  std::printf(
      "  sony: board in %zu of %d frames (worst homography rms %.2f px); %d views used, %d "
      "corners (%d rejected), rms %.3f px\n"
      "    fx %.2f (ref 701.01, %+.2f%%, σ %.2f), fy %.2f (ref 698.65, %+.2f%%, σ %.2f)\n"
      "    cx %.2f (ref 308.46, σ %.2f), cy %.2f (ref 246.84, σ %.2f)\n"
      "    k1 %.4f (ref -0.2556, σ %.4f), k2 %.4f (ref 0.1000, σ %.4f), p1 %.5f, p2 %.5f\n",
      d.views.size(), d.total,
      *std::max_element(d.homography_rms_px.begin(), d.homography_rms_px.end()), r.views_used,
      r.corners_used, r.corners_rejected, r.rms_px, c.fx(), 100 * (c.fx() - 701.01) / 701.01,
      r.stddev.fx, c.fy(), 100 * (c.fy() - 698.65) / 698.65, r.stddev.fy, c.cx(), r.stddev.cx,
      c.cy(), r.stddev.cy, c.distortion()[0], r.stddev.distortion[0], c.distortion()[1],
      r.stddev.distortion[1], c.distortion()[2], c.distortion()[3]);

  std::vector<std::vector<cv::Point3f>> object;
  std::vector<std::vector<cv::Point2f>> image;
  ToOpenCv(board, d.views, &object, &image);
  cv::Mat K[2], D[2];
  for (int m = 0; m < 2; ++m) {
    const int flags = cv::CALIB_FIX_K3 | (m == 0 ? 0 : cv::CALIB_ZERO_TANGENT_DIST);
    std::vector<cv::Mat> rvecs, tvecs;
    const double rms = cv::calibrateCamera(object, image, cv::Size(d.width, d.height), K[m], D[m],
                                           rvecs, tvecs, flags);
    std::printf("    OpenCV, %s: rms %.3f, fx %.2f fy %.2f cx %.2f cy %.2f k1 %.4f k2 %.4f\n",
                m == 0 ? "k1 k2 p1 p2" : "k1 k2 (BoofCV's model)", rms, K[m].at<double>(0, 0),
                K[m].at<double>(1, 1), K[m].at<double>(0, 2), K[m].at<double>(1, 2),
                D[m].at<double>(0), D[m].at<double>(1));
  }

  EXPECT_EQ(r.views_used, 13);
  EXPECT_LT(r.rms_px, 0.3);
  EXPECT_NEAR(c.fx(), K[0].at<double>(0, 0), 0.05);
  EXPECT_NEAR(c.fy(), K[0].at<double>(1, 1), 0.05);
  EXPECT_NEAR(c.cx(), K[0].at<double>(0, 2), 0.05);
  EXPECT_NEAR(c.cy(), K[0].at<double>(1, 2), 0.05);
  EXPECT_NEAR(c.distortion()[0], D[0].at<double>(0), 1e-3);
  EXPECT_NEAR(c.distortion()[1], D[0].at<double>(1), 1e-3);
  // OpenCV with BoofCV's model reproduces BoofCV: the corners agree with BoofCV's.
  EXPECT_NEAR(K[1].at<double>(0, 0), 701.01, 0.002 * 701.01);
  EXPECT_NEAR(K[1].at<double>(1, 1), 698.65, 0.002 * 698.65);

  EXPECT_NEAR(c.fx(), 701.01, 0.015 * 701.01);
  EXPECT_NEAR(c.fy(), 698.65, 0.015 * 698.65);
  EXPECT_NEAR(c.cx(), 308.46, 5.0);
  EXPECT_NEAR(c.cy(), 246.84, 5.0);
  EXPECT_NEAR(c.distortion()[0], -0.2556, 0.02);
  EXPECT_NEAR(c.distortion()[1], 0.1000, 0.08);
}

// BoofCV's ≈ 180° fisheye frames (640 × 720, same board). Its reference is Mei's unified model
// (fx = fy 398.77, ξ 1.1331): no kinetrace model, so only the principal point (319.18, 319.72)
// compares; kinetrace's OpenCV fisheye model (k1…k4) stands in for the lens.
// Every frame's board is found (24 corners) once the homography check is loosened: the lens
// bends the board far from a homography (RMS 1.5–16 px; the default 2 px limit keeps one frame).
// The calibration uses the 8 frames with homography RMS ≤ 5 px: with more, the initial estimate
// (cv::fisheye::calibrate) puts one or two boards behind the camera and the refinement fails
// (see bench/README.md, "Real board data"). Principal point within 3 px (σ ≈ 0.4 px; the models
// differ), RMS < 0.5 px.
TEST(RealBoards, BoofCvFisheyePrincipalPoint) {
  const Board board = BoofCvChessboard();
  DetectionOptions loose;
  loose.max_homography_rms_px = 1e9;
  const DetectedFrames d = DetectFrames(
      board, "camera/boofcv_mono_checkerboards/fisheye_chessboard/", "%d.jpg", 1, 26, loose);
  ASSERT_EQ(d.total, 26);
  EXPECT_EQ(d.width, 640);
  EXPECT_EQ(d.height, 720);
  EXPECT_EQ(d.views.size(), 26u);
  std::vector<ViewObservation> mild;
  for (std::size_t k = 0; k < d.views.size(); ++k) {
    EXPECT_EQ(d.views[k].corner_ids.size(), 24u) << "frame " << d.views[k].frame;
    if (d.homography_rms_px[k] <= 5.0) mild.push_back(d.views[k]);
  }
  IntrinsicsOptions o;
  o.camera_name = "fisheye";
  o.model = DistortionModel::kFisheye;
  o.distortion_count = 4;
  const IntrinsicsResult r = CalibrateIntrinsics(board, d.width, d.height, mild, o);
  const Camera& c = r.camera;
  std::printf(
      "  fisheye: board in %zu of %d frames, homography rms %.1f … %.1f px; %zu frames ≤ 5 px, %d "
      "views used, %d corners (%d rejected), rms %.3f px (initial %.3f)\n"
      "    cx %.2f (Mei ref 319.18, σ %.2f), cy %.2f (Mei ref 319.72, σ %.2f), fx %.2f fy %.2f, "
      "k %.4f %.4f %.4f %.4f\n",
      d.views.size(), d.total,
      *std::min_element(d.homography_rms_px.begin(), d.homography_rms_px.end()),
      *std::max_element(d.homography_rms_px.begin(), d.homography_rms_px.end()), mild.size(),
      r.views_used, r.corners_used, r.corners_rejected, r.rms_px, r.initial_rms_px, c.cx(),
      r.stddev.cx, c.cy(), r.stddev.cy, c.fx(), c.fy(), c.distortion()[0], c.distortion()[1],
      c.distortion()[2], c.distortion()[3]);
  EXPECT_GE(r.views_used, 6);
  EXPECT_LT(r.rms_px, 0.5);
  EXPECT_NEAR(c.cx(), 319.18, 3.0);
  EXPECT_NEAR(c.cy(), 319.72, 3.0);
}

// ---------------------------------------------------------------------------------------------
// pyCamSet's 3-camera ChArUco set.

// The board is 20 × 20 squares of 4 mm, 3.2 mm DICT_4X4_1000 markers, in OpenCV's legacy layout:
// before 4.6 a board with an even number of rows started with a white square at the top left;
// OpenCV (contrib) 4.6 changed that, and only 4.8 brought the old one back
// (CharucoBoard::setLegacyPattern, opencv/opencv#23152). kinetrace builds on OpenCV 4.6, whose
// aruco module has no such switch, and Board::Validate therefore rejects even row counts: the
// set cannot be detected. The images themselves are fine — OpenCV finds the markers.
TEST(RealBoards, PyCamSetLegacyCharucoIsRejectedAsEvenRows) {
  const std::string path = testing::SharedData("camera/pycamset_charuco_3cam/1/cal1.jpg");
  const cv::Mat img = cv::imread(path, cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(img.empty()) << path;
  EXPECT_EQ(img.cols, 1280);
  EXPECT_EQ(img.rows, 1024);

  const Board board = CharucoBoard(20, 20, 0.004, 0.0032, "DICT_4X4_1000");
  const std::string message = testing::ErrorMessage(
      [&] { DetectBoard(board, img.data, img.cols, img.rows, img.step); }, Error::Kind::kBadInput);
  EXPECT_NE(message.find("odd number of rows"), std::string::npos) << message;

  const auto dict = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_4X4_1000);
  std::vector<std::vector<cv::Point2f>> corners;
  std::vector<int> ids;
  cv::aruco::detectMarkers(img, dict, corners, ids, cv::aruco::DetectorParameters::create());
  const int board_markers =
      static_cast<int>(std::count_if(ids.begin(), ids.end(), [](int id) { return id < 200; }));
  std::printf(
      "  pycamset 1/cal1.jpg: OpenCV finds %zu DICT_4X4_1000 markers (%d of the board's "
      "200 ids)\n",
      ids.size(), board_markers);
  EXPECT_GE(board_markers, 30);
}

}  // namespace
}  // namespace kt::calib
