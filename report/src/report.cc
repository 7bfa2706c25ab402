#include "kinetrace/report/report.h"

#include <cmath>
#include <cstdint>
#include <set>
#include <string_view>
#include <utility>

#include "kinetrace/core/json.h"

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "report_assets.h"

namespace kt::report {
namespace {

using nlohmann::json;

// Decimation and rounding of the plotted numbers (see report.h).
class Encoder {
 public:
  Encoder(const ReportOptions& options, std::string file)
      : max_points_(options.max_points_per_series),
        digits_(options.significant_digits),
        file_(std::move(file)) {
    if (max_points_ < 2) Fail("options", "max_points_per_series must be at least 2");
    if (digits_ < 1 || digits_ > 17) Fail("options", "significant_digits must be in 1..17");
  }

  [[noreturn]] void Fail(const std::string& where, const std::string& what) const {
    throw Error::BadInput(file_, "report " + where + ": " + what);
  }

  // Rounds to the configured significant digits; non-finite values become null.
  json Number(double v) const {
    if (!std::isfinite(v)) return nullptr;
    if (v == 0.0) return 0.0;
    const int exponent = static_cast<int>(std::floor(std::log10(std::fabs(v))));
    const int shift = digits_ - 1 - exponent;
    if (shift > 300 || shift < -300) return v;
    if (shift >= 0) {
      const double scale = std::pow(10.0, shift);
      return std::round(v * scale) / scale;
    }
    const double scale = std::pow(10.0, -shift);
    return std::round(v / scale) * scale;
  }

  // Indices of the samples shown for a series of n samples: every k-th from the first, and the
  // last; at most max_points_ of them.
  std::vector<std::size_t> Keep(std::size_t n) const {
    std::vector<std::size_t> keep;
    if (n <= max_points_) {
      keep.resize(n);
      for (std::size_t i = 0; i < n; ++i) keep[i] = i;
      return keep;
    }
    const std::size_t k = (n - 1 + max_points_ - 2) / (max_points_ - 1);
    keep.reserve(max_points_);
    for (std::size_t i = 0; i < n - 1; i += k) keep.push_back(i);
    keep.push_back(n - 1);
    return keep;
  }

  json Values(const std::vector<double>& v, const std::vector<std::size_t>& keep) const {
    json out = json::array();
    for (std::size_t i : keep) out.push_back(Number(v[i]));
    return out;
  }

  json Plain(const std::vector<double>& v) const { return Values(v, Keep(v.size())); }

  void CheckLength(const std::string& where, std::size_t got, std::size_t want) const {
    if (got != want) {
      Fail(where,
           "has " + std::to_string(got) + " values for " + std::to_string(want) + " abscissae");
    }
  }

  void CheckIncreasing(const std::string& where, const std::vector<double>& v, bool strict) const {
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (!std::isfinite(v[i])) Fail(where, "value " + std::to_string(i) + " is not finite");
      if (i > 0 && (strict ? !(v[i] > v[i - 1]) : !(v[i] >= v[i - 1]))) {
        Fail(where, std::string("is not ") + (strict ? "strictly " : "") + "increasing at " +
                        std::to_string(i));
      }
    }
  }

