#include "kinetrace/synthetic/render.h"

#include "kinetrace/core/error.h"
#include "kinetrace/core/parallel.h"
#include "random.h"

#include <Eigen/LU>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>

namespace kt::synthetic {

namespace internal {

// The standard normal quantiles Φ⁻¹((k + 0.5) / 65536), k ∈ [0, 65536): a 16-bit uniform index
// into this table is a normal deviate truncated at ±4.33 σ (variance 1 − 2e-4). Built once by
// Newton's method on Φ, walking outwards from the median (each entry starts from its neighbour).
const std::vector<float>& NormalTable() {
  static const std::vector<float> table = [] {
    constexpr int kN = 65536;
    std::vector<float> t(kN);
    double x = 0.0;
    for (int k = kN / 2; k < kN; ++k) {
      const double p = (k + 0.5) / kN;
      for (int it = 0; it < 50; ++it) {
        const double cdf = 0.5 * std::erfc(-x / std::numbers::sqrt2);
        const double pdf = std::exp(-0.5 * x * x) / std::sqrt(2.0 * std::numbers::pi);
        const double step = (cdf - p) / pdf;
        x -= step;
        if (std::abs(step) < 1e-13) break;
      }
      t[k] = static_cast<float>(x);
      t[kN - 1 - k] = static_cast<float>(-x);
    }
    return t;
  }();
  return table;
}

}  // namespace internal

namespace {

using internal::Mix;
using internal::NormalTable;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// Boundary samples per object edge for the projected bounding box, and its margin (pixels).
constexpr int kEdgeSamples = 64;
constexpr double kBoxMargin = 2.0;
// Interior lines per direction sampled for a bent object's box (besides its silhouette).
constexpr int kBentLines = 8;
// Margin of the corner shortcut, as a fraction of the pixel's footprint on the plane.
constexpr double kShortcutMargin = 0.01;

// Distortion Jacobian d(x_d, y_d)/d(x, y) (row-major J00, J01, J10, J11). Only the Newton step
// direction uses it; the residual uses the camera's own forward model (kt::DistortNormalized).
void DistortionJacobian(DistortionModel model, const double* d, double x, double y, double* J) {
  const double s = x * x + y * y;
  if (model == DistortionModel::kFisheye) {
    double scale, dscale;  // θ_d / r and its derivative with respect to s = r²
    if (s < 1e-10) {
      scale = 1.0 + (d[0] - 1.0 / 3.0) * s;
      dscale = d[0] - 1.0 / 3.0;
    } else {
      const double r = std::sqrt(s);
      const double t = std::atan(r);
      const double q = t * t;
      const double td = t * (1.0 + q * (d[0] + q * (d[1] + q * (d[2] + q * d[3]))));
      const double dtd =
          1.0 + q * (3.0 * d[0] + q * (5.0 * d[1] + q * (7.0 * d[2] + q * 9.0 * d[3])));
      scale = td / r;
      dscale = (dtd / (1.0 + s) - scale) / (2.0 * s);
    }
    J[0] = scale + 2.0 * x * x * dscale;
    J[1] = 2.0 * x * y * dscale;
    J[2] = J[1];
    J[3] = scale + 2.0 * y * y * dscale;
    return;
  }
  const double num = 1.0 + s * (d[0] + s * (d[1] + s * d[4]));
  const double dnum = d[0] + s * (2.0 * d[1] + s * 3.0 * d[4]);
  const double den = 1.0 + s * (d[5] + s * (d[6] + s * d[7]));
  const double dden = d[5] + s * (2.0 * d[6] + s * 3.0 * d[7]);
  const double g = num / den;
  const double dg = (dnum * den - num * dden) / (den * den);
  const double p1 = d[2], p2 = d[3];
  J[0] = g + 2.0 * x * x * dg + 2.0 * p1 * y + 6.0 * p2 * x;
  J[1] = 2.0 * x * y * dg + 2.0 * p1 * x + 2.0 * p2 * y;
  J[2] = J[1];
  J[3] = g + 2.0 * y * y * dg + 6.0 * p1 * y + 2.0 * p2 * x;
}

// The inverse distortion Jacobian at the centre of the pixel whose corner coordinates are m[0..3]
// (top-left, top-right, bottom-left, bottom-right), row-major. One Newton step with it takes the
// bilinear guess (error ≲ 1e-3 px) to ≲ 1e-6 px: the Jacobian varies little across a pixel.
inline void CentreJacobianInverse(DistortionModel model, const double* d, const double* const* m,
                                  double* Ji) {
  const double x = 0.25 * (m[0][0] + m[1][0] + m[2][0] + m[3][0]);
  const double y = 0.25 * (m[0][1] + m[1][1] + m[2][1] + m[3][1]);
  double J[4];
  DistortionJacobian(model, d, x, y, J);
  const double inv = 1.0 / (J[0] * J[3] - J[1] * J[2]);
  Ji[0] = inv * J[3];
  Ji[1] = -inv * J[1];
  Ji[2] = -inv * J[2];
  Ji[3] = inv * J[0];
}

void CheckOptions(const RenderOptions& o) {
  if (o.supersampling < 1 || o.supersampling > 64) {
    throw Error::BadInput("", "render: supersampling must be in [1, 64]");
  }
  if (!std::isfinite(o.background_dn) || !std::isfinite(o.blur_sigma_px) ||
      !(o.blur_sigma_px >= 0.0) || o.blur_sigma_px > 100.0 || !std::isfinite(o.noise_sigma_dn) ||
      !(o.noise_sigma_dn >= 0.0)) {
    throw Error::BadInput("",
                          "render: background, blur σ (0–100 px) and noise σ must be finite, "
                          "σ ≥ 0");
  }
  if (o.threads < 0) throw Error::BadInput("", "render: threads must be ≥ 0 (0 = all cores)");
}

// Rows (or pixel groups) per ParallelFor chunk: results are per row, so any size gives the same
// image; 16 balances the load across threads.
constexpr long kRowsPerChunk = 16;

// One object, prepared for a frame.
struct Prepared {
  // (x/z, y/z, 1) ↦ (p_x/Z, p_y/Z, 1/Z): normalized camera coordinates to plane coordinates
  // (p_x, p_y) over the depth Z of the hit.
  double H[9];
  PlaneExtent extent;
  const GridTexture* grid = nullptr;  // else function
  const FunctionTexture* function = nullptr;
  double inv_cell = 0.0;    // 1 / cell width
  double inv_cell_y = 0.0;  // 1 / cell height
  int u0, u1, v0, v1;       // inclusive pixel box
  // A bent object (H unused): the cylinder in the plane frame, whose axes along the bend axis a,
  // across it (c) and into the surface (z) are `ba`, `bc`, `bn` in camera coordinates; the camera
  // centre in the plane frame is (oa, oc, oz) in those axes. cq = oc² + (oz − r)² − r² > 0: the
  // camera is outside the cylinder.
  bool bent = false;
  double radius = 0.0, inv_radius = 0.0;
  double axis_x = 0.0, axis_y = 0.0;  // a in the plane; c = (a_y, −a_x)
  double ba[3] = {0, 0, 0}, bc[3] = {0, 0, 0}, bn[3] = {0, 0, 0};
  double oa = 0.0, oc = 0.0, oz = 0.0, cq = 0.0, inv_cq = 0.0;
  // The surface lies in the prism l ∈ [l0, l1], across ∈ [c0, c1] (along a and c in the plane),
  // 0 ≤ p_z ≤ depth; `slab` holds the homographies (as H) of its bounding planes p_z = 0 and
  // p_z = depth, when both exist (`prism`).
  bool prism = false;
  double slab[2][9] = {};
  double l0 = 0.0, l1 = 0.0, c0 = 0.0, c1 = 0.0;
};

// The hit of the ray (x, y, 1) (camera frame; its parameter is the camera depth Z) on the front of
// bent object `p`: the near intersection with the cylinder (the only one seen from outside, the
// far one being the back face), on the front half (within a quarter turn of the tangent line,
// r − p_z > 0). False when there is none or when its 1/Z is not above `best`; else its 1/Z in *w
// and its texture point (TexturePointOf) in (*tx, *ty), not yet tested against the extent.
inline bool BentHit(const Prepared& p, double x, double y, double best, double* w, double* tx,
                    double* ty) {
  const double ec = p.bc[0] * x + p.bc[1] * y + p.bc[2];
  const double ez = p.bn[0] * x + p.bn[1] * y + p.bn[2];
  // |q + λ·e|² = r² with q = (oc, oz − r): λ² (ec² + ez²) + 2λ b + cq = 0. cq > 0: both roots of
  // one sign, positive only when b < 0; the near root cq / (√(b² − a·cq) − b), free of
  // cancellation (also for a huge radius, where it tends to the plane's).
  const double b = p.oc * ec + (p.oz - p.radius) * ez;
  if (!(b < 0.0)) return false;
  const double disc = b * b - (ec * ec + ez * ez) * p.cq;
  if (!(disc >= 0.0)) return false;
  const double q = std::sqrt(disc) - b;
  const double iz = q * p.inv_cq;
  if (!(iz > best)) return false;
  const double lambda = p.cq / q;
  const double from_axis = p.radius - (p.oz + lambda * ez);  // r − p_z
  if (!(from_axis > 0.0)) return false;
  const double ea = p.ba[0] * x + p.ba[1] * y + p.ba[2];
  const double l = p.oa + lambda * ea;
  // The angle round the axis: atan2(p_c, r − p_z) as TexturePointOf, = asin(p_c / r) on the front
  // half of the cylinder (cheaper; ≲ 1e-13 rad apart even near a quarter turn).
  const double sine = std::clamp((p.oc + lambda * ec) * p.inv_radius, -1.0, 1.0);
  const double s = p.radius * std::asin(sine);
  *w = iz;
  *tx = l * p.axis_x + s * p.axis_y;
  *ty = l * p.axis_y - s * p.axis_x;
  return true;
}

// The texture value at plane point (x, y), or false outside the extent.
inline bool Sample(const Prepared& p, double x, double y, float* value) {
  if (p.grid) {
    const GridTexture& g = *p.grid;
    const double fc = (x - g.x0) * p.inv_cell;
    const double fr = (y - g.y0) * p.inv_cell_y;
    if (!(fc >= 0.0 && fr >= 0.0 && fc < g.cols && fr < g.rows)) return false;
    const int c = std::min(static_cast<int>(fc), g.cols - 1);
    const int r = std::min(static_cast<int>(fr), g.rows - 1);
    *value = g.values[static_cast<std::size_t>(r) * g.cols + c];
    return true;
  }
  const PlaneExtent& e = p.extent;
  if (!(x >= e.x_min && x < e.x_max && y >= e.y_min && y < e.y_max)) return false;
  *value = p.function->value(x, y);
  return true;
}

}  // namespace

// The per-frame data shared by the row workers.
struct Renderer::Work {
  std::vector<Prepared> objects;
  // Per image row, the pixel spans [u0, u1] to render (sorted, disjoint); null: whole rows.
  const std::vector<std::vector<std::array<int, 2>>>* spans = nullptr;
  int n = 4;                                   // supersampling per axis
  std::vector<std::array<double, 2>> offsets;  // pixel-local sub-sample offsets
  float background = 180.0f;
};

Renderer::Renderer(const Camera& camera, int threads) : camera_(camera), threads_(threads) {
  if (camera.width() <= 0 || camera.height() <= 0) {
    throw Error::BadInput("", "renderer: camera '" + camera.name() + "' has no image size");
  }
  if (threads < 0) throw Error::BadInput("", "renderer: threads must be ≥ 0 (0 = all cores)");
  if (static_cast<double>(camera.width()) * camera.height() > 1e8) {
    throw Error::BadInput("", "renderer: image larger than 1e8 pixels");
  }
  const auto& d = camera.distortion();
  pinhole_ = true;
  for (std::size_t i = 0; i < d.size() && i < 8; ++i) {
    dist_[i] = d[i];
    if (d[i] != 0.0) pinhole_ = false;
  }
  const int W = camera.width() + 1, H = camera.height() + 1;
  map_.assign(static_cast<std::size_t>(W) * H * 2, kNaN);
  ParallelFor(H, threads_, kRowsPerChunk, [&](long j0, long j1) {
    for (int j = j0; j < j1; ++j) {
      for (int i = 0; i < W; ++i) {
        const auto n = camera_.Undistort(Eigen::Vector2d(i - 0.5, j - 0.5));
        if (!n) continue;
        double* m = &map_[(static_cast<std::size_t>(j) * W + i) * 2];
        m[0] = n->x();
        m[1] = n->y();
      }
    }
  });
}

void Renderer::set_pose(const Eigen::Matrix3d& rotation, const Eigen::Vector3d& translation) {
  camera_.set_pose(rotation, translation);
}

std::optional<Eigen::Vector2d> Renderer::Undistort(double u, double v) const {
  const int W = width(), H = height();
  if (!(u >= -0.5 && u <= W - 0.5 && v >= -0.5 && v <= H - 0.5)) return std::nullopt;
  const int i = std::min(static_cast<int>(std::floor(u + 0.5)), W - 1);
  const int j = std::min(static_cast<int>(std::floor(v + 0.5)), H - 1);
  const std::size_t stride = static_cast<std::size_t>(W) + 1;
  const double* m00 = &map_[(j * stride + i) * 2];
  const double* m10 = m00 + 2;
  const double* m01 = m00 + 2 * stride;
  const double* m11 = m01 + 2;
  if (std::isnan(m00[0]) || std::isnan(m10[0]) || std::isnan(m01[0]) || std::isnan(m11[0])) {
    return camera_.Undistort(Eigen::Vector2d(u, v));
  }
  const double a = u - (i - 0.5), b = v - (j - 0.5);
  const double w00 = (1 - a) * (1 - b), w10 = a * (1 - b), w01 = (1 - a) * b, w11 = a * b;
  double x = w00 * m00[0] + w10 * m10[0] + w01 * m01[0] + w11 * m11[0];
  double y = w00 * m00[1] + w10 * m10[1] + w01 * m01[1] + w11 * m11[1];
  if (!pinhole_) {
    const double* m[4] = {m00, m10, m01, m11};
    double Ji[4];
    CentreJacobianInverse(camera_.model(), dist_, m, Ji);
    const double yt = (v - camera_.cy()) / camera_.fy();
    const double xt = (u - camera_.cx() - camera_.skew() * yt) / camera_.fx();
    double xd, yd;
    DistortNormalized(camera_.model(), dist_, static_cast<int>(camera_.distortion().size()), x, y,
                      &xd, &yd);
    const double rx = xd - xt, ry = yd - yt;
    x -= Ji[0] * rx + Ji[1] * ry;
    y -= Ji[2] * rx + Ji[3] * ry;
  }
  return Eigen::Vector2d(x, y);
}

namespace {

// The homography of a flat object (R, t: plane → camera); false for its back face (one-sided) or
// a plane through the camera's centre.
bool PrepareFlat(const Eigen::Matrix3d& R, const Eigen::Vector3d& t, bool two_sided, Prepared* p) {
  // Front face: the camera (origin) on the plane's negative-z side, n·t > 0.
  const double side = R.col(2).dot(t);
  if (side == 0.0 || (!two_sided && side < 0.0)) return false;
  Eigen::Matrix3d M;
  M << R.col(0), R.col(1), t;
  const Eigen::FullPivLU<Eigen::Matrix3d> lu(M);
  if (!lu.isInvertible()) return false;
  const Eigen::Matrix3d Hm = lu.inverse();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) p->H[r * 3 + c] = Hm(r, c);
  }
  p->bent = false;
  return true;
}

