// Lag-1 autocorrelation of the residual series, per landmark and per camera (see
// diagnose_context.h).
#include <Eigen/Core>
#include <algorithm>
#include <vector>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {

namespace {

// Calls visit(o, d, q, dq) for every used inlier observation o of a (landmark, camera) track
// with ≥ 3 of them: d its residual about the track's mean, q the track's used inlier
// observation of the next frame (nullptr when there is none) and dq its residual likewise.
template <typename Visit>
void ForEachTrackResidual(const DiagnoseContext& ctx, Visit&& visit) {
  const std::vector<Obs>& obs = ctx.obs;
  const std::vector<int>& track = ctx.track;
  const long no = static_cast<long>(track.size());
  auto in = [](const Obs& o) { return o.inlier && o.used; };
  for (long k = 0; k < no;) {
    long e = k;
    while (e < no && SameTrack(obs, track[e], track[k])) ++e;
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    long n = 0;
    for (long i = k; i < e; ++i) {
      if (in(obs[track[i]])) {
        mean += obs[track[i]].residual;
        ++n;
      }
    }
    if (n >= 3) {
      mean /= static_cast<double>(n);
      for (long i = k; i < e; ++i) {
        const Obs& o = obs[track[i]];
        if (!in(o)) continue;
        const Obs* q = i + 1 < e ? &obs[track[i + 1]] : nullptr;
        if (q && !(q->frame == o.frame + 1 && in(*q))) q = nullptr;
        visit(o, Eigen::Vector2d(o.residual - mean), q,
              q ? Eigen::Vector2d(q->residual - mean) : Eigen::Vector2d::Zero());
      }
    }
    k = e;
  }
}

}  // namespace

WhitenessSums Lag1Sums(const DiagnoseContext& ctx) {
  const int nl = ctx.nl;
  const std::vector<Obs>& obs = ctx.obs;
  const std::vector<Point>& points = ctx.points;
  const int np = static_cast<int>(points.size());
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
  ForEachTrackResidual(
      ctx, [&](const Obs& o, const Eigen::Vector2d& d, const Obs* q, const Eigen::Vector2d& dq) {
        const int l = o.landmark;
        s.den[l] += d.squaredNorm();
        s.comps[l] += 2;
        if (q) {
          s.num[l] += d.dot(dq);
          s.pairs_n[l] += 2.0 * std::min(point_weight[o.point], point_weight[q->point]);
        }
      });
  return s;
}

std::vector<double> CameraResidualLag1(const DiagnoseContext& ctx) {
  std::vector<double> num(ctx.nc, 0.0), den(ctx.nc, 0.0);
  ForEachTrackResidual(
      ctx, [&](const Obs& o, const Eigen::Vector2d& d, const Obs* q, const Eigen::Vector2d& dq) {
        den[o.camera] += d.squaredNorm();
        if (q) num[o.camera] += d.dot(dq);
      });
  std::vector<double> rho(ctx.nc, kNaN);
  for (int c = 0; c < ctx.nc; ++c) {
    if (den[c] > 0.0) rho[c] = num[c] / den[c];
  }
  return rho;
}

}  // namespace kt::reconstruct::internal
