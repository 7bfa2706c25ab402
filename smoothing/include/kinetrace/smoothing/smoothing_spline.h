// Generalised cross-validated smoothing splines of arbitrary half-order m = 1…5 (seed §IV-D,
// after Woltring 1986), written from the mathematics:
//
//   minimise  Σᵢ wᵢ (yᵢ − s(tᵢ))²  +  p ∫_{t₁}^{t_N} (s⁽ᵐ⁾(t))² dt
//
// over natural splines of degree 2m−1 with knots at the N (strictly increasing, possibly
// non-equidistant) data abscissae. m = 1 linear, 2 cubic, 3 quintic, 4 heptic, 5 nonic.
// p → 0 interpolates; p → ∞ gives the weighted least-squares polynomial of degree m−1.
//
// Several data sets (the columns of an N×K matrix, e.g. x/y/z of one marker) share one p:
// one factorisation per p, the criteria are summed over the sets.
//
// Implementation (generalised Reinsch form, Hutchinson & de Hoog 1985): with Q the N×(N−m)
// matrix of scaled m-th divided differences of the abscissae and R the (N−m)×(N−m) Gram matrix
// of the order-m B-splines on the knots, the fitted values are s = y − pW⁻¹Qγ with
// (R + pQᵀW⁻¹Q)γ = Qᵀy, a banded SPD system of half-bandwidth m formed directly from the data
// abscissae. Each p costs one banded factorisation, O(N·m²): LDLᵀ of the formed matrix for
// moderate p, and for large p an orthogonal (Givens) reduction of [R^½; √p W^−½Q] that never
// forms the matrix, so the condition number is not squared (m = 5 reaches equivalent cutoffs
// below 1 % of the sampling rate). tr(I − A) = p·tr(H⁻¹QᵀW⁻¹Q) = (N − m) − tr(H⁻¹R) uses only
// the band of H⁻¹ (Hutchinson–de Hoog / Erisman–Tinney recursion), O(N·m²). The representation
// used for evaluation (the Taylor coefficients of every piece) is built locally from the fitted
// values and γ (s⁽ᵐ⁾ = Σⱼ γⱼMⱼ), O(N·m²) with no further solve. Internally the time axis is mapped
// to u = (t − t₁)/T (T = mean sampling interval) and the weights to mean 1, so every result is
// independent of the time unit and of the data scale (to ~1e−10 relative at a given p).
// GCV / variance modes: a coarse scan of ≤ 12 points in log p, Brent's method on the best
// bracket, then one Newton step from five-point differences (reproducible optimum).
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include "kinetrace/smoothing/signal.h"

namespace kt::smoothing {

// How p is chosen (GCVSPL's modes 1–4, plus the equivalent-cutoff mode).
enum class SplineMode {
  kGivenP,         // value = p itself, in (data unit)²·s^(2m−1) per weight unit: used as given
  kGcv,            // value ignored: p minimises GCV(p) = (RSS/(nK)) / (tr(I−A)/n)²
  kGivenVariance,  // value = the known error variance σ² (data unit², > 0): p minimises the
                   // estimated true mean squared error R(p) = RSS/(nK) − σ² + 2σ² tr(A)/n
  kGivenDof,       // value = the wanted residual degrees of freedom tr(I−A), in (0, N−m)
  kGivenCutoff,    // value = the equivalent Butterworth cutoff fc in Hz (> 0):
                   // p = (2πfc)^(−2m) / T, T = (t_N − t₁)/(N − 1)
};

// For non-unit weights p is defined with the weights as given; the cutoff conversions use the
// weights normalised to mean 1 (p_normalised = p / mean(w)).
// "given_p", "gcv", "given_variance", "given_dof", "given_cutoff" (for JSON and logs).
const char* SplineModeName(SplineMode mode);

struct SplineOptions {
  int m = 3;  // half-order 1…5 (degree 2m−1); 3 = quintic
  SplineMode mode = SplineMode::kGcv;
  double value = 0.0;  // p, σ², residual dof or cutoff (Hz), according to mode
};

// What a fit chose and the statistics GCVSPL users expect. n = N samples, K data sets; RSS is
// the weighted residual sum of squares Σᵢ wᵢ(yᵢ − s(tᵢ))² summed over the sets, with the
// weights normalised to mean 1 (so unit weights give the plain RSS).
struct SplineReport {
  SplineMode mode = SplineMode::kGcv;
  int m = 3;
  double p = 0.0;    // the smoothing parameter, time in seconds (as given), weights as given
  double gcv = 0.0;  // (RSS/(nK)) / (tr(I−A)/n)²
  double msr = 0.0;  // mean squared residual RSS/(nK) (per set averaged)
  double dof_residual = 0.0;  // tr(I − A)
  // Estimated true mean squared error of the fitted values, per sample and set:
  //  - kGivenVariance: R(p) = msr − σ² + 2σ² tr(A)/n with the given σ²;
  //  - other modes: the GCV-based estimate gcv − variance_gm (GCV ≈ true MSE + σ², with σ²
  //    estimated by the Gauss–Markov variance) = v·tr(A)/tr(I−A), v = variance_gm
  //    (0 when tr(I−A) = 0, i.e. interpolation).
  double mse_estimate = 0.0;
  double variance_gm = 0.0;  // Gauss–Markov error variance RSS/(K·tr(I−A)) (0 if tr(I−A) = 0)
  double cutoff_hz = 0.0;    // equivalent Butterworth cutoff (1/2π)(pT)^(−1/(2m)), Hz (with the
                             // weights normalised to mean 1)
  int evaluations = 0;       // number of p values for which the system was factorised
  // GCV versus p (x_label "p", log-spaced; every evaluated p, sorted by p). For kGivenP and
  // kGivenCutoff the single evaluated point.
  Curve gcv_curve;
};

// A fitted smoothing spline for K data sets.
class SmoothingSpline {
 public:
  // Fits the spline. t: N strictly increasing sample times (s); y: N×K data (K ≥ 1 sets);
  // weights: N positive weights, or empty for all 1.
  // Errors (kt::Error, kind kUsage): m outside 1…5; N < 2m ("needs at least 2m samples");
  // K = 0; size mismatches; t not strictly increasing or non-finite; NaN/Inf in y or weights;
  // weights ≤ 0; a mode value outside its range (p ≤ 0, σ² ≤ 0, dof outside (0, N−m),
  // cutoff ≤ 0). Never hangs: the p search uses a bounded number of evaluations (≤ 60).
  static SmoothingSpline Fit(const Eigen::VectorXd& t, const Eigen::MatrixXd& y,
                             const Eigen::VectorXd& weights, const SplineOptions& options);