// The range of the angle round the axis, s/r, over a bent object's extent (within ±π/2).
void BentAngles(const PlanarObject& o, double* lo, double* hi) {
  const PlaneExtent e = ExtentOf(o);
  const Eigen::Vector2d a = o.bend.axis;
  *lo = std::numeric_limits<double>::infinity(), *hi = -*lo;
  for (double x : {e.x_min, e.x_max}) {
    for (double y : {e.y_min, e.y_max}) {
      const double s = x * a.y() - y * a.x();
      *lo = std::min(*lo, s), *hi = std::max(*hi, s);
    }
  }
  *lo /= o.bend.radius_m, *hi /= o.bend.radius_m;
}

// The cylinder of a bent object seen from `camera` (R, t: plane → camera); false when no part of
// the object can be seen: no point of its front faces the camera, or all of it is behind the
// camera.
bool PrepareBent(const PlanarObject& o, const Eigen::Matrix3d& R, const Eigen::Vector3d& t,
                 Prepared* p) {
  const double r = o.bend.radius_m;
  const Eigen::Vector2d a2 = o.bend.axis;
  const Eigen::Vector3d a = R * Eigen::Vector3d(a2.x(), a2.y(), 0.0);
  const Eigen::Vector3d c = R * Eigen::Vector3d(a2.y(), -a2.x(), 0.0);
  const Eigen::Vector3d n = R.col(2);
  p->bent = true;
  p->radius = r;
  p->axis_x = a2.x(), p->axis_y = a2.y();
  for (int k = 0; k < 3; ++k) p->ba[k] = a[k], p->bc[k] = c[k], p->bn[k] = n[k];
  // Camera centre in the plane frame: −Rᵀt.
  p->oa = -a.dot(t), p->oc = -c.dot(t), p->oz = -n.dot(t);
  p->cq = p->oc * p->oc + p->oz * (p->oz - 2.0 * r);
  // The surface point at angle θ faces the camera when (camera − point)·normal > 0, i.e.
  // oc·sin θ + (r − oz)·cos θ > r (normal (sin θ·c, −cos θ) in (c, z)); the left side is
  // ρ·cos(θ − φ), largest over [θ0, θ1] at φ when inside, else at the nearer end.
  double th0, th1;
  BentAngles(o, &th0, &th1);
  const double phi = std::atan2(p->oc, r - p->oz), rho = std::hypot(p->oc, r - p->oz);
  const double best =
      phi >= th0 && phi <= th1 ? rho : rho * std::max(std::cos(th0 - phi), std::cos(th1 - phi));
  if (!(best > r) || !(p->cq > 0.0)) return false;
  p->inv_radius = 1.0 / r;
  p->inv_cq = 1.0 / p->cq;
  // Behind the camera: every corner of the surface's bounding box (along a, across, into) at
  // camera z ≤ 0.
  double l0 = std::numeric_limits<double>::infinity(), l1 = -l0;
  const PlaneExtent e = ExtentOf(o);
  for (double x : {e.x_min, e.x_max}) {
    for (double y : {e.y_min, e.y_max}) {
      const double l = x * a2.x() + y * a2.y();
      l0 = std::min(l0, l), l1 = std::max(l1, l);
    }
  }
  const double depth = r * (1.0 - std::cos(std::max(std::abs(th0), std::abs(th1))));
  bool ahead = false;
  for (double l : {l0, l1}) {
    for (double s : {r * std::sin(th0), r * std::sin(th1)}) {
      for (double z : {0.0, depth}) ahead |= (l * a + s * c + z * n + t).z() > 0.0;
    }
  }
  if (!ahead) return false;
  p->l0 = l0, p->l1 = l1, p->c0 = r * std::sin(th0), p->c1 = r * std::sin(th1);
  p->prism = true;
  for (int k = 0; k < 2; ++k) {
    Eigen::Matrix3d M;
    M << R.col(0), R.col(1), t + (k == 0 ? 0.0 : depth) * n;
    const Eigen::FullPivLU<Eigen::Matrix3d> lu(M);
    if (!lu.isInvertible()) {
      p->prism = false;
      break;
    }
    const Eigen::Matrix3d Hm = lu.inverse();
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) p->slab[k][i * 3 + j] = Hm(i, j);
    }
  }
  return true;
}

