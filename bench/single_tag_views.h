// What the single-tag tables (kt_bent_tag_table, kt_smear_tag_table) share: their camera, the
// libapriltag set-up a user would run, a tag's random orientation and a timer.
#pragma once

#include <Eigen/Geometry>
#include <chrono>

#include "kinetrace/core/camera.h"
#include "kinetrace/vision/apriltag_detector.h"

namespace kt::bench {

// A 1280×720 pinhole camera, f = 1100 px, no distortion.
inline Camera TableCamera() {
  return Camera("c", 1280, 720, 1100.0, 1100.0, 639.5, 359.5, 0.0,
                DistortionModel::kRadialTangential, {0.0, 0.0, 0.0, 0.0});
}

// libapriltag as the tracker runs it (sharpened, contrast threshold 40).
inline vision::AprilTagOptions TableDetectorOptions() {
  vision::AprilTagOptions ao;
  ao.sharpening = 3.0;
  ao.min_white_black_diff = 40;
  return ao;
}

// A tag's orientation (tag → camera): yaw within ±50°, pitch within ±40°, any roll, from three
// draws of `uniform` (each uniform in [−1, 1]; roll, pitch, yaw in that order).
template <typename Uniform>
Eigen::Matrix3d RandomTagRotation(Uniform&& uniform) {
  constexpr double d = 3.14159265358979323846 / 180.0;
  const double roll = 180.0 * uniform();
  const double pitch = 40.0 * uniform();
  const double yaw = 50.0 * uniform();
  return (Eigen::AngleAxisd(yaw * d, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(pitch * d, Eigen::Vector3d::UnitX()) *
          Eigen::AngleAxisd(roll * d, Eigen::Vector3d::UnitZ()))
      .toRotationMatrix();
}

// Seconds since t0.
inline double Since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace kt::bench
