// Internal to kt_vision: the homography of a tag's pattern square onto an image quad, shared by
// the whole-pattern fit and the pattern search (TagTemplateRefiner).
#pragma once

#include <Eigen/Core>
#include <Eigen/LU>
#include <array>
#include <cmath>

namespace kt::vision::internal {

// Homography taking the pattern square [0, n]² (corners (0,0), (n,0), (n,n), (0,n)) to the quad
// q (x0, y0, …, x3, y3), with H(2, 2) = 1. When dH is set it receives ∂H/∂q_i (i = 0…7): from
// A(q) h = b(q), ∂h/∂q_i = A⁻¹ (∂b/∂q_i − ∂A/∂q_i h) = (1 + x_k h6 + y_k h7) A⁻¹ e_i, where
// (x_k, y_k) is the pattern point of row i.
inline bool SquareToQuad(double n, const double* q, Eigen::Matrix3d* H,
                         std::array<Eigen::Matrix3d, 8>* dH = nullptr) {
  const double src[4][2] = {{0, 0}, {n, 0}, {n, n}, {0, n}};
  Eigen::Matrix<double, 8, 8> A;
  Eigen::Matrix<double, 8, 1> b;
  for (int k = 0; k < 4; ++k) {
    const double x = src[k][0], y = src[k][1], u = q[2 * k], v = q[2 * k + 1];
    A.row(2 * k) << x, y, 1, 0, 0, 0, -u * x, -u * y;
    A.row(2 * k + 1) << 0, 0, 0, x, y, 1, -v * x, -v * y;
    b(2 * k) = u;
    b(2 * k + 1) = v;
  }
  const Eigen::PartialPivLU<Eigen::Matrix<double, 8, 8>> lu(A);
  const double det = lu.determinant();
  if (!std::isfinite(det) || std::abs(det) < 1e-12) return false;
  const Eigen::Matrix<double, 8, 1> h = lu.solve(b);
  *H << h(0), h(1), h(2), h(3), h(4), h(5), h(6), h(7), 1.0;
  if (!H->allFinite()) return false;
  if (dH != nullptr) {
    const Eigen::Matrix<double, 8, 8> Ai = lu.inverse();
    for (int i = 0; i < 8; ++i) {
      const int k = i / 2;
      const double f = 1.0 + src[k][0] * h(6) + src[k][1] * h(7);
      const Eigen::Matrix<double, 8, 1> d = f * Ai.col(i);
      (*dH)[i] << d(0), d(1), d(2), d(3), d(4), d(5), d(6), d(7), 0.0;
    }
  }
  return true;
}

}  // namespace kt::vision::internal
