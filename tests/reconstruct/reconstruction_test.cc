#include "kinetrace/reconstruct/reconstruction.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <tuple>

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

// Tags bent round their limbs (15 cm): their corners recede from the centre's tangent plane, so
// the diagonals of the corners' images cross at the image of a point behind the centre, the same
// point in every camera. Exact detections of the bent corners with the centre offset a bent fit
// reports (TagDetection::centre_offset_px) give exact centre landmarks; without it every camera
// agrees on a point millimetres behind the centre.
TEST(Reconstruction, ABentTagsCentreOffsetGivesItsCentre) {
  synthetic::SceneOptions o;
  o.seconds = 0.25;
  o.tag_bend_radius_m = 0.15;
  const synthetic::Scene scene = synthetic::GenerateScene(skeleton::BuiltinLowerBodyModel(), o);
  MarkerMap map;
  map.tag_size_m = scene.model.tags.front().size_m;
  for (const auto& t : scene.model.tags)
    map.tags.push_back({t.id, scene.model.segments[t.segment].name});
  const std::vector<std::string> names = map.LandmarkNames();
  const int nc = static_cast<int>(scene.true_rig.size());
  // Projections by frame, camera and scene marker.
  std::map<std::tuple<int, int, int>, synthetic::Projection> proj;
  for (const synthetic::Projection& p : synthetic::ComputeProjections(scene))
    proj[{p.frame, p.camera, p.landmark}] = p;
  FrameDetections with(scene.num_frames, std::vector<std::vector<vision::TagDetection>>(nc));
  FrameDetections without = with;
  for (int fr = 0; fr < scene.num_frames; ++fr) {
    for (int c = 0; c < nc; ++c) {
      const Camera& cam = scene.true_rig.camera(c);
      for (std::size_t t = 0; t < map.tags.size(); ++t) {
        vision::TagDetection d;
        d.id = map.tags[t].id;
        bool ok = true;
        Eigen::Vector2d centre = Eigen::Vector2d::Zero();
        Eigen::Vector2d n[4] = {Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero(),
                                Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
        for (int k = 0; k < 5 && ok; ++k) {
          const int m = scene.model.FindMarker(names[5 * t + k]);
          const auto it = proj.find({fr, c, m});
          ok = m >= 0 && it != proj.end() && it->second.visible;
          if (!ok) break;
          const Eigen::Vector2d px(it->second.u, it->second.v);
          if (k == 0) {
            centre = px;
          } else {
            d.corners[k - 1] = px;
            n[k - 1] = *cam.Undistort(px);
          }
        }
        if (!ok) continue;
        without[fr][c].push_back(d);
        // The crossing of the diagonals as the reconstruction takes it (undistorted).
        const Eigen::Vector2d d1 = n[2] - n[0], d2 = n[3] - n[1], r = n[1] - n[0];
        const double a = (r.x() * d2.y() - r.y() * d2.x()) / (d1.x() * d2.y() - d1.y() * d2.x());
        d.centre_offset_px = centre - cam.DistortToPixel(n[0] + a * d1);
        with[fr][c].push_back(d);
      }
    }
  }
  std::vector<double> times;
  for (int k = 0; k < scene.num_frames; ++k) times.push_back(scene.FrameTime(k));
  const synthetic::LandmarkTruth truth =
      synthetic::EvaluateLandmarks(scene.model, scene.motion, times);
  // The worst centre-landmark error (m) and the median centre residual (px).
  const auto centres = [&](const ReconstructionResult& r, double* median_px) {
    double worst = 0.0;
    std::vector<double> residuals;
    for (std::size_t m = 0; m < r.landmarks.num_markers(); ++m) {
      if (r.landmarks.marker_names()[m].back() != 'c') continue;
      const int tm = scene.model.FindMarker(r.landmarks.marker_names()[m]);
      for (std::size_t k = 0; k < r.landmarks.num_frames(); ++k) {
        if (!r.landmarks.valid(k, m)) continue;
        const Eigen::Vector3d x = truth.position.block<1, 3>(k, 3 * tm).transpose();
        worst = std::max(worst, (r.landmarks.position(k, m) - x).norm());
      }
    }
    for (const ObservationRecord& o : r.observations) {
      if (o.residual.allFinite() && r.landmarks.marker_names()[o.landmark].back() == 'c')
        residuals.push_back(o.residual.norm());
    }
    std::nth_element(residuals.begin(), residuals.begin() + residuals.size() / 2, residuals.end());
    *median_px = residuals.empty() ? 0.0 : residuals[residuals.size() / 2];
    return worst;
  };
  const ReconstructionResult rw = TriangulateDetections(scene.true_rig, map, with, scene.fps);
  const ReconstructionResult ro = TriangulateDetections(scene.true_rig, map, without, scene.fps);
  double median_with = 0.0, median_without = 0.0;
  const double worst_with = centres(rw, &median_with);
  const double worst_without = centres(ro, &median_without);
  std::printf(
      "  centres: with the offset worst %.2e m, median residual %.2e px; without %.2f mm, "
      "%.3f px\n",
      worst_with, median_with, 1e3 * worst_without, median_without);
  EXPECT_LT(worst_with, 1e-6);
  EXPECT_LT(median_with, 1e-4);
  EXPECT_GT(worst_without, 1e-3);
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
