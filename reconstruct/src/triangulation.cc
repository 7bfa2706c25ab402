#include "kinetrace/reconstruct/triangulation.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <numbers>

namespace kt::reconstruct {
namespace {

// Accumulates the two DLT rows of one camera (weighted by w) into the 3×3 normal equations.
inline void AddRows(const Eigen::Matrix<double, 3, 4>& p, const Eigen::Vector2d& x, double w,
                    Eigen::Matrix3d* ata, Eigen::Vector3d* atb) {
  for (int k = 0; k < 2; ++k) {
    // Row: x_k·P₃ − P_k, as a·X = −d with a = row[0..2], d = row[3].
    const double r0 = w * (x[k] * p(2, 0) - p(k, 0));
    const double r1 = w * (x[k] * p(2, 1) - p(k, 1));
    const double r2 = w * (x[k] * p(2, 2) - p(k, 2));
    const double r3 = w * (x[k] * p(2, 3) - p(k, 3));
    (*ata)(0, 0) += r0 * r0;
    (*ata)(0, 1) += r0 * r1;
    (*ata)(0, 2) += r0 * r2;
    (*ata)(1, 1) += r1 * r1;
    (*ata)(1, 2) += r1 * r2;
    (*ata)(2, 2) += r2 * r2;
    (*atb)(0) -= r0 * r3;
    (*atb)(1) -= r1 * r3;
    (*atb)(2) -= r2 * r3;
  }
}

inline bool Solve3(Eigen::Matrix3d a, const Eigen::Vector3d& b, Eigen::Vector3d* x) {
  a(1, 0) = a(0, 1);
  a(2, 0) = a(0, 2);
  a(2, 1) = a(1, 2);
  // Cramer's rule with the cofactor matrix (symmetric positive semi-definite system).
  const double c00 = a(1, 1) * a(2, 2) - a(1, 2) * a(2, 1);
  const double c01 = a(1, 2) * a(2, 0) - a(1, 0) * a(2, 2);
  const double c02 = a(1, 0) * a(2, 1) - a(1, 1) * a(2, 0);
  const double det = a(0, 0) * c00 + a(0, 1) * c01 + a(0, 2) * c02;
  const double scale = a(0, 0) * a(1, 1) * a(2, 2);
  if (!(std::abs(det) > 1e-14 * std::abs(scale)) || !std::isfinite(det)) return false;
  const double c11 = a(0, 0) * a(2, 2) - a(0, 2) * a(2, 0);
  const double c12 = a(0, 1) * a(2, 0) - a(0, 0) * a(2, 1);
  const double c22 = a(0, 0) * a(1, 1) - a(0, 1) * a(1, 0);
  const double inv = 1.0 / det;
  (*x)(0) = (c00 * b(0) + c01 * b(1) + c02 * b(2)) * inv;
  (*x)(1) = (c01 * b(0) + c11 * b(1) + c12 * b(2)) * inv;
  (*x)(2) = (c02 * b(0) + c12 * b(1) + c22 * b(2)) * inv;
  return true;
}

}  // namespace

Triangulator::Triangulator(const Rig& rig, TriangulationOptions options)
    : rig_(rig), options_(options) {
  for (const Camera& c : rig_.cameras()) {
    Eigen::Matrix<double, 3, 4> p;
    p.leftCols<3>() = c.rotation();
    p.col(3) = c.translation();
    projection_.push_back(p);
    centre_.push_back(c.Centre());
  }
}

bool Triangulator::Linear(const int* cameras, const Eigen::Vector2d* normalized, int n,
                          Eigen::Vector3d* point) const {
  if (n < 2) return false;
  Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
  Eigen::Vector3d atb = Eigen::Vector3d::Zero();
  for (int i = 0; i < n; ++i) AddRows(projection_[cameras[i]], normalized[i], 1.0, &ata, &atb);
  Eigen::Vector3d x;
  if (!Solve3(ata, atb, &x)) return false;
  // One reweighting pass: scale each camera's rows by 1/depth so that the algebraic error
  // approximates the normalized image error.
  ata.setZero();
  atb.setZero();
  for (int i = 0; i < n; ++i) {
    const auto& p = projection_[cameras[i]];
    const double depth = p.row(2).head<3>().dot(x) + p(2, 3);
    if (!(depth > 1e-9)) return false;
    AddRows(p, normalized[i], 1.0 / depth, &ata, &atb);
  }
  if (!Solve3(ata, atb, &x)) return false;
  *point = x;
  return true;
}

TriangulatedPoint Triangulator::Solve(const std::vector<int>& cams,
                                      const std::vector<Eigen::Vector2d>& pixels,
                                      const std::vector<Eigen::Vector2d>& normalized) const {
  TriangulatedPoint out;
  const int n = static_cast<int>(cams.size());
  Eigen::Vector3d x;
  if (n < options_.min_cameras || !Linear(cams.data(), normalized.data(), n, &x)) return out;
  if (options_.refine) {
    for (int it = 0; it < options_.refine_iterations; ++it) {
      Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
      Eigen::Vector3d g = Eigen::Vector3d::Zero();
      bool ok = true;
      for (int i = 0; i < n; ++i) {
        Eigen::Matrix<double, 2, 3> j;
        const auto px = rig_.camera(cams[i]).Project(x, &j);
        if (!px) {
          ok = false;
          break;
        }
        const Eigen::Vector2d r = pixels[i] - *px;
        h += j.transpose() * j;
        g += j.transpose() * r;
      }
      if (!ok) break;
      const Eigen::Vector3d step = h.ldlt().solve(g);
      if (!step.allFinite()) break;
      x += step;
      if (step.norm() < 1e-12 * (1.0 + x.norm())) break;
    }
  }
  out.position = x;
  out.cameras = cams;
  double ss = 0.0, ray = 0.0;
  for (int i = 0; i < n; ++i) {
    const auto px = rig_.camera(cams[i]).Project(x);
    if (!px) return TriangulatedPoint{};
    out.residuals.push_back(pixels[i] - *px);
    ss += out.residuals.back().squaredNorm();
    // Distance of x from the ray through the observation.
    const Camera& c = rig_.camera(cams[i]);
    const Eigen::Vector3d d =
        (c.rotation().transpose() * Eigen::Vector3d(normalized[i].x(), normalized[i].y(), 1.0))
            .normalized();
    const Eigen::Vector3d v = x - centre_[cams[i]];
    ray += (v - v.dot(d) * d).squaredNorm();
    out.camera_mask |= std::uint64_t{1} << cams[i];
  }
  out.rms_px = std::sqrt(ss / n);
  out.ray_distance_m = std::sqrt(ray / n);
  double max_angle = 0.0;
  for (int i = 0; i < n; ++i) {
    for (int k = i + 1; k < n; ++k) {
      const Eigen::Vector3d a = (x - centre_[cams[i]]).normalized();
      const Eigen::Vector3d b = (x - centre_[cams[k]]).normalized();
      max_angle = std::max(max_angle, std::acos(std::clamp(a.dot(b), -1.0, 1.0)));
    }
  }
  out.angle_deg = max_angle * 180.0 / std::numbers::pi;
  out.valid = out.angle_deg >= options_.min_angle_deg;
  return out;
}

TriangulatedPoint Triangulator::Triangulate(const std::vector<Observation2D>& observations) const {
  std::vector<int> cams;
  std::vector<Eigen::Vector2d> pixels, normalized;
  cams.reserve(observations.size());
  std::uint64_t seen = 0;
  // Sorted by camera for determinism.
  std::vector<Observation2D> obs = observations;
  std::stable_sort(obs.begin(), obs.end(), [](const Observation2D& a, const Observation2D& b) {
    return a.camera < b.camera;
  });
  for (const Observation2D& o : obs) {
    if (o.camera < 0 || o.camera >= static_cast<int>(rig_.size()) || o.camera >= 64) continue;
    if (seen & (std::uint64_t{1} << o.camera)) continue;
    const auto n = rig_.camera(o.camera).Undistort(o.pixel);
    if (!n) continue;
    seen |= std::uint64_t{1} << o.camera;
    cams.push_back(o.camera);
    pixels.push_back(o.pixel);
    normalized.push_back(*n);
  }
  TriangulatedPoint best = Solve(cams, pixels, normalized);
  auto all_inliers = [&](const TriangulatedPoint& p) {
    if (!p.valid) return false;
    for (const auto& r : p.residuals) {
      if (r.norm() > options_.outlier_threshold_px) return false;
    }
    return true;
  };
  if (all_inliers(best) || options_.max_dropped_cameras <= 0) return best;
  // Robust subsets: remove 1, then 2, … cameras; keep the first size with an all-inlier subset
  // (smallest RMS among them).
  const int n = static_cast<int>(cams.size());
  for (int drop = 1; drop <= options_.max_dropped_cameras && n - drop >= options_.min_cameras;
       ++drop) {
    TriangulatedPoint found;
    std::vector<int> mask(n, 0);
    std::fill(mask.end() - drop, mask.end(), 1);
    do {
      std::vector<int> c;
      std::vector<Eigen::Vector2d> p, q;
      std::vector<int> dropped;
      for (int i = 0; i < n; ++i) {
        if (mask[i]) {
          dropped.push_back(cams[i]);
          continue;
        }
        c.push_back(cams[i]);
        p.push_back(pixels[i]);
        q.push_back(normalized[i]);
      }
      TriangulatedPoint t = Solve(c, p, q);
      if (all_inliers(t) && (!found.valid || t.rms_px < found.rms_px)) {
        t.dropped_cameras = dropped;
        found = t;
      }
    } while (std::next_permutation(mask.begin(), mask.end()));
    if (found.valid) return found;
  }
  return best;  // no clean subset: the full solution, flagged by its residuals
}

Eigen::Matrix3d TriangulationCramerRao(const Rig& rig, const std::vector<int>& cameras,
                                       const Eigen::Vector3d& point, double sigma_px) {
  Eigen::Matrix3d info = Eigen::Matrix3d::Zero();
  for (int c : cameras) {
    Eigen::Matrix<double, 2, 3> j;
    if (rig.camera(c).Project(point, &j)) info += j.transpose() * j;
  }
  return (info / (sigma_px * sigma_px)).inverse();
}

}  // namespace kt::reconstruct
