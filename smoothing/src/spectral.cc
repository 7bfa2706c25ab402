#include "kinetrace/smoothing/spectral.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "kinetrace/core/error.h"
#include "spectral_internal.h"

namespace kt::smoothing {
namespace {

using internal::Prepared;

void ValidateDerivatives(int derivatives, const char* who) {
  if (derivatives < 0 || derivatives > 6) {
    throw Error::Usage(std::string(who) + ": derivatives must be in 0 … 6, got " +
                       std::to_string(derivatives));
  }
}

}  // namespace

Curve Spectrum(const Eigen::VectorXd& y, double sample_rate_hz, SpectrumScale scale,
               EndHandling ends, Detrend detrend) {
  internal::ValidateSignal(y, sample_rate_hz, "Spectrum");
  const Prepared p = internal::Prepare(y, sample_rate_hz, ends, detrend);
  std::vector<double> values = internal::OneSidedPower(p);
  if (scale == SpectrumScale::kAmplitude) {
    for (size_t j = 0; j < values.size(); ++j) {
      const double magnitude = std::abs(p.spectrum[j]) / p.m;
      const bool single = j == 0 || 2 * j == static_cast<size_t>(p.m);
      values[j] = single ? magnitude : 2.0 * magnitude;
    }
    return internal::OneSidedCurve(p, "spectrum", "amplitude", values);
  }
  return internal::OneSidedCurve(p, "spectrum", "power", values);
}

SmoothedSignal IdealLowPass(const Eigen::VectorXd& y, double sample_rate_hz,
                            const IdealLowPassOptions& options, IdealLowPassReport* report) {
  internal::ValidateSignal(y, sample_rate_hz, "IdealLowPass");
  ValidateDerivatives(options.derivatives, "IdealLowPass");
  if (!std::isfinite(options.cutoff_hz) || options.cutoff_hz < 0.0) {
    throw Error::Usage("IdealLowPass: cutoff_hz must be finite and ≥ 0");
  }
  const Prepared p = internal::Prepare(y, sample_rate_hz, options.ends, options.detrend);
  const int half = p.m / 2;
  std::vector<double> gain(half + 1);
  const double step = p.fs / p.m;
  // A relative tolerance so that a cutoff given as exactly a bin frequency passes that bin.
  const double tolerance = 1e-9 * step;
  for (int j = 0; j <= half; ++j) gain[j] = j * step <= options.cutoff_hz + tolerance ? 1.0 : 0.0;
  SmoothedSignal out = internal::ApplyGain(p, gain, options.derivatives);
  if (report != nullptr) {
    report->cutoff_hz = options.cutoff_hz;
    report->transform_length = p.m;
    report->frequency_step_hz = step;
    report->trace = internal::SmootherTrace(p, gain);
    report->gain = internal::OneSidedCurve(p, "gain", "gain", gain);
    report->spectrum = internal::OneSidedCurve(p, "spectrum", "power", internal::OneSidedPower(p));
  }
  return out;
}

IdealLowPassGcvResult SelectCutoffGcv(const Eigen::VectorXd& y, double sample_rate_hz,
                                      const IdealLowPassGcvOptions& options) {
  internal::ValidateSignal(y, sample_rate_hz, "SelectCutoffGcv");
  const double max_cutoff = options.max_cutoff_hz.value_or(0.5 * sample_rate_hz);
  if (!std::isfinite(options.min_cutoff_hz) || !std::isfinite(max_cutoff) ||
      options.min_cutoff_hz < 0.0 || max_cutoff < options.min_cutoff_hz) {
    throw Error::Usage("SelectCutoffGcv: need finite 0 ≤ min_cutoff_hz ≤ max_cutoff_hz");
  }
  const Prepared p = internal::Prepare(y, sample_rate_hz, options.ends, options.detrend);
  const int half = p.m / 2;
  const int n = p.n;
  const double step = p.fs / p.m;
  // Energy of each one-sided bin group (both ±k), and the total.
  std::vector<double> energy(half + 1, 0.0);
  double total = 0.0;
  for (int k = 0; k < p.m; ++k) {
    const double e = std::norm(p.spectrum[k]) / p.m;
    energy[internal::OneSided(k, p.m)] += e;
    total += e;
  }
  // RSS = (energy of the stopped bins) · (1 for a periodic transform, ½ for an extension).
  const double rss_factor = options.ends == EndHandling::kPeriodic ? 1.0 : 0.5;
  const internal::TraceTerms terms = internal::SmootherTraceTerms(p);
  IdealLowPassGcvResult result;
  result.gcv = std::numeric_limits<double>::infinity();
  result.gcv_curve.name = "gcv";
  result.gcv_curve.x_label = "cutoff_hz";
  result.gcv_curve.y_label = "gcv";
  double passed = 0.0;
  double trace = terms.base;
  const double tolerance = 1e-9 * step;
  bool any = false;
  for (int j = 0; j <= half; ++j) {
    passed += energy[j];
    trace += terms.per_bin[j];
    const double cutoff = j * step;
    if (cutoff < options.min_cutoff_hz - tolerance || cutoff > max_cutoff + tolerance) continue;
    const double dof = n - trace;
    if (dof < 0.5) continue;  // (nearly) interpolating: GCV undefined
    const double rss = std::max(0.0, (total - passed) * rss_factor);
    const double gcv = (rss / n) / ((dof / n) * (dof / n));
    result.gcv_curve.x.push_back(cutoff);
    result.gcv_curve.y.push_back(gcv);
    any = true;
    if (gcv < result.gcv) {
      result.gcv = gcv;
      result.cutoff_hz = cutoff;
      result.trace = trace;
      result.rss = rss;
    }
  }
  if (!any) throw Error::Usage("SelectCutoffGcv: no candidate cutoff between the bounds");
  return result;
}

SnrCutoffResult SelectCutoffSnr(const Eigen::VectorXd& y, double sample_rate_hz,
                                const SnrCutoffOptions& options) {
  internal::ValidateSignal(y, sample_rate_hz, "SelectCutoffSnr");
  if (!(options.noise_band_fraction > 0.0 && options.noise_band_fraction <= 1.0)) {
    throw Error::Usage("SelectCutoffSnr: noise_band_fraction must be in (0, 1]");
  }
  if (options.smoothing_half_width < 0) {
    throw Error::Usage("SelectCutoffSnr: smoothing_half_width must be ≥ 0");
  }
  if (!(options.persistence_fraction >= 0.0 && options.persistence_fraction <= 1.0)) {
    throw Error::Usage("SelectCutoffSnr: persistence_fraction must be in [0, 1]");
  }
  if (options.noise_variance &&
      !(std::isfinite(*options.noise_variance) && *options.noise_variance > 0.0)) {
    throw Error::Usage("SelectCutoffSnr: noise_variance must be finite and > 0");
  }
  const Prepared p = internal::Prepare(y, sample_rate_hz, options.ends, options.detrend);
  const std::vector<double> power = internal::OneSidedPower(p);
  const int half = p.m / 2;
  const double step = p.fs / p.m;
  double noise = 0.0;
  if (options.noise_variance) {
    noise = *options.noise_variance;
  } else {
    const double band_start = (1.0 - options.noise_band_fraction) * 0.5 * p.fs;
    int count = 0;
    for (int j = 1; j <= half; ++j) {
      if (j * step >= band_start - 1e-9 * step) {
        noise += power[j];
        ++count;
      }
    }
    if (count == 0) throw Error::Usage("SelectCutoffSnr: the noise band holds no frequency bin");
    noise /= count;
    if (!(noise > 0.0)) throw Error::Usage("SelectCutoffSnr: the noise level is zero");
  }
  // Moving average of the power over ±h bins (truncated at 0 and the Nyquist bin).
  const int h = options.smoothing_half_width;
  std::vector<double> smooth(half + 1);
  for (int j = 0; j <= half; ++j) {
    const int lo = std::max(0, j - h);
    const int hi = std::min(half, j + h);
    double s = 0.0;
    for (int i = lo; i <= hi; ++i) s += power[i];
    smooth[j] = s / (hi - lo + 1);
  }
  std::vector<double> snr(half + 1);
  for (int j = 0; j <= half; ++j) snr[j] = std::max(smooth[j] - noise, 0.0) / noise;
  SnrCutoffResult result;
  result.noise_power = noise;
  result.cutoff_hz = 0.5 * p.fs;
  const int j = internal::FirstPersistentCrossing(
      snr, internal::PersistenceRun(options.persistence_fraction, half));
  if (j <= half) {
    const double before = snr[j - 1];
    if (before >= 1.0) {
      result.cutoff_hz = (j - 1 + (before - 1.0) / (before - snr[j])) * step;
    } else {
      result.cutoff_hz = (j - 1) * step;
    }
  }
  result.spectrum = internal::OneSidedCurve(p, "spectrum", "power", smooth);
  result.noise =
      internal::OneSidedCurve(p, "noise_level", "power", std::vector<double>(half + 1, noise));
  result.snr = internal::OneSidedCurve(p, "snr", "snr", snr);
  return result;
}

}  // namespace kt::smoothing
