// Per-camera diagnosis: held-out statistics, joint-estimate effects, residual field, verdict
// (see diagnose_context.h).
#include <cmath>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {
namespace {

CameraDiagnosis DiagnoseCamera(DiagnoseContext* ctx, int c, std::pair<double, double> dt,
                               const RollingShutterFit& rs) {
  CameraDiagnosis cd;
  cd.name = ctx->rig.camera(c).name();
  HeldOutBias(ctx->obs, c, &cd);
  const TimeOffsetFit fit = HeldOutTimeOffset(ctx->obs, c);
  if (fit.ok) {
    ctx->camera_fit_a[c] = fit.a;
    ctx->camera_fit_delta[c] = fit.delta_s;
    cd.held_out_time_offset_ms = 1e3 * fit.delta_s;
    cd.held_out_time_offset_se_ms = 1e3 * fit.delta_se_s;
  }
  auto [total, outliers] = CameraOutliers(ctx, c);
  for (const Obs& o : ctx->obs) total += o.camera == c && o.pair_tested;
  cd.outliers = outliers;
  ctx->outlier_tests[c] = total;
  const double time_effect_px = CameraJointEffects(*ctx, c, dt, &cd);
  const Camera& cam = ctx->rig.camera(c);
  if (rs.ok) {
    cd.line_delay_us = 1e6 * (cam.line_delay_s() + rs.delta_s);
    cd.line_delay_se_us = 1e6 * rs.delta_se_s;
    cd.line_delay_chi2 =
        rs.delta_se_s > 0.0 ? std::pow(rs.delta_s / rs.delta_se_s, 2) / cd.design_effect : 0.0;
    cd.line_delay_effect_px = rs.effect_px;
    cd.line_delay_unique_px = rs.unique_px;
  }
  if (c < static_cast<int>(ctx->camera_noise.size())) {
    const CameraNoise& noise = ctx->camera_noise[c];
    cd.noise_sigma_px = noise.sigma_px;
    cd.noise_ratio = noise.ratio;
    cd.noise_ratio_se = noise.ratio_se;
    cd.noise_lag1 = noise.lag1;
    cd.noise_cells = noise.cells;
  }
  ResidualField(*ctx, c, &cd);
  CameraVerdict(*ctx, c, time_effect_px, &cd);
  return cd;
}

}  // namespace

std::vector<CameraDiagnosis> DiagnoseCameras(DiagnoseContext* ctx) {
  const int nc = ctx->nc;
  const std::vector<std::pair<double, double>> dt = RelativeTimeOffsets(ctx->joint, nc);
  ctx->camera_fit_a.assign(nc, Eigen::Vector2d::Zero());
  ctx->camera_fit_delta.assign(nc, 0.0);
  ctx->outlier_tests.assign(nc, 0);
  std::vector<CameraDiagnosis> cameras;
  const std::vector<RollingShutterFit> rs = HeldOutRollingShutter(*ctx);
  for (int c = 0; c < nc; ++c) cameras.push_back(DiagnoseCamera(ctx, c, dt[c], rs[c]));
  return cameras;
}

}  // namespace kt::reconstruct::internal
