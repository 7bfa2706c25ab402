// Time-domain selectors of the Butterworth cutoff frequency (methods.md "Choosing the cutoff"):
//   * SelectCutoffSeedAutocorrelation — the seed's procedure (§IV-C, eq. 23): increase the
//     cutoff from 0.5 Hz in 0.1 Hz steps until the residual looks white (|r₁| < 0.1·r₀).
//   * SelectCutoffChallis — Challis 1999 as published: minimise Σ|r_k| over all lags.
//   * SelectCutoffResidualAnalysis — Winter's residual analysis.
//   * SelectCutoffGcv — generalised cross-validation of the dual-pass filter (eq. 19–22).
// Every selector filters with ButterworthFilter and the given ButterworthOptions (its cutoff_hz
// is ignored and replaced by each grid value); the returned cutoff_hz is in the same convention
// (see butterworth.h: with correct_double_pass the design cutoff is higher). Frequencies in Hz.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "kinetrace/smoothing/butterworth.h"
#include "kinetrace/smoothing/signal.h"

namespace kt::smoothing {

// The cutoffs tried: min_hz, min_hz + step_hz, ... ≤ max_hz (max_hz ≤ 0: the method's default,
// stated below). Usage error for min_hz ≤ 0, step_hz ≤ 0, max_hz < min_hz, or a grid cutoff
// whose design cutoff reaches fs/2.
struct CutoffGrid {
  double min_hz = 0.5;
  double max_hz = 0.0;
  double step_hz = 0.1;
};

// The grid values (max_hz ≤ 0 replaced by default_max_hz). At most 1e6 values (Usage error).
std::vector<double> CutoffGridValues(const CutoffGrid& grid, double default_max_hz);

// Normalised autocorrelation of x at lags −(N−1)…(N−1) WITHOUT removing the mean, like MATLAB
// xcorr(x, 'coeff'): r[k + N − 1] = Σ_i x_i x_{i+k} / Σ_i x_i². Computed by FFT (O(N log N)).
// All zeros for an all-zero x. Empty for empty x.
Eigen::VectorXd NormalizedAutocorrelation(const Eigen::VectorXd& x);

// ---- Seed §IV-C --------------------------------------------------------------------------
struct SeedAutocorrelationOptions {
  ButterworthOptions filter;  // order, padding, correction... (cutoff_hz ignored)
  CutoffGrid grid;            // default max: fs/4
  double threshold = 0.1;     // stop at the first cutoff with |r₁| < threshold·r₀
};

struct SeedAutocorrelationResult {
  double cutoff_hz = 0.0;  // the first grid cutoff meeting the rule; if none does, the grid
                           // cutoff with the smallest |r₁|/r₀ (threshold_reached = false)
  bool threshold_reached = false;
  // r₁/r₀ of the mean-removed residual y − x̂ (eq. 23) for each cutoff tried (the scan stops at
  // the chosen one): x "cutoff_hz", y "r1_over_r0".
  Curve curve;
};

// Usage errors: as ButterworthFilter, grid errors, threshold ≤ 0.
SeedAutocorrelationResult SelectCutoffSeedAutocorrelation(
    const Eigen::VectorXd& y, double sample_rate_hz, const SeedAutocorrelationOptions& options);

// ---- Challis 1999 ------------------------------------------------------------------------
// The filter conventions of Challis's published procedure, for the given order and cutoff:
// correct_double_pass = true, Extension::kPointSymmetric with fraction 0.3 (3 samples if
// N ≤ 20), MATLAB-style filtfilt (odd padding, PadLength::kMatlab, steady-state initial
// conditions), derivatives by central differences before unpadding.
ButterworthOptions ChallisFilterOptions(int order = 2, double cutoff_hz = 0.0, int derivatives = 0);

struct ChallisOptions {
  int order = 2;
  CutoffGrid grid;  // default 0.5 Hz … fs/4, step 0.1 Hz
};

struct ChallisResult {
  double cutoff_hz = 0.0;         // argmin Σ_k |r_k| (the first one on ties)
  double design_cutoff_hz = 0.0;  // cutoff_hz / (√2−1)^(1/(2n))
  double sum_abs_autocorrelation = 0.0;
  // Σ_k |r_k| of the residual (filtered − raw) per cutoff: x "cutoff_hz", y "sum_abs_r".
  Curve curve;
};

ChallisResult SelectCutoffChallis(const Eigen::VectorXd& y, double sample_rate_hz,
                                  const ChallisOptions& options = {});

// ---- Winter's residual analysis ----------------------------------------------------------
struct ResidualAnalysisOptions {
  ButterworthOptions filter;  // (cutoff_hz ignored)
  CutoffGrid grid;            // default max: 0.25·fs
  // The noise-dominated tail the line is fitted to: [tail_min_hz, tail_max_hz]; ≤ 0 means the
  // default [0.15·fs, 0.25·fs] (tail_max capped at the grid maximum). The fit uses the grid
  // points inside. Rationale: for white noise the dual-pass residual R(fc) is almost linear in
  // fc up to ≈ 0.3·fs and bends down towards Nyquist (the bilinear warping; sooner with the
  // double-pass correction). Measured on 20000 samples of white noise, the intercept of the line
  // over [0.15, 0.25]·fs is 0.995σ (uncorrected) / 1.002σ (corrected), while [0.25, 0.4]·fs
  // gives 1.06σ / 1.34σ. 0.15·fs lies above the band of oversampled movement data (e.g. 7.5 Hz
  // at 50 Hz, 15 Hz at 100 Hz); raise tail_min_hz for data with content closer to Nyquist.
  double tail_min_hz = 0.0;
  double tail_max_hz = 0.0;
};

struct ResidualAnalysisResult {
  double cutoff_hz = 0.0;  // the fc where R(fc) = intercept (linear interpolation between grid
                           // points; the first crossing from above). If R never falls to the
                           // intercept: the grid maximum.
  double intercept = 0.0;  // a ≈ noise rms (unit of y)
  double slope = 0.0;      // of the tail line, unit/Hz
  double tail_min_hz = 0.0;
  double tail_max_hz = 0.0;
  // R(fc) = sqrt(mean((y − x̂)²)) per grid cutoff: x "cutoff_hz", y "residual_rms".
  Curve curve;
};

// Usage errors: as ButterworthFilter, grid errors, fewer than 2 grid points in the tail.
ResidualAnalysisResult SelectCutoffResidualAnalysis(const Eigen::VectorXd& y, double sample_rate_hz,
                                                    const ResidualAnalysisOptions& options);

// ---- GCV ---------------------------------------------------------------------------------
enum class TraceMethod {
  // tr(A) ≈ Σ_k |H(ω_k)|² over the N DFT bins ω_k = 2πk/N (H the single-pass response at the
  // design cutoff): the trace of the circulant approximation, ignoring the ends. O(N).
  kFrequencyDomain,
  // tr(A) exactly, by filtering the N unit vectors with the full ButterworthFilter (ends,
  // padding and extension included). O(N²): only for small N (Usage error for N > 20000).
  kExact,
};

// tr(A) of the dual-pass smoother for N samples (options.cutoff_hz used).
double ButterworthSmootherTrace(int n, double sample_rate_hz, const ButterworthOptions& options,
                                TraceMethod method);

struct ButterworthGcvOptions {
  ButterworthOptions filter;  // (cutoff_hz ignored)
  CutoffGrid grid;            // default max: 0.45·fs (capped where the design cutoff hits fs/2)
  TraceMethod trace = TraceMethod::kFrequencyDomain;
  bool refine = true;  // golden-section refinement between the grid neighbours of the minimum
};

struct ButterworthGcvResult {
  double cutoff_hz = 0.0;
  double gcv = 0.0;    // ‖(I−A)y‖² / (tr(I−A))² at cutoff_hz (tr(I − A) = N − tr(A))
  double trace = 0.0;  // tr(A) at cutoff_hz
  // GCV per grid cutoff: x "cutoff_hz", y "gcv".
  Curve curve;
};

ButterworthGcvResult SelectCutoffGcv(const Eigen::VectorXd& y, double sample_rate_hz,
                                     const ButterworthGcvOptions& options);

}  // namespace kt::smoothing
