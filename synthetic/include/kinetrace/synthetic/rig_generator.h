// Simulated camera rigs: N cameras around a capture volume, looking at its centre, with
// realistic intrinsics and OpenCV radial–tangential distortion.
//
// World frame: Y up, floor at y = 0, the volume centred on the origin (OpenSim's convention, the
// same as the built-in body model).
#pragma once

#include <Eigen/Core>
#include <cstdint>

#include "kinetrace/core/camera.h"
#include "kinetrace/core/rig.h"

namespace kt::synthetic {

struct RigOptions {
  int cameras = 4;  // 1 … 16
  int width = 1280;
  int height = 720;
  double volume_x_m = 4.0;  // floor extent of the capture volume along X and Z
  double volume_z_m = 3.0;
  // Cameras stand on an ellipse `distance_margin_m` outside the volume's half-extents, at
  // `camera_height_m`, spread evenly in azimuth (first camera at +Z, i.e. beside the walking
  // line), all aimed at `target`.
  double distance_margin_m = 1.0;
  // < 360: the cameras stand evenly over an arc of this many degrees centred on +Z (beside the
  // walking line), the first and last at its ends — a one-sided lab (e.g. 120° for 3 cameras).
  double arc_deg = 360.0;
  // Azimuth of the arc's centre in degrees from +Z towards +X: 0 = beside the walking line, 90 =
  // ahead of the subject (the walking direction +X). Also turns an all-round ring.
  double arc_centre_deg = 0.0;
  double camera_height_m = 2.2;
  Eigen::Vector3d target = Eigen::Vector3d(0.0, 0.9, 0.0);
  double horizontal_fov_deg = 62.0;  // sets fx = fy; principal point near the image centre
  // Distortion per camera: radial–tangential [k1 k2 p1 p2 k3], varied per camera by the seed
  // around these values (±20 %).
  double k1 = -0.22;
  double k2 = 0.06;
  double p1 = 0.0006;
  double p2 = -0.0004;
  double k3 = 0.0;
  std::uint64_t seed = 1;  // intrinsics variations (principal point ±8 px, focal ±1.5 %)
};

// The rig (camera names "cam_0" …; poses world → camera in metres). Throws kt::Error (kUsage) on
// impossible options.
Rig GenerateRig(const RigOptions& options);

// A camera at `centre` looking at `target` with world `up` projecting upwards in the image
// (OpenCV camera frame: x right, y down, z forward).
Eigen::Matrix3d LookAtRotation(const Eigen::Vector3d& centre, const Eigen::Vector3d& target,
                               const Eigen::Vector3d& up = Eigen::Vector3d::UnitY());

}  // namespace kt::synthetic
