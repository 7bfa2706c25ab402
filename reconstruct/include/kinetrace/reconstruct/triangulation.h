// N-view triangulation of landmarks with per-point residuals.
//
// Pixels (OpenCV convention) are undistorted to normalized coordinates, a linear least-squares
// triangulation (DLT rows x·P₃ − P₁, y·P₃ − P₂ per camera, inhomogeneous solve with the rows of
// each camera scaled by 1/depth of the previous estimate — one reweighting pass) gives the
// starting point, and an optional Gauss–Newton refinement minimises the reprojection error in
// pixels (the maximum-likelihood estimate for Gaussian pixel noise). When a camera's
// observation is an outlier, subsets with up to `max_dropped_cameras` cameras removed are tried
// and the smallest subset change whose residuals all fall below the threshold is kept.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "kinetrace/core/rig.h"

namespace kt::reconstruct {

struct Observation2D {
  int camera = 0;         // index into the rig
  Eigen::Vector2d pixel;  // OpenCV pixel convention
};

struct TriangulationOptions {
  bool refine = true;  // Gauss–Newton on the reprojection error
  int refine_iterations = 8;
  int min_cameras = 2;
  int max_dropped_cameras = 1;  // robust camera-subset selection (0 = off)
  double outlier_threshold_px = 4.0;
  double min_angle_deg = 1.0;  // points whose rays meet at less than this are invalid
};

struct TriangulatedPoint {
  bool valid = false;
  Eigen::Vector3d position = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  std::vector<int> cameras;                // cameras used, ascending
  std::vector<int> dropped_cameras;        // observations rejected as outliers
  std::vector<Eigen::Vector2d> residuals;  // per used camera: observed − projected (px)
  std::uint64_t camera_mask = 0;           // bit i = camera i used
  double rms_px = std::numeric_limits<double>::quiet_NaN();
  // RMS distance of the point from the observation rays (m): what C3D calls the residual.
  double ray_distance_m = std::numeric_limits<double>::quiet_NaN();
  double angle_deg = 0.0;  // largest angle between two used rays
};

class Triangulator {
 public:
  explicit Triangulator(const Rig& rig, TriangulationOptions options = {});

  const Rig& rig() const { return rig_; }
  const TriangulationOptions& options() const { return options_; }

  // Triangulates one landmark from its observations (at most one per camera; a camera listed
  // twice, an index outside the rig or a pixel without preimage is ignored).
  TriangulatedPoint Triangulate(const std::vector<Observation2D>& observations) const;

  // The linear step alone on undistorted normalized coordinates: cameras[i] observed normalized[i]
  // (x/z, y/z). Returns false when the system is singular.
  bool Linear(const int* cameras, const Eigen::Vector2d* normalized, int n,
              Eigen::Vector3d* point) const;

 private:
  TriangulatedPoint Solve(const std::vector<int>& cams, const std::vector<Eigen::Vector2d>& pixels,
                          const std::vector<Eigen::Vector2d>& normalized) const;

  Rig rig_;
  TriangulationOptions options_;
  std::vector<Eigen::Matrix<double, 3, 4>> projection_;  // [R | t] per camera
  std::vector<Eigen::Vector3d> centre_;
};

// The Cramér–Rao bound of a triangulated point: the covariance (Σᵢ Jᵢᵀ Jᵢ / σ²)⁻¹ with Jᵢ the
// 2×3 Jacobian of camera i's projection at `point`, for isotropic Gaussian pixel noise σ (px).
Eigen::Matrix3d TriangulationCramerRao(const Rig& rig, const std::vector<int>& cameras,
                                       const Eigen::Vector3d& point, double sigma_px);

}  // namespace kt::reconstruct
