// Calibration footage → calibrated rig: the library entry point behind `kinetrace calibrate`
// (and the calibration stage of `kinetrace run`).
//
// Pipeline:
//  1. Detection: every camera's footage (a video file or a folder of numbered images, read with
//     vision::FrameReader) is decoded frame by frame and the board is detected in each frame
//     (DetectBoard). `threads` workers share the work over cameras and frames; each camera's
//     frames are decoded in order, and every detection is stored under its (camera, frame) slot,
//     so the detections do not depend on scheduling. Each frame is copied to a 64-byte aligned
//     buffer first (OpenCV chooses SIMD code paths by alignment). Frame k of every
//     camera is taken to show the board at the same instant (synchronized footage), unless the
//     camera's timing is given (CalibrateFootageOptions::timing): then the frames around each
//     searched reference frame's instant are searched and its views are moved there
//     (ResampleViews).
//  2. Intrinsics per camera (CalibrateIntrinsics) from its views, unless fixed intrinsics are
//     given; cameras run in parallel on fresh threads, each with one Ceres thread.
//  3. Extrinsics (CalibrateExtrinsics) over all cameras in the requested world frame, unless
//     intrinsics_only. The bundle adjustment runs on one Ceres thread.
// Determinism: the detections do not depend on `threads`; the calibrated rig for different
// `threads` values agrees to ≈ 1e-12 relative but is not guaranteed bit-identical (see
// docs/decisions.md, "Calibration determinism").
// Nothing is written by these functions; WriteCalibrationReport writes the JSON report.
#pragma once

#include <functional>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "kinetrace/calib/board.h"
#include "kinetrace/calib/detection.h"
#include "kinetrace/calib/extrinsics.h"
#include "kinetrace/calib/footage_timing.h"
#include "kinetrace/calib/intrinsics.h"
#include "kinetrace/calib/observations.h"
#include "kinetrace/core/rig.h"
#include "kinetrace/core/session.h"

