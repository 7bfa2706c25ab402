// kinetrace smooth IN OUT [--method ...] [--m 3] [--mode ...] [--value V] [--cutoff HZ|auto]
//   [--selector ...] [--order N] [--joint] [--derivatives K] [--max-gap S] [--min-bridge-run N]
//   [--report FILE.json] [--weights-column NAME] [--derivatives-out FILE.csv]
//
// IN/OUT: C3D, TRC or CSV. A CSV input is a plain signal table (first column time in seconds,
// each other column one signal); a CSV output has `t`, then for each signal NAME, NAME_d1 …
// NAME_dK. Marker trajectories written as CSV become signals `<marker>_<x|y|z>_<unit>`.
#include <cstdlib>
#include <iostream>
#include <optional>
#include <string>

#include "commands.h"
#include "kinetrace/core/error.h"
#include "kinetrace/pipeline/smooth_file.h"
#include "kinetrace/smoothing/trajectory_smoothing.h"
#include "options.h"

namespace kt::app {
namespace {

using smoothing::Method;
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

int RunSmooth(const SmoothOptions& o) {
  pipeline::SmoothFileOptions options;
  options.series = ToSeriesOptions(o);
  options.weights_column = o.weights_column;
  options.derivatives_out = o.derivatives_out;
  options.report = o.report;
  const pipeline::SmoothFileResult r = pipeline::SmoothFile(o.in, o.out, options);
  if (r.weights_ignored) {
    std::cerr << "smooth: note: the " << smoothing::ToString(options.series.method)
              << " filter does not use sample weights; column '" << o.weights_column
              << "' is ignored\n";
  }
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
      ->check(NonNegativeNumber())
      ->capture_default_str();
  cmd->add_option("--min-bridge-run", o->min_bridge_run,
                  "a gap of this many samples or more at a segment's end is bridged only with "
                  "this many consecutive valid samples beyond it (1 = every gap up to --max-gap)")
      ->check(PositiveNumber())
      ->capture_default_str();
  cmd->add_option("--report", o->report, "write a JSON report of the chosen parameters");
  cmd->add_option("--weights-column", o->weights_column, "CSV input: column with sample weights");
  cmd->add_option("--derivatives-out", o->derivatives_out,
                  "C3D/TRC output: also write positions and derivatives to this CSV");
  AddThreadsOption(cmd, &o->threads);
  cmd->callback([o, runner] { *runner = [o] { return RunSmooth(*o); }; });
}

}  // namespace kt::app
