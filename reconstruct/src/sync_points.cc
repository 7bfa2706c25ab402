#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_map>

#include "sync_internal.h"

namespace kt::reconstruct::internal {

SyncKeys CollectSyncKeys(const std::vector<SyncFrames>& tracks, bool tags) {
  std::vector<long> all;
  for (const SyncFrames& t : tracks) {
    for (const auto& f : t) {
      for (const SyncPoint& p : f) all.push_back(p.key);
    }
  }
  std::sort(all.begin(), all.end());
  all.erase(std::unique(all.begin(), all.end()), all.end());
  SyncKeys keys;
  keys.partner.assign(all.size(), -1);
  for (std::size_t i = 0; i < all.size(); ++i) keys.index[all[i]] = static_cast<int>(i);
  if (tags) {
    for (std::size_t i = 0; i < all.size(); ++i) {
      const long corner = all[i] % 5 - 1;  // 0 … 3; −1 the centre
      if (corner < 0) continue;
      const auto it = keys.index.find(all[i] - corner + (corner + 1) % 4);
      if (it != keys.index.end()) keys.partner[i] = it->second;
    }
  }
  return keys;
}

SyncCamera PrepareSyncCamera(const SyncFrames& frames, const Camera& camera, const SyncKeys& keys) {
  SyncCamera out;
  out.focal_px = 0.5 * (camera.fx() + camera.fy());
  out.frames.resize(frames.size());
  out.repeated.assign(frames.size(), false);
  for (std::size_t k = 0; k < frames.size(); ++k) {
    std::vector<SyncPt>& f = out.frames[k];
    f.reserve(frames[k].size());
    for (const SyncPoint& p : frames[k]) {
      if (!p.pixel.allFinite()) continue;
      const auto x = camera.Undistort(p.pixel);
      if (!x) continue;
      const int kid = keys.index.at(p.key);
      f.push_back({p.key, kid, keys.partner[kid], *x, camera.RowTimeOffset(p.pixel.y())});
    }
    std::stable_sort(f.begin(), f.end(),
                     [](const SyncPt& a, const SyncPt& b) { return a.key < b.key; });
    // One point per key and frame: the first.
    f.erase(std::unique(f.begin(), f.end(),
                        [](const SyncPt& a, const SyncPt& b) { return a.key == b.key; }),
            f.end());
  }
  out.keys = keys.size();
  out.slot.assign(frames.size() * static_cast<std::size_t>(out.keys), -1);
  for (std::size_t k = 0; k < frames.size(); ++k) {
    for (std::size_t i = 0; i < out.frames[k].size(); ++i) {
      out.slot[k * out.keys + out.frames[k][i].kid] = static_cast<int>(i);
    }
  }
  return out;
}

double SharedKeyScore(const SyncCamera& a, const SyncCamera& b) {
  std::unordered_map<long, long> ca, cb;
  for (const auto& f : a.frames) {
    for (const SyncPt& p : f) ++ca[p.key];
  }
  for (const auto& f : b.frames) {
    for (const SyncPt& p : f) ++cb[p.key];
  }
  double score = 0.0;
  for (const auto& [key, n] : ca) {
    const auto it = cb.find(key);
    if (it != cb.end()) score += static_cast<double>(std::min(n, it->second));
  }
  return score;
}

Eigen::Matrix3d EssentialBetween(const Camera& a, const Camera& b) {
  // X_a = R X_b + t with R = R_a R_bᵀ, t = t_a − R t_b.
  const Eigen::Matrix3d R = a.rotation() * b.rotation().transpose();
  const Eigen::Vector3d t = a.translation() - R * b.translation();
  Eigen::Matrix3d tx;
  tx << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
  return tx * R;
}

double SampsonDistance(const Eigen::Matrix3d& E, const Eigen::Vector2d& xa,
                       const Eigen::Vector2d& xb) {
  const Eigen::Vector3d pa(xa.x(), xa.y(), 1.0), pb(xb.x(), xb.y(), 1.0);
  const Eigen::Vector3d eb = E * pb;
  const Eigen::Vector3d ea = E.transpose() * pa;
  const double e = pa.dot(eb);
  const double den = eb.x() * eb.x() + eb.y() * eb.y() + ea.x() * ea.x() + ea.y() * ea.y();
  if (!(den > 0.0)) return std::numeric_limits<double>::infinity();
  return std::abs(e) / std::sqrt(den);
}

bool InterpolatePoint(const SyncCamera& cam, int kid, double phi, Eigen::Vector2d* x,
                      double* weight_sq) {
  double unused = 0.0;
  double& w2 = weight_sq ? *weight_sq : unused;
  const int n = static_cast<int>(cam.frames.size());
  if (!(phi >= 0.0) || !(phi <= n - 1)) return false;
  int i1 = static_cast<int>(std::floor(phi));
  if (i1 >= n - 1) i1 = n - 2;
  if (i1 < 0) return false;
  const double a = phi - i1;
  auto at = [&](int i) -> const SyncPt* {
    if (i < 0 || i >= n || cam.repeated[i]) return nullptr;
    return cam.At(i, kid);
  };
  const SyncPt* p1 = at(i1);
  const SyncPt* p2 = at(i1 + 1);
  if (p1 == nullptr || p2 == nullptr) {
    // Exactly on a frame that carries it.
    if (a < 1e-9 && p1 != nullptr) {
      *x = p1->x;
      w2 = 1.0;
      return true;
    }
    return false;
  }
  const SyncPt* p0 = at(i1 - 1);
  const SyncPt* p3 = at(i1 + 2);
  if (p0 != nullptr && p3 != nullptr) {
    const double a2 = a * a, a3 = a2 * a;
    *x = 0.5 * (2.0 * p1->x + (p2->x - p0->x) * a +
                (2.0 * p0->x - 5.0 * p1->x + 4.0 * p2->x - p3->x) * a2 +
                (3.0 * p1->x - p0->x - 3.0 * p2->x + p3->x) * a3);
  } else {
    *x = (1.0 - a) * p1->x + a * p2->x;
  }
  return true;
}

}  // namespace kt::reconstruct::internal

