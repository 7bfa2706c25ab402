// Types shared by every smoothing method: a smoothed 1-D signal with its derivatives, and the
// diagnostic curves that methods and cutoff selectors report for plotting.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

namespace kt::smoothing {

// The result of smoothing one signal sampled at N instants.
struct SmoothedSignal {
  Eigen::VectorXd value;  // N smoothed samples, in the unit of the input
  // derivatives[k - 1] = the k-th time derivative at the same N instants, in input unit / s^k.
  // Holds exactly the derivatives that were requested.
  std::vector<Eigen::VectorXd> derivatives;
};

// A curve for plotting a diagnostic: e.g. GCV score versus cutoff, residual versus cutoff,
// autocorrelation versus lag, or a spectrum. x and y have equal length.
struct Curve {
  std::string name;     // "gcv", "residual_rms", "spectrum", ...
  std::string x_label;  // with unit: "cutoff_hz", "p", "lag", "frequency_hz"
  std::string y_label;
  std::vector<double> x;
  std::vector<double> y;
};

}  // namespace kt::smoothing
