#include "kinetrace/synthetic/rig_generator.h"

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"

namespace kt::synthetic {

Eigen::Matrix3d LookAtRotation(const Eigen::Vector3d& centre, const Eigen::Vector3d& target,
                               const Eigen::Vector3d& up) {
  const Eigen::Vector3d z = (target - centre).normalized();
  Eigen::Vector3d x = z.cross(up);
  if (x.norm() < 1e-9) throw Error::Usage("look-at: viewing direction parallel to up");
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d r;
  r.row(0) = x.transpose();
  r.row(1) = y.transpose();
  r.row(2) = z.transpose();
  return r;  // world → camera
}

Rig GenerateRig(const RigOptions& o) {
  if (o.cameras < 1 || o.cameras > 16) throw Error::Usage("synthetic rig: 1 to 16 cameras");
  if (o.width < 16 || o.height < 16) throw Error::Usage("synthetic rig: image too small");
  if (!(o.horizontal_fov_deg > 10.0 && o.horizontal_fov_deg < 150.0)) {
    throw Error::Usage("synthetic rig: horizontal field of view must be in (10°, 150°)");
  }
  if (!std::isfinite(o.arc_centre_deg)) throw Error::Usage("synthetic rig: arc centre not finite");
  if (!(o.arc_deg > 0.0 && o.arc_deg <= 360.0)) {
    throw Error::Usage("synthetic rig: the camera arc must be in (0°, 360°]");
  }
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  const double fov = o.horizontal_fov_deg * std::numbers::pi / 180.0;
  const double f0 = 0.5 * o.width / std::tan(0.5 * fov);
  const double ax = 0.5 * o.volume_x_m + o.distance_margin_m;
  const double az = 0.5 * o.volume_z_m + o.distance_margin_m;
  Rig rig;
  for (int i = 0; i < o.cameras; ++i) {
    // Evenly round the volume (offset by half a step), or evenly over an arc centred on +Z
    // with cameras at both ends.
    const double arc = o.arc_deg * std::numbers::pi / 180.0;
    const double phi = o.arc_centre_deg * std::numbers::pi / 180.0 +
                       (o.arc_deg >= 360.0 || o.cameras == 1
                            ? 2.0 * std::numbers::pi * i / o.cameras + std::numbers::pi / o.cameras
                            : -0.5 * arc + arc * i / (o.cameras - 1));
    const Eigen::Vector3d centre(ax * std::sin(phi), o.camera_height_m, az * std::cos(phi));
    const Eigen::Matrix3d r = LookAtRotation(centre, o.target);
    const double f = f0 * (1.0 + 0.015 * unit(rng));
    const double cx = 0.5 * (o.width - 1) + 8.0 * unit(rng);
    const double cy = 0.5 * (o.height - 1) + 8.0 * unit(rng);
    const double v = 1.0 + 0.2 * unit(rng);
    std::vector<double> d = {o.k1 * v, o.k2 * v, o.p1 * (1.0 + 0.2 * unit(rng)),
                             o.p2 * (1.0 + 0.2 * unit(rng)), o.k3 * v};
    rig.Add(Camera("cam_" + std::to_string(i), o.width, o.height, f, f, cx, cy, 0.0,
                   DistortionModel::kRadialTangential, d, r, -(r * centre)));
  }
  return rig;
}

}  // namespace kt::synthetic
