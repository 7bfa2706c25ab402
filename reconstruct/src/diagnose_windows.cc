// Time windows: transient shifts of the held-out residual (after each camera's velocity
// regression) and bursts of outliers (see diagnose_context.h).
#include <algorithm>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {
namespace {

// Per window: the detrended held-out residuals per camera, observations tested and outliers.
struct WindowSums {
  std::vector<std::vector<ClusterMean>> shift;
  std::vector<long> total;
  std::vector<double> out;      // a pair outlier counts half, as for the landmarks
  std::vector<int> out_frames;  // frames with an outlier
};

WindowSums SumWindows(const DiagnoseContext& ctx) {
  const int nw = ctx.nw;
  WindowSums s;
  s.shift.assign(nw, std::vector<ClusterMean>(ctx.nc));
  s.total.assign(nw, 0);
  s.out.assign(nw, 0.0);
  s.out_frames.assign(nw, 0);
  std::vector<int> last_out_frame(nw, -1);
  auto count_frame = [&](int w, int frame) {
    if (last_out_frame[w] != frame) ++s.out_frames[w];
    last_out_frame[w] = frame;
  };
  for (const Obs& o : ctx.obs) {  // in frame order
    const int w = std::min(nw - 1, o.frame / ctx.window);
    if (o.pair_tested) {
      ++s.total[w];
      s.out[w] += o.pair_outlier ? 0.5 : 0.0;
      if (o.pair_outlier) count_frame(w, o.frame);
    }
    if (!o.held_out.allFinite()) continue;
    ++s.total[w];
    s.out[w] += o.outlier;
    if (o.outlier) count_frame(w, o.frame);
    if (!o.inlier) continue;
    const Eigen::Vector2d v = o.velocity.allFinite() ? o.velocity : Eigen::Vector2d::Zero();
    s.shift[w][o.camera].Add(
        o.frame, o.held_out - ctx.camera_fit_a[o.camera] - v * ctx.camera_fit_delta[o.camera]);
  }
  return s;
}

// The window's verdict: the camera with the largest significant shift above the floor (not
// evidence of its own where a camera is systematic), else a burst of outliers.
void WindowVerdict(const DiagnoseContext& ctx, const WindowSums& s, int w, WindowDiagnosis* wd) {
  double best = 0.0;
  for (int c = 0; c < ctx.nc; ++c) {
    const ClusterMean& cm = s.shift[w][c];
    if (cm.n < 20 || cm.clusters.size() < 5) continue;
    const double m = cm.Mean().norm();
    if (cm.Chi2() > ctx.th.q2 && m > ctx.opt.transient_floor_px && m > best) {
      best = m;
      wd->systematic = true;
      wd->kind = ErrorKind::kCameraBias;
      wd->camera = ctx.rig.camera(c).name();
      wd->magnitude = m;
    }
  }
  if (wd->systematic && ctx.camera_cause != ErrorKind::kNone) {
    // A known faulty camera moves every camera's held-out residual with the subject's
    // position: not evidence of a separate transient.
    wd->systematic = false;
    wd->kind = ErrorKind::kNone;
    wd->reasons.push_back(wd->camera + Fmt(" shifted by %.2f px in this window (may be the "
                                           "effect of the systematic camera)",
                                           best));
  } else if (wd->systematic) {
    wd->reasons.push_back(Fmt("camera shifted by %.2f px in this window", best));
  } else if (ctx.th.OutliersSignificant(s.out[w], s.total[w]) &&
             s.out_frames[w] >= ctx.opt.min_outlier_points) {
    // As for a landmark: outliers in at least min_outlier_points frames, not one awkward moment.
    wd->systematic = true;
    wd->kind = ErrorKind::kOutliers;
    wd->magnitude = s.out[w] / s.total[w];
    wd->reasons.push_back(Fmt("outliers: %.1f %% of the observations", 100.0 * wd->magnitude));
  }
}

}  // namespace

std::vector<WindowDiagnosis> DiagnoseWindows(const DiagnoseContext& ctx) {
  const WindowSums s = SumWindows(ctx);
  std::vector<WindowDiagnosis> windows;
  for (int w = 0; w < ctx.nw; ++w) {
    WindowDiagnosis wd;
    wd.first_frame = w * ctx.window;
    wd.last_frame = std::min(ctx.nf, (w + 1) * ctx.window) - 1;
    wd.start_s = wd.first_frame / ctx.fps;
    wd.end_s = (wd.last_frame + 1) / ctx.fps;
    WindowVerdict(ctx, s, w, &wd);
    windows.push_back(std::move(wd));
  }
  return windows;
}

}  // namespace kt::reconstruct::internal
