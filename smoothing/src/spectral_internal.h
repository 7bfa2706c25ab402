// Internal helpers shared by the frequency-domain smoothers (spectral.cc, wiener.cc): a DFT for
// any length, and the detrend/extension/back-transform machinery of spectral.h.
#pragma once

#include <Eigen/Core>
#include <complex>
#include <vector>

#include "kinetrace/smoothing/signal.h"
#include "kinetrace/smoothing/spectral.h"

namespace kt::smoothing::internal {

using Complex = std::complex<double>;

// X_k = Σ_n x_n e^{−2πi kn/M} for any length M ≥ 1. Lengths whose largest prime factor exceeds 61
// go through Bluestein's chirp-z algorithm on a power-of-two FFT (O(M log M) for primes).
std::vector<Complex> ForwardDft(const std::vector<Complex>& x);
// x_n = (1/M) Σ_k X_k e^{+2πi kn/M}.
std::vector<Complex> InverseDft(const std::vector<Complex>& spectrum);

// Throws kt::Error::Usage unless N ≥ 4, fs is finite and > 0, and every sample is finite.
void ValidateSignal(const Eigen::VectorXd& y, double sample_rate_hz, const char* who);

// The detrended, extended signal and its transform.
struct Prepared {
  int n = 0;        // N original samples
  int m = 0;        // M transform length
  double fs = 0.0;  // sample rate, Hz
  EndHandling ends = EndHandling::kPeriodic;
  Detrend detrend = Detrend::kNone;  // the detrend actually applied (kEndPoints for odd ext.)
  double line_offset = 0.0;          // removed line: offset + slope · i (i = sample index)
  double line_slope = 0.0;           // per sample
  std::vector<Complex> spectrum;     // transform of the extended, detrended samples (M bins)
};

Prepared Prepare(const Eigen::VectorXd& y, double sample_rate_hz, EndHandling ends,
                 Detrend detrend);

// One-sided index j = 0 … ⌊M/2⌋ of bin k, and its frequency j·fs/M.
inline int OneSided(int k, int m) { return k <= m / 2 ? k : m - k; }

// Power |Y_j|²/M of the one-sided bins j = 0 … ⌊M/2⌋.
std::vector<double> OneSidedPower(const Prepared& p);

// Applies the real, even gain gain[j] (j = 0 … ⌊M/2⌋) and returns the N smoothed samples with
// derivatives 1 … `derivatives` ((iω)ⁿ; odd orders zero the Nyquist bin), the line added back.
SmoothedSignal ApplyGain(const Prepared& p, const std::vector<double>& gain, int derivatives);

// tr(A) of the smoother with the one-sided gain (see IdealLowPassReport::trace), exact for any
// real even gain, including the detrend correction.
double SmootherTrace(const Prepared& p, const std::vector<double>& gain);

// Per one-sided bin j: the contribution of bin group j to tr(A) (without the constant part) —
// trace = base + Σ_j gain[j] · per_bin[j]. Used by the GCV selector for cumulative sums.
struct TraceTerms {
  double base = 0.0;
  std::vector<double> per_bin;
};
TraceTerms SmootherTraceTerms(const Prepared& p);

// The first one-sided bin j ≥ 1 where snr < 1 and the mean of snr over bins j … j + run − 1 (fewer
// at the end) is < 1 too; snr.size() if there is none.
int FirstPersistentCrossing(const std::vector<double>& snr, int run);

// The run length in bins for a persistence given as a fraction of the band [0, fs/2]: at least 1.
int PersistenceRun(double fraction, int half);

// A one-sided curve "name" with x = j·fs/M.
Curve OneSidedCurve(const Prepared& p, const char* name, const char* y_label,
                    const std::vector<double>& values);

}  // namespace kt::smoothing::internal
