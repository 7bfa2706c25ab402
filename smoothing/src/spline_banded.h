// Internal: banded symmetric kernels used by the smoothing spline (not installed).
//
// Storage: a symmetric positive definite n×n matrix of half-bandwidth W is kept as its lower
// band, row-major and contiguous: band[i·(W+1) + d] = A(i, i−d), d = 0…W (entries with i−d < 0
// are unused and must be 0).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <utility>

namespace kt::smoothing::internal {

// LDLᵀ of H = a·G + b·Ω (both lower bands as above). On return ldl[i·(W+1)] = D(i) and
// ldl[i·(W+1) + d] = L(i, i−d) for d ≥ 1 (L unit lower triangular). Returns false when a pivot
// is not positive (H not numerically positive definite).
// Fused forward substitution: for the k right-hand sides rhs (n values each, column-major), z
// receives L⁻¹·rhs (not yet divided by D) in the same sweep (k = 0: none; z may equal rhs).
template <int W>
bool FactorBand(const double* g, double a, const double* omega, double b, std::ptrdiff_t n,
                double* ldl, const double* rhs = nullptr, std::ptrdiff_t k = 0,
                double* z = nullptr) {
  constexpr int S = W + 1;
  double t[W > 0 ? W : 1];  // t[j - lo] = L(i, j)·D(j) (the unscaled row)
  double inv[S] = {};       // inv[j % S] = 1/D(j) for the last W + 1 rows
  const std::ptrdiff_t head = std::min<std::ptrdiff_t>(n, W);
  for (std::ptrdiff_t i = 0; i < head; ++i) {
    const std::ptrdiff_t lo = std::max<std::ptrdiff_t>(0, i - W);
    double* row = ldl + i * S;
    const double* grow = g + i * S;
    const double* orow = omega + i * S;
    for (std::ptrdiff_t j = lo; j < i; ++j) {
      const double* jrow = ldl + j * S;
      double s = a * grow[i - j] + b * orow[i - j];
      for (std::ptrdiff_t k = lo; k < j; ++k) s -= t[k - lo] * jrow[j - k];
      t[j - lo] = s;
      row[i - j] = s * inv[j % S];
    }
    double dii = a * grow[0] + b * orow[0];
    for (std::ptrdiff_t k = lo; k < i; ++k) dii -= t[k - lo] * row[i - k];
    if (!(dii > 0.0)) return false;
    row[0] = dii;
    inv[i % S] = 1.0 / dii;
    for (std::ptrdiff_t c = 0; c < k; ++c) {
      double* zc = z + c * n;
      double sz = rhs[c * n + i];
      for (std::ptrdiff_t d = 1; d <= i - lo; ++d) sz -= row[d] * zc[i - d];
      zc[i] = sz;
    }
  }
  if (n <= W) return true;
  // Full rows (i ≥ W): the same recurrence with compile-time bounds (unrolled); rinv[e] =
  // 1/D(i−W+e) is shifted by one row per step.
  double rinv[W > 0 ? W : 1];
  for (int e = 0; e < W; ++e) rinv[e] = inv[e];
  for (std::ptrdiff_t i = W; i < n; ++i) {
    double* row = ldl + i * S;
    const double* grow = g + i * S;
    const double* orow = omega + i * S;
    const double* base = ldl + (i - W) * S;  // row j = i − W + e is base + e·S
    for (int e = 0; e < W; ++e) {
      double s = a * grow[W - e] + b * orow[W - e];
      for (int f = 0; f < e; ++f) s -= t[f] * base[e * S + (e - f)];
      t[e] = s;
      row[W - e] = s * rinv[e];
    }
    double dii = a * grow[0] + b * orow[0];
    for (int f = 0; f < W; ++f) dii -= t[f] * row[W - f];
    if (!(dii > 0.0)) return false;
    row[0] = dii;
    for (std::ptrdiff_t c = 0; c < k; ++c) {
      double* zc = z + c * n + i;
      double sz = rhs[c * n + i];
      for (int d = W; d >= 1; --d) sz -= row[d] * zc[-d];
      *zc = sz;
    }
    for (int e = 0; e + 1 < W; ++e) rinv[e] = rinv[e + 1];
    if constexpr (W > 0) rinv[W - 1] = 1.0 / dii;
  }
  return true;
}

// Orthogonal factorisation of H = a·R + Σᵢ vᵢvᵢᵀ without forming H, for when the sum of the
// rank-one terms is so much larger than a·R that forming H would round a·R away.
// R = L_R D_R L_Rᵀ is given as its LDLᵀ factor (lower band as above, half-bandwidth < W); the
// rows vᵢ = √(b/wᵢ)·(row i of Q) come from q: q[j·(W+1) + k] = Q(j + k, j), k = 0…W, for the
// n columns j, over N = n + W rows i. The stacked matrix [√a (L_R D_R^½)ᵀ; vᵢᵀ] is reduced to
// a triangle U by plane rotations in the order of the rows' leading columns (as in banded
// least-squares accumulation), so U never has more than W super-diagonals and every row costs
// O(W²). The rotations are square-root free (Gentleman 1973): U is kept as D^½·Ū with Ū unit
// upper triangular, every row as a weight δ times a vector, and one rotation costs one
// division (no square root) on the dependency chain. D and Ūᵀ are exactly the LDLᵀ factor of H,
// written in the FactorBand format.
template <int W>
void FactorBandOrthogonal(const double* ldl_r, double a, const double* q, double b, const double* w,
                          std::ptrdiff_t n, double* ldl) {
  constexpr int S = W + 1;
  // The active rows j … j+W of the triangle: ubar[e][f] = Ū(j+e, j+e+f), dd[e] = D(j+e)
  // (0 while the row is still empty); shifted by one row per column.
  double ubar[S][S] = {};
  double dd[S] = {};
  // Merges the row delta·v (columns j … j+W, zero beyond n − 1) into the active rows.
  auto merge = [&](double delta, double* v) {
    for (int e = 0; e < S; ++e) {
      const double x = v[e];
      if (x == 0.0) continue;
      double* ur = ubar[e];
      if (dd[e] == 0.0) {  // an empty row takes the rest of v
        dd[e] = delta * x * x;
        const double ix = 1.0 / x;
        ur[0] = 1.0;
        for (int f = 1; f < S - e; ++f) ur[f] = v[e + f] * ix;
        return;
      }
      const double dnew = dd[e] + delta * x * x;
      const double idn = 1.0 / dnew;
      const double cbar = dd[e] * idn, sbar = delta * x * idn;
      for (int f = 1; f < S - e; ++f) {
        const double vf = v[e + f];
        v[e + f] = vf - x * ur[f];
        ur[f] = cbar * ur[f] + sbar * vf;
      }
      dd[e] = dnew;
      delta *= cbar;
    }
  };
  // Merges row i of Q (weight b/wᵢ), whose columns lead … min(i, n − 1) are nonzero.
  auto merge_q = [&](std::ptrdiff_t i, std::ptrdiff_t lead) {
    double v[S] = {};
    const std::ptrdiff_t j1 = std::min<std::ptrdiff_t>(i, n - 1);
    for (std::ptrdiff_t j = lead; j <= j1; ++j) v[j - lead] = q[j * S + (i - j)];
    merge(b / w[i], v);
  };
  for (std::ptrdiff_t j = 0; j < n; ++j) {
    // Row j of √a (L_R D_R^½)ᵀ: weight a·D_R(j), vector (1, L_R(j+1, j), …).
    double v[S] = {};
    v[0] = 1.0;
    for (int e = 1; e < W && j + e < n; ++e) v[e] = ldl_r[(j + e) * S + e];
    merge(a * ldl_r[j * S], v);
    if (j == 0) {
      for (std::ptrdiff_t i = 0; i < W; ++i) merge_q(i, 0);
    }
    merge_q(j + W, j);
    // No later row has a leading column ≤ j: row j is final.
    ldl[j * S] = dd[0];
    for (int e = 1; e < S && j + e < n; ++e) ldl[(j + e) * S + e] = ubar[0][e];
    for (int e = 0; e < W; ++e) {
      for (int f = 0; f < S; ++f) ubar[e][f] = ubar[e + 1][f];
      dd[e] = dd[e + 1];
    }
    for (int f = 0; f < S; ++f) ubar[W][f] = 0.0;
    dd[W] = 0.0;
  }
}

// Forward substitution z = L⁻¹·rhs with the factor from FactorBand (or FactorBandOrthogonal),
// for k right-hand sides of n values each (column-major); z may equal rhs. The separate form
// of FactorBand's fused substitution, for factors obtained otherwise.
template <int W>
void ForwardBand(const double* ldl, std::ptrdiff_t n, const double* rhs, std::ptrdiff_t k,
                 double* z) {
  constexpr int S = W + 1;
  const std::ptrdiff_t head = std::min<std::ptrdiff_t>(W, n);
  for (std::ptrdiff_t c = 0; c < k; ++c) {
    const double* bc = rhs + c * n;
    double* zc = z + c * n;
    for (std::ptrdiff_t i = 0; i < head; ++i) {
      const double* row = ldl + i * S;
      double s = bc[i];
      for (std::ptrdiff_t d = i; d >= 1; --d) s -= row[d] * zc[i - d];
      zc[i] = s;
    }
    for (std::ptrdiff_t i = head; i < n; ++i) {
      const double* row = ldl + i * S;
      double s = bc[i];
      for (int d = W; d >= 1; --d) s -= row[d] * zc[i - d];
      zc[i] = s;
    }
  }
}

// The backward sweep of one evaluation, from row n−1 down to 0, fusing three things that all
// need the column L(i+1…i+W, i):
//  * the band of Z = H⁻¹ (Hutchinson & de Hoog 1985, Erisman & Tinney 1975): from H = LDLᵀ,
//    Z = D⁻¹L⁻¹ + (I − Lᵀ)Z, so for j ≥ i
//      Z(i, j) = δᵢⱼ/D(i) − Σ_{k=i+1}^{i+W} L(k, i) Z(k, j),
//    which for |i − j| ≤ W needs only band entries of rows below i; with it tr(Z·M1) and
//    tr(Z·M2) for symmetric banded M1, M2 (lower band storage as above), i.e.
//    Σᵢ Z(i,i)M(i,i) + 2 Σ_{d≥1} Z(i,i+d)M(i+d,i), written to *trace1, *trace2;
//  * the back substitution x = L⁻ᵀD⁻¹z for k right-hand sides (n values each, column-major): on
//    entry x holds z = L⁻¹b (from FactorBand or ForwardBand), on return H⁻¹b;
//  * row_done(i), called once rows i…n−1 of every x are final (for work that consumes the
//    solution while it is still in cache).
// zband: workspace of (W+1)² doubles (a ring buffer of Z rows).
template <int W, typename RowDone>
void BackwardSweep(const double* ldl, const double* m1, const double* m2, std::ptrdiff_t n,
                   double* zband, double* x, std::ptrdiff_t k, RowDone&& row_done, double* trace1,
                   double* trace2) {
  constexpr int S = W + 1;
  double t1 = 0.0, t2 = 0.0;
  // The last W rows (fewer than W rows below them): general bounds, ring buffer of rows.
  const std::ptrdiff_t tail_end = std::max<std::ptrdiff_t>(0, n - W);
  for (std::ptrdiff_t i = n - 1; i >= tail_end; --i) {
    const std::ptrdiff_t kmax = std::min<std::ptrdiff_t>(W, n - 1 - i);  // rows i+1 … i+kmax
    auto zrow = [&](std::ptrdiff_t r) { return zband + (r % S) * S; };
    double* zi = zrow(i);
    double lcol[W > 0 ? W : 1];  // lcol[k-1] = L(i+k, i)
    for (std::ptrdiff_t q = 1; q <= kmax; ++q) lcol[q - 1] = ldl[(i + q) * S + q];
    double znew[S];
    for (std::ptrdiff_t d = kmax; d >= 1; --d) {
      // Z(i, i+d) = −Σ_q L(i+q, i) Z(i+q, i+d); Z(i+q, i+d) = Z(min, max) by symmetry.
      double s = 0.0;
      for (std::ptrdiff_t q = 1; q <= kmax; ++q) {
        const double z = q <= d ? zrow(i + q)[d - q] : zrow(i + d)[q - d];
        s -= lcol[q - 1] * z;
      }
      znew[d] = s;
    }
    // Row i's slot is row i+W+1's, no longer needed.
    for (std::ptrdiff_t d = 1; d <= kmax; ++d) zi[d] = znew[d];
    for (std::ptrdiff_t d = kmax + 1; d <= W; ++d) zi[d] = 0.0;
    const double dinv = 1.0 / ldl[i * S];
    double zii = dinv;
    for (std::ptrdiff_t q = 1; q <= kmax; ++q) zii -= lcol[q - 1] * zi[q];
    zi[0] = zii;
    double a1 = zii * m1[i * S], a2 = zii * m2[i * S];
    for (std::ptrdiff_t d = 1; d <= kmax; ++d) {
      a1 += 2.0 * zi[d] * m1[(i + d) * S + d];
      a2 += 2.0 * zi[d] * m2[(i + d) * S + d];
    }
    t1 += a1;
    t2 += a2;
    for (std::ptrdiff_t c = 0; c < k; ++c) {
      double* xc = x + c * n;
      double s = xc[i] * dinv;
      for (std::ptrdiff_t q = kmax; q >= 1; --q) s -= lcol[q - 1] * xc[i + q];
      xc[i] = s;
    }
    row_done(i);
  }
  if constexpr (W > 0) {
    if (n > W) {
      // Rows with W rows below: compile-time bounds; zz[q−1][d] = Z(i+q, i+q+d) is shifted
      // by one row per step.
      double zz[W][S];
      const std::ptrdiff_t i0 = n - 1 - W;
      for (int q = 1; q <= W; ++q) {
        for (int d = 0; d < S; ++d) zz[q - 1][d] = zband[((i0 + q) % S) * S + d];
      }
      for (std::ptrdiff_t i = i0; i >= 0; --i) {
        double lcol[W];
        for (int q = 1; q <= W; ++q) lcol[q - 1] = ldl[(i + q) * S + q];
        double zi[S];
        for (int d = W; d >= 1; --d) {
          double s = 0.0;
          for (int q = 1; q <= W; ++q) {
            const double z = q <= d ? zz[q - 1][d - q] : zz[d - 1][q - d];
            s -= lcol[q - 1] * z;
          }
          zi[d] = s;
        }
        const double dinv = 1.0 / ldl[i * S];
        double zii = dinv;
        for (int q = 1; q <= W; ++q) zii -= lcol[q - 1] * zi[q];
        zi[0] = zii;
        double a1 = zii * m1[i * S], a2 = zii * m2[i * S];
        for (int d = 1; d <= W; ++d) {
          a1 += 2.0 * zi[d] * m1[(i + d) * S + d];
          a2 += 2.0 * zi[d] * m2[(i + d) * S + d];
        }
        t1 += a1;
        t2 += a2;
        for (int q = W - 1; q >= 1; --q) {
          for (int d = 0; d < S; ++d) zz[q][d] = zz[q - 1][d];
        }
        for (int d = 0; d < S; ++d) zz[0][d] = zi[d];
        for (std::ptrdiff_t c = 0; c < k; ++c) {
          double* xc = x + c * n + i;
          // The older terms first, so that the dependency chain per row is one multiply-add.
          double s = xc[0] * dinv;
          for (int q = W; q >= 2; --q) s -= lcol[q - 1] * xc[q];
          s -= lcol[0] * xc[1];
          xc[0] = s;
        }
        row_done(i);
      }
    }
  }
  *trace1 = t1;
  *trace2 = t2;
}

}  // namespace kt::smoothing::internal
