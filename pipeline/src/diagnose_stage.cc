// The diagnose stage: reconstruct::Diagnose and, with fixes, ApplyFixesVerified, with their
// artefacts.
#include <filesystem>
#include <iomanip>
#include <sstream>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/pipeline/stages.h"
#include "kinetrace/reconstruct/reconstruction_report.h"

namespace kt::pipeline {
namespace {

std::string Summary(const reconstruct::Diagnosis& d) {
  std::ostringstream os;
  os << reconstruct::ToString(reconstruct::VerdictOf(d)) << " (noise " << std::fixed
     << std::setprecision(3) << d.noise_px << " px";
  for (const reconstruct::CameraDiagnosis& c : d.cameras) {
    if (c.systematic) os << "; " << c.name << ": " << reconstruct::ToString(c.kind);
    if (c.insufficient) os << "; " << c.name << ": insufficient";
  }
  if (d.systematic) {
    for (reconstruct::ErrorKind k : d.kinds) os << "; " << reconstruct::ToString(k);
  }
  os << ")";
  return os.str();
}

}  // namespace

DiagnoseStageResult DiagnoseStage(const Session& session, const ArtefactLayout& layout,
                                  const DiagnoseStageOptions& options) {
  const std::string landmarks = layout.Path(Artefact::kLandmarksRaw);
  const C3dFile c3d = ReadC3d(landmarks);
  const Rig rig = ReadCalibrationToml(layout.Path(Artefact::kCalibration));
  const auto observations = reconstruct::ReadObservationTable(layout.Path(Artefact::kResiduals),
                                                              c3d.data.marker_names(), rig);
  if (!(c3d.data.time_base().rate_hz() > 0.0)) throw Error::BadInput(landmarks, "no frame rate");
  reconstruct::CheckLandmarksMatchObservations(rig, c3d.data, observations,
                                               options.diagnose.landmark_tolerance_m, landmarks,
                                               layout.Path(Artefact::kResiduals));
  DiagnoseStageResult out;
  out.diagnosis =
      reconstruct::Diagnose(rig, c3d.data, observations, session.tag_size_m, options.diagnose);
  const reconstruct::Diagnosis& d = out.diagnosis;
  if (layout.Wanted(Artefact::kDiagnosis)) {
    reconstruct::WriteDiagnosisJson(layout.Path(Artefact::kDiagnosis), d);
  }
  out.verdict = reconstruct::VerdictOf(d);
  out.summary = Summary(d);
  if (!options.fix || (!d.systematic && !options.fix_always)) return out;

  reconstruct::Diagnosis after;
  out.fix = reconstruct::ApplyFixesVerified(rig, c3d.data, observations, d, session.tag_size_m,
                                            options.diagnose, &after);
  out.after_fix = after;
  const reconstruct::FixResult& fixed = *out.fix;
  out.fixes = fixed.actions;
  if (!fixed.changed && !options.fix_always) {
    out.summary += "; no safe correction applies";
    return out;
  }
  C3dWriteOptions w;
  w.unit = options.fixed_unit;
  WriteC3d(layout.Path(Artefact::kLandmarksFixed), fixed.landmarks, w);
  if (layout.Wanted(Artefact::kResidualsFixed)) {
    reconstruct::WriteObservationTable(layout.Path(Artefact::kResidualsFixed), fixed.landmarks,
                                       fixed.observations, fixed.rig);
  }
  const std::string fixed_calibration = layout.Path(Artefact::kCalibrationFixed);
  if (!options.fix_always) {
    // A stale file of an earlier run must not be read as this run's rig.
    std::error_code ec;
    std::filesystem::remove(fixed_calibration, ec);
  }
  if (!fixed_calibration.empty() &&
      (!fixed.reoriented_cameras.empty() || options.write_unchanged_calibration)) {
    WriteCalibrationToml(fixed_calibration, fixed.rig);
  }
  if (layout.Wanted(Artefact::kDiagnosisAfterFix)) {
    reconstruct::WriteDiagnosisJson(layout.Path(Artefact::kDiagnosisAfterFix), after);
  }
  out.fixed = true;
  out.verdict_after_fix = reconstruct::VerdictOf(after);
  out.summary += "; fixed (";
  for (std::size_t i = 0; i < fixed.actions.size(); ++i) {
    out.summary += (i ? "; " : "") + fixed.actions[i];
  }
  out.summary += ") → " + Summary(after);
  return out;
}

}  // namespace kt::pipeline
