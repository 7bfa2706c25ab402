// Internal: banded symmetric kernels used by the smoothing spline (not installed).
//
// Storage: a symmetric positive definite n×n matrix of half-bandwidth W is kept as its lower
// band, row-major and contiguous: band[i·(W+1) + d] = A(i, i−d), d = 0…W (entries with i−d < 0
// are unused and must be 0).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cstddef>

namespace kt::smoothing::internal {

// LDLᵀ of H = G + p·Ω (both lower bands as above). On return ldl[i·(W+1)] = D(i) and
// ldl[i·(W+1) + d] = L(i, i−d) for d ≥ 1 (L unit lower triangular). Returns false when a pivot
// is not positive (H not numerically positive definite).
template <int W>
bool FactorBand(const double* g, const double* omega, double p, std::ptrdiff_t n, double* ldl) {
  constexpr int S = W + 1;
  double t[W > 0 ? W : 1];  // t[j - lo] = L(i, j)·D(j) (the unscaled row)
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    const std::ptrdiff_t lo = std::max<std::ptrdiff_t>(0, i - W);
    double* row = ldl + i * S;
    const double* grow = g + i * S;
    const double* orow = omega + i * S;
    for (std::ptrdiff_t j = lo; j < i; ++j) {
      const double* jrow = ldl + j * S;
      double s = grow[i - j] + p * orow[i - j];
      for (std::ptrdiff_t k = lo; k < j; ++k) s -= t[k - lo] * jrow[j - k];
      t[j - lo] = s;
      row[i - j] = s / jrow[0];
    }
    double dii = grow[0] + p * orow[0];
    for (std::ptrdiff_t k = lo; k < i; ++k) dii -= t[k - lo] * row[i - k];
    if (!(dii > 0.0)) return false;
    row[0] = dii;
  }
  return true;
}

// Solves H x = b in place (b → x) for one right-hand side, with the factor from FactorBand.
template <int W>
void SolveBand(const double* ldl, std::ptrdiff_t n, double* x) {
  constexpr int S = W + 1;
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    const double* row = ldl + i * S;
    const std::ptrdiff_t dmax = std::min<std::ptrdiff_t>(W, i);
    double s = x[i];
    for (std::ptrdiff_t d = 1; d <= dmax; ++d) s -= row[d] * x[i - d];
    x[i] = s;
  }
  for (std::ptrdiff_t i = 0; i < n; ++i) x[i] /= ldl[i * S];
  for (std::ptrdiff_t i = n - 1; i >= 0; --i) {
    const std::ptrdiff_t dmax = std::min<std::ptrdiff_t>(W, n - 1 - i);
    double s = x[i];
    for (std::ptrdiff_t d = 1; d <= dmax; ++d) s -= ldl[(i + d) * S + d] * x[i + d];
    x[i] = s;
  }
}

// The band of Z = H⁻¹ (Hutchinson & de Hoog 1985, Erisman & Tinney 1975): from H = LDLᵀ,
// Z = D⁻¹L⁻¹ + (I − Lᵀ)Z, so for j ≥ i
//   Z(i, j) = δᵢⱼ/D(i) − Σ_{k=i+1}^{i+W} L(k, i) Z(k, j),
// which for |i − j| ≤ W needs only band entries of rows below i. Evaluated from i = n−1 down.
// zband[i·(W+1) + d] = Z(i, i+d) (upper band). Returns tr(Z·M) for a symmetric banded M (lower
// band storage as above), i.e. Σᵢ Z(i,i)M(i,i) + 2 Σ_{d≥1} Z(i,i+d) M(i+d,i).
template <int W>
double InverseBandTrace(const double* ldl, const double* mband, std::ptrdiff_t n, double* zband) {
  constexpr int S = W + 1;
  double trace = 0.0;
  for (std::ptrdiff_t i = n - 1; i >= 0; --i) {
    const std::ptrdiff_t kmax = std::min<std::ptrdiff_t>(W, n - 1 - i);  // rows i+1 … i+kmax
    double* zi = zband + i * S;
    double lcol[W > 0 ? W : 1];  // lcol[k-1] = L(i+k, i)
    for (std::ptrdiff_t k = 1; k <= kmax; ++k) lcol[k - 1] = ldl[(i + k) * S + k];
    for (std::ptrdiff_t d = kmax; d >= 1; --d) {
      // Z(i, i+d) = −Σ_k L(i+k, i) Z(i+k, i+d); Z(i+k, i+d) = Z(min, max) by symmetry.
      double s = 0.0;
      for (std::ptrdiff_t k = 1; k <= kmax; ++k) {
        const double z = k <= d ? zband[(i + k) * S + (d - k)] : zband[(i + d) * S + (k - d)];
        s -= lcol[k - 1] * z;
      }
      zi[d] = s;
    }
    for (std::ptrdiff_t d = kmax + 1; d <= W; ++d) zi[d] = 0.0;
    double zii = 1.0 / ldl[i * S];
    for (std::ptrdiff_t k = 1; k <= kmax; ++k) zii -= lcol[k - 1] * zi[k];
    zi[0] = zii;
    double acc = zii * mband[i * S];
    for (std::ptrdiff_t d = 1; d <= kmax; ++d) acc += 2.0 * zi[d] * mband[(i + d) * S + d];
    trace += acc;
  }
  return trace;
}

}  // namespace kt::smoothing::internal
