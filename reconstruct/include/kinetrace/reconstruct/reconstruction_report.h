// The files of a reconstruction other than the landmarks C3D: the per-observation table for
// observations that do not come from a ReconstructionResult (e.g. after the decision stage's
// fixes), and the summary JSON of a reconstruction.
#pragma once

#include <string>
#include <vector>

#include "kinetrace/core/marker_trajectories.h"
#include "kinetrace/core/rig.h"
#include "kinetrace/reconstruct/reconstruction.h"

namespace kt::reconstruct {

// The observation table of `observations` (indices into `landmarks`' markers and `rig`'s
// cameras), as WriteObservationTable writes it for a ReconstructionResult (same columns, units
// and atomic write; throws kt::Error as it does).
void WriteObservationTable(const std::string& path, const MarkerTrajectories& landmarks,
                           const std::vector<ObservationRecord>& observations, const Rig& rig);

// The files a reconstruction summary names (as given; written verbatim into the JSON).
struct ReconstructionReportFiles {
  std::string calibration;  // the calibration TOML the landmarks were triangulated with
  std::string landmarks;    // the landmarks C3D
  std::string residuals;    // the observation table CSV
  // The imported 2-D observations (`reconstruct --observations`); "" when detected from footage.
  std::string observations;
};

// Writes the summary JSON of a reconstruction atomically: `calibration`, `landmarks_file`,
// `residuals_file`, `observations_file` (only for imported observations), `frames`, `landmarks`,
// `cameras` (per camera of `rig`: `name`, `tag_detections`, and for a camera with a footage check
// in the summary `footage`, `frames` (decoded), `container_frames`, `constant_frames`, `warnings`),
// `detections_per_camera` (the same counts in rig order), `valid_fraction` (0–1), `median_rms_px`,
// `dropped_observations`, `retime_dropped_detections`, `warnings` (the summary's),
// `seconds_detect`, `seconds_triangulate` (wall-clock seconds). Throws kt::Error (kIo) when the
// file cannot be written.
void WriteReconstructionReport(const std::string& path, const ReconstructionSummary& summary,
                               const Rig& rig, const ReconstructionReportFiles& files);

}  // namespace kt::reconstruct