// True when no ray of the pixel with corner coordinates m[0..3] can hit bent object `p`: all four
// corner rays cross both planes bounding its surface in front of the camera, so the pixel's rays
// between the planes fill the hull of those eight points, and the eight points (in the plane
// frame) lie beyond one side of the surface's prism, by `kShortcutMargin` of the pixel's
// footprint (the sub-samples' refinement through a distorted lens, as for the flat shortcut).
bool BentMisses(const Prepared& p, const double* const* m) {
  if (!p.prism) return false;
  double pa[8], pc[8];
  for (int k = 0; k < 2; ++k) {
    const double* H = p.slab[k];
    for (int i = 0; i < 4; ++i) {
      const double x = m[i][0], y = m[i][1];
      const double w = H[6] * x + H[7] * y + H[8];
      if (!(w > 0.0)) return false;
      const double px = (H[0] * x + H[1] * y + H[2]) / w, py = (H[3] * x + H[4] * y + H[5]) / w;
      pa[4 * k + i] = px * p.axis_x + py * p.axis_y;
      pc[4 * k + i] = px * p.axis_y - py * p.axis_x;
    }
  }
  const double d03 = (pa[0] - pa[3]) * (pa[0] - pa[3]) + (pc[0] - pc[3]) * (pc[0] - pc[3]);
  const double d12 = (pa[1] - pa[2]) * (pa[1] - pa[2]) + (pc[1] - pc[2]) * (pc[1] - pc[2]);
  const double mg = kShortcutMargin * std::sqrt(std::max(d03, d12));
  bool out_al = true, out_ah = true, out_cl = true, out_ch = true;
  for (int k = 0; k < 8; ++k) {
    out_al &= pa[k] < p.l0 - mg;
    out_ah &= pa[k] > p.l1 + mg;
    out_cl &= pc[k] < p.c0 - mg;
    out_ch &= pc[k] > p.c1 + mg;
  }
  return out_al || out_ah || out_cl || out_ch;
}

// What a pixel's rays do on a bent object (BentBounds).
enum class BentPixel { kUnknown, kMiss, kBounded };

