// Lag-1 autocorrelation of the residual series, per landmark and per camera (see
// diagnose_context.h).
#include <Eigen/Core>
#include <algorithm>
#include <vector>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {

WhitenessSums Lag1Sums(const DiagnoseContext& ctx) {
  const int nl = ctx.nl;
  const std::vector<Obs>& obs = ctx.obs;
  const std::vector<Point>& points = ctx.points;
  const std::vector<int>& track = ctx.track;
  const int np = static_cast<int>(points.size());
  const long no = static_cast<long>(obs.size());
  // Residual components of a point with n cameras carry (2n − 3) / (2n) independent parts.
  std::vector<double> point_weight(np, 0.0);
  for (int pi = 0; pi < np; ++pi) {
    int n = 0;
    for (int i = points[pi].begin; i < points[pi].end; ++i) n += obs[i].used && obs[i].inlier;
    if (n >= 2) point_weight[pi] = (2.0 * n - 3.0) / (2.0 * n);
  }
  WhitenessSums s;
  s.num.assign(nl, 0.0);
  s.den.assign(nl, 0.0);
  s.pairs_n.assign(nl, 0.0);
  s.comps.assign(nl, 0);
  // Per (landmark, camera) series, pooled per landmark.
  for (long k = 0; k < no;) {
    long e = k;
    while (e < no && SameTrack(obs, track[e], track[k])) ++e;
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    long n = 0;
    for (long i = k; i < e; ++i) {
      const Obs& o = obs[track[i]];
      if (o.inlier && o.used) {
        mean += o.residual;
        ++n;
      }
    }
    if (n >= 3) {
      mean /= static_cast<double>(n);
      const int l = obs[track[k]].landmark;
      for (long i = k; i < e; ++i) {
        const Obs& o = obs[track[i]];
        if (!(o.inlier && o.used)) continue;
        s.den[l] += (o.residual - mean).squaredNorm();
        s.comps[l] += 2;
        if (i + 1 < e) {
          const Obs& q = obs[track[i + 1]];
          if (q.frame == o.frame + 1 && q.inlier && q.used) {
            s.num[l] += (o.residual - mean).dot(q.residual - mean);
            s.pairs_n[l] += 2.0 * std::min(point_weight[o.point], point_weight[q.point]);
          }
        }
      }
    }
    k = e;
  }
  return s;
}

std::vector<double> CameraResidualLag1(const DiagnoseContext& ctx, const std::vector<char>& in) {
  std::vector<double> num(ctx.nc, 0.0), den(ctx.nc, 0.0);
  const std::vector<int>& track = ctx.track;
  for (std::size_t a = 0; a < track.size();) {
    std::size_t b = a;
    while (b < track.size() && SameTrack(ctx.obs, track[a], track[b])) ++b;
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    int n = 0;
    for (std::size_t k = a; k < b; ++k) {
      if (in[track[k]]) {
        mean += ctx.obs[track[k]].residual;
        ++n;
      }
    }
    if (n >= 3) {
      mean /= n;
      const int c = ctx.obs[track[a]].camera;
      for (std::size_t k = a; k < b; ++k) {
        if (!in[track[k]]) continue;
        const Obs& o = ctx.obs[track[k]];
        den[c] += (o.residual - mean).squaredNorm();
        if (k + 1 < b && in[track[k + 1]] && ctx.obs[track[k + 1]].frame == o.frame + 1)
          num[c] += (o.residual - mean).dot(ctx.obs[track[k + 1]].residual - mean);
      }
    }
    a = b;
  }
  std::vector<double> rho(ctx.nc, kNaN);
  for (int c = 0; c < ctx.nc; ++c) {
    if (den[c] > 0.0) rho[c] = num[c] / den[c];
  }
  return rho;
}

}  // namespace kt::reconstruct::internal
