// kinetrace diagnose LANDMARKS.c3d --residuals FILE --calibration C.toml
//   [--tag-size M | --session S.toml] [--fix] [--out FIXED.c3d] [--fixed-residuals FILE]
//   [--report FILE.json] [--false-alarm-rate P] [--noise-px S] [--threads N] [--quiet]
//
// Tells systematic from random error in a reconstruction (see reconstruct/diagnose.h). Exit
// code 0 when the errors are random, 4 when they are systematic (with --fix: the verdict on
// the fixed data), other codes as for every command (1 failure, 2 usage, 3 bad input).
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>

#include "commands.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/session.h"
#include "kinetrace/reconstruct/diagnose.h"

namespace kt::app {
namespace {

constexpr int kSystematicExitCode = 4;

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
  std::printf("%s: %s (noise %.3f px, %d tests at α = %.2g, %.2f s)\n", title,
              d.systematic ? "SYSTEMATIC" : "random", d.noise_px, d.tests, d.threshold_alpha,
              d.seconds);
  for (const reconstruct::CameraDiagnosis& c : d.cameras) {
    std::printf("  %-12s %-10s %-12s held-out bias (%+.3f, %+.3f) px, rms %.3f px, time %+.2f ms\n",
                c.name.c_str(), c.systematic ? "systematic" : "random",
                c.kind.empty() ? "-" : c.kind.c_str(), c.bias_px.x(), c.bias_px.y(),
                c.held_out_rms_px, c.time_offset_ms);
  }
  for (const std::string& f : d.findings) std::printf("  - %s\n", f.c_str());
}

int RunDiagnose(const DiagnoseCli& o) {
  if (o.tag_size > 0.0 && !o.session.empty())
    throw Error::Usage("diagnose: give --tag-size or --session, not both");
  double tag_size = o.tag_size;
  if (!o.session.empty()) tag_size = ReadSessionToml(o.session).tag_size_m;
  if (!o.fix && (!o.out.empty() || !o.fixed_residuals.empty()))
    throw Error::Usage("diagnose: --out and --fixed-residuals need --fix");
  const C3dFile c3d = ReadC3d(o.landmarks);
  const Rig rig = ReadCalibrationToml(o.calibration);
  const auto observations =
      reconstruct::ReadObservationTable(o.residuals, c3d.data.marker_names(), rig);
  if (!(c3d.data.time_base().rate_hz() > 0.0)) throw Error::BadInput(o.landmarks, "no frame rate");
  reconstruct::DiagnoseOptions opt;
  opt.false_alarm_rate = o.false_alarm_rate;
  opt.noise_px = o.noise_px;
  opt.threads = o.threads;
  const reconstruct::Diagnosis d =
      reconstruct::Diagnose(rig, c3d.data, observations, tag_size, opt);
  if (!o.quiet) PrintDiagnosis(d, "diagnose");
  if (!o.report.empty()) reconstruct::WriteDiagnosisJson(o.report, d);
  if (!o.fix) return d.systematic ? kSystematicExitCode : 0;

  reconstruct::Diagnosis after;
  const reconstruct::FixResult fixed =
      reconstruct::ApplyFixesVerified(rig, c3d.data, observations, d, tag_size, opt, &after);
  if (!o.quiet) {
    for (const std::string& a : fixed.actions) std::printf("fix: %s\n", a.c_str());
  }
  std::string out = o.out;
  const auto dot = o.landmarks.rfind('.');
  const std::string stem = dot == std::string::npos ? o.landmarks : o.landmarks.substr(0, dot);
  if (out.empty()) out = stem + "_fixed.c3d";
  std::string calibration_out = o.fixed_calibration;
  if (calibration_out.empty() && !fixed.reoriented_cameras.empty())
    calibration_out = stem + "_fixed_calibration.toml";
  WriteC3d(out, fixed.landmarks);
  if (!o.fixed_residuals.empty()) {
    reconstruct::ReconstructionResult r;
    r.landmarks = fixed.landmarks;
    r.observations = fixed.observations;
    reconstruct::WriteObservationTable(o.fixed_residuals, r, fixed.rig);
  }
  if (!calibration_out.empty()) WriteCalibrationToml(calibration_out, fixed.rig);
  if (!o.quiet) {
    std::printf("fix: wrote %s\n", out.c_str());
    if (!calibration_out.empty()) std::printf("fix: wrote %s\n", calibration_out.c_str());
    PrintDiagnosis(after, "after --fix");
  }
  return after.systematic ? kSystematicExitCode : 0;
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
      ->check(CLI::PositiveNumber);
  cmd->add_option("--session", opts->session, "Session TOML (tag size from [markers])");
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
      ->check(CLI::Range(1e-12, 0.5));
  cmd->add_option("--noise-px", opts->noise_px,
                  "Detector noise sigma (px); default: estimated from the data")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--threads", opts->threads, "Worker threads (0 = all cores)");
  cmd->add_flag("--quiet", opts->quiet, "No summary on stdout");
  cmd->footer(
      "Exit codes: 0 random errors only; 4 systematic errors found (with --fix: still "
      "systematic after the fix); 1 failure, 2 usage error, 3 bad input.");
  cmd->callback([runner, opts]() { *runner = [opts]() { return RunDiagnose(*opts); }; });
}

}  // namespace kt::app
