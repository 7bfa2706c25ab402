#include "kinetrace/reconstruct/reconstruction_report.h"

#include "kinetrace/core/json.h"

#include "kinetrace/core/io/file_util.h"

namespace kt::reconstruct {

void WriteObservationTable(const std::string& path, const MarkerTrajectories& landmarks,
                           const std::vector<ObservationRecord>& observations, const Rig& rig) {
  ReconstructionResult r;
  r.landmarks = landmarks;
  r.observations = observations;
  WriteObservationTable(path, r, rig);
}

void WriteReconstructionReport(const std::string& path, const ReconstructionSummary& summary,
                               const Rig& rig, const ReconstructionReportFiles& files) {
  const ReconstructionSummary& s = summary;
  nlohmann::json j;
  j["calibration"] = files.calibration;
  j["landmarks_file"] = files.landmarks;
  j["residuals_file"] = files.residuals;
  if (!files.observations.empty()) j["observations_file"] = files.observations;
  j["frames"] = s.frames;
  j["landmarks"] = s.landmarks;
  nlohmann::json cams = nlohmann::json::array();
  for (std::size_t i = 0; i < rig.size(); ++i) {
    nlohmann::json cam;
    cam["name"] = rig.camera(i).name();
    cam["tag_detections"] = i < s.detections_per_camera.size() ? s.detections_per_camera[i] : 0L;
    for (const vision::FootageCheck& f : s.footage) {
      if (f.camera != rig.camera(i).name()) continue;
      cam["footage"] = f.path;
      cam["frames"] = f.frames;
      cam["container_frames"] = f.container_frames;
      cam["constant_frames"] = f.constant_frames;
      cam["warnings"] = f.warnings;
    }
    cams.push_back(cam);
  }
  j["cameras"] = cams;
  j["detections_per_camera"] = s.detections_per_camera;
  j["valid_fraction"] = s.valid_fraction;
  j["median_rms_px"] = s.median_rms_px;
  j["dropped_observations"] = s.dropped_observations;
  j["retime_dropped_detections"] = s.retime_dropped_detections;
  j["warnings"] = s.warnings;
  j["seconds_detect"] = s.seconds_detect;
  j["seconds_triangulate"] = s.seconds_triangulate;
  WriteFileAtomically(path, kt::json::ToText(j));
}

}  // namespace kt::reconstruct
