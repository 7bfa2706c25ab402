// The pipeline's diagnose stage (reconstruct::Diagnose / ApplyFixes with their artefacts).
#include <filesystem>
#include <iomanip>
#include <sstream>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/reconstruct/diagnose.h"
#include "pipeline_stages.h"

namespace kt::app {
namespace {

std::string Summary(const reconstruct::Diagnosis& d) {
  std::ostringstream os;
  os << (d.systematic ? "systematic" : "random") << " (noise " << std::fixed << std::setprecision(3)
     << d.noise_px << " px";
  for (const reconstruct::CameraDiagnosis& c : d.cameras) {
    if (c.systematic) os << "; " << c.name << ": " << c.kind;
  }
  if (d.systematic) {
    for (const std::string& k : d.kinds) os << "; " << k;
  }
  os << ")";
  return os.str();
}

}  // namespace

DiagnoseStageResult DiagnoseArtefacts(const Session& session, const std::string& calibration,
                                      const std::string& landmarks, const std::string& residuals,
                                      bool fix, int threads, const std::string& diagnosis_path,
                                      const std::string& fixed_landmarks_path,
                                      const std::string& fixed_residuals_path,
                                      const std::string& fixed_calibration_path) {
  const Rig rig = ReadCalibrationToml(calibration);
  const C3dFile c3d = ReadC3d(landmarks);
  const auto observations =
      reconstruct::ReadObservationTable(residuals, c3d.data.marker_names(), rig);
  reconstruct::DiagnoseOptions opt;
  opt.threads = threads;
  const reconstruct::Diagnosis d =
      reconstruct::Diagnose(rig, c3d.data, observations, session.tag_size_m, opt);
  reconstruct::WriteDiagnosisJson(diagnosis_path, d);
  DiagnoseStageResult out;
  out.verdict = d.systematic ? "systematic" : "random";
  out.reasons = d.findings;
  out.summary = Summary(d);
  if (!fix || !d.systematic) return out;

  reconstruct::Diagnosis after;
  const reconstruct::FixResult fixed = reconstruct::ApplyFixesVerified(
      rig, c3d.data, observations, d, session.tag_size_m, opt, &after);
  out.fixes = fixed.actions;
  if (!fixed.changed) {
    out.summary += "; no safe correction applies";
    return out;
  }
  C3dWriteOptions w;
  w.unit = LengthUnit::kMillimetre;
  WriteC3d(fixed_landmarks_path, fixed.landmarks, w);
  reconstruct::ReconstructionResult r;
  r.landmarks = fixed.landmarks;
  r.observations = fixed.observations;
  reconstruct::WriteObservationTable(fixed_residuals_path, r, fixed.rig);
  // A stale file of an earlier run must not be read as this run's rig.
  std::error_code ec;
  std::filesystem::remove(fixed_calibration_path, ec);
  if (!fixed.reoriented_cameras.empty()) WriteCalibrationToml(fixed_calibration_path, fixed.rig);
  const std::string after_path =
      diagnosis_path.substr(0, diagnosis_path.size() - 5) + "_after_fix.json";
  reconstruct::WriteDiagnosisJson(after_path, after);
  out.fixed = true;
  out.verdict_after_fix = after.systematic ? "systematic" : "random";
  out.summary += "; fixed (";
  for (std::size_t i = 0; i < fixed.actions.size(); ++i) {
    out.summary += (i ? "; " : "") + fixed.actions[i];
  }
  out.summary += ") → " + Summary(after);
  return out;
}

}  // namespace kt::app
