#include "kinetrace/core/rotation.h"

#include <Eigen/LU>

#include <algorithm>
#include <cmath>

namespace kt {
namespace {

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return m;
}

}  // namespace

Eigen::Matrix3d RotationFromRodrigues(const Eigen::Vector3d& r) {
  const double theta2 = r.squaredNorm();
  const double theta = std::sqrt(theta2);
  double a;  // sin θ / θ
  double b;  // (1 − cos θ) / θ²
  if (theta < 1e-4) {
    // Series; the first omitted terms are ≤ θ⁶/5040 ≈ 2e-28.
    a = 1.0 - theta2 / 6.0 + theta2 * theta2 / 120.0;
    b = 0.5 - theta2 / 24.0 + theta2 * theta2 / 720.0;
  } else {
    a = std::sin(theta) / theta;
    const double half = std::sin(0.5 * theta) / theta;
    b = 2.0 * half * half;  // 1 − cos θ = 2 sin²(θ/2), free of cancellation
  }
  const Eigen::Matrix3d k = Skew(r);
  return Eigen::Matrix3d::Identity() + a * k + b * (k * k);
}

Eigen::Vector3d RodriguesFromRotation(const Eigen::Matrix3d& R) {
  // v = sin θ · axis, from the skew-symmetric part; c = cos θ from the trace.
  const Eigen::Vector3d v(0.5 * (R(2, 1) - R(1, 2)), 0.5 * (R(0, 2) - R(2, 0)),
                          0.5 * (R(1, 0) - R(0, 1)));
  const double c = std::clamp(0.5 * (R.trace() - 1.0), -1.0, 1.0);
  const double s = v.norm();
  const double theta = std::atan2(s, c);
  if (c > 0.0) {
    // θ < π/2: axis·θ = v·θ/sin θ, with the series of θ/sin θ near 0.
    double factor;
    if (theta < 1e-4) {
      const double t2 = theta * theta;
      factor = 1.0 + t2 / 6.0 + 7.0 * t2 * t2 / 360.0;
    } else {
      factor = theta / s;
    }
    return factor * v;
  }
  // θ ≥ π/2: the symmetric part gives (1 − cos θ)·a aᵀ = (R + Rᵀ)/2 − cos θ·I, accurate near π.
  const Eigen::Matrix3d B = 0.5 * (R + R.transpose()) - c * Eigen::Matrix3d::Identity();
  int i = 0;
  B.diagonal().maxCoeff(&i);
  Eigen::Vector3d axis = B.col(i);
  const double n = axis.norm();
  if (!(n > 0.0)) return Eigen::Vector3d::Zero();
  axis /= n;
  if (axis.dot(v) < 0.0) axis = -axis;  // sin θ ≥ 0: the axis agrees with v
  return theta * axis;
}

bool IsRotationMatrix(const Eigen::Matrix3d& R, double tolerance) {
  if (!R.allFinite()) return false;
  const double orth = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  return orth <= tolerance && R.determinant() > 0.0;
}

}  // namespace kt
