#include "kinetrace/smoothing/trajectory_smoothing.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <limits>
#include <numeric>
#include <string>

#include "kinetrace/core/error.h"
#include "kinetrace/core/parallel.h"
#include "kinetrace/smoothing/butterworth.h"
#include "kinetrace/smoothing/cutoff_selection.h"
#include "kinetrace/smoothing/parametric.h"
#include "kinetrace/smoothing/spectral.h"
#include "kinetrace/smoothing/wiener.h"

namespace kt::smoothing {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

bool IsFilter(Method m) {
  return m == Method::kButterworth || m == Method::kIdealLowPass || m == Method::kWiener;
}

double MedianSpacing(const Eigen::VectorXd& t) {
  std::vector<double> d;
  d.reserve(static_cast<std::size_t>(std::max<Eigen::Index>(t.size() - 1, 0)));
  for (Eigen::Index i = 1; i < t.size(); ++i) d.push_back(t[i] - t[i - 1]);
  if (d.empty()) return 0.0;
  std::nth_element(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2), d.end());
  return d[d.size() / 2];
}

// Value and derivatives 0..D of the polynomial Σ c_j τ^j, τ = (t − centre)/scale.
double EvaluatePolynomial(const Eigen::VectorXd& c, double centre, double scale, double t, int k) {
  const double tau = (t - centre) / scale;
  double sum = 0.0;
  for (Eigen::Index j = c.size() - 1; j >= k; --j) {
    double falling = 1.0;  // j!/(j−k)!
    for (int i = 0; i < k; ++i) falling *= static_cast<double>(j - i);
    sum = sum * tau + c[j] * falling;
  }
  return sum / std::pow(scale, k);
}

struct Segment {
  std::size_t first;
  std::size_t last;
};

// Valid-sample segments: consecutive valid samples separated by gaps of at most max_gap_s. At
// either end of a segment, a run of fewer than min_run valid samples beyond a gap of at least
// min_run samples is split off as its own segment (repeatedly), so that no such gap is bridged
// towards a lone sample or two.
std::vector<Segment> FindSegments(const Eigen::VectorXd& t, const std::vector<bool>& present,
                                  double max_gap_s, double spacing, int min_run) {
  // Runs of consecutive valid samples.
  std::vector<Segment> runs;
  for (std::size_t i = 0; i < present.size(); ++i) {
    if (!present[i]) continue;
    if (runs.empty() || i > runs.back().last + 1) {
      runs.push_back({i, i});
    } else {
      runs.back().last = i;
    }
  }
  const double tolerance = 1e-9 * std::max(1.0, spacing);
  // Duration of the missing samples between runs r and r + 1.
  auto gap_s = [&](std::size_t r) {
    return t[static_cast<Eigen::Index>(runs[r + 1].first)] -
           t[static_cast<Eigen::Index>(runs[r].last)] - spacing;
  };
  auto missing = [&](std::size_t r) { return runs[r + 1].first - runs[r].last - 1; };
  auto length = [&](std::size_t r) { return runs[r].last - runs[r].first + 1; };
  const auto run = static_cast<std::size_t>(std::max(1, min_run));
  std::vector<Segment> out;
  for (std::size_t r0 = 0; r0 < runs.size();) {
    // Runs r0 … r1 are joined across gaps of at most max_gap_s.
    std::size_t r1 = r0;
    while (r1 + 1 < runs.size() && !(gap_s(r1) > max_gap_s + tolerance)) ++r1;
    // At either end, a short run beyond a long gap is split off (short gaps stay bridged: one
    // frame lost now and then is interpolated between close neighbours).
    std::size_t lo = r0, hi = r1;
    while (lo < hi && length(lo) < run && missing(lo) >= run) out.push_back(runs[lo++]);
    while (hi > lo && length(hi) < run && missing(hi - 1) >= run) --hi;
    out.push_back({runs[lo].first, runs[hi].last});
    for (std::size_t r = hi + 1; r <= r1; ++r) out.push_back(runs[r]);
    r0 = r1 + 1;
  }
  return out;
}

