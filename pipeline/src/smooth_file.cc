#include "kinetrace/pipeline/smooth_file.h"

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/csv_table.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/marker_file.h"
#include "kinetrace/core/json.h"

namespace kt::pipeline {
namespace {

using smoothing::Method;
using smoothing::SeriesReport;
using smoothing::SeriesSmoothingOptions;

// The report of one smoothed signal: method, cutoff source, the main segment's parameters and
// every segment (samples, times, fills, parameters).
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

std::size_t SmoothSignalTable(const std::string& in_path, const std::string& out_path,
                              const SmoothFileOptions& o, nlohmann::json* report) {
  const SeriesSmoothingOptions& so = o.series;
  if (MarkerFileFormatFromPath(out_path) != MarkerFileFormat::kCsv) {
    throw Error::Usage("a CSV signal table can only be written as CSV (" + out_path + ")");
  }
  const Table in = ReadCsvTable(in_path);
  if (in.num_columns() < 2)
    throw Error::BadInput(in_path, "needs a time column and a signal column");
  const Eigen::VectorXd t = in.values.col(0);
  for (Eigen::Index i = 0; i < t.size(); ++i) {
    const std::string row = "data row " + std::to_string(i + 1);
    if (!std::isfinite(t[i])) {
      throw Error::BadInput(in_path,
                            row + " has no finite time (first column): " + FormatNumber(t[i]));
    }
    if (i > 0 && !(t[i] > t[i - 1])) {
      throw Error::BadInput(in_path, "time (first column) must be strictly increasing: " + row +
                                         " has " + FormatNumber(t[i]) + " s after " +
                                         FormatNumber(t[i - 1]) + " s");
    }
  }
  Eigen::VectorXd weights;
  std::vector<std::size_t> signals;
  for (std::size_t c = 1; c < in.num_columns(); ++c) {
    if (!o.weights_column.empty() && in.column_labels[c] == o.weights_column) {
      weights = in.values.col(static_cast<Eigen::Index>(c));
      if (!weights.allFinite() || (weights.array() <= 0.0).any()) {
        throw Error::BadInput(in_path, "weights column '" + o.weights_column +
                                           "' must hold positive numbers in every row");
      }
    } else {
      signals.push_back(c);
    }
  }
  if (!o.weights_column.empty() && weights.size() == 0) {
    throw Error::Usage("no column '" + o.weights_column + "' in " + in_path);
  }
  if (weights.size() != 0 && so.method != Method::kSpline && so.method != Method::kPolynomial) {
    (*report)["weights_ignored"] = true;
  }
  if (signals.empty()) throw Error::BadInput(in_path, "no signal columns");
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
  WriteCsvTable(out_path, out);
  return signals.size();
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

std::size_t SmoothMarkerFile(const std::string& in_path, const std::string& out_path,
                             const SmoothFileOptions& o, nlohmann::json* report) {
  const SeriesSmoothingOptions& so = o.series;
  MarkerFileFormatFromPath(out_path);
  if (!o.weights_column.empty()) {
    throw Error::Usage("--weights-column applies to CSV signal tables only");
  }
  const MarkerFile f = ReadMarkerFile(in_path);
  RequireMarkers(f, in_path);  // a C3D file of analog channels or rotations only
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
  if (MarkerFileFormatFromPath(out_path) == MarkerFileFormat::kCsv) {
    WriteCsvTable(out_path, TrajectoriesAsSignals(r));
  } else {
    MarkerFileWriteOptions w;
    if (f.c3d) w.c3d_keep = &f.c3d->parameters;
    WriteMarkerFile(out_path, r.positions, w);
    if (!o.derivatives_out.empty()) WriteCsvTable(o.derivatives_out, TrajectoriesAsSignals(r));
  }
  return f.data.num_markers();
}

}  // namespace

SmoothFileResult SmoothFile(const std::string& in, const std::string& out,
                            const SmoothFileOptions& options) {
  const SeriesSmoothingOptions& so = options.series;
  CheckOutputsDistinct({{"input", in}}, {{"output", out},
                                         {"--derivatives-out", options.derivatives_out},
                                         {"--report", options.report}});
  if (!options.derivatives_out.empty() && FileExtension(options.derivatives_out) != "csv") {
    throw Error::Usage("--derivatives-out must name a .csv file");
  }
  CreateParentFolders({out, options.derivatives_out, options.report});
  nlohmann::json report;
  report["input"] = in;
  report["output"] = out;
  report["method"] = smoothing::ToString(so.method);
  report["joint"] = so.joint;
  report["derivatives"] = so.derivatives;
  report["max_gap_s"] = so.max_gap_s;
  report["min_bridge_run"] = so.min_bridge_run;
  SmoothFileResult result;
  if (MarkerFileFormatFromPath(in) == MarkerFileFormat::kCsv) {
    result.signals = SmoothSignalTable(in, out, options, &report);
  } else {
    result.signals = SmoothMarkerFile(in, out, options, &report);
  }
  result.weights_ignored = report.contains("weights_ignored");
  if (!options.report.empty()) WriteFileAtomically(options.report, kt::json::ToText(report));
  return result;
}

}  // namespace kt::pipeline
