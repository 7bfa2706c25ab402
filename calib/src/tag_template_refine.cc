// TagTemplateRefiner: whole-pattern AprilTag corner fit (see tag_template_refine.h).
#include "kinetrace/calib/tag_template_refine.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstddef>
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
  void Eval(double h, double* c, double* p) const {
    if (h <= -kTabMax) {
      *c = 0.0;
      *p = 0.0;
      return;
    }
    if (h >= kTabMax) {
      *c = 1.0;
      *p = 0.0;
      return;
    }
    const double t = (h + kTabMax) * kTabPerUnit;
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

// G = H⁻¹ and, when dG is set, ∂G/∂q_i = −G (∂H/∂q_i) G.
bool InverseOf(double n, const double* q, Eigen::Matrix3d* G,
               std::array<Eigen::Matrix3d, 8>* dG = nullptr) {
  Eigen::Matrix3d H;
  std::array<Eigen::Matrix3d, 8> dH;
  if (!SquareToQuad(n, q, &H, dG != nullptr ? &dH : nullptr)) return false;
  const double det = H.determinant();
  if (!std::isfinite(det) || std::abs(det) < 1e-12) return false;
  *G = H.inverse();
  if (!G->allFinite()) return false;
  if (dG != nullptr) {
    for (int i = 0; i < 8; ++i) (*dG)[i] = -(*G) * dH[i] * (*G);
  }
  return true;
}

constexpr int kParams = 11;  // 8 corner coordinates, σ, lo, hi
constexpr int kMaxBounds = 24;
constexpr double kMinBlur = 0.05, kMaxBlur = 3.0;
using Vec = Eigen::Matrix<double, kParams, 1>;
using Mat = Eigen::Matrix<double, kParams, kParams>;

struct Pixel {
  double x, y, value;
};

// The fit of one tag: padded cell grid (white outside the pattern) and its vertex differences.
class Fit {
 public:
  Fit(const TagCellPattern& p) : n_(p.width_at_border) {
    const int b = (p.total_width - p.width_at_border) / 2;
    np_ = p.total_width + 2 * kPad;
    off_ = b + kPad;
    lo_k_ = -off_ + 1;
    hi_k_ = np_ - off_ - 1;
    ring_ = b;
    cells_.assign(static_cast<std::size_t>(np_) * np_, 1.0);
    for (int r = 0; r < p.total_width; ++r) {
      for (int c = 0; c < p.total_width; ++c) {
        cells_[(r + kPad) * np_ + c + kPad] = p.white[r * p.total_width + c];
      }
    }
    const int nv = np_ + 1;
    vertex_.assign(static_cast<std::size_t>(nv) * nv, 0.0);
    for (int r = 1; r < np_; ++r) {
      for (int c = 1; c < np_; ++c) {
        vertex_[r * nv + c] = Cell(c - 1, r - 1) - Cell(c, r - 1) - Cell(c - 1, r) + Cell(c, r);
      }
    }
  }

  int n() const { return n_; }
  int ring() const { return ring_; }

  // Cell at padded indices.
  double Cell(int c, int r) const { return cells_[r * np_ + c]; }

  // Evaluates cost (and, when JtJ is set, the normal equations) at parameters p over `pixels`.
  // Returns false when the homography is degenerate or a pixel's blur footprint is too wide.
  bool Eval(const Vec& p, const std::vector<Pixel>& pixels, double* cost, Mat* JtJ, Vec* Jtr,
            std::vector<double>* white = nullptr) const {
    Eigen::Matrix3d G;
    std::array<Eigen::Matrix3d, 8> dG;
    if (!InverseOf(n_, p.data(), &G, JtJ != nullptr ? &dG : nullptr)) return false;
    if (JtJ != nullptr) {
      JtJ->setZero();
      Jtr->setZero();
    }
    const double sigma = p(8), lo = p(9), hi = p(10), contrast = hi - lo;
    const double se2 = sigma * sigma + 1.0 / 12.0;
    const NormalTable& tab = Table();
    const int nv = np_ + 1;
    double sum = 0.0;
    if (white != nullptr) white->resize(pixels.size());
    double Cx[kMaxBounds], Px[kMaxBounds], Hx[kMaxBounds];
    double Cy[kMaxBounds], Py[kMaxBounds], Hy[kMaxBounds];
    for (std::size_t k = 0; k < pixels.size(); ++k) {
      const Pixel& px = pixels[k];
      const double wv = G(2, 0) * px.x + G(2, 1) * px.y + G(2, 2);
      if (!(std::abs(wv) > 1e-12)) return false;
      const double su = (G(0, 0) * px.x + G(0, 1) * px.y + G(0, 2)) / wv;
      const double sv = (G(1, 0) * px.x + G(1, 1) * px.y + G(1, 2)) / wv;
      const double a00 = (G(0, 0) - su * G(2, 0)) / wv, a01 = (G(0, 1) - su * G(2, 1)) / wv;
      const double a10 = (G(1, 0) - sv * G(2, 0)) / wv, a11 = (G(1, 1) - sv * G(2, 1)) / wv;
      const double sx = std::sqrt(se2 * (a00 * a00 + a01 * a01));
      const double sy = std::sqrt(se2 * (a10 * a10 + a11 * a11));
      double rho = se2 * (a00 * a10 + a01 * a11) / (sx * sy);
      rho = std::clamp(rho, -0.9, 0.9);
      const int kx0 = std::max(lo_k_, static_cast<int>(std::floor(su - 3.2 * sx)));
      const int kx1 = std::min(hi_k_, static_cast<int>(std::ceil(su + 3.2 * sx)));
      const int ky0 = std::max(lo_k_, static_cast<int>(std::floor(sv - 3.2 * sy)));
      const int ky1 = std::min(hi_k_, static_cast<int>(std::ceil(sv + 3.2 * sy)));
      const int nbx = kx1 - kx0 + 1, nby = ky1 - ky0 + 1;
      if (nbx < 2 || nby < 2 || nbx > kMaxBounds || nby > kMaxBounds) return false;
      for (int i = 0; i < nbx; ++i) {
        Hx[i] = (kx0 + i - su) / sx;
        tab.Eval(Hx[i], &Cx[i], &Px[i]);
      }
      for (int j = 0; j < nby; ++j) {
        Hy[j] = (ky0 + j - sv) / sy;
        tab.Eval(Hy[j], &Cy[j], &Py[j]);
      }
      // Separable part: W = Σ_j Py_j Σ_i c_ij Px_i (cell masses Px_i = Φ(h_{i+1}) − Φ(h_i)).
      double W = 0.0, dWu = 0.0, dWv = 0.0, dWsx = 0.0, dWsy = 0.0;
      for (int j = 0; j + 1 < nby; ++j) {
        const double* row = &cells_[(ky0 + j + off_) * np_ + kx0 + off_];
        double R = 0.0, Du = 0.0, Ds = 0.0;
        for (int i = 0; i + 1 < nbx; ++i) {
          const double c = row[i];
          R += c * (Cx[i + 1] - Cx[i]);
          Du += c * (Px[i + 1] - Px[i]);
          Ds += c * (Px[i + 1] * Hx[i + 1] - Px[i] * Hx[i]);
        }
        const double my = Cy[j + 1] - Cy[j];
        const double dy = Py[j + 1] - Py[j];
        const double dys = Py[j + 1] * Hy[j + 1] - Py[j] * Hy[j];
        W += my * R;
        dWu -= my * Du / sx;
        dWsx -= my * Ds / sx;
        dWv -= dy * R / sy;
        dWsy -= dys * R / sy;
      }
      // Correlation (tetrachoric series of the bivariate normal CDF at every grid vertex).
      if (rho != 0.0) {
        const double r2 = rho * rho / 2.0, r3 = rho * rho * rho / 6.0,
                     r4 = rho * rho * rho * rho / 24.0;
        double corr = 0.0;
        for (int j = 0; j < nby; ++j) {
          const double* vrow = &vertex_[(ky0 + j + off_) * nv + kx0 + off_];
          const double k = Hy[j], k2 = k * k - 1.0, k3 = k * k * k - 3.0 * k;
          double acc = 0.0;
          for (int i = 0; i < nbx; ++i) {
            const double d = vrow[i];
            if (d == 0.0) continue;
            const double h = Hx[i];
            acc += d * Px[i] *
                   (rho + r2 * h * k + r3 * (h * h - 1.0) * k2 + r4 * (h * h * h - 3.0 * h) * k3);
          }
          corr += Py[j] * acc;
        }
        W += corr;
      }
      if (white != nullptr) (*white)[k] = W;
      const double r = px.value - (lo + contrast * W);
      sum += r * r;
      if (JtJ == nullptr) continue;
      Vec J;
      for (int q = 0; q < 8; ++q) {
        const Eigen::Matrix3d& D = dG[q];
        const double dw = D(2, 0) * px.x + D(2, 1) * px.y + D(2, 2);
        const double dsu = (D(0, 0) * px.x + D(0, 1) * px.y + D(0, 2) - su * dw) / wv;
        const double dsv = (D(1, 0) * px.x + D(1, 1) * px.y + D(1, 2) - sv * dw) / wv;
        J(q) = contrast * (dWu * dsu + dWv * dsv);
      }
      J(8) = contrast * (sigma / se2) * (sx * dWsx + sy * dWsy);
      J(9) = 1.0 - W;
      J(10) = W;
      *Jtr += r * J;
      JtJ->selfadjointView<Eigen::Lower>().rankUpdate(J);
    }
    if (JtJ != nullptr) {
      for (int a = 0; a < kParams; ++a) {
        for (int b = a + 1; b < kParams; ++b) (*JtJ)(a, b) = (*JtJ)(b, a);
      }
    }
    *cost = sum;
    return std::isfinite(sum);
  }

 private:
  static constexpr int kPad = 4;
  int n_ = 0, np_ = 0, off_ = 0, lo_k_ = 0, hi_k_ = 0, ring_ = 0;
  std::vector<double> cells_;
  std::vector<double> vertex_;
};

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
      !(options.min_edge_px >= 0.0) || !(options.max_rms_fraction > 0.0)) {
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
    // Black everywhere but the white ring just outside the black square and the 1-bits.
    p.white.assign(static_cast<std::size_t>(tw) * tw, 0);
    const int ring = (tw - (n + 2)) / 2;
    for (int r = 0; r < tw; ++r) {
      for (int c = 0; c < tw; ++c) {
        const bool on_ring = (r == ring || r == tw - 1 - ring || c == ring || c == tw - 1 - ring) &&
                             r >= ring && r <= tw - 1 - ring && c >= ring && c <= tw - 1 - ring;
        if (on_ring) p.white[r * tw + c] = 1;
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
  Vec p;
  double edge = 0.0;
  for (int k = 0; k < 4; ++k) {
    if (!(*corners)[k].allFinite()) return false;
    p(2 * k) = (*corners)[k].x();
    p(2 * k + 1) = (*corners)[k].y();
    edge += 0.25 * ((*corners)[(k + 1) % 4] - (*corners)[k]).norm();
  }
  if (!(edge >= options_.min_edge_px)) return false;
  p(8) = options_.initial_blur_px;
  Eigen::Matrix3d H, G;
  if (!SquareToQuad(n, p.data(), &H) || !InverseOf(n, p.data(), &G)) return false;
  // The whole pattern (white ring included) must be inside the image.
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  const double ext[4][2] = {{-bd, -bd}, {nd + bd, -bd}, {nd + bd, nd + bd}, {-bd, nd + bd}};
  for (const auto& e : ext) {
    const Eigen::Vector3d q = H * Eigen::Vector3d(e[0], e[1], 1.0);
    if (!(q.z() > 0.0)) return false;
    x0 = std::min(x0, q.x() / q.z());
    y0 = std::min(y0, q.y() / q.z());
    x1 = std::max(x1, q.x() / q.z());
    y1 = std::max(y1, q.y() / q.z());
  }
  if (!(x0 >= 0.0 && y0 >= 0.0 && x1 <= width - 1.0 && y1 <= height - 1.0)) return false;
  // Pixels whose blur footprint (2.5 σ, at the largest blur the fit starts from) stays inside.
  const double se = std::sqrt(std::max(1.0, p(8) * p(8)) + 1.0 / 12.0);
  std::vector<Pixel> pixels;
  for (int y = static_cast<int>(std::ceil(y0)); y <= static_cast<int>(std::floor(y1)); ++y) {
    const std::uint8_t* row = gray + static_cast<std::ptrdiff_t>(y) * stride;
    for (int x = static_cast<int>(std::ceil(x0)); x <= static_cast<int>(std::floor(x1)); ++x) {
      const double wv = G(2, 0) * x + G(2, 1) * y + G(2, 2);
      const double su = (G(0, 0) * x + G(0, 1) * y + G(0, 2)) / wv;
      const double sv = (G(1, 0) * x + G(1, 1) * y + G(1, 2)) / wv;
      const double a00 = (G(0, 0) - su * G(2, 0)) / wv, a01 = (G(0, 1) - su * G(2, 1)) / wv;
      const double a10 = (G(1, 0) - sv * G(2, 0)) / wv, a11 = (G(1, 1) - sv * G(2, 1)) / wv;
      const double mx = 2.5 * se * std::hypot(a00, a01), my = 2.5 * se * std::hypot(a10, a11);
      if (su < -b + mx || su > n + b - mx || sv < -b + my || sv > n + b - my) continue;
      pixels.push_back(
          {static_cast<double>(x), static_cast<double>(y), static_cast<double>(row[x])});
    }
  }
  st.pixels = static_cast<int>(pixels.size());
  if (stats != nullptr) *stats = st;
  if (pixels.size() < static_cast<std::size_t>(n * n + n * n / 4)) return false;

  // Photometric start: lo, hi by linear least squares on the starting geometry.
  std::vector<double> white;
  double cost = 0.0;
  p(9) = 0.0;
  p(10) = 1.0;
  if (!fit.Eval(p, pixels, &cost, nullptr, nullptr, &white)) return false;
  {
    Eigen::Matrix2d A = Eigen::Matrix2d::Zero();
    Eigen::Vector2d r = Eigen::Vector2d::Zero();
    for (std::size_t k = 0; k < pixels.size(); ++k) {
      const double w = white[k];
      A(0, 0) += (1 - w) * (1 - w);
      A(0, 1) += (1 - w) * w;
      A(1, 1) += w * w;
      r(0) += (1 - w) * pixels[k].value;
      r(1) += w * pixels[k].value;
    }
    A(1, 0) = A(0, 1);
    if (!(std::abs(A.determinant()) > 1e-9)) return false;
    const Eigen::Vector2d lh = A.inverse() * r;
    p(9) = lh(0);
    p(10) = lh(1);
    if (!(p(10) - p(9) > 10.0)) return false;
  }
  Mat JtJ;
  Vec Jtr;
  if (!fit.Eval(p, pixels, &cost, &JtJ, &Jtr)) return false;
  double lambda = 1e-3;
  bool converged = false;
  int it = 0;
  for (; it < options_.max_iterations; ++it) {
    Mat A = JtJ;
    for (int a = 0; a < kParams; ++a) A(a, a) *= 1.0 + lambda;
    const Vec delta = A.ldlt().solve(Jtr);
    if (!delta.allFinite()) break;
    Vec q = p + delta;
    q(8) = std::clamp(q(8), kMinBlur, kMaxBlur);
    double step = 0.0;
    for (int k = 0; k < 8; ++k) step = std::max(step, std::abs(delta(k)));
    Mat JtJ_new;
    Vec Jtr_new;
    double cost_new = 0.0;
    if (fit.Eval(q, pixels, &cost_new, &JtJ_new, &Jtr_new) && cost_new <= cost) {
      p = q;
      cost = cost_new;
      JtJ = JtJ_new;
      Jtr = Jtr_new;
      lambda = std::max(1e-7, lambda / 4.0);
      if (step < 3e-3) {
        converged = true;
        break;
      }
    } else {
      if (step < 3e-3) {
        converged = true;  // at the minimum: no smaller step lowers the cost
        break;
      }
      lambda *= 8.0;
      if (lambda > 1e8) break;
    }
  }
  std::array<Eigen::Vector2d, 4> out;
  double shift = 0.0;
  for (int k = 0; k < 4; ++k) {
    out[k] = Eigen::Vector2d(p(2 * k), p(2 * k + 1));
    shift = std::max(shift, (out[k] - (*corners)[k]).norm());
  }
  st.converged = converged;
  st.iterations = it + (converged ? 1 : 0);
  st.blur_px = p(8);
  st.black_dn = p(9);
  st.white_dn = p(10);
  st.rms_dn = std::sqrt(cost / static_cast<double>(pixels.size()));
  st.max_shift_px = shift;
  if (stats != nullptr) *stats = st;
  if (!converged || !(shift <= options_.max_corner_shift_px) || !(p(10) - p(9) > 10.0) ||
      !(st.rms_dn <= options_.max_rms_fraction * (p(10) - p(9))) || !out[0].allFinite() ||
      !out[1].allFinite() || !out[2].allFinite() || !out[3].allFinite()) {
    return false;
  }
  *corners = out;
  return true;
}

}  // namespace kt::calib
