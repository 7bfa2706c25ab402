// The reconstruction stage: AprilTag detections of every camera → labelled 2-D landmarks →
// triangulated 3-D landmarks with residuals and camera masks, plus the table of every 2-D
// observation with its reprojection residual (what `diagnose` reads).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "kinetrace/core/marker_trajectories.h"
#include "kinetrace/core/rig.h"
#include "kinetrace/core/session.h"
#include "kinetrace/reconstruct/triangulation.h"
#include "kinetrace/vision/apriltag_detector.h"
#include "kinetrace/vision/footage_check.h"
#include "kinetrace/vision/tag_tracker.h"

namespace kt::reconstruct {

// Which tags are markers and where: tag id → segment, the tag size and the landmarks taken from
// each tag (centre and/or the 4 corners, named <segment>_<id>_c, _0 … _3 as in
// kt::skeleton::TagLandmarkNames).
struct MarkerMap {
  std::string family = "tag36h11";
  double tag_size_m = 0.0;
  bool centre = true;
  bool corners = true;
  std::vector<SessionTag> tags;

  static MarkerMap FromSession(const Session& session);
  // Landmark names in order: tags in map order, per tag the centre then corners 0…3.
  std::vector<std::string> LandmarkNames() const;
  // Index of the tag with this id in `tags`, −1 when not a marker.
  int TagIndex(int id) const;
  int landmarks_per_tag() const { return (centre ? 1 : 0) + (corners ? 4 : 0); }
};

// One 2-D observation of a landmark and its fate.
struct ObservationRecord {
  int frame = 0;
  int landmark = 0;
  int camera = 0;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  // Observed − projected of the triangulated point (px); NaN when the landmark was not
  // triangulated in that frame.
  Eigen::Vector2d residual = Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
  bool used = false;  // part of the triangulation (not dropped as an outlier)
};

struct ReconstructionSummary {
  int frames = 0;
  int landmarks = 0;
  std::vector<long> detections_per_camera;  // tag detections of marker-map tags
  double valid_fraction = 0.0;              // triangulated landmark samples / all
  double median_rms_px = 0.0;
  long dropped_observations = 0;  // rejected by the robust camera-subset selection
  // Tag samples lost in resampling cameras with timestamps or time offsets onto the reference
  // frames (ResampleDetections: the ends of tracks, gaps of dropped frames).
  long retime_dropped_detections = 0;
  double seconds_detect = 0.0;
  double seconds_triangulate = 0.0;
  // ReconstructSession: each session camera's footage check (session order; frames decoded,
  // constant frames, warnings), and all their warnings (input that still gives results but
  // weaker ones: some black/constant frames, a camera somewhat shorter than the others).
  std::vector<vision::FootageCheck> footage;
  std::vector<std::string> warnings;
};

struct ReconstructionResult {
  MarkerTrajectories landmarks;                 // metres; residual = ray distance (m); camera masks
  std::vector<ObservationRecord> observations;  // by frame, landmark, camera
  std::vector<double> angle_deg;                // frames × landmarks, NaN when invalid
  ReconstructionSummary summary;
};

// Detections of every camera per frame: detections[frame][camera].
using FrameDetections = std::vector<std::vector<std::vector<vision::TagDetection>>>;

// Resamples one camera's detections onto reference frames f = 0 … frames − 1 at times f / fps:
// camera frame k (camera_frames[k]) was exposed at frame_times_s[k] (strictly increasing, same
// clock). Each tag's corners and centre at time f / fps come from its track: the detection of
// the camera frame at that time (within 1e-4 · max_gap_s), else cubic Lagrange through the four
// camera frames around it, linear where the track has only the two neighbours (its centre offset,
// TagDetection::centre_offset_px, is that of the detection at or just before), nothing across
// neighbours more than max_gap_s apart (dropped frames; ≤ 0: 2.5 times the median frame
// interval, which bridges one dropped frame). Returns the detections per reference frame (an id
// a camera frame reports twice: its first); `lost` (optional) counts the samples of tags seen in
// the camera frame before that could not be interpolated (the ends of tracks, gaps). kt::Error
// (kUsage) when the sizes differ, the times are not finite and strictly increasing, fps ≤ 0,
// frames < 0 or max_gap_s is not finite.
// Rolling shutter (line_delay_s > 0, s per row, with the image's height in rows): a pixel at row
// position v of camera frame k was exposed at frame_times_s[k] + (v − (height − 1)/2) ·
// line_delay_s, and each corner and centre is interpolated through its samples at their own
// times (kt::Camera::RowTimeOffset); kt::Error (kUsage) for a negative or non-finite delay or a
// delay without a height.
std::vector<std::vector<vision::TagDetection>> ResampleDetections(
    const std::vector<std::vector<vision::TagDetection>>& camera_frames,
    const std::vector<double>& frame_times_s, double fps, int frames, double max_gap_s,
    long* lost = nullptr, double line_delay_s = 0.0, int image_height = 0);

// Re-times one camera's detections for a known exposure offset: the camera exposes at
// t + time_offset_s (ResampleDetections with frame k at k / fps + time_offset_s). Returns the
// number of samples lost at the ends of tracks. kt::Error (kUsage) for a camera index out of range
// of any frame's detections, a non-finite offset or fps ≤ 0.
long RetimeDetections(FrameDetections* detections, int camera, double time_offset_s, double fps);

// Labels and triangulates given detections (frames at `fps`). Tags not in the map are ignored.
// A tag's centre landmark is the projection of the tag centre, computed from the 4 corners
// (intersection of the diagonals in undistorted coordinates, distorted back, then moved by the
// detection's centre_offset_px: a bent tag's), not the detector's homography centre. Throws
// kt::Error (kUsage) for fps ≤ 0.
ReconstructionResult TriangulateDetections(const Rig& rig, const MarkerMap& map,
                                           const FrameDetections& detections, double fps,
                                           const TriangulationOptions& options = {});

// One 2-D observation of a named landmark (TriangulateObservations).
struct LandmarkObservation {
  int frame = 0;     // 0 … frames − 1
  int landmark = 0;  // index into the landmark names
  Observation2D observation;
};

// Triangulates 2-D observations of the landmarks `names` over `frames` frames at `fps`, in any
// order (at most one per frame, landmark and camera: a second is ignored), as
// TriangulateDetections does; summary.detections_per_camera counts the observations. Throws
// kt::Error (kUsage) for fps ≤ 0, frames < 0, or an observation whose frame, landmark or camera
// is out of range.
ReconstructionResult TriangulateObservations(const Rig& rig, const std::vector<std::string>& names,
                                             int frames,
                                             const std::vector<LandmarkObservation>& observations,
                                             double fps, const TriangulationOptions& options = {});

struct ReconstructOptions {
  TriangulationOptions triangulation;
  // Plain full-frame detection of every frame (when track_tags is off); libapriltag sees the
  // sharpened image as the tracker's passes do (vision::TagTrackerOptions::sharpening).
  vision::AprilTagOptions detection{.sharpening = 3.0};
  // Detect with a TagTracker per camera (options in `tracking`; `detection` is then unused)
  // instead of a full-frame detection of every frame. On by default: it takes ≈ 8 % of the CPU
  // time of full-frame detection at decimation 1 and finds ≥ 98 % of its tags at the same corner
  // accuracy; a tag far from every tracked one waits for the next full-frame pass
  // (tracking.redetect_interval frames). Timings: docs/decisions.md, "Tag tracking by default".
  // Results do not depend on `threads` either way.
  bool track_tags = true;
  vision::TagTrackerOptions tracking;
  // Plain detection only (the tracker has tracking.template_refine): fit the whole tag pattern
  // (vision::TagTemplateRefiner) to every detection after the edge refinement, when
  // detection.refine_corners is on and the family is supported; on small tags (12–20 px) it cuts
  // the corner error about 6× (RMS ≈ 0.28 → 0.044 px vs truth). A tag whose fit ran but was
  // rejected (see TagTemplateRefiner::Refine) is dropped.
  bool template_refine = true;
  // Tags stuck on limbs are bent round them: the whole-pattern fit (the tracker's and the plain
  // detection's) also fits each tag's bend (vision::TemplateRefineOptions::fit_bend) with each
  // camera's intrinsics from the calibration; costs about 3× the fit on flat tags. The tracker's
  // other fit options stay tracking.template_fit's (whose fit_bend also turns it on for the
  // tracker; its intrinsics are replaced by the calibration's).
  bool fit_tag_bend = false;
  int threads = 0;  // 0 = all cores; results do not depend on it
  // (frames decoded, total) from the calling thread.
  std::function<void(long, long)> progress;
};

// Reads every camera's trial footage (video or image folder), synchronised by frame index
// plus each camera's frame_offset (frame k of a camera shows the instant of reference frame
// k − frame_offset) — or, for a camera with `timestamps`, by those exposure times (reference
// frame f at f / session.fps; a timestamp file is a CSV table with a column time_s, one row per
// trial frame) —, detects the tags (cameras in parallel), resamples the detections of cameras
// with timestamps or a sub-frame time_offset_s onto the reference frames (ResampleDetections)
// and triangulates. Throws kt::Error (kBadInput; unreadable footage: what vision::FrameReader
// throws) naming the camera when its footage cannot be read, its image size differs from the
// calibration, or a camera of the session is missing from the rig; naming a timestamp file that
// has no column time_s, a time that is not finite or not after the previous one, not one row per
// trial frame, or times that are not seconds on the reference clock (before its zero, or far
// beyond the footage); naming the session for a camera with both timestamps and frame_offset.
// The footage is checked on the detection's decode pass (vision::FootageInspector,
// CheckDistinctFootage, CheckFrameSpans) — kt::Error (kBadInput) naming the camera for footage
// that stops decoding before the container's frame count, whose every frame is black/constant,
// that another camera was given too, that covers at most half of another camera's frames, for a
// frame_offset not within ± the camera's frame count, and for a frame_offset (or timestamps)
// leaving less than half of the camera's frames (or of the others', when shorter) overlapping
// the other cameras'; weaker footage gives warnings in summary.warnings.
ReconstructionResult ReconstructSession(const Session& session, const Rig& rig,
                                        const ReconstructOptions& options = {});

// The two halves of ReconstructSession, for callers that use the detections in between (the
// sync, reconstruct/sync_session.h): every camera's tag detections in its own frame order, with
// its footage check.
struct SessionDetections {
  std::vector<std::vector<std::vector<vision::TagDetection>>> per_camera;  // session order
  std::vector<vision::FootageCheck> checks;                                // session order
  double seconds_detect = 0.0;
};
// Decodes and detects (the errors of ReconstructSession's footage; with `check_offsets` also
// those of the session's timestamps and frame offsets, which a sync is about to replace).
SessionDetections DetectSessionTags(const Session& session, const Rig& rig,
                                    const ReconstructOptions& options = {},
                                    bool check_offsets = true);
// Aligns the detections by the session's timing and triangulates (ReconstructSession's errors
// about timing, overlap and timestamps).
ReconstructionResult ReconstructDetections(const Session& session, const Rig& rig,
                                           SessionDetections detections,
                                           const ReconstructOptions& options = {});

// The observation table (CSV): frame,time_s,landmark,camera,u,v,residual_u,residual_v,used —
// pixels in OpenCV's convention, one row per 2-D observation. Written atomically.
void WriteObservationTable(const std::string& path, const ReconstructionResult& result,
                           const Rig& rig);
// Reads it back; landmark and camera names are mapped to the indices of `landmark_names` and
// `rig` (kt::Error kBadInput naming the file and line for unknown names or malformed rows).
std::vector<ObservationRecord> ReadObservationTable(const std::string& path,
                                                    const std::vector<std::string>& landmark_names,
                                                    const Rig& rig);
// The same on the table's text; `path` names it in errors.
std::vector<ObservationRecord> ParseObservationTable(std::string_view text, const std::string& path,
                                                     const std::vector<std::string>& landmark_names,
                                                     const Rig& rig);

}  // namespace kt::reconstruct
