// A camera's gross errors among its held-out residuals (see diagnose_context.h).
#include <algorithm>
#include <cmath>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {

std::pair<long, long> CameraOutliers(DiagnoseContext* ctx, int c) {
  std::vector<Obs>& obs = ctx->obs;
  const Eigen::Vector2d a = ctx->camera_fit_a[c];
  const double delta = ctx->camera_fit_delta[c];
  // The held-out residual less the camera's fitted bias and time term.
  auto trend_free = [&](const Obs& o) -> Eigen::Vector2d {
    const Eigen::Vector2d v = o.velocity.allFinite() ? o.velocity : Eigen::Vector2d::Zero();
    return o.held_out - a - v * delta;
  };
  // Detrended and whitened: e·|white|/|held_out| keeps the direction, scales by the predictive
  // spread of this observation's geometry.
  auto detrended = [&](const Obs& o) -> Eigen::Vector2d {
    const Eigen::Vector2d e = trend_free(o);
    const double n = o.held_out.norm();
    const double w = n > 0.0 ? o.held_out_white.norm() / n : 1.0;
    return e * w;
  };
  std::vector<double> eu, ev;
  for (const Obs& o : obs) {
    if (o.camera != c || !o.held_out_white.allFinite()) continue;
    const Eigen::Vector2d e = detrended(o);
    eu.push_back(e.x());
    ev.push_back(e.y());
  }
  long total = 0, outliers = 0;
  if (eu.size() < 10) return {total, outliers};
  const Eigen::Vector2d med(Median(eu), Median(ev));
  std::vector<double> dev;
  for (std::size_t i = 0; i < eu.size(); ++i) {
    dev.push_back(std::abs(eu[i] - med.x()));
    dev.push_back(std::abs(ev[i] - med.y()));
  }
  // Beyond outlier_sigma × max(σ, the camera's robust spread) from its median, and off by more
  // than the practical floor.
  const double spread = std::max(ctx->sigma, 1.4826 * Median(dev));
  for (Obs& o : obs) {
    if (o.camera != c || !o.held_out_white.allFinite()) continue;
    o.outlier = (detrended(o) - med).norm() > ctx->opt.outlier_sigma * spread &&
                trend_free(o).norm() > ctx->opt.outlier_floor_px;
    ++total;
    outliers += o.outlier;
  }
  return {total, outliers};
}

}  // namespace kt::reconstruct::internal
