#include "kinetrace/smoothing/finite_difference.h"

#include "kinetrace/core/error.h"

namespace kt::smoothing {

Eigen::VectorXd FirstDerivative(const Eigen::VectorXd& y, double dt) {
  const Eigen::Index n = y.size();
  Eigen::VectorXd d = Eigen::VectorXd::Zero(n);
  if (n < 2) return d;
  if (n == 2) {
    d.setConstant((y[1] - y[0]) / dt);
    return d;
  }
  const double h2 = 2.0 * dt;
  for (Eigen::Index i = 1; i + 1 < n; ++i) d[i] = (y[i + 1] - y[i - 1]) / h2;
  d[0] = (-3.0 * y[0] + 4.0 * y[1] - y[2]) / h2;
  d[n - 1] = (3.0 * y[n - 1] - 4.0 * y[n - 2] + y[n - 3]) / h2;
  return d;
}

Eigen::VectorXd SecondDerivative(const Eigen::VectorXd& y, double dt) {
  const Eigen::Index n = y.size();
  Eigen::VectorXd d = Eigen::VectorXd::Zero(n);
  if (n < 3) return d;
  const double h2 = dt * dt;
  for (Eigen::Index i = 1; i + 1 < n; ++i) d[i] = (y[i + 1] - 2.0 * y[i] + y[i - 1]) / h2;
  if (n == 3) {
    d[0] = d[2] = d[1];
    return d;
  }
  d[0] = (2.0 * y[0] - 5.0 * y[1] + 4.0 * y[2] - y[3]) / h2;
  d[n - 1] = (2.0 * y[n - 1] - 5.0 * y[n - 2] + 4.0 * y[n - 3] - y[n - 4]) / h2;
  return d;
}

Eigen::VectorXd Derivative(const Eigen::VectorXd& y, double dt, int k) {
  if (k < 0) throw Error::Usage("derivative order must be >= 0");
  if (k == 0) return y;
  if (k == 1) return FirstDerivative(y, dt);
  Eigen::VectorXd d = SecondDerivative(y, dt);
  for (int i = 2; i < k; ++i) d = FirstDerivative(d, dt);
  return d;
}

}  // namespace kt::smoothing
