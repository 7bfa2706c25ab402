// kinetrace demo [--out DIR] [--cameras N] [--resolution WxH] [--seconds S] [--seed K]
//   [--realism P] [--soft-tissue S] [--tag-bend-radius M] [--flat-tag-fit] [--fault SPEC ...]
//   [--threads N] [--full-frame] [--quiet]
//
// The embedded demo: renders a short synthetic walking trial with calibration footage
// (kinetrace synth), runs the whole pipeline on it as if it were recorded footage (kinetrace run,
// calibrating from the footage) and scores every stage against the exact ground truth.
#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <map>
#include <memory>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>
#include "kinetrace/core/json.h"

#include "commands.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/io/csv_table.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/marker_file.h"
#include "kinetrace/core/io/mot.h"
#include "kinetrace/core/rotation.h"
#include "kinetrace/core/session.h"
#include "kinetrace/pipeline/run.h"
#include "kinetrace/skeleton/builtin_model.h"
#include "kinetrace/synthetic/faults.h"
#include "kinetrace/synthetic/realism.h"
#include "kinetrace/synthetic/score.h"
#include "kinetrace/synthetic/session_writer.h"
#include "options.h"
#include "progress.h"

namespace kt::app {
namespace {

namespace fs = std::filesystem;

struct DemoCli {
  std::string out = "kinetrace-demo";
  int cameras = 4;
  std::string resolution = "1280x720";
  double seconds = 2.5;
  std::uint64_t seed = 1;
  std::vector<std::string> faults;
  int threads = 0;
  bool full_frame = false;
  bool quiet = false;
  std::string realism = "lab";
  double soft_tissue = 0.0;
  double tag_bend_radius_m = 0.0;
  bool flat_tag_fit = false;
};

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The synthetic-session options of the demo (synthetic::DemoLabOptions with the faults and
// threads). Throws kt::Error (usage) on a bad --resolution.
synthetic::SynthOptions DemoSynthOptions(const DemoCli& c) {
  int w = 0, h = 0;
  char x = 0;
  if (std::sscanf(c.resolution.c_str(), "%d%c%d", &w, &x, &h) != 3 || (x != 'x' && x != 'X') ||
      w < 320 || h < 240 || w > 8192 || h > 8192) {
    throw Error::Usage("--resolution must be WIDTHxHEIGHT, e.g. 1280x720");
  }
  synthetic::SynthOptions o = synthetic::DemoLabOptions(c.cameras, w, h, c.seconds, c.seed);
  synthetic::ApplyRealism(synthetic::ParseRealism(c.realism), &o);
  o.scene.soft_tissue = c.soft_tissue;
  o.scene.tag_bend_radius_m = c.tag_bend_radius_m;
  for (const std::string& f : c.faults) o.scene.faults.push_back(synthetic::ParseFault(f));
  o.threads = c.threads;
  return o;
}

// Renders the synthetic session into `session_dir` (with a progress bar), switching tag
// tracking off in its session.toml for --full-frame and the bent-tag fit for --flat-tag-fit.
void WriteDemoSession(const DemoCli& c, const skeleton::Model& model, synthetic::SynthOptions o,
                      const std::string& session_dir) {
  {
    Progress progress("demo: rendering", c.quiet);
    o.progress = [&](const std::string&, int done, int total) { progress.Update(done, total); };
    synthetic::WriteSyntheticSession(model, o, session_dir);
    progress.Finish();
  }
  if (c.full_frame || c.flat_tag_fit) {
    const std::string path = (fs::path(session_dir) / "session.toml").string();
    Session s = ReadSessionToml(path);
    if (c.full_frame) s.reconstruct_track_tags = false;
    if (c.flat_tag_fit) s.reconstruct_bent_tags = false;
    WriteSessionToml(s, path);
  }
}

// The pipeline options of the demo: `kinetrace run --recalibrate` on the synthetic session,
// except with the claimed calibration when a calibration fault was injected.
pipeline::RunOptions DemoRunOptions(const DemoCli& c, const synthetic::SynthOptions& o,
                                    const std::string& session_dir, const std::string& run_dir) {
  pipeline::RunOptions ro;
  ro.session = (fs::path(session_dir) / "session.toml").string();
  ro.out_dir = run_dir;
  // Calibrate from the footage, unless a fault was injected into the lab's claimed calibration
  // (then the claimed calibration is what the lab would use, and what the decision stage tests).
  ro.recalibrate = true;
  for (const synthetic::Fault& f : o.scene.faults) {
    using K = synthetic::Fault::Kind;
    if (f.kind == K::kRotate || f.kind == K::kTranslate || f.kind == K::kFocal ||
        f.kind == K::kPrincipalPoint || f.kind == K::kOmitDistortion) {
      ro.recalibrate = false;
    }
  }
  ro.threads = c.threads;
  AttachRunProgress(&ro, c.quiet);
  return ro;
}

// The demo's scores against the ground truth (smoothing and fit NaN where the run stopped
// before smoothing).
synthetic::RunScores ScoreDemo(const skeleton::Model& model, const std::string& session_dir,
                               const pipeline::RunSummary& run) {
  using pipeline::Artefact;
  synthetic::RunOutputFiles files;
  files.calibration = run.layout.Path(Artefact::kCalibration);
  files.landmarks_raw = run.layout.Path(Artefact::kLandmarksRaw);
  if (!run.stopped) {
    files.landmarks_smoothed = run.layout.Path(Artefact::kLandmarksSmoothed);
    files.derivatives = run.layout.Path(Artefact::kDerivatives);
    files.coordinates = run.layout.Path(Artefact::kCoordinates);
  }
  return synthetic::ScoreRun(model, session_dir, files);
}

// Prints the result table (scores, time per stage, real-time factor) to stdout.
void PrintDemoTable(const DemoCli& c, const synthetic::SynthOptions& o,
                    const std::string& session_dir, const std::string& run_dir,
                    const pipeline::RunSummary& run, const synthetic::RunScores& s,
                    double synth_seconds, double calibration_footage_s,
                    std::chrono::steady_clock::time_point t_all) {
  std::ostringstream os;
  os << std::fixed;
  os << "\nkinetrace demo — synthetic session " << session_dir << ", pipeline outputs " << run_dir
     << "\n\n";
  os << "  footage                    realism " << c.realism << ": "
     << synthetic::DescribeImageFormation(o) << "\n";
  os << "  stage                      result against ground truth\n";
  os << "  calibration (from footage) focal " << std::setprecision(3) << s.calibration.focal_pct
     << " %, principal point " << std::setprecision(2) << s.calibration.principal_px
     << " px, rotation " << std::setprecision(3) << s.calibration.rotation_deg << "°, position "
     << std::setprecision(2) << s.calibration.position_mm << " mm (worst camera)\n";
  os << "  landmarks, raw             RMSE " << std::setprecision(2) << 1000.0 * s.raw.rms_m
     << " mm over " << std::setprecision(1) << 100.0 * s.raw.valid_fraction
     << " % of the samples\n";
  os << "  decision stage             " << (run.verdict ? reconstruct::ToString(*run.verdict) : "-")
     << (run.fixed ? " (fixes applied)" : "") << "\n";
  if (run.stopped) {
    os << "  stopped before smoothing:  " << run.stop_reason << "\n";
  } else {
    os << "  landmarks, smoothed        RMSE " << std::setprecision(2) << 1000.0 * s.smoothed.rms_m
       << " mm (" << 1000.0 * s.smoothed_on_raw.rms_m << " mm on the raw samples";
    if (s.bridged.samples > 0) {
      os << ", " << 1000.0 * s.bridged.rms_m << " mm on " << s.bridged.samples << " bridged";
    }
    os << "); velocity " << std::setprecision(1) << 1000.0 * s.derivatives.velocity_rms
       << " mm/s; acceleration " << std::setprecision(2) << s.derivatives.acceleration_rms
       << " m/s²\n";
    os << "  joint angles (IK)          RMSE " << std::setprecision(2) << s.coordinates.rotation_deg
       << "° (worst " << s.coordinates.worst << "), pelvis translation "
       << 1000.0 * s.coordinates.translation_m << " mm\n";
  }
  os << "\n  time per stage\n";
  os << "  " << std::left << std::setw(12) << "synthesize" << std::right << std::setw(8)
     << std::setprecision(1) << synth_seconds << " s\n";
  for (const pipeline::StageRecord& r : run.stages) {
    os << "  " << std::left << std::setw(12) << r.stage << std::right << std::setw(8)
       << std::setprecision(1) << r.seconds << " s\n";
  }
  os << "  " << std::left << std::setw(12) << "total" << std::right << std::setw(8)
     << std::setprecision(1) << SecondsSince(t_all) << " s\n";
  // Real-time factor: footage seconds over processing seconds (synthesis excluded), for the
  // whole session (trial and calibration footage through every stage) and for the trial alone
  // (calibration, done once per session, excluded).
  double processing = 0.0, calibrate_seconds = 0.0;
  for (const pipeline::StageRecord& r : run.stages) {
    processing += r.seconds;
    if (r.stage == "calibrate") calibrate_seconds = r.seconds;
  }
  if (processing > 0.0 && processing > calibrate_seconds) {
    os << "  real-time factor " << std::setprecision(2)
       << (c.seconds + calibration_footage_s) / processing << " (" << std::setprecision(1)
       << c.seconds + calibration_footage_s << " s of footage: the trial and "
       << calibration_footage_s << " s of calibration footage at " << std::setprecision(0)
       << o.calibration_fps << " fps); " << std::setprecision(2)
       << c.seconds / (processing - calibrate_seconds) << " for the trial alone\n";
  }
  os << "\n  report: " << run.layout.Path(pipeline::Artefact::kReport) << "\n";
  std::cout << os.str();
}

// Writes the scores and timings to `root`/demo.json.
void WriteDemoJson(const DemoCli& c, const synthetic::SynthOptions& o, const fs::path& root,
                   const pipeline::RunSummary& run, const synthetic::RunScores& s,
                   double synth_seconds, double calibration_footage_s,
                   std::chrono::steady_clock::time_point t_all) {
  nlohmann::json j;
  j["calibration"] = {{"focal_pct", s.calibration.focal_pct},
                      {"principal_px", s.calibration.principal_px},
                      {"rotation_deg", s.calibration.rotation_deg},
                      {"position_mm", s.calibration.position_mm}};
  auto num = [](double v) { return kt::json::Number(v); };
  j["landmark_rmse_raw_mm"] = num(1000.0 * s.raw.rms_m);
  j["landmark_valid_fraction"] = s.raw.valid_fraction;
  j["landmark_rmse_smoothed_mm"] = num(1000.0 * s.smoothed.rms_m);
  j["landmark_rmse_smoothed_on_raw_mm"] = num(1000.0 * s.smoothed_on_raw.rms_m);
  j["landmark_rmse_bridged_mm"] = num(1000.0 * s.bridged.rms_m);
  j["bridged_samples"] = s.bridged.samples;
  j["velocity_rmse_m_s"] = num(s.derivatives.velocity_rms);
  j["acceleration_rmse_m_s2"] = num(s.derivatives.acceleration_rms);
  j["joint_angle_rmse_deg"] = num(s.coordinates.rotation_deg);
  j["pelvis_translation_rmse_m"] = num(s.coordinates.translation_m);
  j["realism"] = c.realism;
  j["soft_tissue"] = c.soft_tissue;
  j["tag_bend_radius_m"] = c.tag_bend_radius_m;
  j["flat_tag_fit"] = c.flat_tag_fit;
  j["image_formation"] = synthetic::DescribeImageFormation(o);
  j["verdict"] = run.verdict ? reconstruct::ToString(*run.verdict) : "";
  j["fixed"] = run.fixed;
  j["stopped"] = run.stopped;
  nlohmann::json stages = nlohmann::json::object();
  stages["synthesize"] = synth_seconds;
  for (const pipeline::StageRecord& r : run.stages) stages[r.stage] = r.seconds;
  j["seconds"] = stages;
  j["footage_seconds"] = {{"trial", c.seconds},
                          {"calibration", calibration_footage_s},
                          {"calibration_fps", o.calibration_fps}};
  j["total_seconds"] = SecondsSince(t_all);
  WriteFileAtomically((root / "demo.json").string(), kt::json::ToText(j));
}

int RunDemo(const DemoCli& c) {
  const auto t_all = std::chrono::steady_clock::now();
  const fs::path root(c.out);
  const std::string session_dir = (root / "session").string();
  const std::string run_dir = (root / "run").string();
  // 1. The synthetic session: a lab of 2 × 2 m with the subject walking in place (treadmill).
  const synthetic::SynthOptions o = DemoSynthOptions(c);
  if (!c.quiet) {
    std::cerr << "demo: synthetic " << c.cameras << "-camera walking trial (" << c.resolution
              << ", " << c.seconds << " s at " << o.scene.fps << " fps, realism " << c.realism
              << ") with calibration footage → " << session_dir << "\n";
  }
  skeleton::BuiltinModelOptions mo;
  mo.tag_size_m = 0.08;
  const skeleton::Model model = skeleton::BuiltinLowerBodyModel(mo);
  const auto t_synth = std::chrono::steady_clock::now();
  WriteDemoSession(c, model, o, session_dir);
  const double synth_seconds = SecondsSince(t_synth);

  // 2. The pipeline, exactly as `kinetrace run --recalibrate` runs it on recorded footage.
  const pipeline::RunOptions ro = DemoRunOptions(c, o, session_dir, run_dir);
  const pipeline::RunSummary run = pipeline::RunPipeline(ro);

  // 3. Scores against the ground truth, printed and written to demo.json.
  const synthetic::RunScores s = ScoreDemo(model, session_dir, run);
  const double calibration_footage_s = ro.recalibrate ? o.calibration_seconds : 0.0;
  PrintDemoTable(c, o, session_dir, run_dir, run, s, synth_seconds, calibration_footage_s, t_all);
  WriteDemoJson(c, o, root, run, s, synth_seconds, calibration_footage_s, t_all);
  return 0;
}

}  // namespace

void RegisterDemo(CLI::App& app, Runner* runner) {
  auto o = std::make_shared<DemoCli>();
  CLI::App* cmd = app.add_subcommand(
      "demo",
      "Render a synthetic 4-camera walking trial with calibration footage, run the whole "
      "pipeline on it and score every stage against the ground truth");
  cmd->add_option("--out", o->out, "output folder (default kinetrace-demo)");
  cmd->add_option("--cameras", o->cameras, "number of cameras (2-16)")->check(CLI::Range(2, 16));
  cmd->add_option("--resolution", o->resolution, "image size WIDTHxHEIGHT (default 1280x720)");
  cmd->add_option("--seconds", o->seconds, "trial duration (s)")->check(NumberWithin(0.5, 60.0));
  cmd->add_option("--seed", o->seed, "random seed");
  cmd->add_option("--realism", o->realism,
                  "image formation of the footage: lab (default: global shutter, 2 ms exposure, "
                  "H.264 8 Mbit/s), webcam, phone or ideal (see synth --realism)")
      ->check(CLI::IsMember({"ideal", "lab", "webcam", "phone"}));
  cmd->add_option("--soft-tissue", o->soft_tissue,
                  "tags moving against their bones (0 = rigid, 1 = typical walking; see synth "
                  "--soft-tissue); the scores stay against the bone-fixed truth")
      ->check(NumberWithin(0.0, 5.0));
  cmd->add_option("--tag-bend-radius", o->tag_bend_radius_m,
                  "tags bent round limbs of this radius (m; 0 = flat; see synth "
                  "--tag-bend-radius); the session then fits each tag's bend")
      ->check(NumberWithin(0.0, 10.0));
  cmd->add_flag("--flat-tag-fit", o->flat_tag_fit,
                "fit every tag as flat even when bent ([reconstruct] bent_tags = false), to "
                "compare");
  cmd->add_option("--fault", o->faults, "inject a fault as in `kinetrace synth --fault`");
  AddThreadsOption(cmd, &o->threads);
  cmd->add_flag("--full-frame", o->full_frame,
                "detect tags on the full frame of every frame ([reconstruct] track_tags = false; "
                "about 8x slower than the default tracker)");
  AddQuietFlag(cmd, &o->quiet, "print only the result table");
  cmd->callback([o, runner] { *runner = [o] { return RunDemo(*o); }; });
}

}  // namespace kt::app
