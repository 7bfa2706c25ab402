// Rotation helpers: the Rodrigues (axis-angle) vector and rotation matrices.
//
// A Rodrigues vector r = θ·a encodes the rotation by the angle θ = |r| (radians) about the unit
// axis a, as used by OpenCV (cv::Rodrigues) and by the anipose / Pose2Sim calibration TOML.
#pragma once

#include <Eigen/Core>

namespace kt {

// The rotation matrix of the Rodrigues vector `r` (R = exp([r]×)). Exact near θ = 0 (uses the
// Taylor series of sin θ/θ and (1 − cos θ)/θ² below θ = 1e-4) and valid for every angle.
Eigen::Matrix3d RotationFromRodrigues(const Eigen::Vector3d& r);

// The Rodrigues vector of the rotation matrix `R`, with angle θ in [0, π]. Accurate near θ = 0
// and near θ = π (where the axis is taken from the symmetric part R + Rᵀ instead of the
// skew-symmetric part). `R` must be a rotation matrix (see IsRotationMatrix); for a slightly
// non-orthonormal input, the result is that of a nearby rotation. At θ = π exactly, r and −r are
// the same rotation; either may be returned.
Eigen::Vector3d RodriguesFromRotation(const Eigen::Matrix3d& R);

// True when every entry of `R` is finite, ‖RᵀR − I‖_max ≤ tolerance and det R > 0.
bool IsRotationMatrix(const Eigen::Matrix3d& R, double tolerance = 1e-6);

}  // namespace kt
