// The joint camera-correction estimate on a frame subsample, and its time offsets relative to
// the median camera (see diagnose_context.h).
#include <Eigen/Dense>
#include <algorithm>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {

int JointStride(const MarkerTrajectories& lm, const std::vector<Point>& points,
                int max_joint_points) {
  const long point_count = std::count_if(
      points.begin(), points.end(), [&](const Point& p) { return lm.valid(p.frame, p.landmark); });
  return std::max<long>(1, (point_count + max_joint_points - 1) / std::max(1, max_joint_points));
}

JointObservation MakeJointObservation(const Obs& o, int point) {
  JointObservation jo;
  jo.camera = o.camera;
  jo.point = point;
  jo.pixel = o.pixel;
  jo.velocity = o.velocity.allFinite() ? o.velocity : Eigen::Vector2d::Zero();
  return jo;
}

void EstimateJoint(DiagnoseContext* ctx) {
  const std::vector<Obs>& obs = ctx->obs;
  JointInput& in = ctx->joint_in;
  in = JointInput();
  in.sigma_px = ctx->sigma_tri;
  ctx->joint_obs.clear();
  for (const Point& p : ctx->points) {
    if (p.frame % ctx->stride != 0 || !ctx->lm.valid(p.frame, p.landmark)) continue;
    int n = 0;
    for (int i = p.begin; i < p.end; ++i) n += obs[i].inlier;
    if (n < 2) continue;
    const int index = static_cast<int>(in.points.size());
    in.points.push_back(ctx->lm.position(p.frame, p.landmark));
    for (int i = p.begin; i < p.end; ++i) {
      if (!obs[i].inlier) continue;
      in.observations.push_back(MakeJointObservation(obs[i], index));
      ctx->joint_obs.push_back(i);
    }
  }
  ctx->joint = EstimateCameraCorrections(ctx->rig, in);
}

std::vector<std::pair<double, double>> RelativeTimeOffsets(const JointEstimate& joint, int nc) {
  std::vector<double> delta(nc);
  for (int c = 0; c < nc; ++c) delta[c] = joint.correction[c][5];
  std::vector<int> by_delta(nc);
  for (int c = 0; c < nc; ++c) by_delta[c] = c;
  std::sort(by_delta.begin(), by_delta.end(), [&](int a, int b) { return delta[a] < delta[b]; });
  Eigen::VectorXd ref_weights = Eigen::VectorXd::Zero(nc);  // median camera(s)
  if (nc % 2 == 1) {
    ref_weights[by_delta[nc / 2]] = 1.0;
  } else {
    ref_weights[by_delta[nc / 2 - 1]] = 0.5;
    ref_weights[by_delta[nc / 2]] = 0.5;
  }
  double delta_ref = 0.0;
  for (int c = 0; c < nc; ++c) delta_ref += ref_weights[c] * delta[c];
  Eigen::MatrixXd delta_cov(nc, nc);
  for (int a = 0; a < nc; ++a) {
    for (int b = 0; b < nc; ++b) delta_cov(a, b) = joint.covariance(6 * a + 5, 6 * b + 5);
  }
  std::vector<std::pair<double, double>> out(nc);
  for (int c = 0; c < nc; ++c) {
    Eigen::VectorXd w = -ref_weights;
    w[c] += 1.0;
    out[c] = {delta[c] - delta_ref, w.dot(delta_cov * w)};
  }
  return out;
}

}  // namespace kt::reconstruct::internal
