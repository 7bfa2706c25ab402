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

}  // namespace
}  // namespace kt::reconstruct
