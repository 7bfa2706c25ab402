// Whether the landmarks and the observation table belong together (see diagnose.h,
// CheckLandmarksMatchObservations).
#include <algorithm>
#include <cmath>
#include <limits>
#include <tuple>

#include "diagnose_context.h"
#include "kinetrace/core/error.h"

namespace kt::reconstruct {

void CheckLandmarksMatchObservations(const Rig& rig, const MarkerTrajectories& landmarks,
                                     const std::vector<ObservationRecord>& observations,
                                     double tolerance_m, const std::string& landmarks_file,
                                     const std::string& observations_file) {
  using internal::Obs;
  if (!(tolerance_m > 0.0)) throw Error::Usage("diagnose: landmark_tolerance_m must be > 0");
  const int nf = static_cast<int>(landmarks.num_frames());
  const int nl = static_cast<int>(landmarks.num_markers());
  const int nc = static_cast<int>(rig.size());
  // The projection of the triangulated point each residual implies: pixel − residual.
  std::vector<Obs> implied;
  for (const ObservationRecord& r : observations) {
    if (r.frame < 0 || r.frame >= nf || r.landmark < 0 || r.landmark >= nl || r.camera < 0 ||
        r.camera >= nc || !r.pixel.allFinite() || !r.residual.allFinite()) {
      continue;
    }
    Obs o;
    o.frame = r.frame;
    o.landmark = r.landmark;
    o.camera = r.camera;
    o.pixel = r.pixel - r.residual;
    implied.push_back(o);
  }
  std::stable_sort(implied.begin(), implied.end(), [](const Obs& a, const Obs& b) {
    return std::tie(a.frame, a.landmark, a.camera) < std::tie(b.frame, b.landmark, b.camera);
  });
  long points = 0, off = 0;
  double worst = -1.0;  // m; infinite: the landmark has no position there or none fits
  int worst_frame = 0, worst_landmark = 0;
  std::vector<const Obs*> group;
  for (std::size_t i = 0; i < implied.size();) {
    std::size_t j = i;
    group.clear();
    while (j < implied.size() && implied[j].frame == implied[i].frame &&
           implied[j].landmark == implied[i].landmark) {
      if (group.empty() || group.back()->camera != implied[j].camera) group.push_back(&implied[j]);
      ++j;
    }
    const int f = implied[i].frame, l = implied[i].landmark;
    i = j;
    if (group.size() < 2) continue;
    ++points;
    double distance = std::numeric_limits<double>::infinity();
    if (landmarks.valid(f, l)) {
      const Eigen::Vector3d start = landmarks.position(f, l);
      Eigen::Vector3d x = start;
      Eigen::Matrix3d hessian;
      if (internal::RefinePoint(rig, group.data(), static_cast<int>(group.size()), &x, 10,
                                &hessian) &&
          x.allFinite()) {
        distance = (x - start).norm();
      }
    }
    if (distance <= tolerance_m) continue;
    ++off;
    if (distance > worst) {
      worst = distance;
      worst_frame = f;
      worst_landmark = l;
    }
  }
  if (off == 0) return;
  const std::string name = landmarks.marker_names()[worst_landmark];
  std::string what;
  if (!landmarks.valid(worst_frame, worst_landmark)) {
    what = name + " at frame " + std::to_string(worst_frame) +
           " has residuals in the table but no position in the landmarks";
  } else if (!std::isfinite(worst)) {
    what = "no point fits the residuals of " + name + " at frame " + std::to_string(worst_frame);
  } else {
    what = internal::Fmt("%.1f mm", 1e3 * worst) + " for " + name + " at frame " +
           std::to_string(worst_frame);
  }
  throw Error::BadInput(
      landmarks_file,
      "landmarks and residual table do not belong together: " + observations_file + " implies " +
          std::to_string(off) + " of " + std::to_string(points) + " triangulated points " +
          internal::Fmt("more than %.1f mm", 1e3 * tolerance_m) + " from these landmarks (worst: " +
          what + "), or the calibration is not the one they were triangulated with");
}

}  // namespace kt::reconstruct
