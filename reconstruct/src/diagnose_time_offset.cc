// A camera's time offset from its held-out residuals regressed on the image velocity (see
// diagnose_context.h).
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {
namespace {

// The design row of coordinate k: intercepts (u, v) and the velocity component.
Eigen::Vector3d Row(const Obs& o, int k) {
  return Eigen::Vector3d(k == 0 ? 1.0 : 0.0, k == 1 ? 1.0 : 0.0, o.velocity[k]);
}

bool InFit(const Obs& o, int c) {
  return o.camera == c && o.inlier && o.held_out.allFinite() && o.velocity.allFinite();
}

}  // namespace

TimeOffsetFit HeldOutTimeOffset(const std::vector<Obs>& obs, int c) {
  TimeOffsetFit fit;
  Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
  Eigen::Vector3d atb = Eigen::Vector3d::Zero();
  for (const Obs& o : obs) {
    if (!InFit(o, c)) continue;
    for (int k = 0; k < 2; ++k) {
      const Eigen::Vector3d row = Row(o, k);
      ata += row * row.transpose();
      atb += row * o.held_out[k];
    }
  }
  if (!(std::abs(ata.determinant()) > 1e-12 * std::max(1.0, ata.norm()))) return fit;
  const Eigen::Matrix3d inv = ata.inverse();
  const Eigen::Vector3d beta = inv * atb;
  fit.ok = true;
  fit.a = beta.head<2>();
  fit.delta_s = beta[2];
  // Sandwich with frame clusters.
  Eigen::Matrix3d meat = Eigen::Matrix3d::Zero();
  Eigen::Vector3d score = Eigen::Vector3d::Zero();
  int last = -1;
  for (const Obs& o : obs) {
    if (!InFit(o, c)) continue;
    if (o.frame != last) {
      meat += score * score.transpose();
      score.setZero();
      last = o.frame;
    }
    for (int k = 0; k < 2; ++k) {
      const Eigen::Vector3d row = Row(o, k);
      score += row * (o.held_out[k] - row.dot(beta));
    }
  }
  meat += score * score.transpose();
  const Eigen::Matrix3d v = inv * meat * inv;
  fit.delta_se_s = std::sqrt(std::max(0.0, v(2, 2)));
  return fit;
}

}  // namespace kt::reconstruct::internal
