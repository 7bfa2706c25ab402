// RunPipeline: the stage functions in order over one output folder, with the run state in
// run.json.
#include "kinetrace/pipeline/run.h"

#include <chrono>
#include <filesystem>
#include <iomanip>
#include <sstream>

#include "kinetrace/core/error.h"
#include "kinetrace/core/interrupt_cleanup.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/session.h"
#include "kinetrace/pipeline/session_check.h"
#include "run_manifest.h"
#include "stage_util.h"

namespace kt::pipeline {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr const char* kStageNames[kNumStages] = {"calibrate", "reconstruct", "diagnose",
                                                 "smooth",    "fit",         "report"};

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The run state kept in run.json between stages (and runs, for `from`).
struct RunContext {
  RunOptions options;
  Session session;
  ArtefactLayout layout;
  json state;  // run.json
  RunSummary summary;

  void SaveState() const { WriteJsonFile(layout.Path(Artefact::kRunState), state); }
  void Say(const std::string& line) const {
    if (options.message) options.message(line);
  }
  ProgressFn Progress(Stage stage) const {
    if (!options.progress) return {};
    return [this, stage](long done, long total) { options.progress(stage, done, total); };
  }
};

// The verdict recorded in run.json; none when the decision stage has not run. Throws kt::Error
// (kBadInput, naming run.json) for a verdict that is not ToString's.
std::optional<reconstruct::Verdict> StateVerdict(const RunContext& c) {
  const auto it = c.state.find("verdict");
  if (it == c.state.end() || !it->is_string() || it->get<std::string>().empty()) {
    return std::nullopt;
  }
  try {
    return reconstruct::VerdictFromString(it->get<std::string>());
  } catch (const Error& e) {
    throw Error::BadInput(c.layout.Path(Artefact::kRunState), e.message());
  }
}

// Whether the recorded verdict stops the run before smoothing: systematic and not resolved by
// the fixes, or insufficient, and the session does not say continue_on_systematic.
bool GateStops(const RunContext& c) {
  const std::optional<reconstruct::Verdict> v = StateVerdict(c);
  return ((v == reconstruct::Verdict::kSystematic && !c.state.value("fixed_resolved", false)) ||
          v == reconstruct::Verdict::kInsufficient) &&
         !c.session.continue_on_systematic;
}

// Throws kt::Error (kBadInput, naming run.json) unless the run state is an object whose keys
// have the types the run reads.
void CheckStateTypes(const RunContext& c) {
  const std::string path = c.layout.Path(Artefact::kRunState);
  if (!c.state.is_object()) throw Error::BadInput(path, "not a run state (a JSON object)");
  auto expect = [&](const char* key, bool ok, const char* what) {
    if (c.state.contains(key) && !ok) {
      throw Error::BadInput(path, std::string("'") + key + "' must be " + what);
    }
  };
  auto is = [&](const char* key, bool (json::*test)() const) {
    return !c.state.contains(key) || (c.state[key].*test)();
  };
  for (const char* key : {"fixed", "fixed_resolved", "fit_ok", "stopped"}) {
    expect(key, is(key, &json::is_boolean), "true or false");
  }
  for (const char* key :
       {"fit_failure", "stop_reason", "landmarks_for_smoothing", "verdict", "session"}) {
    expect(key, is(key, &json::is_string), "a string");
  }
  expect("footage_seconds", is("footage_seconds", &json::is_number), "a number");
  expect("stages", is("stages", &json::is_object), "an object");
  if (c.state.contains("stages")) {
    for (const auto& [name, record] : c.state["stages"].items()) {
      if (!record.is_object() || (record.contains("seconds") && !record["seconds"].is_number()) ||
          (record.contains("summary") && !record["summary"].is_string())) {
        throw Error::BadInput(path, "stages." + name +
                                        " must be an object with a number 'seconds' and a "
                                        "string 'summary'");
      }
    }
  }
}

// Reads run.json of the run to resume and checks that every stage before `from` can be reused
// (the stages a stopped run never reached excepted). Throws kt::Error (kBadInput) naming
// run.json and the stage to run from otherwise.
void LoadResumedState(RunContext& c, Stage from) {
  if (!c.layout.Exists(Artefact::kRunState)) {
    throw Error::BadInput(c.layout.Path(Artefact::kRunState),
                          std::string("no earlier run in this folder to resume from ") +
                              StageName(from) + "; run from calibrate");
  }
  c.state = ReadJsonFile(c.layout.Path(Artefact::kRunState));
  CheckStateTypes(c);
  for (int t = 0; t < static_cast<int>(from); ++t) {
    const Stage stage = static_cast<Stage>(t);
    if (stage >= Stage::kSmooth && GateStops(c)) break;
    CheckReusable(stage, c.state, c.session, c.layout);
  }
  c.summary.verdict = StateVerdict(c);
  c.summary.fixed = c.state.value("fixed", false);
  c.summary.footage_seconds = c.state.value("footage_seconds", 0.0);
  if (from > Stage::kFit && !c.state.value("fit_ok", true)) {
    c.summary.fit_failed = true;
    c.summary.fit_failure = c.state.value("fit_failure", std::string());
  }
}

// Before `stage` runs: its artefacts and those of every later stage are stale; they are
// removed and their records dropped from run.json (with the verdict when the decision stage
// will run again).
void ForgetFrom(RunContext& c, Stage stage) {
  for (int t = static_cast<int>(stage); t < kNumStages; ++t) {
    RemoveStageArtefacts(static_cast<Stage>(t), c.layout);
    c.state["stages"].erase(StageName(static_cast<Stage>(t)));
  }
  if (stage <= Stage::kFit) {
    c.state.erase("fit_ok");
    c.state.erase("fit_failure");
  }
  if (stage <= Stage::kDiagnose) {
    for (const char* key : {"verdict", "verdict_after_fix", "fixed", "fixes", "reasons",
                            "fixed_resolved", "landmarks_for_smoothing"}) {
      c.state.erase(key);
    }
  }
  c.SaveState();
}

// The cameras' timing found from the footage, as run.json records it.
json SyncJson(const reconstruct::SyncResult& sync) {
  json cams = json::array();
  for (const reconstruct::CameraSync& cs : sync.cameras) {
    cams.push_back({{"name", cs.name},
                    {"status", std::string(reconstruct::ToString(cs.status))},
                    {"frame_offset", cs.frame_offset},
                    {"time_offset_ms", 1e3 * cs.time_offset_s},
                    {"time_offset_se_ms", 1e3 * cs.time_offset_se_s},
                    {"rate_ratio", cs.rate_ratio},
                    {"repeated_frames", cs.repeated_frames.size()}});
  }
  return cams;
}

void RunCalibrate(RunContext& c, StageRecord* record) {
  CalibrateStageOptions o;
  o.recalibrate = c.options.recalibrate;
  o.threads = c.options.threads;
  o.progress = c.Progress(Stage::kCalibrate);
  const CalibrateStageResult r = CalibrateStage(c.session, c.layout, o);
  record->summary = r.summary;
  c.state["calibration_source"] = r.source;
  if (r.from_footage) c.state["calibration_ok"] = r.ok;
  if (r.calibration_sync) {
    c.state["calibration_sync"] = SyncJson(*r.calibration_sync);
  } else {
    c.state.erase("calibration_sync");
  }
}

void RunReconstruct(RunContext& c, StageRecord* record) {
  RequireArtefact(c.layout, Artefact::kCalibration, StageName(Stage::kCalibrate));
  ReconstructStageOptions o;
  o.reconstruct.threads = c.options.threads;
  o.reconstruct.track_tags = c.session.reconstruct_track_tags;
  o.reconstruct.fit_tag_bend = c.session.reconstruct_bent_tags;
  o.reconstruct.progress = c.Progress(Stage::kReconstruct);
  const ReconstructStageResult r = ReconstructStage(c.session, c.layout, o);
  record->summary = r.summary_line;
  if (r.sync) {
    c.state["sync"] = SyncJson(*r.sync);
  } else {
    c.state.erase("sync");
  }
  c.summary.footage_seconds = r.footage_seconds;
  c.state["footage_seconds"] = c.summary.footage_seconds;
  if (r.summary.valid_fraction == 0.0) {
    throw Error::BadInput(c.session.path, "reconstruct: no landmark was seen by two cameras");
  }
}

void RunDiagnose(RunContext& c, StageRecord* record) {
  RequireArtefact(c.layout, Artefact::kLandmarksRaw, StageName(Stage::kReconstruct));
  RequireArtefact(c.layout, Artefact::kResiduals, StageName(Stage::kReconstruct));
  DiagnoseStageOptions o;
  o.fix = c.session.diagnose_fix;
  o.diagnose.threads = c.options.threads;
  const DiagnoseStageResult r = DiagnoseStage(c.session, c.layout, o);
  c.summary.verdict = r.verdict;
  c.summary.fixed = r.fixed;
  c.state["verdict"] = reconstruct::ToString(r.verdict);
  c.state["verdict_after_fix"] =
      r.verdict_after_fix ? reconstruct::ToString(*r.verdict_after_fix) : "";
  c.state["fixed"] = r.fixed;
  c.state["fixes"] = r.fixes;
  c.state["reasons"] = r.diagnosis.findings;
  c.state["fixed_resolved"] = r.fixed && r.verdict_after_fix == reconstruct::Verdict::kRandom;
  c.state["landmarks_for_smoothing"] =
      ArtefactLayout::FileName(r.fixed ? Artefact::kLandmarksFixed : Artefact::kLandmarksRaw);
  record->summary = r.summary;
}

void RunSmooth(RunContext& c, StageRecord* record) {
  const std::string raw = ArtefactLayout::FileName(Artefact::kLandmarksRaw);
  const std::string input = c.state.value("landmarks_for_smoothing", raw);
  SmoothStageOptions o;
  o.input = input == raw ? Artefact::kLandmarksRaw : Artefact::kLandmarksFixed;
  if (input != raw && input != ArtefactLayout::FileName(Artefact::kLandmarksFixed)) {
    throw Error::BadInput(c.layout.Path(Artefact::kRunState),
                          "landmarks_for_smoothing names neither " + raw + " nor " +
                              ArtefactLayout::FileName(Artefact::kLandmarksFixed));
  }
  RequireArtefact(
      c.layout, o.input,
      StageName(o.input == Artefact::kLandmarksRaw ? Stage::kReconstruct : Stage::kDiagnose));
  o.threads = c.options.threads;
  record->summary = SmoothStage(c.session, c.layout, o).summary;
}

void RunFit(RunContext& c, StageRecord* record) {
  RequireArtefact(c.layout, Artefact::kLandmarksSmoothed, StageName(Stage::kSmooth));
  FitStageOptions o;
  o.ik.threads = c.options.threads;
  o.ik.partial_solutions = true;  // a foot with no tag in view leaves only its own angles open
  // run.json records the fit's outcome: fit_ok, and fit_failure (the failure or the error).
  FitStageResult r;
  try {
    r = FitStage(c.session, c.layout, o);
  } catch (const Error& e) {
    c.state["fit_ok"] = false;
    c.state["fit_failure"] = e.what();
    c.SaveState();
    throw;
  }
  c.state["fit_ok"] = r.ok;
  c.state["fit_failure"] = r.failure;
  c.summary.fit_failed = !r.ok;
  c.summary.fit_failure = r.failure;
  record->summary = r.summary;
}

void RunReport(RunContext& c, StageRecord* record) {
  ReportStageOptions o;
  const json& st = c.state;
  o.stopped = st.value("stopped", false);
  o.stop_reason = st.value("stop_reason", std::string());
  o.fixed = st.value("fixed", false);
  if (st.contains("fixes") && st["fixes"].is_array()) {
    for (const json& f : st["fixes"]) {
      if (f.is_string()) o.fixes.push_back(f.get<std::string>());
    }
  }
  if (st.contains("stages") && st["stages"].is_object()) {
    for (const char* s : kStageNames) {
      if (!st["stages"].contains(s)) continue;
      const json& r = st["stages"][s];
      o.stages.push_back({s, r.value("seconds", 0.0), r.value("summary", "")});
    }
  }
  record->summary = ReportStage(c.session, c.layout, o).summary;
}

// The folder `<out>/.staging` a stage writes its artefacts into before they are committed:
// emptied when created, removed (with whatever is left in it) when destroyed or on an interrupt.
struct StagingFolder {
  explicit StagingFolder(const std::string& out)
      : path((fs::path(out) / ".staging").string()), registered(path, TemporaryKind::kFolder) {
    std::error_code ec;
    fs::remove_all(path, ec);
    fs::create_directories(path, ec);
    if (ec) throw Error::Io(path, "cannot create the staging folder: " + ec.message());
  }
  ~StagingFolder() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  StagingFolder(const StagingFolder&) = delete;
  StagingFolder& operator=(const StagingFolder&) = delete;
  std::string path;
  ScopedTemporaryFile registered;
};

// The test hook's name of a point in a stage: "run:<stage>:<when>".
std::string InterruptPointName(Stage stage, const char* when) {
  return std::string("run:") + StageName(stage) + ":" + when;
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
  c.layout = ArtefactLayout(options.out_dir);
  c.summary.layout = c.layout;
  CheckOutputsDistinct(SessionInputFiles(c.session), ArtefactPaths(c.layout));
  CheckMarkerMap(c.session);
  if (options.to >= Stage::kFit) CheckModelCoversTags(c.session, SessionModel(c.session));
  const std::string& dir = options.out_dir;
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir)) {
    throw Error::Io(dir, "cannot create the output folder: " + ec.message());
  }
  const OutputFolderLock lock(dir);
  if (options.from != Stage::kCalibrate) LoadResumedState(c, options.from);
  c.state["session"] = fs::absolute(options.session).lexically_normal().string();
  c.state.erase("stopped");
  c.state.erase("stop_reason");
  if (!c.state.contains("stages")) c.state["stages"] = json::object();

  using StageFn = void (*)(RunContext&, StageRecord*);
  const StageFn fns[kNumStages] = {RunCalibrate, RunReconstruct, RunDiagnose,
                                   RunSmooth,    RunFit,         RunReport};
  auto run_stage = [&](Stage stage) {
    StageRecord record;
    record.stage = StageName(stage);
    ForgetFrom(c, stage);
    const StagingFolder staging(c.layout.dir());
    for (Artefact a : StageArtefacts(stage)) {
      c.layout.StageAt(a, staging.path + "/" + ArtefactLayout::FileName(a));
    }
    const auto t0 = std::chrono::steady_clock::now();
    try {
      fns[static_cast<int>(stage)](c, &record);
      InterruptPoint(InterruptPointName(stage, "written").c_str());
    } catch (...) {
      c.layout = c.summary.layout;  // the staged files go with the staging folder
      throw;
    }
    record.seconds = SecondsSince(t0);
    c.summary.stages.push_back(record);
    {
      // The stage's artefacts and its record in run.json, as one unit.
      const InterruptDeferral deferral;
      InterruptPoint(InterruptPointName(stage, "commit").c_str());
      CommitStaged(c.layout);
      json entry = StageManifest(stage, c.session, c.layout);
      entry["seconds"] = record.seconds;
      entry["summary"] = record.summary;
      c.state["stages"][record.stage] = std::move(entry);
      c.SaveState();
    }
    if (options.stage_done) options.stage_done(record);
    return record;
  };
  for (int i = static_cast<int>(options.from); i <= static_cast<int>(options.to); ++i) {
    const Stage stage = static_cast<Stage>(i);
    if (stage >= Stage::kSmooth && GateStops(c)) {
      ForgetFrom(c, Stage::kSmooth);  // no smoothed data of an earlier run stays beside it
      c.summary.stopped = true;
      c.summary.stop_reason =
          "the decision stage found systematic error (see " +
          std::string(ArtefactLayout::FileName(Artefact::kDiagnosis)) + ")" +
          std::string(c.state.value("fixed", false)
                          ? ", and the applied fixes did not resolve it"
                          : "; set [diagnose] fix = true to apply the safe corrections, or "
                            "continue_on_systematic = true to smooth anyway");
      if (StateVerdict(c) == reconstruct::Verdict::kInsufficient) {
        c.summary.stop_reason =
            "the decision stage had too few observations to test for "
            "systematic error (insufficient, see " +
            std::string(ArtefactLayout::FileName(Artefact::kDiagnosis)) +
            "); set continue_on_systematic = true to smooth anyway";
      }
      c.state["stopped"] = true;
      c.state["stop_reason"] = c.summary.stop_reason;
      c.SaveState();
      c.Say("stopped before smoothing: " + c.summary.stop_reason);
      // The report still tells what happened.
      if (static_cast<int>(options.to) >= static_cast<int>(Stage::kReport)) {
        run_stage(Stage::kReport);
      }
      return c.summary;
    }
    const StageRecord record = run_stage(stage);
    std::ostringstream os;
    os << std::left << std::setw(12) << record.stage << std::fixed << std::setprecision(1)
       << std::right << std::setw(7) << record.seconds << " s  " << record.summary;
    c.Say(os.str());
  }
  return c.summary;
}

}  // namespace kt::pipeline
