// The per-camera detection-noise model of the decision stage (CameraDiagnosis::noise_*) and its
// `camera_noise` verdict, against scenes whose detection noise is known.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "diagnose_scene.h"
#include "kinetrace/reconstruct/diagnose.h"

namespace kt::reconstruct {
namespace {

using diagtest::DiagScene;
using diagtest::MakeDiagScene;

Diagnosis DiagnoseResult(const DiagScene& s, const ReconstructionResult& r) {
  DiagnoseOptions o;
  o.threads = 1;
  return Diagnose(s.claimed, r.landmarks, r.observations, s.map.tag_size_m, o);
}

Diagnosis DiagnoseScene(const DiagScene& s) { return DiagnoseResult(s, s.result); }

double MeanSide(const vision::TagDetection& d) {
  double s = 0.0;
  for (int k = 0; k < 4; ++k) s += (d.corners[k] - d.corners[(k + 1) % 4]).norm();
  return s / 4.0;
}

// White detector noise of 0.1 px per corner coordinate on a walking subject: every camera's
// noise is that σ (the motion leaves nothing in the high-pass), alike, and no camera is named.
TEST(DiagnoseCameraNoise, CleanSceneGivesTheDetectorsNoise) {
  const Diagnosis d = DiagnoseScene(MakeDiagScene(91));
  EXPECT_FALSE(d.systematic) << d.findings.front();
  for (const CameraDiagnosis& c : d.cameras) {
    EXPECT_NEAR(c.noise_sigma_px, 0.1, 0.01) << c.name;
    EXPECT_GT(c.noise_ratio, 0.85) << c.name;
    EXPECT_LT(c.noise_ratio, 1.18) << c.name;
    EXPECT_GT(c.noise_ratio_se, 0.0) << c.name;
    EXPECT_NE(c.kind, ErrorKind::kCameraNoise) << c.name;
    ASSERT_FALSE(c.noise_cells.empty()) << c.name;
    long n = 0;
    for (const NoiseCell& cell : c.noise_cells) {
      n += cell.observations;
      EXPECT_GT(cell.observations, 0);
      if (!cell.pooled && std::isfinite(cell.tag_px_max)) {
        EXPECT_NEAR(cell.tag_px_max / cell.tag_px_min, std::sqrt(2.0), 1e-9);
      }
      if (cell.observations >= 200) {
        EXPECT_NEAR(cell.sigma_px, 0.1, 0.02) << c.name;
      }
    }
    EXPECT_GT(n, 1000) << c.name;
    // White noise: the residuals keep nothing from frame to frame.
    EXPECT_LT(std::abs(c.noise_lag1), 0.15) << c.name;
  }
}

// A camera whose every tag jitters by 0.5 px per frame (synth's noise_px fault) besides the
// 0.1 px of every corner: named, with its noise.
TEST(DiagnoseCameraNoise, ANoisyCameraIsNamedWithItsNoise) {
  const Diagnosis d = DiagnoseScene(MakeDiagScene(92, {"camera=1,noise_px=0.5"}));
  ASSERT_TRUE(d.systematic) << d.cameras[1].reasons.front() << " | " << d.cameras[1].reasons.back();
  EXPECT_NE(std::find(d.kinds.begin(), d.kinds.end(), ErrorKind::kCameraNoise), d.kinds.end());
  const CameraDiagnosis& noisy = d.cameras[1];
  EXPECT_EQ(noisy.kind, ErrorKind::kCameraNoise);
  EXPECT_NEAR(noisy.magnitude, std::hypot(0.5, 0.1), 0.05);
  EXPECT_NEAR(noisy.noise_ratio, std::hypot(0.5, 0.1) / 0.1, 0.8);
  for (int c : {0, 2, 3}) {
    EXPECT_NE(d.cameras[c].kind, ErrorKind::kCameraNoise) << c;
    EXPECT_NEAR(d.cameras[c].noise_sigma_px, 0.1, 0.015) << c;
  }
}

// Two noisy cameras of four: each is compared with the median other camera, so neither hides
// the other.
TEST(DiagnoseCameraNoise, TwoNoisyCamerasAreBothNamed) {
  const Diagnosis d =
      DiagnoseScene(MakeDiagScene(93, {"camera=0,noise_px=0.4", "camera=2,noise_px=0.4"}));
  for (int c = 0; c < 4; ++c) {
    EXPECT_EQ(d.cameras[c].kind == ErrorKind::kCameraNoise, c == 0 || c == 2)
        << c << " ratio " << d.cameras[c].noise_ratio;
  }
}

// Half the rig at 30 Hz, resampled onto the 60 Hz frames (interpolated detections scatter less
// from frame to frame): no camera is named, neither the smooth ones nor those compared with
// them.
TEST(DiagnoseCameraNoise, ResampledCamerasAreNotFaults) {
  const Diagnosis d = DiagnoseScene(MakeDiagScene(96, {}, 1.0, 2.0, 0.1, {60.0, 30.0, 60.0, 30.0}));
  for (const CameraDiagnosis& c : d.cameras) {
    EXPECT_NE(c.kind, ErrorKind::kCameraNoise) << c.name << " ratio " << c.noise_ratio;
    EXPECT_LT(c.noise_ratio, 1.6) << c.name;
  }
}

// Gross errors are not noise: a camera with 5 % of its tags 4–12 px off (synth's outliers
// fault) keeps the detector's noise, and its verdict is its outliers.
TEST(DiagnoseCameraNoise, OutliersAreNoNoise) {
  const Diagnosis d = DiagnoseScene(MakeDiagScene(98, {"camera=1,outliers=0.05"}));
  ASSERT_TRUE(d.systematic);
  EXPECT_EQ(d.cameras[1].kind, ErrorKind::kOutliers);
  for (const CameraDiagnosis& c : d.cameras) {
    EXPECT_NEAR(c.noise_sigma_px, 0.1, 0.015) << c.name;
    EXPECT_LT(c.noise_ratio, 1.25) << c.name;
  }
}

// Three cameras, one noisy: named against either of the other two.
TEST(DiagnoseCameraNoise, ThreeCamerasOneNoisy) {
  DiagScene s = MakeDiagScene(99, {"camera=0,noise_px=0.5"});
  std::vector<ObservationRecord> obs;
  for (const ObservationRecord& o : s.result.observations) {
    if (o.camera != 3) obs.push_back(o);
  }
  const Rig three({s.claimed.camera(0), s.claimed.camera(1), s.claimed.camera(2)});
  const ReconstructionResult r = TriangulateObservations(
      three, obs, s.scene.num_frames, s.result.landmarks.marker_names(), s.scene.fps);
  DiagnoseOptions o;
  o.threads = 1;
  const Diagnosis d = Diagnose(three, r.landmarks, r.observations, s.map.tag_size_m, o);
  ASSERT_EQ(d.cameras.size(), 3u);
  EXPECT_EQ(d.cameras[0].kind, ErrorKind::kCameraNoise) << d.cameras[0].reasons.front();
  for (int c : {1, 2}) EXPECT_NE(d.cameras[c].kind, ErrorKind::kCameraNoise) << c;
}

// Two of four cameras exposing half a frame late, re-timed onto the reference frames as a
// session with timestamps is (their detections interpolated at every frame): the cameras
// compared with them scatter more from one frame to the next, not at two frames' spacing, and
// none is named.
TEST(DiagnoseCameraNoise, ReTimedCamerasAreNotFaults) {
  const double half_frame_ms = 1e3 / 120.0;
  DiagScene s = MakeDiagScene(97, {"camera=1,time_offset_ms=" + std::to_string(half_frame_ms),
                                   "camera=3,time_offset_ms=" + std::to_string(half_frame_ms)});
  FrameDetections det = s.detections;
  for (int c : {1, 3}) RetimeDetections(&det, c, 1e-3 * half_frame_ms, s.scene.fps);
  const ReconstructionResult r = TriangulateDetections(s.claimed, s.map, det, s.scene.fps);
  const Diagnosis d = DiagnoseResult(s, r);
  for (const CameraDiagnosis& c : d.cameras) {
    EXPECT_NE(c.kind, ErrorKind::kCameraNoise) << c.name << " ratio " << c.noise_ratio;
    EXPECT_LT(c.noise_ratio, 1.6) << c.name;
  }
  // Frame to frame, the re-timed cameras' detections are smoother by far.
  EXPECT_LT(d.cameras[1].noise_sigma_px, 0.6 * d.cameras[0].noise_sigma_px);
  EXPECT_LT(d.cameras[3].noise_sigma_px, 0.6 * d.cameras[2].noise_sigma_px);
}

// A calibration error is in the triangulation residuals, not in a camera's own pixel tracks:
// the rotated camera's noise is the others', and its verdict is its pose.
TEST(DiagnoseCameraNoise, ACalibrationErrorIsNoNoise) {
  const Diagnosis d = DiagnoseScene(MakeDiagScene(94, {"camera=2,rotate_deg=0.3"}));
  ASSERT_TRUE(d.systematic);
  // (a pan/tilt reads as camera_bias: see diagnose.h)
  EXPECT_TRUE(d.cameras[2].kind == ErrorKind::kCameraPose ||
              d.cameras[2].kind == ErrorKind::kCameraBias);
  for (const CameraDiagnosis& c : d.cameras) {
    EXPECT_NEAR(c.noise_sigma_px, 0.1, 0.01) << c.name;
    EXPECT_LT(c.noise_ratio, 1.2) << c.name;
  }
}

// Noise that grows as a tag's image shrinks, the same law in every camera: a camera that sees
// the tags smaller is noisier overall, but not at the same tag size, and is not named. With the
// cells pooled (one per camera) the same scene compares unlike with unlike.
TEST(DiagnoseCameraNoise, NoiseOfSmallTagsIsComparedAtTheSameSize) {
  DiagScene s = MakeDiagScene(95, {}, 1.0, 2.0, 0.0);
  std::mt19937_64 rng(95);
  std::normal_distribution<double> unit(0.0, 1.0);
  // Camera 3 sees every tag at 0.5 × its size: its image scaled about the principal point.
  Camera far = s.claimed.camera(3);
  FrameDetections det = s.detections;
  for (auto& frame : det) {
    for (std::size_t c = 0; c < frame.size(); ++c) {
      for (vision::TagDetection& t : frame[c]) {
        if (c == 3) {
          const Eigen::Vector2d pp(far.cx(), far.cy());
          for (auto& p : t.corners) p = pp + 0.5 * (p - pp);
        }
        const double sigma = 0.1 * std::pow(20.0 / MeanSide(t), 2);
        for (auto& p : t.corners) p += sigma * Eigen::Vector2d(unit(rng), unit(rng));
      }
    }
  }
  // The same image as a camera of half the focal length (distortion acts before the focal
  // length, so the scaling about the principal point is exact).
  Rig rig = s.claimed;
  Camera scaled = far;
  scaled.set_intrinsics(0.5 * far.fx(), 0.5 * far.fy(), far.cx(), far.cy(), far.skew());
  rig.set_camera(3, scaled);
  s.claimed = rig;
  const ReconstructionResult r = TriangulateDetections(s.claimed, s.map, det, s.scene.fps);
  const Diagnosis d = DiagnoseResult(s, r);
  const CameraDiagnosis& c3 = d.cameras[3];
  std::vector<double> others;
  for (int c = 0; c < 3; ++c) others.push_back(d.cameras[c].noise_sigma_px);
  std::sort(others.begin(), others.end());
  EXPECT_GT(c3.noise_sigma_px, 2.0 * others[1]);                  // noisier overall …
  EXPECT_NE(c3.kind, ErrorKind::kCameraNoise) << c3.noise_ratio;  // … not at the same size
  EXPECT_LT(c3.noise_ratio, 1.5);
  // Pooled, one cell per camera: unlike sizes compared, and named.
  DiagnoseOptions pooled;
  pooled.threads = 1;
  pooled.min_noise_cell_observations = 1 << 30;
  const Diagnosis p = Diagnose(s.claimed, r.landmarks, r.observations, s.map.tag_size_m, pooled);
  EXPECT_GT(p.cameras[3].noise_ratio, 2.0);
  EXPECT_EQ(p.cameras[3].noise_cells.size(), 1u);
}

}  // namespace
}  // namespace kt::reconstruct