namespace kt::calib {

// The world frame of a calibration.
struct WorldFrameSpec {
  enum class Kind {
    kCamera,  // "camera:K": camera K's frame (R = I, t = 0)
    kBoard,   // "board:N": the board lying face up on the floor in calibration frame N; origin
              // at the board origin, X = board x, Y up (= −board z), Z = board y
              // (ExtrinsicsOptions::WorldFrame::kBoardFloorYUp)
  };
  Kind kind = Kind::kCamera;
  int index = 0;  // camera index or frame index
};

// Parses "camera:K" or "board:N" (K, N non-negative decimal integers). Throws kt::Error (kUsage)
// quoting the text otherwise.
WorldFrameSpec ParseWorldFrame(std::string_view text);
// "camera:K" / "board:N".
std::string ToString(const WorldFrameSpec& spec);

// One camera's calibration footage.
struct CameraFootage {
  std::string name;  // the camera's name in the resulting rig (non-empty, unique)
  std::string path;  // video file or image folder
};

// One camera per path, named after the path's stem (a file) or name (a folder, trailing slashes
// ignored) when these are non-empty and unique, else cam_0 … cam_N−1. Never throws for a path
// that does not exist (the footage reader names it later).
std::vector<CameraFootage> FootageNamedAfterPaths(const std::vector<std::string>& paths);

// DetectionOptions{} with apriltag_corner_subpix and apriltag_template_fit on (see
// CalibrateFootageOptions::detection).
inline DetectionOptions CalibrationDetectionDefaults() {
  DetectionOptions o;
  o.apriltag_corner_subpix = true;
  o.apriltag_template_fit = true;
  return o;
}

struct CalibrateFootageOptions {
  // Only calibrate intrinsics: the rig's cameras keep identity poses, no extrinsics are run.
  bool intrinsics_only = false;
  // When set, every camera's intrinsics (K, distortion, image size) are taken from the camera of
  // the same name in this rig instead of being calibrated (its pose is ignored); the footage
  // must have that image size.
  std::optional<Rig> fixed_intrinsics;
  // World frame; std::nullopt = "camera:0" (CalibrateSession: the session's world_frame).
  std::optional<WorldFrameSpec> world_frame;
  // The board is detected in every frame_step-th frame of each camera (frames 0, N, 2N, …; ≥ 1)
  // and, for a world frame board:K, in frame K; the other frames are read but not searched.
  // Detection time falls by the step (consecutive frames repeat nearly the same view; the
  // calibration uses at most IntrinsicsOptions::max_views views per camera): e.g. 12 gives 5
  // views per second of 60 fps footage. std::nullopt = 1 (CalibrateSession: the session's).
  std::optional<int> frame_step;
  // Intrinsic calibration settings, among them the lens model (model, distortion_count) and the
  // verdict thresholds. camera_name, camera and threads are set per camera.
  IntrinsicsOptions intrinsics;
  // Extrinsic calibration settings; world, reference_camera, world_frame and threads are
  // set from world_frame (the reference camera is the world camera, else camera 0);
  // refine_intrinsics is ignored (off) with fixed intrinsics. It stays off by default: refining
  // worsened principal points, rotations and camera centres (docs/decisions.md); it is turned
  // on when a rolling-shutter camera's footage is stills (FootageCalibrationResult::
  // intrinsics_refined). line_delays_s is set from the cameras' line delays.
  ExtrinsicsOptions extrinsics;
  // Board detection settings; apriltag.threads is forced to 1 (parallelism is over frames). The
  // default differs from DetectionOptions' in two points: AprilGrid corners are refined with
  // cv::cornerSubPix at the X-junctions (apriltag_corner_subpix), which stays local, instead of
  // straight-line fits along whole tag edges, which lens distortion bends; then each tag's whole
  // pattern is fitted with one homography (apriltag_template_fit). Together they cut the corner
  // error about 7× on rendered boards (RMS ≈ 0.04 px; measurements in docs/decisions.md).
  DetectionOptions detection = CalibrationDetectionDefaults();
  // Rolling shutter (calib/rolling_shutter.h). kEstimate: after every searched frame the next
  // one is searched too, for each corner's image velocity; the rig is calibrated, each camera's
  // line delay estimated from the residuals the rig's board poses leave (EstimateLineDelay), and
  // when some camera's is significant (≥ 3 standard deviations) the rig is calibrated again from
  // corners moved to their frame's time, up to 3 more rounds. A camera's delay stays 0 when it
  // is not significant, when the board hardly moves (standard deviation > 5 µs), with intrinsics
  // only, or without a frame rate of at least 15 fps (stills are too far apart for velocities);
  // each such case is named in its report. kOff: no delay is estimated (given ones are still
  // used).
  enum class RollingShutter { kOff, kEstimate };
  RollingShutter rolling_shutter = RollingShutter::kEstimate;
  // Known line delays (s per row) by camera name, used instead of estimating (corners are moved
  // to their frame's time before calibrating); cameras of fixed_intrinsics with a delay count
  // as given too. CalibrateSession fills it from the session's calibration file.
  std::map<std::string, double> line_delays_s;
  // Frame rate (Hz) of footage whose container gives none (image folders); 0 = unknown, then no
  // delay is estimated or corrected for that camera. CalibrateSession: the session's fps.
  double frame_rate_hz = 0.0;
  // Per camera name: when its calibration frames were exposed, on the clock of the reference
  // frames f (the searched frames 0, frame_step, …, the world frame board:N) at f / fps (fps:
  // the camera's footage rate). A camera given a timing other than the identity has the four
  // frames around each searched frame's instant searched (a cubic through them, no neighbour
  // frames for the rolling shutter: the cubic gives the corners' velocities) and its views
  // resampled there; its footage must have a frame rate. Cameras absent: synchronised.
  // CalibrateSession: the session's calibration_frame_offset, calibration_time_offset_ms and
  // rate_ratio.
  std::map<std::string, FootageTiming> timing;
  // Worker threads for detection and per-camera intrinsics (≥ 1; 0 = hardware threads).
  int threads = 1;
  // Called as frames are processed: (frames done, frames expected over all cameras). Calls are
  // serialized (under a lock) but may come from worker threads. The expected total comes from
  // the containers' frame counts and may be approximate for videos; the last call has
  // done == total.
  std::function<void(long done, long total)> progress;
};

// One camera's outcome.
struct CameraCalibrationReport {
  std::string name;
  std::string footage;  // the footage path
  int width = 0, height = 0;
  int frames = 0;                     // frames read
  int container_frames = 0;           // the frame count the container reports (0 = unknown)
  int constant_frames = 0;            // frames read that are (nearly) black/constant
  std::vector<std::string> warnings;  // this camera's footage warnings (vision::FootageCheck)
  int frames_searched = 0;            // of those, searched for the board (frame_step)
  int detections = 0;                 // frames in which the board was found
  bool intrinsics_fixed = false;
  // The board was found only by the second search, for it with black and white swapped against
  // its file (Board::inverted).
  bool board_colours_swapped = false;
  // The final figures: from the extrinsic bundle adjustment when it ran, else from the
  // intrinsic calibration. rms_px: RMS reprojection error norm of the inlier corners;
  // observations: inlier corners; views: frames used.
  double rms_px = 0.0;
  int observations = 0;
  int views = 0;
  // Intrinsic calibration figures (NaN / 0 when the intrinsics were fixed).
  double intrinsics_rms_px = 0.0;
  double coverage = 0.0;  // fraction of the sensor's coverage cells holding an inlier corner
  Eigen::Vector2d focal_px = Eigen::Vector2d::Zero();  // fx, fy
  Eigen::Vector2d focal_sd_px = Eigen::Vector2d::Zero();
  Eigen::Vector2d principal_px = Eigen::Vector2d::Zero();  // cx, cy
  Eigen::Vector2d principal_sd_px = Eigen::Vector2d::Zero();
  // Extrinsic uncertainty (0 for the reference camera or without extrinsics).
  double rotation_sd_deg = 0.0;
  Eigen::Vector3d position_sd_mm = Eigen::Vector3d::Zero();
  CalibrationVerdict verdict;  // this camera's intrinsic verdict
  // Rolling shutter: the rig's line delay (s per row), its standard deviation (estimates only,
  // else 0; the last round's), where it comes from, and for kNotEstimated why (one sentence).
  enum class LineDelaySource { kEstimated, kGiven, kNotSignificant, kNotEstimated };
  double line_delay_s = 0.0;
  double line_delay_sd_s = 0.0;
  LineDelaySource line_delay_source = LineDelaySource::kNotEstimated;
  std::string line_delay_note;
};

// "estimated", "given", "not significant", "not estimated".
const char* ToString(CameraCalibrationReport::LineDelaySource source);

struct FootageCalibrationResult {
  Rig rig;  // cameras named and ordered as the footage
  std::vector<CameraCalibrationReport> cameras;
  std::optional<ExtrinsicsResult> extrinsics;  // absent for intrinsics_only
  WorldFrameSpec world_frame;
  int frame_step = 1;   // the step used (CalibrateFootageOptions::frame_step)
  double rms_px = 0.0;  // overall RMS (extrinsics, else the corner-weighted intrinsic RMS)
  // Overall verdict: every camera's reasons prefixed "<camera>: ", then the extrinsic reasons.
  CalibrationVerdict verdict;
  // Every camera's footage warnings ("<camera>: …"): some constant frames, a camera somewhat
  // shorter than the others.
  std::vector<std::string> warnings;
  // Whether the rig's bundle adjustment refined the intrinsics: asked for
  // (extrinsics.refine_intrinsics), or a rolling-shutter camera's calibration footage is stills
  // (no corner velocities), whose board motion only the rig's shared frames determine.
  bool intrinsics_refined = false;
  int rolling_shutter_rounds = 0;    // calibrations run again with estimated line delays
  double detection_seconds = 0.0;    // wall-clock time of stage 1
  double calibration_seconds = 0.0;  // wall-clock time of stages 2–3
};

// Calibrates a rig from per-camera footage of `board` (see the file comment). Throws kt::Error:
// kUsage for invalid options (no camera, empty or duplicate names, threads < 0, frame_step < 1, a
// world camera out of range); kIo / kBadInput (prefixed with the camera's name) when footage cannot
// be read or its frames change size; kBadInput naming the camera(s), checked on the detection's
// decode pass before any board check (vision::FootageInspector, CheckDistinctFootage,
// CheckFrameSpans), for footage that stops decoding before its container's frame count, whose
// every frame is black/constant, that two cameras share (same file, or identical frames), or
// that has at most half of another camera's frames; kBadInput naming the camera(s) when the board
// is found in no frame of any camera (a camera that found none is searched again for the board
// with black and white swapped against Board::inverted; a camera found that way is a warning and
// board_colours_swapped in its report), when a camera never sees the board, when a camera's footage
// does not match the size of its fixed intrinsics or is missing from them, and from the
// calibrations (too few usable views, cameras not connected through shared board sightings).
FootageCalibrationResult CalibrateFootage(const Board& board,
                                          const std::vector<CameraFootage>& footage,
                                          const CalibrateFootageOptions& options = {});

// Every camera's board views in every frame_step-th frame of its own footage (frame numbers its
// own; no world-frame retry, no neighbour frames, timing and fixed intrinsics ignored), with
// what the footage is: the input of synchronising calibration footage (reconstruct/
// calibration_sync.h). Detection as CalibrateFootage's step 1 (options.detection, threads,
// progress). Throws as CalibrateFootage for footage that cannot be read.
struct FootageBoardViews {
  std::vector<std::vector<ViewObservation>> views;  // per camera, ascending frame
  std::vector<int> frames;                          // frames read per camera
  std::vector<double> fps;                          // per camera (Hz; 0 = unknown)
  std::vector<int> width, height;                   // per camera (px)
  double seconds = 0.0;                             // wall time
};
FootageBoardViews DetectFootageBoards(const Board& board, const std::vector<CameraFootage>& footage,
                                      const CalibrateFootageOptions& options);

// The session's calibration footage (every camera's, in session order) and its board file;
// throws kt::Error (kBadInput naming the session) when there is no board or a camera has no
// calibration footage.
std::vector<CameraFootage> SessionCalibrationFootage(const Session& session);

// The line delays (s per row) of `rig`'s cameras that have one, by camera name
// (CalibrateFootageOptions::line_delays_s).
std::map<std::string, double> LineDelaysOf(const Rig& rig);

// CalibrateFootage for a session: the board is session.board_file, each camera's footage its
// `calibration` path (cameras in session order), the world frame options.world_frame or else
// the session's world_frame, the frame step options.frame_step or else the session's, the
// frame rate for image folders options.frame_rate_hz or else the session's fps; line delays the
// session's calibration file gives (when it exists; a warning when it cannot be read) are added
// to options.line_delays_s for the cameras that have none there. Throws
// kt::Error (kBadInput naming the session file) when the session has no board file, a camera has no
// calibration footage or the world frame is malformed, plus everything CalibrateFootage throws.
FootageCalibrationResult CalibrateSession(const Session& session,
                                          const CalibrateFootageOptions& options = {});

// The JSON report of a calibration, e.g.
//   {"world_frame": "board:51", "frame_step": 6, "rolling_shutter_rounds": 1, "rms_px": 0.05,
//    "intrinsics_only": false, "intrinsics_refined": false,
//    "cameras": [{"name": "cam_0", "footage": "...", "width": 1280, "height": 720,
//                 "frames": 60, "container_frames": 60, "constant_frames": 0,
//                 "warnings": [], "detections": 41, "intrinsics_fixed": false,
//                 "board_colours_swapped": false, "line_delay_us": 29.8, "line_delay_sd_us": 0.4,
//                 "line_delay_source": "estimated", "line_delay_note": "",
//                 "rms_px": 0.05, "observations": 3012, "views":
//                 41, "intrinsics_rms_px": 0.05, "coverage": 0.8, "focal_px": [fx, fy],
//                 "focal_sd_px": [..], "principal_px": [cx, cy], "principal_sd_px": [..],
//                 "rotation_sd_deg": 0.01, "position_sd_mm": [x, y, z], "verdict": {"ok": true,
//                 "reasons": []}}, ...],
//    "verdict": {"ok": true, "reasons": []}, "warnings": []}
// Pixels in px, lengths in mm, angles in degrees, line delays in µs per row; non-finite numbers
// are written as null.
// Deterministic (no timings). Written atomically (kt::Error kIo on failure).
std::string SerializeCalibrationReport(const FootageCalibrationResult& result);
void WriteCalibrationReport(const std::string& path, const FootageCalibrationResult& result);

}  // namespace kt::calib
