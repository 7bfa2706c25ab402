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
template <int W>
bool FactorBand(const double* g, double a, const double* omega, double b, std::ptrdiff_t n,
                double* ldl) {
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
    for (int e = 0; e + 1 < W; ++e) rinv[e] = rinv[e + 1];
    if constexpr (W > 0) rinv[W - 1] = 1.0 / dii;
  }
  return true;
}

// Square-root (orthogonal) factorisation of H = a·R + Σᵢ vᵢvᵢᵀ without forming H, for when the
// sum of the rank-one terms is so much larger than a·R that forming H would round a·R away.
// R = L_R D_R L_Rᵀ is given as its LDLᵀ factor (lower band as above, half-bandwidth < W); the
// rows vᵢ = √(b/wᵢ)·(row i of Q) come from q: q[j·(W+1) + k] = Q(j + k, j), k = 0…W, for the
// n columns j, over N = n + W rows i. The stacked matrix [√a (L_R D_R^½)ᵀ; vᵢᵀ] is reduced by
// Givens rotations in the order of the rows' leading columns (as in banded least-squares
// accumulation), so the triangle U never has more than W super-diagonals and every row costs
// O(W²). The result is written as the LDLᵀ factor of H (the FactorBand format): D = diag(U)²,
// L(c+e, c) = U(c, c+e)/U(c, c). u: workspace of (W+1)² doubles (the W+1 active rows of U, a
// ring buffer).
template <int W>
void FactorBandOrthogonal(const double* ldl_r, double a, const double* q, double b, const double* w,
                          std::ptrdiff_t n, double* u, double* ldl) {
  constexpr int S = W + 1;
  std::fill(u, u + S * S, 0.0);
  double v[S];
  auto row = [&](std::ptrdiff_t c) { return u + (c % S) * S; };
  // Writes the final row c of U into the LDLᵀ factor and clears its slot.
  auto finish = [&](std::ptrdiff_t c) {
    double* ur = row(c);
    const double d = ur[0];
    ldl[c * S] = d * d;
    for (int e = 1; e <= W && c + e < n; ++e) ldl[(c + e) * S + e] = ur[e] / d;
    std::fill(ur, ur + S, 0.0);
  };
  // Merges the row v (columns lead … lead+W, clipped to n) into U.
  auto merge = [&](std::ptrdiff_t lead) {
    const std::ptrdiff_t end = std::min<std::ptrdiff_t>(lead + W, n - 1);
    for (std::ptrdiff_t c = lead; c <= end; ++c) {
      const double x = v[c - lead];
      if (x == 0.0) continue;
      double* ur = row(c);
      if (ur[0] == 0.0) {
        for (std::ptrdiff_t col = c; col <= end; ++col) ur[col - c] = v[col - lead];
        return;
      }
      const double r = std::sqrt(ur[0] * ur[0] + x * x);
      const double ir = 1.0 / r;
      const double cs = ur[0] * ir, sn = x * ir;
      ur[0] = r;
      v[c - lead] = 0.0;
      for (std::ptrdiff_t col = c + 1; col <= end; ++col) {
        const double uu = ur[col - c], vv = v[col - lead];
        ur[col - c] = cs * uu + sn * vv;
        v[col - lead] = cs * vv - sn * uu;
      }
    }
  };
  const double sa = std::sqrt(a);
  auto q_row = [&](std::ptrdiff_t i, std::ptrdiff_t lead) {
    std::fill(v, v + S, 0.0);
    const double f = std::sqrt(b / w[i]);
    const std::ptrdiff_t j1 = std::min<std::ptrdiff_t>(i, n - 1);
    for (std::ptrdiff_t j = lead; j <= j1; ++j) v[j - lead] = f * q[j * S + (i - j)];
    merge(lead);
  };
  auto step = [&](std::ptrdiff_t j, bool finish_previous) {
    if (finish_previous) finish(j - 1);  // no later row has a leading column ≤ j − 1
    // Row j of (L_R D_R^½)ᵀ: √D_R(j)·L_R(j+e, j).
    std::fill(v, v + S, 0.0);
    const double dj = std::sqrt(ldl_r[j * S]) * sa;
    v[0] = dj;
    for (int e = 1; e < W && j + e < n; ++e) v[e] = dj * ldl_r[(j + e) * S + e];
    merge(j);
    if (j == 0) {
      for (std::ptrdiff_t i = 0; i < W; ++i) q_row(i, 0);
    }
    q_row(j + W, j);
  };
  step(0, false);
  // Columns 1 … n−1−W, whose rows all lie inside the band: the same rotations with
  // compile-time bounds on the active rows uu[e] = row j+e of U (uu[e][f] = U(j+e, j+e+f)),
  // shifted by one row per column.
  const std::ptrdiff_t j_end = n - 1 - W;
  if (j_end >= 1) {
    finish(0);
    double uu[S][S];
    for (int e = 0; e < S; ++e) std::copy(row(1 + e), row(1 + e) + S, uu[e]);
    // Rotates the row vv (columns j … j+W) into uu.
    auto merge_full = [&](double* vv) {
      for (int e = 0; e < S; ++e) {
        const double x = vv[e];
        if (x == 0.0) continue;
        double* ur = uu[e];
        if (ur[0] == 0.0) {
          for (int f = 0; f < S - e; ++f) ur[f] = vv[e + f];
          return;
        }
        const double r = std::sqrt(ur[0] * ur[0] + x * x);
        const double ir = 1.0 / r;
        const double cs = ur[0] * ir, sn = x * ir;
        ur[0] = r;
        for (int f = 1; f < S - e; ++f) {
          const double a0 = ur[f], b0 = vv[e + f];
          ur[f] = cs * a0 + sn * b0;
          vv[e + f] = cs * b0 - sn * a0;
        }
      }
    };
    for (std::ptrdiff_t j = 1; j <= j_end; ++j) {
      double vr[S];
      const double dj = std::sqrt(ldl_r[j * S]) * sa;
      vr[0] = dj;
      for (int e = 1; e < W; ++e) vr[e] = dj * ldl_r[(j + e) * S + e];
      vr[W] = 0.0;
      merge_full(vr);
      const std::ptrdiff_t i = j + W;
      const double f = std::sqrt(b / w[i]);
      double vq[S];
      for (int e = 0; e < S; ++e) vq[e] = f * q[(j + e) * S + (W - e)];
      merge_full(vq);
      // Row j is final.
      const double d = uu[0][0];
      ldl[j * S] = d * d;
      const double id = 1.0 / d;
      for (int e = 1; e < S; ++e) ldl[(j + e) * S + e] = uu[0][e] * id;
      for (int e = 0; e < W; ++e) std::copy(uu[e + 1], uu[e + 1] + S, uu[e]);
      std::fill(uu[W], uu[W] + S, 0.0);
    }
    for (int e = 0; e < S; ++e) std::copy(uu[e], uu[e] + S, row(j_end + 1 + e));
    for (std::ptrdiff_t j = j_end + 1; j < n; ++j) step(j, j != j_end + 1);
  } else {
    for (std::ptrdiff_t j = 1; j < n; ++j) step(j, true);
  }
  finish(n - 1);
}

