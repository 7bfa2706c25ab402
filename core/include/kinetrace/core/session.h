// The session description (session.toml): everything `kinetrace calibrate`, `reconstruct`,
// `diagnose`, `smooth`, `fit` and `run` need to know about one recording — cameras and their
// footage, calibration footage and board, the lab's calibration file, the marker map (tag id →
// segment), the body model and the smoothing settings. Documented in the README ("Session
// file") with a complete example.
//
//   [session]
//   name = "walk01"
//   fps = 60.0                          # nominal trial frame rate (Hz)
//   length_unit = "m"                   # unit of the lengths in this file (tag_size)
//
//   [calibration]
//   file = "calibration_claimed.toml"   # an existing calibration (optional)
//   board = "board.toml"                # the board seen in the calibration footage (optional)
//   world_frame = "board:0"             # board:<frame> or camera:<index> (default camera:0)
//   frame_step = 1                      # detect the board in every Nth calibration frame
//                                       # (plus the world frame's); 12 = 5 Hz of 60 fps footage
//
//   [[camera]]                          # one table per camera, in rig order
//   name = "cam_0"                      # must match the calibration's camera names
//   trial = "trial/cam_0.avi"           # video file or folder of numbered images
//   calibration = "calibration/cam_0.avi"   # optional calibration footage
//   frame_offset = 0                    # trial frame k of this camera shows the instant of
//                                       # reference frame k − frame_offset
//   time_offset_ms = 0.0                # extra known sub-frame offset (+ = exposes later);
//                                       # reconstruct re-times the camera's detections
//   rate_ratio = 1.0                    # the camera's actual frame rate over fps (0.95…1.05;
//                                       # 59.94 Hz footage in a 60 Hz session: 0.999): frame k
//                                       # at (k / rate_ratio − frame_offset) / fps + time_offset
//   calibration_frame_offset = 0        # the same for the calibration footage (a recording of
//   calibration_time_offset_ms = 0.0    # its own), on the first camera's calibration clock;
//                                       # rate_ratio applies to it too
//   timestamps = "trial/cam_0_times.csv"  # optional: exposure time of every trial frame
//                                       # (CSV column time_s, s; reference frame f at f / fps)
//                                       # instead of frame_offset: cameras at other or varying
//                                       # rates, dropped frames
//
//   [markers]
//   family = "tag36h11"
//   tag_size = 0.06                     # edge of the black square, in length_unit
//   landmarks = "centre+corners"        # centre | corners | centre+corners
//   tags = [ { id = 0, segment = "pelvis" }, { id = 1, segment = "pelvis" } ]
//
//   [model]
//   builtin = "lower_body"              # or: file = "subject.osim" / "model.toml"
//   height = 1.75                       # builtin only (m)
//
//   [smoothing]                         # optional; these are the defaults
//   method = "spline"                   # spline | butterworth | fft | wiener | polynomial
//   m = 3                               # spline half-order (quintic)
//   mode = "gcv"                        # gcv | variance (noise σ from diagnose) | p | dof | cutoff
//   joint = true                        # x/y/z of a marker share one parameter
//   max_gap_s = 0.1
//
//   [reconstruct]                       # optional
//   track_tags = true                   # track tags between frames (≈ 10× faster detection,
//                                       # 98–100 % of the full-frame detections); false:
//                                       # full-frame detection of every frame
//   bent_tags = false                   # tags stuck on limbs, bent round them: the corner fit
//                                       # also fits each tag's bend (≈ 3× its cost)
//
//   [sync]                              # optional: timing found from the footage itself
//   auto = false                        # `run` estimates every camera's frame_offset,
//                                       # time_offset_ms and rate_ratio from the tags first
//                                       # (kinetrace sync), instead of the values above
//   max_offset_s = 10.0                 # the search spans ± this many seconds
//
//   [diagnose]
//   fix = false                         # apply safe corrections and re-triangulate
//   continue_on_systematic = false      # smooth and fit even after a systematic or insufficient
//                                       # verdict
//
// Relative paths are resolved against the session file's folder.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace kt {

