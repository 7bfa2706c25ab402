#include "tag_centre.h"

#include <Eigen/Geometry>
#include <cmath>

namespace kt::reconstruct::internal {
namespace {

// Intersection of two lines through (a, b) and (c, d) in the plane.
bool Intersect(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c,
               const Eigen::Vector2d& d, Eigen::Vector2d* x) {
  const Eigen::Vector3d l1 =
      Eigen::Vector3d(a.x(), a.y(), 1).cross(Eigen::Vector3d(b.x(), b.y(), 1));
  const Eigen::Vector3d l2 =
      Eigen::Vector3d(c.x(), c.y(), 1).cross(Eigen::Vector3d(d.x(), d.y(), 1));
  const Eigen::Vector3d p = l1.cross(l2);
  if (std::abs(p.z()) < 1e-15) return false;
  *x = p.head<2>() / p.z();
  return true;
}

}  // namespace

bool TagCentre(const Camera& cam, const vision::TagDetection& d, Eigen::Vector2d* centre) {
  Eigen::Vector2d n[4];
  for (int k = 0; k < 4; ++k) {
    const auto u = cam.Undistort(d.corners[k]);
    if (!u) return false;
    n[k] = *u;
  }
  Eigen::Vector2d x;
  if (!Intersect(n[0], n[2], n[1], n[3], &x)) return false;
  *centre = cam.DistortToPixel(x) + d.centre_offset_px;
  return centre->allFinite();
}

}  // namespace kt::reconstruct::internal