// Bounds over a pixel (corner coordinates m[0..3]) on the hits of bent object `p`, when all four
// corner rays hit the front of its cylinder: then every ray of the pixel does (a hit's angle θ
// round the axis depends only on the ray's direction in the cross-section (c, z), monotonically
// across the arc the camera sees, so the pixel's θ lie between its corners'), and the hits lie on
// the arc [θ_lo, θ_hi], between its chord's plane and the parallel tangent plane; the pixel's rays
// between those planes fill the hull of the corner rays' eight crossings, which bounds their l
// (along the axis) and camera depth Z. kMiss: the hits' (l, s) box lies outside the extent;
// kBounded: *w_lo, *w_hi bound 1/Z and, for a grid texture whose cell holds the whole box,
// *uniform and *value are set. Margins of 1 % of the pixel's footprint, as for the flat shortcut
// (the sub-samples' refinement through a distorted lens). kUnknown: no bounds.
BentPixel BentBounds(const Prepared& p, const double* const* m, double* w_lo, double* w_hi,
                     bool* uniform, float* value) {
  double tx[4], ty[4], s_lo = std::numeric_limits<double>::infinity(), s_hi = -s_lo;
  for (int k = 0; k < 4; ++k) {
    double w;
    if (!BentHit(p, m[k][0], m[k][1], 0.0, &w, &tx[k], &ty[k])) return BentPixel::kUnknown;
    const double s = tx[k] * p.axis_y - ty[k] * p.axis_x;
    s_lo = std::min(s_lo, s), s_hi = std::max(s_hi, s);
  }
  const double r = p.radius;
  const double mid = 0.5 * (s_lo + s_hi) * p.inv_radius, half = 0.5 * (s_hi - s_lo) * p.inv_radius;
  // Distance from the axis along the radial direction at θ_mid, (sin θ_mid, −cos θ_mid) in (c, z):
  // r·cos(θ − θ_mid) on the arc, in [r·cos(half), r].
  const double sm = std::sin(mid), cm = std::cos(mid);
  const double h_o = p.oc * sm - (p.oz - r) * cm;
  const double planes[2] = {r * std::cos(half), r};
  double l_lo = std::numeric_limits<double>::infinity(), l_hi = -l_lo, z_lo = l_lo, z_hi = -l_lo;
  for (int k = 0; k < 4; ++k) {
    const double x = m[k][0], y = m[k][1];
    const double ec = p.bc[0] * x + p.bc[1] * y + p.bc[2];
    const double ez = p.bn[0] * x + p.bn[1] * y + p.bn[2];
    const double ea = p.ba[0] * x + p.ba[1] * y + p.ba[2];
    const double h_e = ec * sm - ez * cm;
    if (!(h_e < 0.0)) return BentPixel::kUnknown;
    for (double h : planes) {
      const double lambda = (h - h_o) / h_e;
      if (!(lambda > 0.0)) return BentPixel::kUnknown;
      const double l = p.oa + lambda * ea;
      l_lo = std::min(l_lo, l), l_hi = std::max(l_hi, l);
      z_lo = std::min(z_lo, lambda), z_hi = std::max(z_hi, lambda);
    }
  }
  const double d03 = (tx[0] - tx[3]) * (tx[0] - tx[3]) + (ty[0] - ty[3]) * (ty[0] - ty[3]);
  const double d12 = (tx[1] - tx[2]) * (tx[1] - tx[2]) + (ty[1] - ty[2]) * (ty[1] - ty[2]);
  const double mg = kShortcutMargin * std::sqrt(std::max(d03, d12));
  double bx[4], by[4];  // the (l, s) box's corners in texture coordinates
  for (int k = 0; k < 4; ++k) {
    const double l = k & 1 ? l_hi : l_lo, s = k & 2 ? s_hi : s_lo;
    bx[k] = l * p.axis_x + s * p.axis_y;
    by[k] = l * p.axis_y - s * p.axis_x;
  }
  const PlaneExtent& e = p.extent;
  bool out_xl = true, out_xh = true, out_yl = true, out_yh = true;
  for (int k = 0; k < 4; ++k) {
    out_xl &= bx[k] < e.x_min - mg;
    out_xh &= bx[k] > e.x_max + mg;
    out_yl &= by[k] < e.y_min - mg;
    out_yh &= by[k] > e.y_max + mg;
  }
  if (out_xl || out_xh || out_yl || out_yh) return BentPixel::kMiss;
  *w_lo = 1.0 / z_hi;
  *w_hi = 1.0 / z_lo;
  *uniform = false;
  if (!p.grid) return BentPixel::kBounded;
  const GridTexture& g = *p.grid;
  const double c0 = std::floor((bx[0] - g.x0) * p.inv_cell);
  const double r0 = std::floor((by[0] - g.y0) * p.inv_cell_y);
  if (!(c0 >= 0.0 && r0 >= 0.0 && c0 < g.cols && r0 < g.rows)) return BentPixel::kBounded;
  const double xl = g.x0 + c0 * g.cell_size + mg, xh = xl + g.cell_size - 2.0 * mg;
  const double ch = g.CellHeight();
  const double yl = g.y0 + r0 * ch + mg, yh = yl + ch - 2.0 * mg;
  for (int k = 0; k < 4; ++k) {
    if (!(bx[k] > xl && bx[k] < xh && by[k] > yl && by[k] < yh)) return BentPixel::kBounded;
  }
  *uniform = true;
  *value = g.values[static_cast<std::size_t>(r0) * g.cols + static_cast<std::size_t>(c0)];
  return BentPixel::kBounded;
}

// The homography (or the cylinder), texture and extent of `o` seen from `camera` (world→camera
// pose); false when it cannot be seen (back face of a one-sided object, a plane through the
// camera's centre; see PrepareBent).
bool PrepareObject(const Camera& camera, const PlanarObject& o, Prepared* p) {
  ValidateObject(o);
  const Eigen::Matrix3d R = camera.rotation() * o.rotation;  // plane → camera
  const Eigen::Vector3d t = camera.rotation() * o.translation + camera.translation();
  if (o.bend.bent()) {
    if (!PrepareBent(o, R, t, p)) return false;
    std::fill(std::begin(p->H), std::end(p->H), 0.0);
  } else if (!PrepareFlat(R, t, o.two_sided, p)) {
    return false;
  }
  p->extent = ExtentOf(o);
  p->grid = nullptr;
  p->function = nullptr;
  if (const auto* g = std::get_if<GridTexture>(&o.texture)) {
    p->grid = g;
    p->inv_cell = 1.0 / g->cell_size;
    p->inv_cell_y = 1.0 / g->CellHeight();
  } else {
    p->function = &std::get<FunctionTexture>(o.texture);
  }
  p->u0 = 0, p->u1 = camera.width() - 1, p->v0 = 0, p->v1 = camera.height() - 1;
  return true;
}

// Sets the pixel box of a prepared `o` to the projected bounding box of its boundary (a bent
// object's also of its silhouette and interior lines; plus a margin; the whole image when part of
// them has no image); false when it misses the image.
bool SetProjectedBox(const Camera& camera, const PlanarObject& o, Prepared* p) {
  const int W = camera.width(), H = camera.height();
  const Eigen::Matrix3d R = camera.rotation() * o.rotation;
  const Eigen::Vector3d t = camera.rotation() * o.translation + camera.translation();
  const PlaneExtent& e = p->extent;
  const std::array<Eigen::Vector2d, 4> c = {
      Eigen::Vector2d(e.x_min, e.y_min), Eigen::Vector2d(e.x_max, e.y_min),
      Eigen::Vector2d(e.x_max, e.y_max), Eigen::Vector2d(e.x_min, e.y_max)};
  double umin = std::numeric_limits<double>::infinity(), umax = -umin, vmin = umin, vmax = -umin;
  // Adds the image of texture point q; false when it has none.
  const auto add = [&](const Eigen::Vector2d& q) {
    const auto px = camera.ProjectCamera(R * SurfacePoint(o, q.x(), q.y()) + t);
    if (!px) return false;
    umin = std::min(umin, px->x());
    umax = std::max(umax, px->x());
    vmin = std::min(vmin, px->y());
    vmax = std::max(vmax, px->y());
    return true;
  };
  const auto whole_image = [&] {
    p->u0 = 0, p->u1 = W - 1, p->v0 = 0, p->v1 = H - 1;
    return true;
  };
  for (int k = 0; k < 4; ++k) {
    for (int s = 0; s < kEdgeSamples; ++s) {
      if (!add(c[k] + (c[(k + 1) % 4] - c[k]) * (double(s) / kEdgeSamples))) return whole_image();
    }
  }
  double margin = kBoxMargin;
  if (p->bent) {
    // A curved patch's image reaches beyond its boundary's only along its silhouette: the
    // generators (lines along the axis) where the view grazes the cylinder, at the angles θ with
    // oc·sin θ + (r − oz)·cos θ = r (see PrepareBent). Those, and a grid of interior lines for
    // safety, plus a pixel of margin.
    for (int k = 1; k < kBentLines; ++k) {
      const double f = double(k) / kBentLines;
      for (int s = 0; s <= kEdgeSamples; ++s) {
        const double g = double(s) / kEdgeSamples;
        if (!add(Eigen::Vector2d(e.x_min + f * (e.x_max - e.x_min),
                                 e.y_min + g * (e.y_max - e.y_min))) ||
            !add(Eigen::Vector2d(e.x_min + g * (e.x_max - e.x_min),
                                 e.y_min + f * (e.y_max - e.y_min)))) {
          return whole_image();
        }
      }
    }
    const double r = p->radius;
    const double phi = std::atan2(p->oc, r - p->oz), rho = std::hypot(p->oc, r - p->oz);
    const Eigen::Vector2d a(p->axis_x, p->axis_y), cr(p->axis_y, -p->axis_x);
    double l0 = std::numeric_limits<double>::infinity(), l1 = -l0;
    for (const Eigen::Vector2d& q : c) l0 = std::min(l0, q.dot(a)), l1 = std::max(l1, q.dot(a));
    double th0, th1;
    BentAngles(o, &th0, &th1);
    const double tol = 1e-12 * (std::abs(l0) + std::abs(l1) + r);
    for (double sign : {-1.0, 1.0}) {
      const double th = phi + sign * std::acos(std::min(1.0, r / rho));
      if (!(th >= th0 && th <= th1)) continue;
      for (int s = 0; s <= 2 * kEdgeSamples; ++s) {
        const Eigen::Vector2d q = (l0 + (l1 - l0) * s / (2.0 * kEdgeSamples)) * a + r * th * cr;
        if (q.x() < e.x_min - tol || q.x() > e.x_max + tol || q.y() < e.y_min - tol ||
            q.y() > e.y_max + tol) {
          continue;
        }
        if (!add(q)) return whole_image();
      }
    }
    margin += 1.0;
  }
  const double lo_u = std::max(-1.0, std::floor(umin - margin));
  const double hi_u = std::min(double(W), std::ceil(umax + margin));
  const double lo_v = std::max(-1.0, std::floor(vmin - margin));
  const double hi_v = std::min(double(H), std::ceil(vmax + margin));
  if (hi_u < 0.0 || lo_u > W - 1 || hi_v < 0.0 || lo_v > H - 1) return false;
  p->u0 = std::max(0, static_cast<int>(lo_u));
  p->u1 = std::min(W - 1, static_cast<int>(hi_u));
  p->v0 = std::max(0, static_cast<int>(lo_v));
  p->v1 = std::min(H - 1, static_cast<int>(hi_v));
  return true;
}

