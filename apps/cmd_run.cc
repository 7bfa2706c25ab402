// kinetrace run SESSION.toml [--out DIR] [--threads N] [--from STAGE] [--to STAGE]
//   [--recalibrate] [--quiet] [--verbose]
#include <iostream>
#include <memory>
#include <string>

#include "commands.h"
#include "kinetrace/core/error.h"
#include "kinetrace/pipeline/run.h"
#include "kinetrace/reconstruct/diagnose.h"
#include "options.h"
#include "progress.h"

namespace kt::app {
namespace {

struct RunCli {
  std::string session;
  std::string out = "kinetrace-out";
  int threads = 0;
  std::string from = "calibrate";
  std::string to = "report";
  bool recalibrate = false;
  bool quiet = false;
  bool verbose = false;
};

// Exit codes when the run stopped on a systematic or an insufficient verdict (documented in
// --help).
constexpr int kExitSystematic = 4;
// Exit code when the fit stage failed: more than half of its frames failed (as `fit`).
constexpr int kExitFitFailed = 1;
constexpr int kExitInsufficient = 5;

int RunRun(const RunCli& c) {
  pipeline::RunOptions o;
  o.session = c.session;
  o.out_dir = c.out;
  o.threads = c.threads;
  o.from = pipeline::ParseStage(c.from);
  o.to = pipeline::ParseStage(c.to);
  o.recalibrate = c.recalibrate;
  AttachRunProgress(&o, c.quiet);
  const pipeline::RunSummary s = pipeline::RunPipeline(o);
  if (!c.quiet) {
    double total = 0.0;
    for (const pipeline::StageRecord& r : s.stages) total += r.seconds;
    std::cerr << "run: " << s.stages.size() << " stage(s) in " << total << " s";
    if (s.footage_seconds > 0.0 && total > 0.0) {
      std::cerr << " (" << s.footage_seconds << " s of footage)";
    }
    std::cerr << "; outputs in " << c.out << "\n";
  }
  if (s.stopped) {
    std::cerr << "run: " << s.stop_reason << "\n";
    return s.verdict == reconstruct::Verdict::kInsufficient ? kExitInsufficient : kExitSystematic;
  }
  if (s.fit_failed) {
    std::cerr << "run: the fit failed: " << s.fit_failure << " (see "
              << s.layout.Path(pipeline::Artefact::kFitReport) << ")\n";
    return kExitFitFailed;
  }
  return 0;
}

}  // namespace

void RegisterRun(CLI::App& app, Runner* runner) {
  auto o = std::make_shared<RunCli>();
  CLI::App* cmd = app.add_subcommand(
      "run",
      "The whole pipeline on a session: calibrate, reconstruct, diagnose, smooth, fit, report. "
      "Exit code 4 when it stopped before smoothing on a systematic verdict, 5 when on an "
      "insufficient one (too few observations to test), 1 when the fit failed (more than half "
      "of its frames failed; the report is still written), 3 when no model marker matches a "
      "landmark (bad input).");
  cmd->add_option("session", o->session,
                  "session file or its folder (see README, \"Session file\")")
      ->required()
      ->transform(SessionFile());
  cmd->add_option("--out", o->out, "output folder (default kinetrace-out)");
  AddThreadsOption(cmd, &o->threads);
  const auto stages =
      CLI::IsMember({"calibrate", "reconstruct", "diagnose", "smooth", "fit", "report"});
  cmd->add_option("--from", o->from, "first stage (resume from the artefacts in --out)")
      ->check(stages);
  cmd->add_option("--to", o->to, "last stage")->check(stages);
  cmd->add_flag("--recalibrate", o->recalibrate,
                "calibrate from the calibration footage even when the session names a "
                "calibration file");
  AddQuietFlag(cmd, &o->quiet, "print nothing but errors");
  cmd->add_flag("-v,--verbose", o->verbose, "more detail per stage");
  cmd->callback([o, runner] { *runner = [o] { return RunRun(*o); }; });
}

}  // namespace kt::app
