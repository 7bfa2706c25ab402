// Synthetic scenes for the decision-stage tests, built without rendering: tag corners projected
// through the TRUE rig at each camera's capture time (ComputeProjections), Gaussian pixel
// noise as the rendered detector gives, the faults' tag displacements, triangulated with the
// CLAIMED rig.
#pragma once

#include <algorithm>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "kinetrace/reconstruct/reconstruction.h"
#include "kinetrace/skeleton/builtin_model.h"
#include "kinetrace/synthetic/faults.h"
#include "kinetrace/synthetic/scene.h"

namespace kt::reconstruct::diagtest {

struct DiagScene {
  synthetic::Scene scene;
  Rig claimed;  // scene.claimed_rig, translations scaled when asked
  MarkerMap map;
  FrameDetections detections;  // the noisy detections, [frame][camera]
  ReconstructionResult result;
};

inline const skeleton::Model& Model() {
  static const skeleton::Model model = skeleton::BuiltinLowerBodyModel();
  return model;
}

// `faults`: synthetic fault specifications; `scale`: claimed translations × scale;
// `camera_fps`: per-camera rates (empty: all at the nominal 60 Hz) — a camera at another rate
// has its detections resampled onto the nominal frames from its frame times k / rate
// (ResampleDetections), as a session's timestamps do. `line_delay_s`: every camera a rolling
// shutter (each row at its own time) that the claimed rig does not model.
inline DiagScene MakeDiagScene(std::uint64_t seed, const std::vector<std::string>& faults = {},
                               double scale = 1.0, double seconds = 2.0, double sigma_px = 0.1,
                               const std::vector<double>& camera_fps = {},
                               double line_delay_s = 0.0) {
  synthetic::SceneOptions o;
  o.seconds = seconds;
  if (line_delay_s > 0.0) o.line_delay_s = {line_delay_s};
  o.seed = seed;
  o.camera_fps = camera_fps;
  for (const std::string& f : faults) o.faults.push_back(synthetic::ParseFault(f));
  DiagScene s;
  s.scene = synthetic::GenerateScene(Model(), o);
  s.claimed = s.scene.claimed_rig;
  for (std::size_t c = 0; c < s.claimed.size(); ++c) {
    Camera cam = s.claimed.camera(c);
    cam.set_line_delay(0.0);
    s.claimed.set_camera(c, cam);
  }
  if (scale != 1.0) {
    for (std::size_t c = 0; c < s.claimed.size(); ++c) {
      Camera cam = s.claimed.camera(c);
      cam.set_pose(cam.rotation(), cam.translation() * scale);
      s.claimed.set_camera(c, cam);
    }
  }
  const skeleton::Model& model = s.scene.model;
  s.map.tag_size_m = model.tags.front().size_m;
  std::vector<std::array<int, 4>> corner_marker;
  for (const auto& t : model.tags) {
    const std::string seg = model.segments[t.segment].name;
    s.map.tags.push_back({t.id, seg});
    const auto names = skeleton::TagLandmarkNames(seg, t.id);
    std::array<int, 4> k{};
    for (int i = 0; i < 4; ++i) k[i] = model.FindMarker(names[i + 1]);
    corner_marker.push_back(k);
  }
  const auto proj = synthetic::ComputeProjections(s.scene);
  const int nc = static_cast<int>(s.scene.true_rig.size());
  const int nm = static_cast<int>(model.markers.size());
  const int nf = s.scene.num_frames;
  // Projections by (camera, camera frame, landmark); every camera has its own frames.
  std::vector<std::vector<const synthetic::Projection*>> by_camera(nc);
  for (int c = 0; c < nc; ++c) {
    by_camera[c].assign(static_cast<std::size_t>(s.scene.CameraFrames(c)) * nm, nullptr);
  }
  for (const synthetic::Projection& p : proj) {
    by_camera[p.camera][static_cast<std::size_t>(p.frame) * nm + p.landmark] = &p;
  }
  std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + 12345);
  std::normal_distribution<double> noise(0.0, sigma_px);
  FrameDetections det(nf, std::vector<std::vector<vision::TagDetection>>(nc));
  // Each camera's own frames [camera][frame]; noise drawn frame-major, then camera, then tag.
  std::vector<std::vector<std::vector<vision::TagDetection>>> own(nc);
  int max_frames = 0;
  for (int c = 0; c < nc; ++c) {
    own[c].resize(s.scene.CameraFrames(c));
    max_frames = std::max(max_frames, s.scene.CameraFrames(c));
  }
  for (int f = 0; f < max_frames; ++f) {
    for (int c = 0; c < nc; ++c) {
      if (f >= s.scene.CameraFrames(c)) continue;
      for (std::size_t t = 0; t < model.tags.size(); ++t) {
        vision::TagDetection d;
        d.id = model.tags[t].id;
        bool ok = true;
        for (int k = 0; k < 4 && ok; ++k) {
          const synthetic::Projection& p =
              *by_camera[c][static_cast<std::size_t>(f) * nm + corner_marker[t][k]];
          ok = p.visible;
          d.corners[k] = Eigen::Vector2d(p.u + noise(rng), p.v + noise(rng));
        }
        if (ok) own[c][f].push_back(d);
      }
    }
  }
  // The faults' tag displacements (noise_px, outliers) move a tag's image as synth renders it.
  for (const synthetic::TagDisplacement& d : s.scene.displacements) {
    if (d.frame >= static_cast<int>(own[d.camera].size())) continue;
    for (vision::TagDetection& t : own[d.camera][d.frame]) {
      if (t.id != model.tags[d.tag].id) continue;
      for (auto& p : t.corners) p += d.offset_px;
    }
  }
  for (int c = 0; c < nc; ++c) {
    const int frames = s.scene.CameraFrames(c);
    const double rate = camera_fps.empty() ? s.scene.fps : camera_fps[c];
    if (rate == s.scene.fps) {
      for (int f = 0; f < nf && f < frames; ++f) det[f][c] = std::move(own[c][f]);
    } else {
      std::vector<double> times(frames);
      for (int k = 0; k < frames; ++k) times[k] = k / rate;
      auto resampled = ResampleDetections(own[c], times, s.scene.fps, nf, 0.0);
      for (int f = 0; f < nf; ++f) det[f][c] = std::move(resampled[f]);
    }
  }
  s.result = TriangulateDetections(s.claimed, s.map, det, s.scene.fps);
  s.detections = std::move(det);
  return s;
}

}  // namespace kt::reconstruct::diagtest
