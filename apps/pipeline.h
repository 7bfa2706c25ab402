// The whole pipeline behind `kinetrace run` and `kinetrace demo`: calibrate → reconstruct →
// diagnose → smooth → fit → report, each stage reading its inputs from the artefacts of the
// previous stages in the output folder (so any stage can be resumed with `from`) and writing
// its own artefacts atomically:
//
//   calibration.toml, calibration_report.json      calibrate
//   landmarks_raw.c3d, residuals.csv, reconstruct.json    reconstruct
//   diagnosis.json (+ landmarks_fixed.c3d, residuals_fixed.csv, calibration_fixed.toml)   diagnose
//   landmarks_smoothed.c3d, landmarks_smoothed.trc, derivatives.csv, smoothing.json   smooth
//   coordinates.mot, marker_errors.sto, fit.json    fit
//   report.html                                     report
//   run.json                                        after every stage (timings, verdict, stop)
#pragma once

#include <string>
#include <vector>

namespace kt::app {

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
  // Calibrate from the session's calibration footage even when it names a calibration file
  // (by default a given file is used as it is, and footage only when there is no file).
  bool recalibrate = false;
  int threads = 0;  // 0 = all cores
  bool quiet = false;
  bool verbose = false;
};

struct StageRecord {
  std::string stage;
  double seconds = 0.0;
  std::string summary;  // one line in words
};

struct RunSummary {
  std::vector<StageRecord> stages;  // the stages run now, in order
  std::string verdict;              // "random", "systematic" or "" (diagnose not run)
  bool fixed = false;               // diagnose applied corrections
  bool stopped = false;             // stopped before smoothing on a systematic verdict
  std::string stop_reason;
  double footage_seconds = 0.0;  // trial length (for the real-time factor)
  // Paths of the artefacts in out_dir.
  std::string Path(const std::string& artefact) const { return out_dir + "/" + artefact; }
  std::string out_dir;
};

// Runs the stages from `options.from` to `options.to`. Throws kt::Error naming the file and the
// problem on bad input (missing artefacts of earlier stages when resuming, unreadable footage,
// ...). A systematic verdict that was not fixed stops the run before smoothing unless the
// session says continue_on_systematic; the summary (and run.json, report.html) say why.
RunSummary RunPipeline(const RunOptions& options);

}  // namespace kt::app
