#include "kinetrace/smoothing/parametric.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <numbers>
#include <random>

#include "kinetrace/core/error.h"

namespace kt::smoothing {
namespace {

constexpr double kPi = std::numbers::pi;

// Noise-free cubic at non-equidistant t: the coefficients in t, the fitted values and the
// analytic derivatives are exact; the residual vanishes.
TEST(FitPolynomial, ExactRecoveryWithoutNoise) {
  const int n = 25;
  Eigen::VectorXd t(n), y(n), d1(n), d2(n), d3(n);
  for (int i = 0; i < n; ++i) {
    t[i] = 0.5 + 2.5 * std::pow(i / (n - 1.0), 1.3);
    const double x = t[i];
    y[i] = 1.0 - 2.0 * x + 0.5 * x * x + 0.25 * x * x * x;
    d1[i] = -2.0 + x + 0.75 * x * x;
    d2[i] = 1.0 + 1.5 * x;
    d3[i] = 1.5;
  }
  PolynomialFitOptions options;
  options.degree = 3;
  options.derivatives = 3;
  const PolynomialFit fit = FitPolynomial(t, y, options);
  const double expected[] = {1.0, -2.0, 0.5, 0.25};
  for (int j = 0; j < 4; ++j) EXPECT_NEAR(fit.coefficients[j], expected[j], 1e-10) << j;
  EXPECT_LT((fit.fit.signal.value - y).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((fit.fit.signal.derivatives[0] - d1).cwiseAbs().maxCoeff(), 1e-11);
  EXPECT_LT((fit.fit.signal.derivatives[1] - d2).cwiseAbs().maxCoeff(), 1e-10);
  EXPECT_LT((fit.fit.signal.derivatives[2] - d3).cwiseAbs().maxCoeff(), 1e-10);
  EXPECT_LT(fit.fit.residual_variance, 1e-24);
  EXPECT_NEAR(fit.centre, 1.75, 1e-15);
  EXPECT_NEAR(fit.scale, 1.25, 1e-15);
}

// A weighted straight line with known variances versus the hand-solved normal equations
// [Σw Σwx; Σwx Σwx²] a = [Σwy; Σwxy], w = 1/variance, and Cov(â) = that matrix's inverse.
TEST(FitLinearModel, DiagonalNoiseMatchesHandComputedWeightedLeastSquares) {
  const double x[] = {0.0, 1.0, 2.0, 3.0, 4.0, 5.0};
  const double y[] = {1.1, 2.9, 5.2, 6.8, 9.3, 10.9};
  const double var[] = {0.1, 0.4, 0.2, 1.0, 0.5, 0.25};
  double sw = 0, swx = 0, swxx = 0, swy = 0, swxy = 0;
  for (int i = 0; i < 6; ++i) {
    const double w = 1.0 / var[i];
    sw += w;
    swx += w * x[i];
    swxx += w * x[i] * x[i];
    swy += w * y[i];
    swxy += w * x[i] * y[i];
  }
  const double det = sw * swxx - swx * swx;
  const double intercept = (swxx * swy - swx * swxy) / det;
  const double slope = (sw * swxy - swx * swy) / det;
  Eigen::MatrixXd a(6, 2);
  Eigen::VectorXd yy(6), v(6);
  for (int i = 0; i < 6; ++i) {
    a(i, 0) = 1.0;
    a(i, 1) = x[i];
    yy[i] = y[i];
    v[i] = var[i];
  }
  const LinearFit fit = FitLinearModel(a, yy, NoiseCovariance::Diagonal(v));
  EXPECT_NEAR(fit.coefficients[0], intercept, 1e-12);
  EXPECT_NEAR(fit.coefficients[1], slope, 1e-12);
  EXPECT_NEAR(fit.covariance(0, 0), swxx / det, 1e-12);
  EXPECT_NEAR(fit.covariance(1, 1), sw / det, 1e-12);
  EXPECT_NEAR(fit.covariance(0, 1), -swx / det, 1e-12);
  double chi2 = 0.0;
  for (int i = 0; i < 6; ++i) {
    const double e = y[i] - intercept - slope * x[i];
    chi2 += e * e / var[i];
  }
  EXPECT_NEAR(fit.whitened_residual_variance, chi2 / 4, 1e-12);
}

// A full SPD covariance (AR(1)-type correlation) versus the explicit formula with a dense inverse.
TEST(FitLinearModel, FullCovarianceMatchesTheExplicitBlueFormula) {
  const int n = 12;
  Eigen::MatrixXd a(n, 3), cov(n, n);
  Eigen::VectorXd y(n);
  for (int i = 0; i < n; ++i) {
    const double t = 0.1 * i;
    a(i, 0) = 1.0;
    a(i, 1) = t;
    a(i, 2) = std::sin(3 * t);
    y[i] = 0.3 + t - 0.2 * std::sin(3 * t) + 0.05 * std::cos(17.0 * i);
    for (int j = 0; j < n; ++j) cov(i, j) = 0.01 * std::pow(0.6, std::abs(i - j));
  }
  const Eigen::MatrixXd ni = cov.inverse();
  const Eigen::MatrixXd normal_inv = (a.transpose() * ni * a).inverse();
  const Eigen::VectorXd expected = normal_inv * a.transpose() * ni * y;
  const LinearFit fit = FitLinearModel(a, y, NoiseCovariance::Full(cov));
  EXPECT_LT((fit.coefficients - expected).cwiseAbs().maxCoeff(), 1e-10);
  EXPECT_LT((fit.covariance - normal_inv).cwiseAbs().maxCoeff(), 1e-12);
}

// Monte Carlo, fixed seed, 2000 trials: â is unbiased, its empirical variances are within 10 %
// of the diagonal of σ²(AᵀA)⁻¹ (isotropic) and of (AᵀN⁻¹A)⁻¹ (heteroscedastic diagonal N), and
// the mean residual variance is σ².
TEST(FitLinearModel, MonteCarloUnbiasednessAndCovariance) {
  const int n = 30;
  const int trials = 2000;
  Eigen::VectorXd t(n);
  for (int i = 0; i < n; ++i) t[i] = -1.0 + 2.0 * i / (n - 1.0);
  Eigen::MatrixXd a(n, 3);
  a.col(0).setOnes();
  a.col(1) = t;
  a.col(2) = t.array().square();
  const Eigen::Vector3d truth(0.5, -1.0, 2.0);
  const double sigma = 0.1;
  Eigen::VectorXd variances(n);
  for (int i = 0; i < n; ++i) variances[i] = sigma * sigma * (0.25 + 2.0 * (i % 3));
  std::mt19937 rng(2024);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (const bool heteroscedastic : {false, true}) {
    const NoiseCovariance noise = heteroscedastic ? NoiseCovariance::Diagonal(variances)
                                                  : NoiseCovariance::Isotropic(sigma * sigma);
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Vector3d sum_sq = Eigen::Vector3d::Zero();
    double sum_res = 0.0;
    Eigen::MatrixXd predicted;
    for (int trial = 0; trial < trials; ++trial) {
      Eigen::VectorXd y = a * truth;
      for (int i = 0; i < n; ++i) {
        y[i] += normal(rng) * (heteroscedastic ? std::sqrt(variances[i]) : sigma);
      }
      const LinearFit fit = FitLinearModel(a, y, noise);
      sum += fit.coefficients;
      sum_sq += fit.coefficients.array().square().matrix();
      sum_res += heteroscedastic ? fit.whitened_residual_variance : fit.residual_variance;
      predicted = fit.covariance;
    }
    const Eigen::Vector3d mean = sum / trials;
    const Eigen::Vector3d var =
        (sum_sq / trials - mean.array().square().matrix()) * (trials / (trials - 1.0));
    for (int j = 0; j < 3; ++j) {
      const double sd = std::sqrt(predicted(j, j));
      EXPECT_NEAR(mean[j], truth[j], 4.0 * sd / std::sqrt(trials)) << j;
      EXPECT_NEAR(var[j], predicted(j, j), 0.10 * predicted(j, j)) << heteroscedastic << j;
    }
    // σ²_res ≈ σ² (isotropic); the whitened variance ≈ 1 when N is right.
    const double expected_res = heteroscedastic ? 1.0 : sigma * sigma;
    EXPECT_NEAR(sum_res / trials, expected_res, 0.03 * expected_res);
  }
  // Unknown σ: the covariance is σ̂²(AᵀA)⁻¹.
  Eigen::VectorXd y = a * truth;
  for (int i = 0; i < n; ++i) y[i] += sigma * normal(rng);
  const LinearFit unknown = FitLinearModel(a, y);
  const Eigen::MatrixXd expected = unknown.residual_variance * (a.transpose() * a).inverse();
  EXPECT_LT((unknown.covariance - expected).cwiseAbs().maxCoeff(), 1e-14);
}

TEST(DifferenceConstraints, RowsAndNullSpace) {
  const Eigen::MatrixXd c2 = DifferenceConstraints(5, 2);
  ASSERT_EQ(c2.rows(), 3);
  Eigen::RowVectorXd first(5);
  first << 1, -2, 1, 0, 0;
  EXPECT_EQ(c2.row(0), first);
  Eigen::VectorXd linear(5);
  linear << 3, 5, 7, 9, 11;
  EXPECT_LT((c2 * linear).norm(), 1e-14);
  const Eigen::MatrixXd c3 = DifferenceConstraints(6, 3);
  Eigen::RowVectorXd third(6);
  third << -1, 3, -3, 1, 0, 0;
  EXPECT_EQ(c3.row(0), third);
  EXPECT_EQ(DifferenceConstraints(3, 0), Eigen::MatrixXd::Identity(3, 3));
  EXPECT_THROW(DifferenceConstraints(3, 3), kt::Error);
}

// Uniform B-splines: partition of unity, and cubic splines reproduce a cubic polynomial with its
// derivatives exactly (least squares on the spline space); derivative designs agree with a
// central difference of the design.
TEST(UniformBSplineDesign, PartitionOfUnityAndPolynomialReproduction) {
  const int n = 80;
  Eigen::VectorXd t(n), y(n), d1(n), d2(n);
  for (int i = 0; i < n; ++i) {
    t[i] = 2.0 * i / (n - 1.0);
    y[i] = 0.4 - t[i] + 0.7 * t[i] * t[i] * t[i];
    d1[i] = -1.0 + 2.1 * t[i] * t[i];
    d2[i] = 4.2 * t[i];
  }
  const int m = 12;
  const Eigen::MatrixXd b = UniformBSplineDesign(t, 0.0, 2.0, m, 3);
  EXPECT_LT((b.rowwise().sum().array() - 1.0).abs().maxCoeff(), 1e-13);
  EXPECT_GE(b.minCoeff(), 0.0);
  const std::vector<Eigen::MatrixXd> derivs = {UniformBSplineDesign(t, 0.0, 2.0, m, 3, 1),
                                               UniformBSplineDesign(t, 0.0, 2.0, m, 3, 2)};
  const LinearFit fit = FitLinearModel(b, y, NoiseCovariance::UnknownIsotropic(), derivs);
  EXPECT_LT((fit.signal.value - y).cwiseAbs().maxCoeff(), 1e-11);
  EXPECT_LT((fit.signal.derivatives[0] - d1).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((fit.signal.derivatives[1] - d2).cwiseAbs().maxCoeff(), 1e-8);
  // Design derivative versus central difference at interior points.
  Eigen::VectorXd probe(1);
  probe[0] = 0.77;
  const double h = 1e-6;
  Eigen::VectorXd plus = probe, minus = probe;
  plus[0] += h;
  minus[0] -= h;
  const Eigen::MatrixXd numeric =
      (UniformBSplineDesign(plus, 0.0, 2.0, m, 3) - UniformBSplineDesign(minus, 0.0, 2.0, m, 3)) /
      (2 * h);
  EXPECT_LT((numeric - UniformBSplineDesign(probe, 0.0, 2.0, m, 3, 1)).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_THROW(UniformBSplineDesign(t, 0.0, 1.0, m, 3), kt::Error);  // t outside
  EXPECT_THROW(UniformBSplineDesign(t, 0.0, 2.0, 3, 3), kt::Error);
}

struct RegularizedCase {
  Eigen::VectorXd t, truth, y;
  Eigen::MatrixXd design, constraints;
};

// Noisy samples of a smooth curve on a rich cubic B-spline basis (40 functions, 200 samples),
// constrained by second differences of the coefficients.
RegularizedCase MakeRegularizedCase() {
  RegularizedCase c;
  const int n = 200;
  c.t.resize(n);
  c.truth.resize(n);
  c.y.resize(n);
  std::mt19937 rng(99);
  std::normal_distribution<double> normal(0.0, 0.15);
  for (int i = 0; i < n; ++i) {
    c.t[i] = i / (n - 1.0);
    c.truth[i] = std::sin(2 * kPi * c.t[i]) + 0.5 * std::cos(5 * kPi * c.t[i]);
    c.y[i] = c.truth[i] + normal(rng);
  }
  c.design = UniformBSplineDesign(c.t, 0.0, 1.0, 40, 3);
  c.constraints = DifferenceConstraints(40, 2);
  return c;
}

// α → 0 gives the BLUE; α → ∞ enforces C a ≈ 0 (the coefficients become a straight line).
TEST(FitRegularized, LimitsOfAlpha) {
  const RegularizedCase c = MakeRegularizedCase();
  const LinearFit blue = FitLinearModel(c.design, c.y);
  RegularizedFitOptions options;
  options.alpha = 0.0;
  const RegularizedFit zero = FitRegularized(c.design, c.y, c.constraints, options);
  EXPECT_LT((zero.coefficients - blue.coefficients).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_NEAR(zero.trace, 40.0, 1e-9);
  options.alpha = 1e-10;
  EXPECT_LT((FitRegularized(c.design, c.y, c.constraints, options).coefficients - blue.coefficients)
                .cwiseAbs()
                .maxCoeff(),
            1e-6);
  options.alpha = 1e12;
  const RegularizedFit huge = FitRegularized(c.design, c.y, c.constraints, options);
  EXPECT_LT((c.constraints * huge.coefficients).norm(),
            1e-6 * (c.constraints * blue.coefficients).norm());
  EXPECT_NEAR(huge.trace, 2.0, 1e-6);  // the null space of second differences: lines
}

// GCV α beats both extremes in true error, within the evaluation budget; the GCV curve is sorted
// and the chosen α is its minimum.
TEST(FitRegularized, GcvAlphaBeatsBothExtremes) {
  const RegularizedCase c = MakeRegularizedCase();
  RegularizedFitOptions options;
  options.max_evaluations = 60;
  const RegularizedFit gcv = FitRegularized(c.design, c.y, c.constraints, options);
  options.alpha = 0.0;
  const RegularizedFit none = FitRegularized(c.design, c.y, c.constraints, options);
  options.alpha = 1e12;
  const RegularizedFit full = FitRegularized(c.design, c.y, c.constraints, options);
  auto rms = [&](const RegularizedFit& f) {
    return std::sqrt((f.fitted - c.truth).squaredNorm() / c.truth.size());
  };
  std::printf("FitRegularized true RMS error: GCV α=%.3g (tr %.2f) %.4f | α=0 %.4f | α=∞ %.4f\n",
              gcv.alpha, gcv.trace, rms(gcv), rms(none), rms(full));
  EXPECT_LT(rms(gcv), rms(none));
  EXPECT_LT(rms(gcv), rms(full));
  EXPECT_LT(rms(gcv), 0.15);
  ASSERT_LE(gcv.gcv_curve.x.size(), 60u);
  ASSERT_GE(gcv.gcv_curve.x.size(), 20u);
  for (size_t i = 1; i < gcv.gcv_curve.x.size(); ++i) {
    EXPECT_LE(gcv.gcv_curve.x[i - 1], gcv.gcv_curve.x[i]);
  }
  const double min_curve = *std::min_element(gcv.gcv_curve.y.begin(), gcv.gcv_curve.y.end());
  EXPECT_NEAR(gcv.gcv, min_curve, 1e-12 * min_curve);
  // GCV equals ‖(I − A_α)y‖²/(tr(I − A_α))² computed from the explicit hat matrix.
  const Eigen::MatrixXd& a = c.design;
  const Eigen::MatrixXd hat =
      a * (a.transpose() * a + gcv.alpha * c.constraints.transpose() * c.constraints)
              .ldlt()
              .solve(a.transpose());
  const Eigen::VectorXd resid = c.y - hat * c.y;
  const double dof = c.y.size() - hat.trace();
  EXPECT_NEAR(gcv.gcv, resid.squaredNorm() / (dof * dof), 1e-9 * gcv.gcv);
  EXPECT_NEAR(gcv.trace, hat.trace(), 1e-8);
  // Scale-free: scaling y by 1000 and the design by 0.01 gives the same fitted curve (scaled).
  const RegularizedFit scaled =
      FitRegularized(0.01 * c.design, 1000.0 * c.y, c.constraints, RegularizedFitOptions{});
  EXPECT_LT((scaled.fitted / 1000.0 - gcv.fitted).cwiseAbs().maxCoeff(), 1e-6);
}

TEST(Parametric, RejectsImpossibleRequests) {
  Eigen::MatrixXd a = Eigen::MatrixXd::Ones(5, 2);
  a.col(1) << 0, 1, 2, 3, 4;
  const Eigen::VectorXd y = Eigen::VectorXd::Ones(5);
  EXPECT_THROW(FitLinearModel(a, Eigen::VectorXd::Ones(4)), kt::Error);
  EXPECT_THROW(FitLinearModel(Eigen::MatrixXd::Ones(5, 2), y), kt::Error);  // rank deficient
  EXPECT_THROW(FitLinearModel(a, y, NoiseCovariance::Isotropic(0.0)), kt::Error);
  EXPECT_THROW(FitLinearModel(a, y, NoiseCovariance::Diagonal(Eigen::VectorXd::Ones(3))),
               kt::Error);
  Eigen::MatrixXd not_pd = Eigen::MatrixXd::Identity(5, 5);
  not_pd(2, 2) = -1.0;
  EXPECT_THROW(FitLinearModel(a, y, NoiseCovariance::Full(not_pd)), kt::Error);
  PolynomialFitOptions poly;
  poly.degree = 4;
  EXPECT_THROW(FitPolynomial(a.col(1), y, poly), kt::Error);  // n ≤ degree + 1
  poly.degree = 21;
  EXPECT_THROW(FitPolynomial(a.col(1), y, poly), kt::Error);
  poly.degree = 2;
  EXPECT_THROW(FitPolynomial(Eigen::VectorXd::Zero(5), y, poly), kt::Error);  // one distinct t
  RegularizedFitOptions reg;
  reg.alpha = -1.0;
  EXPECT_THROW(FitRegularized(a, y, DifferenceConstraints(2, 1), reg), kt::Error);
  EXPECT_THROW(FitRegularized(a, y, Eigen::MatrixXd::Ones(1, 3)), kt::Error);
}

}  // namespace
}  // namespace kt::smoothing