// Fills missing rows of Y (indices relative to the segment) by linear interpolation.
void FillLinear(const std::vector<bool>& present, std::size_t first, Eigen::MatrixXd* Y) {
  const Eigen::Index n = Y->rows();
  Eigen::Index prev = -1;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!present[first + static_cast<std::size_t>(i)]) continue;
    if (prev >= 0 && i > prev + 1) {
      for (Eigen::Index j = prev + 1; j < i; ++j) {
        const double w = static_cast<double>(j - prev) / static_cast<double>(i - prev);
        Y->row(j) = (1.0 - w) * Y->row(prev) + w * Y->row(i);
      }
    }
    prev = i;
  }
}

ButterworthOptions FilterOptions(const SeriesSmoothingOptions& o) {
  ButterworthOptions f;
  f.order = o.butterworth_order;
  f.correct_double_pass = o.correct_double_pass;
  return f;
}

// Cutoff for one column by the configured selector; appends the selector's curves.
double SelectCutoff(const Eigen::VectorXd& y, double fs, const SeriesSmoothingOptions& o,
                    std::vector<Curve>* curves) {
  switch (o.selector) {
    case CutoffSelector::kGcv: {
      if (o.method == Method::kButterworth) {
        ButterworthGcvOptions g;
        g.filter = FilterOptions(o);
        const ButterworthGcvResult r = SelectCutoffGcv(y, fs, g);
        curves->push_back(r.curve);
        return r.cutoff_hz;
      }
      const IdealLowPassGcvResult r = SelectCutoffGcv(y, fs, IdealLowPassGcvOptions{});
      curves->push_back(r.gcv_curve);
      return r.cutoff_hz;
    }
    case CutoffSelector::kAutocorrelation: {
      SeedAutocorrelationOptions a;
      a.filter = FilterOptions(o);
      const SeedAutocorrelationResult r = SelectCutoffSeedAutocorrelation(y, fs, a);
      curves->push_back(r.curve);
      return r.cutoff_hz;
    }
    case CutoffSelector::kChallis1999: {
      ChallisOptions c;
      c.order = o.butterworth_order;
      const ChallisResult r = SelectCutoffChallis(y, fs, c);
      curves->push_back(r.curve);
      return r.cutoff_hz;
    }
    case CutoffSelector::kWinter: {
      ResidualAnalysisOptions w;
      w.filter = FilterOptions(o);
      const ResidualAnalysisResult r = SelectCutoffResidualAnalysis(y, fs, w);
      curves->push_back(r.curve);
      return r.cutoff_hz;
    }
    case CutoffSelector::kSnr: {
      const SnrCutoffResult r = SelectCutoffSnr(y, fs);
      curves->push_back(r.spectrum);
      curves->push_back(r.noise);
      return r.cutoff_hz;
    }
  }
  throw Error::Internal("unknown cutoff selector");
}

// Joint cutoff of K columns: GCV of the summed curves for the GCV selector on a shared grid,
// else the mean of the per-column cutoffs.
double SelectJointCutoff(const Eigen::MatrixXd& Y, double fs, const SeriesSmoothingOptions& o,
                         std::vector<Curve>* curves) {
  if (Y.cols() == 1) return SelectCutoff(Y.col(0), fs, o, curves);
  if (o.selector == CutoffSelector::kGcv) {
    Curve sum;
    for (Eigen::Index k = 0; k < Y.cols(); ++k) {
      Curve c;
      if (o.method == Method::kButterworth) {
        ButterworthGcvOptions g;
        g.filter = FilterOptions(o);
        g.refine = false;  // a shared grid, so the curves add up
        c = SelectCutoffGcv(Eigen::VectorXd(Y.col(k)), fs, g).curve;
      } else {
        c = SelectCutoffGcv(Eigen::VectorXd(Y.col(k)), fs, IdealLowPassGcvOptions{}).gcv_curve;
      }
      if (k == 0) {
        sum = c;
        sum.name = "gcv_joint";
      } else {
        if (c.x.size() != sum.x.size()) throw Error::Internal("joint GCV: curves differ in length");
        for (std::size_t i = 0; i < c.y.size(); ++i) sum.y[i] += c.y[i];
      }
    }
    const auto best = std::min_element(sum.y.begin(), sum.y.end());
    curves->push_back(sum);
    return sum.x[static_cast<std::size_t>(best - sum.y.begin())];
  }
  double total = 0.0;
  for (Eigen::Index k = 0; k < Y.cols(); ++k) total += SelectCutoff(Y.col(k), fs, o, curves);
  return total / static_cast<double>(Y.cols());
}

