// Detection on rendered footage → triangulation, scored against the synthetic truth.
#include <gtest/gtest.h>

#include <cmath>

#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/session.h"
#include "kinetrace/reconstruct/reconstruction.h"
#include "kinetrace/skeleton/builtin_model.h"
#include "kinetrace/synthetic/session_writer.h"
#include "test_support.h"

namespace kt::reconstruct {
namespace {

TEST(ReconstructSession, RenderedFootageGivesMillimetreLandmarks) {
  kt::testing::TempDir dir;
  synthetic::SynthOptions o;
  o.scene.seconds = 0.2;
  o.scene.rig.cameras = 3;
  o.render_calibration = false;
  o.threads = 2;
  const skeleton::Model model = skeleton::BuiltinLowerBodyModel({1.75, 0.08, 0});
  synthetic::WriteSyntheticSession(model, o, dir.path().string());
  const Session session = ReadSessionToml(dir.file("session.toml"));
  EXPECT_FALSE(session.reconstruct_bent_tags);  // flat tags
  const Rig rig = ReadCalibrationToml(dir.file("calibration_true.toml"));
  ReconstructOptions ro;
  ro.threads = 2;
  const ReconstructionResult r = ReconstructSession(session, rig, ro);
  ASSERT_EQ(r.landmarks.num_frames(), 12u);
  // Truth at the frame times.
  const synthetic::Scene scene = synthetic::GenerateScene(model, o.scene);
  std::vector<double> times;
  for (int f = 0; f < scene.num_frames; ++f) times.push_back(scene.FrameTime(f));
  const auto truth = synthetic::EvaluateLandmarks(scene.model, scene.motion, times);
  double ss = 0.0;
  long n = 0;
  for (std::size_t m = 0; m < r.landmarks.num_markers(); ++m) {
    const int tm = scene.model.FindMarker(r.landmarks.marker_names()[m]);
    ASSERT_GE(tm, 0);
    for (std::size_t f = 0; f < r.landmarks.num_frames(); ++f) {
      if (!r.landmarks.valid(f, m)) continue;
      const double e2 =
          (r.landmarks.position(f, m) - truth.position.block<1, 3>(f, 3 * tm).transpose())
              .squaredNorm();
      if (std::getenv("KT_DEBUG") && e2 > 1e-6) {
        std::printf("%s f%zu err %.2f mm cams %llx\n", r.landmarks.marker_names()[m].c_str(), f,
                    1e3 * std::sqrt(e2), (unsigned long long)r.landmarks.camera_mask(f, m));
      }
      ss += e2;
      ++n;
    }
  }
  ASSERT_GT(n, 0);
  const double rms_mm = 1e3 * std::sqrt(ss / n);
  std::printf(
      "rendered → detected → triangulated: %ld landmark samples (%.0f %%), RMS %.3f mm, "
      "median reprojection RMS %.3f px, detect %.2f s\n",
      n, 100.0 * r.summary.valid_fraction, rms_mm, r.summary.median_rms_px,
      r.summary.seconds_detect);
  EXPECT_GT(r.summary.valid_fraction, 0.2);
  // Measured 1.5 mm: dominated by 2-camera points on small oblique tags, whose corner errors
  // along the epipolar line do not show in the residuals (the reconstruction issue's detector
  // work — full-resolution refinement in undistorted coordinates — targets this).
  EXPECT_LT(rms_mm, 2.0);
  EXPECT_LT(r.summary.median_rms_px, 0.3);
}

// Tracked detection (TagTracker per camera): independent of the thread count, and close to the
// plain decimation-1 result.
TEST(ReconstructSession, TrackedDetectionIsThreadIndependent) {
  kt::testing::TempDir dir;
  synthetic::SynthOptions o;
  o.scene.seconds = 0.25;
  o.scene.rig.cameras = 3;
  o.render_calibration = false;
  o.textured_background = true;
  o.threads = 2;
  const skeleton::Model model = skeleton::BuiltinLowerBodyModel({1.75, 0.08, 0});
  synthetic::WriteSyntheticSession(model, o, dir.path().string());
  const Session session = ReadSessionToml(dir.file("session.toml"));
  const Rig rig = ReadCalibrationToml(dir.file("calibration_true.toml"));
  ReconstructOptions plain;
  plain.track_tags = false;  // full-frame detection of every frame
  plain.threads = 2;
  const ReconstructionResult p = ReconstructSession(session, rig, plain);
  ReconstructOptions tracked = plain;
  tracked.track_tags = true;
  tracked.threads = 1;
  const ReconstructionResult t1 = ReconstructSession(session, rig, tracked);
  tracked.threads = 3;
  const ReconstructionResult t3 = ReconstructSession(session, rig, tracked);
  ASSERT_EQ(t1.observations.size(), t3.observations.size());
  for (std::size_t i = 0; i < t1.observations.size(); ++i) {
    EXPECT_EQ(t1.observations[i].frame, t3.observations[i].frame);
    EXPECT_EQ(t1.observations[i].landmark, t3.observations[i].landmark);
    EXPECT_EQ(t1.observations[i].camera, t3.observations[i].camera);
    EXPECT_EQ(t1.observations[i].pixel, t3.observations[i].pixel);
  }
  EXPECT_EQ(t1.summary.detections_per_camera, t3.summary.detections_per_camera);
  long np = 0, nt = 0;
  for (int c = 0; c < 3; ++c) {
    np += p.summary.detections_per_camera[c];
    nt += t1.summary.detections_per_camera[c];
  }
  std::printf(
      "  plain: %ld detections, valid %.0f %%, detect %.2f s; tracked: %ld, valid %.0f %%, "
      "detect %.2f s (1 thread)\n",
      np, 100 * p.summary.valid_fraction, p.summary.seconds_detect, nt,
      100 * t1.summary.valid_fraction, t1.summary.seconds_detect);
  EXPECT_GT(nt, 0);
  EXPECT_LE(nt, np + np / 10);
  EXPECT_GE(nt, np * 9 / 10);  // measured 295 of 304
  EXPECT_GT(t1.summary.valid_fraction, 0.8 * p.summary.valid_fraction);
  EXPECT_LT(t1.summary.median_rms_px, 0.5);
}

long Detections(const ReconstructionResult& r) {
  long n = 0;
  for (long d : r.summary.detections_per_camera) n += d;
  return n;
}

// Tags bent round the segments: the synthetic session says bent_tags, and fit_tag_bend reaches
// the whole-pattern fits of the tracker and of the plain detection (with each camera's
// intrinsics): flat fits reject bent tags that bent fits keep (measured on 80 mm tags round
// 15 cm: 73 → 83 detections tracked, 84 → 91 plain). Thread-independent.
TEST(ReconstructSession, FitTagBendKeepsBentTags) {
  kt::testing::TempDir dir;
  synthetic::SynthOptions o;
  o.scene.seconds = 0.2;
  o.scene.rig.cameras = 3;
  o.scene.tag_bend_radius_m = 0.15;
  o.render_calibration = false;
  o.threads = 2;
  const skeleton::Model model = skeleton::BuiltinLowerBodyModel({1.75, 0.08, 0});
  synthetic::WriteSyntheticSession(model, o, dir.path().string());
  const Session session = ReadSessionToml(dir.file("session.toml"));
  EXPECT_TRUE(session.reconstruct_bent_tags);
  const Rig rig = ReadCalibrationToml(dir.file("calibration_true.toml"));
  for (const bool track : {true, false}) {
    ReconstructOptions flat;
    flat.track_tags = track;
    flat.threads = 2;
    const ReconstructionResult f = ReconstructSession(session, rig, flat);
    ReconstructOptions bent = flat;
    bent.fit_tag_bend = session.reconstruct_bent_tags;
    const ReconstructionResult b2 = ReconstructSession(session, rig, bent);
    bent.threads = 1;
    const ReconstructionResult b1 = ReconstructSession(session, rig, bent);
    std::printf(
        "  %s: flat fits %ld detections, valid %.0f %%, median RMS %.3f px, detect %.2f s; "
        "bent fits %ld, valid %.0f %%, median RMS %.3f px, detect %.2f s\n",
        track ? "tracked" : "plain", Detections(f), 100 * f.summary.valid_fraction,
        f.summary.median_rms_px, f.summary.seconds_detect, Detections(b2),
        100 * b2.summary.valid_fraction, b2.summary.median_rms_px, b2.summary.seconds_detect);
    EXPECT_GT(Detections(b2), Detections(f));
    ASSERT_EQ(b1.observations.size(), b2.observations.size());
    for (std::size_t i = 0; i < b1.observations.size(); ++i) {
      EXPECT_EQ(b1.observations[i].pixel, b2.observations[i].pixel);
    }
  }
}

}  // namespace
}  // namespace kt::reconstruct
