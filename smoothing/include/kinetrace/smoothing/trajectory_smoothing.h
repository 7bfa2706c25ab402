// Applying any smoothing method to real recordings: signals with gaps, and 3-D marker
// trajectories.
//
// Gaps. A run of missing samples no longer than `max_gap_s` is bridged; a longer one splits the
// record into independent segments and stays missing — no data are ever invented across it,
// and leading/trailing missing samples stay missing too. Nor towards a lone sample: a gap of
// `min_bridge_run` samples or more at a segment's end is bridged only with that many valid
// samples beyond it.
//  * Splines fit the valid samples of each segment at their own times (non-equidistant), and
//    evaluate the fit (value and derivatives) at every frame of the segment, bridged gaps
//    included.
//  * Polynomial fits do the same with the BLUE polynomial of the segment.
//  * Filters (Butterworth, ideal low-pass, Wiener) need equidistant gap-free input: bridged
//    gaps are first filled by linear interpolation between their neighbours, then the segment
//    is filtered; a segment shorter than `min_segment_samples` (or than the method needs) is
//    left missing and reported.
// Parameters. Each segment gets its own parameter (p or cutoff), chosen by the mode/selector.
// With `joint` the K signals of a set (x, y, z of one marker) share one parameter: splines fit
// the K columns together (one p minimising the summed GCV, rotation invariant); filters with an
// automatic cutoff use the GCV cutoff of the summed GCV curves (Butterworth and ideal low-pass
// GCV), or the mean of the per-signal cutoffs for the other selectors.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "kinetrace/core/marker_trajectories.h"
#include "kinetrace/smoothing/smoothing_spline.h"

