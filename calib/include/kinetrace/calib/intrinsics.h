// Intrinsic calibration of one camera from planar-board observations.
//
// Pipeline (deterministic: no random numbers, inputs processed in their given order):
//  1. Validation: every view's ids must be Board::Corners() ids (unique within the view), pixels
//     finite and inside the image (−0.5 … size − 0.5), the view's image size (when given) equal
//     to `width` × `height`; otherwise kt::Error (kBadInput) naming the camera and frame.
//  2. View screening: a view is rejected (with its reason in IntrinsicsResult::views) when it has
//     fewer than `min_corners_per_view` corners, its corners are near-collinear on the board
//     (the smaller principal spread of their board positions is below `min_spread_ratio` times
//     the larger), the board→image homography (a normalised DLT) fails, or it nearly
//     duplicates a view with more corners (the board outline mapped through both homographies
//     moves by less than `duplicate_px`, i.e. the same board pose).
//  3. View selection: when more than `max_views` views remain, views are picked greedily: each
//     step takes the view that covers the most sensor cells (a grid of `coverage_cols` ×
//     `coverage_rows` cells) not yet covered, plus a pose-diversity bonus (the distance of its
//     normalized board-outline shape to the nearest selected one); ties go to the earlier view.
//  4. Initial estimate: closed form (Zhang's method with the principal point at the image centre,
//     no skew and no distortion; board poses from the homographies), a pure function of the
//     views bit for bit; cv::fisheye::calibrate for the fisheye model.
//  5. Refinement: a Ceres bundle adjustment of all intrinsics (fx, fy, cx, cy, the distortion
//     coefficients; skew fixed at 0) and every board pose jointly, with the templated
//     ProjectCameraPoint of core/camera.h. Then iterative outlier rejection: corners whose
//     residual norm exceeds max(`outlier_factor` × RMS, `min_outlier_px`), and views whose RMS
//     exceeds `view_outlier_factor` × the overall RMS, are dropped and the problem refit, until
//     nothing changes or `max_rejection_rounds` rounds.
//  6. Uncertainty: the parameter covariance σ² (JᵀJ)⁻¹ at the optimum (ceres::Covariance,
//     DENSE_SVD on Eigen) with σ² = RSS / (n − p), n = 2 × corners used, p = free parameters.
// With threads = 1 (and the radial–tangential model) the result is bit-identical on any
// thread and heap layout (tested).
#pragma once

#include "kinetrace/calib/board.h"
#include "kinetrace/calib/observations.h"
#include "kinetrace/core/camera.h"

#include <Eigen/Core>

#include <string>
#include <vector>

namespace kt::calib {

struct IntrinsicsOptions {
  // Lens model: radial–tangential with 4 (k1 k2 p1 p2), 5 (+k3) or 8 (+k4 k5 k6, rational)
  // coefficients, or fisheye with 4.
  DistortionModel model = DistortionModel::kRadialTangential;
  int distortion_count = 5;
  // Name of the resulting camera.
  std::string camera_name = "cam";
  // When ≥ 0 only views with this camera index are used; when −1 all views must share one
  // camera index (else kt::Error kUsage).
  int camera = -1;

  // View screening and selection.
  int max_views = 40;
  int min_corners_per_view = 6;
  double min_spread_ratio = 0.1;
  double duplicate_px = 3.0;
  int coverage_cols = 16;  // coverage grid (cells over the sensor); also used by the verdict
  int coverage_rows = 9;
  double diversity_weight = 10.0;  // cells worth one unit of normalized outline-shape distance

  // Outlier rejection.
  double outlier_factor = 3.0;
  double min_outlier_px = 0.5;
  double view_outlier_factor = 3.0;
  int max_rejection_rounds = 5;

  // Parameter constraints. fix_principal_point keeps (cx, cy) at the image centre
  // ((width − 1)/2, (height − 1)/2); fix_aspect_ratio keeps fy / fx = 1.
  bool fix_principal_point = false;
  bool fix_aspect_ratio = false;

  // Ceres. With threads = 1 a repeated call on one thread gives the same bits; on other
  // threads / heap layouts results agree to ≈ 1e-12 relative (docs/decisions.md, "Calibration
  // determinism"). More threads sum in a schedule-dependent order.
  int max_iterations = 100;
  int threads = 1;

  // Verdict thresholds.
  int min_views = 6;          // fewer used views → "too few views"
  double min_coverage = 0.5;  // fraction of coverage cells containing a used corner
  double max_rms_px = 1.0;    // overall RMS above → "high residual"
};

// One input view's fate.
struct IntrinsicsViewReport {
  int camera = 0;
  int frame = 0;
  int corners = 0;           // corners in the input view
  bool used = false;         // part of the final fit
  std::string reason;        // why it was not used (empty when used)
  int corners_rejected = 0;  // outlier corners dropped from a used view
  double rms_px = 0.0;       // RMS residual norm of its inlier corners (used views only)
  // Board pose in the camera frame (X_cam = R·X_board + t, metres), used views only.
  Eigen::Matrix3d board_rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d board_translation = Eigen::Vector3d::Zero();
};

// Residual (observed − projected, px) of one corner of a selected view at the final solution.
struct CornerResidual {
  int view = 0;  // index into IntrinsicsResult::views (= index of the input view)
  int corner_id = 0;
  Eigen::Vector2d residual = Eigen::Vector2d::Zero();
  bool inlier = true;  // false: rejected as an outlier
};

struct IntrinsicsStdDev {
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0;  // px (0 for fixed parameters)
  std::vector<double> distortion;                 // per coefficient, OpenCV order
};

struct IntrinsicsResult {
  Camera camera;                // identity pose, image size width × height
  double rms_px = 0.0;          // RMS residual norm over the inlier corners
  double initial_rms_px = 0.0;  // RMS residual norm at the initial estimate (closed form;
                                // cv::fisheye::calibrate's for the fisheye model) over the
                                // selected views' corners
  int corners_used = 0;
  int corners_rejected = 0;
  int views_used = 0;
  double coverage = 0.0;  // fraction of coverage cells holding an inlier corner
  double sigma_px = 0.0;  // √(RSS / (n − p)): per-axis noise estimate
  IntrinsicsStdDev stddev;
  std::vector<IntrinsicsViewReport> views;  // one per input view, in input order
  std::vector<CornerResidual> residuals;    // every corner of the selected views
  CalibrationVerdict verdict;
};

// Calibrates the intrinsics of one camera of image size `width` × `height` from `views` (see the
// file comment). Throws kt::Error: kBadInput for invalid observations (naming camera and frame)
// or when fewer than 3 views survive screening (the message lists the rejection reasons);
// kUsage for invalid options. Too few views (≥ 3), poor coverage and high residuals are reported
// in the verdict instead.
IntrinsicsResult CalibrateIntrinsics(const Board& board, int width, int height,
                                     const std::vector<ViewObservation>& views,
                                     const IntrinsicsOptions& options = {});

}  // namespace kt::calib
