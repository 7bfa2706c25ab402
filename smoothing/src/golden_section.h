// Internal: golden-section minimisation of a unimodal function on a bracket, shared by the
// cutoff and α searches of the smoothing library.
#pragma once

#include <algorithm>
#include <cmath>

namespace kt::smoothing::internal {

struct Minimum {
  double x = 0.0;
  double f = 0.0;
};

// Minimises f on [lo, hi] by golden-section search. Stops when the bracket is no wider than
// `tolerance` or after `max_evaluations` evaluations of f (at least 2). Returns the better of the
// two final interior points.
template <typename F>
Minimum GoldenSectionMinimize(F&& f, double lo, double hi, double tolerance, int max_evaluations) {
  const double ratio = 0.5 * (std::sqrt(5.0) - 1.0);
  double x1 = hi - ratio * (hi - lo);
  double x2 = lo + ratio * (hi - lo);
  double f1 = f(x1);
  double f2 = f(x2);
  for (int evaluations = 2; evaluations < max_evaluations && hi - lo > tolerance; ++evaluations) {
    if (f1 <= f2) {
      hi = x2;
      x2 = x1;
      f2 = f1;
      x1 = hi - ratio * (hi - lo);
      f1 = f(x1);
    } else {
      lo = x1;
      x1 = x2;
      f1 = f2;
      x2 = lo + ratio * (hi - lo);
      f2 = f(x2);
    }
  }
  return f1 <= f2 ? Minimum{x1, f1} : Minimum{x2, f2};
}

}  // namespace kt::smoothing::internal
