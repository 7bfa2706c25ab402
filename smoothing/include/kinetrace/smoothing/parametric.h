// Parametric smoothing (seed §III): a linear model A a = y (eq. 4) fitted by the best linear
// unbiased estimator (BLUE, eq. 7), a polynomial in t (eq. 5–6), and the biased estimate with
// soft linear constraints C a = 0 weighted by α (eq. 10), α chosen by GCV.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "kinetrace/smoothing/signal.h"

namespace kt::smoothing {

// The covariance N of the additive noise in y.
struct NoiseCovariance {
  enum class Kind {
    kUnknownIsotropic,  // σ²I with σ² unknown: σ² is estimated by the residual variance (eq. 8)
    kIsotropic,         // σ²I, σ² given
    kDiagonal,          // diag(v), v given (variances per sample)
    kFull,              // a full symmetric positive definite N×N matrix
  };
  Kind kind = Kind::kUnknownIsotropic;
  double variance = 0.0;      // kIsotropic
  Eigen::VectorXd variances;  // kDiagonal
  Eigen::MatrixXd matrix;     // kFull

  static NoiseCovariance UnknownIsotropic() { return {}; }
  static NoiseCovariance Isotropic(double sigma2);
  static NoiseCovariance Diagonal(Eigen::VectorXd variances);
  static NoiseCovariance Full(Eigen::MatrixXd covariance);
};

struct LinearFit {
  Eigen::VectorXd coefficients;  // â (m)
  // Cov(â) = σ²(AᵀA)⁻¹ with σ² = residual_variance for kUnknownIsotropic, else (AᵀN⁻¹A)⁻¹.
  Eigen::MatrixXd covariance;
  Eigen::VectorXd fitted;      // A â
  Eigen::VectorXd residual;    // ε̂ = y − A â
  int degrees_of_freedom = 0;  // n − m
  // ‖ε̂‖²/(n − m) (seed eq. 8, unwhitened; estimates σ² for isotropic noise).
  double residual_variance = 0.0;
  // ε̂ᵀN⁻¹ε̂/(n − m): the whitened residual variance, ≈ 1 when the given N is right (for
  // kUnknownIsotropic, N = I: equal to residual_variance).
  double whitened_residual_variance = 0.0;
  // value = A â; derivatives[k−1] = D_k â for the derivative designs given.
  SmoothedSignal signal;
};

// BLUE â = (AᵀN⁻¹A)⁻¹AᵀN⁻¹y for an n×m design A (n > m, full column rank), computed by
// whitening with the Cholesky factor of N (N = LLᵀ, then a QR least-squares fit of L⁻¹A, L⁻¹y).
// derivative_designs[k−1] (n×m each) maps â to the k-th derivative of the model at the samples.
// Errors: kt::Error::Usage if sizes disagree, n ≤ m, A is rank deficient (relative to its
// norm), a value is not finite, or N is not positive definite.
LinearFit FitLinearModel(const Eigen::MatrixXd& design, const Eigen::VectorXd& y,
                         const NoiseCovariance& noise = {},
                         const std::vector<Eigen::MatrixXd>& derivative_designs = {});

struct PolynomialFitOptions {
  int degree = 3;       // 0 … 20
  int derivatives = 0;  // analytic derivatives 1 … `derivatives` of the fitted polynomial
  NoiseCovariance noise;
};

struct PolynomialFit {
  // Coefficients of Σ c_j t^j in the caller's t (seconds), converted from the internal
  // centred/scaled basis; covariance of those coefficients. For high degrees over long time
  // spans these can be ill-conditioned — the fitted values and derivatives are computed in the
  // scaled basis and are not affected.
  Eigen::VectorXd coefficients;
  Eigen::MatrixXd covariance;
  double centre = 0.0;  // internal variable τ = (t − centre)/scale
  double scale = 1.0;
  LinearFit fit;  // the fit in the τ basis (coefficients of τ^j); fit.signal has t-derivatives
};

// Least-squares (BLUE) polynomial of the given degree through (t_i, y_i) (eq. 5–7); t need not be
// equidistant. Errors: kt::Error::Usage if sizes disagree, degree ∉ [0, 20], n ≤ degree + 1, t
// is not finite or has fewer than degree + 1 distinct values, derivatives < 0.
PolynomialFit FitPolynomial(const Eigen::VectorXd& t, const Eigen::VectorXd& y,
                            const PolynomialFitOptions& options = {});

// The k×m matrix of `order`-th differences of m coefficients (rows: Δ^order applied at
// positions 0 … m − order − 1): C a = 0 says "the coefficient sequence is a polynomial of degree
// < order" — for B-spline coefficients a smoothness penalty (P-splines).
// Errors: kt::Error::Usage if order < 0 or m ≤ order.
Eigen::MatrixXd DifferenceConstraints(int m, int order);

// The n×m design matrix of m uniform B-splines of the given degree on [t_min, t_max] (knots
// equally spaced, the interval split into m − degree spans), or of their `derivative`-th
// derivative (per second). Errors: kt::Error::Usage if m ≤ degree, degree ∉ [0, 10],
// derivative < 0, t_max ≤ t_min, or a t lies outside [t_min, t_max] or is not finite.
Eigen::MatrixXd UniformBSplineDesign(const Eigen::VectorXd& t, double t_min, double t_max, int m,
                                     int degree, int derivative = 0);

struct RegularizedFitOptions {
  NoiseCovariance noise;
  // A given α (≥ 0); unset: choose α by GCV.
  std::optional<double> alpha;
  // GCV search: α = α_rel · tr(AᵀN⁻¹A)/tr(CᵀC) (scale-free: independent of units of y and of the
  // scaling of A and C) with log10 α_rel on a grid over [log10_alpha_min, log10_alpha_max],
  // then golden-section refinement around the best grid point; at most max_evaluations GCV
  // evaluations in total (each O(m) after one O(n m²) factorisation).
  double log10_alpha_min = -10.0;
  double log10_alpha_max = 10.0;
  int max_evaluations = 80;
};

struct RegularizedFit {
  Eigen::VectorXd coefficients;  // â_α (eq. 10)
  double alpha = 0.0;            // the α used (absolute)
  double trace = 0.0;            // tr(A_α), the effective number of parameters
  double gcv = 0.0;              // GCV at α
  Eigen::VectorXd fitted;        // A â_α
  SmoothedSignal signal;         // value = A â_α, derivatives via the derivative designs
  // "gcv" versus "log10_alpha" (absolute α): every evaluated point, sorted by α (GCV only).
  Curve gcv_curve;
};

// The biased estimate â = (AᵀN⁻¹A + αCᵀC)⁻¹AᵀN⁻¹y (eq. 10) for an n×m design A (full column
// rank, n > m) and a k×m constraint matrix C. GCV(α) = ‖W(I − A_α)y‖² / (tr(I − A_α))², with
// A_α = A(AᵀN⁻¹A + αCᵀC)⁻¹AᵀN⁻¹ and W = L⁻¹ the whitening (N = LLᵀ; W = I for isotropic
// noise, where this is exactly the seed's formula). Computed from one generalized eigen-
// decomposition, so every α costs O(m).
// Errors: as FitLinearModel, and kt::Error::Usage if C has the wrong column count, α < 0, or the
// search bounds are not finite / ordered, or max_evaluations < 5.
RegularizedFit FitRegularized(const Eigen::MatrixXd& design, const Eigen::VectorXd& y,
                              const Eigen::MatrixXd& constraints,
                              const RegularizedFitOptions& options = {},
                              const std::vector<Eigen::MatrixXd>& derivative_designs = {});

}  // namespace kt::smoothing
