// Extrinsic (multi-camera) calibration from synchronized planar-board observations.
//
// Pipeline (deterministic: inputs sorted by (frame, camera), no random numbers):
//  1. Validation (kt::Error kBadInput naming the camera): every view's camera index must be one
//     of `intrinsics`, its image size (when given) equal to the camera's, its pixels inside the
//     image, its ids Board::Corners() ids. Every camera must see the board in at least one view
//     with `min_corners_per_view` corners, and be connected to the reference camera through
//     frames seen by two cameras.
//  2. Per camera-frame board pose from undistorted normalized points: the plane homography's
//     pose, then 8 Gauss–Newton steps on the normalized reprojection error (no cv::solvePnP,
//     whose results are not bitwise reproducible).
//  3. Camera graph: cameras are nodes; an edge joins two cameras that saw the board in the same
//     frames, weighted by the number of those frames. Its relative pose is the medoid of the
//     per-frame relative poses (the one with the least summed rotation-angle + distance to the
//     others), and its spread is their median deviation from it.
//  4. Initial camera poses by chaining the edge poses along the maximum spanning tree rooted at
//     the reference camera; initial board poses from the camera seeing most corners in a frame.
//  5. One Ceres bundle adjustment of all camera poses (the reference camera fixed: the gauge),
//     all board poses (with their motion where a rolling shutter saw them: line_delays_s) and
//     optionally the intrinsics, with a robust loss; outlier corners are
//     dropped with a shrinking threshold (`outlier_thresholds_px`, each followed by a refit),
//     then a final refit without the robust loss gives the covariance. Metric scale comes from
//     the board geometry.
//  6. World frame (see ExtrinsicsOptions::WorldFrame); the final rig and board poses are
//     expressed in it.
// All parameters live in one buffer at fixed offsets (Ceres orders parameter blocks by address
// in places); the pose covariance is computed on Eigen from the problem's Jacobian (board poses
// eliminated), not by ceres::Covariance (SuiteSparse on the system BLAS, whose kernels round
// with buffer alignment). With threads = 1 the result is bit-identical on the calling
// thread and on other threads with fragmented heaps (tested). More Ceres
// threads evaluate and eliminate in a schedule-dependent order: rounding-level differences
// (tested to 1e-9 rad / m).
#pragma once

#include "kinetrace/calib/board.h"
#include "kinetrace/calib/observations.h"
#include "kinetrace/core/camera.h"
#include "kinetrace/core/rig.h"

#include <Eigen/Core>

#include <optional>
#include <string>
#include <vector>

namespace kt::calib {

struct ExtrinsicsOptions {
  enum class WorldFrame {
    // World = the reference camera's frame (camera `reference_camera` gets R = I, t = 0).
    kCamera,
    // World = the board frame of frame `world_frame` (x right, y down, z into the board).
    kBoard,
    // World from a board lying face up on the floor at frame `world_frame`: origin at the board
    // origin, X = board x, Y = −board z (up), Z = board y. Right-handed, Y up.
    kBoardFloorYUp,
  };
  WorldFrame world = WorldFrame::kCamera;
  int reference_camera = 0;  // gauge of the adjustment; world for kCamera
  int world_frame = -1;      // frame index for kBoard / kBoardFloorYUp (must be solved)

  // When false (default) the intrinsics are held fixed; when true they are refined jointly
  // (fx, fy, cx, cy and every distortion coefficient; skew stays fixed).
  bool refine_intrinsics = false;

  // Rolling shutter (s per row, ≥ 0; one per camera, or empty: every camera global). Camera c's
  // corner in row v is seen (v − (h − 1)/2)·line_delays_s[c] after the frame's time — unless
  // its view gives the corner a velocity (ViewObservation::velocities_px_s), which says it was
  // moved to the frame's time already (MoveToFrameTime). Every frame with corners seen at other
  // times gets a board motion (angular velocity and the board origin's velocity, first order in
  // the row time) fitted with its pose, under a weak zero-mean Gaussian prior of standard
  // deviations board_turn_prior_rad_s and board_speed_prior_m_s (per px of residual: with
  // corners good to 0.2 px the prior is a fifth as wide). The motion is determined where
  // several cameras see the frame (each reads the board at other rows); in a frame one camera
  // sees, a pose mimics most of it and the prior holds the rest.
  std::vector<double> line_delays_s;
  double board_turn_prior_rad_s = 30.0;
  double board_speed_prior_m_s = 10.0;

