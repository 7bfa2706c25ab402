// The per-test levels of the decision stage (Bonferroni over every test).
#include <cmath>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {

Thresholds MakeThresholds(int tests, const DiagnoseOptions& options) {
  Thresholds t;
  t.p_outlier = std::exp(-0.5 * options.outlier_sigma * options.outlier_sigma);
  t.alpha = options.false_alarm_rate / tests;
  t.z_alpha = NormalUpperQuantile(t.alpha);
  t.q1 = ChiSquareUpperQuantile(t.alpha, 1);
  t.q2 = ChiSquareUpperQuantile(t.alpha, 2);
  t.q3 = ChiSquareUpperQuantile(t.alpha, 3);
  t.outlier_fraction_floor = options.outlier_fraction_floor;
  return t;
}

bool Thresholds::OutliersSignificant(double count, long n) const {
  const double lambda = n * p_outlier;
  return n > 0 && count / n > outlier_fraction_floor &&
         count > lambda + z_alpha * std::sqrt(lambda) + 1.0;
}

}  // namespace kt::reconstruct::internal