namespace kt::reconstruct::internal {

AgreementScorer::AgreementScorer(const std::vector<SyncCamera>& cams, int c,
                                 const std::vector<int>& synced, const Rig& rig, double fps,
                                 double tag_size_m, double cap_px)
    : cams_(cams),
      own_(cams[c]),
      synced_(synced),
      fps_(fps),
      focal_(cams[c].focal_px),
      tag_size_m_(tag_size_m),
      cap_px_(cap_px) {
  const Camera& cam = rig.camera(c);
  R_ = cam.rotation();
  t_ = cam.translation();
  for (const int s : synced) {
    const Camera& other = rig.camera(s);
    R_s_.push_back(other.rotation());
    t_s_.push_back(other.translation());
    E_.push_back(EssentialBetween(cam, other));
    focal_pair_.push_back(0.5 * (focal_ + cams[s].focal_px));
  }
}

namespace {

// Adds the two rows of the linear triangulation of normalized point x seen by a camera at (R, t):
// (r1 − u r3)·X = u t3 − t1 and (r2 − v r3)·X = v t3 − t2.
void AddRays(const Eigen::Matrix3d& R, const Eigen::Vector3d& t, const Eigen::Vector2d& x,
             Eigen::Matrix3d* AtA, Eigen::Vector3d* Atb) {
  const Eigen::RowVector3d a1 = R.row(0) - x.x() * R.row(2);
  const Eigen::RowVector3d a2 = R.row(1) - x.y() * R.row(2);
  const double b1 = x.x() * t.z() - t.x(), b2 = x.y() * t.z() - t.y();
  *AtA += a1.transpose() * a1 + a2.transpose() * a2;
  *Atb += a1.transpose() * b1 + a2.transpose() * b2;
}

}  // namespace

bool AgreementScorer::View(std::size_t si, int kid, double t_s, bool interpolate,
                           Eigen::Vector2d* x, double* weight_sq) const {
  const SyncCamera& s = cams_[synced_[si]];
  double phi = s.timing.Frame(t_s, fps_);
  const long near = static_cast<long>(std::floor(phi + 0.5));
  if (near < 0 || near >= static_cast<long>(s.frames.size())) return false;
  const SyncPt* q = s.At(near, kid);
  *weight_sq = 1.0;
  if (!interpolate) {
    if (q == nullptr) return false;
    *x = q->x;
    return true;
  }
  if (q != nullptr) phi = s.timing.Frame(t_s - q->row_s, fps_);
  return InterpolatePoint(s, kid, phi, x, weight_sq);
}

double AgreementScorer::TagSidePenalty(const SyncPt& p, const Eigen::Vector2d& x_other,
                                       std::size_t si, double t_s, bool interpolate,
                                       int frame) const {
  if (!(tag_size_m_ > 0.0) || frame < 0 || p.partner < 0) return 0.0;
  const SyncPt* partner = own_.At(frame, p.partner);
  if (partner == nullptr) return 0.0;
  Eigen::Vector2d partner_other;
  double w2 = 1.0;
  if (!View(si, p.partner, t_s + partner->row_s - p.row_s, interpolate, &partner_other, &w2)) {
    return 0.0;
  }
  Eigen::Vector3d X[2];
  const Eigen::Vector2d* own[2] = {&p.x, &partner->x};
  const Eigen::Vector2d* other[2] = {&x_other, &partner_other};
  for (int i = 0; i < 2; ++i) {
    Eigen::Matrix3d AtA = Eigen::Matrix3d::Zero();
    Eigen::Vector3d Atb = Eigen::Vector3d::Zero();
    AddRays(R_, t_, *own[i], &AtA, &Atb);
    AddRays(R_s_[si], t_s_[si], *other[i], &AtA, &Atb);
    X[i] = AtA.inverse() * Atb;
  }
  const double ratio = (X[0] - X[1]).norm() / tag_size_m_;
  if (!std::isfinite(ratio)) return std::numeric_limits<double>::infinity();
  return std::abs(ratio - 1.0) * (p.x - partner->x).norm() * focal_;
}

double AgreementScorer::Distance(const SyncPt& p, double t_s, bool interpolate, int* views_out,
                                 int frame) const {
  // The synchronised cameras' views of the point at t_s.
  int views = 0;
  std::size_t single = 0;
  Eigen::Matrix3d AtA = Eigen::Matrix3d::Zero();
  Eigen::Vector3d Atb = Eigen::Vector3d::Zero();
  Eigen::Vector2d single_x;
  double weight_sq_sum = 0.0;
  for (std::size_t si = 0; si < synced_.size(); ++si) {
    Eigen::Vector2d x;
    double w2 = 1.0;
    if (!View(si, p.kid, t_s, interpolate, &x, &w2)) continue;
    weight_sq_sum += w2;
    AddRays(R_s_[si], t_s_[si], x, &AtA, &Atb);
    single = si;
    single_x = x;
    ++views;
  }
  if (views_out) *views_out = views;
  if (views == 0) return -1.0;
  // An interpolated point averages its samples' noise (weights w, Σw² < 1 between frames): the
  // distance is scaled to the noise of a sampled one, so that no instant between frames is
  // favoured for its smaller noise.
  const double noise_scale = std::sqrt(2.0 / (1.0 + weight_sq_sum / views));
  if (views == 1) {
    // Two views see no motion along their baseline (it stays in its epipolar plane): a tag
    // paired with itself at another instant, shifted along the baseline, triangulates at another
    // scale — its side is checked against the tag size.
    const double epipolar = SampsonDistance(E_[single], p.x, single_x) * focal_pair_[single];
    if (epipolar * noise_scale >= cap_px_) return epipolar * noise_scale;  // capped anyway
    const double side = TagSidePenalty(p, single_x, single, t_s, interpolate, frame);
    return std::max(epipolar, side) * noise_scale;
  }
  const Eigen::Vector3d X = AtA.inverse() * Atb;
  const Eigen::Vector3d Xc = R_ * X + t_;
  if (!(Xc.z() > 0.0) || !X.allFinite()) return std::numeric_limits<double>::infinity();
  return (Xc.head<2>() / Xc.z() - p.x).norm() * focal_ * noise_scale;
}

}  // namespace kt::reconstruct::internal
