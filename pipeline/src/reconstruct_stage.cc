// The reconstruct stage: reconstruct::ReconstructSession with its artefacts.
#include <iomanip>
#include <sstream>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/pipeline/session_check.h"
#include "kinetrace/pipeline/stages.h"
#include "kinetrace/reconstruct/reconstruction_report.h"

namespace kt::pipeline {

ReconstructStageResult ReconstructStage(const Session& session, const ArtefactLayout& layout,
                                        const ReconstructStageOptions& options) {
  const Rig rig = ReadCalibrationToml(layout.Path(Artefact::kCalibration));
  if (session.tags.empty()) {
    throw Error::BadInput(session.path, "the marker map lists no tag ([markers] tags)");
  }
  CheckMarkerMap(session);
  const reconstruct::ReconstructionResult r =
      reconstruct::ReconstructSession(session, rig, options.reconstruct);
  C3dWriteOptions c3d;
  c3d.unit = options.unit;
  WriteC3d(layout.Path(Artefact::kLandmarksRaw), r.landmarks, c3d);
  reconstruct::WriteObservationTable(layout.Path(Artefact::kResiduals), r, rig);
  const reconstruct::ReconstructionSummary& s = r.summary;
  if (layout.Wanted(Artefact::kReconstructReport)) {
    reconstruct::WriteReconstructionReport(
        layout.Path(Artefact::kReconstructReport), s, rig,
        {layout.FinalPath(Artefact::kCalibration), layout.FinalPath(Artefact::kLandmarksRaw),
         layout.FinalPath(Artefact::kResiduals)});
  }
  ReconstructStageResult out;
  out.summary = s;
  out.footage_seconds = s.frames / session.fps;
  std::ostringstream os;
  os << s.frames << " frames, " << s.landmarks << " landmarks, " << std::fixed
     << std::setprecision(1) << 100.0 * s.valid_fraction << " % triangulated, median RMS "
     << std::setprecision(3) << s.median_rms_px << " px";
  out.summary_line = os.str();
  return out;
}

}  // namespace kt::pipeline
