#include "kinetrace/core/line_fit.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace kt {

double RobustLine::SeAt(double x) const {
  if (used <= 0) return std::numeric_limits<double>::quiet_NaN();
  const double n = used;
  return slope ? sigma * std::sqrt(1.0 / n + (x - x_mean) * (x - x_mean) / sxx)
               : sigma / std::sqrt(n);
}

RobustLine FitRobustLine(const std::vector<double>& x, const std::vector<double>& y, bool slope,
                         double min_limit) {
  std::vector<bool> keep(x.size(), true);
  RobustLine fit;
  for (int pass = 0; pass < 2; ++pass) {
    double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
    for (std::size_t i = 0; i < x.size(); ++i) {
      if (!keep[i]) continue;
      n += 1;
      sx += x[i];
      sy += y[i];
      sxx += x[i] * x[i];
      sxy += x[i] * y[i];
    }
    fit = RobustLine{};
    fit.used = static_cast<int>(n);
    const double xm = sx / n, ym = sy / n;
    const double sxx_c = sxx - n * xm * xm;
    fit.slope = slope && n >= 3 && sxx_c > 0.0;
    if (fit.slope) {
      fit.b = (sxy - n * xm * ym) / sxx_c;
      fit.a = ym - fit.b * xm;
    } else {
      fit.a = ym;
    }
    fit.x_mean = xm;
    fit.sxx = sxx_c;
    double ss = 0.0;
    std::vector<double> absres;
    for (std::size_t i = 0; i < x.size(); ++i) {
      if (!keep[i]) continue;
      const double r = y[i] - fit.a - fit.b * x[i];
      ss += r * r;
      absres.push_back(std::abs(r));
    }
    const int p = fit.slope ? 2 : 1;
    fit.sigma = n > p ? std::sqrt(ss / (n - p)) : std::numeric_limits<double>::quiet_NaN();
    fit.se_b = fit.slope ? fit.sigma / std::sqrt(sxx_c) : 0.0;
    if (pass == 1) break;
    std::nth_element(absres.begin(), absres.begin() + absres.size() / 2, absres.end());
    const double limit = std::max(3.0 * 1.4826 * absres[absres.size() / 2], min_limit);
    bool dropped = false;
    for (std::size_t i = 0; i < x.size(); ++i) {
      if (std::abs(y[i] - fit.a - fit.b * x[i]) > limit) {
        keep[i] = false;
        dropped = true;
      }
    }
    if (!dropped) break;
  }
  return fit;
}

}  // namespace kt
