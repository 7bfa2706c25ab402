// kinetrace smooth IN OUT [--method ...] [--m 3] [--mode ...] [--value V] [--cutoff HZ|auto]
//   [--selector ...] [--order N] [--joint] [--derivatives K] [--max-gap S] [--min-bridge-run N]
//   [--report FILE.json] [--weights-column NAME] [--derivatives-out FILE.csv]
//
// IN/OUT: C3D, TRC or CSV. A CSV input is a plain signal table (first column time in seconds,
// each other column one signal); a CSV output has `t`, then for each signal NAME, NAME_d1 …
// NAME_dK. Marker trajectories written as CSV become signals `<marker>_<x|y|z>_<unit>`.
#include <cmath>
#include <iostream>
#include <limits>
#include <optional>
#include <string>
#include <vector>
#include "kinetrace/core/json.h"

#include "commands.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/csv_table.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/marker_file.h"
#include "kinetrace/smoothing/trajectory_smoothing.h"

namespace kt::app {
namespace {

using smoothing::CutoffSelector;
using smoothing::Method;
using smoothing::SeriesReport;
using smoothing::SeriesSmoothingOptions;
using smoothing::SplineMode;

struct SmoothOptions {
  std::string in;
  std::string out;
  std::string method = "spline";
  int m = 3;
  std::string mode = "gcv";
  std::optional<double> value;
  std::string cutoff = "auto";
  std::string selector = "gcv";
  std::optional<int> order;
  bool joint = false;
  std::optional<int> derivatives;
  double max_gap_s = 0.1;
  int min_bridge_run = smoothing::SeriesSmoothingOptions{}.min_bridge_run;
  std::string report;
  std::string weights_column;
  std::string derivatives_out;
  int threads = 0;
};

SeriesSmoothingOptions ToSeriesOptions(const SmoothOptions& o) {
  SeriesSmoothingOptions s;
  s.method = smoothing::MethodFromString(o.method);
  s.spline.m = o.m;
  s.spline.mode = smoothing::SplineModeFromString(o.mode);
  if (s.spline.mode != SplineMode::kGcv) {
    if (o.value) {
      s.spline.value = *o.value;
    } else if (s.spline.mode == SplineMode::kGivenCutoff && o.cutoff != "auto") {
      s.spline.value = std::stod(o.cutoff);
    } else {
      throw Error::Usage("--mode " + o.mode + " needs --value");
    }
  }
  if (o.cutoff != "auto") {
    char* end = nullptr;
    const double hz = std::strtod(o.cutoff.c_str(), &end);
    if (end == o.cutoff.c_str() || *end != '\0' || !(hz > 0.0)) {
      throw Error::Usage("--cutoff must be a frequency in Hz or 'auto', got '" + o.cutoff + "'");
    }
    s.cutoff_hz = hz;
  }
  s.selector = smoothing::SelectorFromString(o.selector);
  if (o.order) {
    s.butterworth_order = *o.order;
    s.polynomial_degree = *o.order;
  }
  s.joint = o.joint;
  s.derivatives =
      o.derivatives.value_or(s.method == Method::kSpline ? std::min(2, 2 * o.m - 1) : 2);
  s.max_gap_s = o.max_gap_s;
  s.min_bridge_run = o.min_bridge_run;
  s.threads = o.threads;
  return s;
}

nlohmann::json SeriesJson(const SeriesReport& r, const SeriesSmoothingOptions& o,
                          const std::vector<double>& times) {
  nlohmann::json j;
  j["method"] = smoothing::ToString(r.method);
  const bool is_filter = r.method != Method::kSpline && r.method != Method::kPolynomial;
  if (is_filter && r.method != Method::kWiener) {
    j["cutoff_source"] = o.cutoff_hz ? "given" : smoothing::ToString(o.selector);
  }
  auto keys = [&](const smoothing::SegmentReport& s, nlohmann::json* out) {
    if (s.spline) {
      const smoothing::SplineReport& p = *s.spline;
      (*out)["m"] = p.m;
      (*out)["mode"] = smoothing::SplineModeName(p.mode);
      (*out)["p"] = kt::json::Number(p.p);
      (*out)["gcv"] = kt::json::Number(p.gcv);
      (*out)["msr"] = kt::json::Number(p.msr);
      (*out)["dof_residual"] = kt::json::Number(p.dof_residual);
      (*out)["mse_estimate"] = kt::json::Number(p.mse_estimate);
      (*out)["variance_gm"] = kt::json::Number(p.variance_gm);
      (*out)["cutoff_hz"] = kt::json::Number(p.cutoff_hz);
    } else if (r.method == Method::kPolynomial) {
      (*out)["degree"] = static_cast<int>(s.parameter);
    } else if (r.method != Method::kWiener) {
      (*out)["cutoff_hz"] = kt::json::Number(s.cutoff_hz);
      if (r.method == Method::kButterworth) (*out)["order"] = o.butterworth_order;
    }
  };
  if (r.main_segment >= 0) keys(r.segments[static_cast<std::size_t>(r.main_segment)], &j);
  nlohmann::json segments = nlohmann::json::array();
  for (const smoothing::SegmentReport& s : r.segments) {
    nlohmann::json js;
    js["first_sample"] = s.first;
    js["last_sample"] = s.last;
    js["start_s"] = times[s.first];
    js["end_s"] = times[s.last];
    js["valid_samples"] = s.valid_samples;
    js["filled_samples"] = s.filled_samples;
    js["smoothed"] = s.smoothed;
    if (!s.note.empty()) js["note"] = s.note;
    if (s.smoothed) keys(s, &js);
    segments.push_back(std::move(js));
  }
  j["segments"] = std::move(segments);
  j["samples_left_missing"] = r.samples_left_missing;
  return j;
}

// Appends the columns NAME, NAME_d1 … NAME_dK of one smoothed signal to a table.
void AppendSignalColumns(const std::string& name, const Eigen::VectorXd& value,
                         const std::vector<Eigen::VectorXd>& derivatives, Table* table,
                         std::vector<Eigen::VectorXd>* columns) {
  table->column_labels.push_back(name);
  columns->push_back(value);
  for (std::size_t d = 0; d < derivatives.size(); ++d) {
    table->column_labels.push_back(name + "_d" + std::to_string(d + 1));
    columns->push_back(derivatives[d]);
  }
}

void FinishTable(const std::vector<Eigen::VectorXd>& columns, Table* table) {
  const Eigen::Index rows = columns.empty() ? 0 : columns[0].size();
  table->values.resize(rows, static_cast<Eigen::Index>(columns.size()));
  for (std::size_t c = 0; c < columns.size(); ++c) {
    table->values.col(static_cast<Eigen::Index>(c)) = columns[c];
  }
}

void WriteReport(const std::string& path, const nlohmann::json& report) {
  WriteFileAtomically(path, kt::json::ToText(report));
}

int SmoothSignalTable(const SmoothOptions& o, const SeriesSmoothingOptions& so,
                      nlohmann::json* report) {
  if (MarkerFileFormatFromPath(o.out) != MarkerFileFormat::kCsv) {
    throw Error::Usage("a CSV signal table can only be written as CSV (" + o.out + ")");
  }
  const Table in = ReadCsvTable(o.in);
  if (in.num_columns() < 2) throw Error::BadInput(o.in, "needs a time column and a signal column");
  const Eigen::VectorXd t = in.values.col(0);
  for (Eigen::Index i = 0; i < t.size(); ++i) {
    if (!std::isfinite(t[i]) || (i > 0 && !(t[i] > t[i - 1]))) {
      throw Error::BadInputAtLine(o.in, i + 2, "time (first column) must be strictly increasing");
    }
  }
  Eigen::VectorXd weights;
  std::vector<std::size_t> signals;
  for (std::size_t c = 1; c < in.num_columns(); ++c) {
    if (!o.weights_column.empty() && in.column_labels[c] == o.weights_column) {
      weights = in.values.col(static_cast<Eigen::Index>(c));
      if (!weights.allFinite() || (weights.array() <= 0.0).any()) {
        throw Error::BadInput(o.in, "weights column '" + o.weights_column +
                                        "' must hold positive numbers in every row");
      }
    } else {
      signals.push_back(c);
    }
  }
  if (!o.weights_column.empty() && weights.size() == 0) {
    throw Error::Usage("no column '" + o.weights_column + "' in " + o.in);
  }
  if (weights.size() != 0 && so.method != Method::kSpline && so.method != Method::kPolynomial) {
    std::cerr << "smooth: note: the " << smoothing::ToString(so.method)
              << " filter does not use sample weights; column '" << o.weights_column
              << "' is ignored\n";
    (*report)["weights_ignored"] = true;
  }
  if (signals.empty()) throw Error::BadInput(o.in, "no signal columns");
  std::vector<double> times(t.data(), t.data() + t.size());

  Table out;
  out.column_labels.push_back("t");
  std::vector<Eigen::VectorXd> columns = {t};
  nlohmann::json& js = (*report)["signals"];
  js = nlohmann::json::object();
  auto emit = [&](const smoothing::SeriesSmoothing& s, const std::vector<std::size_t>& cols) {
    for (std::size_t k = 0; k < cols.size(); ++k) {
      std::vector<Eigen::VectorXd> d;
      for (const Eigen::MatrixXd& m : s.derivatives)
        d.push_back(m.col(static_cast<Eigen::Index>(k)));
      AppendSignalColumns(in.column_labels[cols[k]], s.value.col(static_cast<Eigen::Index>(k)), d,
                          &out, &columns);
      js[in.column_labels[cols[k]]] = SeriesJson(s.reports[so.joint ? 0 : k], so, times);
    }
  };
  if (so.joint) {
    Eigen::MatrixXd y(t.size(), static_cast<Eigen::Index>(signals.size()));
    for (std::size_t k = 0; k < signals.size(); ++k) {
      y.col(static_cast<Eigen::Index>(k)) = in.values.col(static_cast<Eigen::Index>(signals[k]));
    }
    emit(smoothing::SmoothSeries(t, y, weights, so), signals);
  } else {
    for (std::size_t c : signals) {
      const Eigen::MatrixXd y = in.values.col(static_cast<Eigen::Index>(c));
      SeriesSmoothingOptions one = so;
      one.joint = true;
      emit(smoothing::SmoothSeries(t, y, weights, one), {c});
    }
  }
  FinishTable(columns, &out);
  WriteCsvTable(o.out, out);
  return 0;
}

// Marker trajectories written as a signal table: t, then <marker>_<axis>_<unit> (+ _dK).
Table TrajectoriesAsSignals(const smoothing::TrajectorySmoothingResult& r) {
  const MarkerTrajectories& p = r.positions;
  const double scale = 1.0 / MetresPer(p.source_unit());
  const std::string unit(ToString(p.source_unit()));
  const auto T = static_cast<Eigen::Index>(p.num_frames());
  Table table;
  table.column_labels.push_back("t");
  std::vector<Eigen::VectorXd> columns;
  Eigen::VectorXd t(T);
  for (Eigen::Index i = 0; i < T; ++i) t[i] = p.time_base().time_s(static_cast<std::size_t>(i));
  columns.push_back(t);
  const char* axes[] = {"x", "y", "z"};
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (std::size_t m = 0; m < p.num_markers(); ++m) {
    for (int a = 0; a < 3; ++a) {
      auto column_of = [&](const MarkerTrajectories& d) {
        Eigen::VectorXd c(T);
        for (Eigen::Index i = 0; i < T; ++i) {
          const auto f = static_cast<std::size_t>(i);
          c[i] = d.valid(f, m) ? d.position(f, m)[a] * scale : nan;
        }
        return c;
      };
      std::vector<Eigen::VectorXd> d;
      for (const MarkerTrajectories& dk : r.derivatives) d.push_back(column_of(dk));
      AppendSignalColumns(p.marker_names()[m] + "_" + axes[a] + "_" + unit, column_of(p), d, &table,
                          &columns);
    }
  }
  FinishTable(columns, &table);
  return table;
}

int SmoothMarkerFile(const SmoothOptions& o, const SeriesSmoothingOptions& so,
                     nlohmann::json* report) {
  MarkerFileFormatFromPath(o.out);
  if (!o.weights_column.empty()) {
    throw Error::Usage("--weights-column applies to CSV signal tables only");
  }
  const MarkerFile f = ReadMarkerFile(o.in);
  const smoothing::TrajectorySmoothingResult r = smoothing::SmoothTrajectories(f.data, so);
  std::vector<double> times(f.data.num_frames());
  for (std::size_t i = 0; i < times.size(); ++i) times[i] = f.data.time_base().time_s(i);
  nlohmann::json& js = (*report)["signals"];
  js = nlohmann::json::object();
  const char* axes[] = {"x", "y", "z"};
  for (std::size_t m = 0; m < f.data.num_markers(); ++m) {
    const std::string& name = f.data.marker_names()[m];
    const auto& reps = r.reports[m];
    if (reps.size() == 1) {
      js[name] = SeriesJson(reps[0], so, times);
    } else {
      for (std::size_t k = 0; k < reps.size(); ++k) {
        js[name + "_" + axes[k]] = SeriesJson(reps[k], so, times);
      }
    }
  }
  (*report)["units"] = {{"length", "m"}, {"time", "s"}};
  if (MarkerFileFormatFromPath(o.out) == MarkerFileFormat::kCsv) {
    WriteCsvTable(o.out, TrajectoriesAsSignals(r));
  } else {
    MarkerFileWriteOptions w;
    if (f.c3d) w.c3d_keep = &f.c3d->parameters;
    WriteMarkerFile(o.out, r.positions, w);
    if (!o.derivatives_out.empty()) WriteCsvTable(o.derivatives_out, TrajectoriesAsSignals(r));
  }
  return 0;
}

int RunSmooth(const SmoothOptions& o) {
  const SeriesSmoothingOptions so = ToSeriesOptions(o);
  if (!o.derivatives_out.empty() && FileExtension(o.derivatives_out) != "csv") {
    throw Error::Usage("--derivatives-out must name a .csv file");
  }
  nlohmann::json report;
  report["input"] = o.in;
  report["output"] = o.out;
  report["method"] = smoothing::ToString(so.method);
  report["joint"] = so.joint;
  report["derivatives"] = so.derivatives;
  report["max_gap_s"] = so.max_gap_s;
  report["min_bridge_run"] = so.min_bridge_run;
  const bool csv_signals = MarkerFileFormatFromPath(o.in) == MarkerFileFormat::kCsv;
  if (csv_signals) {
    SmoothSignalTable(o, so, &report);
  } else {
    SmoothMarkerFile(o, so, &report);
  }
  if (!o.report.empty()) WriteReport(o.report, report);
  return 0;
}

}  // namespace

void RegisterSmooth(CLI::App& app, Runner* runner) {
  auto o = std::make_shared<SmoothOptions>();
  CLI::App* cmd = app.add_subcommand(
      "smooth",
      "Smooth and differentiate marker trajectories (C3D, TRC) or signals (CSV: first column time "
      "in s, then one column per signal).");
  cmd->add_option("in", o->in, "input: .c3d, .trc or .csv")->required();
  cmd->add_option("out", o->out, "output: .c3d, .trc or .csv (CSV: t, NAME, NAME_d1 ... NAME_dK)")
      ->required();
  cmd->add_option("--method", o->method, "smoothing method")
      ->check(CLI::IsMember(smoothing::MethodNames()))
      ->capture_default_str();
  cmd->add_option("--m", o->m, "spline half-order 1..5 (degree 2m-1; 3 = quintic)")
      ->check(CLI::Range(1, 5))
      ->capture_default_str();
  cmd->add_option("--mode", o->mode,
                  "spline parameter: gcv, or given p / error variance / residual dof / cutoff Hz "
                  "(--value)")
      ->check(CLI::IsMember(smoothing::SplineModeOptionNames()))
      ->capture_default_str();
  cmd->add_option("--value", o->value, "the value for --mode p|variance|dof|cutoff");
  cmd->add_option("--cutoff", o->cutoff, "filters: cutoff in Hz, or auto (see --selector)")
      ->capture_default_str();
  cmd->add_option("--selector", o->selector,
                  "automatic cutoff: gcv, challis (seed autocorrelation), challis1999, winter, snr")
      ->check(CLI::IsMember(smoothing::SelectorNames()))
      ->capture_default_str();
  cmd->add_option("--order", o->order,
                  "Butterworth order of each pass (default 2; as scipy butter(n) + filtfilt), or "
                  "the polynomial degree (default 5)")
      ->check(CLI::Range(1, 20));
  cmd->add_flag("--joint", o->joint,
                "one shared parameter for x/y/z of a marker (all signals of a CSV)");
  cmd->add_option("--derivatives", o->derivatives,
                  "highest derivative to compute (default 2, at most 2m-1 for splines)")
      ->check(CLI::Range(0, 9));
  cmd->add_option("--max-gap", o->max_gap_s,
                  "bridge gaps up to this long (s); longer gaps stay missing")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--min-bridge-run", o->min_bridge_run,
                  "a gap of this many samples or more at a segment's end is bridged only with "
                  "this many consecutive valid samples beyond it (1 = every gap up to --max-gap)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--report", o->report, "write a JSON report of the chosen parameters");
  cmd->add_option("--weights-column", o->weights_column, "CSV input: column with sample weights");
  cmd->add_option("--derivatives-out", o->derivatives_out,
                  "C3D/TRC output: also write positions and derivatives to this CSV");
  cmd->add_option("--threads", o->threads,
                  "threads across markers (0 = all cores); the result does not depend on it")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->callback([o, runner] { *runner = [o] { return RunSmooth(*o); }; });
}

}  // namespace kt::app