namespace kt::smoothing {

enum class Method { kSpline, kButterworth, kIdealLowPass, kWiener, kPolynomial };
// Automatic cutoff selection for the filters.
enum class CutoffSelector {
  kGcv,              // GCV of the filter itself (Butterworth: eq. 19–22 with the frequency-domain
                     // trace; ideal low-pass: bins passed)
  kAutocorrelation,  // the seed's procedure: first cutoff with |r1| < 0.1·r0 (§IV-C, eq. 23)
  kChallis1999,      // Challis 1999 as published: argmin Σ|r_k|
  kWinter,           // Winter's residual analysis
  kSnr,              // first frequency where SNR < 1 (§II-D)
};

// The one spelling of each enum in options, session files and reports. FromString is the
// inverse of ToString; it throws kt::Error (kUsage) for any other name, listing the known ones.
const char* ToString(Method method);  // "spline", "butterworth", "fft", "wiener", "polynomial"
const char* ToString(CutoffSelector selector);  // "gcv", "challis", "challis1999", "winter", "snr"
Method MethodFromString(std::string_view name);
CutoffSelector SelectorFromString(std::string_view name);
// The names of every method / selector, in declaration order (for help texts).
const std::vector<std::string>& MethodNames();
const std::vector<std::string>& SelectorNames();
// The spelling of a spline mode in options and session files: "gcv", "p", "variance", "dof",
// "cutoff" (SplineModeName gives the reports' spelling). Throws kt::Error (kUsage) otherwise.
SplineMode SplineModeFromString(std::string_view name);
const std::vector<std::string>& SplineModeOptionNames();

struct SeriesSmoothingOptions {
  Method method = Method::kSpline;
  // Spline: half-order, mode and value (see SplineOptions). Default: quintic GCV.
  SplineOptions spline;
  // Filters: a fixed cutoff in Hz, or nullopt = automatic by `selector`.
  std::optional<double> cutoff_hz;
  CutoffSelector selector = CutoffSelector::kGcv;
  // Butterworth: order of each pass (scipy's butter(n)), and Winter's double-pass correction.
  int butterworth_order = 2;
  bool correct_double_pass = false;
  // Polynomial: degree.
  int polynomial_degree = 5;
  // Highest derivative wanted (0 = values only).
  int derivatives = 2;
  // Gaps up to this long (seconds) are bridged; longer ones split the record.
  double max_gap_s = 0.1;
  // A gap of at least this many samples at either end of a segment is bridged only when at
  // least this many consecutive valid samples lie beyond it (≥ 1; 1 = every gap up to
  // max_gap_s); a shorter run there becomes its own segment (smoothed alone when long enough
  // for the method, else left missing). Why: one or two samples past a gap say little about the
  // motion inside it (docs/decisions.md). Shorter gaps (a frame lost now and then) stay bridged.
  int min_bridge_run = 3;
  // Filters: shortest segment filtered (samples).
  int min_segment_samples = 16;
  // One shared parameter for the K signals of a set.
  bool joint = true;
  // Threads for SmoothTrajectories (markers are independent; results do not depend on the
  // count). 0 = one per hardware thread.
  int threads = 0;
};

// What was chosen for one segment of one set (or one signal when not joint).
struct SegmentReport {
  std::size_t first = 0;  // first sample index of the segment
  std::size_t last = 0;   // last sample index (inclusive)
  std::size_t valid_samples = 0;
  std::size_t filled_samples = 0;      // bridged gap samples (not measurements)
  bool smoothed = false;               // false: too short, left missing
  std::string note;                    // why it was not smoothed, or other remarks
  std::optional<SplineReport> spline;  // for splines
  double cutoff_hz = 0.0;              // filters: the cutoff used; splines: equivalent cutoff
  double parameter = 0.0;              // p (spline), cutoff (filters), degree (polynomial)
  std::vector<Curve> curves;           // selector / GCV curves
};

struct SeriesReport {
  Method method = Method::kSpline;
  std::vector<SegmentReport> segments;
  // The segment with the most valid samples (its parameters summarise the series), or -1.
  int main_segment = -1;
  std::size_t samples_left_missing = 0;  // missing in the output
};

struct SeriesSmoothing {
  // N×K smoothed values, NaN where the output is missing.
  Eigen::MatrixXd value;
  // derivatives[k-1]: N×K k-th derivatives (unit/s^k), NaN where missing.
  std::vector<Eigen::MatrixXd> derivatives;
  // Per sample: true where the output holds data.
  std::vector<bool> valid;
  // Per sample: true where the input held a measurement (the output there is a smoothed
  // measurement, elsewhere a bridged value).
  std::vector<bool> measured;
  // One report per parameter set: 1 when joint (or K = 1), else K (one per column).
  std::vector<SeriesReport> reports;
};

// Smooths the K columns of `y` (N×K) sampled at the strictly increasing times `t` (seconds).
// A row with any NaN is a missing sample (for all K). `weights` (empty = 1) apply to splines and
// polynomial fits only. Throws kt::Error (kUsage) for impossible requests (filters on
// non-equidistant times, unknown orders, ...).
SeriesSmoothing SmoothSeries(const Eigen::VectorXd& t, const Eigen::MatrixXd& y,
                             const Eigen::VectorXd& weights, const SeriesSmoothingOptions& options);

struct TrajectorySmoothingResult {
  // Smoothed positions. Every output sample is valid where the marker was smoothed; its
  // residual is NaN (a smoothed sample is not a measurement: C3D writes 0) and its camera mask is
  // the input's where the input was measured, 0 where a gap was bridged.
  MarkerTrajectories positions;
  // derivatives[k-1]: the same shape; positions hold the k-th derivative in m/s^k.
  std::vector<MarkerTrajectories> derivatives;
  // Per marker: one report (joint) or three (x, y, z).
  std::vector<std::vector<SeriesReport>> reports;
};

// Smooths every marker of `data` (x, y, z jointly or per coordinate, per options.joint).
TrajectorySmoothingResult SmoothTrajectories(const MarkerTrajectories& data,
                                             const SeriesSmoothingOptions& options);

}  // namespace kt::smoothing
