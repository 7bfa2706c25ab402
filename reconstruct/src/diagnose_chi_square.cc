// Per-landmark chi-square and gross-error sums (see diagnose_context.h).
#include "diagnose_context.h"

namespace kt::reconstruct::internal {

LandmarkSums ChiSquareSums(const DiagnoseContext& ctx) {
  const int nl = ctx.nl;
  const std::vector<Obs>& obs = ctx.obs;
  LandmarkSums s;
  s.ss.assign(nl, 0.0);
  s.dof.assign(nl, 0.0);
  s.used_components.assign(nl, 0.0);
  s.total.assign(nl, 0);
  s.outl.assign(nl, 0.0);
  s.outl_points.assign(nl, 0);
  for (const Point& p : ctx.points) {
    int n = 0;
    for (int i = p.begin; i < p.end; ++i) n += obs[i].used && obs[i].inlier;
    bool point_outlier = false;
    for (int i = p.begin; i < p.end; ++i) {
      point_outlier |= obs[i].outlier || obs[i].pair_outlier;
      // Outliers per observation tested: a held-out outlier is one camera's; a pair outlier is
      // a gross error of one of its two observations, so each counts half (the point is one
      // error in two observations tested), which keeps the fraction a per-observation rate.
      if (obs[i].held_out.allFinite() || obs[i].pair_tested) {
        ++s.total[p.landmark];
        s.outl[p.landmark] += obs[i].outlier ? 1.0 : obs[i].pair_outlier ? 0.5 : 0.0;
      }
      if (n >= 2 && obs[i].used && obs[i].inlier) {
        s.ss[p.landmark] += obs[i].residual.squaredNorm();
        s.dof[p.landmark] += (2.0 * n - 3.0) / n;
        s.used_components[p.landmark] += 2.0;
      }
    }
    s.outl_points[p.landmark] += point_outlier;
  }
  return s;
}

}  // namespace kt::reconstruct::internal
