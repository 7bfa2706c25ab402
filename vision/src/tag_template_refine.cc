// TagTemplateRefiner: whole-pattern AprilTag corner fit (see tag_template_refine.h).
#include "kinetrace/vision/tag_template_refine.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <limits>
#include <numbers>
#include <string_view>

#include "apriltag_families.h"
#include "kinetrace/core/error.h"
#include "pattern_geometry.h"

namespace kt::vision {
namespace {

// Standard normal CDF Φ and density φ tabulated on [−kTabMax, kTabMax] (linear interpolation:
// error < 2e-6, i.e. < 0.001 DN at 200 DN contrast).
constexpr double kTabMax = 8.0;
constexpr int kTabPerUnit = 128;
constexpr int kTabSize = static_cast<int>(2 * kTabMax * kTabPerUnit) + 2;

// Interval i of the table: Φ and φ at its low end and their differences to the next knot, in one
// 32-byte entry, so that an evaluation reads one entry (the differences are the ones the
// interpolation would compute, so the values are those of interpolating two plain tables).
struct alignas(32) TableEntry {
  double c, dc, p, dp;
};

struct NormalTable {
  TableEntry entry[kTabSize - 1];
  NormalTable() {
    double cdf[kTabSize], pdf[kTabSize];
    for (int i = 0; i < kTabSize; ++i) {
      const double h = -kTabMax + static_cast<double>(i) / kTabPerUnit;
      cdf[i] = 0.5 * std::erfc(-h / std::sqrt(2.0));
      pdf[i] = std::exp(-0.5 * h * h) / std::sqrt(2.0 * 3.14159265358979323846);
    }
    for (int i = 0; i + 1 < kTabSize; ++i) {
      entry[i] = {cdf[i], cdf[i + 1] - cdf[i], pdf[i], pdf[i + 1] - pdf[i]};
    }
  }
};

const NormalTable& Table() {
  static const NormalTable table;
  return table;
}

using internal::DiagonalCrossing;
using internal::InverseOf;
using internal::MeanEdge;
using internal::PatternBox;
using internal::SquareToQuad;

// The shape parameters of a fit: the 8 homography entries (or corner coordinates) and σ, for a
// bent tag the 3 bend coefficients, for a smeared one the blur vector (2, px). The fit's
// parameters: the shape ones (corners for the homography), then lo and hi.
constexpr int kFlatShape = 9;
constexpr int kBentShape = 12;
constexpr int kSmearShape = 11;
template <int S>
struct Layout {
  static constexpr int kParams = S + 2;
  static constexpr int kLo = S, kHi = S + 1;
  // Lane sums of the pass: Σ g gᵀ (lower triangle, row by row), Σ g, Σ g W, Σ g v, then n, Σ W,
  // Σ W², Σ v, Σ v W, Σ v².
  static constexpr int kTri = S * (S + 1) / 2;
  static constexpr int kSumG = kTri, kSumGW = kSumG + S, kSumGV = kSumGW + S;
  static constexpr int kSumN = kSumGV + S;
  static constexpr int kSums = kSumN + 6;
};
constexpr int kMaxBounds = 24;
constexpr int kPad = 4;
constexpr int kMaxPadded = 10 + 2 * kPad;  // padded cells across (largest family: 10 + ring)
constexpr double kMinBlur = 0.05, kMaxBlur = 3.0;
constexpr double kLowRho = 0.1;
// Fixed-point steps from a pixel to its point on a bent tag's surface (each shrinks the error by
// the bend's share of the local image scale, ≲ 0.3 on a tag bent a quarter turn).
constexpr int kBendSteps = 6;
// The largest bend coefficient (1/cells: a radius of one cell) and how far inside the white
// ring's outer edge a bent tag's fitted pixels stay (cells).
constexpr double kMaxBend = 1.0;
constexpr double kBentRingMargin = 0.5;
constexpr double kBentRingMarginAgain = 0.25;
// The extra starts of a bent fit: cylinders across this many directions (evenly over 180°) of a
// radius of this many tag widths.
constexpr int kSeedAxes = 4;
constexpr double kSeedRadiusWidths = 2.0;
// A smeared fit: the largest smear (px), the largest spacing of its samples (px) and so their
// largest number (odd: the middle one at the exposure's centre).
constexpr double kMaxSmear = 16.0;
constexpr double kSmearSpacing = 0.5;
// The lens blur σ (px) a smeared fit starts from when its still fit's blur is larger, and the
// smear (px) below which an accepted isotropic fit is kept without trying a smeared one.
constexpr double kSmearLensBlur = 0.6;
constexpr double kMinSmear = 3.0;
template <int S>
using Vec = Eigen::Matrix<double, Layout<S>::kParams, 1>;
template <int S>
using Mat = Eigen::Matrix<double, Layout<S>::kParams, Layout<S>::kParams>;

// Sums over the fitted pixels at one geometry (corners, σ) from which the cost, the Gauss–Newton
// normal equations and the best grey levels follow for any (lo, hi) without another pass. With
// model m = lo + (hi − lo)·W and g = ∂W/∂(h, σ[, bend]) (h = the 8 free homography entries):
template <int S>
struct PassSums {
  using ShapeVec = Eigen::Matrix<double, S, 1>;
  using ShapeMat = Eigen::Matrix<double, S, S>;
  ShapeMat gg = ShapeMat::Zero();  // Σ g gᵀ
  ShapeVec g = ShapeVec::Zero();   // Σ g
  ShapeVec gw = ShapeVec::Zero();  // Σ g W
  ShapeVec gv = ShapeVec::Zero();  // Σ g v
  double n = 0, w = 0, ww = 0, v = 0, vw = 0, vv = 0;

  // Least-squares grey levels (lo, hi) for this geometry; false when W does not separate them.
  bool BestLevels(double* lo, double* hi) const {
    // Normal equations in (lo, hi) of r = v − lo (1 − W) − hi W.
    const double a = n - 2 * w + ww, b = w - ww, c = ww;
    const double r0 = v - vw, r1 = vw;
    const double det = a * c - b * b;
    if (!(det > 1e-9 * (a * c + 1e-300))) return false;
    *lo = (c * r0 - b * r1) / det;
    *hi = (a * r1 - b * r0) / det;
    return std::isfinite(*lo) && std::isfinite(*hi);
  }
  double Cost(double lo, double hi) const {
    return vv - 2 * lo * (v - vw) - 2 * hi * vw + lo * lo * (n - 2 * w + ww) +
           2 * lo * hi * (w - ww) + hi * hi * ww;
  }
};

// The pass works on kLanes pixels at a time, one lane each, in loops over the lanes that the
// compiler turns into vector instructions (4 doubles: one AVX2 register).
constexpr int kLanes = 4;

// The fitted pixels (relative to the fit's origin) as a structure of arrays, padded to whole
// groups of lanes with copies of the last pixel, which the pass counts with weight 0. The arrays
// only grow (no allocation once warm); entries from `padded` on are unused.
struct PixelSet {
  std::vector<double> x, y, value;
  int count = 0;   // pixels, padding excluded
  int padded = 0;  // pixels, padding included
  // A smeared fit on these pixels: the samples along the smear (odd) and the largest smear (px)
  // their selection allows.
  int smear_samples = 1;
  double max_smear_px = 0.0;

  // Room for n more pixels and the padding.
  void Reserve(int n) {
    const std::size_t size = static_cast<std::size_t>(count) + n + kLanes;
    if (x.size() >= size) return;
    x.resize(size);
    y.resize(size);
    value.resize(size);
  }
  void Pad() {
    padded = count;
    while (count > 0 && padded % kLanes != 0) {
      x[padded] = x[count - 1];
      y[padded] = y[count - 1];
      value[padded] = value[count - 1];
      ++padded;
    }
  }
};

// The pass is the fit's inner loop (3–5 passes per tag, each over ≈ 1000 pixels): GCC also builds
// it (and the pixel selection) for x86-64-v3 CPUs (AVX2 + FMA) and picks the variant at load time
// from the CPU's features. (Not `arch=haswell`: GCC dispatches that on the CPU model, so AMD CPUs
// always ran the generic variant, 1.6× slower.) FMA changes the last bits of the sums, so fitted
// corners can differ from one CPU to another by ≈ 1e-12 px, more where it moves a pixel across
// the selection's footprint bound; on one machine the results are reproducible.
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && \
    !defined(__SANITIZE_ADDRESS__)
#define KT_PASS_CLONES __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define KT_PASS_CLONES
#endif
// Helpers of the pass are inlined into it, so that they are built for each of its variants.
#if defined(__GNUC__)
#define KT_PASS_INLINE inline __attribute__((always_inline))
#else
#error "tag_template_refine.cc uses the GCC / Clang vector extensions (vector_size)"
#endif

// Per pass, per pixel (padding included): pattern position (su, sv), ∂s/∂x (a00 … a11), blur
// footprint (σ_u, σ_v in cells, correlation), first cell bounds, the model W, and for a bent tag
// the homogeneous depth ω of the pixel's surface point (H s̃ + z(s) g = ω (x, y, 1)).
struct Scratch {
  std::vector<double> su, sv, a00, a01, a10, a11, sx, sy, rho, w, om;
  std::vector<int> kx0, ky0;
  // A smeared pass: the pixels moved to one sample's position, and each pixel's model and
  // derivatives summed over the samples (kSmearShape rows of `padded` values, then W).
  PixelSet moved;
  std::vector<double> rows;

