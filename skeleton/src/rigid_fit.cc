#include "kinetrace/skeleton/rigid_fit.h"

#include <Eigen/LU>
#include <Eigen/SVD>

namespace kt::skeleton {

std::optional<RigidTransform> FitRigidTransform(const Eigen::Matrix3Xd& local,
                                                const Eigen::Matrix3Xd& world,
                                                const Eigen::VectorXd* weights,
                                                const RigidFitOptions& options) {
  const Eigen::Index n = local.cols();
  if (n < 3 || world.cols() != n) return std::nullopt;
  if (weights != nullptr && weights->size() != n) return std::nullopt;
  if (!local.allFinite() || !world.allFinite()) return std::nullopt;
  Eigen::VectorXd w = weights != nullptr ? *weights : Eigen::VectorXd::Ones(n);
  if (!w.allFinite() || (w.array() < 0.0).any()) return std::nullopt;
  const double wsum = w.sum();
  if (!(wsum > 0.0)) return std::nullopt;
  const Eigen::Vector3d lc = local * w / wsum;
  const Eigen::Vector3d wc = world * w / wsum;
  Eigen::Matrix3Xd lcen = local.colwise() - lc;
  const Eigen::Matrix3Xd wcen = world.colwise() - wc;
  // Spread of the local points: singular values of the weighted, centred local matrix.
  const Eigen::Matrix3d lcov = lcen * w.asDiagonal() * lcen.transpose() / wsum;
  Eigen::JacobiSVD<Eigen::Matrix3d> spread(lcov);
  const Eigen::Vector3d s = spread.singularValues();  // variances, descending
  if (!(s[1] >= options.min_planarity * options.min_planarity * s[0]) ||
      !(s[1] >= options.min_spread_m * options.min_spread_m)) {
    return std::nullopt;
  }
  const Eigen::Matrix3d cross = wcen * w.asDiagonal() * lcen.transpose();
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(cross, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d& u = svd.matrixU();
  const Eigen::Matrix3d& v = svd.matrixV();
  Eigen::Vector3d d(1.0, 1.0, (u * v.transpose()).determinant() < 0.0 ? -1.0 : 1.0);
  RigidTransform out;
  out.rotation = u * d.asDiagonal() * v.transpose();
  out.translation = wc - out.rotation * lc;
  return out;
}

}  // namespace kt::skeleton
