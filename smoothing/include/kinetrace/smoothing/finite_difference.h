// Derivatives of equidistant samples by finite differences — what filters (Butterworth, the
// ideal low-pass in the time domain, Wiener) use to differentiate their output (seed §IV-A).
#pragma once

#include <Eigen/Core>

namespace kt::smoothing {

// The first derivative of samples y taken every dt seconds: central differences
// (y[i+1] − y[i−1]) / 2dt inside, second-order one-sided differences
// (∓3y[0] ± 4y[1] ∓ y[2]) / 2dt at the two ends. Exact for quadratics. Needs ≥ 3 samples
// (2 samples: the slope of both; 1 sample: 0).
Eigen::VectorXd FirstDerivative(const Eigen::VectorXd& y, double dt);

// The second derivative: central (y[i+1] − 2y[i] + y[i−1]) / dt² inside, and at each end the
// one-sided (2y[0] − 5y[1] + 4y[2] − y[3]) / dt² (second order, exact for cubics). Needs ≥ 4
// samples for the one-sided ends; with 3 samples the single central value is used everywhere;
// fewer → zeros.
Eigen::VectorXd SecondDerivative(const Eigen::VectorXd& y, double dt);

// The k-th derivative (k ≥ 0): k = 0 copies y, 1 and 2 as above, higher orders by repeated
// first differences of the second derivative (each step loses accuracy; prefer analytic
// derivatives — splines, spectral — for k > 2).
Eigen::VectorXd Derivative(const Eigen::VectorXd& y, double dt, int k);

}  // namespace kt::smoothing