  void Reserve(int n) {  // grows only: no allocation once warm
    if (static_cast<int>(su.size()) >= n) return;
    for (std::vector<double>* a : {&su, &sv, &a00, &a01, &a10, &a11, &sx, &sy, &rho, &w, &om}) {
      a->resize(n);
    }
    kx0.resize(n);
    ky0.resize(n);
  }
};

// kLanes doubles, one per pixel: a GCC / Clang vector, built as AVX2 instructions in the
// x86-64-v3 variant and as pairs of SSE2 instructions otherwise. (Lanes are only passed by
// reference: by value they would need AVX in the calling convention.)
typedef double Lanes __attribute__((vector_size(kLanes * sizeof(double))));
typedef int LaneInts __attribute__((vector_size(kLanes * sizeof(int))));

KT_PASS_INLINE void Load(const double* p, Lanes& v) { std::memcpy(&v, p, sizeof v); }
KT_PASS_INLINE void Store(const Lanes& v, double* p) { std::memcpy(p, &v, sizeof v); }

// floor / ceil of each lane, for values well inside the int range (no libm call).
KT_PASS_INLINE void FloorLanes(const Lanes& x, LaneInts& r) {
  const LaneInts i = __builtin_convertvector(x, LaneInts);
  r = i + __builtin_convertvector(__builtin_convertvector(i, Lanes) > x, LaneInts);  // −1 if i > x
}
KT_PASS_INLINE void CeilLanes(const Lanes& x, LaneInts& r) {
  const LaneInts i = __builtin_convertvector(x, LaneInts);
  r = i - __builtin_convertvector(__builtin_convertvector(i, Lanes) < x, LaneInts);  // +1 if i < x
}

// Φ(h) and φ(h) of each lane (linear interpolation in the table). Branch-free: beyond ±kTabMax
// the end entries (Φ = 0 / 1 to 1e-15, φ < 1e-14) are used; a NaN argument gives the low end.
KT_PASS_INLINE void EvalNormal(const NormalTable& tab, const Lanes& h, Lanes& c, Lanes& p) {
  static_assert(kLanes == 4, "the entries are transposed 4 × 4");
  const Lanes zero = {};
  const Lanes top = zero + (kTabSize - 1.0 - 1e-9);
  const Lanes u = (h + kTabMax) * kTabPerUnit;
  const Lanes above = 0.0 < u ? u : zero;     // std::max(0.0, u)
  const Lanes t = above < top ? above : top;  // std::min(top, above)
  const LaneInts index = __builtin_convertvector(t, LaneInts);
  const Lanes f = t - __builtin_convertvector(index, Lanes);
  Lanes e0, e1, e2, e3;  // the entries (c, dc, p, dp) of the 4 lanes
  std::memcpy(&e0, &tab.entry[index[0]], sizeof e0);
  std::memcpy(&e1, &tab.entry[index[1]], sizeof e1);
  std::memcpy(&e2, &tab.entry[index[2]], sizeof e2);
  std::memcpy(&e3, &tab.entry[index[3]], sizeof e3);
  const Lanes t0 = __builtin_shufflevector(e0, e1, 0, 4, 2, 6);  // c0 c1 p0 p1
  const Lanes t1 = __builtin_shufflevector(e0, e1, 1, 5, 3, 7);  // dc0 dc1 dp0 dp1
  const Lanes t2 = __builtin_shufflevector(e2, e3, 0, 4, 2, 6);
  const Lanes t3 = __builtin_shufflevector(e2, e3, 1, 5, 3, 7);
  c = __builtin_shufflevector(t0, t2, 0, 1, 4, 5) + f * __builtin_shufflevector(t1, t3, 0, 1, 4, 5);
  p = __builtin_shufflevector(t0, t2, 2, 3, 6, 7) + f * __builtin_shufflevector(t1, t3, 2, 3, 6, 7);
}

// A bent tag's surface in one pass, a tag wrapped round a cylinder without stretching to fourth
// order: with (u, v) = s − (half, half) the pattern point s from the square's centre (cells),
// B = [[b0, b1], [b1, b2]] and q = (u, v) B (u, v)ᵀ, the point lies at the plane point
// s' = s − (q/6)·B(u, v)ᵀ and z = q/2 − tr(B) q²/24 cells behind the tag's plane (for B = κ c cᵀ,
// a cylinder of curvature κ across c: the arc's sin and 1 − cos to that order); its homogeneous
// image is H s̃' + z g, g the image of the plane's normal at H's scale (Geometry).
struct BendPass {
  double b0 = 0.0, b1 = 0.0, b2 = 0.0, half = 0.0;
  double gx = 0.0, gy = 0.0, gz = 0.0;
  double dg[8][3] = {};  // ∂g/∂h_j for the 8 free homography entries
};

// The cell bounds of one axis for a group of lanes: h_i = (k_i − s) / σ (k_i the bound, s the
// pattern position, σ the footprint width, cells), Φ(h_i) and φ(h_i).
struct BoundValues {
  Lanes h[kMaxBounds], c[kMaxBounds], p[kMaxBounds];
};

// h_i, Φ(h_i), φ(h_i) of bounds i = 0 … nb − 1 at k_i = k + i, for pattern position s and is = 1/σ.
KT_PASS_INLINE void EvalBounds(const NormalTable& tab, const Lanes& k, const Lanes& s,
                               const Lanes& is, int nb, BoundValues& b) {
  for (int i = 0; i < nb; ++i) {
    b.h[i] = (k + i - s) * is;
    EvalNormal(tab, b.h[i], b.c[i], b.p[i]);
  }
}

// The model W of a group of lanes and the bound sums of its separable part: du = Σ_j my_j Σ_i c_ij
// (φ(h_{i+1}) − φ(h_i)), dsx = Σ_j my_j Σ_i c_ij (φ(h_{i+1}) h_{i+1} − φ(h_i) h_i), and dv, dsy the
// same in v,
// so that ∂W/∂su = −du/σ_u, ∂W/∂σ_u = −dsx/σ_u, ∂W/∂sv = −dv/σ_v, ∂W/∂σ_v = −dsy/σ_v.
struct ModelLanes {
  Lanes w, du, dv, dsx, dsy;
};

// The derivative row g of the lane group at pixel k0 (model m; pattern position (su, sv),
// footprint (sx, sy) and isx = 1/sx, isy = 1/sy, cells): g = ∂W/∂(h, σ) (h6, h7 from the pass's
// homography; dsigma = σ / (σ² + 1/12), 1/px; on a bent tag with g following H), for
// S = kBentShape also ∂W/∂(b0, b1, b2) of `bend`, for S = kSmearShape the derivatives of this
// sample (at t along the smear b, the pixel moved to x − t b) with respect to b: t ∂W/∂x.
template <int S>
KT_PASS_INLINE void PixelRow(const PixelSet& pixels, const Scratch& scratch, int k0, double h6,
                             double h7, double dsigma, const BendPass& bend, double smear_t,
                             const Lanes& su, const Lanes& sv, const Lanes& sx, const Lanes& sy,
                             const Lanes& isx, const Lanes& isy, const ModelLanes& m, Lanes* g) {
  Lanes x, y, a00, a01, a10, a11;
  Load(&pixels.x[k0], x);
  Load(&pixels.y[k0], y);
  Load(&scratch.a00[k0], a00);
  Load(&scratch.a01[k0], a01);
  Load(&scratch.a10[k0], a10);
  Load(&scratch.a11[k0], a11);
  const Lanes wu = m.du * -isx, wsx = m.dsx * -isx;
  const Lanes wv = m.dv * -isy, wsy = m.dsy * -isy;
  // ∂W/∂h at this pixel: ∂s/∂h = −A ∂x/∂h|s with x = (h0 su + h1 sv + h2, h3 su + h4 sv + h5)
  // / (h6 su + h7 sv + 1).
  // With a bend, x = (H s̃ + z g)_xy / ω: the same form with ω for the flat w.
  const Lanes ex = -(wu * a00 + wv * a10), ey = -(wu * a01 + wv * a11);
  Lanes iwh;
  if constexpr (S == kBentShape) {
    Lanes om;
    Load(&scratch.om[k0], om);
    iwh = 1.0 / om;
  } else {
    iwh = 1.0 / (h6 * su + h7 * sv + 1.0);
  }
  const Lanes fx = ex * iwh, fy = ey * iwh, fz = -(ex * x + ey * y) * iwh;
  // The plane point H sees: s, or s' on a bent tag.
  Lanes pu = su, pv = sv;
  if constexpr (S == kBentShape) {
    const Lanes u = su - bend.half, w = sv - bend.half;
    const Lanes bu = bend.b0 * u + bend.b1 * w, bv = bend.b1 * u + bend.b2 * w;
    const Lanes q6 = (u * bu + w * bv) / 6.0;
    pu = su - q6 * bu;
    pv = sv - q6 * bv;
  }
  g[0] = fx * pu;
  g[1] = fx * pv;
  g[2] = fx;
  g[3] = fy * pu;
  g[4] = fy * pv;
  g[5] = fy;
  g[6] = fz * pu;
  g[7] = fz * pv;
  g[8] = dsigma * (sx * wsx + sy * wsy);
  if constexpr (S == kSmearShape) {
    // ∂W/∂x = −(ex, ey); the sample sees the pattern at x − t b.
    g[9] = smear_t * ex;
    g[10] = smear_t * ey;
  }
  if constexpr (S == kBentShape) {
    // g follows H: ∂X̃/∂h_j also holds z ∂g/∂h_j.
    const Lanes u = su - bend.half, w = sv - bend.half;
    const Lanes q = bend.b0 * u * u + 2.0 * bend.b1 * u * w + bend.b2 * w * w;
    const Lanes z = 0.5 * q - ((bend.b0 + bend.b2) / 24.0) * q * q;
    for (int j = 0; j < 8; ++j) {
      g[j] += z * (fx * bend.dg[j][0] + fy * bend.dg[j][1] + fz * bend.dg[j][2]);
    }
  }
  if constexpr (S == kBentShape) {
    // ∂x/∂b_k ≈ ∂z/∂b_k (g_xy − x g_z) / ω, with ∂z/∂b ≈ (u²/2, u v, v²/2) (the higher-order
    // terms of the wrap left out of the derivatives, not of the model).
    const Lanes u = su - bend.half, w = sv - bend.half;
    const Lanes gb = fx * bend.gx + fy * bend.gy + fz * bend.gz;
    g[9] = gb * (0.5 * u * u);
    g[10] = gb * (u * w);
    g[11] = gb * (0.5 * w * w);
  }
}

// Adds the lane group at pixel k0 (its model W and derivative row g) to the lane sums `acc`
// (Layout<S>: the sums listed there). Padding lanes get weight 0 in every sum.
template <int S>
KT_PASS_INLINE void AccumulateRow(const PixelSet& pixels, int k0, const Lanes* g_in,
                                  const Lanes& W_in, Lanes* acc) {
  using L = Layout<S>;
  Lanes v, weight;
  Load(&pixels.value[k0], v);
  for (int l = 0; l < kLanes; ++l) weight[l] = k0 + l < pixels.count ? 1.0 : 0.0;
  Lanes g[S];
  for (int a = 0; a < S; ++a) g[a] = g_in[a] * weight;
  const Lanes W = W_in * weight;
  v *= weight;
  int e = 0;
  for (int a = 0; a < S; ++a) {
    for (int b = 0; b <= a; ++b, ++e) acc[e] += g[a] * g[b];
  }
  for (int a = 0; a < S; ++a) {
    acc[L::kSumG + a] += g[a];
    acc[L::kSumGW + a] += g[a] * W;
    acc[L::kSumGV + a] += g[a] * v;
  }
  acc[L::kSumN] += weight;
  acc[L::kSumN + 1] += W;
  acc[L::kSumN + 2] += W * W;
  acc[L::kSumN + 3] += v;
  acc[L::kSumN + 4] += v * W;
  acc[L::kSumN + 5] += v * v;
}

// The pass's sums from its lane sums (Layout<Z>::kSums entries, kLanes lanes each). Returns false
// when they are not finite.
template <int Z>
KT_PASS_INLINE bool ReduceSums(const Lanes* acc, PassSums<Z>* sums) {
  static_assert(kLanes == 4, "the lane sums below add 4 lanes");
  using L = Layout<Z>;
  double total[L::kSums];
  for (int s = 0; s < L::kSums; ++s) {
    total[s] = (acc[s][0] + acc[s][1]) + (acc[s][2] + acc[s][3]);
  }
  PassSums<Z>& S = *sums;
  int e = 0;
  for (int a = 0; a < Z; ++a) {
    for (int b = 0; b <= a; ++b, ++e) S.gg(a, b) = S.gg(b, a) = total[e];
    S.g(a) = total[L::kSumG + a];
    S.gw(a) = total[L::kSumGW + a];
    S.gv(a) = total[L::kSumGV + a];
  }
  S.n = total[L::kSumN];
  S.w = total[L::kSumN + 1];
  S.ww = total[L::kSumN + 2];
  S.v = total[L::kSumN + 3];
  S.vw = total[L::kSumN + 4];
  S.vv = total[L::kSumN + 5];
  return std::isfinite(S.vv) && S.gg.allFinite();
}

// The fit of one tag: padded cell grid (white outside the pattern) and its vertex differences,
// on the stack.
class Fit {
 public:
  explicit Fit(const TagCellPattern& p) : n_(p.width_at_border) {
    const int b = (p.total_width - p.width_at_border) / 2;
    np_ = p.total_width + 2 * kPad;
    off_ = b + kPad;
    lo_k_ = -off_ + 1;
    hi_k_ = np_ - off_ - 1;
    std::fill(std::begin(cells_), std::end(cells_), 1.0);
    for (int r = 0; r < p.total_width; ++r) {
      for (int c = 0; c < p.total_width; ++c) {
        cells_[(r + kPad) * kMaxPadded + c + kPad] = p.white[r * p.total_width + c];
      }
    }
    std::fill(std::begin(vertex_), std::end(vertex_), 0.0);
    for (int r = 1; r < np_; ++r) {
      for (int c = 1; c < np_; ++c) {
        vertex_[r * (kMaxPadded + 1) + c] =
            Cell(c - 1, r - 1) - Cell(c, r - 1) - Cell(c - 1, r) + Cell(c, r);
      }
    }
  }

  int n() const { return n_; }

  // One pass over `pixels` at homography H (pattern → image, H(2,2) = 1; G = H⁻¹) and blur σ:
  // fills `sums`. Returns false when a pixel's blur footprint is too wide or the geometry
  // degenerate. `scratch` receives the per-pixel values (reused between calls). PassBent: the
  // tag's surface bent as `bend` says, and the bend's derivatives in the sums.
  KT_PASS_CLONES bool Pass(const Eigen::Matrix3d& H, const Eigen::Matrix3d& G, double sigma,
                           const PixelSet& pixels, PassSums<kFlatShape>* sums,
                           Scratch* scratch) const {
    return PassBody<kFlatShape>(H, G, sigma, BendPass(), pixels, sums, scratch);
  }
  KT_PASS_CLONES bool PassBent(const Eigen::Matrix3d& H, const Eigen::Matrix3d& G, double sigma,
                               const BendPass& bend, const PixelSet& pixels,
                               PassSums<kBentShape>* sums, Scratch* scratch) const {
    return PassBody<kBentShape>(H, G, sigma, bend, pixels, sums, scratch);
  }
  // PassSmeared: the pattern smeared by the blur vector (bx, by) (px): the mean of the model over
  // pixels.smear_samples positions x − t b, t = (k + 0.5)/samples − 0.5 (the middle one last, so
  // that the scratch's pattern positions are the pixels' own), and the derivatives with respect
  // to b in the sums; scratch->w holds the mean model.
  KT_PASS_CLONES bool PassSmeared(const Eigen::Matrix3d& H, const Eigen::Matrix3d& G, double sigma,
                                  double bx, double by, const PixelSet& pixels,
                                  PassSums<kSmearShape>* sums, Scratch* scratch) const {
    constexpr int S = kSmearShape;
    *sums = PassSums<S>();
    const int padded = pixels.padded, ns = pixels.smear_samples;
    scratch->Reserve(padded);
    scratch->rows.assign(static_cast<std::size_t>(S + 1) * padded, 0.0);
    PixelSet& moved = scratch->moved;
    moved.count = 0;
    moved.Reserve(padded);
    moved.count = pixels.count;
    moved.padded = padded;
    const double se2 = sigma * sigma + 1.0 / 12.0;
    for (int j = 0; j < ns; ++j) {
      const int k = (j + ns / 2 + 1) % ns;  // the middle sample (k = ns / 2) last
      const double t = (k + 0.5) / ns - 0.5;
      for (int i = 0; i < padded; ++i) {
        moved.x[i] = pixels.x[i] - t * bx;
        moved.y[i] = pixels.y[i] - t * by;
      }
      int nbx = 2, nby = 2;
      if (!Footprints(G, se2, moved, scratch, nbx, nby) || !BoundsFit(nbx, nby)) return false;
      ModelSums<S>(H, sigma / se2, BendPass(), t, 1.0 / ns, nbx, nby, moved, scratch, nullptr);
    }
    Lanes acc[Layout<S>::kSums] = {};
    const double* w = &scratch->rows[static_cast<std::size_t>(S) * padded];
    for (int k0 = 0; k0 < padded; k0 += kLanes) {
      Lanes g[S], W;
      for (int a = 0; a < S; ++a)
        Load(&scratch->rows[static_cast<std::size_t>(a) * padded + k0], g[a]);
      Load(&w[k0], W);
      Store(W, &scratch->w[k0]);
      AccumulateRow<S>(pixels, k0, g, W, acc);
    }
    return ReduceSums<S>(acc, sums);
  }

 private:
  // Whether nbx × nby cell bounds per pixel fit the pass (kMaxBounds) and the padded grid.
  KT_PASS_INLINE bool BoundsFit(int nbx, int nby) const {
    return nbx <= kMaxBounds && nby <= kMaxBounds && nbx <= hi_k_ - lo_k_ + 1 &&
           nby <= hi_k_ - lo_k_ + 1;
  }