  // The derivative-th time derivative (unit/s^derivative, 0 … 2m−1) of set `set` at time t (s).
  // Inside [t₁, t_N] the spline itself (at an interior knot the right-hand piece is used for
  // the (2m−1)-th derivative). Outside, the natural extension: the Taylor polynomial of degree
  // m−1 at the nearer end knot (its derivatives of order ≥ m are 0 there).
  // Errors: set or derivative out of range, t not finite → kt::Error (kUsage).
  double Evaluate(double t, int set = 0, int derivative = 0) const;

  // The derivative-th derivative of every set at the given times: times.size() × K.
  Eigen::MatrixXd EvaluateAt(const Eigen::VectorXd& times, int derivative) const;

  const SplineReport& report() const { return report_; }
  int num_sets() const { return num_sets_; }
  int m() const { return m_; }
  // The data times t₁…t_N (s), a view valid while this object (or a copy) lives.
  Eigen::Map<const Eigen::VectorXd> knots() const {
    return Eigen::Map<const Eigen::VectorXd>(times_, n_);
  }

 private:
  SmoothingSpline() = default;
  // Value of derivative d of set k at normalised abscissa u, inside [0, u_N].
  double EvaluateInside(double u, int set, int derivative) const;

  int m_ = 3;
  int num_sets_ = 0;
  std::ptrdiff_t n_ = 0;  // number of knots N
  double t0_ = 0.0;       // t₁ (s)
  double scale_ = 1.0;    // T (s): u = (t − t₁)/T
  // One immutable block shared by copies (reused between fits, see the .cc): the original
  // times (N), the normalised knots u₁…u_N (N), then per set and piece [u_i, u_{i+1}] the 2m
  // Taylor coefficients s⁽ʲ⁾(u_i⁺)/j! in u (K·(N−1)·2m).
  std::shared_ptr<const double> storage_;
  const double* times_ = nullptr;
  const double* knots_u_ = nullptr;
  const double* pieces_ = nullptr;
  // m × K coefficients of the least-squares polynomial part in x = 2u/(N−1) − 1 (monomials).
  Eigen::MatrixXd poly_;
  SplineReport report_;
};

// Smooths one signal y sampled at times t (s) with unit weights and returns the smoothed values
// at the data times plus the first `derivatives` time derivatives (0 … 2m−1), unit/s^k.
// When report is not null it receives the fit's report. Errors as SmoothingSpline::Fit and
// derivatives outside 0 … 2m−1.
SmoothedSignal SmoothSpline(const Eigen::VectorXd& t, const Eigen::VectorXd& y,
                            const SplineOptions& options, int derivatives,
                            SplineReport* report = nullptr);

}  // namespace kt::smoothing
