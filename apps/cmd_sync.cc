// kinetrace sync SESSION.toml [--out SYNCED.toml] [--report sync.json] [--calibration C.toml]
//   [--calibration-footage] [--max-offset-s S] [--threads N] [--quiet]
#include <iostream>
#include <memory>
#include <string>

#include "commands.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/session.h"
#include "kinetrace/pipeline/artefacts.h"
#include "kinetrace/pipeline/session_check.h"
#include "kinetrace/reconstruct/calibration_sync.h"
#include "kinetrace/reconstruct/sync_session.h"
#include "options.h"
#include "progress.h"

namespace kt::app {
namespace {

struct SyncCli {
  std::string session;
  std::string out;
  std::string report;
  std::string calibration;
  double max_offset_s = 0.0;  // 0: the session's [sync] max_offset_s
  int threads = 0;
  bool quiet = false;
  bool calibration_footage = false;
};

// --calibration-footage: the calibration footage from the board, no calibration needed.
int RunCalibrationSync(const SyncCli& c, const Session& session) {
  if (!c.calibration.empty()) {
    throw Error::Usage(
        "sync: --calibration-footage needs no --calibration (it times the board "
        "footage before any calibration)");
  }
  std::vector<NamedPath> inputs = pipeline::SessionInputFiles(session);
  inputs.push_back({"the session", c.session});
  CheckOutputsDistinct(inputs, {{"--out", c.out}, {"--report", c.report}});
  CreateParentFolders({c.out, c.report});
  reconstruct::CalibrationSyncOptions o;
  o.max_offset_s = c.max_offset_s > 0.0 ? c.max_offset_s : session.sync_max_offset_s;
  o.threads = c.threads;
  Progress progress("sync: board detection", c.quiet);
  o.progress = [&progress](long done, long total) { progress.Update(done, total); };
  const reconstruct::CalibrationSyncResult r = reconstruct::SyncCalibrationFootage(session, o);
  progress.Finish();
  if (!c.quiet) std::cerr << reconstruct::SyncSummary(r.sync);
  if (!c.report.empty()) reconstruct::WriteSyncReport(c.report, r.sync, r.intrinsics, r.fps);
  const Session synced = reconstruct::SessionWithCalibrationSync(session, r);
  if (!c.out.empty()) {
    WriteSessionToml(synced, c.out);
    if (!c.quiet) std::cerr << "sync: wrote " << c.out << "\n";
  }
  if (!c.quiet) {
    std::cerr << "sync: board detection " << r.detection_seconds << " s, sync " << r.seconds
              << " s\n";
  }
  if (c.out.empty()) {
    for (const SessionCamera& sc : synced.cameras) {
      std::cout << "[[camera]] name = \"" << sc.name
                << "\": calibration_frame_offset = " << sc.calibration_frame_offset
                << ", calibration_time_offset_ms = " << 1e3 * sc.calibration_time_offset_s
                << ", rate_ratio = " << sc.rate_ratio << "\n";
    }
  }
  return 0;
}

int RunSync(const SyncCli& c) {
  const Session session = ReadSessionToml(c.session);
  if (c.calibration_footage) return RunCalibrationSync(c, session);
  const std::string calibration = c.calibration.empty() ? session.calibration_file : c.calibration;
  if (calibration.empty()) {
    throw Error::Usage("sync: '" + c.session +
                       "' names no calibration file ([calibration] file): give --calibration, or "
                       "calibrate first (kinetrace calibrate; cameras whose calibration footage "
                       "was not synchronised: kinetrace sync --calibration-footage first)");
  }
  if (session.tags.empty())
    throw Error::Usage("sync: the marker map lists no tag ([markers] tags)");
  pipeline::CheckMarkerMap(session);
  std::vector<NamedPath> inputs = pipeline::SessionInputFiles(session);
  inputs.push_back({"--calibration", calibration});
  inputs.push_back({"the session", c.session});
  CheckOutputsDistinct(inputs, {{"--out", c.out}, {"--report", c.report}});
  CreateParentFolders({c.out, c.report});
  const Rig rig = ReadCalibrationToml(calibration);

  reconstruct::ReconstructOptions detect;
  detect.threads = c.threads;
  detect.track_tags = session.reconstruct_track_tags;
  detect.fit_tag_bend = session.reconstruct_bent_tags;
  Progress progress("sync: detection", c.quiet);
  detect.progress = [&progress](long done, long total) { progress.Update(done, total); };
  reconstruct::SessionDetections detections =
      reconstruct::DetectSessionTags(session, rig, detect, false);
  progress.Finish();

  reconstruct::SyncOptions o;
  o.max_offset_s = c.max_offset_s > 0.0 ? c.max_offset_s : session.sync_max_offset_s;
  const reconstruct::SyncResult r = reconstruct::SyncSessionDetections(session, rig, detections, o);
  if (!c.quiet) std::cerr << reconstruct::SyncSummary(r);
  if (!c.report.empty()) reconstruct::WriteSyncReport(c.report, r, rig, session.fps);
  const Session synced = reconstruct::SessionWithSync(session, rig, r);  // throws unless all synced
  if (!c.out.empty()) {
    WriteSessionToml(synced, c.out);
    if (!c.quiet) std::cerr << "sync: wrote " << c.out << "\n";
  }
  if (!c.quiet) {
    std::cerr << "sync: detection " << detections.seconds_detect << " s, sync " << r.seconds
              << " s\n";
  }
  if (c.out.empty()) {
    // The keys to paste into the session.
    for (const SessionCamera& sc : synced.cameras) {
      std::cout << "[[camera]] name = \"" << sc.name << "\": frame_offset = " << sc.frame_offset
                << ", time_offset_ms = " << 1e3 * sc.time_offset_s
                << ", rate_ratio = " << sc.rate_ratio << "\n";
    }
  }
  return 0;
}

}  // namespace

void RegisterSync(CLI::App& app, Runner* runner) {
  auto o = std::make_shared<SyncCli>();
  CLI::App* cmd = app.add_subcommand(
      "sync",
      "Estimate every camera's timing against the session's first camera from the tags in the "
      "trial footage (with the session's calibration): frame offset, sub-frame offset, rate "
      "ratio, repeated frames. Writes the session with frame_offset, time_offset_ms and "
      "rate_ratio set (--out). Exit code 3 when a camera cannot be synchronised (ambiguous, no "
      "overlap, too little motion), naming it. With --calibration-footage it times the "
      "calibration footage instead, from the board and before any calibration, and writes "
      "calibration_frame_offset, calibration_time_offset_ms and rate_ratio.");
  cmd->add_option("session", o->session,
                  "session file or its folder (see README, \"Session file\")")
      ->required()
      ->transform(SessionFile());
  cmd->add_option("--out", o->out, "write the synchronised session file here");
  cmd->add_option("--report", o->report,
                  "write the JSON report (per camera: timing, uncertainty, agreement curve)");
  cmd->add_option("--calibration", o->calibration,
                  "calibration TOML (default: the session's [calibration] file)");
  cmd->add_flag("--calibration-footage", o->calibration_footage,
                "time the calibration footage from the board (no calibration needed; video at "
                "≥ 15 fps), for `kinetrace calibrate` to pair the cameras' views");
  cmd->add_option("--max-offset-s", o->max_offset_s,
                  "search offsets within ± this many seconds (default: the session's [sync] "
                  "max_offset_s, 10)")
      ->check(CLI::Range(1e-3, 600.0));
  AddThreadsOption(cmd, &o->threads);
  AddQuietFlag(cmd, &o->quiet, "print nothing but errors");
  cmd->callback([o, runner] { *runner = [o] { return RunSync(*o); }; });
}

}  // namespace kt::app
