// Pair tests of points seen by two cameras (see diagnose_context.h).
//
// A point seen by two cameras has no held-out residual, so without a test of its own a trial
// whose points are mostly seen by two cameras would be judged on its few points seen by more, a
// sample of particular poses rather than of the camera's detections. The pair's residuals have
// one degree of freedom (the epipolar distance): their root sum square s is |N(0, σ²)| under
// random error. s beyond outlier_sigma × max(σ, the robust spread of s) is a gross error in one
// of the two cameras; the observations whose residual is beyond the practical floor as well are
// flagged (the error splits between the two residuals, so each shows at most the error itself).
#include <cmath>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {

void TestPairs(DiagnoseContext* ctx) {
  std::vector<Obs>& obs = ctx->obs;
  const std::vector<Point>& points = ctx->points;
  std::vector<int> pair_points;
  std::vector<double> s_pair;
  for (int pi = 0; pi < static_cast<int>(points.size()); ++pi) {
    const Point& p = points[pi];
    if (!ctx->lm.valid(p.frame, p.landmark)) continue;
    int n = 0, held = 0;
    double ss = 0.0;
    for (int i = p.begin; i < p.end; ++i) {
      if (obs[i].used && obs[i].residual.allFinite()) {
        ++n;
        ss += obs[i].residual.squaredNorm();
      }
      held += obs[i].held_out.allFinite();
    }
    if (n != 2 || held > 0) continue;
    pair_points.push_back(pi);
    s_pair.push_back(std::sqrt(ss));
  }
  if (s_pair.size() < 10) return;
  const double spread = std::max(ctx->sigma, 1.4826 * Median(s_pair));
  for (std::size_t k = 0; k < pair_points.size(); ++k) {
    const Point& p = points[pair_points[k]];
    std::array<int, 2> cams{};
    int n = 0;
    bool any = false;
    for (int i = p.begin; i < p.end; ++i) {
      if (!(obs[i].used && obs[i].residual.allFinite())) continue;
      obs[i].pair_tested = true;
      any |= s_pair[k] > ctx->opt.outlier_sigma * spread &&
             obs[i].residual.norm() > ctx->opt.outlier_floor_px;
      cams[n++] = obs[i].camera;
    }
    // One gross error in the pair, of either observation: both are marked (each counts half in
    // the landmark and window fractions).
    if (any) {
      ctx->pair_outlier_cameras.push_back(cams);
      for (int i = p.begin; i < p.end; ++i) obs[i].pair_outlier = obs[i].pair_tested;
    }
  }
}

}  // namespace kt::reconstruct::internal
