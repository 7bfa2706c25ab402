// The diagnosis report JSON (keys documented in diagnose.h).
#include <cmath>
#include "kinetrace/core/error.h"
#include "kinetrace/core/json.h"

#include "kinetrace/core/io/file_util.h"
#include "kinetrace/reconstruct/diagnose.h"

namespace kt::reconstruct {
namespace {

using nlohmann::json;

json Number(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

template <typename V>
json Vector(const V& v) {
  json a = json::array();
  for (int i = 0; i < v.size(); ++i) a.push_back(Number(v[i]));
  return a;
}

const char* VerdictText(bool systematic) { return ToString(VerdictOf(systematic)); }

// Every kind in the report goes through here: its ToString spelling, null for kNone.
json Kind(ErrorKind kind) {
  return kind == ErrorKind::kNone ? json(nullptr) : json(ToString(kind));
}

// A camera's noise model: σ, the ratio to the other cameras, lag-1 and its cells (an open upper
// end is null).
json NoiseModel(const CameraDiagnosis& c) {
  json cells = json::array();
  for (const NoiseCell& n : c.noise_cells) {
    cells.push_back({{"tag_px", {Number(n.tag_px_min), Number(n.tag_px_max)}},
                     {"speed_px_per_frame", {Number(n.speed_min), Number(n.speed_max)}},
                     {"pooled", n.pooled},
                     {"observations", n.observations},
                     {"sigma_px", Number(n.sigma_px)}});
  }
  return {{"sigma_px", Number(c.noise_sigma_px)},
          {"ratio", Number(c.noise_ratio)},
          {"ratio_se", Number(c.noise_ratio_se)},
          {"lag1", Number(c.noise_lag1)},
          {"cells", cells}};
}

}  // namespace

std::string DiagnosisJson(const Diagnosis& d) {
  json j;
  j["overall"] = ToString(VerdictOf(d));
  json kinds = json::array();
  for (ErrorKind k : d.kinds) kinds.push_back(Kind(k));  // never kNone
  j["kinds"] = kinds;
  j["findings"] = d.findings;
  j["noise_px"] = Number(d.noise_px);
  j["noise_px_estimated"] = Number(d.noise_px_estimated);
  j["noise_points"] = d.noise_points;
  j["scale"] = {{"relative_bias", Number(d.scale_bias)},
                {"relative_bias_se", Number(d.scale_bias_se)},
                {"relative_slope_per_m", Vector(d.scale_slope)}};
  j["tests"] = d.tests;
  j["test_alpha"] = Number(d.threshold_alpha);
  j["seconds"] = Number(d.seconds);
  json cams = json::array();
  for (const CameraDiagnosis& c : d.cameras) {
    cams.push_back({{"name", c.name},
                    {"verdict", ToString(VerdictOf(c))},
                    {"kind", Kind(c.kind)},
                    {"magnitude", Number(c.magnitude)},
                    {"bias_px", Vector(c.bias_px)},
                    {"bias_se_px", Vector(c.bias_se_px)},
                    {"held_out_rms_px", Number(c.held_out_rms_px)},
                    {"time_offset_ms", Number(c.time_offset_ms)},
                    {"time_offset_se_ms", Number(c.time_offset_se_ms)},
                    {"held_out_time_offset_ms", Number(c.held_out_time_offset_ms)},
                    {"held_out_time_offset_se_ms", Number(c.held_out_time_offset_se_ms)},
                    {"line_delay_us", Number(c.line_delay_us)},
                    {"line_delay_se_us", Number(c.line_delay_se_us)},
                    {"line_delay_effect_px", Number(c.line_delay_effect_px)},
                    {"line_delay_unique_px", Number(c.line_delay_unique_px)},
                    {"effect_px", Number(c.effect_px)},
                    {"rotation_deg", Vector(c.rotation_deg)},
                    {"offset_px", Vector(c.offset_px)},
                    {"kind_ambiguous", c.kind_ambiguous},
                    {"shift_px", Vector(c.shift_px)},
                    {"equivalent_rotation_deg", Number(c.equivalent_rotation_deg)},
                    {"roll_deg", Number(c.roll_deg)},
                    {"pose_effect_px", Number(c.pose_effect_px)},
                    {"explained_px", Number(c.explained_px)},
                    {"grid_max_px", Number(c.grid_max_px)},
                    {"outlier_fraction", Number(c.outlier_fraction)},
                    {"noise", NoiseModel(c)},
                    {"observations", c.observations},
                    {"joint_observations", c.joint_observations},
                    {"reasons", c.reasons}});
  }
  j["cameras"] = cams;
  json lms = json::array();
  for (const LandmarkDiagnosis& l : d.landmarks) {
    lms.push_back({{"name", l.name},
                   {"verdict", ToString(VerdictOf(l))},
                   {"kind", Kind(l.kind)},
                   {"noise_sigma_m", Number(l.noise_sigma_m)},
                   {"noise_sigma_px", Number(l.noise_sigma_px)},
                   {"lag1_autocorr", Number(l.lag1_autocorr)},
                   {"chi2_ratio", Number(l.chi2_ratio)},
                   {"outlier_fraction", Number(l.outlier_fraction)},
                   {"samples", l.samples},
                   {"reasons", l.reasons}});
  }
  j["landmarks"] = lms;
  json dists = json::array();
  for (const DistanceDiagnosis& x : d.distances) {
    dists.push_back({{"pair", x.pair},
                     {"expected_m", Number(x.expected_m)},
                     {"bias_m", Number(x.bias_m)},
                     {"sd_m", Number(x.sd_m)},
                     {"samples", x.samples},
                     {"effective_samples", Number(x.effective_samples)},
                     {"slope_m_per_m", Vector(x.slope)},
                     {"verdict", VerdictText(x.systematic)},
                     {"kind", Kind(x.kind)},
                     {"reasons", x.reasons}});
  }
  j["distances"] = dists;
  json wins = json::array();
  for (const WindowDiagnosis& w : d.windows) {
    wins.push_back({{"first_frame", w.first_frame},
                    {"last_frame", w.last_frame},
                    {"start_s", Number(w.start_s)},
                    {"end_s", Number(w.end_s)},
                    {"verdict", VerdictText(w.systematic)},
                    {"kind", Kind(w.kind)},
                    {"camera", w.camera.empty() ? json(nullptr) : json(w.camera)},
                    {"magnitude", Number(w.magnitude)},
                    {"reasons", w.reasons}});
  }
  j["windows"] = wins;
  return kt::json::ToText(j);
}

void WriteDiagnosisJson(const std::string& path, const Diagnosis& diagnosis) {
  WriteFileAtomically(path, DiagnosisJson(diagnosis));
}

const char* ToString(Verdict verdict) {
  switch (verdict) {
    case Verdict::kRandom:
      return "random";
    case Verdict::kSystematic:
      return "systematic";
    case Verdict::kInsufficient:
      return "insufficient";
  }
  return "?";
}

Verdict VerdictFromString(std::string_view text) {
  if (text == "random") return Verdict::kRandom;
  if (text == "systematic") return Verdict::kSystematic;
  if (text == "insufficient") return Verdict::kInsufficient;
  throw Error::BadInput(
      "", "unknown verdict '" + std::string(text) + "' (random, systematic, insufficient)");
}

}  // namespace kt::reconstruct
