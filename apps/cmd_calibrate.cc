// kinetrace calibrate (--session SESSION.toml | --board BOARD.toml --footage DIR_OR_FILE...)
//   [--intrinsics-only] [--fix-intrinsics FILE...] [--world-frame board:N|camera:K]
//   [--refine-intrinsics] [--quad-decimate D] [--rolling-shutter estimate|off] [--fps HZ]
//   [--out calibration.toml] [--report FILE.json] [--threads N] [--quiet]
//
// Thin: kt::calib::CalibrateSession / CalibrateFootage do the work; this writes the anipose TOML
// (metres) and the JSON report, each atomically, and only after the calibration succeeded.
#include <cstdio>
#include <iostream>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "commands.h"
#include "kinetrace/calib/board.h"
#include "kinetrace/calib/calibrate_footage.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/calibration_file.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/session.h"
#include "kinetrace/pipeline/artefacts.h"
#include "options.h"
#include "progress.h"

namespace kt::app {
namespace {

constexpr int kNotGiven = std::numeric_limits<int>::min();

struct CalibrateCli {
  std::string session;
  std::string board;
  std::vector<std::string> footage;
  bool intrinsics_only = false;
  std::vector<std::string> fix_intrinsics;
  bool refine_intrinsics = false;
  double quad_decimate = 0.0;    // 0: the library default
  int min_contrast = kNotGiven;  // the library default
  int frame_step = kNotGiven;    // the session's, else 1
  std::string world_frame;
  std::string rolling_shutter = "estimate";
  double fps = 0.0;  // 0: the footage's, else the session's
  std::string out = pipeline::ArtefactLayout::FileName(pipeline::Artefact::kCalibration);
  std::string report;
  int threads = 0;
  bool quiet = false;
};

// "31.2 ± 0.4 µs per row (estimated)", "0 (global shutter: …)", "30 µs per row (given)".
std::string LineDelayText(const calib::CameraCalibrationReport& cam) {
  using Source = calib::CameraCalibrationReport::LineDelaySource;
  switch (cam.line_delay_source) {
    case Source::kEstimated:
      return Fixed(1e6 * cam.line_delay_s, 2) + " ± " + Fixed(1e6 * cam.line_delay_sd_s, 2) +
             " µs per row (estimated)";
    case Source::kGiven:
      return Fixed(1e6 * cam.line_delay_s, 2) + " µs per row (given" +
             (cam.line_delay_note.empty() ? "" : "; " + cam.line_delay_note) + ")";
    case Source::kNotSignificant:
    case Source::kNotEstimated:
      break;
  }
  return "0 (" + cam.line_delay_note + ")";
}

int RunCalibrate(const CalibrateCli& c) {
  const bool by_session = !c.session.empty();
  if (by_session == (!c.board.empty() || !c.footage.empty())) {
    throw Error::Usage("calibrate: give either --session, or --board with --footage");
  }
  if (!by_session && (c.board.empty() || c.footage.empty())) {
    throw Error::Usage("calibrate: --board and --footage go together");
  }
  if (c.threads < 0) throw Error::Usage("calibrate: --threads must be ≥ 0");

  calib::CalibrateFootageOptions o;
  o.intrinsics_only = c.intrinsics_only;
  o.threads = c.threads;
  if (!c.world_frame.empty()) o.world_frame = calib::ParseWorldFrame(c.world_frame);
  if (!c.fix_intrinsics.empty()) o.fixed_intrinsics = ReadCameraIntrinsics(c.fix_intrinsics);
  o.extrinsics.refine_intrinsics = c.refine_intrinsics;
  if (c.quad_decimate != 0.0) {
    if (!(c.quad_decimate >= 1.0 && c.quad_decimate <= 8.0)) {
      throw Error::Usage("calibrate: --quad-decimate must be in [1, 8]");
    }
    o.detection.apriltag.quad_decimate = c.quad_decimate;
  }
  if (c.frame_step != kNotGiven) {
    if (c.frame_step < 1) throw Error::Usage("calibrate: --frame-step must be ≥ 1");
    o.frame_step = c.frame_step;
  }
  if (c.rolling_shutter != "estimate" && c.rolling_shutter != "off") {
    throw Error::Usage("calibrate: --rolling-shutter must be estimate or off");
  }
  o.rolling_shutter = c.rolling_shutter == "off"
                          ? calib::CalibrateFootageOptions::RollingShutter::kOff
                          : calib::CalibrateFootageOptions::RollingShutter::kEstimate;
  if (c.fps > 0.0) o.frame_rate_hz = c.fps;
  if (o.fixed_intrinsics) o.line_delays_s = calib::LineDelaysOf(*o.fixed_intrinsics);
  if (c.min_contrast != kNotGiven) {
    if (c.min_contrast < 0 || c.min_contrast > 255)
      throw Error::Usage("calibrate: --min-contrast must be in [0, 255]");
    o.detection.apriltag.min_white_black_diff = c.min_contrast;
  }
  const Session session = by_session ? ReadSessionToml(c.session) : Session();
  std::vector<NamedPath> inputs = pipeline::SessionInputFiles(session);
  inputs.push_back({"--board", c.board});
  for (const std::string& f : c.fix_intrinsics) inputs.push_back({"--fix-intrinsics", f});
  for (const std::string& f : c.footage) inputs.push_back({"--footage", f});
  CheckOutputsDistinct(inputs, {{"--out", c.out}, {"--report", c.report}});

  Progress progress("calibrate: detecting the board", c.quiet);
  o.progress = [&progress](long done, long total) { progress.Update(done, total); };
  const calib::FootageCalibrationResult r =
      by_session ? calib::CalibrateSession(session, o)
                 : calib::CalibrateFootage(calib::ReadBoardToml(c.board),
                                           calib::FootageNamedAfterPaths(c.footage), o);
  progress.Finish();

  CalibrationMetadata meta;
  meta.error_px = r.rms_px;
  meta.adjusted = r.extrinsics.has_value();
  WriteCalibrationToml(c.out, r.rig, LengthUnit::kMetre, &meta);
  if (!c.report.empty()) calib::WriteCalibrationReport(c.report, r);

  if (!c.quiet) {
    for (const calib::CameraCalibrationReport& cam : r.cameras) {
      std::cout << cam.name << ": " << cam.views << " views (board in " << cam.detections << " of "
                << cam.frames_searched << " frames searched"
                << (cam.frames_searched != cam.frames ? " of " + std::to_string(cam.frames) : "")
                << "), RMS " << Fixed(cam.rms_px, 3) << " px, f " << Fixed(cam.focal_px.x(), 1)
                << " / " << Fixed(cam.focal_px.y(), 1) << " px, c "
                << Fixed(cam.principal_px.x(), 1) << " / " << Fixed(cam.principal_px.y(), 1)
                << " px" << (cam.intrinsics_fixed ? " (intrinsics fixed)" : "") << "\n";
      std::cout << "  line delay " << LineDelayText(cam) << "\n";
    }
    std::cout << "overall RMS " << Fixed(r.rms_px, 3) << " px"
              << (r.extrinsics ? ", world frame " + calib::ToString(r.world_frame) : "") << "\n";
    if (r.verdict.ok) {
      std::cout << "verdict: ok\n";
    } else {
      std::cout << "verdict: NOT OK\n";
      for (const std::string& why : r.verdict.reasons) std::cout << "  - " << why << "\n";
    }
    for (const std::string& w : r.warnings) std::cerr << "calibrate: warning: " << w << "\n";
    std::cerr << "calibrate: detection " << Fixed(r.detection_seconds, 1) << " s, calibration "
              << Fixed(r.calibration_seconds, 1) << " s; wrote " << c.out
              << (c.report.empty() ? "" : " and " + c.report) << "\n";
  }
  return 0;
}

}  // namespace

void RegisterCalibrate(CLI::App& app, Runner* runner) {
  auto o = std::make_shared<CalibrateCli>();
  CLI::App* cmd = app.add_subcommand(
      "calibrate", "Calibrate cameras (intrinsics, extrinsics) from calibration-board footage");
  cmd->add_option("--session", o->session,
                  "session.toml or its folder (board, calibration footage and world frame from it)")
      ->transform(SessionFile());
  cmd->add_option("--board", o->board, "board description (board.toml)");
  cmd->add_option("--footage", o->footage,
                  "one video file or image folder per camera, in rig order (cameras are named "
                  "after the file stems or folder names)");
  cmd->add_flag("--intrinsics-only", o->intrinsics_only,
                "calibrate intrinsics only (cameras keep identity poses)");
  cmd->add_option("--fix-intrinsics", o->fix_intrinsics,
                  "calibration files whose intrinsics are used as they are, cameras by name: "
                  "calibration TOML, caliscope camera_array.toml/config.toml, or OpenCV YAML "
                  "(one camera per file)");
  cmd->add_flag("--refine-intrinsics", o->refine_intrinsics,
                "refine every camera's intrinsics jointly with the poses in the multi-camera "
                "bundle adjustment (default: held at the per-camera calibration)");
  cmd->add_option(
      "--quad-decimate", o->quad_decimate,
      "AprilGrid detection: libapriltag's quad decimation (default 1; 2 detects about "
      "2.7× faster but finds fewer and less accurate corners on small or oblique tags)");
  cmd->add_option("--frame-step", o->frame_step,
                  "search every Nth calibration frame for the board (and the world frame's "
                  "board:N); e.g. 12 for 5 views per second of 60 fps footage (default: the "
                  "session's [calibration] frame_step, else 1)");
  cmd->add_option(
      "--min-contrast", o->min_contrast,
      "AprilGrid detection: smallest black-white difference (grey levels, 0-255) libapriltag "
      "segments (default 20; lower it only for very dark or washed-out footage, at up to 7x the "
      "detection time on a textured background)");
  cmd->add_option("--world-frame", o->world_frame,
                  "board:N (board on the floor in calibration frame N, Y up) or camera:K "
                  "(default: the session's, else camera:0)");
  cmd->add_option("--rolling-shutter", o->rolling_shutter,
                  "estimate (default): estimate each camera's rolling-shutter line delay from the "
                  "moving board (the frame after each searched one is searched too) and calibrate "
                  "from corners moved to their frame's time; off: take every camera as global "
                  "shutter (line delays given in the session's calibration file or "
                  "--fix-intrinsics are still used)");
  cmd->add_option("--fps", o->fps,
                  "frame rate (Hz) of image-folder footage, for the rolling shutter (default: the "
                  "session's fps; videos give their own)")
      ->check(NumberWithin(1e-3, 1e4));
  cmd->add_option("--out", o->out, "calibration TOML to write (anipose format, metres)");
  cmd->add_option("--report", o->report, "JSON report to write");
  AddThreadsOption(cmd, &o->threads);
  AddQuietFlag(cmd, &o->quiet, "no progress or summary output");
  cmd->callback([o, runner] { *runner = [o] { return RunCalibrate(*o); }; });
}

}  // namespace kt::app
