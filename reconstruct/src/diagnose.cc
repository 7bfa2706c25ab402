// The decision stage (see diagnose.h) as its recipe: each step is one statistic in its own
// diagnose_*.cc file (declared in diagnose_context.h), run in this order on the shared context.
#include "kinetrace/reconstruct/diagnose.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "diagnose_context.h"

namespace kt::reconstruct {

Diagnosis Diagnose(const Rig& rig, const MarkerTrajectories& lm,
                   const std::vector<ObservationRecord>& records, double tag_size_m,
                   const DiagnoseOptions& opt) {
  using namespace internal;
  const auto t_start = std::chrono::steady_clock::now();
  DiagnoseContext ctx(rig, lm, opt);

  // Observations grouped into points, image velocities along each camera's track.
  CollectObservations(records, &ctx);
  ComputeImageVelocities(&ctx);
  // Noise and inliers, held-out residuals, the joint camera corrections.
  ctx.sigma_tri = EstimateTriangulationNoise(ctx.obs, ctx.points, opt.outlier_sigma);
  SelectInliers(&ctx);
  ctx.camera_noise = EstimateCameraNoise(ctx);
  ComputeHeldOutResiduals(&ctx);
  EstimateJoint(&ctx);

  Diagnosis d;
  d.noise_px_estimated = ctx.joint.ok ? ctx.joint.sigma_px : ctx.sigma_tri;
  d.noise_px = opt.noise_px > 0.0 ? opt.noise_px : d.noise_px_estimated;
  ctx.sigma = d.noise_px;
  TestPairs(&ctx);

  // The tests and their per-test level.
  ctx.pairs = RigidPairs(lm.marker_names(), tag_size_m);
  ctx.window = opt.window_frames > 0 ? opt.window_frames
                                     : std::max(10, static_cast<int>(std::lround(ctx.fps)));
  ctx.nw = std::max(1, (ctx.nf + ctx.window - 1) / ctx.window);
  d.tests =
      6 * ctx.nc + 2 * ctx.nl + static_cast<int>(ctx.pairs.size()) + 2 + ctx.nw * (ctx.nc + 1);
  ctx.th = MakeThresholds(d.tests, opt);
  d.threshold_alpha = ctx.th.alpha;

  // Cameras (their outlier rates shared over pairs), then what the systematic one explains.
  d.cameras = DiagnoseCameras(&ctx);
  ShareOutlierRates(ctx, &d.cameras);
  ctx.camera_cause = ResolveCameraCause(&d.cameras);

  d.landmarks = DiagnoseLandmarks(ctx);
  LandmarkNoiseMetres(ctx, &d.landmarks);
  DiagnoseDistances(ctx, &d);
  d.windows = DiagnoseWindows(ctx);
  CheckEvidence(ctx, &d);
  Summarize(ctx, &d);
  d.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return d;
}

}  // namespace kt::reconstruct
