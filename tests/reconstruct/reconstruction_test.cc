#include "kinetrace/reconstruct/reconstruction.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "kinetrace/core/error.h"
#include "kinetrace/skeleton/builtin_model.h"
#include "kinetrace/synthetic/scene.h"
#include "kinetrace/synthetic/tag_texture.h"
#include "test_support.h"

namespace kt::reconstruct {
namespace {

struct Fixture {
  synthetic::Scene scene;
  MarkerMap map;
  FrameDetections detections;
};

// Perfect detections from the scene's truth (tags front-facing, corners inside the image), with
// Gaussian pixel noise σ.
Fixture Make(double sigma, std::uint64_t seed = 1) {
  synthetic::SceneOptions o;
  o.seconds = 0.5;
  Fixture f;
  f.scene = synthetic::GenerateScene(skeleton::BuiltinLowerBodyModel(), o);
  f.map.tag_size_m = f.scene.model.tags.front().size_m;
  for (const auto& t : f.scene.model.tags)
    f.map.tags.push_back({t.id, f.scene.model.segments[t.segment].name});
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, sigma);
  const int nc = static_cast<int>(f.scene.true_rig.size());
  f.detections.resize(f.scene.num_frames, std::vector<std::vector<vision::TagDetection>>(nc));
  for (int fr = 0; fr < f.scene.num_frames; ++fr) {
    for (int c = 0; c < nc; ++c) {
      const Camera& cam = f.scene.true_rig.camera(c);
      for (const synthetic::TagView& v : synthetic::TagViews(f.scene, c, fr)) {
        if (!v.front_facing || v.occluded) continue;
        const auto w = synthetic::TagCornersWorld(v.size_m, v.pose.rotation, v.pose.translation);
        vision::TagDetection d;
        d.id = v.id;
        bool ok = true;
        for (int k = 0; k < 4; ++k) {
          const auto px = cam.Project(w[k]);
          if (!px || px->x() < 0 || px->y() < 0 || px->x() > cam.width() - 1 ||
              px->y() > cam.height() - 1) {
            ok = false;
            break;
          }
          d.corners[k] = *px + Eigen::Vector2d(n(rng), n(rng));
        }
        if (ok) f.detections[fr][c].push_back(d);
      }
    }
  }
  return f;
}

TEST(Reconstruction, TriangulatesLabelledLandmarksToTruth) {
  const Fixture f = Make(0.0);
  const ReconstructionResult r =
      TriangulateDetections(f.scene.true_rig, f.map, f.detections, f.scene.fps);
  ASSERT_EQ(r.landmarks.num_frames(), static_cast<std::size_t>(f.scene.num_frames));
  EXPECT_EQ(r.landmarks.marker_names(), f.map.LandmarkNames());
  std::vector<double> times;
  for (int k = 0; k < f.scene.num_frames; ++k) times.push_back(f.scene.FrameTime(k));
  const synthetic::LandmarkTruth truth =
      synthetic::EvaluateLandmarks(f.scene.model, f.scene.motion, times);
  double worst = 0.0;
  long valid = 0;
  for (std::size_t m = 0; m < r.landmarks.num_markers(); ++m) {
    const int tm = f.scene.model.FindMarker(r.landmarks.marker_names()[m]);
    ASSERT_GE(tm, 0);
    for (std::size_t k = 0; k < r.landmarks.num_frames(); ++k) {
      if (!r.landmarks.valid(k, m)) continue;
      ++valid;
      const Eigen::Vector3d t = truth.position.block<1, 3>(k, 3 * tm).transpose();
      worst = std::max(worst, (r.landmarks.position(k, m) - t).norm());
      EXPECT_NE(r.landmarks.camera_mask(k, m), 0u);
    }
  }
  EXPECT_GT(valid, static_cast<long>(0.5 * r.landmarks.num_frames() * r.landmarks.num_markers()));
  EXPECT_LT(worst, 1e-8);  // exact detections → exact points (centre from the diagonals too)
  EXPECT_LT(r.summary.median_rms_px, 1e-6);
}

TEST(Reconstruction, NoiseShowsInResidualsAndTheTableRoundTrips) {
  const Fixture f = Make(0.5);
  const ReconstructionResult r =
      TriangulateDetections(f.scene.true_rig, f.map, f.detections, f.scene.fps);
  // Median per-point RMS residual ≈ σ·sqrt((2n − 3)/(2n)) for n ≈ 2–4 cameras.
  EXPECT_GT(r.summary.median_rms_px, 0.2);
  EXPECT_LT(r.summary.median_rms_px, 0.6);
  kt::testing::TempDir dir;
  const std::string path = dir.file("obs.csv");
  WriteObservationTable(path, r, f.scene.true_rig);
  const auto back = ReadObservationTable(path, r.landmarks.marker_names(), f.scene.true_rig);
  ASSERT_EQ(back.size(), r.observations.size());
  for (std::size_t i = 0; i < back.size(); i += 97) {
    EXPECT_EQ(back[i].frame, r.observations[i].frame);
    EXPECT_EQ(back[i].landmark, r.observations[i].landmark);
    EXPECT_EQ(back[i].camera, r.observations[i].camera);
    EXPECT_NEAR(back[i].pixel.x(), r.observations[i].pixel.x(), 1e-6);
    EXPECT_EQ(back[i].used, r.observations[i].used);
  }
  EXPECT_THROW(ReadObservationTable(path, {"nope"}, f.scene.true_rig), kt::Error);
}

}  // namespace
}  // namespace kt::reconstruct