  template <int S>
  KT_PASS_INLINE bool PassBody(const Eigen::Matrix3d& H, const Eigen::Matrix3d& G, double sigma,
                               const BendPass& bend, const PixelSet& pixels, PassSums<S>* sums,
                               Scratch* scratch) const {
    *sums = PassSums<S>();
    scratch->Reserve(pixels.padded);
    const double se2 = sigma * sigma + 1.0 / 12.0;
    // Phase 1: each pixel's pattern position, local affine map and blur footprint. Phase 2 then
    // runs every pixel with the same (largest) number of cell bounds, so that its loops have
    // one trip count per pass (the extra bounds lie beyond 3.2 σ and only make the truncation
    // of the Gaussian smaller).
    int nbx = 2, nby = 2;
    const bool inside = S == kBentShape ? BentFootprints(H, G, bend, se2, pixels, scratch, nbx, nby)
                                        : Footprints(G, se2, pixels, scratch, nbx, nby);
    if (!inside || !BoundsFit(nbx, nby)) return false;
    Lanes acc[Layout<S>::kSums] = {};
    ModelSums<S>(H, sigma / se2, bend, 0.0, 1.0, nbx, nby, pixels, scratch, acc);
    return ReduceSums<S>(acc, sums);
  }

  // Phase 1 of Pass, over every pixel (padding included): stores in `scratch` the pattern position
  // (su, sv), ∂s/∂x (a00 … a11), the blur footprint in cells (σ_u, σ_v, correlation ρ in
  // [−0.9, 0.9] or NaN) for an image blur variance se2 (px²), and the first cell bounds of the
  // 3.2 σ footprint; raises nbx, nby to at least the bounds across the widest footprint. Returns
  // false when a footprint is degenerate (w ≈ 0, NaN) or leaves the padded grid.
  KT_PASS_INLINE bool Footprints(const Eigen::Matrix3d& G, double se2, const PixelSet& pixels,
                                 Scratch* scratch, int& nbx, int& nby) const {
    const int padded = pixels.padded;
    const double g00 = G(0, 0), g01 = G(0, 1), g02 = G(0, 2), g10 = G(1, 0), g11 = G(1, 1),
                 g12 = G(1, 2), g20 = G(2, 0), g21 = G(2, 1), g22 = G(2, 2);
    bool inside = true;
    for (int k0 = 0; k0 < padded; k0 += kLanes) {
      Lanes x, y;
      Load(&pixels.x[k0], x);
      Load(&pixels.y[k0], y);
      const Lanes wv = g20 * x + g21 * y + g22;
      const Lanes iw = 1.0 / wv;
      const Lanes su = (g00 * x + g01 * y + g02) * iw;
      const Lanes sv = (g10 * x + g11 * y + g12) * iw;
      const Lanes a00 = (g00 - su * g20) * iw, a01 = (g01 - su * g21) * iw;
      const Lanes a10 = (g10 - sv * g20) * iw, a11 = (g11 - sv * g21) * iw;
      StoreFootprint(k0, wv, su, sv, a00, a01, a10, a11, se2, scratch, inside, nbx, nby);
    }
    return inside;
  }

  // Stores the pattern position (su, sv) and ∂s/∂x (a00 … a11) of the lane group at pixel k0 with
  // its blur footprint in cells for an image blur variance se2 (σ_u, σ_v, correlation ρ clamped
  // to [−0.9, 0.9], a NaN staying NaN) and the footprint's first cell bounds (CellBounds, w the
  // pixels' homogeneous depth).
  KT_PASS_INLINE void StoreFootprint(int k0, const Lanes& w, const Lanes& su, const Lanes& sv,
                                     const Lanes& a00, const Lanes& a01, const Lanes& a10,
                                     const Lanes& a11, double se2, Scratch* scratch, bool& inside,
                                     int& nbx, int& nby) const {
    const Lanes zero = {};
    const Lanes qx = se2 * (a00 * a00 + a01 * a01), qy = se2 * (a10 * a10 + a11 * a11);
    Lanes sx, sy;
    for (int l = 0; l < kLanes; ++l) {
      sx[l] = std::sqrt(qx[l]);
      sy[l] = std::sqrt(qy[l]);
    }
    const Lanes cr = se2 * (a00 * a10 + a01 * a11) / (sx * sy);
    const Lanes cr_top = 0.9 < cr ? zero + 0.9 : cr;
    const Lanes rho = cr < -0.9 ? zero - 0.9 : cr_top;
    LaneInts kx0, ky0;
    CellBounds(w, su, sv, sx, sy, kx0, ky0, inside, nbx, nby);
    Store(su, &scratch->su[k0]);
    Store(sv, &scratch->sv[k0]);
    Store(a00, &scratch->a00[k0]);
    Store(a01, &scratch->a01[k0]);
    Store(a10, &scratch->a10[k0]);
    Store(a11, &scratch->a11[k0]);
    Store(sx, &scratch->sx[k0]);
    Store(sy, &scratch->sy[k0]);
    Store(rho, &scratch->rho[k0]);
    std::memcpy(&scratch->kx0[k0], &kx0, sizeof kx0);
    std::memcpy(&scratch->ky0[k0], &ky0, sizeof ky0);
  }

  // Footprints for a bent tag: each pixel's pattern position s solves H s̃ + z(s) g = ω x̃ (x̃ =
  // (x, y, 1)), by fixed-point steps from the flat one, s̃ = ω G x̃ − z G g with ω = (1 + z (G g)_z)
  // / (G x̃)_z; ∂s/∂x = J⁻¹ with J = ∂x/∂s = ((H + g ∇zᵀ)_xy − x (H + g ∇zᵀ)_z) / ω (columns su,
  // sv); ω goes to scratch->om. Otherwise as Footprints.
  KT_PASS_INLINE bool BentFootprints(const Eigen::Matrix3d& H, const Eigen::Matrix3d& G,
                                     const BendPass& bend, double se2, const PixelSet& pixels,
                                     Scratch* scratch, int& nbx, int& nby) const {
    const int padded = pixels.padded;
    const double g00 = G(0, 0), g01 = G(0, 1), g02 = G(0, 2), g10 = G(1, 0), g11 = G(1, 1),
                 g12 = G(1, 2), g20 = G(2, 0), g21 = G(2, 1), g22 = G(2, 2);
    const Eigen::Vector3d gb = G * Eigen::Vector3d(bend.gx, bend.gy, bend.gz);
    const double bx = gb.x(), by = gb.y(), bz = gb.z();
    const double b0 = bend.b0, b1 = bend.b1, b2 = bend.b2, half = bend.half;
    const double trace24 = (b0 + b2) / 24.0;
    bool inside = true;
    for (int k0 = 0; k0 < padded; k0 += kLanes) {
      Lanes x, y;
      Load(&pixels.x[k0], x);
      Load(&pixels.y[k0], y);
      const Lanes ax = g00 * x + g01 * y + g02, ay = g10 * x + g11 * y + g12;
      const Lanes az = g20 * x + g21 * y + g22;
      const Lanes iaz = 1.0 / az;
      Lanes su = ax * iaz, sv = ay * iaz, om = iaz;
      for (int it = 0; it < kBendSteps; ++it) {
        // s' = ω G x̃ − z G g at the current s, then s = s' + (q/6) B u.
        const Lanes u = su - half, v = sv - half;
        const Lanes bu = b0 * u + b1 * v, bv = b1 * u + b2 * v;
        const Lanes q = u * bu + v * bv;
        const Lanes z = 0.5 * q - trace24 * q * q;
        om = (1.0 + z * bz) * iaz;
        su = om * ax - z * bx + (q / 6.0) * bu;
        sv = om * ay - z * by + (q / 6.0) * bv;
      }
      // J = ∂x/∂s = ∂x/∂X̃ (H ∂s'/∂s + g ∇zᵀ), ∂s'/∂s = I − (2 B u (B u)ᵀ + q B)/6,
      // ∇z = (1 − tr(B) q/6) B u.
      const Lanes u = su - half, v = sv - half;
      const Lanes bu = b0 * u + b1 * v, bv = b1 * u + b2 * v;
      const Lanes q = u * bu + v * bv;
      const Lanes dz = 1.0 - (4.0 * trace24) * q;
      const Lanes zu = dz * bu, zv = dz * bv;
      const Lanes p00 = 1.0 - (2.0 * bu * bu + q * b0) / 6.0;
      const Lanes p01 = -(2.0 * bu * bv + q * b1) / 6.0;
      const Lanes p11 = 1.0 - (2.0 * bv * bv + q * b2) / 6.0;
      const Lanes iom = 1.0 / om;
      const Lanes dxu = H(0, 0) * p00 + H(0, 1) * p01 + bend.gx * zu;
      const Lanes dyu = H(1, 0) * p00 + H(1, 1) * p01 + bend.gy * zu;
      const Lanes dzu = H(2, 0) * p00 + H(2, 1) * p01 + bend.gz * zu;
      const Lanes dxv = H(0, 0) * p01 + H(0, 1) * p11 + bend.gx * zv;
      const Lanes dyv = H(1, 0) * p01 + H(1, 1) * p11 + bend.gy * zv;
      const Lanes dzv = H(2, 0) * p01 + H(2, 1) * p11 + bend.gz * zv;
      const Lanes j00 = (dxu - x * dzu) * iom, j01 = (dxv - x * dzv) * iom;
      const Lanes j10 = (dyu - y * dzu) * iom, j11 = (dyv - y * dzv) * iom;
      const Lanes idet = 1.0 / (j00 * j11 - j01 * j10);
      const Lanes a00 = j11 * idet, a01 = -j01 * idet, a10 = -j10 * idet, a11 = j00 * idet;
      StoreFootprint(k0, om, su, sv, a00, a01, a10, a11, se2, scratch, inside, nbx, nby);
      Store(om, &scratch->om[k0]);
    }
    return inside;
  }

  // The 3.2 σ footprints of a group of lanes centred at (su, sv) (cells; σ_u = sx, σ_v = sy; wv the
  // homogeneous w of the pixels): their first cell bounds go to kx0, ky0 (0 in a lane whose
  // footprint is degenerate); `inside` is cleared when a footprint is degenerate (w ≈ 0, NaN) or
  // leaves the padded grid; nbx, nby are raised to the widest footprint (bounds).
  KT_PASS_INLINE void CellBounds(const Lanes& wv, const Lanes& su, const Lanes& sv, const Lanes& sx,
                                 const Lanes& sy, LaneInts& kx0, LaneInts& ky0, bool& inside,
                                 int& nbx, int& nby) const {
    const Lanes zero = {};
    // The footprint's bounds, as std::max(·, −1e6) and std::min(·, 1e6): footprints beyond the
    // padded grid fail below; the clamps and the test before converting keep the conversions in
    // the int range (a NaN footprint fails the test).
    const Lanes ux0r = su - 3.2 * sx, ux1r = su + 3.2 * sx;
    const Lanes uy0r = sv - 3.2 * sy, uy1r = sv + 3.2 * sy;
    const Lanes ux0 = ux0r < -1e6 ? zero - 1e6 : ux0r, ux1 = 1e6 < ux1r ? zero + 1e6 : ux1r;
    const Lanes uy0 = uy0r < -1e6 ? zero - 1e6 : uy0r, uy1 = 1e6 < uy1r ? zero + 1e6 : uy1r;
    const auto ordered = ((wv > 1e-12) | (wv < -1e-12)) & (ux0 <= ux1) & (uy0 <= uy1);
    LaneInts kx1, ky1;
    FloorLanes(ordered ? ux0 : zero, kx0);
    FloorLanes(ordered ? uy0 : zero, ky0);
    CeilLanes(ordered ? ux1 : zero, kx1);
    CeilLanes(ordered ? uy1 : zero, ky1);
    for (int l = 0; l < kLanes; ++l) {
      inside = inside & (ordered[l] != 0) & (kx0[l] >= lo_k_) & (ky0[l] >= lo_k_) &
               (kx1[l] <= hi_k_) & (ky1[l] <= hi_k_);
      nbx = std::max(nbx, kx1[l] - kx0[l] + 1);
      nby = std::max(nby, ky1[l] - ky0[l] + 1);
    }
  }

  // Phase 2 of Pass, kLanes pixels at a time with nbx × nby cell bounds each (neither above
  // kMaxBounds nor the bounds of the padded grid): the model W of every pixel (stored in
  // scratch->w) and its derivatives, added to the lane sums `acc` (kSums entries). H is the pass's
  // homography, dsigma = σ / (σ² + 1/12) (1/px). For S = kSmearShape, one sample of a smeared
  // pass (at t along the smear, weight smear_w): the model and its derivative row, times smear_w,
  // are added to scratch->rows instead (acc unused).
  template <int S>
  KT_PASS_INLINE void ModelSums(const Eigen::Matrix3d& H, double dsigma, const BendPass& bend,
                                double smear_t, double smear_w, int nbx, int nby,
                                const PixelSet& pixels, Scratch* scratch, Lanes* acc) const {
    const int padded = pixels.padded;
    const NormalTable& tab = Table();
    constexpr int nv = kMaxPadded + 1;
    const double h6 = H(2, 0), h7 = H(2, 1);
    BoundValues bx, by;
    const int kx_last = hi_k_ - nbx + 1, ky_last = hi_k_ - nby + 1;
    for (int k0 = 0; k0 < padded; k0 += kLanes) {
      Lanes su, sv, sx, sy, rho;
      Load(&scratch->su[k0], su);
      Load(&scratch->sv[k0], sv);
      Load(&scratch->sx[k0], sx);
      Load(&scratch->sy[k0], sy);
      Load(&scratch->rho[k0], rho);
      const Lanes isx = 1.0 / sx, isy = 1.0 / sy;
      // The window of nbx × nby bounds, shifted inward where it would leave the padded grid.
      int cell0[kLanes], vertex0[kLanes];
      Lanes fkx, fky;
      for (int l = 0; l < kLanes; ++l) {
        const int kx0 = std::min(scratch->kx0[k0 + l], kx_last);
        const int ky0 = std::min(scratch->ky0[k0 + l], ky_last);
        fkx[l] = kx0;
        fky[l] = ky0;
        cell0[l] = (ky0 + off_) * kMaxPadded + kx0 + off_;
        vertex0[l] = (ky0 + off_) * nv + kx0 + off_;
      }
      EvalBounds(tab, fkx, su, isx, nbx, bx);
      EvalBounds(tab, fky, sv, isy, nby, by);
      ModelLanes m;
      SeparableModel(cell0, bx, by, nbx, nby, m);
      AddCorrelation(vertex0, rho, bx, by, nbx, nby, m.w);
      Lanes g[S];
      PixelRow<S>(pixels, *scratch, k0, h6, h7, dsigma, bend, smear_t, su, sv, sx, sy, isx, isy, m,
                  g);
      if constexpr (S == kSmearShape) {
        double* rows = scratch->rows.data();
        for (int a = 0; a <= S; ++a) {
          double* r = &rows[static_cast<std::size_t>(a) * padded + k0];
          Lanes sum;
          Load(r, sum);
          sum += smear_w * (a < S ? g[a] : m.w);
          Store(sum, r);
        }
      } else {
        Store(m.w, &scratch->w[k0]);
        AccumulateRow<S>(pixels, k0, g, m.w, acc);
      }
    }
  }