 private:
  std::size_t max_points_;
  int digits_;
  std::string file_;
};

json SeriesList(const Encoder& enc, const std::string& where, const std::vector<Series>& series,
                std::size_t n, const std::vector<std::size_t>& keep) {
  json out = json::array();
  for (const Series& s : series) {
    enc.CheckLength(where + " series '" + s.name + "'", s.values.size(), n);
    out.push_back({{"name", s.name}, {"unit", s.unit}, {"values", enc.Values(s.values, keep)}});
  }
  return out;
}

json CameraResidualsJson(const Encoder& enc, const std::vector<CameraResidualStats>& cams) {
  json rows = json::array();
  for (const CameraResidualStats& c : cams) {
    rows.push_back({{"camera", c.camera},
                    {"bias_x", enc.Number(c.bias_x_px)},
                    {"bias_y", enc.Number(c.bias_y_px)},
                    {"rms", enc.Number(c.rms_px)},
                    {"n", c.observations}});
  }
  return {{"kind", "camera_residuals"}, {"cameras", rows}};
}

json ResidualFieldJson(const Encoder& enc, const ResidualField& f) {
  const std::string where = "residual field of camera '" + f.camera + "'";
  if (!(f.image_width_px > 0 && f.image_height_px > 0 && std::isfinite(f.image_width_px) &&
        std::isfinite(f.image_height_px))) {
    enc.Fail(where, "image size must be positive");
  }
  if (!(f.cell_width_px > 0 && f.cell_height_px > 0 && std::isfinite(f.cell_width_px) &&
        std::isfinite(f.cell_height_px))) {
    enc.Fail(where, "cell size must be positive");
  }
  json x = json::array(), y = json::array(), dx = json::array(), dy = json::array(),
       n = json::array();
  for (const ResidualFieldCell& c : f.cells) {
    x.push_back(enc.Number(c.x_px));
    y.push_back(enc.Number(c.y_px));
    dx.push_back(enc.Number(c.mean_dx_px));
    dy.push_back(enc.Number(c.mean_dy_px));
    n.push_back(c.observations);
  }
  return {{"kind", "residual_field"},
          {"camera", f.camera},
          {"width", enc.Number(f.image_width_px)},
          {"height", enc.Number(f.image_height_px)},
          {"cell_w", enc.Number(f.cell_width_px)},
          {"cell_h", enc.Number(f.cell_height_px)},
          {"x", x},
          {"y", y},
          {"dx", dx},
          {"dy", dy},
          {"n", n}};
}

json AutocorrelationJson(const Encoder& enc, const Autocorrelation& a) {
  if (!(a.lag_step_s > 0) || !std::isfinite(a.lag_step_s)) {
    enc.Fail("autocorrelation", "lag_step_s must be positive");
  }
  if (!(a.tolerance >= 0) || !std::isfinite(a.tolerance)) {
    enc.Fail("autocorrelation", "tolerance must be finite and >= 0");
  }
  std::size_t lags = 0;
  for (const Series& s : a.series) lags = std::max(lags, s.values.size());
  json out = json::array();
  for (const Series& s : a.series) {
    // Shorter series end early: pad with gaps so all share one lag axis.
    std::vector<double> padded = s.values;
    padded.resize(lags, kNoValue);
    out.push_back({{"name", s.name}, {"values", enc.Plain(padded)}});
  }
  std::vector<double> lag_s(lags);
  for (std::size_t k = 0; k < lags; ++k) lag_s[k] = static_cast<double>(k) * a.lag_step_s;
  return {{"kind", "autocorrelation"},
          {"lag_s", enc.Plain(lag_s)},
          {"tolerance", enc.Number(a.tolerance)},
          {"series", out}};
}

json SpectrumJson(const Encoder& enc, const Spectrum& s) {
  const std::string where = "spectrum '" + s.name + "'";
  enc.CheckIncreasing(where + " frequency_hz", s.frequency_hz, true);
  enc.CheckLength(where + " amplitude", s.amplitude.size(), s.frequency_hz.size());
  const auto keep = enc.Keep(s.frequency_hz.size());
  return {{"kind", "spectrum"},
          {"name", s.name},
          {"unit", s.unit},
          {"f", enc.Values(s.frequency_hz, keep)},
          {"a", enc.Values(s.amplitude, keep)},
          {"cutoff", enc.Number(s.cutoff_hz)}};
}

json GcvJson(const Encoder& enc, const GcvCurve& g) {
  const std::string where = "GCV curve '" + g.name + "'";
  enc.CheckIncreasing(where + " parameter", g.parameter, true);
  if (!g.parameter.empty() && !(g.parameter.front() > 0)) {
    enc.Fail(where, "parameters must be positive (log axis)");
  }
  enc.CheckLength(where + " score", g.score.size(), g.parameter.size());
  const auto keep = enc.Keep(g.parameter.size());
  return {{"kind", "gcv"},
          {"name", g.name},
          {"label", g.parameter_label},
          {"p", enc.Values(g.parameter, keep)},
          {"score", enc.Values(g.score, keep)},
          {"chosen", enc.Number(g.chosen)}};
}

json ResidualAnalysisJson(const Encoder& enc, const ResidualAnalysisCurve& r) {
  const std::string where = "residual analysis '" + r.name + "'";
  enc.CheckIncreasing(where + " cutoff_hz", r.cutoff_hz, true);
  enc.CheckLength(where + " rms_residual", r.rms_residual.size(), r.cutoff_hz.size());
  const auto keep = enc.Keep(r.cutoff_hz.size());
  return {{"kind", "residual_analysis"},
          {"name", r.name},
          {"unit", r.unit},
          {"f", enc.Values(r.cutoff_hz, keep)},
          {"rms", enc.Values(r.rms_residual, keep)},
          {"intercept", enc.Number(r.line_intercept)},
          {"slope", enc.Number(r.line_slope_per_hz)},
          {"chosen", enc.Number(r.chosen_cutoff_hz)}};
}

json TrajectoriesJson(const Encoder& enc, const Trajectories& t) {
  enc.CheckIncreasing("trajectories time_s", t.time_s, false);
  const std::size_t n = t.time_s.size();
  const auto keep = enc.Keep(n);
  json markers = json::array();
  for (const MarkerTrajectory& m : t.markers) {
    json marker = {{"name", m.name}};
    const std::pair<const char*, const std::array<std::vector<double>, 3>*> parts[] = {
        {"raw", &m.raw},
        {"smoothed", &m.smoothed},
        {"velocity", &m.velocity},
        {"acceleration", &m.acceleration}};
    for (const auto& [key, axes] : parts) {
      json per_axis = json::array();
      for (int a = 0; a < 3; ++a) {
        const std::vector<double>& v = (*axes)[a];
        if (v.empty()) {
          per_axis.push_back(nullptr);
          continue;
        }
        enc.CheckLength("trajectory of '" + m.name + "' " + key + " axis " + std::to_string(a),
                        v.size(), n);
        per_axis.push_back(enc.Values(v, keep));
      }
      marker[key] = std::move(per_axis);
    }
    markers.push_back(std::move(marker));
  }
  return {{"kind", "trajectories"}, {"t", enc.Values(t.time_s, keep)}, {"markers", markers}};
}

json TimeSeriesJson(const Encoder& enc, const char* kind, const TimeSeriesGroup& g) {
  enc.CheckIncreasing(std::string(kind) + " time_s", g.time_s, false);
  const auto keep = enc.Keep(g.time_s.size());
  return {{"kind", kind},
          {"t", enc.Values(g.time_s, keep)},
          {"series", SeriesList(enc, kind, g.series, g.time_s.size(), keep)}};
}

json VerdictsJson(const std::vector<Verdict>& verdicts) {
  json out = json::array();
  for (const Verdict& v : verdicts) {
    out.push_back({{"subject", v.subject}, {"verdict", v.verdict}, {"why", v.explanation}});
  }
  return out;
}

std::size_t DistinctUnits(const std::vector<Series>& series) {
  std::set<std::string> units;
  for (const Series& s : series) units.insert(s.unit);
  return units.size();
}

json BuildPayload(const ReportData& d, const Encoder& enc) {
  json sections = json::array();
  if (d.decision) {
    sections.push_back({{"kind", "decision"},
                        {"overall", d.decision->overall_verdict},
                        {"summary", d.decision->summary},
                        {"cameras", VerdictsJson(d.decision->cameras)},
                        {"landmarks", VerdictsJson(d.decision->landmarks)}});
  }
  if (!d.camera_residuals.empty()) sections.push_back(CameraResidualsJson(enc, d.camera_residuals));
  for (const ResidualField& f : d.residual_fields) sections.push_back(ResidualFieldJson(enc, f));
  if (d.autocorrelation) sections.push_back(AutocorrelationJson(enc, *d.autocorrelation));
  for (const Spectrum& s : d.spectra) sections.push_back(SpectrumJson(enc, s));
  for (const GcvCurve& g : d.gcv_curves) sections.push_back(GcvJson(enc, g));
  for (const ResidualAnalysisCurve& r : d.residual_analysis) {
    sections.push_back(ResidualAnalysisJson(enc, r));
  }
  if (d.trajectories && !d.trajectories->markers.empty()) {
    sections.push_back(TrajectoriesJson(enc, *d.trajectories));
  }
  if (d.joint_angles && !d.joint_angles->series.empty()) {
    sections.push_back(TimeSeriesJson(enc, "joint_angles", *d.joint_angles));
  }
  if (d.sync_agreement && !d.sync_agreement->series.empty()) {
    sections.push_back(TimeSeriesJson(enc, "sync_agreement", *d.sync_agreement));
  }
  if (d.marker_errors && !d.marker_errors->series.empty()) {
    sections.push_back(TimeSeriesJson(enc, "marker_errors", *d.marker_errors));
  }
  if (!d.timings.empty()) {
    json rows = json::array();
    for (const StageTiming& t : d.timings) {
      rows.push_back(
          {{"stage", t.stage}, {"seconds", enc.Number(t.seconds)}, {"detail", t.detail}});
    }
    sections.push_back({{"kind", "timings"}, {"stages", rows}});
  }
  return {{"notes", d.notes},
          {"expected_plots", ExpectedPlotCount(d)},
          {"sections", std::move(sections)}};
}

// JSON made safe inside <script type="application/json">: '<', '>' and '&' (only ever inside
// strings) become \u escapes, so no "</script>" or "<!--" can end or confuse the element, and
// '/' becomes "\/" so no address ("scheme://") appears in the file.
std::string ScriptSafeJson(const json& j) {
  const std::string raw = kt::json::ToCompactText(j);
  std::string out;
  out.reserve(raw.size() + raw.size() / 16);
  for (char c : raw) {
    switch (c) {
      case '<':
        out += "\\u003c";
        break;
      case '>':
        out += "\\u003e";
        break;
      case '&':
        out += "\\u0026";
        break;
      case '/':
        out += "\\/";
        break;
      default:
        out += c;
    }
  }
  return out;
}

// Text for HTML element content and attribute values.
std::string HtmlEscape(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  for (char c : s) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&#39;";
        break;
      case '/':
        out += "&#47;";
        break;  // no "scheme://" in the file, even from user text
      default:
        out += c;
    }
  }
  return out;
}

}  // namespace