// Solves H x = b in place (b → x) for one right-hand side, with the factor from FactorBand.
template <int W>
void SolveBand(const double* ldl, std::ptrdiff_t n, double* x) {
  constexpr int S = W + 1;
  const std::ptrdiff_t head = std::min<std::ptrdiff_t>(W, n);
  for (std::ptrdiff_t i = 0; i < head; ++i) {
    const double* row = ldl + i * S;
    double s = x[i];
    for (std::ptrdiff_t d = i; d >= 1; --d) s -= row[d] * x[i - d];
    x[i] = s;
  }
  for (std::ptrdiff_t i = head; i < n; ++i) {
    const double* row = ldl + i * S;
    // The older terms first, so that the dependency chain per row is one multiply-add.
    double s = x[i];
    for (int d = W; d >= 2; --d) s -= row[d] * x[i - d];
    if constexpr (W >= 1) s -= row[1] * x[i - 1];
    x[i] = s;
  }
  for (std::ptrdiff_t i = 0; i < n; ++i) x[i] /= ldl[i * S];
  const std::ptrdiff_t full_end = n - 1 - W;  // rows i ≤ full_end have W rows below
  for (std::ptrdiff_t i = n - 1; i > full_end && i >= 0; --i) {
    double s = x[i];
    for (std::ptrdiff_t d = n - 1 - i; d >= 1; --d) s -= ldl[(i + d) * S + d] * x[i + d];
    x[i] = s;
  }
  for (std::ptrdiff_t i = full_end; i >= 0; --i) {
    double s = x[i];
    for (int d = W; d >= 2; --d) s -= ldl[(i + d) * S + d] * x[i + d];
    if constexpr (W >= 1) s -= ldl[(i + 1) * S + 1] * x[i + 1];
    x[i] = s;
  }
}

