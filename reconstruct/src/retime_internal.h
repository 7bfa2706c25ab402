// Re-timing a camera's pixel tracks: the value of a per-frame 2-D track at a time between its
// frames (used by ReconstructSession for the session's known time offsets and timestamps, and by
// ApplyFixes for estimated offsets).
#pragma once

#include <Eigen/Core>
#include <cmath>

namespace kt::reconstruct::internal {

// The track's pixel at time T, where at(i) points to the pixel of the camera's frame i (null
// when the track has none there) and time(i) is that frame's time (increasing in i), and i0 is
// the frame with time(i0) ≤ T < time(i0 + 1). The pixel of frame i0 or i0 + 1 itself when T is
// its time (within 1e-4 · max_gap: timestamps rounded to microseconds); else cubic Lagrange
// through frames i0 − 1 … i0 + 2 when all four exist and no two neighbours are more than max_gap
// apart, else linear between i0 and i0 + 1. False when neither neighbour is there, or frames i0
// and i0 + 1 are more than max_gap apart (a gap of dropped frames).
template <typename At, typename Time>
bool InterpolateTrackAt(const At& at, const Time& time, int i0, double T, double max_gap,
                        Eigen::Vector2d* out) {
  const double tol = 1e-4 * max_gap;
  const Eigen::Vector2d *p0 = at(i0), *p1 = at(i0 + 1);
  if (p0 != nullptr && std::abs(T - time(i0)) <= tol) {
    *out = *p0;
    return true;
  }
  if (p1 != nullptr && std::abs(time(i0 + 1) - T) <= tol) {
    *out = *p1;
    return true;
  }
  if (p0 == nullptr || p1 == nullptr) return false;
  const double t0 = time(i0), t1 = time(i0 + 1);
  if (!(t1 - t0 <= max_gap)) return false;
  const Eigen::Vector2d *pm = at(i0 - 1), *p2 = at(i0 + 2);
  if (pm != nullptr && p2 != nullptr && t0 - time(i0 - 1) <= max_gap &&
      time(i0 + 2) - t1 <= max_gap) {
    const double ts[4] = {time(i0 - 1), t0, t1, time(i0 + 2)};
    const Eigen::Vector2d* ps[4] = {pm, p0, p1, p2};
    Eigen::Vector2d sum = Eigen::Vector2d::Zero();
    for (int j = 0; j < 4; ++j) {
      double w = 1.0;
      for (int m = 0; m < 4; ++m) {
        if (m != j) w *= (T - ts[m]) / (ts[j] - ts[m]);
      }
      sum += w * *ps[j];
    }
    *out = sum;
  } else {
    const double u = (T - t0) / (t1 - t0);
    *out = (1.0 - u) * *p0 + u * *p1;
  }
  return true;
}

// The same on a track of consecutive frames with frame i at time i, at fractional frame x.
template <typename At>
bool InterpolateTrack(const At& at, double x, Eigen::Vector2d* out) {
  return InterpolateTrackAt(
      at, [](int i) { return static_cast<double>(i); }, static_cast<int>(std::floor(x)), x, 1.0,
      out);
}

}  // namespace kt::reconstruct::internal
