// Board detection: pixel convention proofs on supersampled synthetic images (edges at known
// coordinates), corner order, real board photos, bad input. The AprilTag detector itself:
// tests/vision/apriltag_detector_test.cc.
#include "kinetrace/calib/detection.h"

#include "kinetrace/calib/calibrate_footage.h"

#include <apriltag/apriltag.h>
#include <gtest/gtest.h>

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/opencv_yaml.h"
#include "test_support.h"
#include "vision/tag_image.h"

namespace kt::calib {
namespace {

constexpr double kPi = 3.14159265358979323846;

using testing::Apply;
using testing::ErrorStats;
using testing::ExpectAccurate;
using testing::FamilyHolder;
using testing::kViews;
using testing::QuadHomography;
using testing::Render;
using testing::Report;
using testing::TagCells;
using testing::Texture;
using vision::Frame;

// Texture of a Kalibr AprilGrid (white background, tags, black gap squares).
// `gap_squares` false: standalone tags (white around each). `swap` exchanges the codes printed at
// two tag positions (a board with misplaced tags).
Texture AprilGridTexture(const Board& b, const apriltag_family_t* fam, bool gap_squares = true,
                         std::pair<int, int> swap = {-1, -1}) {
  auto tags = std::make_shared<std::map<int, std::vector<std::uint8_t>>>();
  for (const Board::Marker& m : b.Markers()) {
    const int printed = m.id == swap.first ? swap.second : m.id == swap.second ? swap.first : m.id;
    (*tags)[m.id] = TagCells(fam, printed);
  }
  // Kalibr layout: pitch p = tag_size·(1 + spacing); tag (r, c) at (c·p, r·p); gap squares of
  // edge g = spacing·tag_size at every gap crossing, including the outer ring, at (c·p − g, r·p −
  // g) (Board::Markers / GapSquares). Indexed arithmetically for speed.
  const double g = b.tag_size_m * b.tag_spacing;
  const double pitch = b.tag_size_m + g;
  const double size = b.tag_size_m;
  const int n = fam->width_at_border, rows = b.rows, cols = b.cols, first = b.first_id;
  return [=](double x, double y) -> double {
    // Shifted so that a pitch period starts with its gap: [0, g) gap, [g, pitch) tag.
    const double u = x + g, v = y + g;
    const int i = static_cast<int>(std::floor(u / pitch)),
              j = static_cast<int>(std::floor(v / pitch));
    const double fu = u - i * pitch, fv = v - j * pitch;
    const bool gap_u = fu < g, gap_v = fv < g;
    if (gap_u && gap_v)
      return gap_squares && i >= 0 && i <= cols && j >= 0 && j <= rows ? 0.0 : 1.0;
    if (gap_u || gap_v || i < 0 || j < 0 || i >= cols || j >= rows) return 1.0;
    const int cx = std::min(n - 1, static_cast<int>((fu - g) / size * n));
    const int cy = std::min(n - 1, static_cast<int>((fv - g) / size * n));
    return (*tags).at(first + j * cols + i)[cy * n + cx];
  };
}

// ChArUco (board.h layout: square (r, c) black when r + c even; markers in white squares with a
// 1-cell black border; marker bits from the dictionary, 1 = white) with a white margin around.
Texture CharucoTexture(const Board& b) {
  cv::Ptr<cv::aruco::Dictionary> dict = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_6X6_250);
  const int ms = dict->markerSize;
  auto bits = std::make_shared<std::map<int, cv::Mat>>();
  for (const Board::Marker& m : b.Markers()) {
    (*bits)[m.id] =
        cv::aruco::Dictionary::getBitsFromByteList(dict->bytesList.rowRange(m.id, m.id + 1), ms);
  }
  // Marker of each white square (r, c), from Board::Markers().
  std::vector<Board::Marker> in_square(b.rows * b.cols, Board::Marker{-1, {0, 0}, 0});
  for (const Board::Marker& m : b.Markers()) {
    const int c = static_cast<int>(m.top_left.x() / b.square_size_m);
    const int r = static_cast<int>(m.top_left.y() / b.square_size_m);
    in_square[r * b.cols + c] = m;
  }
  const double width = b.Width(), height = b.Height(), sq = b.square_size_m;
  const int cols = b.cols;
  return [=](double x, double y) -> double {
    if (x < 0 || y < 0 || x >= width || y >= height) return 1.0;
    const int c = static_cast<int>(x / sq), r = static_cast<int>(y / sq);
    if ((r + c) % 2 == 0) return 0.0;
    const Board::Marker& m = in_square[r * cols + c];
    const double cx = (x - m.top_left.x()) / m.size_m * (ms + 2);
    const double cy = (y - m.top_left.y()) / m.size_m * (ms + 2);
    if (cx >= 0 && cx < ms + 2 && cy >= 0 && cy < ms + 2) {
      const int ix = static_cast<int>(cx) - 1, iy = static_cast<int>(cy) - 1;
      if (ix < 0 || iy < 0 || ix >= ms || iy >= ms) return 0.0;
      return (*bits).at(m.id).at<std::uint8_t>(iy, ix) ? 1.0 : 0.0;
    }
    return 1.0;
  };
}

Texture ChessTexture(const Board& b) {
  return [=](double x, double y) -> double {
    if (x < 0 || y < 0 || x >= b.Width() || y >= b.Height()) return 1.0;
    const int c = static_cast<int>(x / b.square_size_m), r = static_cast<int>(y / b.square_size_m);
    return (r + c) % 2 == 0 ? 0.0 : 1.0;
  };
}

void Compare(const Board& b, const Eigen::Matrix3d& H, const BoardObservation& obs, ErrorStats* s) {
  std::map<int, Eigen::Vector2d> truth;
  for (const Board::Corner& c : b.Corners()) truth[c.id] = Apply(H, c.position.head<2>());
  for (std::size_t i = 0; i < obs.corner_ids.size(); ++i) {
    s->Add(obs.pixels[i] - truth.at(obs.corner_ids[i]));
  }
}

Frame ToFrame(const cv::Mat& m) {
  Frame f;
  f.width = m.cols;
  f.height = m.rows;
  f.pixels.assign(m.datastart, m.dataend);
  return f;
}

Board AprilGridBoard() {
  Board b;
  b.type = Board::Type::kAprilGrid;
  b.rows = 4;
  b.cols = 5;
  b.tag_size_m = 0.04;
  b.tag_spacing = 0.3;
  b.first_id = 3;
  return b;
}

Board CharucoBoard() {
  Board b = kt::calib::CharucoBoard(7, 5, 0.04, 0.02);
  return b;
}

Board ChessBoard(int cols, int rows) {
  Board b;
  b.type = Board::Type::kChessboard;
  b.cols = cols;
  b.rows = rows;
  b.square_size_m = 0.03;
  return b;
}

// A mildly perspective view of a w × h board filling part of a W × Hh image; `turn` rotates the
// quad's corner assignment (0: upright, 2: upside down).
Eigen::Matrix3d View(double w, double h, int W, int Hh, int turn = 0, double tilt = 1.0,
                     int jitter = 0) {
  std::array<Eigen::Vector2d, 4> q = {Eigen::Vector2d(0.17 * W + 0.3, 0.12 * Hh + 0.7),
                                      Eigen::Vector2d(0.83 * W - 0.2, 0.15 * Hh + 0.1),
                                      Eigen::Vector2d(0.80 * W + 0.4, 0.86 * Hh - 0.3),
                                      Eigen::Vector2d(0.15 * W - 0.6, 0.90 * Hh + 0.2)};
  cv::RNG rng(100 + jitter);
  for (auto& p : q) {
    p = Eigen::Vector2d(W / 2.0, Hh / 2.0) + tilt * (p - Eigen::Vector2d(W / 2.0, Hh / 2.0));
    if (jitter > 0) p += Eigen::Vector2d(rng.uniform(-6.0, 6.0), rng.uniform(-6.0, 6.0));
  }
  std::array<Eigen::Vector2d, 4> r;
  for (int k = 0; k < 4; ++k) r[k] = q[(k + turn) % 4];
  return QuadHomography(w, h, r);
}

// ---------------------------------------------------------------------------------------------

TEST(DetectBoard, AprilGridPixelConvention) {
  FamilyHolder fam;
  const Board b = AprilGridBoard();
  const int W = 800, Hh = 640;
  const Texture tex = AprilGridTexture(b, fam.f);
  struct Variant {
    const char* name;
    bool refine, subpix, template_fit;
  };
  const Variant variants[] = {{"AprilGrid, raw libapriltag", false, false, false},
                              {"AprilGrid, edge-line refined (default)", true, false, false},
                              {"AprilGrid, cornerSubPix refined", true, true, false},
                              {"AprilGrid, cornerSubPix + template fit", true, true, true}};
  ErrorStats stats[4];
  for (int view = 0; view < kViews; ++view) {
    const Eigen::Matrix3d H = View(b.Width(), b.Height(), W, Hh, 0, 1.0, view);
    const Frame f = ToFrame(Render(W, Hh, H, tex, 0.8, 2.0, 20 + view));
    for (int v = 0; v < 4; ++v) {
      DetectionOptions o;
      o.refine_corners = variants[v].refine;
      o.apriltag_corner_subpix = variants[v].subpix;
      o.apriltag_template_fit = variants[v].template_fit;
      const auto obs = DetectBoard(b, f, o);
      ASSERT_TRUE(obs.has_value()) << variants[v].name;
      if (variants[v].refine) {
        EXPECT_EQ(obs->markers_detected, b.rows * b.cols) << variants[v].name;
        EXPECT_EQ(obs->corner_ids.size(), 4u * b.rows * b.cols) << variants[v].name;
        EXPECT_LT(obs->homography_rms_px, 0.15);
      } else {
        std::printf("  raw libapriltag found %d of %d grid tags (view %d)\n", obs->markers_detected,
                    b.rows * b.cols, view);
      }
      Compare(b, H, *obs, &stats[v]);
    }
  }
  for (int v = 0; v < 4; ++v) Report(variants[v].name, stats[v]);
  ExpectAccurate(stats[1]);
  ExpectAccurate(stats[2]);
  ExpectAccurate(stats[3]);
  // The template fit (measured 0.0055 px; cornerSubPix 0.043 px) on these mild views.
  EXPECT_LT(stats[3].rms(), 0.015);
}

// Contrast threshold (DetectionOptions::apriltag.min_white_black_diff): the grid rendered at
// 30 DN between black and white (110–140 DN, noise 2 DN on the original scale) is found whole with
// the default 20 and its corners stay accurate; with 40 libapriltag segments none of it, so the
// option reaches the detector (which both passes share).
TEST(DetectBoard, AprilGridLowContrastAndItsThreshold) {
  FamilyHolder fam;
  const Board b = AprilGridBoard();
  const int W = 800, Hh = 640;
  const Texture tex = AprilGridTexture(b, fam.f);
  ErrorStats stats;
  for (int view = 0; view < kViews; ++view) {
    const Eigen::Matrix3d H = View(b.Width(), b.Height(), W, Hh, 0, 1.0, view);
    cv::Mat low;
    Render(W, Hh, H, tex, 0.8, 2.0, 60 + view)
        .convertTo(low, CV_8U, 30.0 / 190.0, 110.0 - 30.0 * 30.0 / 190.0);
    const Frame f = ToFrame(low);
    DetectionOptions o = CalibrationDetectionDefaults();
    ASSERT_EQ(o.apriltag.min_white_black_diff, 20);
    const auto obs = DetectBoard(b, f, o);
    ASSERT_TRUE(obs.has_value()) << "view " << view;
    EXPECT_EQ(obs->markers_detected, b.rows * b.cols);
    Compare(b, H, *obs, &stats);
    o.apriltag.min_white_black_diff = 40;
    EXPECT_FALSE(DetectBoard(b, f, o).has_value()) << "view " << view;
    o.apriltag.min_white_black_diff = 256;
    EXPECT_THROW(DetectBoard(b, f, o), Error);
  }
  Report("AprilGrid at 30 DN contrast", stats);
  EXPECT_LT(stats.rms(), 0.05);
}

// Steep views (the board plane tilted 50–62° from the image plane, tags ≈ 40–70 px): cornerSubPix
// at the X-junctions is biased by the foreshortened neighbouring cells (a few corners 1–2 px off);
// the whole-tag template fit (apriltag_template_fit) starts from those corners and removes it.
TEST(DetectBoard, AprilGridTemplateFitOnSteepViews) {
  FamilyHolder fam;
  const Board b = AprilGridBoard();
  const int W = 800, Hh = 640;
  const Texture tex = AprilGridTexture(b, fam.f);
  ErrorStats subpix, fitted;
  int tags_subpix = 0, tags_fitted = 0;
  for (int view = 0; view < 4; ++view) {
    // Board → camera: tilted about an in-plane axis, centred 0.62 m in front of a 900 px lens.
    const double tilt = (50.0 + 4.0 * view) * kPi / 180.0 * (view % 2 == 0 ? 1.0 : -1.0);
    const Eigen::Matrix3d R =
        (Eigen::AngleAxisd(tilt, Eigen::Vector3d(std::cos(0.4 + view), std::sin(0.4 + view), 0.0)) *
         Eigen::AngleAxisd(0.15 * view, Eigen::Vector3d::UnitZ()))
            .toRotationMatrix();
    const Eigen::Vector3d t = Eigen::Vector3d(0.01 * view, -0.005 * view, 0.62) -
                              R * Eigen::Vector3d(0.5 * b.Width(), 0.5 * b.Height(), 0.0);
    Eigen::Matrix3d K;
    K << 900.0, 0.0, 0.5 * (W - 1) + 0.3, 0.0, 900.0, 0.5 * (Hh - 1) - 0.2, 0.0, 0.0, 1.0;
    Eigen::Matrix3d Rt;
    Rt.col(0) = R.col(0);
    Rt.col(1) = R.col(1);
    Rt.col(2) = t;
    const Eigen::Matrix3d H = K * Rt;
    const Frame f = ToFrame(Render(W, Hh, H, tex, 0.8, 2.0, 40 + view));
    DetectionOptions o;
    o.apriltag_corner_subpix = true;
    const auto a = DetectBoard(b, f, o);
    o.apriltag_template_fit = true;
    const auto c = DetectBoard(b, f, o);
    ASSERT_TRUE(a.has_value()) << view;
    ASSERT_TRUE(c.has_value()) << view;
    tags_subpix += a->markers_detected;
    tags_fitted += c->markers_detected;
    Compare(b, H, *a, &subpix);
    Compare(b, H, *c, &fitted);
  }
  Report("steep AprilGrid, cornerSubPix", subpix);
  Report("steep AprilGrid, cornerSubPix + template fit", fitted);
  std::printf("  tags kept: %d with cornerSubPix, %d with the template fit\n", tags_subpix,
              tags_fitted);
  EXPECT_GE(tags_fitted, tags_subpix - 2);  // a rejected fit drops its tag: rare
  // Measured: cornerSubPix RMS 0.105 px, the template fit 0.0085 px, bias < 0.001 px.
  EXPECT_LE(std::abs(fitted.bias().x()), 0.005);
  EXPECT_LE(std::abs(fitted.bias().y()), 0.005);
  EXPECT_LT(fitted.rms(), 0.02);
  EXPECT_LT(fitted.rms(), 0.25 * subpix.rms());
}

// Two tags printed at each other's place: the homography check drops their 8 corners and keeps
// every other corner.
TEST(DetectBoard, AprilGridDropsMisplacedTags) {
  FamilyHolder fam;
  const Board b = AprilGridBoard();
  const int W = 800, Hh = 640;
  const Eigen::Matrix3d H = View(b.Width(), b.Height(), W, Hh);
  const int a = b.first_id + 6, c = b.first_id + 13;
  const auto obs =
      DetectBoard(b, ToFrame(Render(W, Hh, H, AprilGridTexture(b, fam.f, true, {a, c}), 0.8, 2.0)));
  ASSERT_TRUE(obs.has_value());
  EXPECT_EQ(obs->corner_ids.size(), 4u * (b.rows * b.cols - 2));
  for (int id : obs->corner_ids) {
    EXPECT_NE(id / 4, a - b.first_id);
    EXPECT_NE(id / 4, c - b.first_id);
  }
  EXPECT_LT(obs->homography_rms_px, 0.15);
  ErrorStats s;
  Compare(b, H, *obs, &s);
  EXPECT_LT(s.rms(), 0.1);
}

TEST(DetectBoard, CharucoPixelConvention) {
  const Board b = CharucoBoard();
  const int W = 640, Hh = 800;
  const Texture tex = CharucoTexture(b);
  ErrorStats stats;
  for (int view = 0; view < kViews; ++view) {
    const Eigen::Matrix3d H = View(b.Width(), b.Height(), W, Hh, 0, 1.0, view);
    const auto obs = DetectBoard(b, ToFrame(Render(W, Hh, H, tex, 0.8, 2.0, 30 + view)));
    ASSERT_TRUE(obs.has_value());
    EXPECT_EQ(obs->markers_detected, 17);
    EXPECT_EQ(obs->corner_ids.size(), 24u);
    Compare(b, H, *obs, &stats);
  }
  const Eigen::Vector2d raw = stats.bias() + Eigen::Vector2d(0.5, 0.5);
  std::printf("  interpolateCornersCharuco raw offset: (%+.4f, %+.4f) px\n", raw.x(), raw.y());
  Report("ChArUco, interpolateCornersCharuco - 0.5 px", stats);
  ExpectAccurate(stats);
}

// Kalibr's AprilGrid tags have a black border two cells wide (family tag36h11b2): a grid of them
// rendered from tag36h11's code words (every bit one cell further in, built here independently of
// the library's family table) is found whole and as accurately as the usual grid.
TEST(DetectBoard, KalibrWideBorderAprilGrid) {
  apriltag_family_t* wide = tag36h11_create();
  for (std::uint32_t i = 0; i < wide->nbits; ++i) {
    ++wide->bit_x[i];
    ++wide->bit_y[i];
  }
  wide->width_at_border += 2;
  wide->total_width += 2;
  Board b = AprilGridBoard();
  b.family = "tag36h11b2";
  const int W = 800, Hh = 640;
  const Texture tex = AprilGridTexture(b, wide);
  ErrorStats stats;
  for (int view = 0; view < 3; ++view) {
    const Eigen::Matrix3d H = View(b.Width(), b.Height(), W, Hh, 0, 1.0, view);
    const Frame f = ToFrame(Render(W, Hh, H, tex, 0.8, 2.0, 80 + view));
    const auto obs = DetectBoard(b, f);
    ASSERT_TRUE(obs.has_value()) << "view " << view;
    EXPECT_EQ(obs->markers_detected, b.rows * b.cols);
    EXPECT_EQ(obs->corner_ids.size(), 4u * b.rows * b.cols);
    Compare(b, H, *obs, &stats);
  }
  tag36h11_destroy(wide);
  Report("AprilGrid, Kalibr 2-cell border", stats);
  ExpectAccurate(stats);
}

// Boards printed inverted (white on black, as caliscope prints its ChArUco boards): the negative of
// the usual render is not found as printed, and is found whole and as accurately with
// Board::inverted.
TEST(DetectBoard, InvertedBoardsAreFoundWhenMarked) {
  FamilyHolder fam;
  for (Board b : {AprilGridBoard(), CharucoBoard()}) {
    const bool grid = b.type == Board::Type::kAprilGrid;
    const int W = grid ? 800 : 640, Hh = grid ? 640 : 800;
    const Texture tex = grid ? AprilGridTexture(b, fam.f) : CharucoTexture(b);
    ErrorStats stats;
    for (int view = 0; view < 3; ++view) {
      const Eigen::Matrix3d H = View(b.Width(), b.Height(), W, Hh, 0, 1.0, view);
      Frame f = ToFrame(Render(W, Hh, H, tex, 0.8, 2.0, 70 + view));
      for (std::uint8_t& p : f.pixels) p = static_cast<std::uint8_t>(255 - p);
      b.inverted = false;
      EXPECT_FALSE(DetectBoard(b, f).has_value()) << ToString(b.type) << " view " << view;
      b.inverted = true;
      const auto obs = DetectBoard(b, f);
      ASSERT_TRUE(obs.has_value()) << ToString(b.type) << " view " << view;
      EXPECT_EQ(obs->markers_detected, grid ? b.rows * b.cols : 17);
      EXPECT_EQ(obs->corner_ids.size(), grid ? 4u * b.rows * b.cols : 24u);
      Compare(b, H, *obs, &stats);
    }
    Report(grid ? "AprilGrid, inverted" : "ChArUco, inverted", stats);
    ExpectAccurate(stats);
  }
}

// interpolateCornersCharuco with a camera (board pose from the markers, corners projected and
// refined): same convention shift.
TEST(DetectBoard, CharucoWithCameraPixelConvention) {
  const Board b = CharucoBoard();
  const int W = 640, Hh = 800;
  const Camera cam("synthetic", W, Hh, 800, 800, 320, 400, 0, DistortionModel::kRadialTangential,
                   {0, 0, 0, 0, 0});
  const Texture tex = CharucoTexture(b);
  ErrorStats stats;
  for (int view = 0; view < kViews; ++view) {
    const Eigen::Matrix3d R = (Eigen::AngleAxisd(0.35 - 0.1 * view, Eigen::Vector3d::UnitX()) *
                               Eigen::AngleAxisd(-0.2 + 0.15 * view, Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(0.1 * view - 0.05, Eigen::Vector3d::UnitZ()))
                                  .toRotationMatrix();
    const Eigen::Vector3d centre(0.5 * b.Width(), 0.5 * b.Height(), 0.0);
    const Eigen::Vector3d t = Eigen::Vector3d(0.003 * view, -0.002, 0.5) - R * centre;
    Eigen::Matrix3d Rt;
    Rt << R.col(0), R.col(1), t;
    const Eigen::Matrix3d H = cam.K() * Rt;
    DetectionOptions o;
    o.camera = &cam;
    const auto obs = DetectBoard(b, ToFrame(Render(W, Hh, H, tex, 0.8, 2.0, 50 + view)), o);
    ASSERT_TRUE(obs.has_value());
    EXPECT_EQ(obs->corner_ids.size(), 24u);
    Compare(b, H, *obs, &stats);
  }
  Report("ChArUco, interpolateCornersCharuco with camera", stats);
  ExpectAccurate(stats);
}

TEST(DetectBoard, ChessboardPixelConventionAndColourOrientation) {
  // 8 × 5 squares: rows + cols odd, so square (0, 0)'s colour fixes the orientation even for an
  // upside-down view.
  const Board b = ChessBoard(8, 5);
  const int W = 800, Hh = 600;
  const char* names[4] = {"chessboard, findChessboardCorners",
                          "chessboard, + cornerSubPix (default)",
                          "chessboard, findChessboardCornersSB", "chessboard, SB + cornerSubPix"};
  ErrorStats stats[4];
  for (int view = 0; view < 2 * kViews; ++view) {
    const int turn = 2 * (view % 2);
    const Eigen::Matrix3d H = View(b.Width(), b.Height(), W, Hh, turn, 0.9, view);
    const Frame f = ToFrame(Render(W, Hh, H, ChessTexture(b), 0.8, 2.0, 40 + view));
    for (int v = 0; v < 4; ++v) {
      DetectionOptions o;
      o.refine_corners = v % 2 == 1;
      o.chessboard_sector_based = v >= 2;
      const auto obs = DetectBoard(b, f, o);
      ASSERT_TRUE(obs.has_value()) << "view " << view;
      ASSERT_EQ(obs->corner_ids.size(), 28u);
      Compare(b, H, *obs, &stats[v]);
    }
  }
  for (int v = 0; v < 4; ++v) Report(names[v], stats[v]);
  EXPECT_LT(stats[0].rms(), 0.3);  // every id right (upright and upside down)
  EXPECT_LT(stats[2].rms(), 0.3);
  ExpectAccurate(stats[1]);
  ExpectAccurate(stats[3]);
}

TEST(DetectBoard, SymmetricChessboardFollowsTheImageXRule) {
  // 8 × 6 squares: symmetric under 180°, so an upside-down view gets id 0 at the truth's last
  // corner (board +x is made to point along image +x).
  const Board b = ChessBoard(8, 6);
  const int W = 800, Hh = 600;
  const int n = (b.cols - 1) * (b.rows - 1);
  for (int turn : {0, 2}) {
    const Eigen::Matrix3d H = View(b.Width(), b.Height(), W, Hh, turn, 0.9);
    const auto obs = DetectBoard(b, ToFrame(Render(W, Hh, H, ChessTexture(b), 0.8, 2.0)));
    ASSERT_TRUE(obs.has_value());
    ASSERT_EQ(static_cast<int>(obs->corner_ids.size()), n);
    std::map<int, Eigen::Vector2d> truth;
    for (const Board::Corner& c : b.Corners()) truth[c.id] = Apply(H, c.position.head<2>());
    for (int i = 0; i < n; ++i) {
      const int expect = turn == 0 ? i : n - 1 - i;
      EXPECT_LT((obs->pixels[i] - truth.at(expect)).norm(), 0.2) << "turn " << turn << " id " << i;
    }
    EXPECT_GT(obs->pixels[1].x() - obs->pixels[0].x(), 0.0);
  }
}

// ---------------------------------------------------------------------------------------------
// Real photos.

TEST(DetectBoard, OpenCvCharucoTutorialPhotos) {
  const Board b = CharucoBoard();
  const Camera cam = ReadOpenCvYamlCamera(
      testing::SharedData("camera/opencv_charuco_tutorial/tutorial_camera_charuco.yml"));
  int images = 0;
  for (int i = 0; i < 4; ++i) {
    char name[64];
    std::snprintf(name, sizeof name, "camera/opencv_charuco_tutorial/img_%02d.jpg", i);
    const cv::Mat img = cv::imread(testing::SharedData(name), cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(img.empty()) << name;
    const auto obs = DetectBoard(b, img.data, img.cols, img.rows, img.step);
    ASSERT_TRUE(obs.has_value()) << name;
    std::printf("  %s: %zu corners, %d markers, homography rms %.3f px\n", name,
                obs->corner_ids.size(), obs->markers_detected, obs->homography_rms_px);
    EXPECT_GE(obs->corner_ids.size(), 12u);
    EXPECT_LT(obs->homography_rms_px, 1.0);
    // With the reference intrinsics: the same corners to a fraction of a pixel.
    DetectionOptions with_camera;
    with_camera.camera = &cam;
    const auto obs_k = DetectBoard(b, img.data, img.cols, img.rows, img.step, with_camera);
    ASSERT_TRUE(obs_k.has_value()) << name;
    std::map<int, Eigen::Vector2d> plain;
    for (std::size_t k = 0; k < obs->corner_ids.size(); ++k)
      plain[obs->corner_ids[k]] = obs->pixels[k];
    double worst = 0.0;
    int common = 0;
    for (std::size_t k = 0; k < obs_k->corner_ids.size(); ++k) {
      const auto it = plain.find(obs_k->corner_ids[k]);
      if (it == plain.end()) continue;
      worst = std::max(worst, (it->second - obs_k->pixels[k]).norm());
      ++common;
    }
    std::printf(
        "    with camera: %zu corners, rms %.3f px, worst difference %.3f px on %d common\n",
        obs_k->corner_ids.size(), obs_k->homography_rms_px, worst, common);
    EXPECT_GE(common, 12);
    EXPECT_LT(worst, 0.5);
    ++images;
  }
  EXPECT_EQ(images, 4);
}

TEST(DetectBoard, Pose2SimCheckerboards) {
  Board b = ChessBoard(5, 8);  // 4 × 7 inner corners, 60 mm squares
  b.square_size_m = 0.06;
  for (const char* cam : {"int_cam01_img", "int_cam02_img"}) {
    const std::string dir =
        testing::SharedData(std::string("camera/pose2sim_checkerboards/") + cam);
    int total = 0, found = 0, found_raw = 0;
    double worst_rms = 0.0, sum_rms = 0.0, sum_rms_raw = 0.0;
    for (const auto& e : std::filesystem::directory_iterator(dir)) {
      if (e.path().extension() != ".jpg") continue;
      const cv::Mat img = cv::imread(e.path().string(), cv::IMREAD_GRAYSCALE);
      ASSERT_FALSE(img.empty());
      ++total;
      DetectionOptions raw;
      raw.refine_corners = false;
      const auto unrefined = DetectBoard(b, img.data, img.cols, img.rows, img.step, raw);
      if (unrefined) {
        ++found_raw;
        sum_rms_raw += unrefined->homography_rms_px;
      }
      const auto obs = DetectBoard(b, img.data, img.cols, img.rows, img.step);
      if (obs) {
        ++found;
        sum_rms += obs->homography_rms_px;
        worst_rms = std::max(worst_rms, obs->homography_rms_px);
        EXPECT_EQ(obs->corner_ids.size(), 28u);
      }
    }
    std::printf(
        "  %s: board found in %d of %d frames; homography rms mean %.3f px, worst %.3f px "
        "(unrefined OpenCV corners: %d found, mean %.3f px)\n",
        cam, found, total, sum_rms / std::max(found, 1), worst_rms, found_raw,
        sum_rms_raw / std::max(found_raw, 1));
    EXPECT_EQ(total, 7);
    // OpenCV's detector itself misses cam02_06 (the board is cut by the image edge).
    EXPECT_GE(found, 6);
    EXPECT_LT(worst_rms, 0.6);
  }
}

// ---------------------------------------------------------------------------------------------
// Bad input.

TEST(DetectBoard, EmptyImageAndAbsentBoardGiveNullopt) {
  const Frame empty;
  EXPECT_FALSE(DetectBoard(AprilGridBoard(), empty).has_value());
  EXPECT_FALSE(DetectBoard(CharucoBoard(), empty).has_value());
  EXPECT_FALSE(DetectBoard(ChessBoard(8, 5), empty).has_value());
  Frame grey;
  grey.width = 320;
  grey.height = 240;
  grey.pixels.assign(320 * 240, 128);
  for (std::size_t i = 0; i < grey.pixels.size(); i += 7) grey.pixels[i] = 90;
  EXPECT_FALSE(DetectBoard(AprilGridBoard(), grey).has_value());
  EXPECT_FALSE(DetectBoard(CharucoBoard(), grey).has_value());
  EXPECT_FALSE(DetectBoard(ChessBoard(8, 5), grey).has_value());
  Frame short_buffer = grey;
  short_buffer.pixels.resize(100);
  EXPECT_THROW(DetectBoard(ChessBoard(8, 5), short_buffer), Error);
}

TEST(DetectBoard, UnknownFamilyThrows) {
  Board b = AprilGridBoard();
  b.family = "nope";
  Frame f;
  f.width = 10;
  f.height = 10;
  f.pixels.assign(100, 0);
  EXPECT_THROW(DetectBoard(b, f), Error);
}

TEST(FitHomographyRms, ExactForProjectedPoints) {
  Eigen::Matrix3d H;
  H << 800, 20, 100, -15, 790, 60, 0.05, 0.02, 1;
  std::vector<Eigen::Vector2d> plane, px;
  for (int i = 0; i < 5; ++i) {
    for (int j = 0; j < 4; ++j) {
      plane.emplace_back(0.1 * i, 0.1 * j);
      px.push_back(Apply(H, plane.back()));
    }
  }
  EXPECT_LT(FitHomographyRms(plane, px), 1e-4);
  px[3].x() += 3.0;
  std::vector<double> res;
  EXPECT_GT(FitHomographyRms(plane, px, &res), 0.3);
  EXPECT_EQ(std::max_element(res.begin(), res.end()) - res.begin(), 3);
  EXPECT_TRUE(std::isnan(FitHomographyRms({plane[0]}, {px[0]})));
}

TEST(AprilTagDetector, TimingOn720p) {
#if defined(__SANITIZE_ADDRESS__) || !defined(NDEBUG)
  GTEST_SKIP() << "timings only mean something in optimised builds";
#endif
  // Informational: a 1280×720 frame with 20 standalone tags (≈ 55 px) on a textured background.
  FamilyHolder fam;
  Board b = AprilGridBoard();
  b.rows = 4;
  b.cols = 5;
  const Texture grid = AprilGridTexture(b, fam.f, false);
  const Texture tex = [&](double x, double y) {
    if (x < -0.02 || y < -0.02 || x > b.Width() + 0.02 || y > b.Height() + 0.02) {
      // Blocky clutter (uniform blocks keep the supersampled rendering fast).
      const int k =
          static_cast<int>(std::floor(x * 130)) * 7 + static_cast<int>(std::floor(y * 90)) * 3;
      return 0.2 + 0.3 * (((k % 5) + 5) % 5) / 2.0;
    }
    return grid(x, y);
  };
  const Eigen::Matrix3d H = View(b.Width(), b.Height(), 1280, 720, 0, 0.6);
  const cv::Mat img = Render(1280, 720, H, tex, 0.8, 2.0);
  std::map<int, Eigen::Vector2d> truth;
  for (const Board::Corner& c : b.Corners()) truth[c.id] = Apply(H, c.position.head<2>());
  for (double dec : {1.0, 2.0}) {
    for (bool refine : {false, true}) {
      vision::AprilTagOptions o;
      o.quad_decimate = dec;
      o.refine_corners = refine;
      const vision::AprilTagDetector det("tag36h11", o);
      det.Detect(img.data, img.cols, img.rows, img.step);
      const auto t0 = std::chrono::steady_clock::now();
      std::vector<vision::TagDetection> tags;
      constexpr int kRuns = 3;
      for (int i = 0; i < kRuns; ++i) tags = det.Detect(img.data, img.cols, img.rows, img.step);
      const double ms =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() /
          kRuns;
      ErrorStats s;
      for (const vision::TagDetection& t : tags) {
        for (int k = 0; k < 4; ++k) s.Add(t.corners[k] - truth.at(4 * (t.id - b.first_id) + k));
      }
      std::printf(
          "  720p tag36h11, quad_decimate %.0f, %s: %.1f ms, %zu of 20 tags, corner rms %.3f px\n",
          dec, refine ? "edge-line refined" : "raw", ms, tags.size(), s.rms());
      EXPECT_GE(tags.size(), 15u);
      if (refine) {
        EXPECT_LT(s.rms(), 0.1);
      }
    }
  }
}

}  // namespace
}  // namespace kt::calib
