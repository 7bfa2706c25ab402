// TagTemplateRefiner: whole-pattern AprilTag corner fit (see tag_template_refine.h).
#include "kinetrace/vision/tag_template_refine.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <limits>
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

using internal::InverseOf;
using internal::PatternBox;
using internal::SquareToQuad;

constexpr int kParams = 11;  // 8 corner coordinates, σ, lo, hi
constexpr int kShape = 9;    // the 8 homography entries (or corner coordinates) and σ
constexpr int kMaxBounds = 24;
constexpr int kPad = 4;
constexpr int kMaxPadded = 10 + 2 * kPad;  // padded cells across (largest family: 10 + ring)
constexpr double kMinBlur = 0.05, kMaxBlur = 3.0;
constexpr double kLowRho = 0.1;
using Vec = Eigen::Matrix<double, kParams, 1>;
using Mat = Eigen::Matrix<double, kParams, kParams>;
using ShapeVec = Eigen::Matrix<double, kShape, 1>;
using ShapeMat = Eigen::Matrix<double, kShape, kShape>;

// Sums over the fitted pixels at one geometry (corners, σ) from which the cost, the Gauss–Newton
// normal equations and the best grey levels follow for any (lo, hi) without another pass. With
// model m = lo + (hi − lo)·W and g = ∂W/∂(h, σ) (h = the 8 free homography entries):
struct PassSums {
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
// footprint (σ_u, σ_v in cells, correlation), first cell bounds, and the model W.
struct Scratch {
  std::vector<double> su, sv, a00, a01, a10, a11, sx, sy, rho, w;
  std::vector<int> kx0, ky0;

