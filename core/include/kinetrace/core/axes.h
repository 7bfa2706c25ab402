// Axis conventions, always explicit.
//
// Lab systems (Vicon, Qualisys, C3D files in general) are usually Z-up: X forward (walking
// direction), Y left, Z up. OpenSim is Y-up: X forward, Y up, Z right. kinetrace never converts
// implicitly; these functions say which rotation they apply.
#pragma once

#include <Eigen/Core>

#include "kinetrace/core/marker_trajectories.h"

namespace kt {

enum class UpAxis { kY, kZ };

// Rotation taking Z-up lab coordinates to Y-up OpenSim coordinates: −90° about X,
// (x, y, z) ↦ (x, z, −y).
Eigen::Matrix3d ZUpToYUpRotation();
// The inverse, +90° about X: (x, y, z) ↦ (x, −z, y).
Eigen::Matrix3d YUpToZUpRotation();
// Rotation taking coordinates with up axis `from` to up axis `to` (identity when equal).
Eigen::Matrix3d UpAxisRotation(UpAxis from, UpAxis to);

// Applies R to every position (valid samples only; invalid ones stay NaN).
void RotatePositions(const Eigen::Matrix3d& R, MarkerTrajectories* data);
void ConvertZUpToYUp(MarkerTrajectories* data);
void ConvertYUpToZUp(MarkerTrajectories* data);

}  // namespace kt