SmoothedSignal ApplyFilter(const Eigen::VectorXd& y, double fs, double cutoff,
                           const SeriesSmoothingOptions& o, double* noise_power) {
  switch (o.method) {
    case Method::kButterworth: {
      // A Challis 1999 cutoff is defined for his filter conventions (30 % point-symmetric
      // extension, corrected dual pass, MATLAB filtfilt): filter with those.
      ButterworthOptions b = !o.cutoff_hz && o.selector == CutoffSelector::kChallis1999
                                 ? ChallisFilterOptions(o.butterworth_order, cutoff, o.derivatives)
                                 : FilterOptions(o);
      b.cutoff_hz = cutoff;
      b.derivatives = o.derivatives;
      return ButterworthFilter(y, fs, b);
    }
    case Method::kIdealLowPass: {
      IdealLowPassOptions f;
      f.cutoff_hz = cutoff;
      f.derivatives = o.derivatives;
      return IdealLowPass(y, fs, f);
    }
    case Method::kWiener: {
      WienerOptions w;
      w.derivatives = o.derivatives;
      WienerReport r;
      SmoothedSignal s = WienerFilter(y, fs, w, &r);
      *noise_power = r.noise_power;
      return s;
    }
    default:
      break;
  }
  throw Error::Internal("not a filter");
}

// Smallest segment a filter can take.
std::size_t MinimumFilterLength(const SeriesSmoothingOptions& o) {
  std::size_t n = static_cast<std::size_t>(std::max(o.min_segment_samples, 4));
  if (o.method == Method::kButterworth) {
    // filtfilt's odd padding needs more samples than 3·max(len a, len b) = 3·(order + 1).
    n = std::max(n, static_cast<std::size_t>(3 * (o.butterworth_order + 1) + 1));
  }
  return n;
}

void Validate(const Eigen::VectorXd& t, const Eigen::MatrixXd& y, const Eigen::VectorXd& w,
              const SeriesSmoothingOptions& o) {
  if (t.size() != y.rows()) {
    throw Error::Usage("smoothing: " + std::to_string(t.size()) + " times but " +
                       std::to_string(y.rows()) + " samples");
  }
  if (w.size() != 0 && w.size() != t.size()) {
    throw Error::Usage("smoothing: weights must be empty or one per sample");
  }
  for (Eigen::Index i = 0; i < t.size(); ++i) {
    if (!std::isfinite(t[i]) || (i > 0 && !(t[i] > t[i - 1]))) {
      throw Error::Usage("smoothing: times must be finite and strictly increasing (sample " +
                         std::to_string(i) + ")");
    }
  }
  if (o.derivatives < 0) throw Error::Usage("smoothing: derivatives must be >= 0");
  if (o.method == Method::kSpline) {
    if (o.spline.m < 1 || o.spline.m > 5) {
      throw Error::Usage("spline half-order m must be 1..5, got " + std::to_string(o.spline.m));
    }
    if (o.derivatives > 2 * o.spline.m - 1) {
      throw Error::Usage("a spline of half-order m = " + std::to_string(o.spline.m) +
                         " has derivatives up to order " + std::to_string(2 * o.spline.m - 1) +
                         " (asked for " + std::to_string(o.derivatives) + ")");
    }
  }
  if (IsFilter(o.method) && o.derivatives > 6) {
    throw Error::Usage("filters give derivatives up to order 6");
  }
  if (o.method == Method::kButterworth && (o.butterworth_order < 1 || o.butterworth_order > 10)) {
    throw Error::Usage("Butterworth order must be 1..10");
  }
  if (o.cutoff_hz && !(*o.cutoff_hz > 0.0)) throw Error::Usage("cutoff must be > 0 Hz");
  if (!(o.max_gap_s >= 0.0)) throw Error::Usage("max gap must be >= 0 s");
  if (o.min_bridge_run < 1) throw Error::Usage("min_bridge_run must be >= 1");
}