// The band of Z = H⁻¹ (Hutchinson & de Hoog 1985, Erisman & Tinney 1975): from H = LDLᵀ,
// Z = D⁻¹L⁻¹ + (I − Lᵀ)Z, so for j ≥ i
//   Z(i, j) = δᵢⱼ/D(i) − Σ_{k=i+1}^{i+W} L(k, i) Z(k, j),
// which for |i − j| ≤ W needs only band entries of rows below i. Evaluated from i = n−1 down.
// zband (workspace of (W+1)² doubles, a ring buffer of rows) holds Z(i, i+d) of the last W+1
// rows. Computes tr(Z·M1) and tr(Z·M2) for symmetric
// banded M1, M2 (lower band storage as above), i.e. Σᵢ Z(i,i)M(i,i) + 2 Σ_{d≥1} Z(i,i+d)
// M(i+d,i).
template <int W>
void InverseBandTraces(const double* ldl, const double* m1, const double* m2, std::ptrdiff_t n,
                       double* zband, double* trace1, double* trace2) {
  constexpr int S = W + 1;
  double t1 = 0.0, t2 = 0.0;
  // The last W rows (fewer than W rows below them): general bounds, ring buffer of rows.
  const std::ptrdiff_t tail_end = std::max<std::ptrdiff_t>(0, n - W);
  for (std::ptrdiff_t i = n - 1; i >= tail_end; --i) {
    const std::ptrdiff_t kmax = std::min<std::ptrdiff_t>(W, n - 1 - i);  // rows i+1 … i+kmax
    auto zrow = [&](std::ptrdiff_t r) { return zband + (r % S) * S; };
    double* zi = zrow(i);
    double lcol[W > 0 ? W : 1];  // lcol[k-1] = L(i+k, i)
    for (std::ptrdiff_t k = 1; k <= kmax; ++k) lcol[k - 1] = ldl[(i + k) * S + k];
    double znew[S];
    for (std::ptrdiff_t d = kmax; d >= 1; --d) {
      // Z(i, i+d) = −Σ_k L(i+k, i) Z(i+k, i+d); Z(i+k, i+d) = Z(min, max) by symmetry.
      double s = 0.0;
      for (std::ptrdiff_t k = 1; k <= kmax; ++k) {
        const double z = k <= d ? zrow(i + k)[d - k] : zrow(i + d)[k - d];
        s -= lcol[k - 1] * z;
      }
      znew[d] = s;
    }
    // Row i's slot is row i+W+1's, no longer needed.
    for (std::ptrdiff_t d = 1; d <= kmax; ++d) zi[d] = znew[d];
    for (std::ptrdiff_t d = kmax + 1; d <= W; ++d) zi[d] = 0.0;
    double zii = 1.0 / ldl[i * S];
    for (std::ptrdiff_t k = 1; k <= kmax; ++k) zii -= lcol[k - 1] * zi[k];
    zi[0] = zii;
    double a1 = zii * m1[i * S], a2 = zii * m2[i * S];
    for (std::ptrdiff_t d = 1; d <= kmax; ++d) {
      a1 += 2.0 * zi[d] * m1[(i + d) * S + d];
      a2 += 2.0 * zi[d] * m2[(i + d) * S + d];
    }
    t1 += a1;
    t2 += a2;
  }
  if constexpr (W > 0) {
    if (n > W) {
      // Rows with W rows below: compile-time bounds; zz[k−1][d] = Z(i+k, i+k+d) is shifted
      // by one row per step.
      double zz[W][S];
      const std::ptrdiff_t i0 = n - 1 - W;
      for (int k = 1; k <= W; ++k) {
        for (int d = 0; d < S; ++d) zz[k - 1][d] = zband[((i0 + k) % S) * S + d];
      }
      for (std::ptrdiff_t i = i0; i >= 0; --i) {
        double lcol[W];
        for (int k = 1; k <= W; ++k) lcol[k - 1] = ldl[(i + k) * S + k];
        double zi[S];
        for (int d = W; d >= 1; --d) {
          double s = 0.0;
          for (int k = 1; k <= W; ++k) {
            const double z = k <= d ? zz[k - 1][d - k] : zz[d - 1][k - d];
            s -= lcol[k - 1] * z;
          }
          zi[d] = s;
        }
        double zii = 1.0 / ldl[i * S];
        for (int k = 1; k <= W; ++k) zii -= lcol[k - 1] * zi[k];
        zi[0] = zii;
        double a1 = zii * m1[i * S], a2 = zii * m2[i * S];
        for (int d = 1; d <= W; ++d) {
          a1 += 2.0 * zi[d] * m1[(i + d) * S + d];
          a2 += 2.0 * zi[d] * m2[(i + d) * S + d];
        }
        t1 += a1;
        t2 += a2;
        for (int k = W - 1; k >= 1; --k) {
          for (int d = 0; d < S; ++d) zz[k][d] = zz[k - 1][d];
        }
        for (int d = 0; d < S; ++d) zz[0][d] = zi[d];
      }
    }
  }
  *trace1 = t1;
  *trace2 = t2;
}

}  // namespace kt::smoothing::internal
