// The smooth stage: smoothing::SmoothTrajectories on the landmarks chosen by the decision
// stage, with its artefacts.
#include <algorithm>
#include <filesystem>
#include <iomanip>
#include <limits>
#include <map>
#include <sstream>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/csv_table.h"
#include "kinetrace/core/io/marker_file.h"
#include "kinetrace/core/json.h"
#include "kinetrace/pipeline/stages.h"
#include "stage_util.h"

namespace kt::pipeline {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Per landmark noise σ (m) from diagnosis.json (`landmarks[].noise_sigma_m`); empty if absent.
std::map<std::string, double> NoiseSigmas(const std::string& diagnosis_path) {
  std::map<std::string, double> out;
  if (!fs::exists(diagnosis_path)) return out;
  const json j = ReadJsonFile(diagnosis_path);
  if (!j.contains("landmarks") || !j["landmarks"].is_array()) return out;
  for (const json& l : j["landmarks"]) {
    if (l.contains("name") && l.contains("noise_sigma_m") && l["noise_sigma_m"].is_number()) {
      out[l["name"].get<std::string>()] = l["noise_sigma_m"].get<double>();
    }
  }
  return out;
}

// The markers `markers` of `data` (samples as they are).
MarkerTrajectories Subset(const MarkerTrajectories& data, const std::vector<std::size_t>& markers) {
  std::vector<std::string> names;
  for (std::size_t m : markers) names.push_back(data.marker_names()[m]);
  MarkerTrajectories sub(data.num_frames(), names, data.time_base());
  for (std::size_t k = 0; k < markers.size(); ++k) {
    for (std::size_t f = 0; f < data.num_frames(); ++f) {
      if (!data.valid(f, markers[k])) continue;
      sub.SetSample(f, k, data.position(f, markers[k]), data.residual(f, markers[k]),
                    data.camera_mask(f, markers[k]));
    }
  }
  return sub;
}

// The landmarks to smooth (`chosen`, with their variances in the variance mode): enough samples
// for the spline's order and, in the variance mode, a noise estimate; the others get a note in
// `per_marker`.
void ChooseLandmarks(const MarkerTrajectories& data, const smoothing::SeriesSmoothingOptions& base,
                     bool variance_from_diagnosis, const std::map<std::string, double>& sigma,
                     json* per_marker, std::vector<std::size_t>* chosen,
                     std::vector<double>* variance) {
  const std::size_t nf = data.num_frames(), nm = data.num_markers();
  for (std::size_t m = 0; m < nm; ++m) {
    const std::string& name = data.marker_names()[m];
    std::size_t valid = 0;
    for (std::size_t f = 0; f < nf; ++f) valid += data.valid(f, m) ? 1 : 0;
    if (valid < 2u * static_cast<std::size_t>(base.spline.m) + 2) {
      (*per_marker)[name] = {{"note", "too few samples (" + std::to_string(valid) + ")"}};
      continue;
    }
    if (variance_from_diagnosis) {
      const auto it = sigma.find(name);
      if (it == sigma.end() || !(it->second > 0.0)) {
        (*per_marker)[name] = {{"note", "no noise estimate from diagnose"}};
        continue;
      }
      variance->push_back(it->second * it->second);
    }
    chosen->push_back(m);
  }
}

// Smooths the `chosen` landmarks in one call (markers in parallel), or one call per landmark
// when each has its own variance; `where` maps a marker to its (result, marker) index.
std::vector<smoothing::TrajectorySmoothingResult> SmoothChosen(
    const MarkerTrajectories& data, const smoothing::SeriesSmoothingOptions& base,
    bool variance_from_diagnosis, const std::vector<std::size_t>& chosen,
    const std::vector<double>& variance, std::vector<std::pair<std::size_t, std::size_t>>* where) {
  std::vector<smoothing::TrajectorySmoothingResult> results;
  if (variance_from_diagnosis) {
    for (std::size_t k = 0; k < chosen.size(); ++k) {
      smoothing::SeriesSmoothingOptions o = base;
      o.spline.value = variance[k];
      results.push_back(smoothing::SmoothTrajectories(Subset(data, {chosen[k]}), o));
      (*where)[chosen[k]] = {k, 0};
    }
  } else if (!chosen.empty()) {
    results.push_back(smoothing::SmoothTrajectories(Subset(data, chosen), base));
    for (std::size_t k = 0; k < chosen.size(); ++k) (*where)[chosen[k]] = {0, k};
  }
  return results;
}

// Copies the smoothed positions and derivatives of the `chosen` landmarks into `pos` / `deriv`,
// their reports into `per_marker` and their main cutoffs into `cutoffs`; returns the number
// of landmarks with any smoothed sample.
int CollectSmoothed(const MarkerTrajectories& data, const std::vector<std::size_t>& chosen,
                    const std::vector<smoothing::TrajectorySmoothingResult>& results,
                    const std::vector<std::pair<std::size_t, std::size_t>>& where,
                    MarkerTrajectories* pos, std::vector<MarkerTrajectories>* deriv,
                    json* per_marker, std::vector<double>* cutoffs) {
  const std::size_t nf = data.num_frames();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  int smoothed_markers = 0;
  for (std::size_t m : chosen) {
    const smoothing::TrajectorySmoothingResult& r = results[where[m].first];
    const std::size_t k = where[m].second;
    bool any = false;
    for (std::size_t f = 0; f < nf; ++f) {
      if (!r.positions.valid(f, k)) continue;
      const std::uint64_t mask = r.positions.camera_mask(f, k);
      pos->SetSample(f, m, r.positions.position(f, k), nan, mask);
      for (int d = 0; d < 2; ++d) {
        (*deriv)[d].SetSample(f, m, r.derivatives[d].position(f, k), nan, mask);
      }
      any = true;
    }
    smoothed_markers += any ? 1 : 0;
    json jm;
    const std::vector<smoothing::SeriesReport>& reports = r.reports[k];
    if (!reports.empty() && reports[0].main_segment >= 0) {
      const smoothing::SegmentReport& seg =
          reports[0].segments[static_cast<std::size_t>(reports[0].main_segment)];
      jm["cutoff_hz"] = kt::json::Number(seg.cutoff_hz);
      cutoffs->push_back(seg.cutoff_hz);
      if (seg.spline) {
        jm["p"] = seg.spline->p;
        jm["gcv"] = seg.spline->gcv;
        jm["msr"] = seg.spline->msr;
        jm["dof_residual"] = seg.spline->dof_residual;
        jm["mse_estimate"] = seg.spline->mse_estimate;
        jm["variance_gm"] = seg.spline->variance_gm;
        jm["gcv_curve"] = {{"p", seg.spline->gcv_curve.x}, {"gcv", seg.spline->gcv_curve.y}};
      }
      jm["segments"] = reports[0].segments.size();
    }
    (*per_marker)[data.marker_names()[m]] = jm;
  }
  return smoothed_markers;
}

// Writes derivatives.csv: t, then per landmark x y z vx vy vz ax ay az (m, m/s, m/s²) — the
// layout of a synthetic session's truth/derivatives.csv.
void WriteDerivativesCsv(const ArtefactLayout& layout, const MarkerTrajectories& data,
                         const MarkerTrajectories& pos,
                         const std::vector<MarkerTrajectories>& deriv) {
  const std::size_t nf = data.num_frames(), nm = data.num_markers();
  const double nan = std::numeric_limits<double>::quiet_NaN();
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
    table.values(i, 0) = data.time_base().time_s(f);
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
  WriteCsvTable(layout.Path(Artefact::kDerivatives), table);
}

// The stage result: counts, median cutoff (sorts `cutoffs`) and the one-line summary.
SmoothStageResult SmoothSummary(const Session& session, std::size_t nm, int smoothed_markers,
                                std::vector<double> cutoffs) {
  SmoothStageResult out;
  out.smoothed_landmarks = smoothed_markers;
  out.landmarks = static_cast<int>(nm);
  std::ostringstream os;
  os << smoothed_markers << " of " << nm << " landmarks smoothed (" << session.smoothing_method;
  if (session.smoothing_method == "spline") {
    os << " m=" << session.smoothing_m << ", " << session.smoothing_mode;
  }
  if (!cutoffs.empty()) {
    std::sort(cutoffs.begin(), cutoffs.end());
    out.median_cutoff_hz = cutoffs[cutoffs.size() / 2];
    os << ", median cutoff " << std::fixed << std::setprecision(1) << *out.median_cutoff_hz
       << " Hz";
  }
  os << ")";
  out.summary = os.str();
  return out;
}

}  // namespace

