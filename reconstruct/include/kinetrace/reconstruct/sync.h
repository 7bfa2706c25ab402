// Synchronisation from the footage itself: per camera, where its frames lie on the reference
// camera's clock, estimated from what the cameras saw — the same tag corners (or board corners)
// seen by two cameras must satisfy the calibration's epipolar geometry at the same instant, and do
// not at a wrong offset while the subject moves.
//
// Timing model of a synchronised camera (the session keys frame_offset, time_offset_ms and
// rate_ratio): its frame k is exposed at reference time
//     t(k) = (k / rate_ratio − frame_offset) / fps + time_offset_s,
// fps the session's nominal rate, rate_ratio the camera's actual frame rate over it (59.94 Hz
// footage in a 60 Hz session: 0.999; a clock 100 ppm fast: 1.0001), frame_offset an integer and
// time_offset_s the sub-frame rest (|time_offset_s| ≤ 0.5 / fps).
//
// EstimateSync works camera by camera, starting from the reference (already on its own clock):
//  1. Integer search: for every candidate offset within ±max_offset_s, camera frame k is paired
//     with the synchronised cameras' frames nearest its time and every point seen by both (same
//     key) scores its distance (px, capped at cap_px): seen by two or more of the synchronised
//     cameras, the reprojection distance of its triangulation from them; by one, its epipolar
//     (Sampson) distance, for a tag corner at least the error of its triangulated side against
//     the tag size. The agreement is the mean capped distance; where enough points seen by two or
//     more cameras are the norm (at half the candidates with enough points, or more), only those
//     count. A camera is taken next when it shares the most points with
//     the cameras already synchronised, so a camera that sees no point with the reference is
//     reached through another.
//  2. Sub-frame and rate: in windows of window_s, the offset that minimises the mean capped
//     distance with the other cameras' points interpolated to the camera's instants (cubic where
//     four frames carry the point, else linear); a robust line through the windows' offsets
//     gives time_offset_s and rate_ratio (a rate is fitted only with at least 3 windows spanning
//     min_rate_span_s, and kept only when it differs from 1 by 3 standard errors), the scatter
//     about it their standard errors; then the line is refined on all frames at once.
//  3. Repeated frames: a frame whose points agree clearly better at the previous frame's instant
//     than at its own (a camera that repeats a frame it failed to capture).
// Deterministic: no randomness, no dependence on thread counts.
#pragma once

#include <Eigen/Core>
#include <string>
#include <string_view>
#include <vector>

#include "kinetrace/core/rig.h"
#include "kinetrace/reconstruct/reconstruction.h"

