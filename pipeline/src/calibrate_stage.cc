// The calibrate stage: the session's calibration file, or calib::CalibrateSession on its
// calibration footage.
#include <algorithm>
#include <iomanip>
#include <sstream>

#include "kinetrace/calib/calibrate_footage.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/pipeline/stages.h"
#include "kinetrace/reconstruct/calibration_sync.h"
#include "kinetrace/reconstruct/sync_session.h"

namespace kt::pipeline {

CalibrateStageResult CalibrateStage(const Session& s, const ArtefactLayout& layout,
                                    const CalibrateStageOptions& options) {
  CalibrateStageResult out;
  const bool have_footage = !s.board_file.empty() && std::all_of(s.cameras.begin(), s.cameras.end(),
                                                                 [](const SessionCamera& cam) {
                                                                   return !cam.calibration.empty();
                                                                 });
  if (!s.calibration_file.empty() && !options.recalibrate) {
    Rig rig = ReadCalibrationToml(s.calibration_file);
    for (const SessionCamera& cam : s.cameras) {
      bool found = false;
      for (std::size_t i = 0; i < rig.size(); ++i)
        found = found || rig.camera(i).name() == cam.name;
      if (!found) {
        throw Error::BadInput(s.calibration_file,
                              "has no camera named '" + cam.name + "' (named in " + s.path + ")");
      }
    }
    WriteCalibrationToml(layout.Path(Artefact::kCalibration), rig);
    out.source = s.calibration_file;
    out.cameras = rig.size();
    out.summary = "used the given calibration " + s.calibration_file + " (" +
                  std::to_string(rig.size()) + " cameras)";
    return out;
  }
  if (!have_footage) {
    throw Error::BadInput(s.path,
                          "no calibration: give [calibration] file, or a board and calibration "
                          "footage for every camera");
  }
  // [sync] auto: the calibration footage's timing first, from the board.
  Session timed = s;
  std::string synced;
  if (s.sync_auto) {
    reconstruct::CalibrationSyncOptions so;
    so.max_offset_s = s.sync_max_offset_s;
    so.threads = options.threads;
    if (options.progress) so.progress = options.progress;
    const reconstruct::CalibrationSyncResult sync = reconstruct::SyncCalibrationFootage(s, so);
    if (layout.Wanted(Artefact::kCalibrationSync)) {
      reconstruct::WriteSyncReport(layout.Path(Artefact::kCalibrationSync), sync.sync,
                                   sync.intrinsics, sync.fps);
    }
    out.calibration_sync = sync.sync;
    timed = reconstruct::SessionWithCalibrationSync(s, sync);  // throws unless all synchronised
    synced = "calibration footage synchronised from the board, then ";
  }
  calib::CalibrateFootageOptions o;
  o.threads = options.threads;
  if (options.progress) o.progress = options.progress;
  const calib::FootageCalibrationResult r = calib::CalibrateSession(timed, o);
  WriteCalibrationToml(layout.Path(Artefact::kCalibration), r.rig);
  calib::WriteCalibrationReport(layout.Path(Artefact::kCalibrationReport), r);
  out.from_footage = true;
  out.source = "footage";
  out.ok = r.verdict.ok;
  out.cameras = r.rig.size();
  std::ostringstream os;
  os << synced << r.rig.size() << " cameras from footage, RMS " << std::fixed
     << std::setprecision(3) << r.rms_px << " px, world frame " << calib::ToString(r.world_frame)
     << ", " << (r.verdict.ok ? "ok" : "NOT OK");
  for (const std::string& reason : r.verdict.reasons) os << "; " << reason;
  out.summary = os.str();
  return out;
}

}  // namespace kt::pipeline
