// The report stage: report.html of a pipeline run, built from the artefacts in the output folder
// (so it can be rebuilt with `kinetrace run --from report`).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <iomanip>
#include <map>
#include <numbers>
#include <sstream>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/io/csv_table.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/marker_file.h"
#include "kinetrace/core/io/mot.h"
#include "kinetrace/pipeline/stages.h"
#include "kinetrace/reconstruct/diagnose.h"
#include "kinetrace/reconstruct/reconstruction.h"
#include "kinetrace/report/report.h"
#include "kinetrace/smoothing/cutoff_selection.h"
#include "kinetrace/smoothing/spectral.h"
#include "stage_util.h"

namespace kt::pipeline {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr int kFieldColumns = 16, kFieldRows = 9;  // residual field grid per camera
constexpr int kMaxLag = 20;                        // autocorrelation lags shown
constexpr std::size_t kDetailLandmarks = 4;        // landmarks with spectra / GCV / residual plots

json ReadJson(const std::string& path) { return ReadJsonFile(path); }

// The longest run of consecutive valid samples of a marker: [first, last).
std::pair<std::size_t, std::size_t> LongestValidRun(const MarkerTrajectories& d, std::size_t m) {
  std::size_t best_a = 0, best_b = 0, a = 0;
  for (std::size_t f = 0; f <= d.num_frames(); ++f) {
    const bool ok = f < d.num_frames() && d.valid(f, m);
    if (!ok) {
      if (f - a > best_b - best_a) best_a = a, best_b = f;
      a = f + 1;
    }
  }
  return {best_a, best_b};
}

void AddResidualStats(const Rig& rig, const std::vector<reconstruct::ObservationRecord>& obs,
                      report::ReportData* data) {
  struct Acc {
    double sx = 0, sy = 0, ss = 0;
    std::size_t n = 0;
    std::vector<double> cx, cy;
    std::vector<std::size_t> cn;
  };
  std::vector<Acc> acc(rig.size());
  for (Acc& a : acc) {
    a.cx.assign(kFieldColumns * kFieldRows, 0.0);
    a.cy.assign(kFieldColumns * kFieldRows, 0.0);
    a.cn.assign(kFieldColumns * kFieldRows, 0);
  }
  for (const reconstruct::ObservationRecord& o : obs) {
    if (!o.used || !o.residual.allFinite()) continue;
    if (o.camera < 0 || static_cast<std::size_t>(o.camera) >= rig.size()) continue;
    Acc& a = acc[static_cast<std::size_t>(o.camera)];
    a.sx += o.residual.x();
    a.sy += o.residual.y();
    a.ss += o.residual.squaredNorm();
    ++a.n;
    const Camera& cam = rig.camera(static_cast<std::size_t>(o.camera));
    const int col = std::clamp(static_cast<int>(o.pixel.x() / cam.width() * kFieldColumns), 0,
                               kFieldColumns - 1);
    const int row =
        std::clamp(static_cast<int>(o.pixel.y() / cam.height() * kFieldRows), 0, kFieldRows - 1);
    const int k = row * kFieldColumns + col;
    a.cx[k] += o.residual.x();
    a.cy[k] += o.residual.y();
    ++a.cn[k];
  }
  for (std::size_t c = 0; c < rig.size(); ++c) {
    const Acc& a = acc[c];
    const Camera& cam = rig.camera(c);
    report::CameraResidualStats s;
    s.camera = cam.name();
    s.observations = a.n;
    if (a.n > 0) {
      s.bias_x_px = a.sx / a.n;
      s.bias_y_px = a.sy / a.n;
      s.rms_px = std::sqrt(a.ss / a.n);
    }
    data->camera_residuals.push_back(s);
    report::ResidualField field;
    field.camera = cam.name();
    field.image_width_px = cam.width();
    field.image_height_px = cam.height();
    field.cell_width_px = static_cast<double>(cam.width()) / kFieldColumns;
    field.cell_height_px = static_cast<double>(cam.height()) / kFieldRows;
    for (int k = 0; k < kFieldColumns * kFieldRows; ++k) {
      if (a.cn[k] == 0) continue;
      report::ResidualFieldCell cell;
      cell.x_px = (k % kFieldColumns + 0.5) * field.cell_width_px;
      cell.y_px = (k / kFieldColumns + 0.5) * field.cell_height_px;
      cell.mean_dx_px = a.cx[k] / a.cn[k];
      cell.mean_dy_px = a.cy[k] / a.cn[k];
      cell.observations = a.cn[k];
      field.cells.push_back(cell);
    }
    data->residual_fields.push_back(field);
  }
}

std::string Number(double v, int digits) {
  std::ostringstream os;
  os << std::fixed << std::setprecision(digits) << v;
  return os.str();
}

// `path`: the diagnosis JSON `d` was read from (named in errors). Throws kt::Error (kBadInput)
// for an overall verdict that is not reconstruct::ToString's.
void AddDecision(const json& d, const std::string& path, report::ReportData* data) {
  report::Decision dec;
  dec.overall_verdict = d.value("overall", "");
  // No verdict: the systematic summary.
  reconstruct::Verdict verdict = reconstruct::Verdict::kSystematic;
  if (!dec.overall_verdict.empty()) {
    try {
      verdict = reconstruct::VerdictFromString(dec.overall_verdict);
    } catch (const Error& e) {
      throw Error::BadInput(path, e.message());
    }
  }
  if (d.contains("summary") && d["summary"].is_string()) dec.summary = d["summary"];
  if (d.contains("reasons") && d["reasons"].is_array()) {
    for (const json& r : d["reasons"]) {
      if (r.is_string()) dec.summary += (dec.summary.empty() ? "" : " ") + r.get<std::string>();
    }
  }
  if (dec.summary.empty()) {
    switch (verdict) {
      case reconstruct::Verdict::kRandom:
        dec.summary =
            "No systematic error found: the residuals are consistent with random detection "
            "noise, so smoothing is the right treatment.";
        break;
      case reconstruct::Verdict::kSystematic:
        dec.summary =
            "Systematic error found: fix its cause (see the cameras and landmarks below) before "
            "smoothing.";
        break;
      case reconstruct::Verdict::kInsufficient:
        dec.summary =
            "Too few observations to tell systematic from random error: the cameras (or the "
            "run) marked insufficient below could not be checked, so nothing says the data are "
            "fit to smooth. Record more footage those cameras see.";
        break;
    }
  }
  auto explain = [](const json& o) {
    std::string s;
    if (o.contains("explanation") && o["explanation"].is_string())
      return o["explanation"].get<std::string>();
    if (o.contains("kind") && o["kind"].is_string() && !o["kind"].get<std::string>().empty()) {
      s += "kind " + o["kind"].get<std::string>();
    }
    for (const char* key :
         {"bias_px", "held_out_rms_px", "time_offset_ms", "noise_sigma_m", "lag1_autocorr"}) {
      if (!o.contains(key)) continue;
      const json& v = o[key];
      std::string text;
      if (v.is_number()) {
        text = Number(v.get<double>(), std::string(key) == "noise_sigma_m" ? 6 : 3);
      } else if (v.is_array()) {
        for (const json& e : v) {
          if (e.is_number()) text += (text.empty() ? "" : ", ") + Number(e.get<double>(), 3);
        }
        text = "(" + text + ")";
      } else {
        continue;
      }
      s += (s.empty() ? "" : "; ") + std::string(key) + " " + text;
    }
    return s;
  };
  if (d.contains("cameras") && d["cameras"].is_array()) {
    for (const json& c : d["cameras"]) {
      dec.cameras.push_back({c.value("name", ""), c.value("verdict", ""), explain(c)});
    }
  }
  if (d.contains("landmarks") && d["landmarks"].is_array()) {
    for (const json& l : d["landmarks"]) {
      if (l.value("verdict", "") == "random" && dec.landmarks.size() > 40) continue;
      dec.landmarks.push_back({l.value("name", ""), l.value("verdict", ""), explain(l)});
    }
  }
  data->decision = dec;
}

using A = Artefact;

// The sync's findings as notes and its agreement curves (sync.json: WriteSyncReport).
void AddSync(const json& sync, report::ReportData* data) {
  const double fps = sync.value("fps", 0.0);
  report::TimeSeriesGroup g;
  for (const json& c : sync.value("cameras", json::array())) {
    const std::string name = c.value("name", "");
    const std::string status = c.value("status", "");
    if (status == "reference") continue;
    char line[256];
    std::snprintf(line, sizeof line,
                  "Synchronised from the footage: %s %s, frame_offset %d, time_offset %.3f ms, "
                  "rate ratio %.6f, %zu repeated frame(s)",
                  name.c_str(), status.c_str(), c.value("frame_offset", 0),
                  c.value("time_offset_ms", 0.0), c.value("rate_ratio", 1.0),
                  c.value("repeated_frames", json::array()).size());
    data->notes.push_back(line);
    const json& a = c.value("agreement", json::object());
    const json offsets = a.value("frame_offsets", json::array());
    const json px = a.value("mean_distance_px", json::array());
    if (!(fps > 0.0) || offsets.empty() || offsets.size() != px.size()) continue;
    if (g.time_s.empty()) {
      for (const json& o : offsets) g.time_s.push_back(o.get<double>() / fps);
    }
    if (offsets.size() != g.time_s.size()) continue;
    report::Series series{name, "px", {}};
    for (const json& v : px)
      series.values.push_back(v.is_number() ? v.get<double>() : report::kNoValue);
    g.series.push_back(std::move(series));
  }
  if (!g.series.empty()) data->sync_agreement = std::move(g);
}

// The report's header: title, session, generation time, run notes and stage timings.
report::ReportData NewReportData(const Session& session, const ReportStageOptions& state) {
  report::ReportData data;
  data.title = "kinetrace report — " + (session.name.empty() ? session.path : session.name);
  data.session = session.path;
  {
    const std::time_t now = std::time(nullptr);
    char buf[64];
    std::strftime(buf, sizeof buf, "%Y-%m-%d %H:%M:%S UTC", std::gmtime(&now));
    data.generated = std::string(buf) + " by kinetrace " + KT_VERSION;
  }
  if (state.stopped) {
    data.notes.push_back(
        "The run stopped before smoothing: " +
        (state.stop_reason.empty() ? std::string("systematic error") : state.stop_reason));
  }
  for (const std::string& f : state.fixes) data.notes.push_back("Correction applied: " + f);
  for (const StageRecord& st : state.stages) {
    data.timings.push_back({st.stage, st.seconds, st.summary});
  }
  return data;
}

// Residual statistics per camera and over the image, from the (fixed, if `fixed`) residuals.
void AddResiduals(const ArtefactLayout& layout, bool fixed, const MarkerTrajectories& raw,
                  report::ReportData* data) {
  auto path = [&](Artefact a) { return layout.Path(a); };
  auto have = [&](Artefact a) { return layout.Exists(a); };
  if (have(A::kCalibration) && have(fixed ? A::kResidualsFixed : A::kResiduals)) {
    // The rig the fixed residuals were computed with (re-oriented cameras), else the claimed.
    const Rig rig = ReadCalibrationToml(
        path(fixed && have(A::kCalibrationFixed) ? A::kCalibrationFixed : A::kCalibration));
    const auto obs = reconstruct::ReadObservationTable(
        path(fixed ? A::kResidualsFixed : A::kResiduals), raw.marker_names(), rig);
    AddResidualStats(rig, obs, data);
  }
}

// Raw, smoothed, velocity and acceleration curves of every smoothed marker; returns
// (longest valid run, marker) of each marker shown, longest first.
std::vector<std::pair<std::size_t, std::size_t>> AddTrajectories(const MarkerTrajectories& raw,
                                                                 const MarkerTrajectories& sm,
                                                                 const Table& der,
                                                                 report::ReportData* data) {
  const std::size_t nf = std::min(raw.num_frames(), sm.num_frames());
  report::Trajectories tr;
  for (std::size_t f = 0; f < nf; ++f) tr.time_s.push_back(raw.time_base().time_s(f));
  std::vector<std::pair<std::size_t, std::size_t>> by_samples;  // (valid run, marker)
  const char* axes = "xyz";
  for (std::size_t m = 0; m < raw.num_markers(); ++m) {
    const std::string& name = raw.marker_names()[m];
    const auto sm_index = sm.FindMarker(name);
    if (!sm_index) continue;
    report::MarkerTrajectory mt;
    mt.name = name;
    bool any = false;
    for (int a = 0; a < 3; ++a) {
      const auto vcol = der.FindColumn(name + "_v" + axes[a]);
      const auto acol = der.FindColumn(name + "_a" + axes[a]);
      for (std::size_t f = 0; f < nf; ++f) {
        mt.raw[a].push_back(raw.valid(f, m) ? raw.position(f, m)[a] : kNaN);
        const bool ok = sm.valid(f, *sm_index);
        any = any || ok;
        mt.smoothed[a].push_back(ok ? sm.position(f, *sm_index)[a] : kNaN);
        const auto r = static_cast<Eigen::Index>(f);
        mt.velocity[a].push_back(
            vcol && r < der.values.rows() ? der.values(r, static_cast<Eigen::Index>(*vcol)) : kNaN);
        mt.acceleration[a].push_back(
            acol && r < der.values.rows() ? der.values(r, static_cast<Eigen::Index>(*acol)) : kNaN);
      }
    }
    if (!any) continue;
    tr.markers.push_back(std::move(mt));
    const auto run = LongestValidRun(raw, m);
    by_samples.push_back({run.second - run.first, m});
  }
  if (!tr.markers.empty()) data->trajectories = std::move(tr);
  std::stable_sort(by_samples.begin(), by_samples.end(),
                   [](const auto& a, const auto& b) { return a.first > b.first; });
  return by_samples;
}

// Spectrum, GCV curve and Winter's residual analysis of one landmark's vertical signal `y`
// (n samples), with its smoothing-report entry `sig` (may be null).
void AddLandmarkDetail(const std::string& name, const Eigen::VectorXd& y, std::size_t n,
                       double fs_hz, const json* sig, report::ReportData* data) {
  const double cutoff = sig ? kt::json::ReadNumber(*sig, "cutoff_hz") : kNaN;
  const smoothing::Curve spec =
      smoothing::Spectrum(y, fs_hz, smoothing::SpectrumScale::kAmplitude,
                          smoothing::EndHandling::kPeriodic, smoothing::Detrend::kLeastSquares);
  report::Spectrum sp;
  sp.name = name + " y (raw)";
  sp.unit = "m";
  for (std::size_t i = 1; i < spec.x.size(); ++i) {  // DC left out (log axis)
    sp.frequency_hz.push_back(spec.x[i]);
    sp.amplitude.push_back(std::max(spec.y[i], 1e-12));
  }
  sp.cutoff_hz = cutoff;
  data->spectra.push_back(sp);
  if (sig && sig->contains("gcv_curve")) {
    const json& g = (*sig)["gcv_curve"];
    report::GcvCurve gc;
    gc.name = name + " (x, y, z jointly)";
    gc.parameter = g.value("p", std::vector<double>{});
    gc.score = g.value("gcv", std::vector<double>{});
    gc.chosen = kt::json::ReadNumber(*sig, "p");
    if (gc.parameter.size() >= 2 && gc.parameter.size() == gc.score.size()) {
      data->gcv_curves.push_back(gc);
    }
  }
  if (n >= 64) {
    smoothing::ResidualAnalysisOptions ro;
    ro.filter.order = 2;
    const smoothing::ResidualAnalysisResult ra =
        smoothing::SelectCutoffResidualAnalysis(y, fs_hz, ro);
    report::ResidualAnalysisCurve rc;
    rc.name = name + " y (Winter's residual analysis)";
    rc.cutoff_hz = ra.curve.x;
    rc.rms_residual = ra.curve.y;
    rc.line_intercept = ra.intercept;
    rc.line_slope_per_hz = ra.slope;
    rc.chosen_cutoff_hz = ra.cutoff_hz;
    data->residual_analysis.push_back(rc);
  }
}

// Residual autocorrelation of the landmarks with the longest valid runs (`by_samples`), and
// detail plots (spectrum, GCV, residual analysis) of the first few of them.
void AddResidualDetail(const ArtefactLayout& layout, const MarkerTrajectories& raw,
                       const MarkerTrajectories& sm,
                       const std::vector<std::pair<std::size_t, std::size_t>>& by_samples,
                       report::ReportData* data) {
  json smoothing_report;
  if (layout.Exists(A::kSmoothingReport)) {
    smoothing_report = ReadJson(layout.Path(A::kSmoothingReport));
  }
  const double fs_hz = raw.time_base().rate_hz();
  report::Autocorrelation ac;
  ac.lag_step_s = 1.0 / fs_hz;
  ac.tolerance = 0.1;  // the seed's eq. 23: |r₁| < 0.1·r₀
  for (std::size_t k = 0; k < by_samples.size() && k < 2 * kDetailLandmarks; ++k) {
    const std::size_t m = by_samples[k].second;
    const std::string& name = raw.marker_names()[m];
    const auto run = LongestValidRun(raw, m);
    const std::size_t n = run.second - run.first;
    if (n < 32) break;
    const auto smi = sm.FindMarker(name);
    // Residual raw − smoothed along the vertical axis (y up) over the longest valid run.
    Eigen::VectorXd res(static_cast<Eigen::Index>(n)), y(static_cast<Eigen::Index>(n));
    bool ok = true;
    for (std::size_t i = 0; i < n; ++i) {
      const std::size_t f = run.first + i;
      ok = ok && sm.valid(f, *smi);
      y[static_cast<Eigen::Index>(i)] = raw.position(f, m).y();
      res[static_cast<Eigen::Index>(i)] =
          ok ? raw.position(f, m).y() - sm.position(f, *smi).y() : 0.0;
    }
    if (!ok) continue;
    const Eigen::VectorXd r = smoothing::NormalizedAutocorrelation(res);
    report::Series s;
    s.name = name + " y";
    for (Eigen::Index l = 0; l < std::min<Eigen::Index>(r.size(), kMaxLag + 1); ++l) {
      s.values.push_back(r[l]);
    }
    ac.series.push_back(s);
    if (k >= kDetailLandmarks) continue;
    const json* sig =
        smoothing_report.contains("signals") && smoothing_report["signals"].contains(name)
            ? &smoothing_report["signals"][name]
            : nullptr;
    AddLandmarkDetail(name, y, n, fs_hz, sig, data);
  }
  if (!ac.series.empty()) data->autocorrelation = ac;
}

// Joint angles (deg) and translations (m) of the fitted model, from the .mot file.
void AddJointAngles(const ArtefactLayout& layout, report::ReportData* data) {
  const Table mot = ReadMot(layout.Path(A::kCoordinates));
  report::TimeSeriesGroup g;
  for (Eigen::Index r = 0; r < mot.values.rows(); ++r) g.time_s.push_back(mot.values(r, 0));
  for (std::size_t c = 1; c < mot.column_labels.size(); ++c) {
    const std::string& label = mot.column_labels[c];
    const bool translation = label.size() > 3 && (label.compare(label.size() - 3, 3, "_tx") == 0 ||
                                                  label.compare(label.size() - 3, 3, "_ty") == 0 ||
                                                  label.compare(label.size() - 3, 3, "_tz") == 0);
    report::Series s;
    s.name = label;
    s.unit = translation ? "m" : "deg";
    for (Eigen::Index r = 0; r < mot.values.rows(); ++r) {
      s.values.push_back(mot.values(r, static_cast<Eigen::Index>(c)));
    }
    g.series.push_back(std::move(s));
  }
  if (!g.time_s.empty()) data->joint_angles = std::move(g);
}

// RMS and maximum marker errors of the fit, from the .sto file.
void AddMarkerErrors(const ArtefactLayout& layout, report::ReportData* data) {
  const Table sto = ReadMot(layout.Path(A::kMarkerErrors));
  report::TimeSeriesGroup g;
  for (Eigen::Index r = 0; r < sto.values.rows(); ++r) g.time_s.push_back(sto.values(r, 0));
  for (const char* label : {"marker_error_RMS", "marker_error_max"}) {
    const auto c = sto.FindColumn(label);
    if (!c) continue;
    report::Series s;
    s.name = label;
    s.unit = "m";
    for (Eigen::Index r = 0; r < sto.values.rows(); ++r) {
      s.values.push_back(sto.values(r, static_cast<Eigen::Index>(*c)));
    }
    g.series.push_back(std::move(s));
  }
  if (!g.time_s.empty() && !g.series.empty()) data->marker_errors = std::move(g);
}

}  // namespace

