// Robust detector noise from the triangulation residuals (see diagnose_context.h).
#include <algorithm>
#include <cmath>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {

double RobustSigma(const std::vector<double>& components, double leverage, long n) {
  return 1.4826 * Median(components) / std::sqrt(leverage / n);
}

double EstimateTriangulationNoise(const std::vector<Obs>& obs, const std::vector<Point>& points,
                                  double outlier_sigma) {
  std::vector<double> comps;
  double leverage = 0.0;
  long nused = 0;
  for (const Point& p : points) {
    int n = 0;
    for (int i = p.begin; i < p.end; ++i) n += obs[i].used;
    if (n < 2) continue;
    for (int i = p.begin; i < p.end; ++i) {
      if (!obs[i].used) continue;
      comps.push_back(std::abs(obs[i].residual.x()));
      comps.push_back(std::abs(obs[i].residual.y()));
      leverage += 1.0 - 1.5 / n;
      ++nused;
    }
  }
  double sigma_tri = comps.empty() ? 1.0 : RobustSigma(comps, leverage, nused);
  if (!(sigma_tri > 1e-6)) sigma_tri = 1e-6;
  // The dof-weighted RMS within the outlier bound, twice.
  for (int pass = 0; pass < 2; ++pass) {
    const double bound = outlier_sigma * sigma_tri;
    double ss = 0.0, dof = 0.0;
    for (const Point& p : points) {
      int n = 0;
      double s = 0.0;
      for (int i = p.begin; i < p.end; ++i) {
        if (obs[i].used && obs[i].residual.norm() <= bound) {
          ++n;
          s += obs[i].residual.squaredNorm();
        }
      }
      if (n < 2) continue;
      ss += s;
      dof += 2.0 * n - 3.0;
    }
    if (dof > 0.0) sigma_tri = std::max(1e-6, std::sqrt(ss / dof));
  }
  return sigma_tri;
}

}  // namespace kt::reconstruct::internal
