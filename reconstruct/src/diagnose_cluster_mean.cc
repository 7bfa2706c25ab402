// Cluster-robust mean of 2-D values (see diagnose_context.h).
#include <Eigen/Dense>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {

void ClusterMean::Add(int id, const Eigen::Vector2d& v) {
  if (id != last_id || clusters.empty()) {
    clusters.push_back({Eigen::Vector2d::Zero(), 0});
    last_id = id;
  }
  clusters.back().first += v;
  ++clusters.back().second;
  sum += v;
  ++n;
}

Eigen::Vector2d ClusterMean::Mean() const {
  return n > 0 ? Eigen::Vector2d(sum / n) : Eigen::Vector2d::Zero();
}

Eigen::Matrix2d ClusterMean::Covariance() const {
  Eigen::Matrix2d v = Eigen::Matrix2d::Zero();
  const std::size_t g = clusters.size();
  if (n == 0 || g < 2) return Eigen::Matrix2d::Constant(kNaN);
  const Eigen::Vector2d m = Mean();
  for (const auto& [s, k] : clusters) {
    const Eigen::Vector2d d = s - static_cast<double>(k) * m;
    v += d * d.transpose();
  }
  return v / (static_cast<double>(n) * n) * (static_cast<double>(g) / (g - 1.0));
}

double ClusterMean::Chi2() const {
  const Eigen::Matrix2d v = Covariance();
  if (!v.allFinite() || !(v.determinant() > 0.0)) return 0.0;
  const Eigen::Vector2d m = Mean();
  return m.dot(v.ldlt().solve(m));
}

}  // namespace kt::reconstruct::internal
