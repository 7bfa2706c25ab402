// Internals of the decision stage shared by diagnose*.cc and camera_correction.cc: distribution
// quantiles and the joint per-camera correction estimate.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "kinetrace/core/rig.h"

namespace kt::reconstruct::internal {

// P(Z > z) for a standard normal Z.
double NormalSurvival(double z);
// z with P(Z > z) = alpha (0 < alpha < 1), by bisection on NormalSurvival (|error| < 1e-10).
double NormalUpperQuantile(double alpha);
// P(X > x) for X ~ χ²_k: exact closed forms for k = 1, 2, 3, the Wilson–Hilferty normal
// approximation for k > 3.
double ChiSquareSurvival(double x, int k);
// x with P(X > x) = alpha for X ~ χ²_k (bisection on ChiSquareSurvival).
double ChiSquareUpperQuantile(double alpha, int k);
// P(T > t) for T Student-t with `dof` > 0 degrees of freedom (not necessarily whole: effective
// sample sizes), from the regularised incomplete beta function; NaN for dof ≤ 0.
double StudentTSurvival(double t, double dof);
// t ≥ 0 with P(T > t) = alpha (0 < alpha ≤ 0.5; bisection, capped near 1e6 for dof ≈ 1 and
// tiny alpha).
double StudentTUpperQuantile(double alpha, double dof);

// One observation in the joint estimate.
struct JointObservation {
  int camera = 0;
  int point = 0;  // index into JointInput::points
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  Eigen::Vector2d velocity = Eigen::Vector2d::Zero();  // image velocity (px/s), 0 if unknown
};

struct JointInput {
  std::vector<Eigen::Vector3d> points;  // starting positions (m)
  std::vector<JointObservation> observations;
  double sigma_px = 0.1;  // noise used to normalise the residuals
  double huber_px = 0.0;  // > 0: Huber loss beyond this residual (px); 0: least squares
};

// Per camera 6 parameters: rotation ω (rad, axis-angle applied in the camera frame about the
// camera centre: X_cam' = exp(ω)·(R X + t)), pixel offset o (px), time offset δ (s): the model
// pixel is π(X_cam') + o + v·δ.
struct JointEstimate {
  bool ok = false;
  std::vector<Eigen::Matrix<double, 6, 1>> correction;  // gauge: Σ δ = 0
  Eigen::MatrixXd covariance;                           // 6·cameras square, scaled by s²
  std::vector<Eigen::Vector2d> residual_px;             // per observation after the fit
  std::vector<Eigen::Vector3d> points;                  // fitted points
  double reduced_chi2 = 1.0;                            // s² = RSS / dof (normalised)
  double sigma_px = 0.0;                                // σ of the fitted residuals (px)
};

// Solves the joint problem with Ceres (dense Schur, one thread: deterministic) and computes the
// covariance of the corrections from the Schur complement of the points. Points with fewer
// than 2 observations must not be passed.
JointEstimate EstimateCameraCorrections(const Rig& rig, const JointInput& input);

// exp(ω) applied to a camera pose about its centre: the corrected camera.
Camera RotatedCamera(const Camera& camera, const Eigen::Vector3d& omega);
// The camera with a JointEstimate correction's rotation and pixel offset applied (the offset as a
// principal-point shift; the time offset is not part of a camera).
Camera CorrectedCamera(const Camera& camera, const Eigen::Matrix<double, 6, 1>& correction);

}  // namespace kt::reconstruct::internal
