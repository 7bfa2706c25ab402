// Held-out residuals: each observation against the point triangulated from the other cameras
// (see diagnose_context.h).
#include <Eigen/Dense>
#include <cmath>

#include "diagnose_context.h"
#include "kinetrace/core/parallel.h"

namespace kt::reconstruct::internal {
namespace {

// The held-out residuals of one point's observations (inlier or not: the outlier count needs
// them too).
void HeldOutOfPoint(const Rig& rig, const MarkerTrajectories& lm, const Point& p,
                    std::vector<Obs>& obs, std::vector<const Obs*>& others) {
  if (!lm.valid(p.frame, p.landmark)) return;
  int n = 0;
  for (int i = p.begin; i < p.end; ++i) n += obs[i].inlier;
  if (n < 2) return;
  const Eigen::Vector3d x0 = lm.position(p.frame, p.landmark);
  if (!x0.allFinite()) return;
  for (int i = p.begin; i < p.end; ++i) {
    others.clear();
    for (int k = p.begin; k < p.end; ++k) {
      if (k != i && obs[k].inlier) others.push_back(&obs[k]);
    }
    if (others.size() < 2) continue;
    Eigen::Vector3d x = x0;
    Eigen::Matrix3d h;
    if (!RefinePoint(rig, others.data(), static_cast<int>(others.size()), &x, 2, &h)) continue;
    Eigen::Matrix<double, 2, 3> j;
    const auto px = rig.camera(obs[i].camera).Project(x, &j);
    if (!px) continue;
    obs[i].held_out = obs[i].pixel - *px;
    const Eigen::Matrix2d cov = Eigen::Matrix2d::Identity() + j * h.ldlt().solve(j.transpose());
    const Eigen::LLT<Eigen::Matrix2d> llt(cov);
    if (llt.info() == Eigen::Success) {
      obs[i].held_out_white = llt.matrixL().solve(obs[i].held_out);
    }
  }
}

}  // namespace

void ComputeHeldOutResiduals(DiagnoseContext* ctx) {
  const long np = static_cast<long>(ctx->points.size());
  ParallelFor(np, ctx->threads, kChunk, [&](long begin, long end) {
    std::vector<const Obs*> others;
    for (long pi = begin; pi < end; ++pi) {
      HeldOutOfPoint(ctx->rig, ctx->lm, ctx->points[pi], ctx->obs, others);
    }
  });
}

void HeldOutBias(const std::vector<Obs>& obs, int c, CameraDiagnosis* cd) {
  ClusterMean cm;
  double ss = 0.0;
  for (const Obs& o : obs) {
    if (o.camera != c || !o.inlier || !o.held_out.allFinite()) continue;
    cm.Add(o.frame, o.held_out);
    ss += o.held_out.squaredNorm();
  }
  cd->observations = cm.n;
  cd->bias_px = cm.Mean();
  const Eigen::Matrix2d cov = cm.Covariance();
  cd->bias_se_px = cov.allFinite() ? Eigen::Vector2d(std::sqrt(cov(0, 0)), std::sqrt(cov(1, 1)))
                                   : Eigen::Vector2d::Constant(kNaN);
  cd->bias_chi2 = cm.Chi2();
  cd->held_out_rms_px = cm.n > 0 ? std::sqrt(ss / cm.n) : kNaN;
}

}  // namespace kt::reconstruct::internal
