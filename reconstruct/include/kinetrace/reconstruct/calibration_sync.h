// Synchronising a session's calibration footage from the board, before any extrinsic
// calibration exists (`kinetrace sync --calibration-footage`, and `[sync] auto` before the
// calibration stage): each camera's calibration video is a recording of its own, started by hand.
//
// Steps:
//  1. The board in every frame of every camera's calibration footage (calib::DetectFootageBoards).
//  2. Intrinsics per camera: the session's calibration file's where it has the camera at the
//     footage's image size, else calibrated from the camera's views (calib::CalibrateIntrinsics).
//  3. Per camera its frame offset, sub-frame offset and rate ratio from the board poses alone
//     (calib::EstimateBoardOffsets): no extrinsic calibration is needed.
// The result's timing is the session's calibration timing (calibration_frame_offset,
// calibration_time_offset_ms, rate_ratio) on the first camera's calibration clock.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "kinetrace/calib/board_sync.h"
#include "kinetrace/core/rig.h"
#include "kinetrace/core/session.h"
#include "kinetrace/reconstruct/sync.h"

namespace kt::reconstruct {

struct CalibrationSyncOptions {
  double max_offset_s = 10.0;  // offsets searched within ±this (s, > 0)
  int threads = 1;             // detection workers (0 = hardware threads)
  // The board is searched in every frame_step-th frame: 1 (every frame) is needed for offsets to
  // the frame; a larger step is only for footage at a high rate.
  int frame_step = 1;
  std::function<void(long done, long total)> progress;  // detection progress (frames)
};

struct CalibrationSyncResult {
  // Per session camera: its calibration timing (frame_offset, time_offset_s, rate_ratio as the
  // session keys), status, message and agreement curve, from `offsets` (points: frames seen
  // together with the camera it was placed against; residual_px: their mean distance, px).
  SyncResult sync;
  std::vector<calib::BoardOffset> offsets;  // step 3, as found
  Rig intrinsics;                           // step 2: every camera (identity poses), session order
  double fps = 0.0;                         // the calibration footage's frame rate (Hz)
  double detection_seconds = 0.0;
  double seconds = 0.0;  // everything after detection
};

// Synchronises the session's calibration footage (see the file comment). Throws kt::Error
// (kBadInput naming the session) without a board or calibration footage for every camera, for
// footage without a frame rate or below 15 fps (stills are too far apart to time), or cameras
// whose calibration footage rates differ; as the detection for footage that cannot be read. A
// camera that cannot be synchronised gets its status and message; it does not throw.
CalibrationSyncResult SyncCalibrationFootage(const Session& session,
                                             const CalibrationSyncOptions& options);

// The session with every camera's calibration_frame_offset, calibration_time_offset_s and (when
// fitted) rate_ratio from `result`. Throws kt::Error (kBadInput naming the session) unless every
// camera was synchronised, listing each camera that was not with its status and why.
Session SessionWithCalibrationSync(const Session& session, const CalibrationSyncResult& result);

}  // namespace kt::reconstruct