// Spline or polynomial fit of y's valid samples idx into values (on ts_all); false if too short.
bool FitSegmentParametric(const Eigen::VectorXd& t, const Eigen::MatrixXd& y,
                          const Eigen::VectorXd& w, const SeriesSmoothingOptions& o,
                          const std::vector<Eigen::Index>& idx, const Eigen::VectorXd& ts_all,
                          SegmentReport* sr_out, std::vector<Eigen::MatrixXd>* values_out) {
  SegmentReport& sr = *sr_out;
  std::vector<Eigen::MatrixXd>& values = *values_out;
  const Eigen::Index K = y.cols();
  const Eigen::Index len = ts_all.size();
  const auto n = static_cast<Eigen::Index>(idx.size());
  Eigen::VectorXd ts(n);
  Eigen::MatrixXd ys(n, K);
  Eigen::VectorXd ws(w.size() ? n : 0);
  for (Eigen::Index i = 0; i < n; ++i) {
    ts[i] = t[idx[static_cast<std::size_t>(i)]];
    ys.row(i) = y.row(idx[static_cast<std::size_t>(i)]);
    if (w.size()) ws[i] = w[idx[static_cast<std::size_t>(i)]];
  }
  if (o.method == Method::kSpline) {
    if (n < 2 * o.spline.m) {
      sr.note = "too short: " + std::to_string(n) + " valid samples, a spline of half-order " +
                std::to_string(o.spline.m) + " needs " + std::to_string(2 * o.spline.m);
      return false;
    }
    const SmoothingSpline spline = SmoothingSpline::Fit(ts, ys, ws, o.spline);
    for (int k = 0; k <= o.derivatives; ++k) {
      values[static_cast<std::size_t>(k)] = spline.EvaluateAt(ts_all, k);
    }
    sr.spline = spline.report();
    sr.parameter = spline.report().p;
    sr.cutoff_hz = spline.report().cutoff_hz;
    sr.curves.push_back(spline.report().gcv_curve);
  } else {
    if (n <= o.polynomial_degree + 1) {
      sr.note = "too short: " + std::to_string(n) + " valid samples for a polynomial of degree " +
                std::to_string(o.polynomial_degree);
      return false;
    }
    PolynomialFitOptions po;
    po.degree = o.polynomial_degree;
    for (Eigen::Index k = 0; k < K; ++k) {
      const PolynomialFit fit = FitPolynomial(ts, ys.col(k), po);
      for (int d = 0; d <= o.derivatives; ++d) {
        for (Eigen::Index i = 0; i < len; ++i) {
          values[static_cast<std::size_t>(d)](i, k) =
              EvaluatePolynomial(fit.fit.coefficients, fit.centre, fit.scale, ts_all[i], d);
        }
      }
    }
    sr.parameter = o.polynomial_degree;
  }
  return true;
}

