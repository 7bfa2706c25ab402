// A rendered trial clip of one camera of a synthetic walking scene, held in memory, with the
// exact corner projections of every tag (for the tag-tracker tests and bench/detect_bench.cc).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include "kinetrace/skeleton/builtin_model.h"
#include "kinetrace/synthetic/render.h"
#include "kinetrace/synthetic/scene.h"
#include "kinetrace/synthetic/session_writer.h"
#include "kinetrace/synthetic/tag_texture.h"
#include "kinetrace/vision/apriltag_detector.h"

namespace kt::testing {

struct ClipOptions {
  int cameras = 4;
  int camera = 0;        // the camera rendered
  double seconds = 1.0;  // at 60 fps
  double tag_size_m = 0.08;
  bool textured_background = true;
  std::vector<synthetic::Fault> faults;
  int threads = 2;  // rendering threads (frames in parallel)
  std::uint64_t seed = 1;
};

struct TruthTag {
  std::array<Eigen::Vector2d, 4> corners;  // OpenCV convention
  bool visible = false;                    // all four corners visible (truth visibility)
};

struct RenderedClip {
  synthetic::Scene scene;
  int camera = 0;
  std::vector<synthetic::GrayImage> frames;
  std::vector<std::map<int, TruthTag>> truth;  // per frame: tag id → truth
};

inline std::uint64_t ClipSeed(std::uint64_t a, std::uint64_t b) {
  std::uint64_t x = a * 0x9E3779B97F4A7C15ull ^ (b + 0x632BE59BD9B4E019ull + (a << 6) + (a >> 2));
  x ^= x >> 31;
  x *= 0xBF58476D1CE4E5B9ull;
  return x ^ (x >> 27);
}

// Per camera frame of `camera`: tag id → its truth corners (synthetic::ComputeProjections of
// `scene`), visible when all four corners are.
inline std::vector<std::map<int, TruthTag>> TruthTags(const synthetic::Scene& scene, int camera) {
  std::map<int, std::pair<int, int>> corner_of;  // landmark index → (tag id, corner)
  for (const auto& tag : scene.model.tags) {
    const auto names = skeleton::TagLandmarkNames(scene.model.segments[tag.segment].name, tag.id);
    for (int k = 0; k < 4; ++k) {
      const int m = scene.model.FindMarker(names[1 + k]);
      if (m >= 0) corner_of[m] = {tag.id, k};
    }
  }
  const int n = scene.CameraFrames(camera);
  std::vector<std::map<int, TruthTag>> truth(n);
  std::vector<std::map<int, int>> visible_count(n);
  for (const synthetic::Projection& p : synthetic::ComputeProjections(scene)) {
    if (p.camera != camera || p.frame < 0 || p.frame >= n) continue;
    const auto it = corner_of.find(p.landmark);
    if (it == corner_of.end()) continue;
    TruthTag& t = truth[p.frame][it->second.first];
    t.corners[it->second.second] = Eigen::Vector2d(p.u, p.v);
    if (p.visible) ++visible_count[p.frame][it->second.first];
  }
  for (int f = 0; f < n; ++f) {
    for (auto& [id, t] : truth[f]) t.visible = visible_count[f][id] == 4;
  }
  return truth;
}

inline RenderedClip RenderClip(const ClipOptions& o) {
  RenderedClip clip;
  clip.camera = o.camera;
  synthetic::SceneOptions so;
  so.rig.cameras = o.cameras;
  so.seconds = o.seconds;
  so.seed = o.seed;
  so.faults = o.faults;
  const skeleton::Model model = skeleton::BuiltinLowerBodyModel({1.75, o.tag_size_m, 0});
  clip.scene = synthetic::GenerateScene(model, so);
  const synthetic::Scene& scene = clip.scene;
  std::vector<synthetic::TagPattern> patterns;
  for (const auto& tag : scene.model.tags) {
    patterns.push_back(synthetic::MakeTagPattern(tag.family, tag.id));
  }
  const std::vector<synthetic::PlanarObject> backdrop =
      o.textured_background ? synthetic::TexturedBackdrop(scene.seed)
                            : std::vector<synthetic::PlanarObject>{};
  const Camera& cam = scene.true_rig.camera(o.camera);
  const synthetic::Renderer renderer(cam, 1);
  const int n = scene.CameraFrames(o.camera);
  clip.frames.resize(n);
  std::atomic<int> next{0};
  auto work = [&]() {
    for (int f = next++; f < n; f = next++) {
      std::vector<synthetic::PlanarObject> objects = backdrop;
      for (auto& b : synthetic::BodyObjects(scene, o.camera, f)) objects.push_back(std::move(b));
      for (const synthetic::TagView& v : synthetic::TagViews(scene, o.camera, f)) {
        if (v.occluded) continue;
        objects.push_back(synthetic::MakeTagObject(patterns[v.tag], v.size_m, v.pose.rotation,
                                                   v.pose.translation));
      }
      synthetic::RenderOptions ro = synthetic::DefaultSynthRender();
      ro.threads = 1;
      ro.seed = ClipSeed(ClipSeed(scene.seed, static_cast<std::uint64_t>(o.camera)), f);
      clip.frames[f] = renderer.Render(objects, ro);
    }
  };
  std::vector<std::thread> pool;
  for (int i = 0; i < std::max(1, o.threads); ++i) pool.emplace_back(work);
  for (auto& t : pool) t.join();

  clip.truth = TruthTags(scene, o.camera);
  return clip;
}

// Scores detections against the truth: a detection counts when its id is a truth-visible tag
// and its mean corner error is below 2 px; corner errors of those enter bias and RMS.
struct ClipScore {
  long visible = 0;     // truth-visible tag instances
  long detected = 0;    // of those, detected
  long spurious = 0;    // detections of invisible / unknown tags or > 2 px off
  double bias_x = 0.0;  // mean signed corner error (px)
  double bias_y = 0.0;
  double rms = 0.0;  // 2-D RMS corner error (px)
  double max_error = 0.0;
  double recall() const { return visible > 0 ? static_cast<double>(detected) / visible : 0.0; }
};

inline ClipScore ScoreFrame(const std::map<int, TruthTag>& truth,
                            const std::vector<vision::TagDetection>& detections, ClipScore* acc,
                            std::vector<int>* detected_ids = nullptr) {
  for (const auto& [id, t] : truth) acc->visible += t.visible ? 1 : 0;
  for (const vision::TagDetection& d : detections) {
    const auto it = truth.find(d.id);
    if (it == truth.end() || !it->second.visible) {
      ++acc->spurious;
      continue;
    }
    double mean = 0.0;
    for (int k = 0; k < 4; ++k) mean += 0.25 * (d.corners[k] - it->second.corners[k]).norm();
    if (!(mean < 2.0)) {
      ++acc->spurious;
      continue;
    }
    ++acc->detected;
    if (detected_ids) detected_ids->push_back(d.id);
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector2d e = d.corners[k] - it->second.corners[k];
      acc->bias_x += e.x();
      acc->bias_y += e.y();
      acc->rms += e.squaredNorm();
      acc->max_error = std::max(acc->max_error, e.norm());
    }
  }
  return *acc;
}

// Turns the sums of ScoreFrame into means.
inline ClipScore FinishScore(ClipScore s) {
  const double n = 4.0 * static_cast<double>(s.detected);
  if (n > 0) {
    s.bias_x /= n;
    s.bias_y /= n;
    s.rms = std::sqrt(s.rms / n);
  }
  return s;
}

}  // namespace kt::testing
