// Normal, Student-t and chi-square tail probabilities and quantiles for the decision stage's
// thresholds, and the median.
#include <algorithm>
#include <cmath>
#include <numbers>

#include "diagnose_context.h"
#include "diagnose_internal.h"

namespace kt::reconstruct::internal {
namespace {

// Bisection for a decreasing survival function s on [lo, hi]: the x with s(x) = alpha.
template <typename F>
double InvertSurvival(F s, double alpha, double lo, double hi) {
  while (s(hi) > alpha && hi < 1e6) hi *= 2.0;
  for (int i = 0; i < 200 && hi - lo > 1e-12 * std::max(1.0, hi); ++i) {
    const double mid = 0.5 * (lo + hi);
    (s(mid) > alpha ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace

double NormalSurvival(double z) { return 0.5 * std::erfc(z / std::numbers::sqrt2); }

double NormalUpperQuantile(double alpha) {
  alpha = std::clamp(alpha, 1e-300, 1.0 - 1e-16);
  if (alpha >= 0.5) return -NormalUpperQuantile(1.0 - alpha);
  return InvertSurvival(NormalSurvival, alpha, 0.0, 10.0);
}

double ChiSquareSurvival(double x, int k) {
  if (!(x > 0.0)) return 1.0;
  switch (k) {
    case 1:
      return std::erfc(std::sqrt(0.5 * x));
    case 2:
      return std::exp(-0.5 * x);
    case 3:
      return std::erfc(std::sqrt(0.5 * x)) +
             std::sqrt(2.0 * x / std::numbers::pi) * std::exp(-0.5 * x);
    default: {
      // Wilson–Hilferty: (X/k)^(1/3) ≈ N(1 − 2/(9k), 2/(9k)).
      const double v = 2.0 / (9.0 * k);
      return NormalSurvival((std::cbrt(x / k) - (1.0 - v)) / std::sqrt(v));
    }
  }
}

double ChiSquareUpperQuantile(double alpha, int k) {
  alpha = std::clamp(alpha, 1e-300, 1.0 - 1e-16);
  return InvertSurvival([k](double x) { return ChiSquareSurvival(x, k); }, alpha, 0.0,
                        std::max(10.0, 4.0 * k));
}

namespace {

// The continued fraction of the regularised incomplete beta function I_x(a, b) (modified Lentz),
// accurate for x < (a + 1) / (a + b + 2).
double BetaContinuedFraction(double x, double a, double b) {
  constexpr double kTiny = 1e-300;
  double c = 1.0, d = 1.0 - (a + b) * x / (a + 1.0);
  d = 1.0 / (std::abs(d) < kTiny ? kTiny : d);
  double h = d;
  for (int m = 1; m <= 500; ++m) {
    for (int half = 0; half < 2; ++half) {
      const double num = half == 0
                             ? m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m))
                             : -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0));
      d = 1.0 + num * d;
      d = 1.0 / (std::abs(d) < kTiny ? kTiny : d);
      c = 1.0 + num / c;
      if (std::abs(c) < kTiny) c = kTiny;
      h *= c * d;
      if (half == 1 && std::abs(c * d - 1.0) < 1e-15) return h;
    }
  }
  return h;
}

// I_x(a, b) for 0 ≤ x ≤ 1, a, b > 0.
double RegularizedIncompleteBeta(double x, double a, double b) {
  if (!(x > 0.0)) return 0.0;
  if (!(x < 1.0)) return 1.0;
  const double front = std::exp(std::lgamma(a + b) - std::lgamma(a) - std::lgamma(b) +
                                a * std::log(x) + b * std::log1p(-x));
  if (x < (a + 1.0) / (a + b + 2.0)) return front * BetaContinuedFraction(x, a, b) / a;
  return 1.0 - front * BetaContinuedFraction(1.0 - x, b, a) / b;
}

}  // namespace

double StudentTSurvival(double t, double dof) {
  if (!(dof > 0.0)) return kNaN;
  if (t < 0.0) return 1.0 - StudentTSurvival(-t, dof);
  return 0.5 * RegularizedIncompleteBeta(dof / (dof + t * t), 0.5 * dof, 0.5);
}

double StudentTUpperQuantile(double alpha, double dof) {
  alpha = std::clamp(alpha, 1e-300, 0.5);
  return InvertSurvival([dof](double t) { return StudentTSurvival(t, dof); }, alpha, 0.0, 10.0);
}

double Median(std::vector<double> v) {
  if (v.empty()) return kNaN;
  const auto mid = v.begin() + v.size() / 2;
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

}  // namespace kt::reconstruct::internal
