// A straight line through scattered points, robust to a few outliers: the timing fits of the
// footage synchronisation (a time offset that drifts linearly with a clock's rate).
#pragma once

#include <vector>

namespace kt {

struct RobustLine {
  double a = 0.0, b = 0.0;  // y = a + b·x (b = 0 without a slope)
  bool slope = false;       // a slope was fitted
  int used = 0;             // points in the final fit
  double se_b = 0.0;        // standard error of b (0 without a slope; NaN: too few points)
  double x_mean = 0.0, sxx = 0.0, sigma = 0.0;  // of the final fit (sigma: residual scatter)
  // The standard error of the line at x (NaN without more points than parameters).
  double SeAt(double x) const;
};

// Least squares of y on x (same lengths), with a slope when `slope`, at least 3 points and a
// spread in x; then the points beyond 3 robust sigmas (1.4826 × the median absolute residual,
// at least `min_limit`) of that fit are left out of a second one. The residual scatter's sigma
// is NaN without more points than parameters. x and y must not be empty.
RobustLine FitRobustLine(const std::vector<double>& x, const std::vector<double>& y, bool slope,
                         double min_limit);

}  // namespace kt