void CheckTiming(const ExposureTiming& t) {
  if (!std::isfinite(t.time_s) || !std::isfinite(t.exposure_s) || !(t.exposure_s >= 0.0) ||
      t.exposure_samples < 1 || t.exposure_samples > 64 || !std::isfinite(t.line_delay_s) ||
      !(t.line_delay_s >= 0.0) || t.line_delay_s > 1e-3) {
    throw Error::BadInput("",
                          "render: exposure must be ≥ 0 s with 1–64 sub-exposures and the line "
                          "delay within 0–1 ms");
  }
}

}  // namespace

void Renderer::InitWork(const RenderOptions& options, Work* work) const {
  work->n = options.supersampling;
  work->background = options.background_dn;
  const int n = work->n;
  work->offsets.clear();
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      work->offsets.push_back({(i + (j + 0.5) / n) / n - 0.5, (j + (i + 0.5) / n) / n - 0.5});
    }
  }
}

FloatImage Renderer::RenderRadiance(const std::vector<PlanarObject>& scene,
                                    const RenderOptions& options) const {
  CheckOptions(options);
  Work work;
  InitWork(options, &work);
  for (const PlanarObject& o : scene) {
    Prepared p;
    if (PrepareObject(camera_, o, &p) && SetProjectedBox(camera_, o, &p)) {
      work.objects.push_back(p);
    }
  }
  const int W = width(), H = height();
  FloatImage out;
  out.width = W;
  out.height = H;
  out.pixels.assign(static_cast<std::size_t>(W) * H, work.background);
  ParallelFor(H, options.threads, kRowsPerChunk, [&](long r0, long r1) {
    RenderRows(work, static_cast<int>(r0), static_cast<int>(r1),
               out.pixels.data() + static_cast<std::size_t>(r0) * W);
  });
  return out;
}

double ExposureTiming::RowTime(int row, int height) const {
  return time_s + (row - 0.5 * (height - 1)) * line_delay_s;
}

namespace {

// The same bend (the axis of a flat object does not matter).
bool SameBend(const Bend& a, const Bend& b) {
  return a.radius_m == b.radius_m && (!a.bent() || a.axis == b.axis);
}

// The same object: pose, bend, sidedness and grid texture equal (function textures never compare
// equal).
bool SameObject(const PlanarObject& a, const PlanarObject& b) {
  if (a.two_sided != b.two_sided || a.rotation != b.rotation || a.translation != b.translation ||
      !SameBend(a.bend, b.bend)) {
    return false;
  }
  const auto* ga = std::get_if<GridTexture>(&a.texture);
  const auto* gb = std::get_if<GridTexture>(&b.texture);
  return ga && gb && ga->cols == gb->cols && ga->rows == gb->rows &&
         ga->cell_size == gb->cell_size && ga->cell_height == gb->cell_height && ga->x0 == gb->x0 &&
         ga->y0 == gb->y0 && ga->values == gb->values;
}

// The same pose and shape (bend).
bool SamePose(const PlanarObject& a, const PlanarObject& b) {
  return a.rotation == b.rotation && a.translation == b.translation && SameBend(a.bend, b.bend);
}

using Spans = std::vector<std::vector<std::array<int, 2>>>;  // per row: sorted disjoint [u0, u1]

// Adds the box [u0, u1] × [v0, v1] to the per-row spans.
void AddBox(Spans* spans, int u0, int u1, int v0, int v1) {
  for (int v = v0; v <= v1; ++v) (*spans)[v].push_back({u0, u1});
}

// Sorts and merges every row's spans.
void MergeSpans(Spans* spans) {
  for (auto& row : *spans) {
    std::sort(row.begin(), row.end());
    std::vector<std::array<int, 2>> merged;
    for (const auto& s : row) {
      if (!merged.empty() && s[0] <= merged.back()[1] + 1) {
        merged.back()[1] = std::max(merged.back()[1], s[1]);
      } else {
        merged.push_back(s);
      }
    }
    row = std::move(merged);
  }
}

}  // namespace

