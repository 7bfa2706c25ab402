// GCV smoothing splines of half-order m in the generalised Reinsch form (see
// smoothing_spline.h).
//
// Numerical outline.
//  * Times are mapped to u = (t − t₁)/T (T = mean interval) so that the knot spacing is ≈ 1,
//    and the weights are divided by their mean. In u the penalty becomes
//    p_u = p · T^(1−2m) / w̄, and every quantity below is independent of the time unit.
//  * The weighted least-squares polynomial of degree m−1 (the null space of the penalty) is
//    removed from the data first (normal equations in x ∈ [−1, 1] with one refinement step).
//    The smoother reproduces that polynomial exactly, so s = polynomial + fit of the residual
//    data, and the residual data have no component in the directions that large p leaves to
//    rounding.
//  * SplineSystem (below) holds Q, R, QᵀW⁻¹Q (all banded, built once in O(N·m²) with no
//    per-p quadrature) and evaluates one p in two sweeps over the band (kernels templated on
//    the bandwidth m): the factorisation with the forward substitution of the K right-hand
//    sides fused in, then one backward sweep for the band-of-inverse traces, the back
//    substitution and the residuals.
//  * The spline for evaluation is the natural spline through the fitted values in the order-2m
//    B-spline basis on the knots (end knots repeated 2m times), NaturalInterpolant.
#include "kinetrace/smoothing/smoothing_spline.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdlib>
#include <limits>
#include <memory>
#include <new>
#include <numbers>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "kinetrace/core/error.h"
#include "spline_banded.h"

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace kt::smoothing {
namespace {

using Index = std::ptrdiff_t;
constexpr int kMaxM = 5;
constexpr int kMaxEvaluations = 60;

// Large scratch blocks kept per thread between fits: a fit at large N is otherwise dominated
// by first-touch page faults of its fresh O(N) buffers (glibc returns large blocks to the
// system when they are freed). Freed blocks are kept, up to kPoolCap bytes per thread, and
// handed out again to later requests that fit in them. Blocks are aligned to 2 MiB and, on
// Linux, marked for transparent huge pages (one fault per 2 MiB on first touch).
class BlockPool {
 public:
  static constexpr std::size_t kPoolCap = std::size_t{96} << 20;
  static constexpr std::size_t kHuge = std::size_t{1} << 21;

  BlockPool() { Alive() = true; }
  ~BlockPool() {
    Alive() = false;
    for (const Block& b : free_) std::free(b.p);
  }
  // Whether this thread's pool exists (false again during thread exit after its destruction,
  // when a block must go straight back to the allocator).
  static bool& Alive() {
    thread_local bool alive = false;
    return alive;
  }
  // A block of at least `bytes` bytes; *capacity receives its size.
  void* Get(std::size_t bytes, std::size_t* capacity) {
    std::size_t best = free_.size();
    for (std::size_t i = 0; i < free_.size(); ++i) {
      if (free_[i].bytes >= bytes && (best == free_.size() || free_[i].bytes < free_[best].bytes)) {
        best = i;
      }
    }
    if (best < free_.size()) {
      const Block b = free_[best];
      free_.erase(free_.begin() + static_cast<std::ptrdiff_t>(best));
      pooled_ -= b.bytes;
      *capacity = b.bytes;
      return b.p;
    }
    const std::size_t align = bytes >= kHuge ? kHuge : 64;
    const std::size_t rounded = (std::max<std::size_t>(bytes, 1) + align - 1) / align * align;
    void* p = std::aligned_alloc(align, rounded);
    if (p == nullptr) throw std::bad_alloc();
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    if (align == kHuge) madvise(p, rounded, MADV_HUGEPAGE);  // a hint: failure is harmless
#endif
    *capacity = rounded;
    return p;
  }
  // Returns a block from Get: kept while the pool stays within kPoolCap, else freed (the
  // smallest blocks are evicted first to make room for a larger one).
  void Put(void* p, std::size_t bytes) {
    if (bytes > kPoolCap) {
      std::free(p);
      return;
    }
    std::sort(free_.begin(), free_.end(), [](const Block& a, const Block& b) {
      return a.bytes > b.bytes;  // largest first, evict from the back
    });
    while (pooled_ + bytes > kPoolCap && !free_.empty()) {
      pooled_ -= free_.back().bytes;
      std::free(free_.back().p);
      free_.pop_back();
    }
    free_.push_back({p, bytes});
    pooled_ += bytes;
  }
  static BlockPool& ForThisThread() {
    thread_local BlockPool pool;
    return pool;
  }

 private:
  struct Block {
    void* p;
    std::size_t bytes;
  };
  std::vector<Block> free_;
  std::size_t pooled_ = 0;
};

// An uninitialised array of n trivially copyable T from the thread's BlockPool (no
// value-initialisation pass: every user writes before reading). Successive buffers start at
// different offsets (multiples of 64 bytes) from their 2 MiB-aligned blocks: arrays that are
// walked in step at the same alignment would otherwise map to the same cache sets.
template <typename T>
class RawBuffer {
  static_assert(std::is_trivially_copyable_v<T>);

 public:
  RawBuffer() = default;
  explicit RawBuffer(std::size_t n) { Reset(n); }
  RawBuffer(const RawBuffer&) = delete;
  RawBuffer& operator=(const RawBuffer&) = delete;
  ~RawBuffer() { Release(); }
  void Reset(std::size_t n) {
    Release();
    thread_local unsigned sequence = 0;
    const std::size_t offset = 64 * (1 + 9 * (sequence++ % 13));  // < kSlack bytes
    block_ = BlockPool::ForThisThread().Get(n * sizeof(T) + kSlack, &bytes_);
    p_ = reinterpret_cast<T*>(static_cast<char*>(block_) + offset);
    n_ = n;
  }
  T* data() { return p_; }
  const T* data() const { return p_; }
  T& operator[](std::size_t i) { return p_[i]; }
  const T& operator[](std::size_t i) const { return p_[i]; }
  std::size_t size() const { return n_; }
  bool empty() const { return n_ == 0; }

 private:
  static constexpr std::size_t kSlack = 8192;
  static_assert(alignof(T) <= 64);
  void Release() {
    if (block_ != nullptr) BlockPool::ForThisThread().Put(block_, bytes_);
    block_ = nullptr;
    p_ = nullptr;
    n_ = 0;
  }
  void* block_ = nullptr;
  T* p_ = nullptr;
  std::size_t n_ = 0, bytes_ = 0;
};

// An uninitialised block of n doubles from the thread's BlockPool, owned by a shared pointer
// that returns it to the pool of the thread that releases it last (to the allocator when that
// thread's pool is gone). Used for a fit's result, so that repeated fits reuse their memory.
std::shared_ptr<double> PooledShared(std::size_t n) {
  std::size_t bytes = 0;
  void* block = BlockPool::ForThisThread().Get(n * sizeof(double), &bytes);
  return std::shared_ptr<double>(static_cast<double*>(block), [bytes](double* p) {
    if (BlockPool::Alive()) {
      BlockPool::ForThisThread().Put(p, bytes);
    } else {
      std::free(p);
    }
  });
}

// Gauss–Legendre rule with q points on [0, 1] (Newton iteration on P_q).
void GaussLegendre01(int q, double* x, double* w) {
  for (int i = 0; i < q; ++i) {
    double z = std::cos(std::numbers::pi * (i + 0.75) / (q + 0.5));
    double dp = 1.0;
    for (int it = 0; it < 100; ++it) {
      double p0 = 1.0, p1 = z;
      for (int j = 2; j <= q; ++j) {
        const double p2 = ((2.0 * j - 1.0) * z * p1 - (j - 1.0) * p0) / j;
        p0 = p1;
        p1 = p2;
      }
      if (q == 1) p0 = 1.0;
      // P_q = p1, P_{q−1} = p0; P_q'(z) = q (z P_q − P_{q−1}) / (z² − 1).
      dp = q * (z * p1 - p0) / (z * z - 1.0);
      const double dz = p1 / dp;
      z -= dz;
      if (std::abs(dz) < 1e-16) break;
    }
    x[i] = 0.5 * (1.0 - z);
    w[i] = 1.0 / ((1.0 - z * z) * dp * dp);  // = ½ · 2/((1−z²)P'²)
  }
}

// The knots around piece i, continued by unit steps beyond the ends: loc[q] = u_{i−M+1+q},
// q = 0…2M−1 (piece i is [loc[M−1], loc[M]]), and the reciprocal knot differences
// rec[d][q] = 1/(loc[M+q] − loc[M+q−d]), d = 1…M−1, q < d: every denominator of the B-spline
// recurrences on that piece (BSPLVB and de Boor's differencing), one division each.
template <int M>
void PieceKnots(const double* u, Index n, const double* rdiff, Index i, double* loc,
                double (*rec)[M > 1 ? M : 2]) {
  if (i - M + 1 >= 0 && i + M < n) {
    for (int q = 0; q < 2 * M; ++q) loc[q] = u[i - M + 1 + q];
  } else {
    for (int q = 0; q < 2 * M; ++q) {
      const Index k = i - M + 1 + q;
      loc[q] = k < 0 ? u[0] + static_cast<double>(k)
                     : (k >= n ? u[n - 1] + static_cast<double>(k - n + 1) : u[k]);
    }
  }
  for (int d = 1; d < M; ++d) {
    for (int q = 0; q < d; ++q) rec[d][q] = rdiff[(i + 1 + q) * M + (d - 1)];
  }
}

// rdiff[i·M + d − 1] = 1/(u_i − u_{i−d}), d = 1…M, i = 0…N+M−1, with the knots continued by
// unit steps beyond both ends: every knot-difference reciprocal the recurrences need, N·M
// divisions in all.
void ReciprocalDifferences(const double* u, Index n, int m, double* rdiff) {
  auto knot = [&](Index k) {
    return k < 0 ? u[0] + static_cast<double>(k)
                 : (k >= n ? u[n - 1] + static_cast<double>(k - n + 1) : u[k]);
  };
  for (Index i = 0; i < n + m; ++i) {
    double* r = rdiff + i * m;
    if (i >= m && i < n) {
      for (int d = 1; d <= m; ++d) r[d - 1] = 1.0 / (u[i] - u[i - d]);
    } else {
      for (int d = 1; d <= m; ++d) r[d - 1] = 1.0 / (knot(i) - knot(i - d));
    }
  }
}

// Values at x (in piece [loc[M−1], loc[M]]) of the order-r B-splines nonzero there:
// out[a] = B_{l−r+1+a}(x), de Boor's BSPLVB recurrence with the reciprocals of PieceKnots.
template <int M>
void PieceBasis(const double* loc, const double (*rec)[M > 1 ? M : 2], int r, double x,
                double* out) {
  out[0] = 1.0;
  for (int j = 1; j < r; ++j) {
    double saved = 0.0;
    for (int q = 0; q < j; ++q) {
      const double term = out[q] * rec[j][q];
      out[q] = saved + (loc[M + q] - x) * term;
      saved = (x - loc[M - j + q]) * term;
    }
    out[j] = saved;
  }
}

// R = ∫MMᵀ (lower band, stride M + 1, N − M rows) by Gauss–Legendre with M points per knot
// interval (exact for the degree 2M−2 integrand). norm[j] = M/(u_{j+M} − uⱼ).
template <int M>
void AssembleGram(const double* u, Index n, const double* rdiff, const double* norm, double* r) {
  constexpr int S = M + 1;
  const Index nq = n - M;
  double gx[kMaxM], gw[kMaxM];
  GaussLegendre01(M, gx, gw);
  std::fill(r, r + nq * S, 0.0);
  for (Index i = 0; i + 1 < n; ++i) {
    double loc[2 * M];
    double rec[M > 1 ? M : 2][M > 1 ? M : 2];
    PieceKnots<M>(u, n, rdiff, i, loc, rec);
    double nv[M];
    for (int a = 0; a < M; ++a) {
      const Index j = i - M + 1 + a;
      nv[a] = (j >= 0 && j < nq) ? norm[j] : 0.0;
    }
    const double h = loc[M] - loc[M - 1];
    for (int g = 0; g < M; ++g) {
      double v[M];
      PieceBasis<M>(loc, rec, M, loc[M - 1] + h * gx[g], v);
      for (int a = 0; a < M; ++a) v[a] *= nv[a];
      const double wq = gw[g] * h;
      for (int a = 0; a < M; ++a) {
        if (nv[a] == 0.0) continue;
        const Index ja = i - M + 1 + a;
        const double wa = wq * v[a];
        for (int b = 0; b <= a; ++b) r[ja * S + (a - b)] += wa * v[b];
      }
    }
  }
}

// Everything about one fitting problem that does not depend on p, and the per-p evaluation, in
// the generalised Reinsch form (Hutchinson & de Hoog 1985), derived as follows. For a natural
// spline s of degree 2m−1 on the knots u₀…u_{N−1}, s⁽ᵐ⁾ is a spline of order m that vanishes
// outside [u₀, u_{N−1}], hence s⁽ᵐ⁾ = Σⱼ γⱼ Mⱼ over the N−m order-m B-splines Mⱼ on the knots
// uⱼ…u_{j+m}, normalised to ∫Mⱼ = 1. Peano's theorem for divided differences gives
// ∫Mⱼ f⁽ᵐ⁾ = m!·f[uⱼ,…,u_{j+m}] =: (Qᵀf)ⱼ, so Qᵀs = Rγ with R = ∫MMᵀ (banded, half-bandwidth
// m−1) and the penalty ∫(s⁽ᵐ⁾)² = γᵀRγ = sᵀQR⁻¹Qᵀs. Minimising Σwᵢ(yᵢ−sᵢ)² + p·sᵀQR⁻¹Qᵀs over
// the values s gives W(y − s) = pQγ, and then Qᵀs = Rγ becomes
//   (R + p QᵀW⁻¹Q) γ = Qᵀy,   s = y − p W⁻¹Qγ,
// an SPD system of size N−m and half-bandwidth m whose matrices are formed from the data
// abscissae directly (no squaring of a collocation matrix). The residual-dof trace is
//   tr(I − A) = p tr(W⁻¹Q H⁻¹ Qᵀ) = p tr(H⁻¹ · QᵀW⁻¹Q),
// from the band of H⁻¹ only. H is factorised as αR + βQᵀW⁻¹Q with β/α = p and
// α + β·c = 1 (c = tr(QᵀW⁻¹Q)/tr(R)), which keeps its entries O(1) for every p.
class SplineSystem {
 public:
  // u: normalised strictly increasing knots; w: weights (mean 1); y: deflated data (N×K).
  // w: N weights; y: N×K column-major; both must outlive the object.
  // uniform: the knots are exactly uᵢ = i (then Q, R and the B-spline normalisation are the same
  // for every column and are filled from one set of constants, see SetupUniform).
  SplineSystem(int m, const Eigen::Map<const Eigen::VectorXd>& u, const double* w, const double* y,
               Index k, bool uniform)
      : m_(m),
        st_(m + 1),
        n_(u.size()),
        nq_(u.size() - m),
        w_(w, u.size()),
        y_(y, u.size(), k),
        fit_store_(static_cast<std::size_t>(u.size() * k)),
        fit_(fit_store_.data(), u.size(), k) {
    if (!uniform) rdiff_.Reset((n_ + m) * m);
    q_.Reset(nq_ * st_);
    norm_.Reset(nq_);
    r_.Reset(nq_ * st_);
    winv_.Reset(n_);
    qwq_.Reset(nq_ * st_);
    ldl_.Reset(nq_ * st_);
    zband_.resize(st_ * st_);
    gamma_.Reset(nq_ * k);
    gamma_fit_.Reset(nq_ * k);
    qty_.Reset(nq_ * k);
    switch (m) {
      case 1:
        uniform ? SetupUniform<1>(w, y, k) : Setup<1>(u.data(), w, y, k);
        break;
      case 2:
        uniform ? SetupUniform<2>(w, y, k) : Setup<2>(u.data(), w, y, k);
        break;
      case 3:
        uniform ? SetupUniform<3>(w, y, k) : Setup<3>(u.data(), w, y, k);
        break;
      case 4:
        uniform ? SetupUniform<4>(w, y, k) : Setup<4>(u.data(), w, y, k);
        break;
      default:
        uniform ? SetupUniform<5>(w, y, k) : Setup<5>(u.data(), w, y, k);
        break;
    }
  }

  struct Result {
    bool ok = false;
    double rss = 0.0;      // Σ_sets Σᵢ wᵢ rᵢ²
    double trace_a = 0.0;  // tr(A)
    double dof = 0.0;      // tr(I − A), computed directly (no cancellation)
  };

  // Solves for the given p (in u-units); fit() then holds the fitted values (deflated data).
  // The fitted values are stored (fit()) only when store_fit is true.
  Result Evaluate(double p, bool store_fit) {
    switch (m_) {
      case 1:
        return EvaluateT<1>(p, store_fit);
      case 2:
        return EvaluateT<2>(p, store_fit);
      case 3:
        return EvaluateT<3>(p, store_fit);
      case 4:
        return EvaluateT<4>(p, store_fit);
      default:
        return EvaluateT<5>(p, store_fit);
    }
  }

  // The natural scale of p in u-units: tr(R)/tr(QᵀW⁻¹Q).
  double PScale() const { return 1.0 / c_; }

  const Eigen::Map<Eigen::MatrixXd>& fit() const { return fit_; }
  // γ of the stored fit (s⁽ᵐ⁾ = Σⱼ γⱼ Mⱼ), (N − m) per set, column-major.
  const double* gamma() const { return gamma_fit_.data(); }
  // m/(u_{j+m} − uⱼ), the normalisation of the order-m B-splines Mⱼ (N − m values).
  const double* norm() const { return norm_.data(); }
  // See ReciprocalDifferences; not formed (nullptr) for uniform knots.
  const double* rdiff() const { return rdiff_.data(); }

  // Replaces the fitted values by f·fit and returns the new weighted RSS (used for the
  // asymptotic 1/p law of the deviation from the polynomial).
  double ScaleFit(double f) {
    if (f == 0.0) {  // also when the evaluation failed before writing the fit
      fit_.setZero();
      std::fill(gamma_fit_.data(), gamma_fit_.data() + gamma_fit_.size(), 0.0);
    } else {
      fit_ *= f;
      for (std::size_t j = 0; j < gamma_fit_.size(); ++j) gamma_fit_[j] *= f;
    }
    double rss = 0.0;
    for (Index c = 0; c < fit_.cols(); ++c) {
      for (Index i = 0; i < n_; ++i) {
        const double e = y_(i, c) - fit_(i, c);
        rss += w_[i] * e * e;
      }
    }
    return rss;
  }

 private:
  // Above this p̃ = p·c the matrix is factorised by rotations instead of being formed.
  static constexpr double kFormedLimit = 1e6;

  // The p-independent matrices (fixed bandwidth M, one sweep over the columns where possible):
  // the reciprocal knot differences, Q, the B-spline normalisation, R, 1/w, QᵀW⁻¹Q, Qᵀy (per set)
  // and c = tr(QᵀW⁻¹Q)/tr(R).
  template <int M>
  void Setup(const double* u, const double* w, const double* y, Index k) {
    constexpr int S = M + 1;
    ReciprocalDifferences(u, n_, M, rdiff_.data());
    const double* rd = rdiff_.data();
    for (Index i = 0; i < n_; ++i) winv_[i] = 1.0 / w[i];
    double fact = 1.0;
    for (int i = 2; i <= M; ++i) fact *= i;
    double* q = q_.data();
    double* qwq = qwq_.data();
    double tq = 0.0;
    for (Index j = 0; j < nq_; ++j) {
      // Q(j+l, j) = M!/Π_{l'≠l}(u_{j+l} − u_{j+l'}), from the reciprocal differences.
      double* qj = q + j * S;
      for (int l = 0; l <= M; ++l) {
        double v = (M - l) % 2 == 0 ? fact : -fact;
        for (int e = 0; e < l; ++e) v *= rd[(j + l) * M + (l - e - 1)];
        for (int e = l + 1; e <= M; ++e) v *= rd[(j + e) * M + (e - l - 1)];
        qj[l] = v;
      }
      // Mⱼ = M/(u_{j+M} − uⱼ)·Bⱼ.
      norm_[j] = M * rd[(j + M) * M + (M - 1)];
      // QᵀW⁻¹Q: (j, j−d) = Σ_l Q(j+l, j) Q(j+l, j−d) / w_{j+l} (0 in the unused corner).
      for (int d = 0; d <= M; ++d) {
        double acc = 0.0;
        if (d <= j) {
          const double* qd = q + (j - d) * S + d;
          for (int l = 0; l + d <= M; ++l) acc += qj[l] * qd[l] * winv_[j + l];
        }
        qwq[j * S + d] = acc;
      }
      tq += qwq[j * S];
      for (Index c = 0; c < k; ++c) {
        const double* yc = y + c * n_ + j;
        double acc = 0.0;
        for (int l = 0; l <= M; ++l) acc += qj[l] * yc[l];
        qty_[c * nq_ + j] = acc;
      }
    }
    AssembleGram<M>(u, n_, rd, norm_.data(), r_.data());
    double tr = 0.0;
    for (Index j = 0; j < nq_; ++j) tr += r_[j * S];
    c_ = tq / tr;
  }

  // Setup for the knots uᵢ = i exactly. Every column of Q then has the entries of the general
  // formula on unit spacing, M!/Π_{l'≠l}(l − l') = (−1)^(M−l)·C(M, l); every Mⱼ has norm 1;
  // R is Toeplitz, R(j, j−d) = r_d for d ≤ j, with r_d taken from AssembleGram on a short run
  // of unit knots (so the values are those of the general path, to rounding); with unit
  // weights QᵀW⁻¹Q is Toeplitz too. One pass writes all bands.
  template <int M>
  void SetupUniform(const double* w, const double* y, Index k) {
    constexpr int S = M + 1;
    double qc[S];
    qc[0] = (M % 2 == 0) ? 1.0 : -1.0;
    for (int l = 1; l <= M; ++l) qc[l] = -qc[l - 1] * static_cast<double>(M - l + 1) / l;
    double rc[S];
    {
      constexpr Index ns = 3 * M + 2;
      double us[ns], rds[(ns + M) * M], ns_norm[ns - M], rs[(ns - M) * S];
      for (Index i = 0; i < ns; ++i) us[i] = static_cast<double>(i);
      for (Index j = 0; j < ns - M; ++j) ns_norm[j] = 1.0;
      ReciprocalDifferences(us, ns, M, rds);
      AssembleGram<M>(us, ns, rds, ns_norm, rs);
      for (int d = 0; d <= M; ++d) rc[d] = rs[M * S + d];
    }
    bool unit = true;
    for (Index i = 0; i < n_; ++i) {
      winv_[i] = 1.0 / w[i];
      unit = unit && w[i] == 1.0;
    }
    double qq[S];  // Σ_l qc[l]·qc[l+d], the unit-weight QᵀW⁻¹Q
    for (int d = 0; d <= M; ++d) {
      qq[d] = 0.0;
      for (int l = 0; l + d <= M; ++l) qq[d] += qc[l] * qc[l + d];
    }
    double* q = q_.data();
    double* qwq = qwq_.data();
    double* r = r_.data();
    const double* winv = winv_.data();
    double tq = 0.0;
    for (Index j = 0; j < nq_; ++j) {
      double* qj = q + j * S;
      double* qwj = qwq + j * S;
      double* rj = r + j * S;
      for (int l = 0; l <= M; ++l) qj[l] = qc[l];
      norm_[j] = 1.0;
      if (j >= M) {
        for (int d = 0; d <= M; ++d) rj[d] = d < M ? rc[d] : 0.0;
        if (unit) {
          for (int d = 0; d <= M; ++d) qwj[d] = qq[d];
        } else {
          for (int d = 0; d <= M; ++d) {
            double acc = 0.0;
            for (int l = 0; l + d <= M; ++l) acc += qc[l] * qc[l + d] * winv[j + l];
            qwj[d] = acc;
          }
        }
      } else {
        for (int d = 0; d <= M; ++d) {
          rj[d] = (d <= j && d < M) ? rc[d] : 0.0;
          double acc = 0.0;
          if (d <= j) {
            for (int l = 0; l + d <= M; ++l) acc += qc[l] * qc[l + d] * winv[j + l];
          }
          qwj[d] = acc;
        }
      }
      tq += qwj[0];
    }
    for (Index c = 0; c < k; ++c) {
      const double* yc = y + c * n_;
      double* qty = qty_.data() + c * nq_;
      for (Index j = 0; j < nq_; ++j) {
        double acc = 0.0;
        for (int l = 0; l <= M; ++l) acc += qc[l] * yc[j + l];
        qty[j] = acc;
      }
    }
    c_ = tq / (static_cast<double>(nq_) * rc[0]);
  }

  void FactorR() {
    ldl_r_.Reset(nq_ * st_);
    bool ok = true;
    switch (m_) {
      case 1:
        ok = internal::FactorBand<1>(r_.data(), 1.0, qwq_.data(), 0.0, nq_, ldl_r_.data());
        break;
      case 2:
        ok = internal::FactorBand<2>(r_.data(), 1.0, qwq_.data(), 0.0, nq_, ldl_r_.data());
        break;
      case 3:
        ok = internal::FactorBand<3>(r_.data(), 1.0, qwq_.data(), 0.0, nq_, ldl_r_.data());
        break;
      case 4:
        ok = internal::FactorBand<4>(r_.data(), 1.0, qwq_.data(), 0.0, nq_, ldl_r_.data());
        break;
      default:
        ok = internal::FactorBand<5>(r_.data(), 1.0, qwq_.data(), 0.0, nq_, ldl_r_.data());
        break;
    }
    // The Gram matrix of linearly independent B-splines is positive definite; failure means
    // knots so close that the rounding of their differences dominates.
    if (!ok) throw Error::Usage("smoothing spline: knots too close (Gram matrix not definite)");
  }

  template <int W>
  Result EvaluateT(double p, bool store_fit) {
    constexpr int S = W + 1;
    Result r;
    const double pt = p * c_;
    const double alpha = 1.0 / (1.0 + pt);
    const double beta = p / (1.0 + pt);
    const Index k = fit_.cols();
    double* g = gamma_.data();  // L⁻¹Qᵀy, then γ̃ = H̃⁻¹Qᵀy, per set
    // Two sweeps per p: factorisation with the forward substitution fused in, then one
    // backward sweep for the band of the inverse (traces), the back substitution and the
    // residuals.
    if (pt <= kFormedLimit) {
      if (!internal::FactorBand<W>(r_.data(), alpha, qwq_.data(), beta, nq_, ldl_.data(),
                                   qty_.data(), k, g)) {
        return r;
      }
    } else {
      if (ldl_r_.empty()) FactorR();
      internal::FactorBandOrthogonal<W>(ldl_r_.data(), alpha, q_.data(), beta, w_.data(), nq_,
                                        ldl_.data());
      internal::ForwardBand<W>(ldl_.data(), nq_, qty_.data(), k, g);
    }
    // e = βW⁻¹Qγ̃ (the residual), e_i = β/wᵢ Σ_q Q(i, i−q) γ̃_{i−q} (in increasing i − q),
    // without storing Qγ̃: row i + W is complete once γ̃ᵢ is known (rows below W at the end).
    // The fitted values y − e and γ = αγ̃ are written only when asked for.
    const double* q = q_.data();
    const double* winv = winv_.data();
    const double* w = w_.data();
    double rss = 0.0;
    auto residual_row = [&](Index i, Index c, Index q0, Index q1) {
      const double* gc = g + c * nq_;
      double acc = 0.0;
      for (Index l = q1; l >= q0; --l) acc += q[(i - l) * S + l] * gc[i - l];
      const double ei = beta * acc * winv[i];
      if (store_fit) fit_(i, c) = y_(i, c) - ei;
      rss += w[i] * ei * ei;
    };
    auto row_done = [&](Index j) {
      const Index i = j + W;  // Q(i, i−l) γ̃_{i−l}, l = 0…W, needs γ̃ⱼ … γ̃_{j+W}
      for (Index c = 0; c < k; ++c) {
        if (i < nq_) {
          const double* gc = g + c * nq_ + j;
          const double* qr = q + j * S + W;  // Q(i, j + e) = qr[e·(S − 1)]
          double acc = 0.0;
          for (int e = 0; e <= W; ++e) acc += qr[e * W] * gc[e];
          const double ei = beta * acc * winv[i];
          if (store_fit) fit_(i, c) = y_(i, c) - ei;
          rss += w[i] * ei * ei;
        } else {
          residual_row(i, c, i - nq_ + 1, W);
        }
      }
    };
    double tq = 0.0, tr = 0.0;
    internal::BackwardSweep<W>(ldl_.data(), qwq_.data(), r_.data(), nq_, zband_.data(), g, k,
                               row_done, &tq, &tr);
    for (Index c = 0; c < k; ++c) {
      for (Index i = 0; i < W; ++i) residual_row(i, c, 0, std::min<Index>(i, W));
    }
    if (store_fit) {
      for (Index j = 0; j < nq_ * k; ++j) gamma_fit_[j] = alpha * g[j];
    }
    r.rss = rss;
    // tr(I − A) = β tr(H̃⁻¹QᵀW⁻¹Q) = (N − m) − α tr(H̃⁻¹R): the form without cancellation.
    const double nqd = static_cast<double>(nq_);
    r.dof = beta * tq <= 0.5 * nqd ? beta * tq : nqd - alpha * tr;
    r.trace_a = static_cast<double>(n_) - r.dof;
    r.ok = std::isfinite(r.rss) && std::isfinite(r.dof);
    return r;
  }

  int m_, st_;
  Index n_, nq_;
  Eigen::Map<const Eigen::VectorXd> w_;
  Eigen::Map<const Eigen::MatrixXd> y_;
  double c_ = 1.0;
  RawBuffer<double> rdiff_, q_, norm_, r_, qwq_, ldl_, gamma_, ldl_r_, winv_, qty_, gamma_fit_,
      fit_store_;
  std::vector<double> zband_;
  Eigen::Map<Eigen::MatrixXd> fit_;  // the fitted values, N×K, in fit_store_
};

// Per-piece constants of BuildPieces on uniform knots (uᵢ = i exactly; all zero otherwise):
// the local knots relative to uᵢ, the reciprocals and the basis values at the left end of a
// piece are the same for every piece; inv[d] = 1/d replaces the divisions by knot differences
// (all integers ≤ 2M). For pieces whose stencil b0 … b0+M−1 (see PieceLower) is not clipped
// by the ends, the stencil offsets koff, the powers and the Newton table are the same for every
// piece too, so the lower orders are a fixed linear map of the M − 1 corrected differences
// num_c: o[j] = Σ_c lmap[j−1][c]·num_c (lmap from the same table applied to unit vectors).
template <int M>
struct UniformPieceTables {
  static constexpr int R2 = M > 1 ? M : 2;
  static constexpr int H = (M - 1) / 2;
  static constexpr int L1 = M > 1 ? M - 1 : 1;
  double uloc[2 * M] = {}, urec[R2][R2] = {}, ubasis[M + 1][M] = {}, inv[2 * M + 1] = {};
  double lmap[L1][L1] = {}, kpow[L1] = {}, epow[2 * M + 1] = {};
  int koff[L1] = {};
};

// Fills the tables of UniformPieceTables<M> (dimensionless, knots in u-units).
template <int M>
void FillUniformPieceTables(UniformPieceTables<M>& tb) {
  constexpr int H = UniformPieceTables<M>::H;
  constexpr int L1 = UniformPieceTables<M>::L1;
  for (int q = 0; q < 2 * M; ++q) tb.uloc[q] = static_cast<double>(q - M + 1);
  for (int d = 1; d < M; ++d) {
    for (int q = 0; q < d; ++q) tb.urec[d][q] = 1.0 / d;
  }
  for (int r = 1; r <= M; ++r) PieceBasis<M>(tb.uloc, tb.urec, r, tb.uloc[M - 1], tb.ubasis[r]);
  for (int d = 1; d <= 2 * M; ++d) tb.inv[d] = 1.0 / d;
  if constexpr (M > 1) {
    constexpr int P = 2 * M;
    for (int c = 0; c < M - 1; ++c) {
      tb.koff[c] = c < H ? c - H : c - H + 1;
      tb.kpow[c] = 1.0;
      for (int j = 0; j < M; ++j) tb.kpow[c] *= tb.koff[c];
    }
    for (int e = -M; e <= M; ++e) {
      tb.epow[e + M] = 1.0;
      for (int j = 0; j < P - 1; ++j) tb.epow[e + M] *= e;
    }
    for (int c0 = 0; c0 < M - 1; ++c0) {
      double dd[L1], xs[L1];
      for (int c = 0; c < M - 1; ++c) {
        xs[c] = tb.koff[c];
        dd[c] = c == c0 ? 1.0 / tb.koff[c] : 0.0;
      }
      for (int lev = 1; lev < M - 1; ++lev) {
        for (int q = M - 2; q >= lev; --q) dd[q] = (dd[q] - dd[q - 1]) / (xs[q] - xs[q - lev]);
      }
      double mono[L1] = {};
      mono[0] = dd[M - 2];
      for (int q = M - 3; q >= 0; --q) {
        for (int e = M - 2 - q; e >= 1; --e) mono[e] = mono[e - 1] - xs[q] * mono[e];
        mono[0] = dd[q] - xs[q] * mono[0];
      }
      for (int j = 0; j < M - 1; ++j) tb.lmap[j][c0] = mono[j];
    }
  }
}

// Orders 0…M−1 of piece i (uniform knots, stencil not clipped by the ends: H ≤ i ≤ n − M + H)
// into out[i·2M …] from the fitted values s and the upper orders of pieces up to i + M − 2.
template <int M>
void PieceLowerUniform(Index i, const double* s, const UniformPieceTables<M>& tb, double* out) {
  constexpr int P = 2 * M;
  double* o = out + i * P;
  o[0] = s[i];
  if constexpr (M > 1) {
    constexpr int H = UniformPieceTables<M>::H;
    constexpr int L1 = UniformPieceTables<M>::L1;
    auto jump = [&](Index l) { return out[l * P + P - 1] - out[(l - 1) * P + P - 1]; };
    double num[L1];
    for (int c = 0; c < M - 1; ++c) {
      const int kk = c < H ? c - H : c - H + 1;  // = koff[c], known when unrolled
      const double d = kk;
      double top = o[P - 1];
      for (int j = P - 2; j >= M; --j) top = top * d + o[j];
      top *= tb.kpow[c];
      double corr = 0.0;
      if (kk > 0) {
        for (int l = 1; l < kk; ++l) corr += jump(i + l) * tb.epow[kk - l + M];
      } else {
        for (int l = kk + 1; l <= 0; ++l) corr -= jump(i + l) * tb.epow[kk - l + M];
      }
      num[c] = s[i + kk] - s[i] - top - corr;
    }
    for (int j = 1; j < M; ++j) {
      double v = 0.0;
      for (int c = 0; c < M - 1; ++c) v += tb.lmap[j - 1][c] * num[c];
      o[j] = v;
    }
  }
}

// Orders M…2M−1 of piece i (of n − 1, knots u) into out[i·2M + M …] from γ (gam, nq = n − M
// values; scaled by norm on general knots); inv_fact[j] = 1/j!.
template <int M, bool kUniform>
void PieceUpper(Index i, const double* u, Index n, const double* rdiff, const double* gam,
                const double* norm, const double* inv_fact, const UniformPieceTables<M>& tb,
                double* out) {
  constexpr int P = 2 * M;
  constexpr int R2 = UniformPieceTables<M>::R2;
  const Index nq = n - M;
  double loc[2 * M];
  double rec[R2][R2];
  if constexpr (!kUniform) PieceKnots<M>(u, n, rdiff, i, loc, rec);
  double c[M];  // coefficients of the order-M B-splines i−M+1 … i
  for (int a = 0; a < M; ++a) {
    const Index j = i - M + 1 + a;
    if constexpr (kUniform) {
      c[a] = (j >= 0 && j < nq) ? gam[j] : 0.0;
    } else {
      c[a] = (j >= 0 && j < nq) ? gam[j] * norm[j] : 0.0;
    }
  }
  double* o = out + i * P;
  for (int k = 0; k < M; ++k) {
    const int r = M - k;  // c: the k-th derivative in the order-r B-splines
    double v = 0.0;
    if constexpr (kUniform) {
      for (int a = 0; a < r; ++a) v += c[a] * tb.ubasis[r][a];
      for (int q = 0; q + 1 < r; ++q) c[q] = (r - 1) * (c[q + 1] - c[q]) * tb.urec[r - 1][q];
    } else {
      double b[M];
      PieceBasis<M>(loc, rec, r, loc[M - 1], b);
      for (int a = 0; a < r; ++a) v += c[a] * b[a];
      for (int q = 0; q + 1 < r; ++q) c[q] = (r - 1) * (c[q + 1] - c[q]) * rec[r - 1][q];
    }
    o[M + k] = v * inv_fact[M + k];
  }
}

// Corrected difference (s_k − s_i − top − jumps) of the fitted values s between knot k and
// piece i's knot, given the upper orders of the pieces between them (knots u, d = u_k − u_i).
template <int M>
double CorrectedDifference(Index i, Index k, double d, const double* u, const double* s,
                           const double* out) {
  constexpr int P = 2 * M;
  const double* o = out + i * P;
  double top = o[P - 1];
  for (int j = P - 2; j >= M; --j) top = top * d + o[j];
  double dm = d;
  for (int j = 1; j < M; ++j) dm *= d;
  top *= dm;
  double corr = 0.0;
  if (k > i) {
    for (Index l = i + 1; l < k; ++l) {
      const double jump = out[l * P + P - 1] - out[(l - 1) * P + P - 1];
      const double e = u[k] - u[l];
      double ep = e;
      for (int j = 1; j < P - 1; ++j) ep *= e;
      corr += jump * ep;
    }
  } else {
    for (Index l = k + 1; l <= i; ++l) {
      const double jump = out[l * P + P - 1] - out[(l - 1) * P + P - 1];
      const double e = u[k] - u[l];
      double ep = e;
      for (int j = 1; j < P - 1; ++j) ep *= e;
      corr -= jump * ep;
    }
  }
  return s[k] - s[i] - top - corr;
}

// Orders 0…M−1 of piece i (of n − 1, knots u) into out[i·2M …] from the fitted values s;
// needs the upper orders of the pieces up to i + M − 2.
template <int M, bool kUniform>
void PieceLower(Index i, const double* u, Index n, const double* s, const UniformPieceTables<M>& tb,
                double* out) {
  constexpr int P = 2 * M;
  double* o = out + i * P;
  o[0] = s[i];
  if constexpr (M > 1) {
    const Index b0 = std::clamp<Index>(i - (M - 1) / 2, 0, n - M);
    double xs[M], dd[M];
    int ks[M];
    int cnt = 0;
    for (Index k = b0; k < b0 + M; ++k) {
      if (k == i) continue;
      const double d = u[k] - u[i];
      xs[cnt] = d;
      ks[cnt] = static_cast<int>(k - i);
      const double num = CorrectedDifference<M>(i, k, d, u, s, out);
      if constexpr (kUniform) {
        dd[cnt] = k > i ? num * tb.inv[k - i] : -(num * tb.inv[i - k]);
      } else {
        dd[cnt] = num / d;
      }
      ++cnt;
    }
    // Newton divided differences of (xs, dd), then the monomial coefficients of the
    // interpolant Q (degree M−2): P_i(u_i + d) − s_i = d·Q(d).
    for (int lev = 1; lev < cnt; ++lev) {
      for (int q = cnt - 1; q >= lev; --q) {
        if constexpr (kUniform) {
          dd[q] = (dd[q] - dd[q - 1]) * tb.inv[ks[q] - ks[q - lev]];
        } else {
          dd[q] = (dd[q] - dd[q - 1]) / (xs[q] - xs[q - lev]);
        }
      }
    }
    double mono[M] = {};
    mono[0] = dd[cnt - 1];
    for (int q = cnt - 2; q >= 0; --q) {
      for (int e = cnt - 1 - q; e >= 1; --e) mono[e] = mono[e - 1] - xs[q] * mono[e];
      mono[0] = dd[q] - xs[q] * mono[0];
    }
    for (int j = 1; j < M; ++j) o[j] = mono[j - 1];
  }
}

// The piecewise-polynomial form of the fitted natural spline, built from the solved quantities
// directly: for every piece [u_i, u_{i+1}] the 2M Taylor coefficients out[i·2M + j] =
// s⁽ʲ⁾(u_i⁺)/j!, j = 0…2M−1. s: the N fitted values; gam: γ (N − M values), s⁽ᴹ⁾ = Σⱼ γⱼMⱼ with
// Mⱼ = M/(u_{j+M} − uⱼ)·Bⱼ (order-M B-splines on the knots).
//  * Orders M…2M−1: derivatives of the B-spline series s⁽ᴹ⁾ at u_i (de Boor's differencing of
//    the local coefficients, then PieceBasis at u_i).
//  * Orders 1…M−1: s − (the part of order ≥ M) is a polynomial of degree M−1 near u_i. With
//    T_i the top part of piece i and J_l = s⁽²ᴹ⁻¹⁾(u_l⁺) − s⁽²ᴹ⁻¹⁾(u_l⁻) the jumps, the truncated
//    power form s(u) = P_i(u) + T_i(u) ± Σ J_l (u − u_l)^{2M−1}/(2M−1)! (l between u_i and u)
//    holds exactly, so P_i is the interpolant of degree M−1 of those corrected values at the M
//    knots around i (one small Newton divided-difference table). Everything is local (O(N·M²),
//    no global solve) and the pieces join with the continuity of the spline up to rounding.
template <int M, bool kUniform>
void BuildPieces(const double* u, Index n, const double* rdiff, const double* gam,
                 const double* norm, const double* s, double* out) {
  constexpr int P = 2 * M;
  constexpr int H = UniformPieceTables<M>::H;
  double inv_fact[P];
  inv_fact[0] = 1.0;
  for (int j = 1; j < P; ++j) inv_fact[j] = inv_fact[j - 1] / j;
  UniformPieceTables<M> tb;
  if constexpr (kUniform) FillUniformPieceTables<M>(tb);
  // One pass: the lower orders of piece i − (M − 1) follow the upper orders of piece i, while
  // the pieces they read are still in cache.
  constexpr Index kLag = M - 1;
  for (Index it = 0; it + 1 < n + kLag; ++it) {
    if (it + 1 < n) PieceUpper<M, kUniform>(it, u, n, rdiff, gam, norm, inv_fact, tb, out);
    if (it >= kLag) {
      const Index i = it - kLag;
      if (kUniform && i >= H && i - H <= n - M) {
        PieceLowerUniform<M>(i, s, tb, out);
      } else {
        PieceLower<M, kUniform>(i, u, n, s, tb, out);
      }
    }
  }
}

// Brent's minimisation (golden section with parabolic steps) of f on [a, b] to abscissa
// tolerance tol, at most max_eval evaluations. Returns the best abscissa found.
template <typename F>
double BrentMinimize(F&& f, double a, double b, double x0, double f0, double tol, int max_eval) {
  const double golden = 0.3819660112501051;
  double x = x0, w = x0, v = x0;
  double fx = f0, fw = f0, fv = f0;
  double d = 0.0, e = 0.0;
  for (int it = 0; it < max_eval; ++it) {
    const double xm = 0.5 * (a + b);
    const double tol1 = tol, tol2 = 2.0 * tol1;
    if (std::abs(x - xm) <= tol2 - 0.5 * (b - a)) break;
    bool parabolic = false;
    if (std::abs(e) > tol1) {
      double r = (x - w) * (fx - fv);
      double q = (x - v) * (fx - fw);
      double pp = (x - v) * q - (x - w) * r;
      q = 2.0 * (q - r);
      if (q > 0.0) pp = -pp;
      q = std::abs(q);
      const double etemp = e;
      if (std::abs(pp) < std::abs(0.5 * q * etemp) && pp > q * (a - x) && pp < q * (b - x)) {
        e = d;
        d = pp / q;
        const double un = x + d;
        if (un - a < tol2 || b - un < tol2) d = xm >= x ? tol1 : -tol1;
        parabolic = true;
      }
    }
    if (!parabolic) {
      e = (x >= xm ? a : b) - x;
      d = golden * e;
    }
    const double un = std::abs(d) >= tol1 ? x + d : x + (d > 0 ? tol1 : -tol1);
    const double fu = f(un);
    if (fu <= fx) {
      if (un >= x)
        a = x;
      else
        b = x;
      v = w;
      fv = fw;
      w = x;
      fw = fx;
      x = un;
      fx = fu;
    } else {
      if (un < x)
        a = un;
      else
        b = un;
      if (fu <= fw || w == x) {
        v = w;
        fv = fw;
        w = un;
        fw = fu;
      } else if (fu <= fv || v == x || v == w) {
        v = un;
        fv = fu;
      }
    }
  }
  return x;
}

// Removes the weighted least-squares polynomial of degree M−1 in x = u·xscale − 1 ∈ [−1, 1] from
// the N×K data yr (column-major, in place): normal equations of the M monomials (well
// conditioned on [−1, 1] for M ≤ 5) with one step of iterative refinement, without an N×M
// matrix. poly (M×K, zero on entry) receives the monomial coefficients, *yscale2 the weighted
// norm² of the data and *rscale2 that of the residual data.
template <int M>
void DeflatePolynomial(const double* u, double xscale, const double* w, Index n, Index K,
                       double* yr, Eigen::MatrixXd* poly, double* yscale2, double* rscale2) {
  // Local fixed-size accumulators (no aliasing with yr, kept in registers).
  auto powers = [&](Index i, double* pw) {
    const double x = u[i] * xscale - 1.0;
    pw[0] = 1.0;
    for (int j = 1; j < M; ++j) pw[j] = pw[j - 1] * x;
  };
  Eigen::Matrix<double, M, M> gram = Eigen::Matrix<double, M, M>::Zero();
  {
    double g[M][M] = {};
    for (Index i = 0; i < n; ++i) {
      double pw[M];
      powers(i, pw);
      for (int a = 0; a < M; ++a) {
        for (int b = 0; b <= a; ++b) g[a][b] += w[i] * pw[a] * pw[b];
      }
    }
    for (int a = 0; a < M; ++a) {
      for (int b = 0; b <= a; ++b) gram(a, b) = gram(b, a) = g[a][b];
    }
  }
  const Eigen::LDLT<Eigen::Matrix<double, M, M>> ldlt(gram);
  // Per set, three sweeps: (1) the first right-hand side; (2) the first correction subtracted
  // and the refinement's right-hand side; (3) the refinement subtracted and the residual norm.
  for (Index c = 0; c < K; ++c) {
    double* yc = yr + c * n;
    Eigen::Matrix<double, M, 1> rhs;
    {
      double acc[M] = {};
      double ys = 0.0;
      for (Index i = 0; i < n; ++i) {
        double pw[M];
        powers(i, pw);
        const double wy = w[i] * yc[i];
        ys += wy * yc[i];
        for (int j = 0; j < M; ++j) acc[j] += wy * pw[j];
      }
      for (int j = 0; j < M; ++j) rhs[j] = acc[j];
      *yscale2 += ys;
    }
    for (int pass = 0; pass < 2; ++pass) {
      const Eigen::Matrix<double, M, 1> delta = ldlt.solve(rhs);
      poly->col(c) += delta;
      double del[M], acc[M] = {};
      for (int j = 0; j < M; ++j) del[j] = delta[j];
      double rs = 0.0;
      for (Index i = 0; i < n; ++i) {
        double pw[M];
        powers(i, pw);
        double v = 0.0;
        for (int j = 0; j < M; ++j) v += del[j] * pw[j];
        const double r = yc[i] - v;
        yc[i] = r;
        const double wr = w[i] * r;
        if (pass == 0) {
          for (int j = 0; j < M; ++j) acc[j] += wr * pw[j];
        } else {
          rs += wr * r;
        }
      }
      for (int j = 0; j < M; ++j) rhs[j] = acc[j];
      if (pass == 1) *rscale2 += rs;
    }
  }
}

[[noreturn]] void Fail(const std::string& msg) { throw Error::Usage("smoothing spline: " + msg); }

// Checks the shape of Fit's inputs: 1 ≤ m ≤ 5, N ≥ 2m times, K ≥ 1 data sets of N rows, N
// weights or none, finite strictly increasing times, finite data; throws Error::Usage.
void CheckFitInputs(const Eigen::VectorXd& t, const Eigen::MatrixXd& y,
                    const Eigen::VectorXd& weights, int m) {
  if (m < 1 || m > kMaxM) Fail("half-order m must be 1…5, got " + std::to_string(m));
  const Index n = t.size();
  if (n < 2 * m) {
    Fail("half-order m = " + std::to_string(m) + " needs at least 2m = " + std::to_string(2 * m) +
         " samples, got " + std::to_string(n));
  }
  if (y.cols() == 0) Fail("no data sets (K = 0)");
  if (y.rows() != n) {
    Fail("data have " + std::to_string(y.rows()) + " rows but there are " + std::to_string(n) +
         " times");
  }
  if (weights.size() != 0 && weights.size() != n) {
    Fail("weights have " + std::to_string(weights.size()) + " entries, expected " +
         std::to_string(n) + " (or none)");
  }
  for (Index i = 0; i < n; ++i) {
    if (!std::isfinite(t[i])) Fail("time " + std::to_string(i) + " is not finite");
    if (i > 0 && !(t[i] > t[i - 1])) {
      Fail("times must be strictly increasing (t[" + std::to_string(i) +
           "] = " + FormatNumber(t[i]) + " ≤ t[" + std::to_string(i - 1) + "])");
    }
  }
  if (!y.allFinite()) Fail("data contain NaN or infinite values");
}

// Sets w (N entries) to the weights (all 1 when none are given; each must be positive and
// finite, else Error::Usage) divided by their mean; returns that mean (> 0, the weights' unit).
double NormaliseWeights(const Eigen::VectorXd& weights, Eigen::Map<Eigen::VectorXd>& w) {
  const Index n = w.size();
  w.setOnes();
  if (weights.size() == n) {
    for (Index i = 0; i < n; ++i) {
      if (!std::isfinite(weights[i]) || !(weights[i] > 0.0)) {
        Fail("weight " + std::to_string(i) + " must be positive and finite");
      }
    }
    w = weights;
  }
  const double wmean = w.mean();
  w /= wmean;
  return wmean;
}

// Checks options.value for the given modes (p, error variance, cutoff in Hz: positive and
// finite; residual dof: in (0, N − m)) for N = n samples; throws Error::Usage.
void CheckModeValue(const SplineOptions& options, Index n) {
  const int m = options.m;
  const double v = options.value;
  switch (options.mode) {
    case SplineMode::kGivenP:
      if (!std::isfinite(v) || !(v > 0.0)) Fail("given p must be positive and finite");
      break;
    case SplineMode::kGivenVariance:
      if (!std::isfinite(v) || !(v > 0.0)) Fail("given variance must be positive and finite");
      break;
    case SplineMode::kGivenDof:
      if (!std::isfinite(v) || !(v > 0.0) || !(v < static_cast<double>(n - m))) {
        Fail("given residual degrees of freedom must lie in (0, N − m) = (0, " +
             std::to_string(n - m) + ")");
      }
      break;
    case SplineMode::kGivenCutoff:
      if (!std::isfinite(v) || !(v > 0.0)) Fail("given cutoff must be positive and finite (Hz)");
      break;
    case SplineMode::kGcv:
      break;
  }
}

// Copies the N times t (s) to times_out and writes the knots u = (t − t₁)/T (T: the mean
// interval, s) to u_out, u_N = N − 1 exactly. Returns whether the times are equidistant: every
// uᵢ within the rounding of the times themselves (a few ulp of max |t| in units of T) of i; the
// knots are then set to i exactly, and the system and the pieces are built from per-interval
// constants (SetupUniform, BuildPieces<M, true>).
bool NormaliseTimes(const Eigen::VectorXd& t, double T, double* times_out, double* u_out) {
  const Index n = t.size();
  for (Index i = 0; i < n; ++i) {
    times_out[i] = t[i];
    u_out[i] = (t[i] - t[0]) / T;
  }
  u_out[n - 1] = static_cast<double>(n - 1);
  bool uniform = true;
  const double tmax = std::max(std::abs(t[0]), std::abs(t[n - 1]));
  const double tol =
      16.0 * std::numeric_limits<double>::epsilon() * (tmax / T + static_cast<double>(n));
  for (Index i = 0; i < n && uniform; ++i) {
    uniform = std::abs(u_out[i] - static_cast<double>(i)) <= tol;
  }
  if (uniform) {
    for (Index i = 0; i < n; ++i) u_out[i] = static_cast<double>(i);
  }
  return uniform;
}

// DeflatePolynomial for the run-time half-order m = 1…5 (values above 4 use 5).
void DeflatePolynomialOfOrder(int m, const double* u, double xscale, const double* w, Index n,
                              Index K, double* yr, Eigen::MatrixXd* poly, double* yscale2,
                              double* rscale2) {
  switch (m) {
    case 1:
      DeflatePolynomial<1>(u, xscale, w, n, K, yr, poly, yscale2, rscale2);
      break;
    case 2:
      DeflatePolynomial<2>(u, xscale, w, n, K, yr, poly, yscale2, rscale2);
      break;
    case 3:
      DeflatePolynomial<3>(u, xscale, w, n, K, yr, poly, yscale2, rscale2);
      break;
    case 4:
      DeflatePolynomial<4>(u, xscale, w, n, K, yr, poly, yscale2, rscale2);
      break;
    default:
      DeflatePolynomial<5>(u, xscale, w, n, K, yr, poly, yscale2, rscale2);
      break;
  }
}

// The fit's statistics as a function of x = log10 p_u (p in u-units), with the fallbacks beyond
// the numerical reach, the record of every (p in SI, GCV) evaluated, and the criteria.
//
// Numerical reach: the factorised matrix is αR + βQᵀW⁻¹Q; beyond p̃ = p·c ≈ 1e12 the rounding
// of the (large, cancelling) βQᵀW⁻¹Q entries exceeds 1e−4 of the αR part. Above it the fit
// is obtained from p̃ = 1e10 by the asymptotic 1/p law of the deviation from the
// polynomial, valid when that deviation is already small (tr(A) − m ≤ 0.01 there); otherwise
// the requested p is out of reach (Result::ok = false).
class PenaltyPath {
 public:
  // sys: the system of the deflated data (N = n samples, K sets); to_si: p in SI per p in
  // u-units; T: the mean interval (s); v: the given error variance (kGivenVariance); rep: its
  // evaluation counter is incremented per factorisation.
  PenaltyPath(SplineSystem& sys, int m, Index n, Index K, bool polynomial_data, double to_si,
              double T, double v, SplineReport& rep)
      : sys_(sys),
        m_(m),
        nd_(static_cast<double>(n)),
        kd_(static_cast<double>(K)),
        polynomial_data_(polynomial_data),
        to_si_(to_si),
        T_(T),
        v_(v),
        rep_(rep),
        x_num_(18.0 + std::log10(sys.PScale())) {}

  // The largest x solved directly (log10 p_u).
  double x_num() const { return x_num_; }

  // The statistics at x (log10 p_u); the fitted values are stored when want_fit is set (the
  // final p) or when the asymptotic rescaling needs them. Not ok: rss = ∞ (out of reach).
  SplineSystem::Result Eval(double x, bool want_fit = false) {
    const int m = m_;
    const double nd = nd_;
    if (x == last_x_ && (last_has_fit_ || !want_fit)) return last_;
    last_x_ = x;
    double xf = x <= x_num_ ? x : x_num_ - 2.0;
    for (int tries = 0;; ++tries) {
      last_has_fit_ = want_fit || xf < x || polynomial_data_;
      last_ = sys_.Evaluate(std::pow(10.0, xf), last_has_fit_);
      ++rep_.evaluations;
      if (last_.ok || tries >= 12) break;
      xf -= 1.0;
    }
    if (last_.ok && xf < x) {
      const double excess = std::max(0.0, last_.trace_a - m);
      if (excess <= 1e-2) {
        const double shrink = std::pow(10.0, xf - x);
        last_.rss = sys_.ScaleFit(shrink);
        last_.trace_a = m + excess * shrink;
        last_.dof = nd - last_.trace_a;
      } else {
        last_.ok = false;
      }
    }
    if (!last_.ok && polynomial_data_) {
      // Exactly polynomial data: the fit is that polynomial for every p.
      last_.ok = true;
      last_.rss = sys_.ScaleFit(0.0);
      last_.trace_a = m;
      last_.dof = nd - m;
    }
    if (!last_.ok) {
      last_.rss = std::numeric_limits<double>::infinity();
      last_.trace_a = m;
      last_.dof = nd - m;
      return last_;
    }
    last_.dof = std::clamp(last_.dof, 0.0, nd - m);
    last_.trace_a = std::clamp(last_.trace_a, static_cast<double>(m), nd);
    curve_.emplace_back(std::pow(10.0, x) * to_si_, Gcv(last_));
    return last_;
  }

  // Generalised cross-validation score of r (data units², ∞ at zero residual dof).
  double Gcv(const SplineSystem::Result& r) const {
    const double dof = r.dof;
    return dof > 0.0 ? (r.rss / (nd_ * kd_)) / ((dof / nd_) * (dof / nd_))
                     : std::numeric_limits<double>::infinity();
  }

  // Unbiased risk estimate of r for the given error variance v (data units²).
  double Risk(const SplineSystem::Result& r) const {
    return r.rss / (nd_ * kd_) - v_ + 2.0 * v_ * r.trace_a / nd_;
  }

  // Throws Error::Usage: p = 10^x (u-units) is beyond the numerically stable range.
  [[noreturn]] void Unreachable(double x) const {
    const double two_pi = 2.0 * std::numbers::pi;
    Fail("p = " + FormatNumber(std::pow(10.0, x) * to_si_) + " (equivalent cutoff " +
         FormatNumber(std::pow(10.0, -x / (2.0 * m_)) / (two_pi * T_)) +
         " Hz) is beyond the numerically stable range for m = " + std::to_string(m_) +
         "; use a lower m or a higher cutoff");
  }

  // Every (p in SI, GCV) evaluated so far, in evaluation order.
  std::vector<std::pair<double, double>>& curve() { return curve_; }

 private:
  SplineSystem& sys_;
  int m_;
  double nd_, kd_;
  bool polynomial_data_;
  double to_si_, T_, v_;
  SplineReport& rep_;
  double x_num_;
  double last_x_ = std::numeric_limits<double>::quiet_NaN();
  bool last_has_fit_ = false;
  SplineSystem::Result last_;
  std::vector<std::pair<double, double>> curve_;
};

// Search range [lo, hi] in x = log10 p_u, lo < hi.
struct SearchRange {
  double lo, hi;
};

// The search range for knots u (N = n) and half-order m: from an equivalent cutoff of one cycle
// per (shortest) interval (interpolation) to 1/20 cycle over the record (the polynomial limit),
// capped at x_num where the banded system keeps ≥ 5 digits in tr(A).
SearchRange PenaltySearchRange(const Eigen::Map<const Eigen::VectorXd>& u, Index n, int m,
                               double x_num) {
  const double two_pi = 2.0 * std::numbers::pi;
  double hmin = 1.0;
  for (Index i = 1; i < n; ++i) hmin = std::min(hmin, u[i] - u[i - 1]);
  hmin = std::max(hmin, 1e-3);
  const double x_lo = -2.0 * m * std::log10(two_pi / hmin);
  const double x_poly = -2.0 * m * std::log10(two_pi * 0.05 / static_cast<double>(n - 1));
  const double x_hi = std::max(x_lo + 1.0, std::min(x_poly, x_num));
  return {x_lo, x_hi};
}

// Minimises the GCV score (use_gcv) or the risk estimate over x = log10 p_u in the range;
// returns the minimising x. Coarse scan in steps of ≈ 10^0.5 in the equivalent cutoff (at most
// 12 points), Brent on the bracket of the best point to 3e-4, then one polishing Newton step.
double MinimiseCriterion(PenaltyPath& path, bool use_gcv, SearchRange range, int m) {
  const double x_lo = range.lo, x_hi = range.hi;
  std::vector<std::pair<double, double>> memo;  // every (x, objective) evaluated
  auto objective = [&](double x) {
    for (const auto& [mx, mf] : memo) {
      if (mx == x) return mf;
    }
    const auto r = path.Eval(x);
    const double f = use_gcv ? path.Gcv(r) : path.Risk(r);
    memo.emplace_back(x, f);
    return f;
  };
  const double step0 = 1.0 * m;
  const int npts = std::clamp(static_cast<int>(std::ceil((x_hi - x_lo) / step0)) + 1, 3, 12);
  const double step = (x_hi - x_lo) / (npts - 1);
  std::vector<double> fx(npts);
  int ibest = 0;
  // The scan stops once the objective has risen twice in a row past its minimum: the
  // points beyond (large p, the expensive rotation path) would only matter for a second
  // local minimum, and the criteria used here rise monotonically towards the polynomial
  // limit once they have turned.
  for (int i = 0; i < npts; ++i) {
    fx[i] = objective(x_lo + i * step);
    if (fx[i] < fx[ibest]) ibest = i;
    if (i == ibest + 2 && fx[i] > fx[i - 1] && fx[i - 1] > fx[ibest]) break;
  }
  const double a = x_lo + std::max(0, ibest - 1) * step;
  const double b = x_lo + std::min(npts - 1, ibest + 1) * step;
  double x_best = BrentMinimize(objective, a, b, x_lo + ibest * step, fx[ibest], 3e-4,
                                kMaxEvaluations - npts - 6);
  // Polish: one Newton step with five-point central differences (spacing h, truncation
  // error O(h⁴)). Brent's comparisons make its end point jump by up to its tolerance under
  // rounding-level changes of the data (time unit, data scale); this step depends smoothly
  // on the objective values, so the chosen p, and the fit, are reproducible. From Brent's
  // end point (within 3e-4 of the minimum) one step leaves an error ~1e-7 in log10 p.
  if (ibest > 0 && ibest < npts - 1) {
    const double h = 0.005 * m;
    const double f0 = objective(x_best);
    const double fm1 = objective(x_best - h), fp1 = objective(x_best + h);
    const double fm2 = objective(x_best - 2.0 * h), fp2 = objective(x_best + 2.0 * h);
    const double d1 = (8.0 * (fp1 - fm1) - (fp2 - fm2)) / (12.0 * h);
    const double d2 = (16.0 * (fp1 + fm1) - (fp2 + fm2) - 30.0 * f0) / (12.0 * h * h);
    if (std::isfinite(d1) && std::isfinite(d2) && d2 > 0.0) {
      const double dx = -d1 / d2;
      if (std::abs(dx) <= 2.0 * h) x_best += dx;
    }
  }
  return x_best;
}

// The x = log10 p_u whose residual degrees of freedom tr(I − A) equal v (0 < v < N − m; it
// increases with p): bracket from the range outwards, then regula falsi (Illinois). When v
// cannot be bracketed, the last bracket end. Throws Error::Usage where p is out of reach.
double SolveGivenDof(PenaltyPath& path, double v, SearchRange range, int m) {
  auto f = [&](double x) {
    const auto r = path.Eval(x);
    if (!r.ok) path.Unreachable(x);
    return r.dof - v;
  };
  double a = range.lo, b = range.hi;
  double fa = f(a), fb = f(b);
  for (int i = 0; i < 8 && fa > 0.0; ++i) fa = f(a -= 2.0 * m);
  for (int i = 0; i < 4 && fb < 0.0; ++i) fb = f(b += 2.0 * m);
  if (fa > 0.0) return a;
  if (fb < 0.0) return b;
  int side = 0;
  double x_best = a;
  for (int it = 0; it < 45; ++it) {
    double c = (a * fb - b * fa) / (fb - fa);
    if (!(c > a && c < b)) c = 0.5 * (a + b);
    const double fc = f(c);
    x_best = c;
    if (std::abs(fc) <= 1e-10 * std::max(1.0, v) || b - a < 1e-13) break;
    if ((fc < 0.0) == (fa < 0.0)) {
      a = c;
      fa = fc;
      if (side == -1) fb *= 0.5;
      side = -1;
    } else {
      b = c;
      fb = fc;
      if (side == 1) fa *= 0.5;
      side = 1;
    }
  }
  return x_best;
}

// The x = log10 p_u for options.mode: from the given p (SI) or cutoff (Hz, T: mean interval
// in s), the GCV or risk minimum (the polynomial limit range.hi for exactly polynomial data),
// or the given residual dof.
double ChooseLogP(PenaltyPath& path, const SplineOptions& options, SearchRange range,
                  bool polynomial_data, double to_si, double T) {
  const int m = options.m;
  const double v = options.value;
  const double two_pi = 2.0 * std::numbers::pi;
  switch (options.mode) {
    case SplineMode::kGivenP:
      return std::log10(v / to_si);
    case SplineMode::kGivenCutoff:
      return -2.0 * m * std::log10(two_pi * v * T);
    case SplineMode::kGcv:
    case SplineMode::kGivenVariance:
      if (polynomial_data) return range.hi;
      return MinimiseCriterion(path, options.mode == SplineMode::kGcv, range, m);
    case SplineMode::kGivenDof:
      return SolveGivenDof(path, v, range, m);
  }
  return 0.0;
}

// BuildPieces of one set for the run-time half-order m = 1…5 (values above 4 use 5) on uniform
// (rdiff, norm unused) or general knots u (N = n).
void BuildPiecesOfOrder(int m, bool uniform, const double* u, Index n, const double* rdiff,
                        const double* gam, const double* norm, const double* s, double* out) {
  switch (m) {
    case 1:
      if (uniform) {
        BuildPieces<1, true>(u, n, nullptr, gam, nullptr, s, out);
      } else {
        BuildPieces<1, false>(u, n, rdiff, gam, norm, s, out);
      }
      break;
    case 2:
      if (uniform) {
        BuildPieces<2, true>(u, n, nullptr, gam, nullptr, s, out);
      } else {
        BuildPieces<2, false>(u, n, rdiff, gam, norm, s, out);
      }
      break;
    case 3:
      if (uniform) {
        BuildPieces<3, true>(u, n, nullptr, gam, nullptr, s, out);
      } else {
        BuildPieces<3, false>(u, n, rdiff, gam, norm, s, out);
      }
      break;
    case 4:
      if (uniform) {
        BuildPieces<4, true>(u, n, nullptr, gam, nullptr, s, out);
      } else {
        BuildPieces<4, false>(u, n, rdiff, gam, norm, s, out);
      }
      break;
    default:
      if (uniform) {
        BuildPieces<5, true>(u, n, nullptr, gam, nullptr, s, out);
      } else {
        BuildPieces<5, false>(u, n, rdiff, gam, norm, s, out);
      }
      break;
  }
}

// Writes the piecewise-polynomial form of every set's stored fit (K sets, N = n knots u) to
// pieces_out: K blocks of (N − 1)·2m Taylor coefficients (u-units).
void BuildAllPieces(const SplineSystem& sys, int m, bool uniform, const double* u, Index n, Index K,
                    double* pieces_out) {
  for (Index c = 0; c < K; ++c) {
    const double* gam = sys.gamma() + c * (n - m);
    const double* fv = sys.fit().col(c).data();
    double* out = pieces_out + c * (n - 1) * 2 * m;
    BuildPiecesOfOrder(m, uniform, u, n, sys.rdiff(), gam, sys.norm(), fv, out);
  }
}

// Fills rep's statistics of the final fit r at x_best = log10 p_u (p in SI via to_si, cutoff in
// Hz via the mean interval T in s; N = n samples, K sets) and its GCV curve (sorted by p,
// duplicates removed) from path.
void FillReport(SplineReport& rep, PenaltyPath& path, const SplineSystem::Result& r, double x_best,
                const SplineOptions& options, Index n, Index K, double to_si, double T) {
  const int m = options.m;
  const double two_pi = 2.0 * std::numbers::pi;
  const double nd = static_cast<double>(n);
  const double kd = static_cast<double>(K);
  const double pu = std::pow(10.0, x_best);
  const double dof = r.dof;
  rep.p = pu * to_si;
  rep.msr = r.rss / (nd * kd);
  rep.dof_residual = dof;
  rep.gcv = path.Gcv(r);
  rep.variance_gm = dof > 0.0 ? r.rss / (kd * dof) : 0.0;
  if (options.mode == SplineMode::kGivenVariance) {
    rep.mse_estimate = path.Risk(r);
  } else {
    rep.mse_estimate = dof > 0.0 ? rep.gcv - rep.variance_gm : 0.0;
  }
  rep.cutoff_hz = std::pow(pu, -1.0 / (2.0 * m)) / (two_pi * T);
  std::vector<std::pair<double, double>>& curve = path.curve();
  std::sort(curve.begin(), curve.end());
  curve.erase(std::unique(curve.begin(), curve.end(),
                          [](const auto& p1, const auto& p2) { return p1.first == p2.first; }),
              curve.end());
  for (const auto& [px, gy] : curve) {
    rep.gcv_curve.x.push_back(px);
    rep.gcv_curve.y.push_back(gy);
  }
}

}  // namespace

const char* SplineModeName(SplineMode mode) {
  switch (mode) {
    case SplineMode::kGivenP:
      return "given_p";
    case SplineMode::kGcv:
      return "gcv";
    case SplineMode::kGivenVariance:
      return "given_variance";
    case SplineMode::kGivenDof:
      return "given_dof";
    case SplineMode::kGivenCutoff:
      return "given_cutoff";
  }
  return "unknown";
}

SmoothingSpline SmoothingSpline::Fit(const Eigen::VectorXd& t, const Eigen::MatrixXd& y,
                                     const Eigen::VectorXd& weights, const SplineOptions& options) {
  const int m = options.m;
  CheckFitInputs(t, y, weights, m);
  const Index n = t.size();
  RawBuffer<double> w_store(n);
  Eigen::Map<Eigen::VectorXd> w(w_store.data(), n);
  const double wmean = NormaliseWeights(weights, w);
  CheckModeValue(options, n);

  SmoothingSpline s;
  s.m_ = m;
  s.t0_ = t[0];
  s.scale_ = (t[n - 1] - t[0]) / static_cast<double>(n - 1);
  const double T = s.scale_;
  const Index K = y.cols();
  s.n_ = n;
  s.num_sets_ = static_cast<int>(K);
  const std::shared_ptr<double> storage =
      PooledShared(static_cast<std::size_t>(2 * n + K * (n - 1) * 2 * m));
  s.storage_ = storage;
  double* times_out = storage.get();
  double* u_out = times_out + n;
  double* pieces_out = u_out + n;
  s.times_ = times_out;
  s.knots_u_ = u_out;
  s.pieces_ = pieces_out;
  const bool uniform = NormaliseTimes(t, T, times_out, u_out);
  const Eigen::Map<const Eigen::VectorXd> u(u_out, n);

  // Weighted least-squares polynomial of degree m−1 in x = 2u/(N−1) − 1 ∈ [−1, 1] removed.
  const double xscale = 2.0 / static_cast<double>(n - 1);
  RawBuffer<double> yr_store(static_cast<std::size_t>(n * K));
  Eigen::Map<Eigen::MatrixXd> yr(yr_store.data(), n, K);
  yr = y;
  s.poly_ = Eigen::MatrixXd::Zero(m, K);
  double yscale2 = 0.0, rscale2 = 0.0;
  DeflatePolynomialOfOrder(m, u.data(), xscale, w.data(), n, K, yr_store.data(), &s.poly_, &yscale2,
                           &rscale2);
  const bool polynomial_data = yscale2 == 0.0 || rscale2 <= 1e-26 * yscale2;

  // Held by pointer so that its buffers can be released right after the interpolation below.
  auto sys_holder = std::make_unique<SplineSystem>(m, u, w.data(), yr.data(), K, uniform);
  SplineSystem& sys = *sys_holder;

  // p in SI (weights as given, time in s) ↔ p in u-units (weights of mean 1).
  const double to_si = wmean * std::pow(T, 2.0 * m - 1.0);
  SplineReport& rep = s.report_;
  rep.mode = options.mode;
  rep.m = m;
  rep.gcv_curve.name = "gcv";
  rep.gcv_curve.x_label = "p";
  rep.gcv_curve.y_label = "gcv";
  PenaltyPath path(sys, m, n, K, polynomial_data, to_si, T, options.value, rep);

  const SearchRange range = PenaltySearchRange(u, n, m, path.x_num());
  const double x_best = ChooseLogP(path, options, range, polynomial_data, to_si, T);
  const SplineSystem::Result r = path.Eval(x_best, true);
  if (!r.ok) path.Unreachable(x_best);
  // The piecewise-polynomial form of the fit, then the system's buffers go back to the pool.
  BuildAllPieces(sys, m, uniform, u_out, n, K, pieces_out);
  sys_holder.reset();
  FillReport(rep, path, r, x_best, options, n, K, to_si, T);
  return s;
}

double SmoothingSpline::EvaluateInside(double u, int set, int derivative) const {
  const int k = 2 * m_;
  const Index n = n_;
  const Index idx = std::upper_bound(knots_u_, knots_u_ + n, u) - knots_u_;
  const Index j = std::clamp<Index>(idx - 1, 0, n - 2);
  const double* c = pieces_ + (set * (n - 1) + j) * k;
  const double d = u - knots_u_[j];
  // The derivative-th derivative of Σ_q c_q d^q.
  double val = 0.0;
  for (int q = k - 1; q >= derivative; --q) {
    double fac = 1.0;
    for (int r = 0; r < derivative; ++r) fac *= (q - r);
    val = val * d + fac * c[q];
  }
  // Polynomial part Σ c_j x^j, x = 2u/(N−1) − 1: its derivative-th derivative in u.
  const double xs = 2.0 / static_cast<double>(n - 1);
  const double x = u * xs - 1.0;
  double pv = 0.0;
  double xp = 1.0;
  for (int q = derivative; q < m_; ++q) {
    double fac = 1.0;
    for (int r = 0; r < derivative; ++r) fac *= (q - r);
    pv += fac * poly_(q, set) * xp;
    xp *= x;
  }
  pv *= std::pow(xs, derivative);
  return val + pv;
}

double SmoothingSpline::Evaluate(double t, int set, int derivative) const {
  if (set < 0 || set >= num_sets()) Fail("set index out of range: " + std::to_string(set));
  if (derivative < 0 || derivative > 2 * m_ - 1) {
    Fail("derivative order must be 0…2m−1 = " + std::to_string(2 * m_ - 1) + ", got " +
         std::to_string(derivative));
  }
  if (!std::isfinite(t)) Fail("evaluation time is not finite");
  const double u = (t - t0_) / scale_;
  const double un = knots_u_[n_ - 1];
  double result = 0.0;
  if (u >= 0.0 && u <= un) {
    result = EvaluateInside(u, set, derivative);
  } else {
    // Natural extension: Taylor polynomial of degree m−1 at the end knot.
    const double ue = u < 0.0 ? 0.0 : un;
    const double du = u - ue;
    double fact = 1.0;
    double pw = 1.0;
    for (int q = derivative; q < m_; ++q) {
      result += EvaluateInside(ue, set, q) * pw / fact;
      pw *= du;
      fact *= (q - derivative + 1);
    }
  }
  return result / std::pow(scale_, derivative);
}

Eigen::MatrixXd SmoothingSpline::EvaluateAt(const Eigen::VectorXd& times, int derivative) const {
  Eigen::MatrixXd out(times.size(), num_sets());
  for (Index c = 0; c < num_sets(); ++c) {
    for (Index i = 0; i < times.size(); ++i)
      out(i, c) = Evaluate(times[i], static_cast<int>(c), derivative);
  }
  return out;
}

SmoothedSignal SmoothSpline(const Eigen::VectorXd& t, const Eigen::VectorXd& y,
                            const SplineOptions& options, int derivatives, SplineReport* report) {
  if (derivatives < 0 || derivatives > 2 * options.m - 1) {
    Fail("requested derivatives must be 0…2m−1, got " + std::to_string(derivatives));
  }
  const SmoothingSpline spline = SmoothingSpline::Fit(t, y, Eigen::VectorXd(), options);
  SmoothedSignal out;
  out.value = spline.EvaluateAt(t, 0).col(0);
  for (int d = 1; d <= derivatives; ++d) out.derivatives.push_back(spline.EvaluateAt(t, d).col(0));
  if (report) *report = spline.report();
  return out;
}

}  // namespace kt::smoothing