ReportStageResult ReportStage(const Session& session, const ArtefactLayout& layout,
                              const ReportStageOptions& state) {
  auto path = [&](Artefact a) { return layout.Path(a); };
  auto have = [&](Artefact a) { return layout.Exists(a); };
  report::ReportData data = NewReportData(session, state);
  if (have(A::kDiagnosis)) AddDecision(ReadJson(path(A::kDiagnosis)), path(A::kDiagnosis), &data);

  // Residuals per camera and over the image (of the landmarks that went on to smoothing).
  const bool fixed = state.fixed && have(A::kResidualsFixed);
  const Artefact landmarks_file =
      fixed && have(A::kLandmarksFixed) ? A::kLandmarksFixed : A::kLandmarksRaw;
  std::optional<MarkerTrajectories> raw;
  if (have(landmarks_file)) raw = ReadMarkerFile(path(landmarks_file)).data;
  if (raw) AddResiduals(layout, fixed, *raw, &data);

  // Trajectories, residual autocorrelation, spectra, GCV and residual-analysis curves.
  if (raw && have(A::kLandmarksSmoothed) && have(A::kDerivatives)) {
    const MarkerTrajectories sm = ReadMarkerFile(path(A::kLandmarksSmoothed)).data;
    const Table der = ReadCsvTable(path(A::kDerivatives));
    const auto by_samples = AddTrajectories(*raw, sm, der, &data);
    AddResidualDetail(layout, *raw, sm, by_samples, &data);
  }

  // The cameras' timing found from the footage ([sync] auto).
  if (have(A::kSyncReport)) AddSync(ReadJson(path(A::kSyncReport)), &data);

  // Joint angles and marker errors of the fit.
  if (have(A::kCoordinates)) AddJointAngles(layout, &data);
  if (have(A::kMarkerErrors)) AddMarkerErrors(layout, &data);
  report::WriteReportHtml(path(A::kReport), data);
  ReportStageResult out;
  out.plots = static_cast<int>(report::ExpectedPlotCount(data));
  out.summary = std::to_string(report::ExpectedPlotCount(data)) + " plots in " +
                ArtefactLayout::FileName(A::kReport);
  return out;
}

}  // namespace kt::pipeline
