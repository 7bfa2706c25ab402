#include "kinetrace/synthetic/sync_truth.h"

#include <algorithm>
#include <random>

#include "kinetrace/skeleton/model.h"

namespace kt::synthetic {

std::vector<reconstruct::SyncFrames> ProjectedSyncPoints(const Scene& scene, double noise_px,
                                                         std::uint64_t seed) {
  const skeleton::Model& m = scene.model;
  std::vector<long> key(m.markers.size(), -1);
  for (const skeleton::TagAttachment& t : m.tags) {
    const auto names = skeleton::TagLandmarkNames(m.segments.at(t.segment).name, t.id);
    for (std::size_t k = 0; k < names.size(); ++k) {
      const int mk = m.FindMarker(names[k]);
      if (mk >= 0) key[mk] = 5L * t.id + static_cast<long>(k);
    }
  }
  const int nc = static_cast<int>(scene.true_rig.size());
  std::vector<reconstruct::SyncFrames> out(nc);
  for (int c = 0; c < nc; ++c) out[c].resize(scene.CameraFrames(c));
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (const Projection& p : ComputeProjections(scene)) {
    if (!p.visible || key[p.landmark] < 0) continue;
    Eigen::Vector2d px(p.u, p.v);
    if (noise_px > 0.0) px += noise_px * Eigen::Vector2d(normal(rng), normal(rng));
    out[p.camera][p.frame].push_back({key[p.landmark], px});
  }
  for (auto& frames : out) {
    for (auto& f : frames) {
      std::sort(f.begin(), f.end(),
                [](const reconstruct::SyncPoint& a, const reconstruct::SyncPoint& b) {
                  return a.key < b.key;
                });
    }
  }
  return out;
}

TrueTiming TrueCameraTiming(const Scene& scene, int camera) {
  TrueTiming t;
  t.frame0_s = scene.time_offset_s.at(camera) - scene.time_offset_s.at(0);
  t.rate_ratio = scene.camera_fps.at(camera) * scene.clock_rate.at(camera) /
                 (scene.camera_fps.at(0) * scene.clock_rate.at(0));
  return t;
}

}  // namespace kt::synthetic
