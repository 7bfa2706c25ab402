// Gauss–Newton refinement of a point from its observations (see diagnose_context.h).
#include <Eigen/Dense>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {

bool RefinePoint(const Rig& rig, const Obs* const* obs, int n, Eigen::Vector3d* x, int iterations,
                 Eigen::Matrix3d* hessian) {
  for (int it = 0; it < iterations; ++it) {
    Eigen::Matrix3d& h = *hessian;
    h.setZero();
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    for (int i = 0; i < n; ++i) {
      Eigen::Matrix<double, 2, 3> j;
      const auto px = rig.camera(obs[i]->camera).Project(*x, &j);
      if (!px) return false;
      h += j.transpose() * j;
      g += j.transpose() * (obs[i]->pixel - *px);
    }
    const Eigen::Vector3d step = h.ldlt().solve(g);
    if (!step.allFinite()) return false;
    *x += step;
    if (step.norm() < 1e-10) break;
  }
  return true;
}

}  // namespace kt::reconstruct::internal
