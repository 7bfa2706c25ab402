// The pipeline's calibrate stage from footage (calib::CalibrateSession with its artefacts).
#include <iomanip>
#include <sstream>

#include "kinetrace/calib/calibrate_footage.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "pipeline_stages.h"
#include "progress.h"

namespace kt::app {

CalibrationStageResult CalibrateFromSessionFootage(const Session& session, int threads, bool quiet,
                                                   const std::string& calibration_path,
                                                   const std::string& report_path) {
  calib::CalibrateFootageOptions o;
  o.threads = threads;
  Progress progress("calibrate", quiet);
  o.progress = [&progress](long done, long total) { progress.Update(done, total); };
  const calib::FootageCalibrationResult r = calib::CalibrateSession(session, o);
  progress.Finish();
  WriteCalibrationToml(calibration_path, r.rig);
  calib::WriteCalibrationReport(report_path, r);
  CalibrationStageResult out;
  out.ok = r.verdict.ok;
  std::ostringstream os;
  os << r.rig.size() << " cameras from footage, RMS " << std::fixed << std::setprecision(3)
     << r.rms_px << " px, world frame " << calib::ToString(r.world_frame) << ", "
     << (r.verdict.ok ? "ok" : "NOT OK");
  for (const std::string& reason : r.verdict.reasons) os << "; " << reason;
  out.summary = os.str();
  return out;
}

}  // namespace kt::app