namespace kt::reconstruct {

// One point seen in one frame: a key shared by every camera's view of the same physical point
// (a tag corner: id·5 + 1…4, its centre id·5; a board corner: its id) and its pixel in the raw
// (distorted) image, OpenCV convention.
struct SyncPoint {
  long key = 0;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
};
// One camera's frames, in its own frame order: frames[k] = the points of frame k.
using SyncFrames = std::vector<std::vector<SyncPoint>>;

// The points of one camera's tag detections (frames in its own order): per tag of `map` its
// centre (the diagonals' crossing moved by centre_offset_px, in undistorted coordinates of
// `camera`) and 4 corners; tags not in the map are left out.
SyncFrames SyncPointsOfTags(const std::vector<std::vector<vision::TagDetection>>& frames,
                            const MarkerMap& map, const Camera& camera);

enum class SyncStatus {
  kReference,     // the reference camera
  kSynced,        // offset (and rate) estimated
  kAmbiguous,     // two or more offsets agree about equally well (a periodic or static motion)
  kNoOverlap,     // no candidate offset gives enough points seen together with another camera
  kInsufficient,  // no offset agrees distinctly better than the others (too little motion)
};
std::string_view ToString(SyncStatus status);  // "reference", "synced", "ambiguous", …

struct SyncOptions {
  double fps = 0.0;            // the session's nominal frame rate (Hz, > 0)
  int reference = 0;           // the reference camera (index into the tracks)
  double max_offset_s = 10.0;  // the integer search spans ±this (s, > 0)
  double cap_px = 6.0;         // distances are capped here (px, > 0)
  // > 0: the points are tags keyed as SyncPointsOfTags keys them, of this size (m, the black
  // square's edge). A tag corner that only one other camera sees has the side to the next corner,
  // triangulated from the two views, checked against it: two views alone do not see motion
  // along their baseline, and a walk repeats every gait cycle.
  double tag_size_m = 0.0;
  // A candidate offset counts only with at least this many points seen together.
  int min_points = 200;
  // Integer search: at most this many of the camera's frames (evenly spaced) are scored.
  int search_frames = 400;
  // Ambiguity: a second minimum (beyond ±2 frames of the best) whose agreement lies within
  // this fraction of the curve's depth (median − best) of the best is a rival.
  double ambiguity_fraction = 0.25;
  // The best offset must lie below the curve's median by at least this fraction of the median,
  // with at least half of min_inlier_fraction of its points within inlier_px (px) — the integer
  // search pairs nearest frames — and at the final timing min_inlier_fraction of them: else the
  // cameras do not agree at any offset searched (kInsufficient).
  double min_depth_fraction = 0.3;
  double inlier_px = 3.0;
  double min_inlier_fraction = 0.5;
  // At the best offset the camera's frames that share points must span this much (s).
  double min_overlap_s = 1.5;
  double window_s = 1.0;         // sub-frame windows (s, > 0)
  bool estimate_rate = true;     // fit rate_ratio (else 1)
  double min_rate_span_s = 1.5;  // the windows must span this much for a rate (s)
  bool find_repeated_frames = true;
  // Rounds in which every camera is refined again against all the others (≥ 0).
  int refine_rounds = 2;
  // Only the integer search (step 1): time_offset_s 0, rate 1, no repeated frames — a quick check
  // of a session's claimed timing.
  bool integer_only = false;
};

struct CameraSync {
  std::string name;
  SyncStatus status = SyncStatus::kInsufficient;
  int synced_against = -1;  // the camera it shares the most points with (−1: reference/none)
  int frame_offset = 0;     // see the timing model above
  double time_offset_s = 0.0;
  double rate_ratio = 1.0;
  double time_offset_se_s = 0.0;  // standard error of the time of frame 0 (s; NaN: one window)
  double rate_se_ppm = 0.0;       // standard error of rate_ratio (ppm; 0 when not fitted)
  bool rate_fitted = false;
  std::vector<int> repeated_frames;  // camera frames that repeat the previous frame's instant
  // Agreement curve of the integer search: candidate frame offsets and their mean capped
  // distance (px; NaN where too few points were shared).
  std::vector<int> candidate_offsets;
  std::vector<double> agreement_px;
  std::vector<int> rivals;   // kAmbiguous: the candidate frame offsets, best first
  int windows = 0;           // sub-frame windows fitted
  long points = 0;           // points scored at the final timing
  double residual_px = 0.0;  // mean capped distance at the final timing
  std::string message;       // what was found, or why not
  // Reference time (s) of this camera's frame k under the estimated timing.
  double FrameTime(double k, double fps) const {
    return (k / rate_ratio - frame_offset) / fps + time_offset_s;
  }
};

struct SyncResult {
  std::vector<CameraSync> cameras;  // track order
  double seconds = 0.0;             // wall time of EstimateSync
  bool ok() const;                  // every camera reference or synced
};

// Estimates every camera's timing on the reference camera's clock from its points (`tracks`, one
// per rig camera, rig order) and the calibrated `rig` (intrinsics and poses; line delays move a
// point's instant by its row). Throws kt::Error (kUsage) when the tracks are not one per rig
// camera, options.fps ≤ 0, the reference is out of range or max_offset_s, cap_px or window_s is
// not positive. A camera that cannot be synchronised gets its status and message; it does not
// throw.
SyncResult EstimateSync(const std::vector<SyncFrames>& tracks, const Rig& rig,
                        const SyncOptions& options);

}  // namespace kt::reconstruct
