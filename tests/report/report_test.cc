#include "kinetrace/report/report.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numbers>
#include <string>

#include <nlohmann/json.hpp>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "test_support.h"

namespace kt::report {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr char kChromium[] = "/usr/bin/chromium";

std::vector<double> Times(std::size_t n, double rate_hz) {
  std::vector<double> t(n);
  for (std::size_t i = 0; i < n; ++i) t[i] = static_cast<double>(i) / rate_hz;
  return t;
}

// Closed-form marker motion: x = a sin(w t + phase), y = a cos(w t), z = 1 + 0.1 sin(2 w t);
// raw = that plus a deterministic 25 Hz ripple of 1 mm.
MarkerTrajectory Marker(const std::string& name, const std::vector<double>& t, double a, double w,
                        double phase) {
  MarkerTrajectory m;
  m.name = name;
  for (int axis = 0; axis < 3; ++axis) {
    m.raw[axis].resize(t.size());
    m.smoothed[axis].resize(t.size());
    m.velocity[axis].resize(t.size());
    m.acceleration[axis].resize(t.size());
  }
  for (std::size_t i = 0; i < t.size(); ++i) {
    const double s = std::sin(w * t[i] + phase), c = std::cos(w * t[i] + phase);
    const double c0 = std::cos(w * t[i]), s0 = std::sin(w * t[i]);
    const double s2 = std::sin(2 * w * t[i]), c2 = std::cos(2 * w * t[i]);
    const double pos[3] = {a * s, a * c0, 1 + 0.1 * s2};
    const double vel[3] = {a * w * c, -a * w * s0, 0.2 * w * c2};
    const double acc[3] = {-a * w * w * s, -a * w * w * c0, -0.4 * w * w * s2};
    const double ripple = 1e-3 * std::sin(2 * kPi * 25 * t[i]);
    for (int axis = 0; axis < 3; ++axis) {
      m.smoothed[axis][i] = pos[axis];
      m.raw[axis][i] = pos[axis] + ripple;
      m.velocity[axis][i] = vel[axis];
      m.acceleration[axis][i] = acc[axis];
    }
  }
  return m;
}

// A report with every section filled from closed forms. `cameras` residual fields, `markers`
// trajectories of `frames` samples at 60 Hz, `coordinates` joint coordinates (the last one in m).
ReportData FullReport(int cameras, int markers, std::size_t frames, int coordinates) {
  ReportData d;
  d.title = "Walking trial 03 </script><script>throw 1</script>";
  d.session = "lab/session_03.toml";
  d.generated = "2026-12-13 by kinetrace test";
  d.notes = {"Closed-form data for the report test.",
             "A note with <b>markup</b> & ampersands </script><!-- <script>."};

  Decision decision;
  decision.overall_verdict = "random";
  decision.summary = "The residuals are white noise of 0.3 px; smoothing used the given variance.";
  for (int c = 0; c < cameras; ++c) {
    decision.cameras.push_back({"cam" + std::to_string(c), c == 2 ? "systematic" : "random",
                                c == 2 ? "bias 0.8 px against RMS 0.3 px" : "bias within noise"});
  }
  decision.landmarks.push_back({"RASI", "random", "autocorrelation inside the band"});
  decision.landmarks.push_back({"LHEE", "insufficient data", "visible in 2 cameras only"});
  d.decision = decision;

  for (int c = 0; c < cameras; ++c) {
    d.camera_residuals.push_back({"cam" + std::to_string(c), 0.1 * c, -0.05 * c, 0.3 + 0.01 * c,
                                  static_cast<std::size_t>(1000 + c)});
    ResidualField f;
    f.camera = "cam" + std::to_string(c);
    f.image_width_px = 1280;
    f.image_height_px = 720;
    f.cell_width_px = 160;
    f.cell_height_px = 120;
    for (int gy = 0; gy < 6; ++gy) {
      for (int gx = 0; gx < 8; ++gx) {
        const double x = 80 + 160 * gx, y = 60 + 120 * gy;
        // A rotation about the image centre: residual = 1e-3 * (-(y - cy), x - cx).
        f.cells.push_back(
            {x, y, -1e-3 * (y - 360), 1e-3 * (x - 640), static_cast<std::size_t>(10 + gx + gy)});
      }
    }
    d.residual_fields.push_back(f);
  }

  Autocorrelation ac;
  ac.lag_step_s = 1.0 / 60;
  ac.tolerance = 1.96 / std::sqrt(static_cast<double>(frames));
  for (int s = 0; s < 3; ++s) {
    Series series{"cam" + std::to_string(s), "", {}};
    for (int k = 0; k < 30; ++k) series.values.push_back(std::exp(-k / (1.0 + s)));
    ac.series.push_back(series);
  }
  d.autocorrelation = ac;

  for (int s = 0; s < 2; ++s) {
    Spectrum sp;
    sp.name = s == 0 ? "RASI x" : "LHEE z";
    for (int k = 0; k <= 90; ++k) {
      const double f = k * 30.0 / 90;
      sp.frequency_hz.push_back(f);
      sp.amplitude.push_back(0.05 / (1 + std::pow(f / 3, 4)) + 1e-5);  // first value > 0
    }
    sp.cutoff_hz = 6 + s;
    d.spectra.push_back(sp);

    GcvCurve g;
    g.name = sp.name;
    for (int k = 0; k < 40; ++k) {
      const double p = std::pow(10.0, -8 + 0.2 * k);
      g.parameter.push_back(p);
      const double lp = std::log10(p) + 4;
      g.score.push_back(1e-6 * (1 + lp * lp));
    }
    g.chosen = 1e-4;
    d.gcv_curves.push_back(g);

    ResidualAnalysisCurve r;
    r.name = sp.name;
    for (int k = 1; k <= 30; ++k) {
      const double f = k;
      r.cutoff_hz.push_back(f);
      r.rms_residual.push_back(2e-3 * std::exp(-f / 3) + 1e-3 * (1 - f / 60));
    }
    r.line_intercept = 1e-3;
    r.line_slope_per_hz = -1e-3 / 60;
    r.chosen_cutoff_hz = 6.5;
    d.residual_analysis.push_back(r);
  }

  Trajectories tr;
  tr.time_s = Times(frames, 60);
  for (int m = 0; m < markers; ++m) {
    tr.markers.push_back(Marker("M" + std::to_string(m), tr.time_s, 0.2 + 0.001 * m,
                                2 * kPi * (0.8 + 0.01 * m), 0.1 * m));
  }
  d.trajectories = tr;

  TimeSeriesGroup ja;
  ja.time_s = tr.time_s;
  for (int q = 0; q < coordinates; ++q) {
    const bool translation = q == coordinates - 1;
    Series s{"q" + std::to_string(q), translation ? "m" : "deg", {}};
    for (double t : ja.time_s) {
      s.values.push_back(translation ? 0.9 + 0.01 * t : 30 * std::sin(2 * kPi * t + q));
    }
    ja.series.push_back(s);
  }
  d.joint_angles = ja;

  TimeSeriesGroup me;
  me.time_s = tr.time_s;
  for (int m = 0; m < std::min(markers, 3); ++m) {
    Series s{"M" + std::to_string(m), "m", {}};
    for (double t : me.time_s) s.values.push_back(0.004 + 0.001 * std::sin(3 * t + m));
    me.series.push_back(s);
  }
  d.marker_errors = me;

  // The sync's agreement curves: one chart, a camera per series (with a gap where too few points
  // were shared).
  TimeSeriesGroup sy;
  for (int k = -30; k <= 30; ++k) sy.time_s.push_back(k / 60.0);
  for (int c = 1; c < 3; ++c) {
    Series s{"cam_" + std::to_string(c), "px", {}};
    for (std::size_t k = 0; k < sy.time_s.size(); ++k) {
      s.values.push_back(k < 3 ? kNoValue
                               : std::min(6.0, 0.2 + std::abs(sy.time_s[k] - 0.1 * c) * 40));
    }
    sy.series.push_back(s);
  }
  d.sync_agreement = sy;

  d.timings = {{"calibrate", 3.2, "4 cameras"},
               {"reconstruct", 1.5, "180 frames"},
               {"smooth", 0.25, "GCV"},
               {"fit", 0.8, "21 coordinates"}};
  return d;
}

// Charts the FullReport calls for, counted by hand: camera bars 1, one field per camera,
// autocorrelation 1, 2 spectra + 2 GCV + 2 residual analyses, trajectories 3, joint
// coordinates 2 (deg and m), marker errors 1.
int HandCountedPlots(int cameras) { return 1 + cameras + 1 + 2 + 2 + 2 + 3 + 2 + 1 + 1; }

std::size_t Count(const std::string& haystack, const std::string& needle) {
  std::size_t n = 0;
  for (std::size_t pos = haystack.find(needle); pos != std::string::npos;
       pos = haystack.find(needle, pos + 1)) {
    ++n;
  }
  return n;
}

nlohmann::json Payload(const std::string& html) {
  const std::string open = "<script type=\"application/json\" id=\"kt-data\">";
  const std::size_t begin = html.find(open);
  EXPECT_NE(begin, std::string::npos);
  const std::size_t start = begin + open.size();
  const std::size_t end = html.find("</script>", start);
  EXPECT_NE(end, std::string::npos);
  return nlohmann::json::parse(html.substr(start, end - start));
}

// Puts `payload` back into the report in place of its data (made safe for <script> as the
// writer does).
void ReplacePayload(std::string& html, const nlohmann::json& payload) {
  const std::string open = "<script type=\"application/json\" id=\"kt-data\">";
  const std::size_t start = html.find(open) + open.size();
  const std::size_t end = html.find("</script>", start);
  std::string text;
  for (char c : payload.dump()) {
    if (c == '<') {
      text += "\\u003c";
    } else {
      text += c;
    }
  }
  html.replace(start, end - start, text);
}

struct BrowserResult {
  std::string status;
  int plots = -1;
  int expected = -1;
  int errors = -1;
  std::string trajectory;  // "<marker> <axis>" shown in the trajectory charts
  std::string dom;
};

std::string Attribute(const std::string& tag, const std::string& name) {
  const std::string key = name + "=\"";
  const std::size_t pos = tag.find(key);
  if (pos == std::string::npos) return "";
  const std::size_t start = pos + key.size();
  return tag.substr(start, tag.find('"', start) - start);
}

// Loads `html_path` in headless Chromium and reads the status the page put on <body>.
BrowserResult LoadInChromium(const std::string& html_path, const testing::TempDir& dir,
                             const std::string& fragment = "") {
  BrowserResult r;
  static int runs = 0;  // a fresh, empty profile for every start
  const std::string profile = dir.file("chromium-profile-" + std::to_string(++runs));
  std::filesystem::create_directories(profile);
  const std::string dom_path = dir.file("dom.html");
  const std::string command =
      std::string("timeout 120 ") + kChromium +
      " --headless --no-sandbox --disable-gpu --disable-quic --no-first-run"
      " --disable-background-networking --disable-component-update --disable-sync"
      " --user-data-dir='" +
      profile + "' --virtual-time-budget=10000 --dump-dom 'file://" + html_path + fragment +
      "' > '" + dom_path + "' 2> '" + dir.file("chromium.log") + "'";
  const int rc = std::system(command.c_str());
  EXPECT_EQ(rc, 0) << "chromium failed: " << command << "\n"
                   << ReadFileToString(dir.file("chromium.log"));
  r.dom = ReadFileToString(dom_path);
  const std::size_t body = r.dom.find("<body");
  if (body == std::string::npos) return r;
  const std::string tag = r.dom.substr(body, r.dom.find('>', body) - body);
  r.status = Attribute(tag, "data-kt-status");
  auto number = [&](const char* name) {
    const std::string v = Attribute(tag, name);
    return v.empty() ? -1 : std::stoi(v);
  };
  r.plots = number("data-kt-plots");
  r.expected = number("data-kt-expected");
  r.errors = number("data-kt-errors");
  r.trajectory = Attribute(tag, "data-kt-trajectory");
  return r;
}

bool HaveChromium() {
  if (std::filesystem::exists(kChromium)) return true;
  ADD_FAILURE() << kChromium << " is missing: the report test loads the page in Debian's "
                << "chromium. Run scripts/install-deps.sh (as root) to install it.";
  return false;
}

TEST(ReportHtml, IsSelfContainedAndEscapesText) {
  const ReportData data = FullReport(4, 3, 180, 5);
  const std::string html = RenderReportHtml(data);
  EXPECT_EQ(Count(html, "http://"), 0u);
  EXPECT_EQ(Count(html, "https://"), 0u);
  EXPECT_EQ(Count(html, "://"), 0u);
  EXPECT_EQ(Count(html, "<script src"), 0u);
  EXPECT_EQ(Count(html, "<link"), 0u);
  EXPECT_EQ(Count(html, "url("), 0u);
  // Exactly our three script elements: the title's "</script><script>" never appears raw.
  EXPECT_EQ(Count(html, "<script"), 3u);
  EXPECT_EQ(Count(html, "</script>"), 3u);
  EXPECT_NE(html.find("Walking trial 03 &lt;&#47;script&gt;"), std::string::npos);
  // uPlot and our script are inlined.
  EXPECT_NE(html.find("var uPlot="), std::string::npos);
  EXPECT_NE(html.find("window.ktReport"), std::string::npos);
  EXPECT_NE(html.find("Permission is hereby granted"), std::string::npos);  // uPlot's licence
}

// The embedded assets are the source files byte for byte (the cmake -P embedding is exact).
TEST(ReportHtml, EmbedsTheReportScriptAndStyleExactly) {
  const std::string html = RenderReportHtml(ReportData{});
  const std::string js = ReadFileToString(std::string(KT_SOURCE_DIR) + "/report/web/report.js");
  const std::string css = ReadFileToString(std::string(KT_SOURCE_DIR) + "/report/web/report.css");
  ASSERT_GT(js.size(), 1000u);
  EXPECT_NE(html.find("<script>\n" + js + "\n</script>"), std::string::npos);
  EXPECT_NE(html.find("<style>\n" + css + "\n</style>"), std::string::npos);
}

TEST(ReportHtml, PayloadCarriesTheData) {
  const ReportData data = FullReport(4, 3, 180, 5);
  const nlohmann::json p = Payload(RenderReportHtml(data));
  EXPECT_EQ(p["expected_plots"].get<int>(), HandCountedPlots(4));
  EXPECT_EQ(ExpectedPlotCount(data), static_cast<std::size_t>(HandCountedPlots(4)));
  EXPECT_EQ(p["notes"][1].get<std::string>(),
            "A note with <b>markup</b> & ampersands </script><!-- <script>.");
  int fields = 0, sync = 0;
  for (const auto& s : p["sections"]) {
    const std::string kind = s["kind"];
    if (kind == "residual_field") {
      ++fields;
      EXPECT_EQ(s["x"].size(), 48u);
      // Cell (gx=0, gy=0): centre (80, 60), residual (-1e-3 * (60 - 360), 1e-3 * (80 - 640)).
      EXPECT_DOUBLE_EQ(s["dx"][0].get<double>(), 0.3);
      EXPECT_DOUBLE_EQ(s["dy"][0].get<double>(), -0.56);
    }
    if (kind == "trajectories") {
      ASSERT_EQ(s["t"].size(), 180u);
      EXPECT_DOUBLE_EQ(s["t"][60].get<double>(), 1.0);
      // Smoothed x of M0 at t = 1 s: 0.2 sin(2 pi 0.8) rounded to 6 significant digits.
      const double want = 0.2 * std::sin(2 * kPi * 0.8);
      EXPECT_NEAR(s["markers"][0]["smoothed"][0][60].get<double>(), want, 5e-7);
      EXPECT_NE(s["markers"][0]["smoothed"][0][60].get<double>(), want);  // it was rounded
    }
    if (kind == "decision") {
      EXPECT_EQ(s["cameras"][2]["verdict"], "systematic");
    }
    if (kind == "sync_agreement") {
      ++sync;
      ASSERT_EQ(s["t"].size(), 61u);
      ASSERT_EQ(s["series"].size(), 2u);
      EXPECT_TRUE(s["series"][0]["values"][0].is_null());
      EXPECT_EQ(s["series"][1]["name"], "cam_2");
    }
  }
  EXPECT_EQ(fields, 4);
  EXPECT_EQ(sync, 1);
}

TEST(ReportHtml, LongSeriesAreDecimatedKeepingBothEnds) {
  ReportData data;
  TimeSeriesGroup g;
  g.time_s = Times(10001, 1000);
  Series s{"ramp", "m", {}};
  for (double t : g.time_s) s.values.push_back(2 * t);
  g.series.push_back(s);
  data.marker_errors = g;
  ReportOptions options;
  options.max_points_per_series = 1000;
  const nlohmann::json p = Payload(RenderReportHtml(data, options));
  const auto& t = p["sections"][0]["t"];
  const auto& v = p["sections"][0]["series"][0]["values"];
  ASSERT_EQ(t.size(), v.size());
  EXPECT_LE(t.size(), 1000u);
  EXPECT_GE(t.size(), 900u);
  EXPECT_DOUBLE_EQ(t.front().get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(t.back().get<double>(), 10.0);
  for (std::size_t i = 0; i < t.size(); ++i) {
    EXPECT_NEAR(v[i].get<double>(), 2 * t[i].get<double>(), 1e-9);
  }
}

TEST(ReportHtml, NanBecomesAGap) {
  ReportData data;
  TimeSeriesGroup g;
  g.time_s = {0, 1, 2};
  g.series.push_back({"e", "m", {1.0, kNoValue, 3.0}});
  data.marker_errors = g;
  const nlohmann::json p = Payload(RenderReportHtml(data));
  EXPECT_TRUE(p["sections"][0]["series"][0]["values"][1].is_null());
}

TEST(ReportHtml, InconsistentDataIsRejected) {
  ReportData data = FullReport(2, 2, 30, 3);
  data.trajectories->markers[1].velocity[2].pop_back();
  try {
    RenderReportHtml(data);
    FAIL() << "expected kt::Error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), Error::Kind::kBadInput);
    EXPECT_NE(e.message().find("'M1' velocity axis 2"), std::string::npos) << e.what();
  }
  ReportData spectrum;
  spectrum.spectra.push_back({"s", "m", {0, 2, 1}, {1, 1, 1}, kNoValue});
  EXPECT_THROW(RenderReportHtml(spectrum), Error);
  ReportData field;
  field.residual_fields.push_back({"cam", 0, 720, 10, 10, {}});
  EXPECT_THROW(RenderReportHtml(field), Error);
  ReportOptions bad;
  bad.max_points_per_series = 1;
  EXPECT_THROW(RenderReportHtml(ReportData{}, bad), Error);
}

TEST(ReportHtml, WritesAtomicallyAndReportsIoErrors) {
  testing::TempDir dir;
  const std::string path = dir.file("report.html");
  const ReportData data = FullReport(2, 2, 30, 3);
  WriteReportHtml(path, data);
  EXPECT_EQ(ReadFileToString(path), RenderReportHtml(data));
  EXPECT_THROW(WriteReportHtml(dir.file("missing/folder/report.html"), data), Error);
  // Bad data leaves the existing report untouched.
  ReportData bad = data;
  bad.joint_angles->series[0].values.clear();
  EXPECT_THROW(WriteReportHtml(path, bad), Error);
  EXPECT_EQ(ReadFileToString(path), RenderReportHtml(data));
}

TEST(ReportBrowser, EveryPlotRendersWithoutErrors) {
  if (!HaveChromium()) return;
  testing::TempDir dir;
  const std::string path = dir.file("report.html");
  WriteReportHtml(path, FullReport(4, 3, 180, 5));
  const BrowserResult r = LoadInChromium(path, dir);
  EXPECT_EQ(r.status, "ok") << r.dom.substr(0, 2000);
  EXPECT_EQ(r.plots, HandCountedPlots(4));
  EXPECT_EQ(r.expected, HandCountedPlots(4));
  EXPECT_EQ(r.errors, 0);
  // uPlot drew into the page: one canvas per chart, and the verdict text is there.
  EXPECT_EQ(Count(r.dom, "<canvas"), static_cast<std::size_t>(HandCountedPlots(4)));
  EXPECT_NE(r.dom.find("Overall verdict"), std::string::npos);
  // The note's markup arrived as text, not as elements.
  EXPECT_NE(r.dom.find("&amp; ampersands &lt;/script&gt;&lt;!-- &lt;script&gt;."),
            std::string::npos);
}

// The marker / axis picker: a link preselects them, the charts are redrawn with that data.
TEST(ReportBrowser, TrajectoryPickerFollowsTheLink) {
  if (!HaveChromium()) return;
  testing::TempDir dir;
  const std::string path = dir.file("report.html");
  WriteReportHtml(path, FullReport(2, 3, 60, 3));
  const BrowserResult first = LoadInChromium(path, dir);
  EXPECT_EQ(first.status, "ok");
  EXPECT_EQ(first.trajectory, "M0 x");
  const BrowserResult picked = LoadInChromium(path, dir, "#marker=M2&axis=z");
  EXPECT_EQ(picked.status, "ok");
  EXPECT_EQ(picked.errors, 0);
  EXPECT_EQ(picked.trajectory, "M2 z");
}

TEST(ReportBrowser, EmptyReportIsOk) {
  if (!HaveChromium()) return;
  testing::TempDir dir;
  const std::string path = dir.file("report.html");
  WriteReportHtml(path, ReportData{});
  const BrowserResult r = LoadInChromium(path, dir);
  EXPECT_EQ(r.status, "ok");
  EXPECT_EQ(r.plots, 0);
  EXPECT_EQ(r.expected, 0);
}

// A payload the page cannot parse must be reported as an error, not pass silently.
TEST(ReportBrowser, BrokenPayloadIsReportedAsError) {
  if (!HaveChromium()) return;
  testing::TempDir dir;
  const std::string path = dir.file("report.html");
  std::string html = RenderReportHtml(FullReport(2, 2, 60, 3));
  const std::size_t pos = html.find("\"sections\":[");
  ASSERT_NE(pos, std::string::npos);
  html.insert(pos, "\"broken\":,");  // invalid JSON
  WriteFileAtomically(path, html);
  const BrowserResult r = LoadInChromium(path, dir);
  EXPECT_EQ(r.status, "error");
  EXPECT_GE(r.errors, 1);
  EXPECT_EQ(r.plots, 0);
}

// A section whose data makes a renderer throw, and an unknown section, are both reported; the
// other charts still draw.
TEST(ReportBrowser, ScriptErrorIsReportedAsError) {
  if (!HaveChromium()) return;
  testing::TempDir dir;
  const std::string path = dir.file("report.html");
  std::string html = RenderReportHtml(FullReport(2, 2, 60, 3));
  nlohmann::json payload = Payload(html);
  int changed = 0;
  for (auto& section : payload["sections"]) {
    if (section["kind"] == "camera_residuals") {
      section["cameras"] = 7;  // not an array: the renderer throws a TypeError
      ++changed;
    }
    if (section["kind"] == "timings") {
      section["kind"] = "nonsense";
      ++changed;
    }
  }
  ASSERT_EQ(changed, 2);
  ReplacePayload(html, payload);
  WriteFileAtomically(path, html);
  const BrowserResult r = LoadInChromium(path, dir);
  EXPECT_EQ(r.status, "error");
  EXPECT_EQ(r.errors, 2) << r.dom.substr(r.dom.find("kt-errors"), 600);
  EXPECT_EQ(r.expected, HandCountedPlots(2));
  EXPECT_EQ(r.plots, HandCountedPlots(2) - 1);
  EXPECT_NE(r.dom.find("unknown section kind"), std::string::npos);
}

// The size of a realistic report: 4 cameras, 120 landmarks over 3 s at 60 Hz, 21 coordinates;
// it must also render completely.
TEST(ReportBrowser, RealisticPayloadSizeAndRender) {
  if (!HaveChromium()) return;
  testing::TempDir dir;
  const std::string path = dir.file("report.html");
  ReportData data = FullReport(4, 120, 180, 21);
  // Marker errors for every landmark.
  data.marker_errors->series.clear();
  for (int m = 0; m < 120; ++m) {
    Series s{"M" + std::to_string(m), "m", {}};
    for (double t : data.marker_errors->time_s) s.values.push_back(0.004 + 0.001 * std::sin(t + m));
    data.marker_errors->series.push_back(s);
  }
  WriteReportHtml(path, data);
  const auto size = std::filesystem::file_size(path);
  std::printf("realistic report: %.2f MB\n", static_cast<double>(size) / (1024.0 * 1024.0));
  EXPECT_LT(size, 8u * 1024 * 1024);
  const BrowserResult r = LoadInChromium(path, dir);
  EXPECT_EQ(r.status, "ok");
  EXPECT_EQ(r.plots, HandCountedPlots(4));
  EXPECT_EQ(r.errors, 0);
}

}  // namespace
}  // namespace kt::report