FloatImage Renderer::RenderExposure(const SceneAtTime& scene_at, const ExposureTiming& timing,
                                    const RenderOptions& options, StillLayer* still) const {
  CheckOptions(options);
  CheckTiming(timing);
  const int ns = timing.exposure_s > 0.0 ? timing.exposure_samples : 1;
  std::vector<double> shifts(ns);
  for (int k = 0; k < ns; ++k) shifts[k] = timing.exposure_s * ((k + 0.5) / ns - 0.5);
  const float inv = 1.0f / static_cast<float>(ns);
  const int W = width(), H = height();
  const bool rolling = timing.line_delay_s > 0.0;
  // Reference scenes: every sub-exposure (global shutter), or the first, middle and last instants
  // of the frame (rolling shutter).
  std::vector<std::vector<PlanarObject>> refs;
  if (!rolling) {
    for (double dt : shifts) refs.push_back(scene_at(timing.time_s + dt));
  } else {
    const double t0 = timing.RowTime(0, H) + shifts.front();
    const double t1 = timing.RowTime(H - 1, H) + shifts.back();
    for (double t : {t0, 0.5 * (t0 + t1), t1}) refs.push_back(scene_at(t));
  }
  bool stable = true;
  for (const auto& r : refs) stable &= r.size() == refs[0].size();
  const std::size_t count = refs[0].size();
  if (!rolling && (ns == 1 || !stable)) {  // whole images, averaged
    FloatImage acc = RenderRadiance(refs[0], options);
    for (int k = 1; k < ns; ++k) {
      const FloatImage f = RenderRadiance(refs[k], options);
      for (std::size_t i = 0; i < acc.pixels.size(); ++i) acc.pixels[i] += f.pixels[i];
    }
    if (ns > 1) {
      for (float& v : acc.pixels) v *= inv;
    }
    return acc;
  }
  // Objects that stand still (the same in every reference scene) are rendered once, into `base`;
  // only the pixels that a moving object may cover (`dirty`) are rendered per sub-exposure and
  // row. A pixel outside every moving object's box gets the same value from a full render.
  std::vector<char> moving(count, 1);
  if (stable) {
    for (std::size_t i = 0; i < count; ++i) {
      bool same = true;
      for (std::size_t r = 1; r < refs.size() && same; ++r)
        same = SameObject(refs[0][i], refs[r][i]);
      moving[i] = !same;
    }
  }
  Work statics;
  InitWork(options, &statics);
  for (std::size_t i = 0; i < count && stable; ++i) {
    Prepared p;
    if (!moving[i] && PrepareObject(camera_, refs[0][i], &p) &&
        SetProjectedBox(camera_, refs[0][i], &p)) {
      statics.objects.push_back(p);
    }
  }
  // The still layer: from `still` when it holds the same objects rendered with the same options.
  std::vector<PlanarObject> still_objects;
  for (std::size_t i = 0; i < count && stable; ++i) {
    if (!moving[i]) still_objects.push_back(refs[0][i]);
  }
  const bool reuse =
      still != nullptr && still->objects.size() == still_objects.size() &&
      still->image.width == W && still->image.height == H &&
      still->supersampling == options.supersampling &&
      still->background_dn == options.background_dn &&
      std::equal(still_objects.begin(), still_objects.end(), still->objects.begin(), SameObject);
  FloatImage base;
  if (reuse) {
    base = still->image;
  } else {
    base.width = W;
    base.height = H;
    base.pixels.assign(static_cast<std::size_t>(W) * H, statics.background);
    ParallelFor(H, options.threads, kRowsPerChunk, [&](long r0, long r1) {
      RenderRows(statics, static_cast<int>(r0), static_cast<int>(r1),
                 base.pixels.data() + static_cast<std::size_t>(r0) * W);
    });
    if (still != nullptr) {
      still->objects = std::move(still_objects);
      still->image = base;
      still->supersampling = options.supersampling;
      still->background_dn = options.background_dn;
    }
  }
  FloatImage out = base;
  if (!rolling) {
    // Every sub-exposure's moving objects with their own boxes; the dirty pixels their union.
    std::vector<Work> works(ns, statics);
    Spans dirty(H);
    for (int k = 0; k < ns; ++k) {
      for (std::size_t i = 0; i < count; ++i) {
        Prepared p;
        if (moving[i] && PrepareObject(camera_, refs[k][i], &p) &&
            SetProjectedBox(camera_, refs[k][i], &p)) {
          works[k].objects.push_back(p);
          AddBox(&dirty, p.u0, p.u1, p.v0, p.v1);
        }
      }
    }
    MergeSpans(&dirty);
    ParallelFor(H, options.threads, kRowsPerChunk, [&](long r0, long r1) {
      std::vector<float> row(W);
      for (int v = static_cast<int>(r0); v < r1; ++v) {
        const std::size_t at = static_cast<std::size_t>(v) * W;
        float* acc = out.pixels.data() + at;
        for (int k = 0; k < ns; ++k) {
          std::copy(base.pixels.begin() + at, base.pixels.begin() + at + W, row.begin());
          for (const auto& s : dirty[v]) {
            std::fill(row.begin() + s[0], row.begin() + s[1] + 1, statics.background);
          }
          Work& w = works[k];
          const Spans* keep = w.spans;
          w.spans = &dirty;
          RenderRows(w, v, v + 1, row.data());
          w.spans = keep;
          for (int u = 0; u < W; ++u) acc[u] = k == 0 ? row[u] : acc[u] + row[u];
        }
        for (int u = 0; u < W; ++u) acc[u] *= inv;
      }
    });
    return out;
  }
  // Rolling shutter: every row from the scene at its own times. The moving objects' pixel boxes
  // are the union over the reference instants, widened by a quarter of the boxes' travel and a
  // pixel: the objects move little and smoothly within one frame. An object seen at some
  // reference instants only may be anywhere; a row whose scene differs from the references in
  // its object list or its still objects is rendered whole.
  std::vector<std::array<int, 4>> boxes(count, {0, W - 1, 0, H - 1});  // u0, u1, v0, v1
  Spans dirty(H);
  for (std::size_t i = 0; i < count && stable; ++i) {
    if (!moving[i]) continue;
    std::array<int, 4> b = {W, -1, H, -1};
    std::array<double, 2> first = {0, 0}, last = {0, 0};
    int seen = 0;
    for (const auto& ref : refs) {
      Prepared p;
      if (!(PrepareObject(camera_, ref[i], &p) && SetProjectedBox(camera_, ref[i], &p))) continue;
      const std::array<double, 2> centre = {0.5 * (p.u0 + p.u1), 0.5 * (p.v0 + p.v1)};
      if (seen == 0) first = centre;
      last = centre;
      ++seen;
      b = {std::min(b[0], p.u0), std::max(b[1], p.u1), std::min(b[2], p.v0), std::max(b[3], p.v1)};
    }
    if (seen > 0 && seen < static_cast<int>(refs.size())) {
      b = {0, W - 1, 0, H - 1};
    } else if (seen > 0) {
      const double travel = std::hypot(last[0] - first[0], last[1] - first[1]);
      const int m = static_cast<int>(std::ceil(0.25 * travel)) + 1;
      b = {std::max(0, b[0] - m), std::min(W - 1, b[1] + m), std::max(0, b[2] - m),
           std::min(H - 1, b[3] + m)};
    }
    boxes[i] = b;
    if (b[2] <= b[3]) AddBox(&dirty, b[0], b[1], b[2], b[3]);
  }
  MergeSpans(&dirty);
  // Chunks of rows: each row is independent, the per-chunk work buffers are set up once.
  ParallelFor(H, options.threads, kRowsPerChunk, [&](long r0, long r1) {
    Work work = statics;
    Work whole;
    InitWork(options, &whole);
    std::vector<float> row(W);
    for (int v = static_cast<int>(r0); v < r1; ++v) {
      const std::size_t at = static_cast<std::size_t>(v) * W;
      float* acc = out.pixels.data() + at;
      for (int k = 0; k < ns; ++k) {
        const std::vector<PlanarObject> scene = scene_at(timing.RowTime(v, H) + shifts[k]);
        bool layered = stable && scene.size() == count;
        for (std::size_t i = 0; i < count && layered; ++i) {
          layered = moving[i] || SamePose(scene[i], refs[0][i]);
        }
        if (layered) {
          work.objects.resize(statics.objects.size());
          for (std::size_t i = 0; i < count; ++i) {
            Prepared p;
            if (!moving[i] || boxes[i][2] > boxes[i][3] || v < boxes[i][2] || v > boxes[i][3] ||
                !PrepareObject(camera_, scene[i], &p)) {
              continue;
            }
            p.u0 = boxes[i][0], p.u1 = boxes[i][1], p.v0 = boxes[i][2], p.v1 = boxes[i][3];
            work.objects.push_back(p);
          }
          std::copy(base.pixels.begin() + at, base.pixels.begin() + at + W, row.begin());
          for (const auto& s : dirty[v]) {
            std::fill(row.begin() + s[0], row.begin() + s[1] + 1, statics.background);
          }
          work.spans = &dirty;
          RenderRows(work, v, v + 1, row.data());
        } else {
          whole.objects.clear();
          for (const PlanarObject& o : scene) {
            Prepared p;
            if (PrepareObject(camera_, o, &p) && SetProjectedBox(camera_, o, &p) && v >= p.v0 &&
                v <= p.v1) {
              whole.objects.push_back(p);
            }
          }
          std::fill(row.begin(), row.end(), statics.background);
          RenderRows(whole, v, v + 1, row.data());
        }
        for (int u = 0; u < W; ++u) acc[u] = k == 0 ? row[u] : acc[u] + row[u];
      }
      if (ns > 1) {
        for (int u = 0; u < W; ++u) acc[u] *= inv;
      }
    }
  });
  return out;
}

