// Least-squares rigid transform between two point sets (Söderkvist & Wedin 1993, the SVD
// method): the standard initialiser for a segment pose from its markers.
#pragma once

#include <Eigen/Core>
#include <optional>

#include "kinetrace/skeleton/model.h"

namespace kt::skeleton {

struct RigidFitOptions {
  // The local points must span a plane: the second singular value of the centred, weighted
  // local point matrix must be at least `min_planarity` times the first and at least
  // `min_spread_m` (metres, RMS distance from the centroid in that direction), else the fit is
  // refused (collinear or coincident points leave a rotation undetermined).
  double min_planarity = 1e-3;
  double min_spread_m = 1e-6;
};

// Finds the rotation R (det +1) and translation t minimising Σ_k w_k ‖R·local_k + t − world_k‖²
// for 3 × n point sets (n ≥ 3, metres): centroids, SVD of the weighted cross-covariance
// Σ w_k (world_k − w̄)(local_k − l̄)ᵀ = U Σ Vᵀ, R = U·diag(1, 1, det(U·Vᵀ))·Vᵀ (the determinant
// correction turns a reflection into the closest rotation), t = w̄ − R·l̄. `weights` (n values,
// ≥ 0) may be null for equal weights. Returns nullopt when n < 3, the sizes differ, a value is
// not finite, the weights sum to zero, or the local points are (nearly) collinear.
std::optional<RigidTransform> FitRigidTransform(const Eigen::Matrix3Xd& local,
                                                const Eigen::Matrix3Xd& world,
                                                const Eigen::VectorXd* weights = nullptr,
                                                const RigidFitOptions& options = {});

}  // namespace kt::skeleton
