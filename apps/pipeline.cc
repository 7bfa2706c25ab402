#include "pipeline.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/io/csv_table.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/marker_file.h"
#include "kinetrace/core/io/trc.h"
#include "kinetrace/core/session.h"
#include "kinetrace/reconstruct/reconstruction.h"
#include "kinetrace/skeleton/builtin_model.h"
#include "kinetrace/skeleton/inverse_kinematics.h"
#include "kinetrace/skeleton/model_io.h"
#include "kinetrace/smoothing/trajectory_smoothing.h"
#include "pipeline_stages.h"
#include "progress.h"

namespace kt::app {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr const char* kStageNames[kNumStages] = {"calibrate", "reconstruct", "diagnose",
                                                 "smooth",    "fit",         "report"};

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

double Finite(double v) { return std::isfinite(v) ? v : 0.0; }

// The run state kept in run.json between stages (and runs, for --from).
struct RunContext {
  RunOptions options;
  Session session;
  std::string dir;
  json state;  // run.json
  RunSummary summary;

  std::string Path(const std::string& artefact) const {
    return (fs::path(dir) / artefact).string();
  }
  void RequireArtefact(const std::string& artefact, Stage producer) const {
    if (!fs::exists(Path(artefact))) {
      throw Error::BadInput(Path(artefact), std::string("missing: run the '") +
                                                StageName(producer) +
                                                "' stage first (or start earlier with --from)");
    }
  }
  void SaveState() const { WriteFileAtomically(Path("run.json"), state.dump(2) + "\n"); }
  void Say(const std::string& line) const {
    if (!options.quiet) std::cerr << "run: " << line << "\n";
  }
};

// ---------------------------------------------------------------------------------------------
// calibrate

void RunCalibrate(RunContext& c, StageRecord* record) {
  const Session& s = c.session;
  const bool have_footage = !s.board_file.empty() && std::all_of(s.cameras.begin(), s.cameras.end(),
                                                                 [](const SessionCamera& cam) {
                                                                   return !cam.calibration.empty();
                                                                 });
  if (!s.calibration_file.empty() && !c.options.recalibrate) {
    Rig rig = ReadCalibrationToml(s.calibration_file);
    for (const SessionCamera& cam : s.cameras) {
      bool found = false;
      for (std::size_t i = 0; i < rig.size(); ++i)
        found = found || rig.camera(i).name() == cam.name;
      if (!found) {
        throw Error::BadInput(s.calibration_file,
                              "has no camera named '" + cam.name + "' (named in " + s.path + ")");
      }
    }
    WriteCalibrationToml(c.Path("calibration.toml"), rig);
    record->summary = "used the given calibration " + s.calibration_file + " (" +
                      std::to_string(rig.size()) + " cameras)";
    c.state["calibration_source"] = s.calibration_file;
    return;
  }
  if (!have_footage) {
    throw Error::BadInput(s.path,
                          "no calibration: give [calibration] file, or a board and calibration "
                          "footage for every camera");
  }
  const CalibrationStageResult r =
      CalibrateFromSessionFootage(c.session, c.options.threads, c.options.quiet,
                                  c.Path("calibration.toml"), c.Path("calibration_report.json"));
  record->summary = r.summary;
  c.state["calibration_source"] = "footage";
  c.state["calibration_ok"] = r.ok;
}

// ---------------------------------------------------------------------------------------------
// reconstruct

void RunReconstruct(RunContext& c, StageRecord* record) {
  c.RequireArtefact("calibration.toml", Stage::kCalibrate);
  const Rig rig = ReadCalibrationToml(c.Path("calibration.toml"));
  if (c.session.tags.empty()) {
    throw Error::BadInput(c.session.path, "the marker map lists no tag ([markers] tags)");
  }
  reconstruct::ReconstructOptions options;
  options.threads = c.options.threads;
  options.track_tags = c.session.reconstruct_track_tags;
  Progress progress("reconstruct", c.options.quiet);
  options.progress = [&progress](long done, long total) { progress.Update(done, total); };
  const reconstruct::ReconstructionResult r =
      reconstruct::ReconstructSession(c.session, rig, options);
  progress.Finish();
  C3dWriteOptions c3d;
  c3d.unit = LengthUnit::kMillimetre;
  WriteC3d(c.Path("landmarks_raw.c3d"), r.landmarks, c3d);
  reconstruct::WriteObservationTable(c.Path("residuals.csv"), r, rig);
  const reconstruct::ReconstructionSummary& s = r.summary;
  json j;
  j["frames"] = s.frames;
  j["landmarks"] = s.landmarks;
  j["detections_per_camera"] = s.detections_per_camera;
  j["valid_fraction"] = s.valid_fraction;
  j["median_rms_px"] = s.median_rms_px;
  j["dropped_observations"] = s.dropped_observations;
  j["retime_dropped_detections"] = s.retime_dropped_detections;
  j["seconds_detect"] = s.seconds_detect;
  j["seconds_triangulate"] = s.seconds_triangulate;
  WriteFileAtomically(c.Path("reconstruct.json"), j.dump(2) + "\n");
  std::ostringstream os;
  os << s.frames << " frames, " << s.landmarks << " landmarks, " << std::fixed
     << std::setprecision(1) << 100.0 * s.valid_fraction << " % triangulated, median RMS "
     << std::setprecision(3) << s.median_rms_px << " px";
  record->summary = os.str();
  c.summary.footage_seconds = s.frames / c.session.fps;
  c.state["footage_seconds"] = c.summary.footage_seconds;
  if (s.valid_fraction == 0.0) {
    throw Error::BadInput(c.session.path, "reconstruct: no landmark was seen by two cameras");
  }
}

// ---------------------------------------------------------------------------------------------
// diagnose

void RunDiagnose(RunContext& c, StageRecord* record) {
  c.RequireArtefact("landmarks_raw.c3d", Stage::kReconstruct);
  c.RequireArtefact("residuals.csv", Stage::kReconstruct);
  const bool fix = c.session.diagnose_fix;
  const DiagnoseStageResult r = DiagnoseArtefacts(
      c.session, c.Path("calibration.toml"), c.Path("landmarks_raw.c3d"), c.Path("residuals.csv"),
      fix, c.options.threads, c.Path("diagnosis.json"), c.Path("landmarks_fixed.c3d"),
      c.Path("residuals_fixed.csv"), c.Path("calibration_fixed.toml"));
  c.summary.verdict = r.verdict;
  c.summary.fixed = r.fixed;
  c.state["verdict"] = r.verdict;
  c.state["verdict_after_fix"] = r.verdict_after_fix;
  c.state["fixed"] = r.fixed;
  c.state["fixes"] = r.fixes;
  c.state["reasons"] = r.reasons;
  c.state["fixed_resolved"] = r.fixed && r.verdict_after_fix == "random";
  c.state["landmarks_for_smoothing"] = r.fixed ? "landmarks_fixed.c3d" : "landmarks_raw.c3d";
  record->summary = r.summary;
}

// ---------------------------------------------------------------------------------------------
// smooth

smoothing::SeriesSmoothingOptions SmoothingOptions(const Session& s) {
  smoothing::SeriesSmoothingOptions o;
  static const std::map<std::string, smoothing::Method> kMethods = {
      {"spline", smoothing::Method::kSpline},
      {"butterworth", smoothing::Method::kButterworth},
      {"fft", smoothing::Method::kIdealLowPass},
      {"wiener", smoothing::Method::kWiener},
      {"polynomial", smoothing::Method::kPolynomial}};
  static const std::map<std::string, smoothing::SplineMode> kModes = {
      {"gcv", smoothing::SplineMode::kGcv},
      {"p", smoothing::SplineMode::kGivenP},
      {"variance", smoothing::SplineMode::kGivenVariance},
      {"dof", smoothing::SplineMode::kGivenDof},
      {"cutoff", smoothing::SplineMode::kGivenCutoff}};
  o.method = kMethods.at(s.smoothing_method);
  o.spline.m = s.smoothing_m;
  o.spline.mode = kModes.at(s.smoothing_mode);
  if (s.smoothing_value) {
    o.spline.value = *s.smoothing_value;
    if (o.method != smoothing::Method::kSpline) o.cutoff_hz = *s.smoothing_value;
  }
  o.joint = s.smoothing_joint;
  o.max_gap_s = s.smoothing_max_gap_s;
  o.min_bridge_run = s.smoothing_min_bridge_run;
  o.derivatives = 2;
  return o;
}

// Per landmark noise σ (m) from diagnosis.json (`landmarks[].noise_sigma_m`); NaN if absent.
std::map<std::string, double> NoiseSigmas(const std::string& diagnosis_path) {
  std::map<std::string, double> out;
  if (!fs::exists(diagnosis_path)) return out;
  json j;
  try {
    j = json::parse(ReadFileToString(diagnosis_path));
  } catch (const json::exception& e) {
    throw Error::BadInput(diagnosis_path, std::string("not valid JSON: ") + e.what());
  }
  if (!j.contains("landmarks") || !j["landmarks"].is_array()) return out;
  for (const json& l : j["landmarks"]) {
    if (l.contains("name") && l.contains("noise_sigma_m") && l["noise_sigma_m"].is_number()) {
      out[l["name"].get<std::string>()] = l["noise_sigma_m"].get<double>();
    }
  }
  return out;
}

void RunSmooth(RunContext& c, StageRecord* record) {
  const std::string input = c.state.value("landmarks_for_smoothing", "landmarks_raw.c3d");
  c.RequireArtefact(input, input == "landmarks_raw.c3d" ? Stage::kReconstruct : Stage::kDiagnose);
  const MarkerTrajectories data = ReadMarkerFile(c.Path(input)).data;
  smoothing::SeriesSmoothingOptions base = SmoothingOptions(c.session);
  std::map<std::string, double> sigma;
  const bool variance_from_diagnosis = base.method == smoothing::Method::kSpline &&
                                       base.spline.mode == smoothing::SplineMode::kGivenVariance &&
                                       !c.session.smoothing_value;
  if (variance_from_diagnosis) {
    sigma = NoiseSigmas(c.Path("diagnosis.json"));
    if (sigma.empty()) {
      throw Error::BadInput(c.Path("diagnosis.json"),
                            "smoothing mode 'variance' without a value needs the noise σ per "
                            "landmark from the diagnose stage");
    }
  }
  const std::size_t nf = data.num_frames(), nm = data.num_markers();
  MarkerTrajectories pos(nf, data.marker_names(), data.time_base());
  std::vector<MarkerTrajectories> deriv(2, pos);
  Eigen::VectorXd t(static_cast<Eigen::Index>(nf));
  for (std::size_t f = 0; f < nf; ++f) t[static_cast<Eigen::Index>(f)] = data.time_base().time_s(f);
  json per_marker = json::object();
  int smoothed_markers = 0;
  std::vector<double> cutoffs;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (std::size_t m = 0; m < nm; ++m) {
    const std::string& name = data.marker_names()[m];
    Eigen::MatrixXd y(static_cast<Eigen::Index>(nf), 3);
    std::size_t valid = 0;
    for (std::size_t f = 0; f < nf; ++f) {
      const auto i = static_cast<Eigen::Index>(f);
      if (data.valid(f, m)) {
        y.row(i) = data.position(f, m).transpose();
        ++valid;
      } else {
        y.row(i).setConstant(nan);
      }
    }
    json jm;
    if (valid < 2u * static_cast<std::size_t>(base.spline.m) + 2) {
      jm["note"] = "too few samples (" + std::to_string(valid) + ")";
      per_marker[name] = jm;
      continue;
    }
    smoothing::SeriesSmoothingOptions o = base;
    if (variance_from_diagnosis) {
      const auto it = sigma.find(name);
      if (it == sigma.end() || !(it->second > 0.0)) {
        jm["note"] = "no noise estimate from diagnose";
        per_marker[name] = jm;
        continue;
      }
      o.spline.value = it->second * it->second;
    }
    const smoothing::SeriesSmoothing r = smoothing::SmoothSeries(t, y, Eigen::VectorXd(), o);
    bool any = false;
    for (std::size_t f = 0; f < nf; ++f) {
      if (!r.valid[f]) continue;
      const auto i = static_cast<Eigen::Index>(f);
      const std::uint64_t mask = r.measured[f] ? data.camera_mask(f, m) : 0;
      pos.SetSample(f, m, r.value.row(i).transpose(), nan, mask);
      for (int k = 0; k < 2; ++k) {
        deriv[k].SetSample(f, m, r.derivatives[k].row(i).transpose(), nan, mask);
      }
      any = true;
    }
    smoothed_markers += any ? 1 : 0;
    if (!r.reports.empty() && r.reports[0].main_segment >= 0) {
      const smoothing::SegmentReport& seg =
          r.reports[0].segments[static_cast<std::size_t>(r.reports[0].main_segment)];
      jm["cutoff_hz"] = Finite(seg.cutoff_hz);
      cutoffs.push_back(seg.cutoff_hz);
      if (seg.spline) {
        jm["p"] = seg.spline->p;
        jm["gcv"] = seg.spline->gcv;
        jm["msr"] = seg.spline->msr;
        jm["dof_residual"] = seg.spline->dof_residual;
        jm["mse_estimate"] = seg.spline->mse_estimate;
        jm["variance_gm"] = seg.spline->variance_gm;
        jm["gcv_curve"] = {{"p", seg.spline->gcv_curve.x}, {"gcv", seg.spline->gcv_curve.y}};
      }
      jm["segments"] = r.reports[0].segments.size();
    }
    per_marker[name] = jm;
  }
  MarkerFileWriteOptions w;
  w.unit = LengthUnit::kMillimetre;
  WriteMarkerFile(c.Path("landmarks_smoothed.c3d"), pos, w);
  WriteMarkerFile(c.Path("landmarks_smoothed.trc"), pos, w);
  // derivatives.csv: t, then per landmark x y z vx vy vz ax ay az (m, m/s, m/s²) — the layout
  // of a synthetic session's truth/derivatives.csv.
  Table table;
  table.column_labels.push_back("t");
  for (const std::string& n : data.marker_names()) {
    for (const char* s : {"_x", "_y", "_z", "_vx", "_vy", "_vz", "_ax", "_ay", "_az"}) {
      table.column_labels.push_back(n + s);
    }
  }
  table.values.resize(static_cast<Eigen::Index>(nf), static_cast<Eigen::Index>(1 + 9 * nm));
  for (std::size_t f = 0; f < nf; ++f) {
    const auto i = static_cast<Eigen::Index>(f);
    table.values(i, 0) = t[i];
    for (std::size_t m = 0; m < nm; ++m) {
      const auto col = static_cast<Eigen::Index>(1 + 9 * m);
      const bool ok = pos.valid(f, m);
      for (int a = 0; a < 3; ++a) {
        table.values(i, col + a) = ok ? pos.position(f, m)[a] : nan;
        table.values(i, col + 3 + a) = ok ? deriv[0].position(f, m)[a] : nan;
        table.values(i, col + 6 + a) = ok ? deriv[1].position(f, m)[a] : nan;
      }
    }
  }
  WriteCsvTable(c.Path("derivatives.csv"), table);
  json j;
  j["input"] = input;
  j["method"] = c.session.smoothing_method;
  j["m"] = c.session.smoothing_m;
  j["mode"] = c.session.smoothing_mode;
  j["joint"] = c.session.smoothing_joint;
  j["variance_from_diagnosis"] = variance_from_diagnosis;
  j["signals"] = per_marker;
  WriteFileAtomically(c.Path("smoothing.json"), j.dump(2) + "\n");
  std::ostringstream os;
  os << smoothed_markers << " of " << nm << " landmarks smoothed (" << c.session.smoothing_method;
  if (c.session.smoothing_method == "spline") {
    os << " m=" << c.session.smoothing_m << ", " << c.session.smoothing_mode;
  }
  if (!cutoffs.empty()) {
    std::sort(cutoffs.begin(), cutoffs.end());
    os << ", median cutoff " << std::fixed << std::setprecision(1) << cutoffs[cutoffs.size() / 2]
       << " Hz";
  }
  os << ")";
  record->summary = os.str();
}

// ---------------------------------------------------------------------------------------------
// fit

skeleton::Model SessionModel(const Session& s) {
  if (!s.model_file.empty()) return skeleton::ReadModelFile(s.model_file);
  if (s.model_builtin.empty()) {
    throw Error::BadInput(s.path, "no body model: give [model] builtin or file");
  }
  skeleton::BuiltinModelOptions o;
  o.height_m = s.model_height_m;
  if (s.tag_size_m > 0.0) o.tag_size_m = s.tag_size_m;
  int first = std::numeric_limits<int>::max();
  for (const SessionTag& t : s.tags) first = std::min(first, t.id);
  if (!s.tags.empty()) o.first_tag_id = first;
  return skeleton::BuiltinLowerBodyModel(o);
}

void RunFit(RunContext& c, StageRecord* record) {
  c.RequireArtefact("landmarks_smoothed.c3d", Stage::kSmooth);
  const skeleton::Model model = SessionModel(c.session);
  const MarkerTrajectories markers = ReadMarkerFile(c.Path("landmarks_smoothed.c3d")).data;
  skeleton::IkOptions o;
  o.threads = c.options.threads;
  o.partial_solutions = true;  // a foot with no tag in view leaves only its own angles open
  const skeleton::IkResult r = skeleton::SolveInverseKinematics(model, markers, {}, o);
  skeleton::WriteIkCoordinates(c.Path("coordinates.mot"), model, r);
  skeleton::WriteIkMarkerErrors(c.Path("marker_errors.sto"), r);
  json j;
  j["frames"] = r.summary.frames;
  j["frames_failed"] = r.summary.frames_failed;
  j["marker_rms_mean_m"] = Finite(r.summary.marker_rms_mean_m);
  j["marker_max_m"] = Finite(r.summary.marker_max_m);
  j["coordinates"] = r.coordinate_names;
  j["model_markers_without_data"] = r.summary.model_markers_without_data;
  j["unobserved_coordinates"] = r.summary.unobserved_coordinates;
  json failed = json::array();
  for (const auto& f : r.frames) {
    if (!f.valid) failed.push_back({{"time_s", f.time_s}, {"reason", f.reason}});
  }
  j["failed_frames"] = failed;
  WriteFileAtomically(c.Path("fit.json"), j.dump(2) + "\n");
  std::ostringstream os;
  os << r.summary.frames << " frames (" << r.summary.frames_failed << " failed), marker RMS "
     << std::fixed << std::setprecision(2) << 1000.0 * Finite(r.summary.marker_rms_mean_m) << " mm";
  record->summary = os.str();
}

// ---------------------------------------------------------------------------------------------
// report

void RunReport(RunContext& c, StageRecord* record) {
  record->summary = WriteRunReport(c.session, c.dir, c.state);
}

}  // namespace

