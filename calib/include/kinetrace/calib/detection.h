// Calibration-board detection (AprilGrid, ChArUco, chessboard) in 8-bit grey images.
//
// Pixel convention (every function here): OpenCV's — pixel centres at integer coordinates, (0, 0)
// is the centre of the top-left pixel, so the image spans [−0.5, width − 0.5] × [−0.5, height −
// 0.5]. The detectors underneath use other conventions and are converted here:
//   * AprilGrid tags come from vision::AprilTagDetector, already in OpenCV's convention, and are
//     refined at full resolution (vision::RefineTagCorners) by default.
//   * OpenCV 4.6 interpolateCornersCharuco returns its corners +0.5 px off; they are shifted back
//     (docs/decisions.md, "OpenCV's ChArUco corner offset").
//   * findChessboardCorners / findChessboardCornersSB and cornerSubPix use OpenCV's convention.
// Tests on supersampled synthetic images with corners at known coordinates prove each conversion
// (tests/calib/detection_test.cc).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "kinetrace/calib/board.h"
#include "kinetrace/core/camera.h"
#include "kinetrace/vision/apriltag_detector.h"
#include "kinetrace/vision/footage.h"

namespace kt::calib {

// One detected board in one image: the corners found, by Board::Corners() id (ascending ids).
struct BoardObservation {
  std::vector<int> corner_ids;
  std::vector<Eigen::Vector2d> pixels;  // OpenCV convention, same order as corner_ids
  // RMS (px) of the corners about the least-squares board-plane → image homography fitted to the
  // corners kept. Large values mean lens distortion or a bent board as well as bad corners.
  double homography_rms_px = std::numeric_limits<double>::quiet_NaN();
  int markers_detected = 0;  // AprilGrid tags / ChArUco markers of this board (0 for chessboards)
};

struct DetectionOptions {
  // libapriltag's settings for AprilGrid tags: quad_decimate (≥ 1; 2 is faster but misses
  // small tags; refine_corners restores full accuracy), threads (≥ 1), min_white_black_diff
  // (0…255), min_cluster_pixels, libapriltag_refine_edges, max_bits_corrected, sharpening
  // (0 here: libapriltag on the image as given). apriltag.refine_corners is not used:
  // board corners are refined as refine_corners below says.
  // Boards use a contrast threshold of 20, not libapriltag's 5: same corners, ≈ 7× faster on
  // textured footage (docs/decisions.md, "The libapriltag contrast threshold").
  vision::AprilTagOptions apriltag{.min_white_black_diff = 20};
  // Refine corners at full resolution: AprilGrid tags by edge-line fits (vision::RefineTagCorners;
  // tags found only in the second, dilated pass need it and are dropped without it), chessboards by
  // cv::cornerSubPix. ChArUco corners are always refined by interpolateCornersCharuco. Measured on
  // synthetic boards (blur σ 0.8 px, noise 2 DN): AprilGrid RMS 0.15 → 0.05 px, chessboard
  // 0.13 → 0.045 px; on the real 1088×1920 Pose2Sim checkerboard frames the homography RMS
  // drops from ≈ 1.1 to ≈ 0.3 px.
  bool refine_corners = true;
  // cv::cornerSubPix half window (the window is 2·h + 1 px wide); 0 = automatic, a tenth of the
  // square (chessboard) or tag (AprilGrid) edge in the image, 2…15 px. Always capped so that the
  // window stays clear of the neighbouring edges.
  int refine_half_window_px = 0;
  // AprilGrid: refine with cv::cornerSubPix at the X-junctions instead of edge-line fits
  // (vision::RefineTagCorners).
  bool apriltag_corner_subpix = false;
  // AprilGrid: after that refinement, fit each tag's whole known pattern (black square, data
  // bits, white ring, the gap squares at its corners) with one homography per tag
  // (vision::TagTemplateRefiner). A tag whose fit cannot run (too small, its white ring not wholly
  // in the image) keeps the corners above; a tag whose fit is rejected is dropped.
  bool apriltag_template_fit = false;
  // Homography check: corners whose residual exceeds max(this, 4 × the median residual) are
  // dropped one at a time (worst first, refitting after each), and a view whose RMS then still
  // exceeds this is rejected. (Lens distortion alone gives ≈ 1–1.5 px RMS on the Pose2Sim
  // checkerboard frames, 1088×1920.)
  double max_homography_rms_px = 2.0;
  // Fewest corners for a view to count; ≤ 0 means the board-type default: AprilGrid 8 (two tags),
  // ChArUco 6, chessboard all (cols − 1)·(rows − 1).
  int min_corners = 0;
  // Chessboard: try cv::findChessboardCornersSB first (slower), the classic detector second; by
  // default the other way round.
  bool chessboard_sector_based = false;
  // ChArUco only: when set (radial–tangential model), interpolateCornersCharuco projects the
  // corners through a board pose estimated with this camera instead of local homographies.
  const kt::Camera* camera = nullptr;
};

// Detects `board` in `image` (in its negative for a board printed inverted, Board::inverted).
// std::nullopt when the image is empty or the board is not found
// (too few corners, homography check failed) — never an exception for image content. Throws
// kt::Error (kBadInput) when the board is invalid (Board::Validate), kUsage for impossible options
// (apriltag.quad_decimate < 1, apriltag.threads < 1, apriltag.min_white_black_diff outside
// 0…255, refine_half_window_px < 0), or when the frame's pixel buffer is smaller than
// width·height.
//
// AprilGrid: libapriltag segments the thresholded image, and where Kalibr's gap squares touch a
// tag's corners diagonally the black regions merge and the tag is lost (only 6–11 of 20 tags on
// the synthetic test grids). With refine_corners on, the first pass therefore runs on the image
// with white dilated by 1 px (3×3), which separates them (those tags are kept only once their
// corners are refined on the original image); a pass on the original image then looks for the
// small tags the dilation erodes, only in the region where the board's missing tags project
// (through the homography of the tags found) inside the image, or on the whole image when the
// first pass found no tag. Without refine_corners, a single pass on the original image.
//
// Corner ids: AprilGrid 4·(tag id − first_id) + k with k as in vision::TagDetection::corners;
// ChArUco OpenCV's charuco ids; chessboard row-major inner corners, id = r·(cols − 1) + c.
// Chessboard orientation rule (a chessboard has no ids; this is a convention): square (r, c) of
// the printed board is black when r + c is even, so square (0, 0) (top-left, beside corner 0) is
// black. Among the orderings of OpenCV's corner grid that keep the board's handedness (seen from
// the front) and its shape (the 180° rotation, plus ±90° for square grids), the one whose square
// (0, 0) is black in the image is chosen when the colour tells them apart (rows + cols odd, e.g.
// 5×8 squares); otherwise, and among equally coloured candidates, the one whose board +x axis
// (corner 0 → 1) points most nearly along image +x.
std::optional<BoardObservation> DetectBoard(const Board& board, const vision::Frame& image,
                                            const DetectionOptions& options = {});
// The same on a raw grey buffer (row stride in bytes ≥ width).
std::optional<BoardObservation> DetectBoard(const Board& board, const std::uint8_t* gray, int width,
                                            int height, int stride,
                                            const DetectionOptions& options = {});

// DetectBoard on the image enlarged 1.5× and 2× (bilinear), for a board whose tags are too small
// at the original resolution (the world frame board:N lying on the floor, seen steeply and far
// away): the detection with the most corners, its pixels mapped back to the original image's
// (OpenCV convention). Detection's pixel thresholds (homography RMS, smallest tag edge) then apply
// in enlarged pixels: 1.5–2× stricter. std::nullopt when neither finds the board; throws as
// DetectBoard does.
std::optional<BoardObservation> DetectBoardEnlarged(const Board& board, const std::uint8_t* gray,
                                                    int width, int height, int stride,
                                                    const DetectionOptions& options = {});

// Least-squares homography from board-plane points (x, y) to pixels and the RMS of the pixel
// residuals (px); `residuals` (optional) receives each point's residual. Needs ≥ 4 points in
// general position; returns NaN RMS otherwise.
double FitHomographyRms(const std::vector<Eigen::Vector2d>& plane,
                        const std::vector<Eigen::Vector2d>& pixels,
                        std::vector<double>* residuals = nullptr);

}  // namespace kt::calib