  // The separable part of the model of a group of lanes, W = Σ_j my_j Σ_i c_ij mx_i (cell masses
  // mx_i = Φ(h_{i+1}) − Φ(h_i), my_j likewise in k), over the window of cells starting at cell0
  // (each lane's index into cells_), and its bound sums (see ModelLanes).
  KT_PASS_INLINE void SeparableModel(const int* cell0, const BoundValues& bx, const BoundValues& by,
                                     int nbx, int nby, ModelLanes& m) const {
    Lanes Mx[kMaxBounds], Dx[kMaxBounds], Sx[kMaxBounds];
    for (int i = 0; i + 1 < nbx; ++i) {
      Mx[i] = bx.c[i + 1] - bx.c[i];
      Dx[i] = bx.p[i + 1] - bx.p[i];
      Sx[i] = bx.p[i + 1] * bx.h[i + 1] - bx.p[i] * bx.h[i];
    }
    Lanes W = {}, dWu = {}, dWv = {}, dWsx = {}, dWsy = {};
    for (int j = 0; j + 1 < nby; ++j) {
      Lanes R = {}, Du = {}, Ds = {};
      const double* row = &cells_[j * kMaxPadded];
      for (int i = 0; i + 1 < nbx; ++i) {
        const Lanes c = {row[cell0[0] + i], row[cell0[1] + i], row[cell0[2] + i],
                         row[cell0[3] + i]};
        R += c * Mx[i];
        Du += c * Dx[i];
        Ds += c * Sx[i];
      }
      const Lanes my = by.c[j + 1] - by.c[j];
      W += my * R;
      dWu += my * Du;
      dWsx += my * Ds;
      dWv += (by.p[j + 1] - by.p[j]) * R;
      dWsy += (by.p[j + 1] * by.h[j + 1] - by.p[j] * by.h[j]) * R;
    }
    m.w = W;
    m.du = dWu;
    m.dv = dWv;
    m.dsx = dWsx;
    m.dsy = dWsy;
  }

  // Correlation (tetrachoric series of the bivariate normal CDF at every grid vertex, to ρ⁴):
  // Σ_j φ(k_j) Σ_i d_ij φ(h_i) [ρ + ρ²/2 He1(h) He1(k) + ρ³/6 He2 He2 + ρ⁴/24 He3 He3], added to W,
  // over the window of vertices starting at vertex0 (each lane's index into vertex_).
  // For |ρ| < kLowRho the ρ³ and ρ⁴ terms are dropped: |He2·φ| ≤ 0.4 and the vertex weights of
  // a footprint sum to ≤ 4 in magnitude, so they change W by < 4 · 0.16 · 0.1³/6 ≈ 1e-4
  // (0.02 DN at 200 DN contrast). A lane with ρ = 0 adds exact zeros; the ρ³ and ρ⁴ sums are
  // formed when a lane needs them, with zero weights in the other lanes.
  KT_PASS_INLINE void AddCorrelation(const int* vertex0, const Lanes& rho, const BoundValues& bx,
                                     const BoundValues& by, int nbx, int nby, Lanes& W) const {
    const auto nonzero = rho != 0.0;
    const auto high = (rho >= kLowRho) | (rho <= -kLowRho);  // |ρ| ≥ kLowRho
    if (!(nonzero[0] | nonzero[1] | nonzero[2] | nonzero[3])) return;
    const Lanes r1 = rho, r2 = rho * rho / 2.0;
    Lanes P1[kMaxBounds];
    for (int i = 0; i < nbx; ++i) P1[i] = bx.p[i] * bx.h[i];
    Lanes corr = {};
    if (!(high[0] | high[1] | high[2] | high[3])) {
      CorrelationLow(vertex0, r1, r2, bx, by, P1, nbx, nby, corr);
    } else {
      const Lanes zero = {};
      const Lanes r3 = high ? rho * rho * rho / 6.0 : zero;
      const Lanes r4 = high ? rho * rho * rho * rho / 24.0 : zero;
      CorrelationHigh(vertex0, r1, r2, r3, r4, bx, by, P1, nbx, nby, corr);
    }
    W += corr;
  }

  // The correlation series to ρ² (coefficients r1 = ρ, r2 = ρ²/2; P1_i = φ(h_i) h_i), into corr.
  KT_PASS_INLINE void CorrelationLow(const int* vertex0, const Lanes& r1, const Lanes& r2,
                                     const BoundValues& bx, const BoundValues& by, const Lanes* P1,
                                     int nbx, int nby, Lanes& corr) const {
    constexpr int nv = kMaxPadded + 1;
    for (int j = 0; j < nby; ++j) {
      Lanes s0 = {}, s1 = {};
      const double* row = &vertex_[j * nv];
      for (int i = 0; i < nbx; ++i) {
        const Lanes d = {row[vertex0[0] + i], row[vertex0[1] + i], row[vertex0[2] + i],
                         row[vertex0[3] + i]};
        s0 += d * bx.p[i];
        s1 += d * P1[i];
      }
      corr += by.p[j] * (r1 * s0 + r2 * by.h[j] * s1);
    }
  }

  // The correlation series to ρ⁴ (coefficients r1 … r4 = ρ, ρ²/2, ρ³/6, ρ⁴/24, the last two 0 in
  // lanes with |ρ| < kLowRho; P1_i = φ(h_i) h_i), into corr.
  KT_PASS_INLINE void CorrelationHigh(const int* vertex0, const Lanes& r1, const Lanes& r2,
                                      const Lanes& r3, const Lanes& r4, const BoundValues& bx,
                                      const BoundValues& by, const Lanes* P1, int nbx, int nby,
                                      Lanes& corr) const {
    constexpr int nv = kMaxPadded + 1;
    Lanes P2[kMaxBounds], P3[kMaxBounds];
    for (int i = 0; i < nbx; ++i) {
      const Lanes h = bx.h[i];
      P2[i] = bx.p[i] * (h * h - 1.0);
      P3[i] = bx.p[i] * (h * h * h - 3.0 * h);
    }
    for (int j = 0; j < nby; ++j) {
      Lanes s0 = {}, s1 = {}, s2 = {}, s3 = {};
      const double* row = &vertex_[j * nv];
      for (int i = 0; i < nbx; ++i) {
        const Lanes d = {row[vertex0[0] + i], row[vertex0[1] + i], row[vertex0[2] + i],
                         row[vertex0[3] + i]};
        s0 += d * bx.p[i];
        s1 += d * P1[i];
        s2 += d * P2[i];
        s3 += d * P3[i];
      }
      const Lanes kk = by.h[j];
      corr += by.p[j] * (r1 * s0 + r2 * kk * s1 + r3 * (kk * kk - 1.0) * s2 +
                         r4 * (kk * kk * kk - 3.0 * kk) * s3);
    }
  }
  double Cell(int c, int r) const { return cells_[r * kMaxPadded + c]; }

