// The whole pipeline behind `kinetrace run` and `kinetrace demo`: calibrate → reconstruct →
// diagnose → smooth → fit → report (the stage functions of stages.h) over one output folder,
// with the run state in run.json after every stage so that a later run can resume with `from`.
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "kinetrace/pipeline/artefacts.h"
#include "kinetrace/pipeline/stages.h"

namespace kt::pipeline {

enum class Stage { kCalibrate = 0, kReconstruct, kDiagnose, kSmooth, kFit, kReport };
inline constexpr int kNumStages = 6;
const char* StageName(Stage stage);  // "calibrate", "reconstruct", ...
// Throws kt::Error (kUsage) for an unknown name.
Stage ParseStage(const std::string& name);

struct RunOptions {
  std::string session;  // session.toml
  std::string out_dir;  // created when missing
  Stage from = Stage::kCalibrate;
  Stage to = Stage::kReport;
  // Calibrate from the session's calibration footage even when it names a calibration file.
  bool recalibrate = false;
  int threads = 0;  // 0 = all cores
  // Progress of the long stages (calibrate, reconstruct); may be empty.
  std::function<void(Stage stage, long done, long total)> progress;
  // Called after each stage ran (before `message`); may be empty.
  std::function<void(const StageRecord& record)> stage_done;
  // One line per stage run and on a stop, in words; may be empty.
  std::function<void(const std::string& line)> message;
};

struct RunSummary {
  std::vector<StageRecord> stages;              // the stages run now, in order
  std::optional<reconstruct::Verdict> verdict;  // none when the decision stage did not run
  bool fixed = false;                           // diagnose applied corrections
  bool stopped = false;  // stopped before smoothing on a systematic or insufficient verdict
  std::string stop_reason;
  // The fit stage ran now and failed (FitStageResult::ok false: more than half of its frames
  // failed); the later stages still ran. run.json holds fit_ok and fit_failure.
  bool fit_failed = false;
  std::string fit_failure;       // FitFailure's words
  double footage_seconds = 0.0;  // trial length (for the real-time factor)
  ArtefactLayout layout;         // the artefacts of the output folder
};

// Runs the stages from `options.from` to `options.to`. Throws kt::Error naming the file and the
// problem on bad input (missing artefacts of earlier stages when resuming, unreadable footage,
// a reconstruction with no triangulated landmark, ...) and kUsage when `from` comes after
// `to`. A systematic verdict that was not fixed, and an insufficient one (nothing to fix), stop
// the run before smoothing unless the session says continue_on_systematic; the summary (and
// run.json, report.html) say why. An error of the fit stage (e.g. no model marker matches a
// landmark) is recorded in run.json (fit_ok false, fit_failure the message) before it is
// rethrown; a fit with more than half of its frames failed is recorded there and in the summary
// (fit_failed), and the run goes on.
RunSummary RunPipeline(const RunOptions& options);

}  // namespace kt::pipeline
