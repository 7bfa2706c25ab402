// kinetrace diagnose LANDMARKS.c3d --residuals FILE --calibration C.toml
//   [--tag-size M | --session S.toml] [--fix] [--out FIXED.c3d] [--fixed-residuals FILE]
//   [--report FILE.json] [--false-alarm-rate P] [--noise-px S] [--threads N] [--quiet]
//
// Tells systematic from random error in a reconstruction (see reconstruct/diagnose.h). Exit
// code 0 when the errors are random, 4 when they are systematic, 5 when there are too few
// observations to test (insufficient; with --fix: the verdict on the fixed data), other codes
// as for every command (1 failure, 2 usage, 3 bad input).
#include <cstdio>
#include <iostream>
#include <memory>
#include <optional>
#include <string>

#include "commands.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/session.h"
#include "kinetrace/pipeline/stages.h"
#include "kinetrace/reconstruct/diagnose.h"
#include "options.h"

namespace kt::app {
namespace {

constexpr int kSystematicExitCode = 4;
constexpr int kInsufficientExitCode = 5;

int ExitCode(const reconstruct::Diagnosis& d) {
  switch (reconstruct::VerdictOf(d)) {
    case reconstruct::Verdict::kRandom:
      return 0;
    case reconstruct::Verdict::kSystematic:
      return kSystematicExitCode;
    case reconstruct::Verdict::kInsufficient:
      return kInsufficientExitCode;
  }
  return 1;
}

struct DiagnoseCli {
  std::string landmarks;
  std::string residuals;
  std::string calibration;
  double tag_size = 0.0;
  std::string session;
  bool fix = false;
  std::string out;
  std::string fixed_residuals;
  std::string fixed_calibration;
  std::string report;
  double false_alarm_rate = 0.001;
  double noise_px = 0.0;
  int threads = 0;
  bool quiet = false;
};

void PrintDiagnosis(const reconstruct::Diagnosis& d, const char* title) {
  const reconstruct::Verdict v = reconstruct::VerdictOf(d);
  std::printf("%s: %s (noise %.3f px, %d tests at α = %.2g, %.2f s)\n", title,
              v == reconstruct::Verdict::kSystematic     ? "SYSTEMATIC"
              : v == reconstruct::Verdict::kInsufficient ? "INSUFFICIENT"
                                                         : "random",
              d.noise_px, d.tests, d.threshold_alpha, d.seconds);
  for (const reconstruct::CameraDiagnosis& c : d.cameras) {
    std::printf("  %-12s %-10s %-12s held-out bias (%+.3f, %+.3f) px, rms %.3f px, time %+.2f ms\n",
                c.name.c_str(), reconstruct::ToString(reconstruct::VerdictOf(c)),
                c.kind == reconstruct::ErrorKind::kNone ? "-" : reconstruct::ToString(c.kind),
                c.bias_px.x(), c.bias_px.y(), c.held_out_rms_px, c.time_offset_ms);
  }
  for (const std::string& f : d.findings) std::printf("  - %s\n", f.c_str());
}

int RunDiagnose(const DiagnoseCli& o) {
  if (o.tag_size > 0.0 && !o.session.empty())
    throw Error::Usage("diagnose: give --tag-size or --session, not both");
  Session session;
  session.tag_size_m = o.tag_size;
  if (!o.session.empty()) session.tag_size_m = ReadSessionToml(o.session).tag_size_m;
  if (!o.fix && (!o.out.empty() || !o.fixed_residuals.empty()))
    throw Error::Usage("diagnose: --out and --fixed-residuals need --fix");
  const auto dot = o.landmarks.rfind('.');
  const std::string stem = dot == std::string::npos ? o.landmarks : o.landmarks.substr(0, dot);
  using pipeline::Artefact;
  pipeline::ArtefactLayout layout;
  layout.Set(Artefact::kLandmarksRaw, o.landmarks);
  layout.Set(Artefact::kResiduals, o.residuals);
  layout.Set(Artefact::kCalibration, o.calibration);
  layout.Set(Artefact::kDiagnosis, o.report);
  layout.Set(Artefact::kDiagnosisAfterFix, "");
  layout.Set(Artefact::kLandmarksFixed, o.out.empty() ? stem + "_fixed.c3d" : o.out);
  layout.Set(Artefact::kResidualsFixed, o.fixed_residuals);
  layout.Set(Artefact::kCalibrationFixed,
             o.fixed_calibration.empty() ? stem + "_fixed_calibration.toml" : o.fixed_calibration);
  pipeline::DiagnoseStageOptions opt;
  opt.fix = o.fix;
  opt.fix_always = true;
  opt.write_unchanged_calibration = !o.fixed_calibration.empty();
  opt.fixed_unit = std::nullopt;  // the input's unit
  opt.diagnose.false_alarm_rate = o.false_alarm_rate;
  opt.diagnose.noise_px = o.noise_px;
  opt.diagnose.threads = o.threads;
  const pipeline::DiagnoseStageResult r = pipeline::DiagnoseStage(session, layout, opt);
  if (!o.quiet) PrintDiagnosis(r.diagnosis, "diagnose");
  if (!r.fix) return ExitCode(r.diagnosis);

  const reconstruct::Diagnosis& after = *r.after_fix;
  if (!o.quiet) {
    for (const std::string& a : r.fix->actions) std::printf("fix: %s\n", a.c_str());
    std::printf("fix: wrote %s\n", layout.Path(Artefact::kLandmarksFixed).c_str());
    if (!o.fixed_calibration.empty() || !r.fix->reoriented_cameras.empty())
      std::printf("fix: wrote %s\n", layout.Path(Artefact::kCalibrationFixed).c_str());
    PrintDiagnosis(after, "after --fix");
  }
  return ExitCode(after);
}

}  // namespace

void RegisterDiagnose(CLI::App& app, Runner* runner) {
  auto opts = std::make_shared<DiagnoseCli>();
  CLI::App* cmd = app.add_subcommand(
      "diagnose",
      "Tell systematic error (camera pose, camera bias, time offset, scale, distortion, "
      "outliers) from random error in reconstructed landmarks, per camera, landmark and time "
      "window; --fix re-orients (or, if that does not verify, drops) cameras with a pose or bias "
      "error, re-times late ones and re-triangulates.");
  cmd->add_option("landmarks", opts->landmarks, "Landmarks C3D written by 'reconstruct'")
      ->required();
  cmd->add_option("--residuals", opts->residuals, "Observation table written by 'reconstruct'")
      ->required();
  cmd->add_option("--calibration", opts->calibration, "Calibration TOML (the claimed rig)")
      ->required();
  cmd->add_option("--tag-size", opts->tag_size, "Tag edge (m) for the known rigid distances")
      ->check(PositiveNumber());
  cmd->add_option("--session", opts->session,
                  "Session TOML or its folder (tag size from [markers])")
      ->transform(SessionFile());
  cmd->add_flag("--fix", opts->fix, "Apply the safe corrections and re-triangulate");
  cmd->add_option("--out", opts->out, "Fixed landmarks C3D (default: <landmarks>_fixed.c3d)");
  cmd->add_option("--fixed-residuals", opts->fixed_residuals,
                  "Observation table of the fixed reconstruction");
  cmd->add_option("--fixed-calibration", opts->fixed_calibration,
                  "Calibration TOML with the re-oriented cameras (default when a camera was "
                  "re-oriented: <landmarks>_fixed_calibration.toml)");
  cmd->add_option("--report", opts->report, "Report JSON");
  cmd->add_option("--false-alarm-rate", opts->false_alarm_rate,
                  "Probability of a systematic verdict on random errors (default 0.001)")
      ->check(NumberWithin(1e-12, 0.5));
  cmd->add_option("--noise-px", opts->noise_px,
                  "Detector noise sigma (px); default: estimated from the data")
      ->check(NonNegativeNumber());
  AddThreadsOption(cmd, &opts->threads);
  AddQuietFlag(cmd, &opts->quiet, "No summary on stdout");
  cmd->footer(
      "Exit codes: 0 random errors only; 4 systematic errors found (with --fix: still "
      "systematic after the fix); 5 insufficient: too few observations to test the run or a "
      "camera (with --fix: after the fix); 1 failure, 2 usage error, 3 bad input (also "
      "landmarks and residual table that do not belong together).");
  cmd->callback([runner, opts]() { *runner = [opts]() { return RunDiagnose(*opts); }; });
}

}  // namespace kt::app