  void Reserve(int n) {  // grows only: no allocation once warm
    if (static_cast<int>(su.size()) >= n) return;
    for (std::vector<double>* a : {&su, &sv, &a00, &a01, &a10, &a11, &sx, &sy, &rho, &w}) {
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

// Lane sums of the pass: Σ g gᵀ (lower triangle, row by row), Σ g, Σ g W, Σ g v, then n, Σ W,
// Σ W², Σ v, Σ v W, Σ v².
constexpr int kTri = kShape * (kShape + 1) / 2;
constexpr int kSumG = kTri, kSumGW = kSumG + kShape, kSumGV = kSumGW + kShape;
constexpr int kSumN = kSumGV + kShape;
constexpr int kSums = kSumN + 6;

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

// Adds the lane group at pixel k0 (model m; pattern position (su, sv), footprint (sx, sy) and
// isx = 1/sx, isy = 1/sy, cells) to the lane sums `acc`: g = ∂W/∂(h, σ) (h6, h7 from the pass's
// homography; dsigma = σ / (σ² + 1/12), 1/px) and the sums listed above kTri. Padding lanes get
// weight 0 in every sum.
KT_PASS_INLINE void AddPixelSums(const PixelSet& pixels, const Scratch& scratch, int k0, double h6,
                                 double h7, double dsigma, const Lanes& su, const Lanes& sv,
                                 const Lanes& sx, const Lanes& sy, const Lanes& isx,
                                 const Lanes& isy, const ModelLanes& m, Lanes* acc) {
  Lanes x, y, v, a00, a01, a10, a11;
  Load(&pixels.x[k0], x);
  Load(&pixels.y[k0], y);
  Load(&pixels.value[k0], v);
  Load(&scratch.a00[k0], a00);
  Load(&scratch.a01[k0], a01);
  Load(&scratch.a10[k0], a10);
  Load(&scratch.a11[k0], a11);
  Lanes weight;
  for (int l = 0; l < kLanes; ++l) weight[l] = k0 + l < pixels.count ? 1.0 : 0.0;
  const Lanes wu = m.du * -isx, wsx = m.dsx * -isx;
  const Lanes wv = m.dv * -isy, wsy = m.dsy * -isy;
  // ∂W/∂h at this pixel: ∂s/∂h = −A ∂x/∂h|s with x = (h0 su + h1 sv + h2, h3 su + h4 sv + h5)
  // / (h6 su + h7 sv + 1).
  const Lanes ex = -(wu * a00 + wv * a10), ey = -(wu * a01 + wv * a11);
  const Lanes iwh = 1.0 / (h6 * su + h7 * sv + 1.0);
  const Lanes fx = ex * iwh, fy = ey * iwh, fz = -(ex * x + ey * y) * iwh;
  const Lanes g[kShape] = {
      weight * (fx * su), weight * (fx * sv), weight * fx,
      weight * (fy * su), weight * (fy * sv), weight * fy,
      weight * (fz * su), weight * (fz * sv), weight * (dsigma * (sx * wsx + sy * wsy))};
  const Lanes W = m.w * weight;
  v *= weight;
  int e = 0;
  for (int a = 0; a < kShape; ++a) {
    for (int b = 0; b <= a; ++b, ++e) acc[e] += g[a] * g[b];
  }
  for (int a = 0; a < kShape; ++a) {
    acc[kSumG + a] += g[a];
    acc[kSumGW + a] += g[a] * W;
    acc[kSumGV + a] += g[a] * v;
  }
  acc[kSumN] += weight;
  acc[kSumN + 1] += W;
  acc[kSumN + 2] += W * W;
  acc[kSumN + 3] += v;
  acc[kSumN + 4] += v * W;
  acc[kSumN + 5] += v * v;
}

// The pass's sums from its lane sums (kSums entries, kLanes lanes each). Returns false when they
// are not finite.
KT_PASS_INLINE bool ReduceSums(const Lanes* acc, PassSums* sums) {
  static_assert(kLanes == 4, "the lane sums below add 4 lanes");
  double total[kSums];
  for (int s = 0; s < kSums; ++s) total[s] = (acc[s][0] + acc[s][1]) + (acc[s][2] + acc[s][3]);
  PassSums& S = *sums;
  int e = 0;
  for (int a = 0; a < kShape; ++a) {
    for (int b = 0; b <= a; ++b, ++e) S.gg(a, b) = S.gg(b, a) = total[e];
    S.g(a) = total[kSumG + a];
    S.gw(a) = total[kSumGW + a];
    S.gv(a) = total[kSumGV + a];
  }
  S.n = total[kSumN];
  S.w = total[kSumN + 1];
  S.ww = total[kSumN + 2];
  S.v = total[kSumN + 3];
  S.vw = total[kSumN + 4];
  S.vv = total[kSumN + 5];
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
  // degenerate. `scratch` receives the per-pixel values (reused between calls).
  KT_PASS_CLONES bool Pass(const Eigen::Matrix3d& H, const Eigen::Matrix3d& G, double sigma,
                           const PixelSet& pixels, PassSums* sums, Scratch* scratch) const {
    *sums = PassSums();
    scratch->Reserve(pixels.padded);
    const double se2 = sigma * sigma + 1.0 / 12.0;
    // Phase 1: each pixel's pattern position, local affine map and blur footprint. Phase 2 then
    // runs every pixel with the same (largest) number of cell bounds, so that its loops have
    // one trip count per pass (the extra bounds lie beyond 3.2 σ and only make the truncation
    // of the Gaussian smaller).
    int nbx = 2, nby = 2;
    const bool inside = Footprints(G, se2, pixels, scratch, nbx, nby);
    if (!inside || nbx > kMaxBounds || nby > kMaxBounds || nbx > hi_k_ - lo_k_ + 1 ||
        nby > hi_k_ - lo_k_ + 1) {
      return false;
    }
    Lanes acc[kSums] = {};
    ModelSums(H, sigma / se2, nbx, nby, pixels, scratch, acc);
    return ReduceSums(acc, sums);
  }

 private:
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
    const Lanes zero = {};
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
      const Lanes qx = se2 * (a00 * a00 + a01 * a01), qy = se2 * (a10 * a10 + a11 * a11);
      Lanes sx, sy;
      for (int l = 0; l < kLanes; ++l) {
        sx[l] = std::sqrt(qx[l]);
        sy[l] = std::sqrt(qy[l]);
      }
      // rho = std::clamp(cr, −0.9, 0.9) (a NaN stays NaN).
      const Lanes cr = se2 * (a00 * a10 + a01 * a11) / (sx * sy);
      const Lanes cr_top = 0.9 < cr ? zero + 0.9 : cr;
      const Lanes rho = cr < -0.9 ? zero - 0.9 : cr_top;
      LaneInts kx0, ky0;
      CellBounds(wv, su, sv, sx, sy, kx0, ky0, inside, nbx, nby);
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
  // homography, dsigma = σ / (σ² + 1/12) (1/px).
  KT_PASS_INLINE void ModelSums(const Eigen::Matrix3d& H, double dsigma, int nbx, int nby,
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
      Store(m.w, &scratch->w[k0]);
      AddPixelSums(pixels, *scratch, k0, h6, h7, dsigma, su, sv, sx, sy, isx, isy, m, acc);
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
// through the local affine map of G = H⁻¹) stays inside the pattern and its border of b cells
// around the n × n square. Coordinates relative to the origin (ox, oy); kLanes pixels at a time.
KT_PASS_CLONES void SelectPixels(const std::uint8_t* gray, int stride, const Eigen::Matrix3d& G,
                                 double ox, double oy, int xa, int xb, int ya, int yb, double se,
                                 int b, int n, PixelSet* pixels) {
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
      Lanes mx, my;
      for (int l = 0; l < kLanes; ++l) {
        mx[l] = reach * std::sqrt(qx[l]);
        my[l] = reach * std::sqrt(qy[l]);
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

// The geometry of one parameter vector: H, G and ∂h/∂q (columns i = 0…7).
struct Geometry {
  Eigen::Matrix3d H, G;
  Eigen::Matrix<double, 8, 8> dh_dq;
};

bool MakeGeometry(double n, const Vec& p, Geometry* geo) {
  std::array<Eigen::Matrix3d, 8> dH;
  if (!SquareToQuad(n, p.data(), &geo->H, &dH) || !InverseOf(geo->H, &geo->G)) return false;
  for (int i = 0; i < 8; ++i) {
    for (int r = 0; r < 8; ++r) geo->dh_dq(r, i) = dH[i](r / 3, r % 3);
  }
  return geo->dh_dq.allFinite();
}

// Normal equations of the 11 parameters (q, σ, lo, hi) from a pass's sums at levels (lo, hi).
void NormalEquations(const PassSums& S, const Geometry& geo, double lo, double hi, Mat* JtJ,
                     Vec* Jtr) {
  const double c = hi - lo;
  Eigen::Matrix<double, kShape, kShape> T = Eigen::Matrix<double, kShape, kShape>::Zero();
  T.topLeftCorner<8, 8>() = geo.dh_dq;
  T(8, 8) = 1.0;
  const ShapeMat gg = T.transpose() * S.gg * T;
  const ShapeVec g = T.transpose() * S.g, gw = T.transpose() * S.gw, gv = T.transpose() * S.gv;
  JtJ->topLeftCorner<kShape, kShape>() = c * c * gg;
  const ShapeVec g_lo = c * (g - gw), g_hi = c * gw;
  JtJ->block<kShape, 1>(0, 9) = g_lo;
  JtJ->block<kShape, 1>(0, 10) = g_hi;
  JtJ->block<1, kShape>(9, 0) = g_lo.transpose();
  JtJ->block<1, kShape>(10, 0) = g_hi.transpose();
  (*JtJ)(9, 9) = S.n - 2 * S.w + S.ww;
  (*JtJ)(9, 10) = (*JtJ)(10, 9) = S.w - S.ww;
  (*JtJ)(10, 10) = S.ww;
  Jtr->head<kShape>() = c * (gv - lo * (g - gw) - hi * gw);
  (*Jtr)(9) = (S.v - S.vw) - lo * (S.n - 2 * S.w + S.ww) - hi * (S.w - S.ww);
  (*Jtr)(10) = S.vw - lo * (S.w - S.ww) - hi * S.ww;
}

// The fit's start from the detected corners: an integer origin (ox, oy) near corner 0 and the
// corners relative to it in p(0 … 7). False when a corner is not finite, corner 0 is not within
// 1e7 px of the image origin, or the mean edge is shorter than min_edge_px.
bool StartCorners(const std::array<Eigen::Vector2d, 4>& corners, double min_edge_px, double* ox,
                  double* oy, Vec* p) {
  for (int k = 0; k < 4; ++k) {
    if (!corners[k].allFinite()) return false;
  }
  if (!(std::abs(corners[0].x()) < 1e7 && std::abs(corners[0].y()) < 1e7)) return false;
  *ox = std::floor(corners[0].x());
  *oy = std::floor(corners[0].y());
  double edge = 0.0;
  for (int k = 0; k < 4; ++k) {
    (*p)(2 * k) = corners[k].x() - *ox;
    (*p)(2 * k + 1) = corners[k].y() - *oy;
    edge += 0.25 * (corners[(k + 1) % 4] - corners[k]).norm();
  }
  return edge >= min_edge_px;
}

// The Levenberg–Marquardt fit of the parameters p (corners relative to the origin, px; σ, px;
// lo, hi, DN): the cost and normal equations at p, and the damping.
struct LmState {
  Vec p;
  double cost = 0.0;
  Mat JtJ;
  Vec Jtr;
  double lambda = 1e-3;
  bool converged = false;
  bool scratch_at_p = true;  // the scratch holds the last pass at (about) the current geometry
};

// The photometric start at p's geometry geo (one pass, whose sums give the best grey levels, the
// cost and the normal equations). False when the pass fails or the levels are not > 10 DN apart.
bool StartFit(const Fit& fit, const Geometry& geo, const PixelSet& pixels, Scratch* scratch,
              LmState* s) {
  PassSums sums;
  if (!fit.Pass(geo.H, geo.G, s->p(8), pixels, &sums, scratch)) return false;
  if (!sums.BestLevels(&s->p(9), &s->p(10)) || !(s->p(10) - s->p(9) > 10.0)) return false;
  s->cost = sums.Cost(s->p(9), s->p(10));
  NormalEquations(sums, geo, s->p(9), s->p(10), &s->JtJ, &s->Jtr);
  return true;
}

// One iteration: the damped step; a step that moves no corner by tol px or more ends the fit
// (converged; p takes it if its geometry is valid), any other is kept when the cost at it (with
// its best grey levels) is not higher. Returns false when the fit ends: converged, a non-finite
// step, or damping above 1e8.
bool LmIteration(const Fit& fit, const PixelSet& pixels, double tol, Scratch* scratch, LmState* s) {
  const int n = fit.n();
  Mat A = s->JtJ;
  for (int a = 0; a < kParams; ++a) A(a, a) *= 1.0 + s->lambda;
  const Vec delta = A.ldlt().solve(s->Jtr);
  if (!delta.allFinite()) return false;
  Vec q = s->p + delta;
  q(8) = std::clamp(q(8), kMinBlur, kMaxBlur);
  double step = 0.0;
  for (int k = 0; k < 8; ++k) step = std::max(step, std::abs(delta(k)));
  // A step below the tolerance ends the fit without another pass: it moves no corner by more
  // than the tolerance, so whether it lowers the cost no longer matters (the cost reported is
  // the one before it).
  if (step < tol) {
    Geometry geo_last;
    if (MakeGeometry(n, q, &geo_last)) s->p = q;
    s->converged = true;
    return false;
  }
  // The cost at the new geometry with its best grey levels (never above the step's levels).
  Geometry geo_new;
  PassSums sums_new;
  s->scratch_at_p = false;  // a pass that fails part-way has overwritten the scratch too
  bool ok = MakeGeometry(n, q, &geo_new) &&
            fit.Pass(geo_new.H, geo_new.G, q(8), pixels, &sums_new, scratch);
  double cost_new = 0.0;
  if (ok) {
    double lo = q(9), hi = q(10);
    if (sums_new.BestLevels(&lo, &hi) && sums_new.Cost(lo, hi) <= sums_new.Cost(q(9), q(10))) {
      q(9) = lo;
      q(10) = hi;
    }
    cost_new = sums_new.Cost(q(9), q(10));
    ok = std::isfinite(cost_new) && cost_new <= s->cost;
    s->scratch_at_p = ok;
  }
  if (ok) {
    s->p = q;
    s->cost = cost_new;
    NormalEquations(sums_new, geo_new, s->p(9), s->p(10), &s->JtJ, &s->Jtr);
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
bool QuadrantResiduals(const Fit& fit, const PixelSet& pixels, const LmState& s, Scratch* scratch,
                       TemplateRefineStats* st) {
  const Vec& p = s.p;
  Geometry geo_final;
  PassSums unused;
  if (!s.scratch_at_p && !(MakeGeometry(fit.n(), p, &geo_final) &&
                           fit.Pass(geo_final.H, geo_final.G, p(8), pixels, &unused, scratch))) {
    return false;
  }
  double ss[4] = {0.0, 0.0, 0.0, 0.0};
  int nq[4] = {0, 0, 0, 0};
  // Per quadrant also the square round its corner of the pattern (within the quadrant: every
  // family's square is at least 6 cells across, its half ≥ kCornerRegionCells).
  double cs[4] = {0.0, 0.0, 0.0, 0.0};
  int nc[4] = {0, 0, 0, 0};
  const double n = fit.n();
  const double half = 0.5 * n, lo = p(9), contrast = p(10) - p(9);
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

// The acceptance tests of a converged fit with parameters p, statistics st and corners `out`:
// corner shift, contrast (> 10 DN), overall and quadrant RMS within the options, finite corners.
bool Acceptable(const TemplateRefineOptions& o, const Vec& p, const TemplateRefineStats& st,
                const std::array<Eigen::Vector2d, 4>& out) {
  const double contrast = p(10) - p(9);
  return st.max_shift_px <= o.max_corner_shift_px && contrast > 10.0 &&
         st.rms_dn <= o.max_rms_fraction * contrast &&
         !(st.max_quadrant_rms_dn > o.max_quadrant_rms_fraction * contrast &&
           st.max_quadrant_rms_dn > o.min_quadrant_rms_ratio * st.min_quadrant_rms_dn) &&
         !(st.max_corner_rms_dn > o.max_corner_rms_fraction * contrast &&
           st.max_corner_rms_dn > o.min_corner_rms_ratio * st.rms_dn) &&
         out[0].allFinite() && out[1].allFinite() && out[2].allFinite() && out[3].allFinite();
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
      !(options.step_tolerance_px > 0.0) || !std::isfinite(options.step_tolerance_px)) {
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

bool TagTemplateRefiner::Refine(const std::uint8_t* gray, int width, int height, int stride, int id,
                                std::array<Eigen::Vector2d, 4>* corners,
                                TemplateRefineStats* stats) const {
  if (gray == nullptr) throw Error::Usage("TagTemplateRefiner::Refine: null image buffer");
  if (stride < width) throw Error::Usage("TagTemplateRefiner::Refine: stride < width");
  TemplateRefineStats st;
  if (stats != nullptr) *stats = st;
  if (corners == nullptr || id < 0 || id >= codes() || width < 8 || height < 8) return false;
  const TagCellPattern& pat = patterns_[id];
  const Fit fit(pat);
  const int n = fit.n();
  const int b = (pat.total_width - n) / 2;
  // Everything is computed relative to an integer origin near the tag (translation invariant;
  // keeps the homography well scaled).
  double ox = 0.0, oy = 0.0;
  LmState lm;
  if (!StartCorners(*corners, options_.min_edge_px, &ox, &oy, &lm.p)) return false;
  lm.p(8) = options_.initial_blur_px;
  Geometry geo;
  if (!MakeGeometry(n, lm.p, &geo)) return false;
  // The whole pattern (white ring included) must be inside the image.
  double x0, y0, x1, y1;
  if (!PatternBox(geo.H, b, n, ox, oy, &x0, &y0, &x1, &y1)) return false;
  if (!(x0 >= 0.0 && y0 >= 0.0 && x1 <= width - 1.0 && y1 <= height - 1.0)) {
    st.cut_by_border = true;
    if (stats != nullptr) *stats = st;
    return false;
  }
  // Pixels whose blur footprint (2.5 σ, at the largest blur the fit starts from) stays inside.
  // Scratch buffers are per thread (Refine is const and may run in parallel) and reused.
  thread_local PixelSet pixels;
  pixels.count = 0;
  const double se = std::sqrt(std::max(1.0, lm.p(8) * lm.p(8)) + 1.0 / 12.0);
  SelectPixels(gray, stride, geo.G, ox, oy, static_cast<int>(std::ceil(x0)),
               static_cast<int>(std::floor(x1)), static_cast<int>(std::ceil(y0)),
               static_cast<int>(std::floor(y1)), se, b, n, &pixels);
  pixels.Pad();
  const int count = pixels.count;
  st.pixels = count;
  if (stats != nullptr) *stats = st;
  if (count < n * n + n * n / 4) return false;

  // One pass per geometry; its sums give the best grey levels (the photometric start), the cost
  // and the normal equations.
  thread_local Scratch scratch;
  if (!StartFit(fit, geo, pixels, &scratch, &lm)) return false;
  int it = 0;
  while (it < options_.max_iterations &&
         LmIteration(fit, pixels, options_.step_tolerance_px, &scratch, &lm)) {
    ++it;
  }
  const Vec& p = lm.p;
  std::array<Eigen::Vector2d, 4> out;
  double shift = 0.0;
  for (int k = 0; k < 4; ++k) {
    out[k] = Eigen::Vector2d(p(2 * k) + ox, p(2 * k + 1) + oy);
    shift = std::max(shift, (out[k] - (*corners)[k]).norm());
  }
  st.converged = lm.converged;
  st.iterations = it + (lm.converged ? 1 : 0);
  st.blur_px = p(8);
  st.black_dn = p(9);
  st.white_dn = p(10);
  st.rms_dn = std::sqrt(std::max(0.0, lm.cost) / static_cast<double>(count));
  st.max_shift_px = shift;
  const bool converged = lm.converged && QuadrantResiduals(fit, pixels, lm, &scratch, &st);
  if (stats != nullptr) *stats = st;
  if (!converged || !Acceptable(options_, p, st, out)) return false;
  *corners = out;
  return true;
}

TemplateFitOutcome TagTemplateRefiner::RefineDetection(const std::uint8_t* gray, int width,
                                                       int height, int stride, int id,
                                                       std::array<Eigen::Vector2d, 4>* corners,
                                                       TemplateRefineStats* stats) const {
  TemplateRefineStats st;
  const bool fitted = Refine(gray, width, height, stride, id, corners, &st);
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
