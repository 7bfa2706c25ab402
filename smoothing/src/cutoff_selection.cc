#include "kinetrace/smoothing/cutoff_selection.h"

#include "golden_section.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <string>
#include <unsupported/Eigen/FFT>
#include <vector>

#include "kinetrace/core/error.h"

namespace kt::smoothing {
namespace {

// The largest cutoff whose design cutoff stays below Nyquist for these filter options.
double MaxUsableCutoff(const ButterworthOptions& filter, double fs) {
  const double c = filter.correct_double_pass ? DoublePassCorrection(filter.order) : 1.0;
  return 0.5 * fs * c * (1.0 - 1e-9);
}

std::vector<double> Grid(const CutoffGrid& grid, double fs, double default_max,
                         const ButterworthOptions& filter) {
  if (!(fs > 0.0) || !std::isfinite(fs)) throw Error::Usage("sample rate must be > 0 Hz");
  CutoffGrid g = grid;
  if (!(g.max_hz > 0.0)) g.max_hz = std::min(default_max, MaxUsableCutoff(filter, fs));
  return CutoffGridValues(g, g.max_hz);
}

// Filtered signal for one cutoff (no derivatives).
Eigen::VectorXd Smooth(const Eigen::VectorXd& y, double fs, ButterworthOptions options,
                       double cutoff_hz) {
  options.cutoff_hz = cutoff_hz;
  options.derivatives = 0;
  return ButterworthFilter(y, fs, options).value;
}

Curve MakeCurve(std::string name, std::string x_label, std::string y_label) {
  return Curve{std::move(name), std::move(x_label), std::move(y_label), {}, {}};
}

// r₁/r₀ of the mean-removed residual (seed eq. 23).
double LagOneRatio(const Eigen::VectorXd& e) {
  const double mean = e.mean();
  const Eigen::VectorXd d = e.array() - mean;
  const double r0 = d.squaredNorm();
  if (!(r0 > 0.0)) return 0.0;
  const Eigen::Index n = d.size();
  const double r1 = n > 1 ? d.head(n - 1).dot(d.tail(n - 1)) : 0.0;
  return r1 / r0;
}

}  // namespace

std::vector<double> CutoffGridValues(const CutoffGrid& grid, double default_max_hz) {
  const double max_hz = grid.max_hz > 0.0 ? grid.max_hz : default_max_hz;
  if (!(grid.min_hz > 0.0) || !std::isfinite(grid.min_hz)) {
    throw Error::Usage("cutoff grid minimum must be > 0 Hz");
  }
  if (!(grid.step_hz > 0.0) || !std::isfinite(grid.step_hz)) {
    throw Error::Usage("cutoff grid step must be > 0 Hz");
  }
  if (!(max_hz >= grid.min_hz) || !std::isfinite(max_hz)) {
    throw Error::Usage("cutoff grid maximum must be >= its minimum " + FormatNumber(grid.min_hz) +
                       " Hz (got " + FormatNumber(max_hz) + " Hz)");
  }
  const double count = std::floor((max_hz - grid.min_hz) / grid.step_hz + 1e-9) + 1.0;
  if (count > 1e6) throw Error::Usage("cutoff grid has more than 1e6 values");
  std::vector<double> values(static_cast<size_t>(count));
  for (size_t i = 0; i < values.size(); ++i) values[i] = grid.min_hz + grid.step_hz * i;
  return values;
}

Eigen::VectorXd NormalizedAutocorrelation(const Eigen::VectorXd& x) {
  const Eigen::Index n = x.size();
  if (n == 0) return Eigen::VectorXd();
  Eigen::VectorXd r = Eigen::VectorXd::Zero(2 * n - 1);
  const double energy = x.squaredNorm();
  if (!(energy > 0.0)) return r;
  if (n == 1) {
    r[0] = 1.0;
    return r;
  }
  // Zero-pad to a power of two ≥ 2N − 1 so the circular correlation equals the linear one.
  size_t len = 4;
  while (len < static_cast<size_t>(2 * n - 1)) len <<= 1;
  // A complex transform of length ≥ 4 (Eigen's kissfft crashes on length-1 transforms).
  std::vector<std::complex<double>> buf(len, std::complex<double>(0.0, 0.0));
  for (Eigen::Index i = 0; i < n; ++i) buf[i] = x[i];
  Eigen::FFT<double> fft;
  std::vector<std::complex<double>> spectrum;
  fft.fwd(spectrum, buf);
  for (auto& c : spectrum) c = std::complex<double>(std::norm(c), 0.0);
  std::vector<std::complex<double>> corr;
  fft.inv(corr, spectrum);
  for (Eigen::Index k = 0; k < n; ++k) {
    const double v = corr[k].real() / energy;
    r[n - 1 + k] = v;
    r[n - 1 - k] = v;
  }
  r[n - 1] = 1.0;
  return r;
}

// ---- Seed ---------------------------------------------------------------------------------

SeedAutocorrelationResult SelectCutoffSeedAutocorrelation(
    const Eigen::VectorXd& y, double sample_rate_hz, const SeedAutocorrelationOptions& options) {
  if (!(options.threshold > 0.0)) throw Error::Usage("autocorrelation threshold must be > 0");
  const std::vector<double> grid =
      Grid(options.grid, sample_rate_hz, 0.25 * sample_rate_hz, options.filter);
  SeedAutocorrelationResult result;
  result.curve = MakeCurve("r1_over_r0", "cutoff_hz", "r1_over_r0");
  double best = std::numeric_limits<double>::infinity();
  for (double fc : grid) {
    const Eigen::VectorXd residual = y - Smooth(y, sample_rate_hz, options.filter, fc);
    const double ratio = LagOneRatio(residual);
    result.curve.x.push_back(fc);
    result.curve.y.push_back(ratio);
    if (std::abs(ratio) < best) {
      best = std::abs(ratio);
      result.cutoff_hz = fc;
    }
    if (std::abs(ratio) < options.threshold) {
      result.cutoff_hz = fc;
      result.threshold_reached = true;
      break;
    }
  }
  return result;
}

// ---- Challis ------------------------------------------------------------------------------

ButterworthOptions ChallisFilterOptions(int order, double cutoff_hz, int derivatives) {
  ButterworthOptions o;
  o.order = order;
  o.cutoff_hz = cutoff_hz;
  o.correct_double_pass = true;
  o.padding = Padding::kOdd;
  o.pad_length = PadLength::kMatlab;
  o.extension = Extension::kPointSymmetric;
  o.extension_fraction = 0.3;
  o.derivatives = derivatives;
  o.differentiate_before_unpadding = true;
  return o;
}

ChallisResult SelectCutoffChallis(const Eigen::VectorXd& y, double sample_rate_hz,
                                  const ChallisOptions& options) {
  const ButterworthOptions filter = ChallisFilterOptions(options.order);
  const std::vector<double> grid =
      Grid(options.grid, sample_rate_hz, 0.25 * sample_rate_hz, filter);
  ChallisResult result;
  result.curve = MakeCurve("sum_abs_autocorrelation", "cutoff_hz", "sum_abs_r");
  double best = std::numeric_limits<double>::infinity();
  for (double fc : grid) {
    const Eigen::VectorXd residual = Smooth(y, sample_rate_hz, filter, fc) - y;
    const double s = NormalizedAutocorrelation(residual).cwiseAbs().sum();
    result.curve.x.push_back(fc);
    result.curve.y.push_back(s);
    if (s < best) {
      best = s;
      result.cutoff_hz = fc;
    }
  }
  result.sum_abs_autocorrelation = best;
  result.design_cutoff_hz = result.cutoff_hz / DoublePassCorrection(options.order);
  return result;
}

// ---- Winter -------------------------------------------------------------------------------

ResidualAnalysisResult SelectCutoffResidualAnalysis(const Eigen::VectorXd& y, double sample_rate_hz,
                                                    const ResidualAnalysisOptions& options) {
  const std::vector<double> grid =
      Grid(options.grid, sample_rate_hz, 0.25 * sample_rate_hz, options.filter);
  ResidualAnalysisResult result;
  result.curve = MakeCurve("residual_rms", "cutoff_hz", "residual_rms");
  const double n = static_cast<double>(y.size());
  for (double fc : grid) {
    const Eigen::VectorXd residual = y - Smooth(y, sample_rate_hz, options.filter, fc);
    result.curve.x.push_back(fc);
    result.curve.y.push_back(std::sqrt(residual.squaredNorm() / n));
  }
  result.tail_min_hz = options.tail_min_hz > 0.0 ? options.tail_min_hz : 0.15 * sample_rate_hz;
  result.tail_max_hz = std::min(
      options.tail_max_hz > 0.0 ? options.tail_max_hz : 0.25 * sample_rate_hz, grid.back());
  // Least-squares line R = a + b·fc over the tail points.
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  int count = 0;
  for (size_t i = 0; i < grid.size(); ++i) {
    const double fc = grid[i];
    if (fc < result.tail_min_hz - 1e-9 || fc > result.tail_max_hz + 1e-9) continue;
    const double r = result.curve.y[i];
    sx += fc;
    sy += r;
    sxx += fc * fc;
    sxy += fc * r;
    ++count;
  }
  if (count < 2) {
    throw Error::Usage("residual analysis: the tail [" + FormatNumber(result.tail_min_hz) + ", " +
                       FormatNumber(result.tail_max_hz) + "] Hz holds fewer than 2 grid cutoffs");
  }
  const double denom = count * sxx - sx * sx;
  result.slope = denom > 0.0 ? (count * sxy - sx * sy) / denom : 0.0;
  result.intercept = (sy - result.slope * sx) / count;
  const double a = result.intercept;
  const std::vector<double>& r = result.curve.y;
  result.cutoff_hz = grid.back();
  if (r[0] <= a) {
    result.cutoff_hz = grid[0];
  } else {
    for (size_t i = 1; i < grid.size(); ++i) {
      if (r[i] <= a) {
        const double t = (r[i - 1] - a) / (r[i - 1] - r[i]);
        result.cutoff_hz = grid[i - 1] + t * (grid[i] - grid[i - 1]);
        break;
      }
    }
  }
  return result;
}

// ---- GCV ----------------------------------------------------------------------------------

double ButterworthSmootherTrace(int n, double sample_rate_hz, const ButterworthOptions& options,
                                TraceMethod method) {
  if (n < 1) throw Error::Usage("smoother trace needs n >= 1");
  if (method == TraceMethod::kFrequencyDomain) {
    const double design = DesignCutoffHz(options.cutoff_hz, sample_rate_hz, options.order,
                                         options.correct_double_pass);
    const ButterworthCoefficients c = DesignButterworth(options.order, design, sample_rate_hz);
    double trace = 0.0;
    for (int k = 0; k < n; ++k) trace += DualPassGain(c, sample_rate_hz * k / n, sample_rate_hz);
    return trace;
  }
  if (n > 20000) {
    throw Error::Usage(
        "exact smoother trace is O(N^2); use the frequency-domain trace for N > "
        "20000 (got " +
        std::to_string(n) + ")");
  }
  ButterworthOptions o = options;
  o.derivatives = 0;
  double trace = 0.0;
  Eigen::VectorXd e = Eigen::VectorXd::Zero(n);
  for (int i = 0; i < n; ++i) {
    e[i] = 1.0;
    trace += ButterworthFilter(e, sample_rate_hz, o).value[i];
    e[i] = 0.0;
  }
  return trace;
}

ButterworthGcvResult SelectCutoffGcv(const Eigen::VectorXd& y, double sample_rate_hz,
                                     const ButterworthGcvOptions& options) {
  const std::vector<double> grid =
      Grid(options.grid, sample_rate_hz, 0.45 * sample_rate_hz, options.filter);
  const int n = static_cast<int>(y.size());
  auto evaluate = [&](double fc, double* trace_out) {
    ButterworthOptions o = options.filter;
    o.cutoff_hz = fc;
    const double rss = (y - Smooth(y, sample_rate_hz, o, fc)).squaredNorm();
    const double trace = ButterworthSmootherTrace(n, sample_rate_hz, o, options.trace);
    if (trace_out != nullptr) *trace_out = trace;
    const double dof = n - trace;
    return dof > 0.0 ? rss / (dof * dof) : std::numeric_limits<double>::infinity();
  };
  ButterworthGcvResult result;
  result.curve = MakeCurve("gcv", "cutoff_hz", "gcv");
  size_t best = 0;
  for (size_t i = 0; i < grid.size(); ++i) {
    const double g = evaluate(grid[i], nullptr);
    result.curve.x.push_back(grid[i]);
    result.curve.y.push_back(g);
    if (g < result.curve.y[best]) best = i;
  }
  result.cutoff_hz = grid[best];
  result.gcv = result.curve.y[best];
  if (options.refine && grid.size() > 1) {
    // Golden-section search on the bracket formed by the grid neighbours of the minimum.
    double lo = grid[best == 0 ? 0 : best - 1];
    double hi = grid[std::min(best + 1, grid.size() - 1)];
    const internal::Minimum refined = internal::GoldenSectionMinimize(
        [&](double fc) { return evaluate(fc, nullptr); }, lo, hi, 1e-6 * hi, 42);
    const double xr = refined.x;
    const double fr = refined.f;
    if (fr < result.gcv) {
      result.cutoff_hz = xr;
      result.gcv = fr;
    }
  }
  evaluate(result.cutoff_hz, &result.trace);
  return result;
}

}  // namespace kt::smoothing