  int n_ = 0, np_ = 0, off_ = 0, lo_k_ = 0, hi_k_ = 0;
  double cells_[kMaxPadded * kMaxPadded];
  double vertex_[(kMaxPadded + 1) * (kMaxPadded + 1)];
};

// Adds to `pixels` the pixels of rows ya…yb, columns xa…xb whose blur footprint (2.5 se, in cells
// through the local affine map of G = H⁻¹), widened by ± (hx, hy) px (half a smear), stays inside
// the pattern and its border of b cells around the n × n square. Coordinates relative to the
// origin (ox, oy); kLanes pixels at a time.
KT_PASS_CLONES void SelectPixels(const std::uint8_t* gray, int stride, const Eigen::Matrix3d& G,
                                 double ox, double oy, int xa, int xb, int ya, int yb, double se,
                                 double hx, double hy, double b, int n, PixelSet* pixels) {
  const double g00 = G(0, 0), g01 = G(0, 1), g02 = G(0, 2), g10 = G(1, 0), g11 = G(1, 1),
               g12 = G(1, 2), g20 = G(2, 0), g21 = G(2, 1), g22 = G(2, 2);
  const double reach = 2.5 * se, lo = -b, hi = n + b;
  if (xb < xa || yb < ya) return;
  pixels->Reserve((xb - xa + 1) * (yb - ya + 1));
  double* const px = pixels->x.data();
  double* const py = pixels->y.data();
  double* const pv = pixels->value.data();
  int count = pixels->count;
  for (int y = ya; y <= yb; ++y) {
    const std::uint8_t* row = gray + static_cast<std::ptrdiff_t>(y) * stride;
    const double yr = y - oy;
    for (int x = xa; x <= xb; x += kLanes) {
      Lanes xr;  // lanes beyond xb are computed and dropped
      for (int l = 0; l < kLanes; ++l) xr[l] = (x + l) - ox;
      const Lanes wv = g20 * xr + g21 * yr + g22;
      const Lanes su = (g00 * xr + g01 * yr + g02) / wv;
      const Lanes sv = (g10 * xr + g11 * yr + g12) / wv;
      const Lanes a00 = (g00 - su * g20) / wv, a01 = (g01 - su * g21) / wv;
      const Lanes a10 = (g10 - sv * g20) / wv, a11 = (g11 - sv * g21) / wv;
      const Lanes qx = a00 * a00 + a01 * a01, qy = a10 * a10 + a11 * a11;
      const Lanes smear_u = a00 * hx + a01 * hy, smear_v = a10 * hx + a11 * hy;
      Lanes mx, my;
      for (int l = 0; l < kLanes; ++l) {
        mx[l] = reach * std::sqrt(qx[l]) + std::abs(smear_u[l]);
        my[l] = reach * std::sqrt(qy[l]) + std::abs(smear_v[l]);
      }
      const auto out = (su < lo + mx) | (su > hi - mx) | (sv < lo + my) | (sv > hi - my);
      for (int l = 0; l < kLanes && x + l <= xb; ++l) {  // written always, kept when inside
        px[count] = xr[l];
        py[count] = yr;
        pv[count] = row[x + l];
        count += out[l] ? 0 : 1;
      }
    }
  }
  pixels->count = count;
}

// The geometry of one parameter vector: H, G, ∂h/∂q (columns i = 0…7) and, for a bent tag, its
// bend: the coefficients p(9 … 11) (1/cells) and g, the image of the tag plane's normal at H's
// scale (one cell along the normal moves the homogeneous image point by g).
struct Geometry {
  Eigen::Matrix3d H, G;
  Eigen::Matrix<double, 8, 8> dh_dq;
  BendPass bend;
  Eigen::Vector2d smear = Eigen::Vector2d::Zero();  // a smeared tag's blur vector p(9, 10), px
};

// The pinhole camera matrix of a fit (pixels relative to the fit's origin).
struct FitCamera {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d K_inv = Eigen::Matrix3d::Identity();
};

// The camera matrix K of the image moved to a fit's origin (ox, oy).
FitCamera CameraAt(const Eigen::Matrix3d& K, double ox, double oy) {
  FitCamera cam;
  cam.K = K;
  cam.K(0, 2) -= ox;
  cam.K(1, 2) -= oy;
  cam.K_inv = cam.K.inverse();
  return cam;
}

// Image corners into a parameter vector's p(0 … 7), relative to the origin (ox, oy).
template <typename V>
void SetCorners(const std::array<Eigen::Vector2d, 4>& corners, double ox, double oy, V* p) {
  for (int k = 0; k < 4; ++k) {
    (*p)(2 * k) = corners[k].x() - ox;
    (*p)(2 * k + 1) = corners[k].y() - oy;
  }
}

// g of a bent tag: with M = K⁻¹ H = μ [c r1, c r2, ·] (c the cell size, r1, r2 the plane's axes),
// the normal r3 = r1 × r2 at H's scale is μ c r3 = (m0 × m1) / (μ c), μ's sign that of the tag
// centre's depth. False when the geometry is degenerate.
bool NormalImage(const FitCamera& cam, const Eigen::Matrix3d& H, double n, BendPass* bend) {
  const Eigen::Matrix3d M = cam.K_inv * H;
  const Eigen::Vector3d m0 = M.col(0), m1 = M.col(1);
  const double depth = (M * Eigen::Vector3d(0.5 * n, 0.5 * n, 1.0)).z();
  const double scale = std::sqrt(m0.norm() * m1.norm());
  if (!(scale > 0.0) || depth == 0.0 || !std::isfinite(depth)) return false;
  const Eigen::Vector3d g = cam.K * m0.cross(m1) / (depth > 0.0 ? scale : -scale);
  bend->gx = g.x();
  bend->gy = g.y();
  bend->gz = g.z();
  bend->half = 0.5 * n;
  return g.allFinite();
}

template <int S>
bool MakeGeometry(double n, const Vec<S>& p, const FitCamera& cam, Geometry* geo) {
  std::array<Eigen::Matrix3d, 8> dH;
  if (!SquareToQuad(n, p.data(), &geo->H, &dH) || !InverseOf(geo->H, &geo->G)) return false;
  for (int i = 0; i < 8; ++i) {
    for (int r = 0; r < 8; ++r) geo->dh_dq(r, i) = dH[i](r / 3, r % 3);
  }
  geo->bend = BendPass();
  if constexpr (S == kBentShape) {
    if (!NormalImage(cam, geo->H, n, &geo->bend)) return false;
    // ∂g/∂h by central differences (g is a smooth function of H's entries).
    for (int j = 0; j < 8; ++j) {
      const double eps = 1e-6 * (std::abs(geo->H(j / 3, j % 3)) + 1e-3);
      BendPass lo, hi;
      Eigen::Matrix3d Hl = geo->H, Hh = geo->H;
      Hl(j / 3, j % 3) -= eps;
      Hh(j / 3, j % 3) += eps;
      if (!NormalImage(cam, Hl, n, &lo) || !NormalImage(cam, Hh, n, &hi)) return false;
      geo->bend.dg[j][0] = (hi.gx - lo.gx) / (2.0 * eps);
      geo->bend.dg[j][1] = (hi.gy - lo.gy) / (2.0 * eps);
      geo->bend.dg[j][2] = (hi.gz - lo.gz) / (2.0 * eps);
    }
    geo->bend.b0 = p(9);
    geo->bend.b1 = p(10);
    geo->bend.b2 = p(11);
  }
  geo->smear.setZero();
  if constexpr (S == kSmearShape) geo->smear = Eigen::Vector2d(p(9), p(10));
  return geo->dh_dq.allFinite();
}

// One pass of the fit's kind at geometry `geo` and blur σ.
template <int S>
bool PassAt(const Fit& fit, const Geometry& geo, double sigma, const PixelSet& pixels,
            PassSums<S>* sums, Scratch* scratch) {
  if constexpr (S == kBentShape) {
    return fit.PassBent(geo.H, geo.G, sigma, geo.bend, pixels, sums, scratch);
  } else if constexpr (S == kSmearShape) {
    return fit.PassSmeared(geo.H, geo.G, sigma, geo.smear.x(), geo.smear.y(), pixels, sums,
                           scratch);
  } else {
    return fit.Pass(geo.H, geo.G, sigma, pixels, sums, scratch);
  }
}

// The homogeneous image (relative to the origin) of pattern point (su, sv) at geometry `geo`:
// H s̃, on a bent tag H s̃' + z g (BendPass).
Eigen::Vector3d ImageOf(const Geometry& geo, double su, double sv) {
  const BendPass& b = geo.bend;
  const double u = su - b.half, v = sv - b.half;
  const double bu = b.b0 * u + b.b1 * v, bv = b.b1 * u + b.b2 * v;
  const double q = u * bu + v * bv;
  const double z = 0.5 * q - (b.b0 + b.b2) * q * q / 24.0;
  return geo.H * Eigen::Vector3d(su - q * bu / 6.0, sv - q * bv / 6.0, 1.0) +
         z * Eigen::Vector3d(b.gx, b.gy, b.gz);
}

// The image corners of the fit at geometry `geo` (relative to the origin): the square's corners
// through H, on a bent tag moved with its surface.
std::array<Eigen::Vector2d, 4> CornersOf(const Geometry& geo, double n) {
  const double src[4][2] = {{0, 0}, {n, 0}, {n, n}, {0, n}};
  std::array<Eigen::Vector2d, 4> out;
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector3d X = ImageOf(geo, src[k][0], src[k][1]);
    out[k] = X.head<2>() / X.z();
  }
  return out;
}

// The pattern point s of pixel (x, y) (relative to the origin) on a bent tag at `geo` and
// ∂s/∂x there, by the fixed-point steps of Fit::BentFootprints (one pixel at a time). False when
// degenerate.
bool BentPatternPoint(const Geometry& geo, double x, double y, Eigen::Vector2d* s,
                      Eigen::Matrix2d* A) {
  const BendPass& b = geo.bend;
  const Eigen::Vector3d a = geo.G * Eigen::Vector3d(x, y, 1.0);
  const Eigen::Vector3d gb = geo.G * Eigen::Vector3d(b.gx, b.gy, b.gz);
  if (!(std::abs(a.z()) > 1e-12)) return false;
  const double tr24 = (b.b0 + b.b2) / 24.0;
  double su = a.x() / a.z(), sv = a.y() / a.z(), om = 1.0 / a.z();
  for (int it = 0; it < kBendSteps; ++it) {
    const double u = su - b.half, v = sv - b.half;
    const double bu = b.b0 * u + b.b1 * v, bv = b.b1 * u + b.b2 * v;
    const double q = u * bu + v * bv;
    const double z = 0.5 * q - tr24 * q * q;
    om = (1.0 + z * gb.z()) / a.z();
    su = om * a.x() - z * gb.x() + q / 6.0 * bu;
    sv = om * a.y() - z * gb.y() + q / 6.0 * bv;
  }
  const double u = su - b.half, v = sv - b.half;
  const double bu = b.b0 * u + b.b1 * v, bv = b.b1 * u + b.b2 * v;
  const double q = u * bu + v * bv;
  const double dz = 1.0 - 4.0 * tr24 * q;
  Eigen::Matrix<double, 3, 2> dX;
  Eigen::Matrix2d P;
  P << 1.0 - (2.0 * bu * bu + q * b.b0) / 6.0, -(2.0 * bu * bv + q * b.b1) / 6.0,
      -(2.0 * bu * bv + q * b.b1) / 6.0, 1.0 - (2.0 * bv * bv + q * b.b2) / 6.0;
  const Eigen::Vector3d g(b.gx, b.gy, b.gz);
  dX = geo.H.leftCols<2>() * P + g * Eigen::RowVector2d(dz * bu, dz * bv);
  Eigen::Matrix2d J;
  J.row(0) = (dX.row(0) - x * dX.row(2)) / om;
  J.row(1) = (dX.row(1) - y * dX.row(2)) / om;
  const double det = J.determinant();
  if (!(std::abs(det) > 1e-15) || !std::isfinite(om)) return false;
  *s = Eigen::Vector2d(su, sv);
  *A = J.inverse();
  return s->allFinite() && A->allFinite();
}

// The pixels of a bent tag at `geo` (origin (ox, oy)) whose blur footprint (2.5 se, cells)
// stays within `ring` cells of its black square, from the bounding box of its whole pattern's
// image (64 points per edge, 2 px margin). False when a point of that outline has no image or
// the box leaves the image.
bool SelectBentPixels(const std::uint8_t* gray, int width, int height, int stride,
                      const Geometry& geo, double ox, double oy, double se, double ring, int b,
                      int n, PixelSet* pixels) {
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  const double lo_b = -b, hi_b = n + b;
  for (int e = 0; e < 4; ++e) {
    for (int k = 0; k < 64; ++k) {
      const double t = lo_b + (hi_b - lo_b) * k / 64.0;
      const double su = e == 0 ? t : e == 1 ? hi_b : e == 2 ? hi_b - (t - lo_b) : lo_b;
      const double sv = e == 0 ? lo_b : e == 1 ? t : e == 2 ? hi_b : hi_b - (t - lo_b);
      const Eigen::Vector3d X = ImageOf(geo, su, sv);
      if (!(X.z() > 1e-12 || X.z() < -1e-12)) return false;
      x0 = std::min(x0, X.x() / X.z());
      x1 = std::max(x1, X.x() / X.z());
      y0 = std::min(y0, X.y() / X.z());
      y1 = std::max(y1, X.y() / X.z());
    }
  }
  const int xa = static_cast<int>(std::ceil(x0 + ox - 2.0));
  const int xb = static_cast<int>(std::floor(x1 + ox + 2.0));
  const int ya = static_cast<int>(std::ceil(y0 + oy - 2.0));
  const int yb = static_cast<int>(std::floor(y1 + oy + 2.0));
  if (xa < 0 || ya < 0 || xb > width - 1 || yb > height - 1 || xb < xa || yb < ya) return false;
  pixels->count = 0;
  pixels->Reserve((xb - xa + 1) * (yb - ya + 1));
  const double reach = 2.5 * se, lo = -ring, hi = n + ring;
  for (int y = ya; y <= yb; ++y) {
    for (int x = xa; x <= xb; ++x) {
      Eigen::Vector2d s;
      Eigen::Matrix2d A;
      if (!BentPatternPoint(geo, x - ox, y - oy, &s, &A)) continue;
      const double mx = reach * A.row(0).norm(), my = reach * A.row(1).norm();
      if (s.x() < lo + mx || s.x() > hi - mx || s.y() < lo + my || s.y() > hi - my) continue;
      const int k = pixels->count++;
      pixels->x[k] = x - ox;
      pixels->y[k] = y - oy;
      pixels->value[k] = gray[static_cast<std::ptrdiff_t>(y) * stride + x];
    }
  }
  pixels->Pad();
  return true;
}

// Normal equations of the parameters (q, σ[, bend], lo, hi) from a pass's sums at levels (lo, hi).
template <int S>
void NormalEquations(const PassSums<S>& Sm, const Geometry& geo, double lo, double hi, Mat<S>* JtJ,
                     Vec<S>* Jtr) {
  using L = Layout<S>;
  using ShapeVec = typename PassSums<S>::ShapeVec;
  using ShapeMat = typename PassSums<S>::ShapeMat;
  const double c = hi - lo;
  ShapeMat T = ShapeMat::Identity();
  T.template topLeftCorner<8, 8>() = geo.dh_dq;
  const ShapeMat gg = T.transpose() * Sm.gg * T;
  const ShapeVec g = T.transpose() * Sm.g, gw = T.transpose() * Sm.gw, gv = T.transpose() * Sm.gv;
  JtJ->template topLeftCorner<S, S>() = c * c * gg;
  const ShapeVec g_lo = c * (g - gw), g_hi = c * gw;
  JtJ->template block<S, 1>(0, L::kLo) = g_lo;
  JtJ->template block<S, 1>(0, L::kHi) = g_hi;
  JtJ->template block<1, S>(L::kLo, 0) = g_lo.transpose();
  JtJ->template block<1, S>(L::kHi, 0) = g_hi.transpose();
  (*JtJ)(L::kLo, L::kLo) = Sm.n - 2 * Sm.w + Sm.ww;
  (*JtJ)(L::kLo, L::kHi) = (*JtJ)(L::kHi, L::kLo) = Sm.w - Sm.ww;
  (*JtJ)(L::kHi, L::kHi) = Sm.ww;
  Jtr->template head<S>() = c * (gv - lo * (g - gw) - hi * gw);
  (*Jtr)(L::kLo) = (Sm.v - Sm.vw) - lo * (Sm.n - 2 * Sm.w + Sm.ww) - hi * (Sm.w - Sm.ww);
  (*Jtr)(L::kHi) = Sm.vw - lo * (Sm.w - Sm.ww) - hi * Sm.ww;
}

// The fit's start from the detected corners: an integer origin (ox, oy) near corner 0 and the
// corners relative to it in p(0 … 7). False when a corner is not finite, corner 0 is not within
// 1e7 px of the image origin, or the mean edge is shorter than min_edge_px.
template <int S>
bool StartCorners(const std::array<Eigen::Vector2d, 4>& corners, double min_edge_px, double* ox,
                  double* oy, Vec<S>* p) {
  for (int k = 0; k < 4; ++k) {
    if (!corners[k].allFinite()) return false;
  }
  if (!(std::abs(corners[0].x()) < 1e7 && std::abs(corners[0].y()) < 1e7)) return false;
  *ox = std::floor(corners[0].x());
  *oy = std::floor(corners[0].y());
  SetCorners(corners, *ox, *oy, p);
  return MeanEdge(corners) >= min_edge_px;
}

// The Levenberg–Marquardt fit of the parameters p (corners relative to the origin, px; σ, px;
// [bend, 1/cells;] lo, hi, DN): the cost (with the bend's prior) and normal equations at p, and
// the damping. The bend's prior adds bend_weight · Σ b_k² to the cost.
template <int S>
struct LmState {
  Vec<S> p = Vec<S>::Zero();
  double cost = 0.0;
  Mat<S> JtJ;
  Vec<S> Jtr;
  double lambda = 1e-3;
  bool converged = false;
  bool scratch_at_p = true;  // the scratch holds the last pass at (about) the current geometry
  double bend_weight = 0.0;

