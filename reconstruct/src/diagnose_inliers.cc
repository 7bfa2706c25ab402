// Inlier selection for the estimates, on a pre-corrected rig where a camera is off by a
// practical amount (see diagnose_context.h).
//
// A camera off by a few pixels (e.g. rotated by a few tenths of a degree) pushes its own
// residuals, and those of every camera it shares points with, beyond the outlier bound, and
// the triangulator may have outvoted it altogether — the camera would then escape every test.
// So the inlier test is made on a pre-corrected rig: a first joint estimate over every
// observation of a frame subsample (Huber loss beyond 3 px, so gross outliers barely pull),
// then each point re-triangulated from all its observations with that rig, and inliers those
// within the outlier bound of the corrected residuals' robust noise. The tests themselves still
// measure against the claimed rig.
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "diagnose_context.h"
#include "kinetrace/core/parallel.h"

namespace kt::reconstruct::internal {
namespace {

// The first joint estimate: every observation of the subsampled valid points with ≥ 2.
JointEstimate PreEstimate(const DiagnoseContext& ctx) {
  JointInput pre;
  pre.sigma_px = ctx.sigma_tri;
  pre.huber_px = 3.0;
  for (const Point& p : ctx.points) {
    if (p.frame % ctx.stride != 0 || !ctx.lm.valid(p.frame, p.landmark) || p.end - p.begin < 2)
      continue;
    const Eigen::Vector3d x = ctx.lm.position(p.frame, p.landmark);
    if (!x.allFinite()) continue;
    const int index = static_cast<int>(pre.points.size());
    pre.points.push_back(x);
    for (int i = p.begin; i < p.end; ++i) {
      pre.observations.push_back(MakeJointObservation(ctx.obs[i], index));
    }
  }
  return EstimateCameraCorrections(ctx.rig, pre);
}

// Some camera's correction moves the image by more than 1 px at the centre or corners.
bool PracticallyOff(const Rig& rig, const JointEstimate& pe) {
  bool off = false;
  for (int c = 0; pe.ok && c < static_cast<int>(rig.size()); ++c) {
    const Camera& cam = rig.camera(c);
    const Eigen::Matrix<double, 6, 1>& k = pe.correction[c];
    const double shift = std::hypot(cam.fx() * k[1] + k[3], -cam.fy() * k[0] + k[4]);  // centre
    const double roll = 0.5 * std::hypot(cam.width(), cam.height()) * std::abs(k[2]);
    off = off || shift + roll > 1.0;
  }
  return off;
}

// One point's observations with the time term taken off the pixel, triangulated with the
// corrected rig, the worst observation beyond drop_bound dropped while ≥ 2 remain (a gross
// outlier must not drag the point onto the others). Writes the residuals and leverages of the
// point's observations (leverage 0 for dropped ones); nothing when the refinement fails.
void RetriangulatePoint(const DiagnoseContext& ctx, const Rig& corrected, const JointEstimate& pe,
                        const Point& p, double drop_bound, std::vector<Eigen::Vector2d>* res,
                        std::vector<double>* lev) {
  if (!ctx.lm.valid(p.frame, p.landmark) || p.end - p.begin < 2) return;
  Eigen::Vector3d x0 = ctx.lm.position(p.frame, p.landmark);
  if (!x0.allFinite()) return;
  std::vector<Obs> local(ctx.obs.begin() + p.begin, ctx.obs.begin() + p.end);
  std::vector<const Obs*> ptrs;
  for (Obs& o : local) {
    if (o.velocity.allFinite()) o.pixel -= o.velocity * pe.correction[o.camera][5];
  }
  std::vector<char> active(local.size(), 1);
  std::vector<Eigen::Vector2d> r(local.size());
  Eigen::Vector3d x = x0;
  bool ok = false;
  for (;;) {
    ptrs.clear();
    for (std::size_t k = 0; k < local.size(); ++k) {
      if (active[k]) ptrs.push_back(&local[k]);
    }
    x = x0;
    Eigen::Matrix3d h;
    ok = RefinePoint(corrected, ptrs.data(), static_cast<int>(ptrs.size()), &x, 3, &h);
    if (!ok) break;
    int worst = -1;
    double worst_norm = drop_bound;
    for (std::size_t k = 0; k < local.size(); ++k) {
      const auto px = corrected.camera(local[k].camera).Project(x);
      r[k] = px ? Eigen::Vector2d(local[k].pixel - *px) : Eigen::Vector2d::Constant(kNaN);
      if (active[k] && r[k].allFinite() && r[k].norm() > worst_norm) {
        worst_norm = r[k].norm();
        worst = static_cast<int>(k);
      }
    }
    if (worst < 0 || ptrs.size() <= 2) break;
    active[worst] = 0;
  }
  if (!ok) return;
  const double lv = 1.0 - 1.5 / static_cast<double>(ptrs.size());
  for (std::size_t k = 0; k < local.size(); ++k) {
    (*res)[p.begin + k] = r[k];
    (*lev)[p.begin + k] = active[k] ? lv : 0.0;
  }
}

// Inliers from the residuals of the rig corrected by pe.
void MarkPreCorrectedInliers(DiagnoseContext* ctx, const JointEstimate& pe) {
  const Rig& rig = ctx->rig;
  Rig corrected = rig;
  for (int c = 0; c < ctx->nc; ++c) {
    corrected.set_camera(c, CorrectedCamera(rig.camera(c), pe.correction[c]));
  }
  std::vector<Obs>& obs = ctx->obs;
  const long no = static_cast<long>(obs.size());
  std::vector<Eigen::Vector2d> res(no, Eigen::Vector2d::Constant(kNaN));
  std::vector<double> lev(no, 0.0);
  const double drop_bound = ctx->opt.outlier_sigma * ctx->sigma_tri;
  const long np = static_cast<long>(ctx->points.size());
  ParallelFor(np, ctx->threads, kChunk, [&](long begin, long end) {
    for (long pi = begin; pi < end; ++pi) {
      RetriangulatePoint(*ctx, corrected, pe, ctx->points[pi], drop_bound, &res, &lev);
    }
  });
  std::vector<double> comps;
  double leverage = 0.0;
  long n = 0;
  for (long i = 0; i < no; ++i) {
    if (!res[i].allFinite() || !(lev[i] > 0.0)) continue;
    comps.push_back(std::abs(res[i].x()));
    comps.push_back(std::abs(res[i].y()));
    leverage += lev[i];
    ++n;
  }
  if (n > 0 && leverage > 0.0) {
    // The corrected residuals' robust noise, or the claimed rig's where that is lower (the
    // bound must not widen on clean data, where both estimate the same noise).
    const double sigma_pre =
        std::min(ctx->sigma_tri, std::max(1e-6, RobustSigma(comps, leverage, n)));
    for (long i = 0; i < no; ++i) {
      obs[i].inlier = res[i].allFinite() && res[i].norm() <= ctx->opt.outlier_sigma * sigma_pre;
    }
  }
}

}  // namespace

void SelectInliers(DiagnoseContext* ctx) {
  // Finite residual within the outlier bound of the (possibly systematically inflated)
  // triangulation noise.
  for (Obs& o : ctx->obs) {
    o.inlier =
        o.residual.allFinite() && o.residual.norm() <= ctx->opt.outlier_sigma * ctx->sigma_tri;
  }
  ctx->stride = JointStride(ctx->lm, ctx->points, ctx->opt.max_joint_points);
  const JointEstimate pe = PreEstimate(*ctx);
  // Only where some camera is off by a practical amount; otherwise the claimed rig's test
  // stands.
  if (PracticallyOff(ctx->rig, pe)) MarkPreCorrectedInliers(ctx, pe);
}

}  // namespace kt::reconstruct::internal
