// kinetrace reconstruct (--session SESSION.toml [--calibration C.toml] |
//   --calibration C.toml --footage F0 F1 ... --markers MAP.toml [--fps F] |
//   --observations TABLE.csv --pixels opencv|corner|one-based (--session S | --calibration C.toml
//   --fps F [--markers MAP.toml]))
//   [--out landmarks.c3d] [--residuals FILE.csv] [--report FILE.json] [--unit mm|m]
//   [--max-reprojection-px PX] [--track-tags] [--threads N] [--quiet]
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "commands.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/session.h"
#include "kinetrace/pipeline/artefacts.h"
#include "kinetrace/pipeline/footage_session.h"
#include "kinetrace/pipeline/session_check.h"
#include "kinetrace/pipeline/stages.h"
#include "options.h"
#include "progress.h"

namespace kt::app {
namespace {

namespace fs = std::filesystem;

struct ReconstructCli {
  std::string session;
  std::string calibration;
  std::vector<std::string> footage;
  std::string markers;
  std::string observations;
  std::string pixels;
  double fps = 0.0;
  std::string out = "landmarks.c3d";
  std::string residuals;
  std::string report;
  std::string unit = "mm";
  double max_reprojection_px = -1.0;
  bool track_tags = false;
  bool full_frame = false;
  int threads = 0;
  bool quiet = false;
};

// The session to reconstruct: the given file, or one assembled from the calibration (camera
// names, in rig order), the footage (one per camera, same order) and the marker map.
Session BuildSession(const ReconstructCli& c, const Rig& rig) {
  if (!c.session.empty()) {
    if (!c.footage.empty() || !c.markers.empty()) {
      throw Error::Usage("reconstruct: give either --session or --footage/--markers, not both");
    }
    return ReadSessionToml(c.session);
  }
  if (c.footage.empty() || c.markers.empty()) {
    throw Error::Usage(
        "reconstruct: give --session SESSION.toml, or --calibration, --footage (one per camera) "
        "and --markers MAP.toml");
  }
  return pipeline::SessionFromFootage(rig, c.calibration, c.footage, c.markers, c.fps);
}

std::string DefaultResidualsPath(const std::string& out) {
  const fs::path p(out);
  return (p.parent_path() / (p.stem().string() + "_residuals.csv")).string();
}

// What both input modes write: the artefact layout and the stage options of the shared flags,
// with the outputs checked against `inputs` and their folders created before the (long) run, so
// that a typo fails at once.
struct Outputs {
  pipeline::ArtefactLayout layout;
  pipeline::ReconstructStageOptions options;
  std::string residuals;
};

Outputs PrepareOutputs(const ReconstructCli& c, const std::string& calibration,
                       std::vector<NamedPath> inputs) {
  Outputs out;
  if (!ParseLengthUnit(c.unit, &out.options.unit)) {
    throw Error::Usage("reconstruct: --unit must be m or mm");
  }
  out.residuals = c.residuals.empty() ? DefaultResidualsPath(c.out) : c.residuals;
  inputs.push_back({"--calibration", calibration});
  CheckOutputsDistinct(inputs,
                       {{"--out", c.out}, {"--residuals", out.residuals}, {"--report", c.report}});
  CreateParentFolders({c.out, out.residuals, c.report});
  out.layout.Set(pipeline::Artefact::kCalibration, calibration);
  out.layout.Set(pipeline::Artefact::kLandmarksRaw, c.out);
  out.layout.Set(pipeline::Artefact::kResiduals, out.residuals);
  out.layout.Set(pipeline::Artefact::kReconstructReport, c.report);
  if (c.max_reprojection_px > 0.0) {
    out.options.reconstruct.triangulation.outlier_threshold_px = c.max_reprojection_px;
  }
  return out;
}

// Prints the summary; 1 when no landmark was triangulated.
int Finish(const ReconstructCli& c, const std::string& residuals,
           const pipeline::ReconstructStageResult& r) {
  const reconstruct::ReconstructionSummary& s = r.summary;
  if (!c.quiet) {
    std::cerr << "reconstruct: " << s.frames << " frames, " << s.landmarks << " landmarks, "
              << 100.0 * s.valid_fraction << " % triangulated, median reprojection RMS "
              << s.median_rms_px << " px, " << s.dropped_observations
              << " observations dropped as outliers; detection " << s.seconds_detect
              << " s, triangulation " << s.seconds_triangulate << " s\n";
    for (const std::string& w : s.warnings) std::cerr << "reconstruct: warning: " << w << "\n";
    std::cerr << "reconstruct: wrote " << c.out << " and " << residuals << "\n";
  }
  if (s.valid_fraction == 0.0) {
    std::cerr << "reconstruct: no landmark was seen by two cameras\n";
    return 1;
  }
  return 0;
}

// --observations: another detector's 2-D observations instead of footage.
int RunFromObservations(const ReconstructCli& c) {
  if (!c.footage.empty()) {
    throw Error::Usage("reconstruct: give either --observations or --footage, not both");
  }
  if (c.track_tags || c.full_frame) {
    throw Error::Usage(
        "reconstruct: --track-tags and --full-frame are for footage, not for "
        "--observations");
  }
  const auto pixels = reconstruct::PixelConventionFromString(c.pixels);
  if (!pixels) {
    throw Error::Usage(
        "reconstruct: --observations needs --pixels: opencv (pixel (0,0) is the centre of the "
        "top-left pixel), corner (its top-left corner) or one-based (its centre is (1,1))");
  }
  pipeline::ObservationsInput input;
  input.table = c.observations;
  input.pixels = *pixels;
  input.fps = c.fps;
  std::string calibration = c.calibration;
  std::vector<NamedPath> inputs = {{"--observations", c.observations}};
  if (!c.session.empty()) {
    const Session session = ReadSessionToml(c.session);
    inputs.push_back({"--session", c.session});
    if (calibration.empty()) calibration = session.calibration_file;
    if (!(input.fps > 0.0)) input.fps = session.fps;
    if (!session.tags.empty()) {
      pipeline::CheckMarkerMap(session);
      input.markers = reconstruct::MarkerMap::FromSession(session);
    }
  } else if (!c.markers.empty()) {
    const Session map = ReadMarkerMapToml(c.markers);
    pipeline::CheckMarkerMap(map);
    input.markers = reconstruct::MarkerMap::FromSession(map);
    inputs.push_back({"--markers", c.markers});
  }
  if (calibration.empty()) throw Error::Usage("reconstruct: --calibration is required");
  if (!(input.fps > 0.0)) {
    throw Error::Usage("reconstruct: an observation table has no frame rate: give --fps");
  }
  const Outputs o = PrepareOutputs(c, calibration, inputs);
  return Finish(c, o.residuals, pipeline::ReconstructObservationsStage(input, o.layout, o.options));
}

int RunReconstruct(const ReconstructCli& c) {
  if (!c.observations.empty()) return RunFromObservations(c);
  if (!c.pixels.empty()) {
    throw Error::Usage("reconstruct: --pixels is the convention of an --observations table");
  }
  std::string calibration = c.calibration;
  Session session;
  Rig rig;
  if (!c.session.empty()) {
    session = BuildSession(c, rig);
    if (calibration.empty()) calibration = session.calibration_file;
    if (calibration.empty()) {
      throw Error::Usage("reconstruct: '" + c.session +
                         "' names no calibration file ([calibration] file): give --calibration");
    }
    rig = ReadCalibrationToml(calibration);
  } else {
    if (calibration.empty()) throw Error::Usage("reconstruct: --calibration is required");
    rig = ReadCalibrationToml(calibration);
    session = BuildSession(c, rig);
  }
  if (session.tags.empty()) {
    throw Error::Usage("reconstruct: the marker map lists no tag ([markers] tags)");
  }
  std::vector<NamedPath> inputs = pipeline::SessionInputFiles(session);
  inputs.push_back({"--markers", c.markers});
  Outputs o = PrepareOutputs(c, calibration, inputs);
  pipeline::ReconstructStageOptions& options = o.options;
  options.reconstruct.threads = c.threads;
  options.reconstruct.track_tags =
      !c.full_frame && (c.track_tags || session.reconstruct_track_tags);
  options.reconstruct.fit_tag_bend = session.reconstruct_bent_tags;
  Progress progress("reconstruct", c.quiet);
  options.reconstruct.progress = [&progress](long done, long total) {
    progress.Update(done, total);
  };
  const pipeline::ReconstructStageResult r = pipeline::ReconstructStage(session, o.layout, options);
  progress.Finish();
  return Finish(c, o.residuals, r);
}

}  // namespace

void RegisterReconstruct(CLI::App& app, Runner* runner) {
  auto o = std::make_shared<ReconstructCli>();
  CLI::App* cmd = app.add_subcommand(
      "reconstruct",
      "Detect the AprilTag markers in every camera's footage and triangulate the landmarks "
      "(C3D with residuals and camera masks, plus the per-observation residual table)");
  cmd->add_option("--session", o->session,
                  "session file or its folder (cameras, footage, marker map)")
      ->transform(SessionFile());
  cmd->add_option("--calibration", o->calibration,
                  "calibration TOML (default: the session's [calibration] file)");
  cmd->add_option("--footage", o->footage,
                  "trial footage, one video or image folder per camera in calibration order");
  cmd->add_option("--markers", o->markers, "marker map TOML ([markers] table as in a session)");
  cmd->add_option("--observations", o->observations,
                  "2-D observations of another detector instead of footage: a CSV table "
                  "frame,camera,tag,corner,u,v or frame,camera,landmark,u,v (README)");
  cmd->add_option("--pixels", o->pixels,
                  "pixel convention of the --observations table: opencv (pixel (0,0) is the "
                  "centre of the top-left pixel), corner (its top-left corner), one-based")
      ->check(CLI::IsMember({"opencv", "corner", "one-based"}));
  cmd->add_option("--fps", o->fps, "frame rate (Hz; default: the first video's, or the session's)")
      ->check(NumberWithin(0.001, 100000.0));
  cmd->add_option("--out", o->out, "landmarks C3D (default landmarks.c3d)");
  cmd->add_option("--residuals", o->residuals,
                  "observation/residual table CSV (default <out>_residuals.csv)");
  cmd->add_option("--report", o->report, "summary JSON");
  cmd->add_option("--unit", o->unit, "length unit of the C3D (mm or m)")
      ->check(CLI::IsMember({"mm", "m"}));
  cmd->add_option("--max-reprojection-px", o->max_reprojection_px,
                  "drop a camera's observation above this reprojection error (px)")
      ->check(PositiveNumber());
  cmd->add_flag("--track-tags", o->track_tags,
                "track tags from frame to frame (the default, unless the session's [reconstruct] "
                "track_tags = false; about 10x faster, 98-100 % of the full-frame detections)");
  cmd->add_flag("--full-frame", o->full_frame,
                "detect the tags on the full frame of every frame instead of tracking them");
  AddThreadsOption(cmd, &o->threads);
  AddQuietFlag(cmd, &o->quiet, "print nothing on success");
  cmd->callback([o, runner] { *runner = [o] { return RunReconstruct(*o); }; });
}

}  // namespace kt::app
