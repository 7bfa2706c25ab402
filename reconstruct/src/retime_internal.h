// Re-timing a camera's pixel tracks: the value of a per-frame 2-D track at a fractional frame
// (used by ReconstructSession for the session's known time offsets and by ApplyDiagnosisFixes
// for estimated ones).
#pragma once

#include <Eigen/Core>
#include <cmath>

namespace kt::reconstruct::internal {

// The track's pixel at fractional frame x, where at(f) returns a pointer to the pixel of frame f
// or null when the track has none: cubic Lagrange through frames ⌊x⌋ − 1 … ⌊x⌋ + 2 when all four
// exist, else linear between ⌊x⌋ and ⌊x⌋ + 1, else the pixel of frame x itself when x is an
// integer (within 1e-9). False when none of these exists.
template <typename At>
bool InterpolateTrack(const At& at, double x, Eigen::Vector2d* out) {
  const int i0 = static_cast<int>(std::floor(x));
  const double t = x - i0;
  const Eigen::Vector2d *p0 = at(i0), *p1 = at(i0 + 1), *pm = at(i0 - 1), *p2 = at(i0 + 2);
  if (p0 && p1 && pm && p2) {
    const double wm = -t * (t - 1.0) * (t - 2.0) / 6.0;
    const double w0 = (t + 1.0) * (t - 1.0) * (t - 2.0) / 2.0;
    const double w1 = -(t + 1.0) * t * (t - 2.0) / 2.0;
    const double w2 = (t + 1.0) * t * (t - 1.0) / 6.0;
    *out = wm * *pm + w0 * *p0 + w1 * *p1 + w2 * *p2;
  } else if (p0 && p1) {
    *out = (1.0 - t) * *p0 + t * *p1;
  } else if (p0 && t < 1e-9) {
    *out = *p0;
  } else {
    return false;
  }
  return true;
}

}  // namespace kt::reconstruct::internal