smoothing::SeriesSmoothingOptions SessionSmoothingOptions(const Session& s) {
  smoothing::SeriesSmoothingOptions o;
  o.method = smoothing::MethodFromString(s.smoothing_method);
  o.spline.m = s.smoothing_m;
  o.spline.mode = smoothing::SplineModeFromString(s.smoothing_mode);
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

SmoothStageResult SmoothStage(const Session& session, const ArtefactLayout& layout,
                              const SmoothStageOptions& options) {
  const MarkerTrajectories data = ReadMarkerFile(layout.Path(options.input)).data;
  smoothing::SeriesSmoothingOptions base = SessionSmoothingOptions(session);
  base.threads = options.threads;
  std::map<std::string, double> sigma;
  const bool variance_from_diagnosis = base.method == smoothing::Method::kSpline &&
                                       base.spline.mode == smoothing::SplineMode::kGivenVariance &&
                                       !session.smoothing_value;
  if (variance_from_diagnosis) {
    sigma = NoiseSigmas(layout.Path(Artefact::kDiagnosis));
    if (sigma.empty()) {
      throw Error::BadInput(layout.Path(Artefact::kDiagnosis),
                            "smoothing mode 'variance' without a value needs the noise σ per "
                            "landmark from the diagnose stage");
    }
  }
  const std::size_t nf = data.num_frames(), nm = data.num_markers();
  json per_marker = json::object();

  // The landmarks to smooth, smoothed in one call (markers in parallel), or one call per
  // landmark when each has its own variance.
  std::vector<std::size_t> chosen;
  std::vector<double> variance;
  ChooseLandmarks(data, base, variance_from_diagnosis, sigma, &per_marker, &chosen, &variance);
  std::vector<std::pair<std::size_t, std::size_t>> where(nm, {0, 0});  // (result, marker)
  const std::vector<smoothing::TrajectorySmoothingResult> results =
      SmoothChosen(data, base, variance_from_diagnosis, chosen, variance, &where);

  MarkerTrajectories pos(nf, data.marker_names(), data.time_base());
  std::vector<MarkerTrajectories> deriv(2, pos);
  std::vector<double> cutoffs;
  const int smoothed_markers =
      CollectSmoothed(data, chosen, results, where, &pos, &deriv, &per_marker, &cutoffs);
  MarkerFileWriteOptions w;
  w.unit = LengthUnit::kMillimetre;
  WriteMarkerFile(layout.Path(Artefact::kLandmarksSmoothed), pos, w);
  WriteMarkerFile(layout.Path(Artefact::kLandmarksSmoothedTrc), pos, w);
  WriteDerivativesCsv(layout, data, pos, deriv);
  json j;
  j["input"] = ArtefactLayout::FileName(options.input);
  j["method"] = session.smoothing_method;
  j["m"] = session.smoothing_m;
  j["mode"] = session.smoothing_mode;
  j["joint"] = session.smoothing_joint;
  j["variance_from_diagnosis"] = variance_from_diagnosis;
  j["signals"] = per_marker;
  WriteJsonFile(layout.Path(Artefact::kSmoothingReport), j);

  return SmoothSummary(session, nm, smoothed_markers, std::move(cutoffs));
}

}  // namespace kt::pipeline
