// Synchronising a session's cameras from their trial footage (`kinetrace sync`, `[sync] auto`):
// the tags the detection pass found (DetectSessionTags) → EstimateSync with the session's
// calibration → the session's timing keys (frame_offset, time_offset_ms, rate_ratio) and a JSON
// report.
#pragma once

#include <string>
#include <vector>

#include "kinetrace/core/rig.h"
#include "kinetrace/core/session.h"
#include "kinetrace/reconstruct/reconstruction.h"
#include "kinetrace/reconstruct/sync.h"

namespace kt::reconstruct {

// EstimateSync over the session's cameras: each camera's tag points (SyncPointsOfTags through the
// session's marker map) in its own frame order, `rig` the session's calibration; options.fps is
// set from the session and options.reference to session camera 0. Result cameras in rig order.
// Throws kt::Error (kBadInput naming the session) for a camera with timestamps (the sync
// estimates the timing that timestamps give) and as EstimateSync.
SyncResult SyncSessionDetections(const Session& session, const Rig& rig,
                                 const SessionDetections& detections, SyncOptions options = {});

// The session with each camera's frame_offset, time_offset_s and rate_ratio from `result` (the
// reference camera: 0, 0, 1). Throws kt::Error (kBadInput naming the session) unless every camera
// was synchronised, listing each camera that was not with its status and why.
Session SessionWithSync(const Session& session, const Rig& rig, const SyncResult& result);

// A quick check of the session's claimed timing (its frame_offset and time_offset_ms): the
// integer search only (SyncOptions::integer_only, ±2 s, 150 frames per camera). One warning per
// camera whose footage agrees distinctly best at a frame offset 2 or more frames from the one the
// session gives, naming `kinetrace sync` and `[sync] auto`; none for a session with timestamps
// or rate ratios, with one camera, or where the check cannot decide.
std::vector<std::string> CheckSessionTiming(const Session& session, const Rig& rig,
                                            const SessionDetections& detections);

// One line per camera: name, status, and what was found or why not.
std::string SyncSummary(const SyncResult& result);

// Writes the JSON report (atomically): per camera its status, frame_offset, time_offset_ms and
// its standard error, rate_ratio and its standard error (ppm), repeated frames, the camera it was
// placed against, points and mean distance, the message, the rival offsets of an ambiguous one
// and the agreement curve (candidate frame offsets and mean capped distance in px, null where
// too few points were shared); `fps` (Hz) and the seconds taken.
void WriteSyncReport(const std::string& path, const SyncResult& result, const Rig& rig, double fps);

}  // namespace kt::reconstruct