FloatImage Renderer::RenderDepth(const std::vector<PlanarObject>& scene, int step) const {
  if (step < 1 || step > 64) throw Error::BadInput("", "render: depth step must be 1–64 px");
  std::vector<Prepared> objects;
  for (const PlanarObject& o : scene) {
    Prepared p;
    if (PrepareObject(camera_, o, &p) && SetProjectedBox(camera_, o, &p)) objects.push_back(p);
  }
  const int W = width(), H = height();
  const std::size_t stride = static_cast<std::size_t>(W) + 1;
  FloatImage out;
  out.width = W;
  out.height = H;
  out.pixels.assign(static_cast<std::size_t>(W) * H, std::numeric_limits<float>::infinity());
  const int rows = (H + step - 1) / step;
  ParallelFor(rows, threads_, kRowsPerChunk, [&](long r0, long r1) {
    for (int gv = static_cast<int>(r0); gv < r1; ++gv) {
      const int v = std::min(H - 1, gv * step + step / 2);
      for (int gu = 0; gu * step < W; ++gu) {
        const int u = std::min(W - 1, gu * step + step / 2);
        // The pixel centre's ray: the mean of its corners' (≲ 1e-3 px from the exact one).
        const double* m[4] = {&map_[(v * stride + u) * 2], &map_[(v * stride + u + 1) * 2],
                              &map_[((v + 1) * stride + u) * 2],
                              &map_[((v + 1) * stride + u + 1) * 2]};
        if (std::isnan(m[0][0]) || std::isnan(m[1][0]) || std::isnan(m[2][0]) ||
            std::isnan(m[3][0])) {
          continue;
        }
        const double nx = 0.25 * (m[0][0] + m[1][0] + m[2][0] + m[3][0]);
        const double ny = 0.25 * (m[0][1] + m[1][1] + m[2][1] + m[3][1]);
        double best = 0.0;  // 1/Z of the nearest hit
        for (const Prepared& p : objects) {
          if (u < p.u0 || u > p.u1 || v < p.v0 || v > p.v1) continue;
          const PlaneExtent& e = p.extent;
          if (p.bent) {
            double w, x, y;
            if (BentHit(p, nx, ny, best, &w, &x, &y) && x >= e.x_min && x < e.x_max &&
                y >= e.y_min && y < e.y_max) {
              best = w;
            }
            continue;
          }
          const double* Hm = p.H;
          const double w = Hm[6] * nx + Hm[7] * ny + Hm[8];
          if (!(w > best)) continue;
          const double x = (Hm[0] * nx + Hm[1] * ny + Hm[2]) / w;
          const double y = (Hm[3] * nx + Hm[4] * ny + Hm[5]) / w;
          if (x >= e.x_min && x < e.x_max && y >= e.y_min && y < e.y_max) best = w;
        }
        if (!(best > 0.0)) continue;
        const float z = static_cast<float>(1.0 / best);
        for (int y = gv * step; y < std::min(H, (gv + 1) * step); ++y) {
          for (int x = gu * step; x < std::min(W, (gu + 1) * step); ++x) {
            out.pixels[static_cast<std::size_t>(y) * W + x] = z;
          }
        }
      }
    }
  });
  return out;
}