  double Prior(const Vec<S>& q) const {
    if constexpr (S != kBentShape) return 0.0;
    double sum = 0.0;
    for (int k = 9; k < S; ++k) sum += q(k) * q(k);
    return bend_weight * sum;
  }
  void AddPrior() {
    if constexpr (S != kBentShape) return;
    for (int k = 9; k < S; ++k) {
      JtJ(k, k) += bend_weight;
      Jtr(k) -= bend_weight * p(k);
    }
  }
};

// The photometric start at p's geometry geo (one pass, whose sums give the best grey levels, the
// cost and the normal equations). False when the pass fails or the levels are not > 10 DN apart.
template <int S>
bool StartFit(const Fit& fit, const Geometry& geo, const PixelSet& pixels, Scratch* scratch,
              LmState<S>* s) {
  using L = Layout<S>;
  PassSums<S> sums;
  if (!PassAt<S>(fit, geo, s->p(8), pixels, &sums, scratch)) return false;
  if (!sums.BestLevels(&s->p(L::kLo), &s->p(L::kHi)) || !(s->p(L::kHi) - s->p(L::kLo) > 10.0)) {
    return false;
  }
  s->cost = sums.Cost(s->p(L::kLo), s->p(L::kHi)) + s->Prior(s->p);
  NormalEquations<S>(sums, geo, s->p(L::kLo), s->p(L::kHi), &s->JtJ, &s->Jtr);
  s->AddPrior();
  return true;
}

// One iteration: the damped step; a step that moves no corner by tol px or more ends the fit
// (converged; p takes it if its geometry is valid), any other is kept when the cost at it (with
// its best grey levels) is not higher. Returns false when the fit ends: converged, a non-finite
// step, or damping above 1e8.
template <int S>
bool LmIteration(const Fit& fit, const FitCamera& cam, const PixelSet& pixels, double tol,
                 Scratch* scratch, LmState<S>* s) {
  using L = Layout<S>;
  const int n = fit.n();
  Mat<S> A = s->JtJ;
  for (int a = 0; a < L::kParams; ++a) A(a, a) *= 1.0 + s->lambda;
  const Vec<S> delta = A.ldlt().solve(s->Jtr);
  if (!delta.allFinite()) return false;
  Vec<S> q = s->p + delta;
  q(8) = std::clamp(q(8), kMinBlur, kMaxBlur);
  if constexpr (S == kBentShape) {
    for (int k = 9; k < S; ++k) q(k) = std::clamp(q(k), -kMaxBend, kMaxBend);
  }
  if constexpr (S == kSmearShape) {
    const double length = std::hypot(q(9), q(10));
    if (length > pixels.max_smear_px) q.template segment<2>(9) *= pixels.max_smear_px / length;
  }
  double step = 0.0;
  for (int k = 0; k < 8; ++k) step = std::max(step, std::abs(delta(k)));
  Geometry geo_new;
  const bool valid = MakeGeometry<S>(n, q, cam, &geo_new);
  if constexpr (S == kBentShape) {
    // A bend's step moves the corners too: the largest move of the bent corners counts.
    Geometry at_p;
    if (valid && MakeGeometry<S>(n, s->p, cam, &at_p)) {
      const auto cp = CornersOf(at_p, n), cq = CornersOf(geo_new, n);
      for (int k = 0; k < 4; ++k) step = std::max(step, (cq[k] - cp[k]).cwiseAbs().maxCoeff());
    }
  }
  // A step below the tolerance ends the fit without another pass: it moves no corner by more
  // than the tolerance, so whether it lowers the cost no longer matters (the cost reported is
  // the one before it).
  if (step < tol) {
    if (valid) s->p = q;
    s->converged = true;
    return false;
  }
  // The cost at the new geometry with its best grey levels (never above the step's levels).
  PassSums<S> sums_new;
  s->scratch_at_p = false;  // a pass that fails part-way has overwritten the scratch too
  bool ok = valid && PassAt<S>(fit, geo_new, q(8), pixels, &sums_new, scratch);
  double cost_new = 0.0;
  if (ok) {
    double lo = q(L::kLo), hi = q(L::kHi);
    if (sums_new.BestLevels(&lo, &hi) &&
        sums_new.Cost(lo, hi) <= sums_new.Cost(q(L::kLo), q(L::kHi))) {
      q(L::kLo) = lo;
      q(L::kHi) = hi;
    }
    cost_new = sums_new.Cost(q(L::kLo), q(L::kHi)) + s->Prior(q);
    ok = std::isfinite(cost_new) && cost_new <= s->cost;
    s->scratch_at_p = ok;
  }
  if (ok) {
    s->p = q;
    s->cost = cost_new;
    NormalEquations<S>(sums_new, geo_new, s->p(L::kLo), s->p(L::kHi), &s->JtJ, &s->Jtr);
    s->AddPrior();
    s->lambda = std::max(1e-7, s->lambda / 4.0);
    return true;
  }
  s->lambda *= 8.0;
  return !(s->lambda > 1e8);
}

// Half the side (cells) of the square round each corner whose residual RMS is the corner's.
constexpr double kCornerRegionCells = 1.5;

// Quadrant residuals of the fit at s->p: st's max_quadrant_rms_dn and min_quadrant_rms_dn (DN)
// over the pattern's four quadrants. A tag partly hidden by another object fits the rest of its
// pattern well and leaves its overall RMS low, but the hidden part's quadrant is poorly fitted,
// and the corners there are extrapolated. Uses the scratch's last pass when it is at the final
// geometry (or within the step tolerance of it), else runs one; false when that pass fails.
template <int S>
bool QuadrantResiduals(const Fit& fit, const FitCamera& cam, const PixelSet& pixels,
                       const LmState<S>& s, Scratch* scratch, TemplateRefineStats* st) {
  using L = Layout<S>;
  const Vec<S>& p = s.p;
  Geometry geo_final;
  PassSums<S> unused;
  if (!s.scratch_at_p && !(MakeGeometry<S>(fit.n(), p, cam, &geo_final) &&
                           PassAt<S>(fit, geo_final, p(8), pixels, &unused, scratch))) {
    return false;
  }
  double ss[4] = {0.0, 0.0, 0.0, 0.0};
  int nq[4] = {0, 0, 0, 0};
  // Per quadrant also the square round its corner of the pattern (within the quadrant: every
  // family's square is at least 6 cells across, its half ≥ kCornerRegionCells).
  double cs[4] = {0.0, 0.0, 0.0, 0.0};
  int nc[4] = {0, 0, 0, 0};
  const double n = fit.n();
  const double half = 0.5 * n, lo = p(L::kLo), contrast = p(L::kHi) - p(L::kLo);
  for (int k = 0; k < pixels.count; ++k) {
    const double u = scratch->su[k], v = scratch->sv[k];
    const int quadrant = (u > half ? 1 : 0) + (v > half ? 2 : 0);
    const double r = pixels.value[k] - lo - contrast * scratch->w[k];
    ss[quadrant] += r * r;
    ++nq[quadrant];
    if (std::abs(u > half ? u - n : u) <= kCornerRegionCells &&
        std::abs(v > half ? v - n : v) <= kCornerRegionCells) {
      cs[quadrant] += r * r;
      ++nc[quadrant];
    }
  }
  st->min_corner_rms_dn = std::numeric_limits<double>::infinity();
  for (int j = 0; j < 4; ++j) {
    if (nc[j] == 0) continue;
    st->max_corner_rms_dn = std::max(st->max_corner_rms_dn, std::sqrt(cs[j] / nc[j]));
    st->min_corner_rms_dn = std::min(st->min_corner_rms_dn, std::sqrt(cs[j] / nc[j]));
  }
  st->min_quadrant_rms_dn = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 4; ++k) {
    if (nq[k] == 0) continue;
    st->max_quadrant_rms_dn = std::max(st->max_quadrant_rms_dn, std::sqrt(ss[k] / nq[k]));
    st->min_quadrant_rms_dn = std::min(st->min_quadrant_rms_dn, std::sqrt(ss[k] / nq[k]));
  }
  return true;
}

// The acceptance tests of a converged fit with contrast `contrast`, statistics st and corners
// `out`: corner shift within max_shift_px, contrast (> 10 DN), overall and quadrant RMS within
// the options, finite corners.
bool Acceptable(const TemplateRefineOptions& o, double max_shift_px, double contrast,
                const TemplateRefineStats& st, const std::array<Eigen::Vector2d, 4>& out) {
  return st.max_shift_px <= max_shift_px && contrast > 10.0 &&
         st.rms_dn <= o.max_rms_fraction * contrast &&
         !(st.max_quadrant_rms_dn > o.max_quadrant_rms_fraction * contrast &&
           st.max_quadrant_rms_dn > o.min_quadrant_rms_ratio * st.min_quadrant_rms_dn) &&
         !(st.max_corner_rms_dn > o.max_corner_rms_fraction * contrast &&
           st.max_corner_rms_dn > o.min_corner_rms_ratio * st.rms_dn) &&
         out[0].allFinite() && out[1].allFinite() && out[2].allFinite() && out[3].allFinite();
}

// The radius (cells) of the bend's strongest curvature: 1 / the largest |eigenvalue| of
// [[b0, b1], [b1, b2]]; ∞ when flat.
double BendRadiusCells(double b0, double b1, double b2) {
  const double mean = 0.5 * (b0 + b2), d = std::hypot(0.5 * (b0 - b2), b1);
  const double k = std::max(std::abs(mean + d), std::abs(mean - d));
  return k > 0.0 ? 1.0 / k : std::numeric_limits<double>::infinity();
}

// Whether a bend (b0, b1, b2: B = [[b0, b1], [b1, b2]], 1/cells) curves the tag away from the
// camera, as a tag stuck round a limb (a cylinder behind it) does for every camera that sees its
// front: B's larger eigenvalue positive, the smaller at least −kConcaveShare times it (a
// cylinder's is zero; a fit leaves a little either way). The mirror of a small tag's pose (tilt
// and bend traded) bends it towards the camera.
constexpr double kConcaveShare = 0.25;
bool ConvexTowardCamera(double b0, double b1, double b2) {
  const double mean = 0.5 * (b0 + b2), d = std::hypot(0.5 * (b0 - b2), b1);
  const double high = mean + d, low = mean - d;
  return high > 0.0 && low >= -kConcaveShare * high;
}

// How far (px) a fit may move the corners from its start: max_corner_shift_px, and for a bent
// fit (bend radius `radius_cells`, fitted corners `corners`) further by twice the sagitta of the
// black square's edge in image px. Straight edges misplace a bent tag's corners: a straight line
// fitted to a bent edge lies about 2/3 of the edge's sagitta off its chord, which moves the
// lines' crossing by up to 2 sagittas at corners seen as sharp as 40°. No more for a flat fit
// (radius ∞) or a radius under the edge itself (a label wrapped a radian round a limb or more:
// such a fit is more likely a wrong one that the allowance would let pass).
double MaxCornerShiftPx(const TemplateRefineOptions& o, const TagCellPattern& pat,
                        double radius_cells, const std::array<Eigen::Vector2d, 4>& corners) {
  const int w = pat.width_at_border;
  if (!std::isfinite(radius_cells) || !(radius_cells >= w)) return o.max_corner_shift_px;
  const double sagitta_cells = w * w / (8.0 * radius_cells);
  return o.max_corner_shift_px + 2.0 * sagitta_cells * MeanEdge(corners) / w;
}

// The pixels a fit uses, relative to an integer origin (ox, oy) near the start's corner 0 (the
// fit is translation invariant; the origin keeps the homography well scaled).
struct FitPixels {
  double ox = 0.0, oy = 0.0;
  PixelSet* pixels = nullptr;
};

// Chooses the fitted pixels for the start `corners`: those whose blur footprint (2.5 σ, at the
// largest blur the fit starts from), widened by ± half_smear (px), stays within `ring` cells of
// the black square (the white ring is b cells wide); a smeared fit on them takes
// `smear_samples` samples and a smear of at most max_smear_px. False (st->cut_by_border set when
// that is why) when the start is degenerate, the pattern with its white ring is not wholly inside
// the image, or too few pixels remain (st->pixels says how many).
bool SelectFitPixels(const TemplateRefineOptions& options, const TagCellPattern& pat,
                     const std::array<Eigen::Vector2d, 4>& corners, const std::uint8_t* gray,
                     int width, int height, int stride, double ring, FitPixels* fp,
                     TemplateRefineStats* st, const Eigen::Vector2d& half_smear = {0.0, 0.0},
                     int smear_samples = 1, double max_smear_px = 0.0) {
  const int n = pat.width_at_border;
  const int b = (pat.total_width - n) / 2;
  Vec<kFlatShape> p;
  if (!StartCorners<kFlatShape>(corners, options.min_edge_px, &fp->ox, &fp->oy, &p)) return false;
  Geometry geo;
  if (!MakeGeometry<kFlatShape>(n, p, FitCamera(), &geo)) return false;
  double x0, y0, x1, y1;
  if (!PatternBox(geo.H, b, n, fp->ox, fp->oy, &x0, &y0, &x1, &y1)) return false;
  if (!(x0 >= 0.0 && y0 >= 0.0 && x1 <= width - 1.0 && y1 <= height - 1.0)) {
    st->cut_by_border = true;
    return false;
  }
  PixelSet& pixels = *fp->pixels;
  pixels.count = 0;
  const double blur = options.initial_blur_px;
  const double se = std::sqrt(std::max(1.0, blur * blur) + 1.0 / 12.0);
  SelectPixels(gray, stride, geo.G, fp->ox, fp->oy, static_cast<int>(std::ceil(x0)),
               static_cast<int>(std::floor(x1)), static_cast<int>(std::ceil(y0)),
               static_cast<int>(std::floor(y1)), se, half_smear.x(), half_smear.y(), ring, n,
               &pixels);
  pixels.Pad();
  pixels.smear_samples = smear_samples;
  pixels.max_smear_px = max_smear_px;
  st->pixels = pixels.count;
  return pixels.count >= n * n + n * n / 4;
}

// A finished fit: its corners (image coordinates), statistics and residual sum of squares (DN²,
// the bend's prior left out).
struct FitResult {
  bool accepted = false;
  bool valid = false;  // the fit ran to an end with a valid geometry (accepted or not)
  // A bent fit's bend curves away from the camera (ConvexTowardCamera); always true otherwise.
  bool convex = true;
  std::array<Eigen::Vector2d, 4> corners;
  TemplateRefineStats stats;
  double rss = std::numeric_limits<double>::infinity();
  // Where it ended: the homography's corners (image coordinates; on a bent tag those of its
  // tangent plane, not the surface's), blur σ (px) and bend coefficients (1/cells).
  std::array<Eigen::Vector2d, 4> plane_corners;
  double blur_px = 0.0;
  double bend[3] = {0.0, 0.0, 0.0};
  Eigen::Vector2d smear = Eigen::Vector2d::Zero();  // px
};

