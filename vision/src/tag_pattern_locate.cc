// TagTemplateRefiner::Locate: the predicted quad slid over integer offsets, scored by the
// correlation of the unblurred pattern with the image.

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/vision/tag_template_refine.h"
#include "pattern_geometry.h"

namespace kt::vision {
namespace {

// A pixel centre of the pattern (its white ring included) and the value of its cell (1 = white).
struct PatternPixel {
  int x = 0, y = 0;
  double white = 0.0;
};

// The pixel centres inside the pattern at homography H (pattern square [0, n]² → image), with
// the pattern extending `b` cells beyond the square on every side.
std::vector<PatternPixel> PatternPixels(const TagCellPattern& p, const Eigen::Matrix3d& H) {
  const int n = p.width_at_border, b = (p.total_width - p.width_at_border) / 2;
  std::vector<PatternPixel> out;
  Eigen::Matrix3d G;
  double x0, y0, x1, y1;
  if (!internal::InverseOf(H, &G) || !internal::PatternBox(H, b, n, 0.0, 0.0, &x0, &y0, &x1, &y1)) {
    return out;
  }
  if (!(std::isfinite(x0) && std::isfinite(x1) && std::isfinite(y0) && std::isfinite(y1)) ||
      x1 - x0 > 4096 || y1 - y0 > 4096) {
    return out;
  }
  for (int y = static_cast<int>(std::ceil(y0)); y <= static_cast<int>(std::floor(y1)); ++y) {
    for (int x = static_cast<int>(std::ceil(x0)); x <= static_cast<int>(std::floor(x1)); ++x) {
      const Eigen::Vector3d s = G * Eigen::Vector3d(x, y, 1.0);
      if (!(std::abs(s.z()) > 1e-12)) continue;
      const double u = s.x() / s.z(), v = s.y() / s.z();
      if (!(u >= -b && u < n + b && v >= -b && v < n + b)) continue;
      const int c = static_cast<int>(std::floor(u)) + b, r = static_cast<int>(std::floor(v)) + b;
      out.push_back({x, y, static_cast<double>(p.white[r * p.total_width + c])});
    }
  }
  return out;
}

// Pearson correlation of the image at the pattern pixels moved by (dx, dy) with their cell
// values; `inside` receives how many of them lie in the image. NaN when either is constant.
double CorrelationAt(const std::vector<PatternPixel>& px, const std::uint8_t* gray, int width,
                     int height, int stride, int dx, int dy, int* inside) {
  double n = 0, si = 0, sii = 0, sw = 0, sww = 0, siw = 0;
  for (const PatternPixel& q : px) {
    const int x = q.x + dx, y = q.y + dy;
    if (x < 0 || y < 0 || x >= width || y >= height) continue;
    const double i = gray[static_cast<std::ptrdiff_t>(y) * stride + x];
    n += 1;
    si += i;
    sii += i * i;
    sw += q.white;
    sww += q.white * q.white;
    siw += i * q.white;
  }
  *inside = static_cast<int>(n);
  const double vi = n * sii - si * si, vw = n * sww - sw * sw;
  if (!(vi > 0) || !(vw > 0)) return std::nan("");
  return (n * siw - si * sw) / std::sqrt(vi * vw);
}

// The vertex of the parabola through (−1, a), (0, b), (1, c), within [−0.5, 0.5]; 0 when the
// three do not peak at the middle.
double ParabolaPeak(double a, double b, double c) {
  const double den = a - 2 * b + c;
  if (!(den < 0) || !std::isfinite(a) || !std::isfinite(c)) return 0.0;
  return std::clamp(0.5 * (a - c) / den, -0.5, 0.5);
}

}  // namespace

bool TagTemplateRefiner::Locate(const std::uint8_t* gray, int width, int height, int stride, int id,
                                int radius_px, double min_correlation,
                                std::array<Eigen::Vector2d, 4>* corners,
                                double* correlation) const {
  if (gray == nullptr) throw Error::Usage("TagTemplateRefiner::Locate: null image buffer");
  if (stride < width) throw Error::Usage("TagTemplateRefiner::Locate: stride < width");
  if (radius_px < 0 || radius_px > 64) {
    throw Error::Usage("TagTemplateRefiner::Locate: radius_px must be 0…64");
  }
  if (id < 0 || id >= codes() || width <= 0 || height <= 0) return false;
  const double edge = internal::MeanEdge(*corners);
  double q[8];
  for (int k = 0; k < 4; ++k) {
    q[2 * k] = (*corners)[k].x();
    q[2 * k + 1] = (*corners)[k].y();
  }
  if (!(edge >= options().min_edge_px) || !std::isfinite(edge)) return false;
  const TagCellPattern& p = pattern(id);
  Eigen::Matrix3d H;
  if (!internal::SquareToQuad(p.width_at_border, q, &H)) return false;
  const std::vector<PatternPixel> px = PatternPixels(p, H);
  if (px.size() < 16) return false;
  const int side = 2 * radius_px + 1;
  std::vector<double> score(static_cast<std::size_t>(side) * side, std::nan(""));
  int best = -1, best_inside = 0;
  for (int dy = -radius_px; dy <= radius_px; ++dy) {
    for (int dx = -radius_px; dx <= radius_px; ++dx) {
      int inside = 0;
      const double r = CorrelationAt(px, gray, width, height, stride, dx, dy, &inside);
      const int k = (dy + radius_px) * side + dx + radius_px;
      if (2 * inside < static_cast<int>(px.size())) continue;
      score[k] = r;
      if (std::isfinite(r) && (best < 0 || r > score[best])) {
        best = k;
        best_inside = inside;
      }
    }
  }
  if (best < 0 || 2 * best_inside < static_cast<int>(px.size()) ||
      !(score[best] >= min_correlation)) {
    return false;
  }
  const int bx = best % side, by = best / side;
  const auto at = [&](int x, int y) {
    return x < 0 || y < 0 || x >= side || y >= side ? std::nan("") : score[y * side + x];
  };
  const double fx = ParabolaPeak(at(bx - 1, by), score[best], at(bx + 1, by));
  const double fy = ParabolaPeak(at(bx, by - 1), score[best], at(bx, by + 1));
  const Eigen::Vector2d shift(bx - radius_px + fx, by - radius_px + fy);
  for (Eigen::Vector2d& c : *corners) c += shift;
  if (correlation != nullptr) *correlation = score[best];
  return true;
}

}  // namespace kt::vision
