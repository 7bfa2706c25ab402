// TagTemplateRefiner: whole-pattern AprilTag corner fit (see tag_template_refine.h).
#include "kinetrace/calib/tag_template_refine.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <string_view>

#include "apriltag_families.h"
#include "kinetrace/core/error.h"

namespace kt::calib {
namespace {

// The families with a normal (black outside) border, whose pattern the fit models.
constexpr std::string_view kRefinableFamilies[] = {"tag36h11", "tag25h9", "tag16h5", "tag36h10"};

// Standard normal CDF Φ and density φ tabulated on [−kTabMax, kTabMax] (linear interpolation:
// error < 2e-6, i.e. < 0.001 DN at 200 DN contrast).
constexpr double kTabMax = 8.0;
constexpr int kTabPerUnit = 128;
constexpr int kTabSize = static_cast<int>(2 * kTabMax * kTabPerUnit) + 2;

struct NormalTable {
  double cdf[kTabSize];
  double pdf[kTabSize];
  NormalTable() {
    for (int i = 0; i < kTabSize; ++i) {
      const double h = -kTabMax + static_cast<double>(i) / kTabPerUnit;
      cdf[i] = 0.5 * std::erfc(-h / std::sqrt(2.0));
      pdf[i] = std::exp(-0.5 * h * h) / std::sqrt(2.0 * 3.14159265358979323846);
    }
  }
  // Branch-free: beyond ±kTabMax the end entries (Φ = 0 / 1 to 1e-15, φ < 1e-14) are used; a NaN
  // argument gives the low end.
  void Eval(double h, double* c, double* p) const {
    constexpr double kTop = kTabSize - 1.0 - 1e-9;
    const double t = std::min(kTop, std::max(0.0, (h + kTabMax) * kTabPerUnit));
    const int i = static_cast<int>(t);
    const double f = t - i;
    *c = cdf[i] + f * (cdf[i + 1] - cdf[i]);
    *p = pdf[i] + f * (pdf[i + 1] - pdf[i]);
  }
};

const NormalTable& Table() {
  static const NormalTable table;
  return table;
}

// Homography taking the pattern square [0, n]² (corners (0,0), (n,0), (n,n), (0,n)) to the quad
// q (x0, y0, …, x3, y3), with H(2, 2) = 1. When dH is set it receives ∂H/∂q_i (i = 0…7): from
// A(q) h = b(q), ∂h/∂q_i = A⁻¹ (∂b/∂q_i − ∂A/∂q_i h) = (1 + x_k h6 + y_k h7) A⁻¹ e_i, where
// (x_k, y_k) is the pattern point of row i.
bool SquareToQuad(double n, const double* q, Eigen::Matrix3d* H,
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

// G = H⁻¹.
bool InverseOf(const Eigen::Matrix3d& H, Eigen::Matrix3d* G) {
  const double det = H.determinant();
  if (!std::isfinite(det) || std::abs(det) < 1e-12) return false;
  *G = H.inverse();
  return G->allFinite();
}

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
  ShapeMat gg = ShapeMat::Zero();  // Σ g gᵀ (lower triangle while accumulating)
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

struct Pixel {
  double x, y, value;  // relative to the fit's origin
};

// The pass is the fit's inner loop (3–5 passes per tag, each over ≈ 1000 pixels): GCC also builds
// it for x86-64-v3 CPUs (AVX2 + FMA) and picks the variant at load time from the CPU's features.
// (Not `arch=haswell`: GCC dispatches that on the CPU model, so AMD CPUs always ran the generic
// variant, 1.6× slower.) FMA changes the last bits of the sums, so fitted corners can differ from
// one CPU to another by ≈ 1e-12 px; on one machine the results are reproducible.
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && \
    !defined(__SANITIZE_ADDRESS__)
#define KT_PASS_CLONES __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define KT_PASS_CLONES
#endif

// A pixel's pattern position (su, sv), ∂s/∂x, blur footprint (σ_u, σ_v in cells, correlation)
// and its first cell bounds.
struct PixelGeometry {
  double su, sv, a00, a01, a10, a11, sx, sy, rho;
  int kx0, ky0;
};

// Per pass: the pixels' geometry; ∂W/∂(h, σ) (one column per pixel), W and the grey value.
struct Scratch {
  std::vector<PixelGeometry> geo;
  Eigen::Matrix<double, kShape, Eigen::Dynamic> g;
  Eigen::VectorXd w, v;
};

// floor / ceil for values well inside the int range, without a libm call.
inline int FloorInt(double x) {
  const int i = static_cast<int>(x);
  return i - (static_cast<double>(i) > x ? 1 : 0);
}
inline int CeilInt(double x) {
  const int i = static_cast<int>(x);
  return i + (static_cast<double>(i) < x ? 1 : 0);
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
  // fills `sums` (the derivative sums only when `derivatives` is set).
  // Returns false when a pixel's blur footprint is too wide or the geometry degenerate.
  // `scratch` holds the per-pixel rows (reused between calls).
  KT_PASS_CLONES bool Pass(const Eigen::Matrix3d& H, const Eigen::Matrix3d& G, double sigma,
                           const Pixel* pixels, int count, bool derivatives, PassSums* sums,
                           Scratch* scratch) const {
    *sums = PassSums();
    if (derivatives && scratch->g.cols() < count) {  // grows only: no allocation once warm
      const Eigen::Index cap = std::max<Eigen::Index>(count, 2 * scratch->g.cols());
      scratch->g.resize(kShape, cap);
      scratch->w.resize(cap);
      scratch->v.resize(cap);
    }
    const double se2 = sigma * sigma + 1.0 / 12.0;
    const double dsigma = sigma / se2;
    const NormalTable& tab = Table();
    constexpr int nv = kMaxPadded + 1;
    const double g00 = G(0, 0), g01 = G(0, 1), g02 = G(0, 2), g10 = G(1, 0), g11 = G(1, 1),
                 g12 = G(1, 2), g20 = G(2, 0), g21 = G(2, 1), g22 = G(2, 2);
    const double h6 = H(2, 0), h7 = H(2, 1);
    double Cx[kMaxBounds], Px[kMaxBounds], Hx[kMaxBounds];
    double Cy[kMaxBounds], Py[kMaxBounds], Hy[kMaxBounds];
    double P1[kMaxBounds], P2[kMaxBounds], P3[kMaxBounds];
    double Mx[kMaxBounds], Dx[kMaxBounds], Sx[kMaxBounds];
    PassSums& S = *sums;
    // Phase 1: each pixel's pattern position, local affine map and blur footprint. Phase 2 then
    // runs every pixel with the same (largest) number of cell bounds, so that its loops have
    // one trip count per pass (the extra bounds lie beyond 3.2 σ and only make the truncation
    // of the Gaussian smaller).
    if (static_cast<int>(scratch->geo.size()) < count) scratch->geo.resize(count);
    int nbx = 2, nby = 2;
    for (int k = 0; k < count; ++k) {
      const Pixel& px = pixels[k];
      PixelGeometry& q = scratch->geo[k];
      const double wv = g20 * px.x + g21 * px.y + g22;
      if (!(std::abs(wv) > 1e-12)) return false;
      const double iw = 1.0 / wv;
      q.su = (g00 * px.x + g01 * px.y + g02) * iw;
      q.sv = (g10 * px.x + g11 * px.y + g12) * iw;
      q.a00 = (g00 - q.su * g20) * iw;
      q.a01 = (g01 - q.su * g21) * iw;
      q.a10 = (g10 - q.sv * g20) * iw;
      q.a11 = (g11 - q.sv * g21) * iw;
      q.sx = std::sqrt(se2 * (q.a00 * q.a00 + q.a01 * q.a01));
      q.sy = std::sqrt(se2 * (q.a10 * q.a10 + q.a11 * q.a11));
      q.rho = std::clamp(se2 * (q.a00 * q.a10 + q.a01 * q.a11) / (q.sx * q.sy), -0.9, 0.9);
      // (Footprints beyond the padded grid are rejected below; clamp before converting.)
      const double ux0 = std::max(q.su - 3.2 * q.sx, -1e6), ux1 = std::min(q.su + 3.2 * q.sx, 1e6);
      const double uy0 = std::max(q.sv - 3.2 * q.sy, -1e6), uy1 = std::min(q.sv + 3.2 * q.sy, 1e6);
      if (!(ux0 <= ux1 && uy0 <= uy1)) return false;
      q.kx0 = FloorInt(ux0);
      q.ky0 = FloorInt(uy0);
      if (q.kx0 < lo_k_ || q.ky0 < lo_k_ || CeilInt(ux1) > hi_k_ || CeilInt(uy1) > hi_k_) {
        return false;
      }
      nbx = std::max(nbx, CeilInt(ux1) - q.kx0 + 1);
      nby = std::max(nby, CeilInt(uy1) - q.ky0 + 1);
    }
    if (nbx > kMaxBounds || nby > kMaxBounds || nbx > hi_k_ - lo_k_ + 1 ||
        nby > hi_k_ - lo_k_ + 1) {
      return false;
    }
    for (int k = 0; k < count; ++k) {
      const Pixel& px = pixels[k];
      const PixelGeometry& q = scratch->geo[k];
      const double su = q.su, sv = q.sv, sx = q.sx, sy = q.sy, rho = q.rho;
      const double a00 = q.a00, a01 = q.a01, a10 = q.a10, a11 = q.a11;
      const double isx = 1.0 / sx, isy = 1.0 / sy;
      // The window of nbx × nby bounds, shifted inward where it would leave the padded grid.
      const int kx0 = std::min(q.kx0, hi_k_ - nbx + 1), ky0 = std::min(q.ky0, hi_k_ - nby + 1);
      for (int i = 0; i < nbx; ++i) {
        Hx[i] = (kx0 + i - su) * isx;
        tab.Eval(Hx[i], &Cx[i], &Px[i]);
      }
      for (int j = 0; j < nby; ++j) {
        Hy[j] = (ky0 + j - sv) * isy;
        tab.Eval(Hy[j], &Cy[j], &Py[j]);
      }
      // Separable part: W = Σ_j my_j Σ_i c_ij mx_i (cell masses mx_i = Φ(h_{i+1}) − Φ(h_i)).
      double W = 0.0, dWu = 0.0, dWv = 0.0, dWsx = 0.0, dWsy = 0.0;
      for (int i = 0; i + 1 < nbx; ++i) {
        Mx[i] = Cx[i + 1] - Cx[i];
        Dx[i] = Px[i + 1] - Px[i];
        Sx[i] = Px[i + 1] * Hx[i + 1] - Px[i] * Hx[i];
      }
      const double* cell_row = &cells_[(ky0 + off_) * kMaxPadded + kx0 + off_];
      for (int j = 0; j + 1 < nby; ++j, cell_row += kMaxPadded) {
        double R = 0.0, Du = 0.0, Ds = 0.0;
        if (derivatives) {
          for (int i = 0; i + 1 < nbx; ++i) {
            const double c = cell_row[i];
            R += c * Mx[i];
            Du += c * Dx[i];
            Ds += c * Sx[i];
          }
        } else {
          for (int i = 0; i + 1 < nbx; ++i) R += cell_row[i] * Mx[i];
        }
        const double my = Cy[j + 1] - Cy[j];
        W += my * R;
        if (derivatives) {
          dWu += my * Du;
          dWsx += my * Ds;
          dWv += (Py[j + 1] - Py[j]) * R;
          dWsy += (Py[j + 1] * Hy[j + 1] - Py[j] * Hy[j]) * R;
        }
      }
      // Correlation (tetrachoric series of the bivariate normal CDF at every grid vertex, to ρ⁴):
      // Σ_j φ(k_j) Σ_i d_ij φ(h_i) [ρ + ρ²/2 He1(h) He1(k) + ρ³/6 He2 He2 + ρ⁴/24 He3 He3].
      // For |ρ| < kLowRho the ρ³ and ρ⁴ terms are dropped: |He2·φ| ≤ 0.4 and the vertex weights of
      // a footprint sum to ≤ 4 in magnitude, so they change W by < 4 · 0.16 · 0.1³/6 ≈ 1e-4
      // (0.02 DN at 200 DN contrast).
      if (rho != 0.0) {
        const double* vrow = &vertex_[(ky0 + off_) * nv + kx0 + off_];
        const double r1 = rho, r2 = rho * rho / 2.0;
        double corr = 0.0;
        for (int i = 0; i < nbx; ++i) P1[i] = Px[i] * Hx[i];
        if (std::abs(rho) < kLowRho) {
          for (int j = 0; j < nby; ++j, vrow += nv) {
            double s0 = 0.0, s1 = 0.0;
            for (int i = 0; i < nbx; ++i) {
              s0 += vrow[i] * Px[i];
              s1 += vrow[i] * P1[i];
            }
            corr += Py[j] * (r1 * s0 + r2 * Hy[j] * s1);
          }
        } else {
          for (int i = 0; i < nbx; ++i) {
            const double h = Hx[i];
            P2[i] = Px[i] * (h * h - 1.0);
            P3[i] = Px[i] * (h * h * h - 3.0 * h);
          }
          const double r3 = rho * rho * rho / 6.0, r4 = rho * rho * rho * rho / 24.0;
          for (int j = 0; j < nby; ++j, vrow += nv) {
            double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
            for (int i = 0; i < nbx; ++i) {
              const double d = vrow[i];
              s0 += d * Px[i];
              s1 += d * P1[i];
              s2 += d * P2[i];
              s3 += d * P3[i];
            }
            const double kk = Hy[j];
            corr += Py[j] * (r1 * s0 + r2 * kk * s1 + r3 * (kk * kk - 1.0) * s2 +
                             r4 * (kk * kk * kk - 3.0 * kk) * s3);
          }
        }
        W += corr;
      }
      const double v = px.value;
      S.n += 1.0;
      S.w += W;
      S.ww += W * W;
      S.v += v;
      S.vw += v * W;
      S.vv += v * v;
      if (!derivatives) continue;
      dWu *= -isx;
      dWsx *= -isx;
      dWv *= -isy;
      dWsy *= -isy;
      // ∂W/∂h at this pixel: ∂s/∂h = −A ∂x/∂h|s with x = (h0 su + h1 sv + h2, h3 su + h4 sv + h5)
      // / (h6 su + h7 sv + 1).
      const double ex = -(dWu * a00 + dWv * a10), ey = -(dWu * a01 + dWv * a11);
      const double iwh = 1.0 / (h6 * su + h7 * sv + 1.0);
      const double fx = ex * iwh, fy = ey * iwh, fz = -(ex * px.x + ey * px.y) * iwh;
      double* g = scratch->g.col(k).data();
      g[0] = fx * su;
      g[1] = fx * sv;
      g[2] = fx;
      g[3] = fy * su;
      g[4] = fy * sv;
      g[5] = fy;
      g[6] = fz * su;
      g[7] = fz * sv;
      g[8] = dsigma * (sx * dWsx + sy * dWsy);
      scratch->w(k) = W;
      scratch->v(k) = v;
    }
    if (derivatives) {
      const auto J = scratch->g.leftCols(count);
      S.gg.noalias() = J * J.transpose();
      S.g = J.rowwise().sum();
      S.gw.noalias() = J * scratch->w.head(count);
      S.gv.noalias() = J * scratch->v.head(count);
    }
    return std::isfinite(S.vv) && S.gg.allFinite();
  }

 private:
  double Cell(int c, int r) const { return cells_[r * kMaxPadded + c]; }

  int n_ = 0, np_ = 0, off_ = 0, lo_k_ = 0, hi_k_ = 0;
  double cells_[kMaxPadded * kMaxPadded];
  double vertex_[(kMaxPadded + 1) * (kMaxPadded + 1)];
};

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

}  // namespace

TagTemplateRefiner::TagTemplateRefiner(const std::string& family,
                                       const TemplateRefineOptions& options)
    : family_(family), options_(options) {
  const internal::AprilTagFamilyFns* fns = nullptr;
  for (std::string_view name : kRefinableFamilies) {
    if (family == name) fns = internal::FindAprilTagFamily(name);
  }
  if (fns == nullptr) {
    throw Error::BadInput("", "TagTemplateRefiner: unsupported AprilTag family '" + family +
                                  "' (tag36h11, tag25h9, tag16h5, tag36h10)");
  }
  if (options.max_iterations < 1) throw Error::Usage("TagTemplateRefiner: max_iterations < 1");
  if (!(options.max_corner_shift_px > 0.0) || !std::isfinite(options.max_corner_shift_px) ||
      !(options.initial_blur_px > 0.0) || !std::isfinite(options.initial_blur_px) ||
      !(options.min_edge_px >= 0.0) || !(options.max_rms_fraction > 0.0) ||
      !(options.max_quadrant_rms_fraction > 0.0) || !(options.min_quadrant_rms_ratio >= 1.0) ||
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
  return std::find(std::begin(kRefinableFamilies), std::end(kRefinableFamilies), family) !=
         std::end(kRefinableFamilies);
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
  const double bd = b, nd = n;
  // Everything is computed relative to an integer origin near the tag (translation invariant;
  // keeps the homography well scaled).
  for (int k = 0; k < 4; ++k) {
    if (!(*corners)[k].allFinite()) return false;
  }
  if (!(std::abs((*corners)[0].x()) < 1e7 && std::abs((*corners)[0].y()) < 1e7)) return false;
  const double ox = std::floor((*corners)[0].x()), oy = std::floor((*corners)[0].y());
  Vec p;
  double edge = 0.0;
  for (int k = 0; k < 4; ++k) {
    p(2 * k) = (*corners)[k].x() - ox;
    p(2 * k + 1) = (*corners)[k].y() - oy;
    edge += 0.25 * ((*corners)[(k + 1) % 4] - (*corners)[k]).norm();
  }
  if (!(edge >= options_.min_edge_px)) return false;
  p(8) = options_.initial_blur_px;
  Geometry geo;
  if (!MakeGeometry(n, p, &geo)) return false;
  const Eigen::Matrix3d& H = geo.H;
  const Eigen::Matrix3d& G = geo.G;
  // The whole pattern (white ring included) must be inside the image.
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  const double ext[4][2] = {{-bd, -bd}, {nd + bd, -bd}, {nd + bd, nd + bd}, {-bd, nd + bd}};
  for (const auto& e : ext) {
    const Eigen::Vector3d q = H * Eigen::Vector3d(e[0], e[1], 1.0);
    if (!(q.z() > 0.0)) return false;
    x0 = std::min(x0, q.x() / q.z() + ox);
    y0 = std::min(y0, q.y() / q.z() + oy);
    x1 = std::max(x1, q.x() / q.z() + ox);
    y1 = std::max(y1, q.y() / q.z() + oy);
  }
  if (!(x0 >= 0.0 && y0 >= 0.0 && x1 <= width - 1.0 && y1 <= height - 1.0)) {
    st.cut_by_border = true;
    if (stats != nullptr) *stats = st;
    return false;
  }
  // Pixels whose blur footprint (2.5 σ, at the largest blur the fit starts from) stays inside.
  // Scratch buffers are per thread (Refine is const and may run in parallel) and reused.
  thread_local std::vector<Pixel> pixels;
  pixels.clear();
  const double se = std::sqrt(std::max(1.0, p(8) * p(8)) + 1.0 / 12.0);
  for (int y = static_cast<int>(std::ceil(y0)); y <= static_cast<int>(std::floor(y1)); ++y) {
    const std::uint8_t* row = gray + static_cast<std::ptrdiff_t>(y) * stride;
    const double yr = y - oy;
    for (int x = static_cast<int>(std::ceil(x0)); x <= static_cast<int>(std::floor(x1)); ++x) {
      const double xr = x - ox;
      const double wv = G(2, 0) * xr + G(2, 1) * yr + G(2, 2);
      const double su = (G(0, 0) * xr + G(0, 1) * yr + G(0, 2)) / wv;
      const double sv = (G(1, 0) * xr + G(1, 1) * yr + G(1, 2)) / wv;
      const double a00 = (G(0, 0) - su * G(2, 0)) / wv, a01 = (G(0, 1) - su * G(2, 1)) / wv;
      const double a10 = (G(1, 0) - sv * G(2, 0)) / wv, a11 = (G(1, 1) - sv * G(2, 1)) / wv;
      const double mx = 2.5 * se * std::sqrt(a00 * a00 + a01 * a01);
      const double my = 2.5 * se * std::sqrt(a10 * a10 + a11 * a11);
      if (su < -b + mx || su > n + b - mx || sv < -b + my || sv > n + b - my) continue;
      pixels.push_back({xr, yr, static_cast<double>(row[x])});
    }
  }
  const int count = static_cast<int>(pixels.size());
  st.pixels = count;
  if (stats != nullptr) *stats = st;
  if (count < n * n + n * n / 4) return false;

  // One pass per geometry; its sums give the best grey levels (the photometric start), the cost
  // and the normal equations.
  thread_local Scratch scratch;
  PassSums sums;
  if (!fit.Pass(geo.H, geo.G, p(8), pixels.data(), count, true, &sums, &scratch)) return false;
  if (!sums.BestLevels(&p(9), &p(10)) || !(p(10) - p(9) > 10.0)) return false;
  double cost = sums.Cost(p(9), p(10));
  Mat JtJ;
  Vec Jtr;
  NormalEquations(sums, geo, p(9), p(10), &JtJ, &Jtr);
  double lambda = 1e-3;
  bool converged = false;
  bool scratch_at_p = true;  // the scratch holds the last pass at (about) the current geometry
  int it = 0;
  const double tol = options_.step_tolerance_px;
  for (; it < options_.max_iterations; ++it) {
    Mat A = JtJ;
    for (int a = 0; a < kParams; ++a) A(a, a) *= 1.0 + lambda;
    const Vec delta = A.ldlt().solve(Jtr);
    if (!delta.allFinite()) break;
    Vec q = p + delta;
    q(8) = std::clamp(q(8), kMinBlur, kMaxBlur);
    double step = 0.0;
    for (int k = 0; k < 8; ++k) step = std::max(step, std::abs(delta(k)));
    // A step below the tolerance ends the fit without another pass: it moves no corner by more
    // than the tolerance, so whether it lowers the cost no longer matters (the cost reported is
    // the one before it).
    if (step < tol) {
      Geometry geo_last;
      if (MakeGeometry(n, q, &geo_last)) p = q;
      converged = true;
      break;
    }
    // The cost at the new geometry with its best grey levels (never above the step's levels).
    Geometry geo_new;
    PassSums sums_new;
    scratch_at_p = false;  // a pass that fails part-way has overwritten the scratch too
    bool ok = MakeGeometry(n, q, &geo_new) &&
              fit.Pass(geo_new.H, geo_new.G, q(8), pixels.data(), count, true, &sums_new, &scratch);
    double cost_new = 0.0;
    if (ok) {
      double lo = q(9), hi = q(10);
      if (sums_new.BestLevels(&lo, &hi) && sums_new.Cost(lo, hi) <= sums_new.Cost(q(9), q(10))) {
        q(9) = lo;
        q(10) = hi;
      }
      cost_new = sums_new.Cost(q(9), q(10));
      ok = std::isfinite(cost_new) && cost_new <= cost;
      scratch_at_p = ok;
    }
    if (ok) {
      p = q;
      cost = cost_new;
      NormalEquations(sums_new, geo_new, p(9), p(10), &JtJ, &Jtr);
      lambda = std::max(1e-7, lambda / 4.0);
    } else {
      lambda *= 8.0;
      if (lambda > 1e8) break;
    }
  }
  std::array<Eigen::Vector2d, 4> out;
  double shift = 0.0;
  for (int k = 0; k < 4; ++k) {
    out[k] = Eigen::Vector2d(p(2 * k) + ox, p(2 * k + 1) + oy);
    shift = std::max(shift, (out[k] - (*corners)[k]).norm());
  }
  st.converged = converged;
  st.iterations = it + (converged ? 1 : 0);
  st.blur_px = p(8);
  st.black_dn = p(9);
  st.white_dn = p(10);
  st.rms_dn = std::sqrt(std::max(0.0, cost) / static_cast<double>(count));
  st.max_shift_px = shift;
  // Quadrant residuals: a tag partly hidden by another object fits the rest of its pattern well
  // and leaves its overall RMS low, but the hidden part's quadrant is poorly fitted, and the
  // corners there are extrapolated. (The scratch's last pass is at the final geometry, or within
  // the step tolerance of it, unless the last pass was a rejected step.)
  if (converged) {
    Geometry geo_final;
    PassSums unused;
    if (scratch_at_p ||
        (MakeGeometry(n, p, &geo_final) &&
         fit.Pass(geo_final.H, geo_final.G, p(8), pixels.data(), count, true, &unused, &scratch))) {
      double ss[4] = {0.0, 0.0, 0.0, 0.0};
      int nq[4] = {0, 0, 0, 0};
      const double half = 0.5 * nd, lo = p(9), contrast = p(10) - p(9);
      for (int k = 0; k < count; ++k) {
        const PixelGeometry& q = scratch.geo[k];
        const int quadrant = (q.su > half ? 1 : 0) + (q.sv > half ? 2 : 0);
        const double r = scratch.v(k) - lo - contrast * scratch.w(k);
        ss[quadrant] += r * r;
        ++nq[quadrant];
      }
      st.min_quadrant_rms_dn = std::numeric_limits<double>::infinity();
      for (int k = 0; k < 4; ++k) {
        if (nq[k] == 0) continue;
        st.max_quadrant_rms_dn = std::max(st.max_quadrant_rms_dn, std::sqrt(ss[k] / nq[k]));
        st.min_quadrant_rms_dn = std::min(st.min_quadrant_rms_dn, std::sqrt(ss[k] / nq[k]));
      }
    } else {
      converged = false;
    }
  }
  if (stats != nullptr) *stats = st;
  if (!converged || !(shift <= options_.max_corner_shift_px) || !(p(10) - p(9) > 10.0) ||
      !(st.rms_dn <= options_.max_rms_fraction * (p(10) - p(9))) ||
      (st.max_quadrant_rms_dn > options_.max_quadrant_rms_fraction * (p(10) - p(9)) &&
       st.max_quadrant_rms_dn > options_.min_quadrant_rms_ratio * st.min_quadrant_rms_dn) ||
      !out[0].allFinite() || !out[1].allFinite() || !out[2].allFinite() || !out[3].allFinite()) {
    return false;
  }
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

}  // namespace kt::calib
