// The reconstruct stage: reconstruct::ReconstructSession with its artefacts.
#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/pipeline/session_check.h"
#include "kinetrace/pipeline/stages.h"
#include "kinetrace/reconstruct/reconstruction_report.h"
#include "kinetrace/reconstruct/sync_session.h"

namespace kt::pipeline {

namespace {

// Writes the landmarks, the observation table and (when wanted) the report of `r`, and says in
// one line what the reconstruction gave.
ReconstructStageResult WriteReconstruction(const reconstruct::ReconstructionResult& r,
                                           const Rig& rig, const std::string& observations,
                                           const ArtefactLayout& layout,
                                           const ReconstructStageOptions& options) {
  C3dWriteOptions c3d;
  c3d.unit = options.unit;
  WriteC3d(layout.Path(Artefact::kLandmarksRaw), r.landmarks, c3d);
  reconstruct::WriteObservationTable(layout.Path(Artefact::kResiduals), r, rig);
  const reconstruct::ReconstructionSummary& s = r.summary;
  if (layout.Wanted(Artefact::kReconstructReport)) {
    reconstruct::WriteReconstructionReport(
        layout.Path(Artefact::kReconstructReport), s, rig,
        {layout.FinalPath(Artefact::kCalibration), layout.FinalPath(Artefact::kLandmarksRaw),
         layout.FinalPath(Artefact::kResiduals), observations});
  }
  ReconstructStageResult out;
  out.summary = s;
  out.footage_seconds = s.frames / r.landmarks.time_base().rate_hz();
  std::ostringstream os;
  os << s.frames << " frames, " << s.landmarks << " landmarks, " << std::fixed
     << std::setprecision(1) << 100.0 * s.valid_fraction << " % triangulated, median RMS "
     << std::setprecision(3) << s.median_rms_px << " px";
  out.summary_line = os.str();
  return out;
}

}  // namespace

ReconstructStageResult ReconstructStage(const Session& session, const ArtefactLayout& layout,
                                        const ReconstructStageOptions& options) {
  const Rig rig = ReadCalibrationToml(layout.Path(Artefact::kCalibration));
  if (session.tags.empty()) {
    throw Error::BadInput(session.path, "the marker map lists no tag ([markers] tags)");
  }
  CheckMarkerMap(session);
  // One detection pass. [sync] auto: the cameras' timing estimated from it, then the
  // reconstruction; else the session's claimed timing checked on it (warnings).
  reconstruct::SessionDetections detections =
      reconstruct::DetectSessionTags(session, rig, options.reconstruct, !session.sync_auto);
  std::optional<reconstruct::SyncResult> sync;
  std::vector<std::string> timing_warnings;
  Session timed = session;
  if (session.sync_auto) {
    reconstruct::SyncOptions sync_options;
    sync_options.max_offset_s = session.sync_max_offset_s;
    sync = reconstruct::SyncSessionDetections(session, rig, detections, sync_options);
    if (layout.Wanted(Artefact::kSyncReport)) {
      reconstruct::WriteSyncReport(layout.Path(Artefact::kSyncReport), *sync, rig, session.fps);
    }
    timed = reconstruct::SessionWithSync(session, rig, *sync);
  } else {
    timing_warnings = reconstruct::CheckSessionTiming(session, rig, detections);
  }
  reconstruct::ReconstructionResult r =
      reconstruct::ReconstructDetections(timed, rig, std::move(detections), options.reconstruct);
  r.summary.warnings.insert(r.summary.warnings.begin(), timing_warnings.begin(),
                            timing_warnings.end());
  ReconstructStageResult out = WriteReconstruction(r, rig, "", layout, options);
  for (const std::string& w : timing_warnings) out.summary_line += "; warning: " + w;
  if (sync) {
    out.sync = std::move(sync);
    out.summary_line = "synced from the footage; " + out.summary_line;
  }
  return out;
}

ReconstructStageResult ReconstructObservationsStage(const ObservationsInput& input,
                                                    const ArtefactLayout& layout,
                                                    const ReconstructStageOptions& options) {
  if (!(input.fps > 0.0) || !std::isfinite(input.fps)) {
    throw Error::Usage("reconstruct: the frame rate of an observation table must be > 0 Hz");
  }
  const Rig rig = ReadCalibrationToml(layout.Path(Artefact::kCalibration));
  const reconstruct::ImportedObservations imported =
      reconstruct::ReadObservationImport(input.table, rig, input.pixels);
  const reconstruct::MarkerMap map =
      input.markers ? *input.markers : reconstruct::MarkerMapOfTags(imported);
  if (imported.kind == reconstruct::ObservationTableKind::kTagCorners) {
    const bool any = std::any_of(imported.tag_ids.begin(), imported.tag_ids.end(),
                                 [&](int id) { return map.TagIndex(id) >= 0; });
    if (!any) {
      throw Error::BadInput(input.table, "none of the table's tags is in the marker map");
    }
  }
  reconstruct::ReconstructionResult r = reconstruct::TriangulateImported(
      imported, rig, map, input.fps, options.reconstruct.triangulation);
  if (imported.missing_observations > 0) {
    r.summary.warnings.push_back(std::to_string(imported.missing_observations) +
                                 " observation(s) of '" + input.table +
                                 "' skipped: an empty or NaN u or v (for a tag, in any corner)");
  }
  return WriteReconstruction(r, rig, input.table, layout, options);
}

}  // namespace kt::pipeline