std::size_t ExpectedPlotCount(const ReportData& d) {
  std::size_t n = 0;
  if (!d.camera_residuals.empty()) ++n;
  n += d.residual_fields.size();
  if (d.autocorrelation) ++n;
  n += d.spectra.size() + d.gcv_curves.size() + d.residual_analysis.size();
  if (d.trajectories && !d.trajectories->markers.empty()) n += 3;
  if (d.joint_angles) n += DistinctUnits(d.joint_angles->series);
  if (d.marker_errors) n += DistinctUnits(d.marker_errors->series);
  if (d.sync_agreement && !d.sync_agreement->series.empty()) ++n;
  return n;
}

namespace {

std::string Render(const ReportData& data, const ReportOptions& options, const std::string& file) {
  const Encoder enc(options, file);
  const std::string payload = ScriptSafeJson(BuildPayload(data, enc));
  const std::string_view uplot_js = internal::UplotJs();
  const std::string_view uplot_css = internal::UplotCss();
  const std::string_view report_js = internal::ReportJs();
  const std::string_view report_css = internal::ReportCss();

  std::string meta;
  if (!data.session.empty()) meta += "Session: " + HtmlEscape(data.session);
  if (!data.generated.empty()) {
    if (!meta.empty()) meta += " &middot; ";
    meta += "Generated: " + HtmlEscape(data.generated);
  }

  std::string html;
  html.reserve(payload.size() + uplot_js.size() + uplot_css.size() + report_js.size() +
               report_css.size() + 4096);
  html +=
      "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
      "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
      // Offline by construction: the page may load nothing from anywhere.
      "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; "
      "script-src 'unsafe-inline'; style-src 'unsafe-inline'; img-src data:\">\n"
      "<title>";
  html += HtmlEscape(data.title);
  html += "</title>\n<style>\n";
  html += uplot_css;
  html += "\n</style>\n<style>\n";
  html += report_css;
  html += "\n</style>\n</head>\n<body data-kt-status=\"loading\">\n<header>\n<h1>";
  html += HtmlEscape(data.title);
  html += "</h1>\n<p class=\"kt-meta\">";
  html += meta;
  html +=
      "</p>\n</header>\n"
      "<noscript><p class=\"kt-error\">This report draws its plots with JavaScript; enable it "
      "to see them.</p></noscript>\n"
      "<div id=\"kt-errors\" class=\"kt-error\" hidden></div>\n"
      "<main id=\"kt-main\"></main>\n<footer>Written by kinetrace. Plots drawn with uPlot ";
  html += internal::UplotVersion();
  html +=
      " (MIT licence, embedded).</footer>\n"
      "<script type=\"application/json\" id=\"kt-data\">";
  html += payload;
  html += "</script>\n<script>\n";
  html += uplot_js;
  html += "\n</script>\n<script>\n";
  html += report_js;
  html += "\n</script>\n</body>\n</html>\n";
  return html;
}

}  // namespace

std::string RenderReportHtml(const ReportData& data, const ReportOptions& options) {
  return Render(data, options, "");
}

void WriteReportHtml(const std::string& path, const ReportData& data,
                     const ReportOptions& options) {
  const std::string html = Render(data, options, path);
  WriteFileAtomically(path, html);
}

}  // namespace kt::report