// Filters segment seg of y (gaps filled linearly) into values; false if too short.
bool FilterSegment(const Eigen::MatrixXd& y, const SeriesSmoothingOptions& o,
                   const std::vector<bool>& present, const Segment& seg, double spacing,
                   const Eigen::VectorXd& ts_all, SegmentReport* sr_out,
                   std::vector<Eigen::MatrixXd>* values_out) {
  SegmentReport& sr = *sr_out;
  std::vector<Eigen::MatrixXd>& values = *values_out;
  const Eigen::Index K = y.cols();
  const Eigen::Index len = ts_all.size();
  // Filters: equidistant, gap-free segment.
  if (static_cast<std::size_t>(len) < MinimumFilterLength(o)) {
    sr.note = "too short: " + std::to_string(len) + " samples, the filter needs " +
              std::to_string(MinimumFilterLength(o));
    return false;
  }
  for (Eigen::Index i = 1; i < len; ++i) {
    const double d = ts_all[i] - ts_all[i - 1];
    if (std::abs(d - spacing) > 1e-6 * spacing) {
      throw Error::Usage(
          "filters need a constant sampling rate; the times are not equidistant near "
          "t = " +
          FormatNumber(ts_all[i]) + " s (use the spline method)");
    }
  }
  const double fs = 1.0 / spacing;
  Eigen::MatrixXd ys = y.middleRows(static_cast<Eigen::Index>(seg.first), len);
  FillLinear(present, seg.first, &ys);
  double cutoff = 0.0;
  if (o.method != Method::kWiener) {
    cutoff = o.cutoff_hz ? *o.cutoff_hz : SelectJointCutoff(ys, fs, o, &sr.curves);
  }
  double noise_power = 0.0;
  for (Eigen::Index k = 0; k < K; ++k) {
    const SmoothedSignal s = ApplyFilter(ys.col(k), fs, cutoff, o, &noise_power);
    values[0].col(k) = s.value;
    for (int d = 1; d <= o.derivatives; ++d) {
      values[static_cast<std::size_t>(d)].col(k) = s.derivatives[static_cast<std::size_t>(d - 1)];
    }
  }
  sr.cutoff_hz = cutoff;
  sr.parameter = cutoff;
  if (o.method == Method::kWiener) {
    sr.note = "Wiener filter: noise power per bin " + FormatNumber(noise_power);
  }
  return true;
}

// Writes a segment's values (rows seg.first…, columns col0…col0+K) into out.
void StoreSegment(const Segment& seg, const SeriesSmoothingOptions& o,
                  const std::vector<Eigen::MatrixXd>& values, SeriesSmoothing* out,
                  Eigen::Index col0) {
  const Eigen::Index K = values[0].cols();
  const Eigen::Index len = values[0].rows();
  for (Eigen::Index i = 0; i < len; ++i) {
    const auto row = static_cast<Eigen::Index>(seg.first) + i;
    out->value.block(row, col0, 1, K) = values[0].row(i);
    for (int d = 1; d <= o.derivatives; ++d) {
      out->derivatives[static_cast<std::size_t>(d - 1)].block(row, col0, 1, K) =
          values[static_cast<std::size_t>(d)].row(i);
    }
  }
}

// Smooths all K columns of y jointly (one parameter set).
SeriesReport SmoothJoint(const Eigen::VectorXd& t, const Eigen::MatrixXd& y,
                         const Eigen::VectorXd& w, const SeriesSmoothingOptions& o,
                         const std::vector<bool>& present, double spacing, SeriesSmoothing* out,
                         Eigen::Index col0) {
  SeriesReport report;
  report.method = o.method;
  const Eigen::Index K = y.cols();
  const std::vector<Segment> segments =
      FindSegments(t, present, o.max_gap_s, spacing, o.min_bridge_run);
  std::size_t best_valid = 0;
  for (const Segment& seg : segments) {
    SegmentReport sr;
    sr.first = seg.first;
    sr.last = seg.last;
    std::vector<Eigen::Index> idx;
    for (std::size_t i = seg.first; i <= seg.last; ++i) {
      if (present[i]) idx.push_back(static_cast<Eigen::Index>(i));
    }
    sr.valid_samples = idx.size();
    const auto len = static_cast<Eigen::Index>(seg.last - seg.first + 1);
    sr.filled_samples = static_cast<std::size_t>(len) - idx.size();
    const Eigen::VectorXd ts_all = t.segment(static_cast<Eigen::Index>(seg.first), len);
    // values[k] = len×K matrix of the k-th derivative on the segment.
    std::vector<Eigen::MatrixXd> values(static_cast<std::size_t>(o.derivatives) + 1,
                                        Eigen::MatrixXd(len, K));

    const bool fitted = o.method == Method::kSpline || o.method == Method::kPolynomial
                            ? FitSegmentParametric(t, y, w, o, idx, ts_all, &sr, &values)
                            : FilterSegment(y, o, present, seg, spacing, ts_all, &sr, &values);
    if (!fitted) {
      report.segments.push_back(std::move(sr));
      continue;
    }

    sr.smoothed = true;
    StoreSegment(seg, o, values, out, col0);
    if (sr.valid_samples > best_valid) {
      best_valid = sr.valid_samples;
      report.main_segment = static_cast<int>(report.segments.size());
    }
    report.segments.push_back(std::move(sr));
  }
  return report;
}

}  // namespace