void Renderer::RenderRows(const Work& work, int row_begin, int row_end, float* out) const {
  const int W = width();
  const std::size_t stride = static_cast<std::size_t>(W) + 1;
  const double fx = camera_.fx(), fy = camera_.fy(), cx = camera_.cx(), cy = camera_.cy();
  const double skew = camera_.skew();
  const DistortionModel model = camera_.model();
  const int count = static_cast<int>(camera_.distortion().size());
  const int ns = static_cast<int>(work.offsets.size());
  const float bg = work.background;

  struct Active {
    const Prepared* p;
    bool uniform;
    float value;
    double w[4];                    // flat: 1/Z at the corners
    double w_lo = 0.0, w_hi = 0.0;  // bent: bounds on 1/Z over the pixel (BentBounds)
  };
  std::vector<const Prepared*> row_objects;
  std::vector<Active> active;
  std::vector<double> sx(ns), sy(ns);  // refined normalized sub-sample coordinates

  for (int v = row_begin; v < row_end; ++v) {
    row_objects.clear();
    for (const Prepared& p : work.objects) {
      if (v >= p.v0 && v <= p.v1) row_objects.push_back(&p);
    }
    if (row_objects.empty()) continue;
    const std::array<int, 2> whole_row = {0, W - 1};
    const std::array<int, 2>* spans = work.spans ? (*work.spans)[v].data() : &whole_row;
    const std::size_t span_count = work.spans ? (*work.spans)[v].size() : 1;
    for (std::size_t si = 0; si < span_count; ++si)
      for (int u = spans[si][0]; u <= spans[si][1]; ++u) {
        active.clear();
        bool any = false;
        for (const Prepared* p : row_objects) any |= (u >= p->u0 && u <= p->u1);
        if (!any) continue;
        const double* m[4] = {&map_[(v * stride + u) * 2], &map_[(v * stride + u + 1) * 2],
                              &map_[((v + 1) * stride + u) * 2],
                              &map_[((v + 1) * stride + u + 1) * 2]};
        const bool corners_ok = !std::isnan(m[0][0]) && !std::isnan(m[1][0]) &&
                                !std::isnan(m[2][0]) && !std::isnan(m[3][0]);
        // Classify every candidate by the pixel's four corners; a bent candidate by bounds over
        // the pixel, and where it has none (part of the pixel may miss it or see past its
        // silhouette) the pixel is sub-sampled.
        bool unbounded = false;
        for (const Prepared* p : row_objects) {
          if (u < p->u0 || u > p->u1) continue;
          Active a{p, false, 0.0f, {0, 0, 0, 0}};
          if (p->bent) {
            const BentPixel b = corners_ok
                                    ? BentBounds(*p, m, &a.w_lo, &a.w_hi, &a.uniform, &a.value)
                                    : BentPixel::kUnknown;
            if (b == BentPixel::kMiss ||
                (b == BentPixel::kUnknown && corners_ok && BentMisses(*p, m))) {
              continue;
            }
            unbounded |= b == BentPixel::kUnknown;
            active.push_back(a);
            continue;
          }
          if (!corners_ok) {
            active.push_back(a);
            continue;
          }
          const double* H = p->H;
          double px[4], py[4];
          bool front = true;
          for (int k = 0; k < 4; ++k) {
            const double x = m[k][0], y = m[k][1];
            const double w = H[6] * x + H[7] * y + H[8];
            a.w[k] = w;
            if (!(w > 0.0)) {
              front = false;
              continue;
            }
            const double iw = 1.0 / w;
            px[k] = (H[0] * x + H[1] * y + H[2]) * iw;
            py[k] = (H[3] * x + H[4] * y + H[5]) * iw;
          }
          if (!front) {
            active.push_back(a);
            continue;
          }
          const double d03 = (px[0] - px[3]) * (px[0] - px[3]) + (py[0] - py[3]) * (py[0] - py[3]);
          const double d12 = (px[1] - px[2]) * (px[1] - px[2]) + (py[1] - py[2]) * (py[1] - py[2]);
          const double mg = kShortcutMargin * std::sqrt(std::max(d03, d12));
          const PlaneExtent& e = p->extent;
          bool out_xl = true, out_xh = true, out_yl = true, out_yh = true;
          for (int k = 0; k < 4; ++k) {
            out_xl &= px[k] < e.x_min - mg;
            out_xh &= px[k] > e.x_max + mg;
            out_yl &= py[k] < e.y_min - mg;
            out_yh &= py[k] > e.y_max + mg;
          }
          if (out_xl || out_xh || out_yl || out_yh) continue;  // misses the object entirely
          if (p->grid) {
            const GridTexture& g = *p->grid;
            const double c0 = std::floor((px[0] - g.x0) * p->inv_cell);
            const double r0 = std::floor((py[0] - g.y0) * p->inv_cell_y);
            bool same = c0 >= 0.0 && r0 >= 0.0 && c0 < g.cols && r0 < g.rows;
            const double xl = g.x0 + c0 * g.cell_size + mg, xh = xl + g.cell_size - 2.0 * mg;
            const double ch = g.CellHeight();
            const double yl = g.y0 + r0 * ch + mg, yh = yl + ch - 2.0 * mg;
            for (int k = 0; k < 4 && same; ++k) {
              same = px[k] > xl && px[k] < xh && py[k] > yl && py[k] < yh;
            }
            if (same) {
              a.uniform = true;
              a.value =
                  g.values[static_cast<std::size_t>(r0) * g.cols + static_cast<std::size_t>(c0)];
            }
          }
          active.push_back(a);
        }
        if (active.empty()) continue;  // background
        float* dst = &out[static_cast<std::size_t>(v - row_begin) * W + u];

        // Shortcut: a uniform candidate in front of all others at the four corners (with a bent
        // one: over the whole pixel, by the bounds on 1/Z; a flat one's 1/Z is linear across it).
        if (corners_ok && !unbounded) {
          const Active* front = nullptr;
          for (const Active& a : active) {
            if (!a.uniform) continue;
            bool ahead = true;
            for (const Active& b : active) {
              if (&b == &a) continue;
              if (a.p->bent || b.p->bent) {
                const double lo =
                    a.p->bent ? a.w_lo
                              : std::min(std::min(a.w[0], a.w[1]), std::min(a.w[2], a.w[3]));
                const double hi =
                    b.p->bent ? b.w_hi
                              : std::max(std::max(b.w[0], b.w[1]), std::max(b.w[2], b.w[3]));
                ahead = lo - hi > 1e-6 * lo;
              } else {
                for (int k = 0; k < 4 && ahead; ++k) ahead = a.w[k] - b.w[k] > 1e-6 * a.w[k];
              }
              if (!ahead) break;
            }
            if (ahead) {
              front = &a;
              break;
            }
          }
          if (front) {
            *dst = front->value;
            continue;
          }
        }

        // Sub-sampling: refined normalized coordinates of every sub-sample.
        if (corners_ok) {
          double Ji[4] = {0, 0, 0, 0};
          if (!pinhole_) CentreJacobianInverse(model, dist_, m, Ji);
          for (int s = 0; s < ns; ++s) {
            const double a = work.offsets[s][0] + 0.5, b = work.offsets[s][1] + 0.5;
            const double w00 = (1 - a) * (1 - b), w10 = a * (1 - b), w01 = (1 - a) * b, w11 = a * b;
            double x = w00 * m[0][0] + w10 * m[1][0] + w01 * m[2][0] + w11 * m[3][0];
            double y = w00 * m[0][1] + w10 * m[1][1] + w01 * m[2][1] + w11 * m[3][1];
            if (!pinhole_) {
              const double yt = (v + work.offsets[s][1] - cy) / fy;
              const double xt = (u + work.offsets[s][0] - cx - skew * yt) / fx;
              double xd, yd;
              DistortNormalized(model, dist_, count, x, y, &xd, &yd);
              const double rx = xd - xt, ry = yd - yt;
              x -= Ji[0] * rx + Ji[1] * ry;
              y -= Ji[2] * rx + Ji[3] * ry;
            }
            sx[s] = x;
            sy[s] = y;
          }
        } else {
          for (int s = 0; s < ns; ++s) {
            const auto q =
                camera_.Undistort(Eigen::Vector2d(u + work.offsets[s][0], v + work.offsets[s][1]));
            sx[s] = q ? q->x() : kNaN;
            sy[s] = q ? q->y() : kNaN;
          }
        }
        double sum = 0.0;
        for (int s = 0; s < ns; ++s) {
          float value = bg;
          const double x = sx[s], y = sy[s];
          if (std::isnan(x)) {
            sum += bg;
            continue;
          }
          double best = 0.0;
          for (const Active& a : active) {
            if (a.p->bent) {
              double w, tx, ty;
              float t;
              if (BentHit(*a.p, x, y, best, &w, &tx, &ty) && Sample(*a.p, tx, ty, &t)) {
                best = w;
                value = t;
              }
              continue;
            }
            const double* H = a.p->H;
            const double w = H[6] * x + H[7] * y + H[8];
            if (!(w > best)) continue;
            const double iw = 1.0 / w;
            float t;
            if (Sample(*a.p, (H[0] * x + H[1] * y + H[2]) * iw, (H[3] * x + H[4] * y + H[5]) * iw,
                       &t)) {
              best = w;
              value = t;
            }
          }
          sum += value;
        }
        *dst = static_cast<float>(sum / ns);
      }
  }
}

GrayImage FinishImage(const FloatImage& radiance, const RenderOptions& options) {
  CheckOptions(options);
  const int W = radiance.width, H = radiance.height;
  if (W <= 0 || H <= 0 || radiance.pixels.size() != static_cast<std::size_t>(W) * H) {
    throw Error::BadInput("", "render: radiance image is empty or inconsistent");
  }
  std::vector<float> buf = radiance.pixels;
  if (options.blur_sigma_px > 0.0) {
    const int radius = static_cast<int>(std::ceil(4.0 * options.blur_sigma_px));
    cv::Mat m(H, W, CV_32F, buf.data());
    cv::Mat blurred;
    cv::GaussianBlur(m, blurred, cv::Size(2 * radius + 1, 2 * radius + 1), options.blur_sigma_px,
                     options.blur_sigma_px, cv::BORDER_REPLICATE);
    std::copy(blurred.ptr<float>(), blurred.ptr<float>() + buf.size(), buf.begin());
  }
  GrayImage out;
  out.width = W;
  out.height = H;
  out.pixels.resize(buf.size());
  const float sigma = static_cast<float>(options.noise_sigma_dn);
  const std::vector<float>& normal = NormalTable();
  const std::size_t total = buf.size();
  const std::size_t groups = (total + 3) / 4;  // four pixels per 64-bit hash
  ParallelFor(static_cast<long>(groups), options.threads, 64 * kRowsPerChunk,
              [&](long g0, long g1) {
                for (std::size_t g = g0; g < static_cast<std::size_t>(g1); ++g) {
                  const std::uint64_t h = sigma > 0.0f ? Mix(options.seed ^ Mix(g)) : 0;
                  for (std::size_t k = 4 * g, e = std::min(total, 4 * g + 4); k < e; ++k) {
                    const float n =
                        sigma > 0.0f ? sigma * normal[(h >> (16 * (k - 4 * g))) & 0xffff] : 0.0f;
                    const float v = std::floor(buf[k] + n + 0.5f);
                    out.pixels[k] = static_cast<std::uint8_t>(std::clamp(v, 0.0f, 255.0f));
                  }
                }
              });
  return out;
}

GrayImage Renderer::Render(const std::vector<PlanarObject>& scene,
                           const RenderOptions& options) const {
  return FinishImage(RenderRadiance(scene, options), options);
}

GrayImage Renderer::RenderMotionBlurred(const std::vector<std::vector<PlanarObject>>& sub_exposures,
                                        const RenderOptions& options) const {
  if (sub_exposures.empty()) throw Error::BadInput("", "render: no sub-exposures");
  FloatImage acc = RenderRadiance(sub_exposures[0], options);
  for (std::size_t i = 1; i < sub_exposures.size(); ++i) {
    const FloatImage f = RenderRadiance(sub_exposures[i], options);
    for (std::size_t k = 0; k < acc.pixels.size(); ++k) acc.pixels[k] += f.pixels[k];
  }
  const float inv = 1.0f / static_cast<float>(sub_exposures.size());
  for (float& v : acc.pixels) v *= inv;
  return FinishImage(acc, options);
}

}  // namespace kt::synthetic
