// Integer frame offsets of unsynchronised calibration footage from the board alone, before any
// extrinsic calibration: two cameras that film the same board at the same instants see it in
// poses whose relative pose (camera to camera) stays constant while the board moves; paired at a
// wrong offset, the poses belong to different instants and the relative pose wanders.
//
// For every camera (intrinsics known, e.g. from CalibrateIntrinsics) each view's board pose is
// found from its undistorted corners (the plane homography's pose, refined by Gauss–Newton). For a
// candidate offset d between a camera B and a camera A already placed, B's frame k is paired with
// A's frame k − d; a consensus relative pose is chosen among those of up to `hypotheses` evenly
// spaced pairs (the one with the least mean distance below; none that puts the cameras within
// min_baseline_m), and every pair scores the mean distance (px, capped at cap_px) in A's image
// between the board's four outline corners under A's pose and under B's pose moved by the
// consensus. The agreement at d is the mean over the pairs. A camera is placed against the placed
// camera with which it shares the most frames at its best offset; offsets compose (camera frame k
// shows reference frame k − frame_offset, as the session's frame_offset).
//
// Sub-frame timing: at the best offset, the rest is the shift (grid of 0.05 frame within ±1,
// parabola refined) at which B's poses, interpolated between its frames, agree best. The
// interpolation (over four frames, exact for motion up to quadratic in time) has the same noise
// gain wherever it samples: plain interpolation averages the noise by half at the midpoint
// between frames, and the agreement, which includes the noise, would draw every offset there.
// Then, camera by camera in the order placed, its timing is refined against the camera it was
// placed against (whose timing is final): in each window_s window the shift at which B's
// interpolated poses agree best with A's at A's instants gives the local offset, and a robust
// line through the windows' offsets gives the time offset, the rate ratio and their standard
// errors (a rate only as BoardOffsetOptions says). A camera whose rest the poses do not pin down
// (too few frames seen together, no minimum within a frame) is not placed (kInsufficient).
// Deterministic.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "kinetrace/calib/board.h"
#include "kinetrace/calib/observations.h"
#include "kinetrace/core/camera.h"

namespace kt::calib {

enum class BoardOffsetStatus {
  kReference,     // the reference camera
  kFound,         // one offset agrees clearly best
  kAmbiguous,     // two or more offsets agree about equally well
  kNoOverlap,     // at no offset does it see the board together with a placed camera often enough
  kInsufficient,  // no offset agrees distinctly better than the others (too little motion)
};
std::string_view ToString(BoardOffsetStatus status);  // "reference", "found", …

struct BoardOffsetOptions {
  double fps = 0.0;            // the footage's frame rate (Hz, > 0)
  int reference = 0;           // the reference camera
  double max_offset_s = 10.0;  // candidate offsets within ±this (s, > 0)
  double cap_px = 20.0;        // pair distances are capped here (px, > 0)
  int min_pairs = 12;          // a candidate counts only with this many frames seen together
  int max_pairs = 240;         // at most this many pairs (evenly spaced) are scored per candidate
  int hypotheses = 16;         // consensus relative poses tried per candidate
  int min_corners = 8;         // a view needs this many corners for its pose
  // A relative pose that puts the two cameras closer than this (m) is no hypothesis: cameras
  // stand apart, and a board moved the same way in front of each camera in turn would pair
  // them so at a wrong offset.
  double min_baseline_m = 0.2;
  // The best offset's agreement must lie below the curve's median by this fraction of the
  // median; another minimum (beyond ±2 frames) within ambiguity_fraction of the depth
  // (median − best) of the best is a rival (kAmbiguous).
  double min_depth_fraction = 0.5;
  double ambiguity_fraction = 0.25;
  // Timing refinement: windows of this length (s, > 0) of frames seen together with the camera
  // placed against, each with at least min_pairs / 2 pairs; a rate is fitted from at least 3
  // windows spanning min_rate_span_s and kept when it differs from 1 by 3 standard errors.
  double window_s = 1.0;
  double min_rate_span_s = 1.5;
  bool estimate_rate = true;
  // Only the integer offsets (time_offset_s 0, rate 1): footage too sparse to time within a
  // frame, such as stills.
  bool integer_only = false;
};

struct BoardOffset {
  std::string name;  // the camera's name
  BoardOffsetStatus status = BoardOffsetStatus::kInsufficient;
  int frame_offset = 0;  // camera frame k shows reference frame k − frame_offset
  // The sub-frame rest (s, within half a frame) and the rate ratio: frame k is exposed at
  // reference time (k / rate_ratio − frame_offset) / fps + time_offset_s (FootageTiming).
  double time_offset_s = 0.0;
  double rate_ratio = 1.0;
  bool rate_fitted = false;
  double time_offset_se_s = 0.0;  // standard error (s; NaN with one window)
  double rate_se_ppm = 0.0;       // standard error (ppm; 0 when no rate was fitted)
  int windows = 0;                // windows of the timing fit
  int placed_against = -1;        // the camera it was placed against (−1: reference or none)
  int pairs = 0;                  // frames seen together with that camera at the offset
  double agreement_px = 0.0;
  std::vector<int> candidate_offsets;  // against placed_against (or the reference)
  std::vector<double> curve_px;        // their agreement (NaN: fewer than min_pairs)
  std::vector<int> rivals;             // kAmbiguous: candidate offsets, best first
  std::string message;                 // what was found, or why not
};

// Per camera (`cameras`, its intrinsics; `views` its board views in its own frame order, one list
// per camera): its integer offset against the reference. Throws kt::Error (kUsage) when the lists'
// sizes differ, fps or max_offset_s is not positive, or the reference is out of range. A camera
// that cannot be placed gets its status and message.
std::vector<BoardOffset> EstimateBoardOffsets(
    const Board& board, const std::vector<Camera>& cameras,
    const std::vector<std::vector<ViewObservation>>& views, const BoardOffsetOptions& options);

}  // namespace kt::calib