const char* ToString(Method method) {
  switch (method) {
    case Method::kSpline:
      return "spline";
    case Method::kButterworth:
      return "butterworth";
    case Method::kIdealLowPass:
      return "fft";
    case Method::kWiener:
      return "wiener";
    case Method::kPolynomial:
      return "polynomial";
  }
  return "?";
}

const char* ToString(CutoffSelector selector) {
  switch (selector) {
    case CutoffSelector::kGcv:
      return "gcv";
    case CutoffSelector::kAutocorrelation:
      return "challis";
    case CutoffSelector::kChallis1999:
      return "challis1999";
    case CutoffSelector::kWinter:
      return "winter";
    case CutoffSelector::kSnr:
      return "snr";
  }
  return "?";
}

namespace {

constexpr Method kMethods[] = {Method::kSpline, Method::kButterworth, Method::kIdealLowPass,
                               Method::kWiener, Method::kPolynomial};
constexpr CutoffSelector kSelectors[] = {CutoffSelector::kGcv, CutoffSelector::kAutocorrelation,
                                         CutoffSelector::kChallis1999, CutoffSelector::kWinter,
                                         CutoffSelector::kSnr};
struct SplineModeSpelling {
  const char* name;
  SplineMode mode;
};
constexpr SplineModeSpelling kSplineModes[] = {{"gcv", SplineMode::kGcv},
                                               {"p", SplineMode::kGivenP},
                                               {"variance", SplineMode::kGivenVariance},
                                               {"dof", SplineMode::kGivenDof},
                                               {"cutoff", SplineMode::kGivenCutoff}};

// ToString of every value of an enum list.
template <typename Enum, std::size_t N>
std::vector<std::string> NamesOf(const Enum (&values)[N]) {
  std::vector<std::string> v;
  for (Enum e : values) v.emplace_back(ToString(e));
  return v;
}

std::string Joined(const std::vector<std::string>& names) {
  std::string s;
  for (const std::string& n : names) s += (s.empty() ? "" : ", ") + n;
  return s;
}

}  // namespace

const std::vector<std::string>& MethodNames() {
  static const std::vector<std::string> names = NamesOf(kMethods);
  return names;
}

const std::vector<std::string>& SelectorNames() {
  static const std::vector<std::string> names = NamesOf(kSelectors);
  return names;
}

const std::vector<std::string>& SplineModeOptionNames() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> v;
    for (const SplineModeSpelling& m : kSplineModes) v.emplace_back(m.name);
    return v;
  }();
  return names;
}

Method MethodFromString(std::string_view name) {
  for (Method m : kMethods) {
    if (name == ToString(m)) return m;
  }
  throw Error::Usage("unknown smoothing method '" + std::string(name) +
                     "' (known: " + Joined(MethodNames()) + ")");
}

CutoffSelector SelectorFromString(std::string_view name) {
  for (CutoffSelector c : kSelectors) {
    if (name == ToString(c)) return c;
  }
  throw Error::Usage("unknown cutoff selector '" + std::string(name) +
                     "' (known: " + Joined(SelectorNames()) + ")");
}

SplineMode SplineModeFromString(std::string_view name) {
  for (const SplineModeSpelling& m : kSplineModes) {
    if (name == m.name) return m.mode;
  }
  throw Error::Usage("unknown spline mode '" + std::string(name) +
                     "' (known: " + Joined(SplineModeOptionNames()) + ")");
}

