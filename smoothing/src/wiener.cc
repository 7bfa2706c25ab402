#include "kinetrace/smoothing/wiener.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "kinetrace/core/error.h"
#include "spectral_internal.h"

namespace kt::smoothing {

namespace {

// Throws unless options are in range (derivatives, noise band, smoothing, persistence, variance).
void ValidateWienerOptions(const WienerOptions& options) {
  if (options.derivatives < 0 || options.derivatives > 6) {
    throw Error::Usage("WienerFilter: derivatives must be in 0 … 6, got " +
                       std::to_string(options.derivatives));
  }
  if (!(options.noise_band_fraction > 0.0 && options.noise_band_fraction <= 1.0)) {
    throw Error::Usage("WienerFilter: noise_band_fraction must be in (0, 1]");
  }
  if (options.smoothing_half_width < 0) {
    throw Error::Usage("WienerFilter: smoothing_half_width must be ≥ 0");
  }
  if (!(options.persistence_fraction >= 0.0 && options.persistence_fraction <= 1.0)) {
    throw Error::Usage("WienerFilter: persistence_fraction must be in [0, 1]");
  }
  if (options.noise_variance &&
      !(std::isfinite(*options.noise_variance) && *options.noise_variance > 0.0)) {
    throw Error::Usage("WienerFilter: noise_variance must be finite and > 0");
  }
}

// v, or throws when a caller's `what` spectrum gave a negative or non-finite value.
double Checked(double v, const char* what) {
  if (!std::isfinite(v) || v < 0.0) {
    throw Error::Usage(std::string("WienerFilter: the caller's ") + what +
                       " spectrum returned a negative or non-finite value");
  }
  return v;
}

// Noise power per bin 0…half: the caller's spectrum, a given variance or the top band's mean.
std::vector<double> NoiseSpectrum(const internal::Prepared& p, const std::vector<double>& power,
                                  const WienerOptions& options, int half, double step) {
  const auto checked = Checked;
  std::vector<double> noise(half + 1);
  if (options.noise_power) {
    for (int j = 0; j <= half; ++j) noise[j] = checked(options.noise_power(j * step), "noise");
  } else {
    double level = 0.0;
    if (options.noise_variance) {
      level = *options.noise_variance;
    } else {
      const double band_start = (1.0 - options.noise_band_fraction) * 0.5 * p.fs;
      int count = 0;
      for (int j = 1; j <= half; ++j) {
        if (j * step >= band_start - 1e-9 * step) {
          level += power[j];
          ++count;
        }
      }
      if (count == 0) throw Error::Usage("WienerFilter: the noise band holds no frequency bin");
      level /= count;
    }
    std::fill(noise.begin(), noise.end(), level);
  }
  return noise;
}

// Signal power per bin (caller's, or smoothed power − noise, cut above the SNR crossing).
std::vector<double> SignalSpectrum(const internal::Prepared& p, const std::vector<double>& power,
                                   const std::vector<double>& noise, const WienerOptions& options,
                                   int half, double step, double* band_limit_hz_out) {
  const auto checked = Checked;
  std::vector<double> signal(half + 1);
  double& band_limit_hz = *band_limit_hz_out;
  band_limit_hz = 0.5 * p.fs;
  if (options.signal_power) {
    for (int j = 0; j <= half; ++j) signal[j] = checked(options.signal_power(j * step), "signal");
  } else {
    const int h = options.smoothing_half_width;
    for (int j = 0; j <= half; ++j) {
      const int lo = std::max(0, j - h);
      const int hi = std::min(half, j + h);
      double s = 0.0;
      for (int i = lo; i <= hi; ++i) s += power[i];
      signal[j] = std::max(s / (hi - lo + 1) - noise[j], 0.0);
    }
    if (options.zero_signal_above_snr_crossing) {
      std::vector<double> snr(half + 1);
      for (int j = 0; j <= half; ++j) snr[j] = noise[j] > 0.0 ? signal[j] / noise[j] : 2.0;
      const int run = internal::PersistenceRun(options.persistence_fraction, half);
      const int first = internal::FirstPersistentCrossing(snr, run);
      if (first <= half) band_limit_hz = first * step;
      for (int j = first; j <= half; ++j) signal[j] = 0.0;
    }
  }
  return signal;
}

// The Wiener gain S/(S+N) per bin; throws where S + N is 0.
std::vector<double> WienerGain(const std::vector<double>& signal, const std::vector<double>& noise,
                               int half, double step) {
  std::vector<double> gain(half + 1);
  for (int j = 0; j <= half; ++j) {
    const double denominator = signal[j] + noise[j];
    if (!(denominator > 0.0)) {
      throw Error::Usage("WienerFilter: signal + noise power is 0 at " + FormatNumber(j * step) +
                         " Hz");
    }
    gain[j] = signal[j] / denominator;
  }
  return gain;
}

// Fills *report with the noise level, transform length, band limit and the spectra.
void FillReport(const internal::Prepared& p, const std::vector<double>& power,
                const std::vector<double>& noise, const std::vector<double>& signal,
                const std::vector<double>& gain, int half, double band_limit_hz,
                WienerReport* report) {
  double mean_noise = 0.0;
  for (double v : noise) mean_noise += v;
  report->noise_power = mean_noise / (half + 1);
  report->transform_length = p.m;
  report->signal_band_limit_hz = band_limit_hz;
  report->gain = internal::OneSidedCurve(p, "gain", "gain", gain);
  report->spectrum = internal::OneSidedCurve(p, "spectrum", "power", power);
  report->signal_power = internal::OneSidedCurve(p, "signal_power", "power", signal);
  report->noise_power_curve = internal::OneSidedCurve(p, "noise_power", "power", noise);
}

}  // namespace

SmoothedSignal WienerFilter(const Eigen::VectorXd& y, double sample_rate_hz,
                            const WienerOptions& options, WienerReport* report) {
  internal::ValidateSignal(y, sample_rate_hz, "WienerFilter");
  ValidateWienerOptions(options);
  const internal::Prepared p = internal::Prepare(y, sample_rate_hz, options.ends, options.detrend);
  const std::vector<double> power = internal::OneSidedPower(p);
  const int half = p.m / 2;
  const double step = p.fs / p.m;

  // Noise spectrum.
  const std::vector<double> noise = NoiseSpectrum(p, power, options, half, step);
  // Signal spectrum.
  double band_limit_hz = 0.0;  // set by SignalSpectrum
  const std::vector<double> signal =
      SignalSpectrum(p, power, noise, options, half, step, &band_limit_hz);
  const std::vector<double> gain = WienerGain(signal, noise, half, step);
  SmoothedSignal out = internal::ApplyGain(p, gain, options.derivatives);
  if (report != nullptr) FillReport(p, power, noise, signal, gain, half, band_limit_hz, report);
  return out;
}

}  // namespace kt::smoothing