struct SessionCamera {
  std::string name;
  std::string trial;        // resolved path ("" = none)
  std::string calibration;  // resolved path ("" = none)
  int frame_offset = 0;
  double time_offset_s = 0.0;
  // Resolved path of the trial frames' exposure times ("" = none: frame k at
  // (k − frame_offset) / fps): a CSV table with a column time_s (seconds on the reference clock,
  // reference frame f at f / fps), one row per trial frame. Excludes frame_offset.
  std::string timestamps;
  // The camera's actual frame rate over the session's fps: frame k is exposed at reference time
  // (k / rate_ratio − frame_offset) / fps + time_offset_s. Excludes timestamps.
  double rate_ratio = 1.0;
  // The calibration footage's timing: its frame k is exposed at (k / rate_ratio −
  // calibration_frame_offset) / fps_c + calibration_time_offset_s on the clock whose frame f is
  // the first camera's calibration frame f (fps_c: the calibration footage's rate; rate_ratio as
  // above, 1 with timestamps).
  int calibration_frame_offset = 0;
  double calibration_time_offset_s = 0.0;
};

struct SessionTag {
  int id = 0;
  std::string segment;
};

struct Session {
  std::string path;  // the session file ("" when built in memory)
  std::string name;
  double fps = 0.0;

  std::string calibration_file;  // resolved path ("" = none)
  std::string board_file;        // resolved path ("" = none)
  std::string world_frame = "camera:0";
  int calibration_frame_step = 1;  // see calib::CalibrateFootageOptions::frame_step

  std::vector<SessionCamera> cameras;

  std::string tag_family = "tag36h11";
  double tag_size_m = 0.0;
  std::string landmarks = "centre+corners";
  std::vector<SessionTag> tags;

  std::string model_builtin;  // "lower_body" or ""
  std::string model_file;     // resolved path ("" = none)
  double model_height_m = 1.75;

  std::string smoothing_method = "spline";
  int smoothing_m = 3;
  std::string smoothing_mode = "gcv";
  std::optional<double> smoothing_value;  // for the p / dof / cutoff / variance modes
  bool smoothing_joint = true;
  double smoothing_max_gap_s = 0.1;
  int smoothing_min_bridge_run = 3;  // see smoothing::SeriesSmoothingOptions::min_bridge_run

  bool reconstruct_track_tags = true;
  bool reconstruct_bent_tags = false;  // see reconstruct::ReconstructOptions::fit_tag_bend
  bool sync_auto = false;              // [sync] auto: run estimates the cameras' timing first
  double sync_max_offset_s = 10.0;     // [sync] max_offset_s
  bool diagnose_fix = false;
  bool continue_on_systematic = false;

  // The segment a tag id belongs to, or "" when the id is not in the marker map.
  std::string SegmentOfTag(int id) const;
};

// Parses session TOML; `path` names the file in errors and anchors relative paths (its folder).
// Throws kt::Error (kBadInput, with file and line) on unknown keys or tables, wrong types,
// missing required keys (session.fps, at least one camera, unique camera names, markers.tag_size
// when tags are listed, unique tag ids), bad values.
Session ParseSessionToml(std::string_view text, const std::string& path);
Session ReadSessionToml(const std::string& path);

// A marker-map file: the [markers] table of a session file on its own, with an optional
// top-level `length_unit = "mm"` (default m). Returns a Session in which only the marker fields
// (tag_family, tag_size_m, landmarks, tags) are set. Throws kt::Error (kBadInput, file and line)
// as ParseSessionToml, and when no tag is listed.
Session ParseMarkerMapToml(std::string_view text, const std::string& path);
Session ReadMarkerMapToml(const std::string& path);

// The TOML text of a session; paths are written relative to `relative_to` (a folder) when they
// lie inside it, else absolute.
std::string SerializeSessionToml(const Session& session, const std::string& relative_to);
// Writes atomically; paths relative to the file's folder.
void WriteSessionToml(const Session& session, const std::string& path);

}  // namespace kt
