#include "kinetrace/smoothing/finite_difference.h"

#include <gtest/gtest.h>

#include <cmath>

namespace kt::smoothing {
namespace {

// Samples of f(t) = a + b t + c t² + d t³ at t = 0.1 i.
Eigen::VectorXd Cubic(int n, double dt, double a, double b, double c, double d) {
  Eigen::VectorXd y(n);
  for (int i = 0; i < n; ++i) {
    const double t = i * dt;
    y[i] = a + t * (b + t * (c + t * d));
  }
  return y;
}

TEST(FiniteDifference, FirstDerivativeExactForQuadratics) {
  const double dt = 0.1;
  const Eigen::VectorXd y = Cubic(12, dt, 1.0, -2.0, 3.0, 0.0);
  const Eigen::VectorXd d = FirstDerivative(y, dt);
  for (int i = 0; i < 12; ++i) EXPECT_NEAR(d[i], -2.0 + 6.0 * i * dt, 1e-11) << i;
}

TEST(FiniteDifference, SecondDerivativeExactForCubicsIncludingEnds) {
  const double dt = 0.05;
  const Eigen::VectorXd y = Cubic(20, dt, 0.5, 1.0, -4.0, 2.0);
  const Eigen::VectorXd d = SecondDerivative(y, dt);
  for (int i = 0; i < 20; ++i) EXPECT_NEAR(d[i], -8.0 + 12.0 * i * dt, 1e-8) << i;
}

TEST(FiniteDifference, SineDerivativesConvergeAtSecondOrder) {
  // Halving dt must cut the interior error by ≈ 4.
  auto max_err = [](double dt) {
    const int n = static_cast<int>(std::round(1.0 / dt)) + 1;
    Eigen::VectorXd y(n);
    for (int i = 0; i < n; ++i) y[i] = std::sin(2.0 * M_PI * i * dt);
    const Eigen::VectorXd d = SecondDerivative(y, dt);
    double e = 0.0;
    for (int i = 1; i + 1 < n; ++i) {
      e = std::max(e, std::abs(d[i] + 4.0 * M_PI * M_PI * std::sin(2.0 * M_PI * i * dt)));
    }
    return e;
  };
  const double ratio = max_err(0.01) / max_err(0.005);
  EXPECT_NEAR(ratio, 4.0, 0.1);
}

TEST(FiniteDifference, ShortSignalsAndOrders) {
  Eigen::VectorXd y2(2);
  y2 << 1.0, 3.0;
  EXPECT_DOUBLE_EQ(FirstDerivative(y2, 0.5)[0], 4.0);
  EXPECT_DOUBLE_EQ(SecondDerivative(y2, 0.5)[1], 0.0);
  EXPECT_TRUE(Derivative(y2, 0.5, 0).isApprox(y2));
  const Eigen::VectorXd y = Cubic(30, 0.1, 0.0, 0.0, 0.0, 1.0);  // t³ → third derivative 6
  const Eigen::VectorXd d3 = Derivative(y, 0.1, 3);
  for (int i = 3; i < 27; ++i) EXPECT_NEAR(d3[i], 6.0, 1e-8) << i;
}

}  // namespace
}  // namespace kt::smoothing