// The fit of kind S (a flat tag, or one bent by a fitted quadric seen through the camera matrix
// K of the image) on the chosen pixels from the corners `start`; corner shifts are measured from
// `given` (the detection's corners). `st0` carries the selection's statistics.
// With `seed`, the fit starts from the seed's plane corners, blur and bend instead of `start`
// and the initial blur.
// The fits FitFrom ran on this thread since Refine reset it (TemplateRefineStats::fits).
thread_local int tl_fits = 0;

template <int S>
FitResult FitFrom(const TemplateRefineOptions& options, const TagCellPattern& pat,
                  const Eigen::Matrix3d& K, const FitPixels& fp,
                  const std::array<Eigen::Vector2d, 4>& start,
                  const std::array<Eigen::Vector2d, 4>& given, const TemplateRefineStats& st0,
                  const FitResult* seed = nullptr) {
  using L = Layout<S>;
  ++tl_fits;
  FitResult result;
  TemplateRefineStats& st = result.stats;
  st = st0;
  const Fit fit(pat);
  const int n = fit.n();
  const PixelSet& pixels = *fp.pixels;
  LmState<S> lm;
  SetCorners(seed != nullptr ? seed->plane_corners : start, fp.ox, fp.oy, &lm.p);
  lm.p(8) = seed != nullptr ? seed->blur_px : options.initial_blur_px;
  if constexpr (S == kBentShape) {
    for (int k = 0; k < 3; ++k) lm.p(9 + k) = seed != nullptr ? seed->bend[k] : 0.0;
  }
  if constexpr (S == kSmearShape) {
    lm.p.template segment<2>(9) = seed != nullptr ? seed->smear : Eigen::Vector2d::Zero();
  }
  const FitCamera cam = CameraAt(K, fp.ox, fp.oy);
  Geometry geo;
  if (!MakeGeometry<S>(n, lm.p, cam, &geo)) return result;
  // One pass per geometry; its sums give the best grey levels (the photometric start), the cost
  // and the normal equations. Scratch buffers are per thread (Refine is const and may run in
  // parallel) and reused.
  thread_local Scratch scratch;
  if constexpr (S == kBentShape) {
    // The prior's weight: a bend of bend_prior_per_cell costs what a residual of 2 % of the
    // contrast over every fitted pixel does (the contrast from a first pass).
    PassSums<S> sums;
    double lo = 0.0, hi = 0.0;
    if (!PassAt<S>(fit, geo, lm.p(8), pixels, &sums, &scratch) || !sums.BestLevels(&lo, &hi)) {
      return result;
    }
    const double r = 0.02 * (hi - lo) / options.bend_prior_per_cell;
    lm.bend_weight = pixels.count * r * r;
  }
  if (!StartFit<S>(fit, geo, pixels, &scratch, &lm)) return result;
  int it = 0;
  const int max_iterations = S != kFlatShape ? 2 * options.max_iterations : options.max_iterations;
  while (it < max_iterations &&
         LmIteration<S>(fit, cam, pixels, options.step_tolerance_px, &scratch, &lm)) {
    ++it;
  }
  const Vec<S>& p = lm.p;
  Geometry geo_out;
  if (!MakeGeometry<S>(n, p, cam, &geo_out)) return result;
  std::array<Eigen::Vector2d, 4> out = CornersOf(geo_out, n);
  double shift = 0.0;
  for (int k = 0; k < 4; ++k) {
    out[k] += Eigen::Vector2d(fp.ox, fp.oy);
    shift = std::max(shift, (out[k] - given[k]).norm());
  }
  result.valid = true;
  for (int k = 0; k < 4; ++k) {
    result.plane_corners[k] = Eigen::Vector2d(p(2 * k) + fp.ox, p(2 * k + 1) + fp.oy);
  }
  result.blur_px = p(8);
  if constexpr (S == kBentShape) {
    for (int k = 0; k < 3; ++k) result.bend[k] = p(9 + k);
  }
  if constexpr (S == kSmearShape) {
    result.smear = p.template segment<2>(9);
    st.smear_px = result.smear;
  }
  result.rss = std::max(0.0, lm.cost - lm.Prior(p));
  st.converged = lm.converged;
  st.iterations = it + (lm.converged ? 1 : 0);
  st.blur_px = p(8);
  st.black_dn = p(L::kLo);
  st.white_dn = p(L::kHi);
  st.rms_dn = std::sqrt(result.rss / static_cast<double>(pixels.count));
  st.max_shift_px = shift;
  if constexpr (S == kBentShape) {
    st.bend_radius_cells = BendRadiusCells(p(9), p(10), p(11));
    st.bend = {p(9), p(10), p(11)};
    st.centre_offset_px = DiagonalCrossing(result.plane_corners) - DiagonalCrossing(out);
  }
  const bool converged = lm.converged && QuadrantResiduals<S>(fit, cam, pixels, lm, &scratch, &st);
  result.corners = out;
  if constexpr (S == kBentShape) result.convex = ConvexTowardCamera(p(9), p(10), p(11));
  const double max_shift = MaxCornerShiftPx(options, pat, st.bend_radius_cells, out);
  result.accepted =
      converged && result.convex && Acceptable(options, max_shift, p(L::kHi) - p(L::kLo), st, out);
  return result;
}

// A start for a bent fit with bend (b0, b1, b2) whose surface corners fall on `corners` (image):
// the plane's corners are the corners moved back by the bend's displacement at each (one step).
bool SeedWithBend(int n, const Eigen::Matrix3d& K, const FitPixels& fp,
                  const std::array<Eigen::Vector2d, 4>& corners, double blur, double b0, double b1,
                  double b2, FitResult* seed) {
  Vec<kBentShape> p = Vec<kBentShape>::Zero();
  SetCorners(corners, fp.ox, fp.oy, &p);
  p(9) = b0;
  p(10) = b1;
  p(11) = b2;
  Geometry geo;
  if (!MakeGeometry<kBentShape>(n, p, CameraAt(K, fp.ox, fp.oy), &geo)) return false;
  const std::array<Eigen::Vector2d, 4> bent = CornersOf(geo, n);
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector2d moved = corners[k] - (bent[k] - Eigen::Vector2d(p(2 * k), p(2 * k + 1)));
    if (!moved.allFinite()) return false;
    seed->plane_corners[k] = moved;
  }
  seed->blur_px = blur;
  seed->bend[0] = b0;
  seed->bend[1] = b1;
  seed->bend[2] = b2;
  return true;
}

// A second bent fit from `bent` on pixels chosen again for the bent tag it found (the same origin;
// a quarter cell inside the white ring's outer edge). Not valid when they cannot be chosen.
FitResult RefitBent(const TemplateRefineOptions& o, const TagCellPattern& pat,
                    const Eigen::Matrix3d& K, const std::uint8_t* gray, int width, int height,
                    int stride, const FitPixels& fp, const FitResult& bent,
                    const std::array<Eigen::Vector2d, 4>& given, const TemplateRefineStats& st0) {
  const int n = pat.width_at_border;
  const int b = (pat.total_width - n) / 2;
  Vec<kBentShape> p = Vec<kBentShape>::Zero();
  SetCorners(bent.plane_corners, fp.ox, fp.oy, &p);
  for (int k = 0; k < 3; ++k) p(9 + k) = bent.bend[k];
  Geometry geo;
  if (!MakeGeometry<kBentShape>(n, p, CameraAt(K, fp.ox, fp.oy), &geo)) return FitResult();
  thread_local PixelSet again;
  const double blur = o.initial_blur_px;
  const double se = std::sqrt(std::max(1.0, blur * blur) + 1.0 / 12.0);
  if (!SelectBentPixels(gray, width, height, stride, geo, fp.ox, fp.oy, se,
                        b - kBentRingMarginAgain, b, n, &again) ||
      again.count < n * n + n * n / 4) {
    return FitResult();
  }
  FitPixels fp2 = fp;
  fp2.pixels = &again;
  TemplateRefineStats st = st0;
  st.pixels = again.count;
  return FitFrom<kBentShape>(o, pat, K, fp2, given, given, st, &bent);
}

// Keeps bent fit `r` (one that ran) as *lowest when its cost is lower, and as *convex when it also
// bends the tag away from the camera (FitResult::convex) at a lower cost than *convex.
void KeepBent(const FitResult& r, FitResult* lowest, FitResult* convex) {
  if (!r.valid) return;
  if (r.rss < lowest->rss) *lowest = r;
  if (r.convex && r.rss < convex->rss) *convex = r;
}

// Whether the bent fit (one that ran) explains the pixels better than the flat one by more than
// its 3 extra parameters would fit noise and the flat model's own small misfit: the drop of the
// residual sum of squares exceeds kBendEvidence times 3 σ² (σ² the bent fit's residual
// variance). True when the flat fit did not run.
constexpr double kBendEvidence = 30.0;
bool BendIsEvident(const FitResult& flat, const FitResult& bent, int pixels) {
  if (!bent.valid) return false;
  if (!flat.valid) return true;
  const double var = bent.rss / std::max(1, pixels - Layout<kBentShape>::kParams);
  return flat.rss - bent.rss > kBendEvidence * 3.0 * var;
}

// The smear length (px) an isotropic fit's blur σ (px) suggests: σ² ≈ σ_lens² + |b|²/24 (a box
// of |b| along one axis, spread over two), σ_lens taken as kSmearLensBlur.
double SmearOfBlur(double sigma) {
  const double lens = std::min(sigma, kSmearLensBlur);
  return std::sqrt(std::max(0.0, 24.0 * (sigma * sigma - lens * lens)));
}

// One round of the smeared fit of a moving tag: on pixels chosen for a smear of `expected` px
// along `along` (unit), an isotropic fit from `start` (`still`) and a smeared one from `seed`
// (its plane corners, blur and smear; `smeared`) whose smear may reach max_smear px, shifts
// measured from `given`. False when too few pixels can be chosen.
bool SmearRound(const TemplateRefineOptions& o, const TagCellPattern& pat, const std::uint8_t* gray,
                int width, int height, int stride, const std::array<Eigen::Vector2d, 4>& start,
                const std::array<Eigen::Vector2d, 4>& given, const Eigen::Vector2d& along,
                double expected, double max_smear, FitResult seed, FitResult* still,
                FitResult* smeared, int* pixel_count) {
  const int samples = 2 * static_cast<int>(std::ceil(max_smear / (2.0 * kSmearSpacing))) + 1;
  thread_local PixelSet pixels;
  FitPixels fp;
  fp.pixels = &pixels;
  TemplateRefineStats st;
  const int b = (pat.total_width - pat.width_at_border) / 2;
  if (!SelectFitPixels(o, pat, start, gray, width, height, stride, b, &fp, &st,
                       0.5 * expected * along, samples, max_smear)) {
    return false;
  }
  *pixel_count = pixels.count;
  *still = FitFrom<kFlatShape>(o, pat, Eigen::Matrix3d::Identity(), fp, start, given, st);
  if (seed.smear.isZero()) {
    // From the still fit: its blur widened by the smear (SmearOfBlur), along the motion.
    seed.plane_corners = still->valid ? still->corners : start;
    const double sigma = still->valid ? still->blur_px : o.initial_blur_px;
    seed.blur_px = std::min(sigma, kSmearLensBlur);
    seed.smear = std::clamp(SmearOfBlur(sigma), std::min(1.0, max_smear), max_smear) * along;
  }
  *smeared = FitFrom<kSmearShape>(o, pat, Eigen::Matrix3d::Identity(), fp, start, given, st, &seed);
  return true;
}

// The smeared fit of a moving tag (TemplateRefineOptions::fit_motion_blur), `motion` px per frame:
// a first round (SmearRound) on pixels chosen for the smear that `whole` (the isotropic fit on the
// whole pattern) suggests (SmearOfBlur + 1 px, at most 45 % of the tag's edge), then, when the
// smear found differs from that by more than 1 px, a second on pixels chosen for the smear found,
// started from it; each within the motion's bound. Returns whether the smeared fit (in `smeared`,
// its still twin in `still`) is to be used: accepted with a smear of at least kMinSmear px, and
// the still one rejected or its residual sum of squares lowered by more than kSmearEvidence times
// 2 σ² (σ² the smeared fit's residual variance).
constexpr double kSmearEvidence = 10.0;
bool FitSmeared(const TemplateRefineOptions& o, const TagCellPattern& pat, const std::uint8_t* gray,
                int width, int height, int stride, const std::array<Eigen::Vector2d, 4>& start,
                const std::array<Eigen::Vector2d, 4>& given, const Eigen::Vector2d& motion,
                const FitResult& whole, FitResult* still, FitResult* smeared) {
  const double speed = motion.norm();
  const double bound = std::min(kMaxSmear, o.max_exposure_fraction * speed + 1.0);
  const double edge = MeanEdge(start);
  double expected =
      std::min({bound, 0.45 * edge, whole.valid ? SmearOfBlur(whole.blur_px) + 1.0 : bound});
  int count = 0;
  if (!SmearRound(o, pat, gray, width, height, stride, start, given, motion / speed, expected,
                  std::min(bound, 1.5 * expected + 1.0), FitResult(), still, smeared, &count)) {
    return false;
  }
  const double found = smeared->smear.norm();
  if (smeared->valid && smeared->stats.max_shift_px <= o.max_corner_shift_px && found > 0.0 &&
      std::abs(found + 1.0 - expected) > 1.0) {
    expected = std::min({bound, 0.45 * edge, found + 1.0});
    FitResult still2, smeared2;
    int count2 = 0;
    if (SmearRound(o, pat, gray, width, height, stride, start, given, smeared->smear / found,
                   expected, std::min(bound, 1.5 * expected + 1.0), *smeared, &still2, &smeared2,
                   &count2) &&
        smeared2.accepted) {
      *still = still2;
      *smeared = smeared2;
      count = count2;
    }
  }
  if (!smeared->accepted || smeared->smear.norm() < kMinSmear) return false;
  if (!still->accepted) return true;
  const double var = smeared->rss / std::max(1, count - Layout<kSmearShape>::kParams);
  return still->rss - smeared->rss > kSmearEvidence * 2.0 * var;
}

}  // namespace

