// The Wiener filter H = S/(S + N) (seed eq. 18) in the frequency domain, with spectral
// derivatives (iω)ⁿ·H and the end handling of spectral.h.
//
// Spectra use the power normalisation of spectral.h (|Y_k|²/M per bin; white noise of variance σ²
// has power σ² in every bin). By default both spectra are estimated from the data: the noise
// power N is flat (white), the mean power of the top `noise_band_fraction` of the frequency range;
// the signal power is S_k = max(P̄_k − N, 0), with P̄ the observed power averaged over
// 2·smoothing_half_width + 1 neighbouring bins, and (by default) S = 0 above the frequency where
// S/N falls under 1 for good (the SNR criterion of SelectCutoffSnr). Either spectrum can be
// replaced by the caller.
//
// Caveat (seed §IV-A): a short high-frequency peak of the signal hardly shows in the spectrum of
// the whole record, so its frequencies get a small gain and the peak is attenuated.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <optional>

#include "kinetrace/smoothing/signal.h"
#include "kinetrace/smoothing/spectral.h"

namespace kt::smoothing {

struct WienerOptions {
  EndHandling ends = EndHandling::kPointSymmetric;
  Detrend detrend = Detrend::kNone;
  int derivatives = 0;  // 0 … 6, as IdealLowPassOptions::derivatives (Nyquist rule included)
  double noise_band_fraction = 0.25;  // the band for the automatic noise floor, see above
  int smoothing_half_width = 1;       // bins each side for the automatic signal spectrum
  // Automatic signal spectrum only: S is set to 0 from the first bin above DC where the smoothed
  // SNR = S/N falls under 1 and stays under 1 on average over the persistence run (the signal is
  // taken as band-limited there: the seed's §II-D criterion, as in SelectCutoffSnr). Without it,
  // the many noise bins whose smoothed power happens to exceed the floor pass with a partial gain —
  // noise that the (iω)ⁿ factor of a derivative amplifies.
  bool zero_signal_above_snr_crossing = true;
  double persistence_fraction = 0.05;  // as SnrCutoffOptions::persistence_fraction
  // A known noise variance σ² (unit of y squared): white-noise floor N_k = σ².
  std::optional<double> noise_variance;
  // Caller spectra as functions of frequency (Hz ≥ 0, power per bin as above). When set they
  // replace the automatic estimate (noise_power wins over noise_variance).
  std::function<double(double)> noise_power;
  std::function<double(double)> signal_power;
};

struct WienerReport {
  double noise_power = 0.0;  // the (mean) noise power per bin that was used (σ² if white)
  int transform_length = 0;  // M
  // The frequency from which S was set to 0 by zero_signal_above_snr_crossing (Hz); fs/2 when
  // nothing was zeroed (also with caller spectra or the option off).
  double signal_band_limit_hz = 0.0;
  Curve gain;               // "gain" H versus "frequency_hz", one-sided
  Curve spectrum;           // "spectrum": observed power (unsmoothed), one-sided
  Curve signal_power;       // "signal_power": S used
  Curve noise_power_curve;  // "noise_power": N used
};

// Filters y (sampled at sample_rate_hz) with the Wiener filter and returns the filtered samples
// and the requested derivatives (unit of y / s^k).
// Errors: kt::Error::Usage if N < 4, fs ≤ 0, derivatives ∉ [0, 6], a sample is not finite,
// noise_band_fraction ∉ (0, 1], smoothing_half_width < 0, persistence_fraction ∉ [0, 1],
// noise_variance ≤ 0, a caller spectrum returns a negative or non-finite value, or S + N is 0 at a
// bin.
SmoothedSignal WienerFilter(const Eigen::VectorXd& y, double sample_rate_hz,
                            const WienerOptions& options = {}, WienerReport* report = nullptr);

}  // namespace kt::smoothing
