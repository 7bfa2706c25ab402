// Frequency-domain smoothing of equidistant samples: the ideal low-pass (seed eq. 16) with
// spectral derivatives (seed eq. 14: F(x⁽ⁿ⁾) = Y·(iω)ⁿ·H), a one-sided spectrum helper, and two
// cutoff selectors in the frequency domain: GCV (seed eq. 19–21) and the SNR < 1 criterion (seed
// §II-D).
//
// End handling. The discrete Fourier transform treats the samples as one period of a periodic
// signal; a signal whose ends do not match then "wraps" and the filter rings at both ends. Before
// transforming, the samples y[0..N−1] can be
//   * detrended: a line is removed (the line through the two end samples, or the least-squares
//     line) and added back afterwards, with its slope added to the first derivative;
//   * extended: mirror (even) extension y[0..N−1], y[N−2..1] (length M = 2N − 2, the DCT-I
//     symmetry), or point-symmetric (odd) extension about the end samples — which is the same as
//     removing the line through the end samples and extending the remainder oddly (the DST-I
//     symmetry, length M = 2N − 2).
// Which combinations are exact (reproduce the band-limited part without end error):
//   * kPeriodic, no detrend: signals that are periodic with period N·dt and band-limited (sums of
//     sinusoids at the DFT frequencies k·fs/N).
//   * kPeriodic + a detrend: such a periodic signal plus a straight line (the end-point line
//     makes the detrended signal continuous across the wrap; the slope still jumps).
//   * kMirror: cosine series Σ c_k cos(π k n /(N−1)), i.e. signals whose odd derivatives vanish
//     at both ends; otherwise the extension has a kink (slope sign flip) at each end, an error of
//     order slope/ωc there, much smaller than the jump of the periodic wrap.
//   * kMirror + a detrend: a line plus such a cosine series. For other data it helps only if
//     the detrended end slopes are smaller than the raw ones (not generally the case).
//   * kPointSymmetric: a line plus a sine series Σ s_k sin(π k n /(N−1)), i.e. signals whose
//     even derivatives of order ≥ 2 vanish at both ends; otherwise the extension is continuous in
//     value and slope and only the curvature flips — the smallest end error of the three for
//     smooth non-periodic data. The detrend option has no effect here (the end-point line is
//     always removed).
// Spectral derivatives of the line are added analytically (its slope to the first derivative).
// End errors of the combinations on a test signal: docs/decisions.md, "Spectral end handling".
//
// Power normalisation used throughout (spectra, noise levels, Wiener spectra): for a transform
// Y_k of M (extended) samples, the power of bin k is |Y_k|² / M, so white noise of variance σ²
// has expected power σ² in every bin, and the mean of the power over all M bins equals the mean
// square of the (extended) samples (Parseval).
#pragma once

#include <Eigen/Core>
#include <optional>

#include "kinetrace/smoothing/signal.h"

