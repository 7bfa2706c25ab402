// When the frames of one camera's calibration footage were exposed, on a common clock, and its
// board views moved to the instants of that clock's frames.
//
// Timing model (the one the trial footage uses, reconstruct/sync.h): the camera's frame k is
// exposed at
//     t(k) = (k / rate_ratio − frame_offset) / fps + time_offset_s,
// fps the footage's nominal frame rate, t on the reference clock whose frame f is at f / fps.
// The identity timing (0, 0, 1) is synchronised footage: frame k at the reference's frame k.
#pragma once

#include <vector>

#include "kinetrace/calib/observations.h"

namespace kt::calib {

struct FootageTiming {
  int frame_offset = 0;
  double time_offset_s = 0.0;
  double rate_ratio = 1.0;  // > 0

  bool IsIdentity() const { return frame_offset == 0 && time_offset_s == 0.0 && rate_ratio == 1.0; }
  // The camera's (fractional) frame exposed at reference frame f: the inverse of t(k).
  double FrameAt(double reference_frame, double fps) const {
    return rate_ratio * (reference_frame - fps * time_offset_s + frame_offset);
  }
  // The reference frame (fractional) at which the camera's frame k is exposed: t(k) · fps.
  double ReferenceFrameOf(double k, double fps) const {
    return k / rate_ratio - frame_offset + fps * time_offset_s;
  }
};

// One camera's board views (its own frames, ascending, unique) moved to the reference frames
// `reference_frames` (ascending) under `timing` at `fps` (Hz, > 0): for each reference frame f
// the camera's frame position p = timing.FrameAt(f); every corner seen in the four frames
// ⌊p⌋ − 1 … ⌊p⌋ + 2 is interpolated there by the cubic through them, else one seen in ⌊p⌋ and
// ⌊p⌋ + 1 linearly. A corner is left out where the interpolation's error estimate exceeds
// `max_error_px` (px; cubic: its departure from the parabola through the first three frames,
// the third difference × |(u + 1)·u·(u − 1)| / 6 at u = p − ⌊p⌋; linear: the step × min(u, 1 − u))
// and where it moves more than `max_step_fraction` of the view's extent (its corners'
// bounding-box diagonal) between consecutive frames (a mismatch, or motion no interpolation
// holds). Each view's velocities_px_s are the
// interpolant's derivative (px/s). A reference frame with fewer than `min_corners` corners
// gets no view. The output views carry frame = f and the input views' camera and image size.
std::vector<ViewObservation> ResampleViews(const std::vector<ViewObservation>& views,
                                           const FootageTiming& timing, double fps,
                                           const std::vector<int>& reference_frames,
                                           int min_corners = 4, double max_step_fraction = 0.2,
                                           double max_error_px = 0.2);

}  // namespace kt::calib
