// Internal to kt_vision: the geometry of a tag's pattern square seen through a homography (the
// square onto an image quad, its inverse, the pattern's image bounding box), shared by the
// whole-pattern fit and the pattern search (TagTemplateRefiner).
#pragma once

#include <Eigen/Core>
#include <Eigen/LU>
#include <algorithm>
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

// Intersection of the quad's diagonals (the centre of the tag's homography); the mean of the
// corners when they are parallel.
inline Eigen::Vector2d DiagonalCrossing(const std::array<Eigen::Vector2d, 4>& c) {
  const Eigen::Vector2d d1 = c[2] - c[0], d2 = c[3] - c[1], r = c[1] - c[0];
  const double den = d1.x() * d2.y() - d1.y() * d2.x();
  if (!(std::abs(den) > 1e-12)) return 0.25 * (c[0] + c[1] + c[2] + c[3]);
  const double t = (r.x() * d2.y() - r.y() * d2.x()) / den;
  return c[0] + t * d1;
}

// The mean length of a quad's four edges (px).
inline double MeanEdge(const std::array<Eigen::Vector2d, 4>& c) {
  double s = 0.0;
  for (int k = 0; k < 4; ++k) s += (c[(k + 1) % 4] - c[k]).norm();
  return 0.25 * s;
}

// G = H⁻¹.
inline bool InverseOf(const Eigen::Matrix3d& H, Eigen::Matrix3d* G) {
  const double det = H.determinant();
  if (!std::isfinite(det) || std::abs(det) < 1e-12) return false;
  *G = H.inverse();
  return G->allFinite();
}

// Image bounding box [x0, x1] × [y0, y1] (px, origin (ox, oy) added back) of the whole pattern,
// white ring included (the square [−b, n + b]² in cells), through H. False when a corner of it
// maps to w ≤ 0.
inline bool PatternBox(const Eigen::Matrix3d& H, double b, double n, double ox, double oy,
                       double* x0, double* y0, double* x1, double* y1) {
  *x0 = 1e300;
  *y0 = 1e300;
  *x1 = -1e300;
  *y1 = -1e300;
  const double ext[4][2] = {{-b, -b}, {n + b, -b}, {n + b, n + b}, {-b, n + b}};
  for (const auto& e : ext) {
    const Eigen::Vector3d q = H * Eigen::Vector3d(e[0], e[1], 1.0);
    if (!(q.z() > 0.0)) return false;
    *x0 = std::min(*x0, q.x() / q.z() + ox);
    *y0 = std::min(*y0, q.y() / q.z() + oy);
    *x1 = std::max(*x1, q.x() / q.z() + ox);
    *y1 = std::max(*y1, q.y() / q.z() + oy);
  }
  return true;
}

}  // namespace kt::vision::internal