  enum class Loss { kNone, kHuber, kCauchy };
  Loss loss = Loss::kHuber;
  double loss_scale_px = 1.0;
  // Rejection rounds: after each robust solve, corners with residual norm above the next
  // threshold are dropped and the problem is solved again.
  std::vector<double> outlier_thresholds_px = {10.0, 5.0, 3.0};
  int min_corners_per_view = 6;

  int max_iterations = 200;
  // Ceres threads; 1 = bitwise reproducible (see the file comment).
  int threads = 1;

  // Verdict thresholds.
  double max_rms_px = 1.0;    // overall or per-camera RMS above → "high residual"
  int min_shared_frames = 3;  // a spanning-tree edge with fewer → "weak link"
};

struct ExtrinsicsCameraReport {
  std::string name;
  double rms_px = 0.0;   // RMS residual norm of its inlier corners
  int observations = 0;  // inlier corners
  int rejected = 0;      // outlier corners dropped
  int views = 0;         // frames in which it saw the board (used)
  // Standard deviations from the final covariance, relative to the reference camera (which
  // has 0): total rotation uncertainty √(trace Σ_ω) in degrees, and the camera centre per world
  // axis in mm.
  double rotation_stddev_deg = 0.0;
  Eigen::Vector3d position_stddev_mm = Eigen::Vector3d::Zero();
};

struct CameraGraphEdge {
  int camera_a = 0;  // camera_a < camera_b
  int camera_b = 0;
  int shared_frames = 0;
  double rotation_spread_deg = 0.0;  // median deviation of per-frame relative poses
  double translation_spread_mm = 0.0;
  bool in_spanning_tree = false;
};

struct BoardPose {
  int frame = 0;
  // Board → world: X_world = rotation · X_board + translation (metres).
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
};

struct ExtrinsicsResult {
  Rig rig;  // cameras in input order, with poses in the world frame
  std::vector<ExtrinsicsCameraReport> cameras;
  std::vector<CameraGraphEdge> graph;  // ordered by (camera_a, camera_b)
  std::vector<BoardPose> board_poses;  // ordered by frame
  double rms_px = 0.0;
  double initial_rms_px = 0.0;  // at the initial estimate, over all corners
  int observations = 0;
  int rejected = 0;
  CalibrationVerdict verdict;
};

// Calibrates the rig's extrinsics (see the file comment). `intrinsics[i]` is camera i (name,
// image size — required —, K, distortion; its pose is ignored). Throws kt::Error (kBadInput)
// naming the camera for: a camera that never sees the board, a camera not connected to the
// reference camera, observations that do not match its image size; (kUsage) for invalid
// options (reference camera out of range, world frame not solved).
ExtrinsicsResult CalibrateExtrinsics(const Board& board, const std::vector<Camera>& intrinsics,
                                     const std::vector<ViewObservation>& views,
                                     const ExtrinsicsOptions& options = {});

// Linear (DLT) triangulation of one point from ≥ 2 calibrated cameras: pixels are undistorted to
// normalized coordinates, then the homogeneous least-squares solution of the stacked
// x·P₃ − P₁, y·P₃ − P₂ rows (P = [R | t]) is taken (smallest eigenvector of the 4×4 normal matrix).
// std::nullopt when fewer than two pixels can be undistorted or the point lies at infinity.
// `cameras` and `pixels` have equal length.
std::optional<Eigen::Vector3d> TriangulateDlt(const std::vector<const Camera*>& cameras,
                                              const std::vector<Eigen::Vector2d>& pixels);

}  // namespace kt::calib