const char* StageName(Stage stage) { return kStageNames[static_cast<int>(stage)]; }

Stage ParseStage(const std::string& name) {
  for (int i = 0; i < kNumStages; ++i) {
    if (name == kStageNames[i]) return static_cast<Stage>(i);
  }
  throw Error::Usage("unknown stage '" + name +
                     "' (calibrate, reconstruct, diagnose, smooth, fit, report)");
}

RunSummary RunPipeline(const RunOptions& options) {
  if (static_cast<int>(options.from) > static_cast<int>(options.to)) {
    throw Error::Usage(std::string("run: --from ") + StageName(options.from) +
                       " comes after --to " + StageName(options.to));
  }
  RunContext c;
  c.options = options;
  c.session = ReadSessionToml(options.session);
  c.dir = options.out_dir;
  c.summary.out_dir = options.out_dir;
  std::error_code ec;
  fs::create_directories(c.dir, ec);
  if (ec || !fs::is_directory(c.dir)) {
    throw Error::Io(c.dir, "cannot create the output folder: " + ec.message());
  }
  if (options.from != Stage::kCalibrate && fs::exists(c.Path("run.json"))) {
    try {
      c.state = json::parse(ReadFileToString(c.Path("run.json")));
    } catch (const json::exception& e) {
      throw Error::BadInput(c.Path("run.json"), std::string("not valid JSON: ") + e.what());
    }
    c.summary.verdict = c.state.value("verdict", "");
    c.summary.fixed = c.state.value("fixed", false);
    c.summary.footage_seconds = c.state.value("footage_seconds", 0.0);
  }
  c.state["session"] = fs::absolute(options.session).lexically_normal().string();
  c.state.erase("stopped");
  c.state.erase("stop_reason");
  if (!c.state.contains("stages")) c.state["stages"] = json::object();

  using StageFn = void (*)(RunContext&, StageRecord*);
  const StageFn fns[kNumStages] = {RunCalibrate, RunReconstruct, RunDiagnose,
                                   RunSmooth,    RunFit,         RunReport};
  for (int i = static_cast<int>(options.from); i <= static_cast<int>(options.to); ++i) {
    const Stage stage = static_cast<Stage>(i);
    if (stage == Stage::kSmooth && c.state.value("verdict", "") == "systematic" &&
        !c.state.value("fixed_resolved", false) && !c.session.continue_on_systematic) {
      c.summary.stopped = true;
      c.summary.stop_reason =
          "the decision stage found systematic error (see diagnosis.json)" +
          std::string(c.state.value("fixed", false)
                          ? ", and the applied fixes did not resolve it"
                          : "; set [diagnose] fix = true to apply the safe corrections, or "
                            "continue_on_systematic = true to smooth anyway");
      c.state["stopped"] = true;
      c.state["stop_reason"] = c.summary.stop_reason;
      c.SaveState();
      c.Say("stopped before smoothing: " + c.summary.stop_reason);
      // The report still tells what happened.
      if (static_cast<int>(options.to) >= static_cast<int>(Stage::kReport)) {
        StageRecord record;
        record.stage = StageName(Stage::kReport);
        const auto t0 = std::chrono::steady_clock::now();
        RunReport(c, &record);
        record.seconds = SecondsSince(t0);
        c.summary.stages.push_back(record);
        c.state["stages"][record.stage] = {{"seconds", record.seconds},
                                           {"summary", record.summary}};
        c.SaveState();
      }
      return c.summary;
    }
    StageRecord record;
    record.stage = StageName(stage);
    const auto t0 = std::chrono::steady_clock::now();
    fns[i](c, &record);
    record.seconds = SecondsSince(t0);
    c.summary.stages.push_back(record);
    c.state["stages"][record.stage] = {{"seconds", record.seconds}, {"summary", record.summary}};
    c.SaveState();
    std::ostringstream os;
    os << std::left << std::setw(12) << record.stage << std::fixed << std::setprecision(1)
       << std::right << std::setw(7) << record.seconds << " s  " << record.summary;
    c.Say(os.str());
  }
  return c.summary;
}

}  // namespace kt::app