SeriesSmoothing SmoothSeries(const Eigen::VectorXd& t, const Eigen::MatrixXd& y,
                             const Eigen::VectorXd& weights,
                             const SeriesSmoothingOptions& options) {
  Validate(t, y, weights, options);
  const Eigen::Index N = y.rows();
  const Eigen::Index K = y.cols();
  SeriesSmoothing out;
  out.value = Eigen::MatrixXd::Constant(N, K, kNaN);
  out.derivatives.assign(static_cast<std::size_t>(options.derivatives),
                         Eigen::MatrixXd::Constant(N, K, kNaN));
  out.measured.assign(static_cast<std::size_t>(N), false);
  for (Eigen::Index i = 0; i < N; ++i)
    out.measured[static_cast<std::size_t>(i)] = y.row(i).allFinite();
  const double spacing = MedianSpacing(t);

  if (options.joint || K == 1) {
    out.reports.push_back(SmoothJoint(t, y, weights, options, out.measured, spacing, &out, 0));
  } else {
    for (Eigen::Index k = 0; k < K; ++k) {
      out.reports.push_back(
          SmoothJoint(t, y.col(k), weights, options, out.measured, spacing, &out, k));
    }
  }
  out.valid.assign(static_cast<std::size_t>(N), false);
  for (Eigen::Index i = 0; i < N; ++i) {
    out.valid[static_cast<std::size_t>(i)] = out.value.row(i).allFinite();
  }
  const auto missing =
      static_cast<std::size_t>(std::count(out.valid.begin(), out.valid.end(), false));
  for (SeriesReport& r : out.reports) r.samples_left_missing = missing;
  return out;
}

TrajectorySmoothingResult SmoothTrajectories(const MarkerTrajectories& data,
                                             const SeriesSmoothingOptions& options) {
  const std::size_t T = data.num_frames();
  const std::size_t M = data.num_markers();
  TrajectorySmoothingResult result;
  result.positions = MarkerTrajectories(T, data.marker_names(), data.time_base());
  result.positions.set_source_unit(data.source_unit());
  result.positions.analog = data.analog;
  result.positions.events = data.events;
  for (std::size_t m = 0; m < M; ++m) {
    result.positions.set_marker_description(m, data.marker_descriptions()[m]);
  }
  result.derivatives.assign(static_cast<std::size_t>(options.derivatives),
                            MarkerTrajectories(T, data.marker_names(), data.time_base()));
  result.reports.resize(M);

  Eigen::VectorXd t(static_cast<Eigen::Index>(T));
  for (std::size_t i = 0; i < T; ++i) t[static_cast<Eigen::Index>(i)] = data.time_base().time_s(i);

  // Markers are independent: each thread takes every n-th marker and writes only that
  // marker's samples and report, so the result is the same for any thread count. The first
  // error (in marker order) is rethrown.
  auto smooth_marker = [&](std::size_t m) {
    Eigen::MatrixXd y(static_cast<Eigen::Index>(T), 3);
    std::size_t valid = 0;
    for (std::size_t i = 0; i < T; ++i) {
      const auto r = static_cast<Eigen::Index>(i);
      if (data.valid(i, m)) {
        y.row(r) = data.position(i, m).transpose();
        ++valid;
      } else {
        y.row(r).setConstant(kNaN);
      }
    }
    if (valid == 0) return;  // nothing to smooth; the output stays missing
    const SeriesSmoothing s = SmoothSeries(t, y, Eigen::VectorXd(), options);
    for (std::size_t i = 0; i < T; ++i) {
      if (!s.valid[i]) continue;
      const auto r = static_cast<Eigen::Index>(i);
      const std::uint64_t mask = data.valid(i, m) ? data.camera_mask(i, m) : 0;
      result.positions.SetSample(i, m, s.value.row(r).transpose(),
                                 MarkerTrajectories::kUnknownResidual, mask);
      for (std::size_t d = 0; d < s.derivatives.size(); ++d) {
        result.derivatives[d].SetSample(i, m, s.derivatives[d].row(r).transpose());
      }
    }
    result.reports[m] = s.reports;
  };
  ParallelFor(static_cast<long>(M), options.threads, 1, [&](long begin, long end) {
    for (long m = begin; m < end; ++m) smooth_marker(static_cast<std::size_t>(m));
  });
  return result;
}

}  // namespace kt::smoothing