TagTemplateRefiner::TagTemplateRefiner(const std::string& family,
                                       const TemplateRefineOptions& options)
    : family_(family), options_(options) {
  const internal::AprilTagFamilyFns* fns = internal::FindFamilyFns(family);
  if (fns == nullptr || !fns->template_fit) {
    throw Error::BadInput("", "TagTemplateRefiner: unsupported AprilTag family '" + family +
                                  "' (tag36h11, tag25h9, tag16h5, tag36h10)");
  }
  if (options.max_iterations < 1) throw Error::Usage("TagTemplateRefiner: max_iterations < 1");
  if (!(options.max_corner_shift_px > 0.0) || !std::isfinite(options.max_corner_shift_px) ||
      !(options.initial_blur_px > 0.0) || !std::isfinite(options.initial_blur_px) ||
      !(options.min_edge_px >= 0.0) || !(options.max_rms_fraction > 0.0) ||
      !(options.max_quadrant_rms_fraction > 0.0) || !(options.min_quadrant_rms_ratio >= 1.0) ||
      !(options.max_corner_rms_fraction > 0.0) || !(options.min_corner_rms_ratio >= 1.0) ||
      !(options.step_tolerance_px > 0.0) || !std::isfinite(options.step_tolerance_px) ||
      !(options.bend_prior_per_cell > 0.0) || !std::isfinite(options.bend_prior_per_cell) ||
      !(options.min_motion_px >= 0.0) || !std::isfinite(options.min_motion_px) ||
      !(options.max_exposure_fraction > 0.0) || !(options.max_exposure_fraction <= 1.0) ||
      !std::isfinite(options.camera_fx) || !std::isfinite(options.camera_fy) ||
      !std::isfinite(options.camera_cx) || !std::isfinite(options.camera_cy)) {
    throw Error::Usage("TagTemplateRefiner: impossible options");
  }
  apriltag_family_t* f = fns->create();
  if (f == nullptr) throw Error::Internal("libapriltag could not create the family");
  const int tw = f->total_width, n = f->width_at_border;
  const int b = (tw - n) / 2;
  patterns_.resize(f->ncodes);
  for (std::uint32_t id = 0; id < f->ncodes; ++id) {
    TagCellPattern& p = patterns_[id];
    p.total_width = tw;
    p.width_at_border = n;
    // Black everywhere but the white ring just outside the black square (its corner cells too
    // unless grid_gap_squares) and the 1-bits.
    p.white.assign(static_cast<std::size_t>(tw) * tw, 0);
    const int ring = (tw - (n + 2)) / 2;
    for (int r = 0; r < tw; ++r) {
      for (int c = 0; c < tw; ++c) {
        const bool on_ring = (r == ring || r == tw - 1 - ring || c == ring || c == tw - 1 - ring) &&
                             r >= ring && r <= tw - 1 - ring && c >= ring && c <= tw - 1 - ring;
        const bool ring_corner =
            (r == ring || r == tw - 1 - ring) && (c == ring || c == tw - 1 - ring);
        if (on_ring && !(options.grid_gap_squares && ring_corner)) p.white[r * tw + c] = 1;
      }
    }
    const std::uint64_t code = f->codes[id];
    for (std::uint32_t i = 0; i < f->nbits; ++i) {
      if ((code >> (f->nbits - 1 - i)) & 1u) {
        p.white[(f->bit_y[i] + b) * tw + f->bit_x[i] + b] = 1;
      }
    }
  }
  fns->destroy(f);
}

bool TagTemplateRefiner::Supports(const std::string& family) {
  const internal::AprilTagFamilyFns* fns = internal::FindFamilyFns(family);
  return fns != nullptr && fns->template_fit;
}

const TagCellPattern& TagTemplateRefiner::pattern(int id) const {
  if (id < 0 || id >= codes()) throw Error::Usage("TagTemplateRefiner: tag id out of range");
  return patterns_[id];
}

namespace {

// Every fit of one detection from `corners` (the caller's; Refine's description): the flat
// fit, the smeared one with a motion hint, the bent ones with fit_bend. Returns the one chosen
// (not accepted when none is, with the pixel selection's statistics when no pixels could be
// chosen). `moved` (optional) receives the fit to start again from when the pixels were chosen
// round corners too far off: the chosen fit when accepted, else the lowest-cost bent fit of a tag
// whose bend is evident (invalid when there is none); its stats.max_shift_px says how far it moved.
FitResult FitTag(const TemplateRefineOptions& o, const TagCellPattern& pat,
                 const std::uint8_t* gray, int width, int height, int stride,
                 const std::array<Eigen::Vector2d, 4>& corners, const TagFitHint* hint,
                 FitResult* moved = nullptr) {
  const int b = (pat.total_width - pat.width_at_border) / 2;
  thread_local PixelSet pixels;
  FitPixels fp;
  fp.pixels = &pixels;
  TemplateRefineStats st;
  if (!SelectFitPixels(o, pat, corners, gray, width, height, stride, b, &fp, &st)) {
    FitResult none;
    none.stats = st;
    return none;
  }
  const FitResult flat_whole =
      FitFrom<kFlatShape>(o, pat, Eigen::Matrix3d::Identity(), fp, corners, corners, st);
  const FitResult* chosen = &flat_whole;
  // A moving tag: the pattern smeared along its motion.
  FitResult still, smeared;
  bool smear_used = false;
  // (A whole fit whose blur suggests a smear under kMinSmear px describes the tag well enough.)
  const Eigen::Vector2d motion = hint != nullptr ? hint->motion_px : Eigen::Vector2d::Zero();
  if (o.fit_motion_blur && motion.allFinite() && motion.norm() >= o.min_motion_px &&
      motion.norm() > 0.0 &&
      !(flat_whole.accepted && SmearOfBlur(flat_whole.blur_px) < kMinSmear)) {
    smear_used = FitSmeared(o, pat, gray, width, height, stride,
                            flat_whole.accepted ? flat_whole.corners : corners, corners, motion,
                            flat_whole, &still, &smeared);
    if (smear_used) chosen = &smeared;
  }
  FitResult flat, bent, away, bent_again;
  // A bent tag's start is flat: its bent fits use pixels half a cell inside the white ring's
  // outer edge, and are judged against a flat fit on the same pixels.
  thread_local PixelSet inner;
  FitPixels fpi;
  fpi.pixels = &inner;
  TemplateRefineStats sti;
  if (o.fit_bend && !smear_used &&
      SelectFitPixels(o, pat, corners, gray, width, height, stride, b - kBentRingMargin, &fpi,
                      &sti)) {
    fp = fpi;
    st = sti;
    flat = FitFrom<kFlatShape>(o, pat, Eigen::Matrix3d::Identity(), fp,
                               flat_whole.accepted ? flat_whole.corners : corners, corners, st);
    // The camera: as given, else a focal length of the image's larger side at its centre.
    const double f = std::max(width, height);
    Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
    const bool given = o.camera_fx > 0.0;
    K(0, 0) = given ? o.camera_fx : f;
    K(1, 1) = given ? (o.camera_fy > 0.0 ? o.camera_fy : o.camera_fx) : f;
    K(0, 2) = given ? o.camera_cx : 0.5 * (width - 1);
    K(1, 2) = given ? o.camera_cy : 0.5 * (height - 1);
    const std::array<Eigen::Vector2d, 4>& start = flat.accepted ? flat.corners : corners;
    // The bent fits: `bent` the one of lowest cost, `away` the one of lowest cost among those that
    // bend the tag away from the camera (FitResult::convex; the others are mirrors).
    const auto keep = [&bent, &away](const FitResult& r) { KeepBent(r, &bent, &away); };
    keep(FitFrom<kBentShape>(o, pat, K, fp, start, corners, st));
    // From the bend the tag had before, when known (its plane where the fit from the flat start
    // ended, else moved from the start's corners by the bend).
    bool hinted = false;
    if (hint != nullptr && (hint->bend[0] != 0.0 || hint->bend[1] != 0.0 || hint->bend[2] != 0.0)) {
      FitResult seed = bent;
      if (bent.valid) {
        std::copy(hint->bend.begin(), hint->bend.end(), seed.bend);
      }
      if (bent.valid || SeedWithBend(pat.width_at_border, K, fp, start,
                                     flat.accepted ? flat.blur_px : o.initial_blur_px,
                                     hint->bend[0], hint->bend[1], hint->bend[2], &seed)) {
        const FitResult r = FitFrom<kBentShape>(o, pat, K, fp, start, corners, st, &seed);
        keep(r);
        hinted = r.accepted && BendIsEvident(flat, r, inner.count);
      }
    }
    if (!hinted && (!flat.accepted || BendIsEvident(flat, bent, inner.count))) {
      // A bend seen from a flat start can fall into the mirror of the true one (the plane's
      // tilt and the bend's sign traded): start also from cylinders across kSeedAxes
      // directions of radius kSeedRadiusWidths tag widths.
      const double kappa = 1.0 / (kSeedRadiusWidths * pat.width_at_border);
      for (int a = 0; a < kSeedAxes; ++a) {
        const double th = std::numbers::pi * a / kSeedAxes;
        const double c = std::cos(th), sn = std::sin(th);
        FitResult seed;
        if (!SeedWithBend(pat.width_at_border, K, fp, start,
                          flat.accepted ? flat.blur_px : o.initial_blur_px, kappa * c * c,
                          kappa * c * sn, kappa * sn * sn, &seed)) {
          continue;
        }
        keep(FitFrom<kBentShape>(o, pat, K, fp, start, corners, st, &seed));
      }
    }
    const bool evident = BendIsEvident(flat, bent, inner.count);
    if (evident && !bent.convex && !BendIsEvident(flat, away, inner.count)) {
      // Only a mirror explains the bend: start from its corners with the opposite bend.
      FitResult seed;
      if (SeedWithBend(pat.width_at_border, K, fp, bent.corners, bent.blur_px, -bent.bend[0],
                       -bent.bend[1], -bent.bend[2], &seed)) {
        keep(FitFrom<kBentShape>(o, pat, K, fp, start, corners, st, &seed));
      }
    }
    if (evident) {
      // The tag is bent, so its flat fits are biased: it is fitted bent away from the camera, or
      // rejected.
      if (moved != nullptr) *moved = bent;
      chosen = &away;
      if (BendIsEvident(flat, away, inner.count)) {
        // The pixels were chosen for a flat start: choose them again for the bent tag found (the
        // white ring's outer edge is where a flat start misjudges the bend most) and fit again.
        bent_again = RefitBent(o, pat, K, gray, width, height, stride, fp, away, corners, st);
        if (bent_again.accepted) chosen = &bent_again;
      } else {
        away.accepted = false;
      }
    }
  }
  if (moved != nullptr && chosen->accepted) *moved = *chosen;
  return *chosen;
}

}  // namespace

bool TagTemplateRefiner::Refine(const std::uint8_t* gray, int width, int height, int stride, int id,
                                std::array<Eigen::Vector2d, 4>* corners, TemplateRefineStats* stats,
                                const TagFitHint* hint) const {
  if (gray == nullptr) throw Error::Usage("TagTemplateRefiner::Refine: null image buffer");
  if (stride < width) throw Error::Usage("TagTemplateRefiner::Refine: stride < width");
  if (stats != nullptr) *stats = TemplateRefineStats();
  if (corners == nullptr || id < 0 || id >= codes() || width < 8 || height < 8) return false;
  const TemplateRefineOptions& o = options_;
  const TagCellPattern& pat = patterns_[id];
  tl_fits = 0;
  FitResult moved;
  FitResult fit = FitTag(o, pat, gray, width, height, stride, *corners, hint, &moved);
  // A bent fit that moved its corners beyond max_corner_shift_px ran on pixels chosen round a
  // start that far off: the tag is fitted once more from where that fit ended.
  if (moved.valid && moved.stats.max_shift_px > o.max_corner_shift_px) {
    FitResult again = FitTag(o, pat, gray, width, height, stride, moved.corners, hint);
    // Its corners are held to the same bound from the caller's corners as a single fit's.
    double shift = 0.0;
    for (int k = 0; k < 4; ++k) shift = std::max(shift, (again.corners[k] - (*corners)[k]).norm());
    if (again.accepted &&
        shift <= MaxCornerShiftPx(o, pat, again.stats.bend_radius_cells, again.corners)) {
      again.stats.max_shift_px = shift;
      fit = again;
    }
  }
  if (stats != nullptr) {
    *stats = fit.stats;
    stats->fits = tl_fits;
  }
  if (!fit.accepted) return false;
  *corners = fit.corners;
  return true;
}

TemplateFitOutcome TagTemplateRefiner::RefineDetection(const std::uint8_t* gray, int width,
                                                       int height, int stride, int id,
                                                       std::array<Eigen::Vector2d, 4>* corners,
                                                       TemplateRefineStats* stats,
                                                       const TagFitHint* hint) const {
  TemplateRefineStats st;
  const bool fitted = Refine(gray, width, height, stride, id, corners, &st, hint);
  if (stats != nullptr) *stats = st;
  if (fitted) return TemplateFitOutcome::kFitted;
  // A tag cut by the image border cannot be checked against its pattern, and its corners are
  // often poor (on the rendered 10 s demo trial, 97 of 389 such detections had a corner more
  // than 0.5 px off the truth, against 1 of 83 among the other unfitted ones): it is dropped.
  if (st.cut_by_border && options_.reject_cut_by_border) return TemplateFitOutcome::kRejected;
  // Refine counts the usable pixels only once the tag is known and large enough; every later
  // failure is a fit that ran and was rejected.
  return st.pixels == 0 ? TemplateFitOutcome::kKept : TemplateFitOutcome::kRejected;
}

}  // namespace kt::vision