namespace kt::smoothing {

// How the ends are treated before the FFT (see the file comment).
enum class EndHandling {
  kPeriodic,        // no extension: the N samples are one period
  kMirror,          // even extension, length 2N − 2
  kPointSymmetric,  // odd extension about the end samples, length 2N − 2
};

// A line removed before and added back after filtering (ignored for kPointSymmetric).
enum class Detrend {
  kNone,
  kEndPoints,     // the line through (t_0, y_0) and (t_{N−1}, y_{N−1})
  kLeastSquares,  // the least-squares line through all samples
};

enum class SpectrumScale {
  kPower,      // |Y_k|² / M (see the file comment)
  kAmplitude,  // the amplitude of a sinusoid at that bin: 2|Y_k|/M, |Y_k|/M at DC and Nyquist
};

// The one-sided spectrum of samples y taken at sample_rate_hz, after the given detrending and
// extension: x = frequencies k·fs/M for k = 0 … ⌊M/2⌋ (name "spectrum", x_label "frequency_hz",
// y_label "power" or "amplitude"). Errors: kt::Error::Usage if N < 4, fs ≤ 0 or not finite, or a
// sample is not finite.
Curve Spectrum(const Eigen::VectorXd& y, double sample_rate_hz,
               SpectrumScale scale = SpectrumScale::kPower,
               EndHandling ends = EndHandling::kPeriodic, Detrend detrend = Detrend::kNone);

struct IdealLowPassOptions {
  double cutoff_hz = 6.0;  // bins with frequency |f| ≤ cutoff_hz pass (gain 1), the rest get 0
  EndHandling ends = EndHandling::kPointSymmetric;
  Detrend detrend = Detrend::kNone;
  // Derivatives 1 … `derivatives` are returned, computed spectrally by (iω)ⁿ·H (0 … 6). For odd
  // orders the Nyquist bin of an even transform length is zeroed (its derivative is not a real
  // sinusoid); for even orders it is kept.
  int derivatives = 0;
};

struct IdealLowPassReport {
  double cutoff_hz = 0.0;        // as requested
  int transform_length = 0;      // M (N, or 2N − 2 with an extension)
  double frequency_step_hz = 0;  // fs / M
  // The trace of the smoothing matrix on the N samples (the equivalent number of parameters,
  // seed eq. 21): the number of passed bins for kPeriodic (±f counted separately), the number of
  // passed non-negative bins for kMirror, 2 + the passed positive bins for kPointSymmetric;
  // corrected exactly for a detrend line.
  double trace = 0.0;
  Curve gain;      // "gain" versus "frequency_hz": 1 for passed bins, 0 for stopped ones
  Curve spectrum;  // "spectrum": power of the (detrended, extended) input, one-sided
};

// Smooths y (sampled at sample_rate_hz) with the ideal low-pass and returns the smoothed samples
// and the requested derivatives (unit of y / s^k). O(M log M): lengths whose largest prime factor
// is > 61 are transformed with Bluestein's algorithm on a power-of-two FFT.
// Errors: kt::Error::Usage if N < 4, fs ≤ 0, cutoff_hz < 0 or not finite, derivatives ∉ [0, 6],
// or a sample is not finite.
SmoothedSignal IdealLowPass(const Eigen::VectorXd& y, double sample_rate_hz,
                            const IdealLowPassOptions& options,
                            IdealLowPassReport* report = nullptr);

struct IdealLowPassGcvOptions {
  EndHandling ends = EndHandling::kPointSymmetric;
  Detrend detrend = Detrend::kNone;
  // Candidate cutoffs are the bin frequencies k·fs/M between these bounds (Hz; the upper bound
  // defaults to fs/2). The cutoff that passes every bin (trace = N) is never a candidate.
  double min_cutoff_hz = 0.0;
  std::optional<double> max_cutoff_hz;
};

struct IdealLowPassGcvResult {
  double cutoff_hz = 0.0;  // the minimiser (a bin frequency)
  double gcv = 0.0;        // its score
  double trace = 0.0;      // tr(A) at the minimiser
  double rss = 0.0;        // residual sum of squares at the minimiser
  // "gcv" versus "cutoff_hz": GCV(fc) = (RSS/N) / (1 − tr(A)/N)² for every candidate bin.
  Curve gcv_curve;
};

// Chooses the ideal low-pass cutoff by generalised cross-validation (seed eq. 19–21). The RSS of
// every candidate comes from the spectrum (Parseval): for kPeriodic it is the exact
// Σ(y − x)²; with an even or odd extension the residual of the extended signal is the extension
// of the residual, and RSS = ½‖residual of the extension‖², which is exact for kPointSymmetric
// (its residual vanishes at the ends) and for kMirror equals Σ wᵢ (yᵢ − xᵢ)² with the two end
// samples weighted ½. tr(A) as in IdealLowPassReport::trace (the detrend correction is computed
// exactly from the spectra of the constant and the ramp). One FFT per call: O(M log M).
// Errors: as IdealLowPass, and kt::Error::Usage if no candidate lies between the bounds.
IdealLowPassGcvResult SelectCutoffGcv(const Eigen::VectorXd& y, double sample_rate_hz,
                                      const IdealLowPassGcvOptions& options = {});

struct SnrCutoffOptions {
  EndHandling ends = EndHandling::kPointSymmetric;
  Detrend detrend = Detrend::kNone;
  // The noise level is the mean power of the bins in the top `noise_band_fraction` of the
  // frequency range (f ≥ (1 − fraction)·fs/2; default: the top 25 %), where the spectrum of a
  // smooth movement is assumed flat and noise-dominated. Overridden by noise_variance (σ², unit
  // of y squared: white noise of variance σ² has power σ² per bin).
  double noise_band_fraction = 0.25;
  std::optional<double> noise_variance;
  // The observed power is averaged over 2·smoothing_half_width + 1 neighbouring bins before the
  // comparison (single periodogram bins scatter like an exponential variable).
  int smoothing_half_width = 1;
  // For a crossing to count, the mean SNR over the following bins spanning this fraction of
  // [0, fs/2] (at least one bin) must be under 1 too: a spectrum with gaps — separated lines, or
  // the odd-harmonics-only spectrum of a trend under mirror extension (a triangle wave) — dips
  // under the noise inside the signal band, which is not its end (single noise bins above the
  // level do not break the run either). 0: the first bin under 1.
  double persistence_fraction = 0.05;
};

struct SnrCutoffResult {
  double cutoff_hz = 0.0;    // where SNR first falls under 1 (linear interpolation between bins)
  double noise_power = 0.0;  // the noise level per bin (σ² for white noise)
  Curve spectrum;            // "spectrum": smoothed observed power versus "frequency_hz"
  Curve noise;               // "noise_level": the constant noise power
  Curve snr;                 // "snr": max(smoothed power − noise, 0) / noise
};

// The SNR < 1 criterion (seed §II-D): the signal power is estimated as the smoothed observed
// power minus the noise level; the cutoff is the first frequency above DC at which signal/noise
// falls under 1 and stays under 1 on average over the persistence run (interpolated linearly
// between that bin and the one before). If it never does, the cutoff is fs/2. Errors: as Spectrum,
// and kt::Error::Usage if noise_band_fraction ∉ (0, 1], the band holds no bin, the noise level is
// not positive, smoothing_half_width < 0, or persistence_fraction ∉ [0, 1].
SnrCutoffResult SelectCutoffSnr(const Eigen::VectorXd& y, double sample_rate_hz,
                                const SnrCutoffOptions& options = {});

}  // namespace kt::smoothing
