#include "kinetrace/reconstruct/diagnose.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <numbers>
#include <random>
#include <thread>

#include "diagnose_scene.h"
#include "kinetrace/core/error.h"
#include "kinetrace/synthetic/faults.h"
#include "kinetrace/synthetic/motion.h"
#include "test_support.h"

namespace kt::reconstruct {
namespace {

using diagtest::DiagScene;
using diagtest::MakeDiagScene;

Diagnosis DiagnoseScene(const DiagScene& s, int threads = 1) {
  DiagnoseOptions o;
  o.threads = threads;
  return Diagnose(s.claimed, s.result.landmarks, s.result.observations, s.map.tag_size_m, o);
}

// Systematic cameras of a diagnosis.
std::vector<int> Flagged(const Diagnosis& d) {
  std::vector<int> out;
  for (std::size_t c = 0; c < d.cameras.size(); ++c) {
    if (d.cameras[c].systematic) out.push_back(static_cast<int>(c));
  }
  return out;
}

// RMS 3-D error of the landmarks against the truth (valid samples).
double LandmarkRmsError(const DiagScene& s, const MarkerTrajectories& lm) {
  std::vector<double> times;
  for (int k = 0; k < s.scene.num_frames; ++k) times.push_back(s.scene.FrameTime(k));
  const synthetic::LandmarkTruth truth =
      synthetic::EvaluateLandmarks(s.scene.model, s.scene.motion, times);
  double ss = 0.0;
  long n = 0;
  for (std::size_t m = 0; m < lm.num_markers(); ++m) {
    const int tm = s.scene.model.FindMarker(lm.marker_names()[m]);
    for (std::size_t k = 0; k < lm.num_frames(); ++k) {
      if (!lm.valid(k, m)) continue;
      ss += (lm.position(k, m) - truth.position.block<1, 3>(k, 3 * tm).transpose()).squaredNorm();
      ++n;
    }
  }
  return std::sqrt(ss / n);
}

// Seeded scenes per reliability case: 40, in sanitizer builds 4 (a scene there takes ~5 s, 40
// would take > 3 min per case; the same per-run assertions and allowed-miss rate over fewer
// scenes). KT_DIAGNOSE_SEEDS overrides both.
int Seeds() {
#ifdef KT_SANITIZER_BUILD
  constexpr int kDefaultSeeds = 4;
#else
  constexpr int kDefaultSeeds = 40;
#endif
  const char* e = std::getenv("KT_DIAGNOSE_SEEDS");
  return e ? std::max(1, std::atoi(e)) : kDefaultSeeds;
}

struct CaseResult {
  int runs = 0;
  int overall_systematic = 0;
  int attributed = 0;  // exactly the expected camera flagged, with the expected kind
  // Runs where the run or a camera had too few observations to test (a realistic scene has
  // plenty: none expected).
  int insufficient = 0;
  double seconds_diagnose = 0.0;
  // Smallest share of the expected camera's residuals its joint corrections explain (px).
  double min_explained_px = std::numeric_limits<double>::infinity();
  std::vector<std::string> failures;
};

// The kind the decision stage should report for the one fault of `faults`.
ErrorKind InjectedKind(const std::vector<std::string>& faults) {
  EXPECT_EQ(faults.size(), 1u);
  const std::optional<ErrorKind> kind = synthetic::ParseFault(faults.at(0)).ExpectedKind();
  EXPECT_TRUE(kind.has_value()) << faults.at(0);
  return kind.value_or(ErrorKind::kNone);
}

// Runs `seeds` scenes (2 worker threads over seeds, Diagnose single-threaded) with the fault
// and checks the verdicts. expected_camera < 0: no camera must be flagged (and expected_kind,
// unless kNone, among the overall kinds). also_accepted: another kind that counts as found
// (kNone: none).
CaseResult RunCase(const std::vector<std::string>& faults, double scale, int expected_camera,
                   ErrorKind expected_kind, int seeds, std::uint64_t first_seed,
                   ErrorKind also_accepted = ErrorKind::kNone) {
  CaseResult r;
  r.runs = seeds;
  std::vector<int> systematic(seeds, 0), ok(seeds, 0), insufficient(seeds, 0);
  std::vector<double> secs(seeds, 0.0), explained(seeds, std::numeric_limits<double>::infinity());
  std::vector<std::string> why(seeds);
  std::atomic<int> next{0};
  auto work = [&]() {
    for (int i = next++; i < seeds; i = next++) {
      const DiagScene s = MakeDiagScene(first_seed + i, faults, scale);
      const Diagnosis d = DiagnoseScene(s);
      secs[i] = d.seconds;
      systematic[i] = d.systematic;
      insufficient[i] = d.insufficient;
      for (const CameraDiagnosis& c : d.cameras) insufficient[i] |= c.insufficient;
      const std::vector<int> flagged = Flagged(d);
      bool good;
      if (expected_camera >= 0) {
        explained[i] = d.cameras[expected_camera].explained_px;
        const ErrorKind kind = d.cameras[expected_camera].kind;
        good =
            flagged.size() == 1 && flagged[0] == expected_camera &&
            (kind == expected_kind || (also_accepted != ErrorKind::kNone && kind == also_accepted));
      } else {
        good = flagged.empty();
        if (expected_kind != ErrorKind::kNone) {
          good = good && std::find(d.kinds.begin(), d.kinds.end(), expected_kind) != d.kinds.end();
        }
      }
      ok[i] = good;
      if (!good || insufficient[i] || (expected_kind == ErrorKind::kNone && d.systematic)) {
        why[i] = "seed " + std::to_string(first_seed + i) + ":";
        for (const auto& f : d.findings) why[i] += " | " + f;
      }
    }
  };
  std::thread t(work);
  work();
  t.join();
  for (int i = 0; i < seeds; ++i) {
    r.overall_systematic += systematic[i];
    r.insufficient += insufficient[i];
    r.attributed += ok[i];
    r.seconds_diagnose += secs[i] / seeds;
    r.min_explained_px = std::min(r.min_explained_px, explained[i]);
    if (!why[i].empty() && r.failures.size() < 5) r.failures.push_back(why[i]);
  }
  return r;
}

void Report(const char* name, const CaseResult& r) {
  std::printf(
      "[%s] runs %d, attributed %d, overall systematic %d, insufficient %d, Diagnose %.1f ms/run, "
      "faulty camera's explained residual ≥ %.3f px\n",
      name, r.runs, r.attributed, r.overall_systematic, r.insufficient, 1e3 * r.seconds_diagnose,
      r.min_explained_px);
  for (const auto& f : r.failures) std::printf("  %s\n", f.c_str());
  // Realistic scenes have the evidence every test needs: a minimum too strict would turn clean
  // runs insufficient.
  EXPECT_EQ(r.insufficient, 0) << name;
  // A fault of practical size explains its camera's residuals with a margin over the floor that
  // gates the joint-estimate verdicts (measured ≥ 0.26 px over 10 seeds per case).
  if (std::isfinite(r.min_explained_px)) {
    EXPECT_GT(r.min_explained_px, 1.5 * DiagnoseOptions().explained_floor_px) << name;
  }
}

int AllowedMisses(int runs) { return runs / 100; }  // ≥ 99 % (≤ 1 % false alarms)

TEST(DiagnoseReliability, CleanScenesAreRandom) {
  const CaseResult r = RunCase({}, 1.0, -1, ErrorKind::kNone, Seeds(), 1000);
  Report("clean", r);
  EXPECT_LE(r.overall_systematic, AllowedMisses(r.runs));
}

// A pan of 0.2° moves the image like a 3.7 px offset (their difference, the rotation's
// second-order field, is far below the noise for this geometry): found as the camera's image
// shift, camera_pose or camera_bias (ambiguous).
TEST(DiagnoseReliability, PannedCameraIsFoundAsAShift) {
  const std::vector<std::string> fault = {"camera=2,rotate_deg=0.2"};
  const CaseResult r =
      RunCase(fault, 1.0, 2, InjectedKind(fault), Seeds(), 2000, ErrorKind::kCameraBias);
  Report("pan 0.2°", r);
  EXPECT_GE(r.attributed, r.runs - AllowedMisses(r.runs));
}

// Larger faults must not escape: a camera panned 0.4° (≈ 7 px) is outvoted by the
// triangulator, and its residuals and those of its partner cameras exceed the outlier bound of
// the claimed rig; the pre-corrected inlier test keeps it visible (without it: 0 of 20 found).
TEST(DiagnoseReliability, LargerPanIsFoundToo) {
  const std::vector<std::string> fault = {"camera=2,rotate_deg=0.4"};
  const CaseResult r =
      RunCase(fault, 1.0, 2, InjectedKind(fault), Seeds() / 2, 2700, ErrorKind::kCameraBias);
  Report("pan 0.4°", r);
  EXPECT_GE(r.attributed, r.runs - AllowedMisses(r.runs));
}

TEST(DiagnoseReliability, RolledCameraIsCameraPose) {
  const std::vector<std::string> fault = {"camera=2,rotate_deg=0.2,axis=z"};
  const CaseResult r = RunCase(fault, 1.0, 2, InjectedKind(fault), Seeds() / 2, 2500);
  Report("roll 0.2°", r);
  EXPECT_GE(r.attributed, r.runs - AllowedMisses(r.runs));
}

TEST(DiagnoseReliability, BiasedCameraIsCameraBias) {
  const std::vector<std::string> fault = {"camera=1,bias_px=1,0"};
  const CaseResult r = RunCase(fault, 1.0, 1, InjectedKind(fault), Seeds(), 3000);
  Report("bias 1 px", r);
  EXPECT_GE(r.attributed, r.runs - AllowedMisses(r.runs));
}

TEST(DiagnoseReliability, LateCameraIsTimeOffset) {
  const std::vector<std::string> fault = {"camera=3,time_offset_ms=8"};
  const CaseResult r = RunCase(fault, 1.0, 3, InjectedKind(fault), Seeds(), 4000);
  Report("time offset 8 ms", r);
  EXPECT_GE(r.attributed, r.runs - AllowedMisses(r.runs));
}

TEST(DiagnoseReliability, ScaledRigIsScale) {
  const CaseResult r = RunCase({}, 1.01, -1, ErrorKind::kScale, std::max(1, Seeds() / 4), 5000);
  Report("scale 1 %", r);
  EXPECT_GE(r.attributed, r.runs - AllowedMisses(r.runs));
}

TEST(Diagnose, CleanSceneNoiseLevelsMatchTruth) {
  const DiagScene s = MakeDiagScene(77);
  const Diagnosis d = DiagnoseScene(s);
  EXPECT_FALSE(d.systematic);
  EXPECT_NEAR(d.noise_px, 0.1, 0.01);  // σ of the corners
  // σ per coordinate in metres vs the actual error of each corner landmark against truth.
  std::vector<double> times;
  for (int k = 0; k < s.scene.num_frames; ++k) times.push_back(s.scene.FrameTime(k));
  const auto truth = synthetic::EvaluateLandmarks(s.scene.model, s.scene.motion, times);
  const MarkerTrajectories& lm = s.result.landmarks;
  std::vector<double> ratio;
  for (std::size_t m = 0; m < lm.num_markers(); ++m) {
    if (lm.marker_names()[m].back() == 'c') continue;  // centres: from the corners
    const int tm = s.scene.model.FindMarker(lm.marker_names()[m]);
    double ss = 0.0;
    long n = 0;
    for (std::size_t k = 0; k < lm.num_frames(); ++k) {
      if (!lm.valid(k, m)) continue;
      ss += (lm.position(k, m) - truth.position.block<1, 3>(k, 3 * tm).transpose()).squaredNorm();
      n += 3;
    }
    if (n < 150) continue;
    ratio.push_back(d.landmarks[m].noise_sigma_m / std::sqrt(ss / n));
  }
  ASSERT_GT(ratio.size(), 20u);
  std::sort(ratio.begin(), ratio.end());
  EXPECT_NEAR(ratio[ratio.size() / 2], 1.0, 0.15);
  // White residuals: lag-1 autocorrelation near 0 (median over landmarks), none systematic.
  std::vector<double> r1;
  for (const LandmarkDiagnosis& l : d.landmarks) {
    EXPECT_FALSE(l.systematic) << l.name;
    if (l.samples > 200) r1.push_back(std::abs(l.lag1_autocorr));
  }
  ASSERT_GT(r1.size(), 20u);
  std::sort(r1.begin(), r1.end());
  EXPECT_LT(r1[r1.size() / 2], 0.1);
  // Tag sides unbiased within noise.
  int known = 0;
  for (const DistanceDiagnosis& x : d.distances) {
    if (!std::isfinite(x.expected_m) || x.samples < 30) continue;
    ++known;
    EXPECT_LT(std::abs(x.bias_m), 4.0 * x.sd_m / std::sqrt(double(x.samples)) + 1e-5) << x.pair;
  }
  EXPECT_GT(known, 30);
}

TEST(Diagnose, EstimatesTheFaultMagnitudes) {
  {
    const Diagnosis d = DiagnoseScene(MakeDiagScene(11, {"camera=3,time_offset_ms=8"}));
    EXPECT_NEAR(d.cameras[3].time_offset_ms, 8.0, 0.5);
    EXPECT_NEAR(d.cameras[3].held_out_time_offset_ms, 8.0, 1.5);
  }
  {
    const Diagnosis d = DiagnoseScene(MakeDiagScene(12, {"camera=1,bias_px=1,0"}));
    // The true image is 1 px right of the claimed model: the correction is +1 px.
    EXPECT_NEAR(d.cameras[1].shift_px.x(), 1.0, 0.05);
    EXPECT_NEAR(d.cameras[1].shift_px.y(), 0.0, 0.2);
    EXPECT_GT(d.cameras[1].bias_px.x(), 0.5);  // held-out mean shows the bias
  }
  {
    const Diagnosis d = DiagnoseScene(MakeDiagScene(13, {"camera=2,rotate_deg=0.2"}));
    EXPECT_NEAR(d.cameras[2].equivalent_rotation_deg, 0.2, 0.02);
    EXPECT_LT(std::abs(d.cameras[2].roll_deg), 0.01);
  }
  {
    const Diagnosis d = DiagnoseScene(MakeDiagScene(14, {}, 1.01));
    EXPECT_NEAR(d.scale_bias, 0.01, 0.001);
  }
}

// Adds to every observation a slow error per (camera, landmark): a sinusoid of `amplitude_px`
// per axis with a period of 1.3–2.3 s and a random phase (what a tag that keeps its pixel phase
// while it moves slowly gives a precise detector), only to landmarks whose name starts with
// `prefix` (all when empty) and to `camera` (all when < 0), and re-triangulates.
ReconstructionResult WithSlowDetectorError(const DiagScene& s, double amplitude_px,
                                           const std::string& prefix, int camera,
                                           std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const auto& names = s.result.landmarks.marker_names();
  const int nc = static_cast<int>(s.claimed.size());
  std::vector<std::array<double, 4>> wave(names.size() * nc);  // period, phase x, phase y
  for (auto& w : wave)
    w = {1.3 + u(rng), 2.0 * std::numbers::pi * u(rng), 2.0 * std::numbers::pi * u(rng), 0.0};
  std::vector<ObservationRecord> obs = s.result.observations;
  for (ObservationRecord& r : obs) {
    if (names[r.landmark].rfind(prefix, 0) != 0 || (camera >= 0 && r.camera != camera)) continue;
    const auto& w = wave[r.landmark * nc + r.camera];
    const double t = r.frame / s.scene.fps;
    r.pixel += amplitude_px * Eigen::Vector2d(std::sin(2.0 * std::numbers::pi * t / w[0] + w[1]),
                                              std::sin(2.0 * std::numbers::pi * t / w[0] + w[2]));
  }
  return TriangulateObservations(s.claimed, obs, s.scene.num_frames, names, s.scene.fps);
}

// The 10 s demo trial's false alarm: a precise detector (σ 0.014 px) whose errors stay
// correlated from frame to frame by a few hundredths of a pixel is not systematic error, however
// long the trial; the same kind of error at practical size on one tag is.
TEST(Diagnose, CorrelatedErrorNeedsPracticalSize) {
  const DiagScene s = MakeDiagScene(31, {}, 1.0, 6.0, 0.015);
  {
    const ReconstructionResult rr = WithSlowDetectorError(s, 0.025, "", -1, 7);
    const Diagnosis d = Diagnose(s.claimed, rr.landmarks, rr.observations, s.map.tag_size_m);
    int correlated = 0;
    for (const LandmarkDiagnosis& l : d.landmarks) {
      EXPECT_FALSE(l.systematic) << l.name;
      correlated += l.samples > 200 && l.lag1_autocorr > 0.3;
    }
    EXPECT_GT(correlated, 20);  // significant, far above the 0.1 tolerance, but tiny
    EXPECT_FALSE(d.systematic);
    DiagnoseOptions no_floor;
    no_floor.landmark_floor_px = 0.0;
    no_floor.landmark_floor_sigmas = 0.0;
    const Diagnosis d0 =
        Diagnose(s.claimed, rr.landmarks, rr.observations, s.map.tag_size_m, no_floor);
    int flagged = 0;
    for (const LandmarkDiagnosis& l : d0.landmarks) flagged += l.systematic;
    EXPECT_GT(flagged, 20);  // what the floor keeps random
  }
  {
    const std::string tag = s.map.tags[4].segment + "_" + std::to_string(s.map.tags[4].id) + "_";
    const DiagScene s2 = MakeDiagScene(32);  // 2 s, σ 0.1 px
    const ReconstructionResult rr = WithSlowDetectorError(s2, 0.5, tag, -1, 7);
    const Diagnosis d = Diagnose(s2.claimed, rr.landmarks, rr.observations, s2.map.tag_size_m);
    int flagged = 0, others = 0;
    for (const LandmarkDiagnosis& l : d.landmarks) {
      if (l.name.rfind(tag, 0) == 0) {
        flagged += l.systematic && l.lag1_autocorr > 0.1;
      } else {
        others += l.systematic;
      }
    }
    EXPECT_GE(flagged, 3) << tag;  // of the 5 landmarks
    EXPECT_EQ(others, 0);
    EXPECT_TRUE(d.systematic);
  }
}

TEST(Diagnose, OutlierCameraIsOutliers) {
  DiagScene s = MakeDiagScene(21);
  // Displace 5 % of camera 0's corner observations by 8 px and re-triangulate.
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<ObservationRecord> obs = s.result.observations;
  std::vector<char> displaced(obs.size(), 0);
  for (std::size_t i = 0; i < obs.size(); ++i) {
    ObservationRecord& r = obs[i];
    if (r.camera != 0 || u(rng) > 0.05) continue;
    const double a = 2.0 * std::numbers::pi * u(rng);
    r.pixel += 8.0 * Eigen::Vector2d(std::cos(a), std::sin(a));
    displaced[i] = 1;
  }
  const ReconstructionResult rr = TriangulateObservations(
      s.claimed, obs, s.scene.num_frames, s.result.landmarks.marker_names(), s.scene.fps);
  const Diagnosis d = Diagnose(s.claimed, rr.landmarks, rr.observations, s.map.tag_size_m);
  EXPECT_TRUE(d.cameras[0].systematic);
  EXPECT_EQ(d.cameras[0].kind, ErrorKind::kOutliers);
  EXPECT_NEAR(d.cameras[0].outlier_fraction, 0.05, 0.02);
  for (int c = 1; c < 4; ++c) EXPECT_FALSE(d.cameras[c].systematic) << c;
  // Per landmark the outlier fraction is a rate per observation: of the observations of points
  // seen by ≥ 2 cameras, the share displaced (most points here are seen by two cameras, whose
  // pair outlier is one displaced observation of the two).
  std::map<std::pair<int, int>, int> cameras_seeing;
  for (const ObservationRecord& r : obs) ++cameras_seeing[{r.frame, r.landmark}];
  const std::size_t nl = rr.landmarks.num_markers();
  std::vector<double> bad(nl, 0.0), tested(nl, 0.0);
  for (std::size_t i = 0; i < obs.size(); ++i) {
    if (cameras_seeing[{obs[i].frame, obs[i].landmark}] < 2) continue;
    bad[obs[i].landmark] += displaced[i];
    tested[obs[i].landmark] += 1.0;
  }
  double sum_found = 0.0, sum_truth = 0.0, sum_abs = 0.0;
  int counted = 0;
  for (std::size_t l = 0; l < nl; ++l) {
    if (tested[l] < 100.0) continue;
    const double truth = bad[l] / tested[l];
    sum_found += d.landmarks[l].outlier_fraction;
    sum_truth += truth;
    sum_abs += std::abs(d.landmarks[l].outlier_fraction - truth);
    ++counted;
  }
  ASSERT_GT(counted, 20);
  std::printf("landmark outlier fractions: mean %.4f, truth %.4f, mean |difference| %.4f\n",
              sum_found / counted, sum_truth / counted, sum_abs / counted);
  EXPECT_NEAR(sum_found / sum_truth, 1.0, 0.15);
  EXPECT_LT(sum_abs / counted, 0.006);
}

// A camera known to expose 8 ms late (the session's time_offset_ms): re-timing its detections
// along each tag's track brings the landmarks back to the accuracy of the synchronous scene, and
// the decision stage then finds no time offset.
TEST(RetimeDetections, KnownTimeOffsetRestoresTheSynchronousAccuracy) {
  const DiagScene clean = MakeDiagScene(31);
  DiagScene late = MakeDiagScene(31, {"camera=1,time_offset_ms=8"});
  const double err_clean = LandmarkRmsError(clean, clean.result.landmarks);
  const double err_late = LandmarkRmsError(late, late.result.landmarks);
  FrameDetections det = late.detections;
  long before = 0, after = 0;
  for (const auto& f : det) before += static_cast<long>(f[1].size());
  const long dropped = RetimeDetections(&det, 1, 0.008, late.scene.fps);
  for (const auto& f : det) after += static_cast<long>(f[1].size());
  EXPECT_LT(std::abs(before - after), before / 50);
  EXPECT_LT(dropped, before / 50);  // only the ends of tracks (no neighbour frame)
  const ReconstructionResult rr =
      TriangulateDetections(late.claimed, late.map, det, late.scene.fps);
  const double err_fixed = LandmarkRmsError(late, rr.landmarks);
  std::printf(
      "landmark RMS error: synchronous %.3f mm, 8 ms late %.3f mm, re-timed %.3f mm; "
      "%ld of %ld detections dropped\n",
      1e3 * err_clean, 1e3 * err_late, 1e3 * err_fixed, dropped, before);
  EXPECT_GT(err_late, 1.5 * err_clean);
  EXPECT_LT(err_fixed, 1.1 * err_clean);
  const Diagnosis d = Diagnose(late.claimed, rr.landmarks, rr.observations, late.map.tag_size_m);
  for (const auto& c : d.cameras) EXPECT_NE(c.kind, ErrorKind::kTimeOffset) << c.name;
  EXPECT_FALSE(d.cameras[1].systematic);
  // A zero offset leaves the detections as they are; bad arguments throw.
  FrameDetections same = late.detections;
  EXPECT_EQ(RetimeDetections(&same, 1, 0.0, late.scene.fps), 0);
  for (std::size_t f = 0; f < same.size(); ++f) {
    ASSERT_EQ(same[f][1].size(), late.detections[f][1].size());
    for (std::size_t i = 0; i < same[f][1].size(); ++i) {
      EXPECT_EQ(same[f][1][i].id, late.detections[f][1][i].id);
      for (int k = 0; k < 4; ++k) {
        EXPECT_EQ(same[f][1][i].corners[k], late.detections[f][1][i].corners[k]);
      }
    }
  }
  EXPECT_THROW(RetimeDetections(&same, 9, 0.008, late.scene.fps), Error);
  EXPECT_THROW(RetimeDetections(&same, 1, 0.008, 0.0), Error);
  EXPECT_THROW(RetimeDetections(&same, 1, std::nan(""), 60.0), Error);
}

// A camera at another rate (50 or 24 Hz among 60 Hz cameras), synchronised by its frames'
// exposure times: its detections resampled onto the 60 Hz reference frames give landmarks as
// accurate as the all-60 Hz scene's, and at 50 Hz the decision stage finds nothing.
// ResampleDetections rejects bad times, interpolates linearly between two frames and not across a
// gap.
TEST(ResampleDetections, CameraAtAnotherRateByItsTimestamps) {
  const DiagScene sync = MakeDiagScene(41);
  const double err_sync = LandmarkRmsError(sync, sync.result.landmarks);
  long sync_camera1 = 0;
  for (const auto& f : sync.detections) sync_camera1 += static_cast<long>(f[1].size());
  for (const double rate : {50.0, 24.0}) {
    const DiagScene mixed = MakeDiagScene(41, {}, 1.0, 2.0, 0.1, {60.0, rate, 60.0, 60.0});
    const double err_mixed = LandmarkRmsError(mixed, mixed.result.landmarks);
    long camera1 = 0;
    for (const auto& f : mixed.detections) camera1 += static_cast<long>(f[1].size());
    std::printf(
        "landmark RMS error: all at 60 Hz %.3f mm, camera 1 at %.0f Hz resampled %.3f mm "
        "(its samples: %ld, at 60 Hz %ld)\n",
        1e3 * err_sync, rate, 1e3 * err_mixed, camera1, sync_camera1);
    // Every reference frame gets camera 1's tags (but at the ends of the tracks).
    EXPECT_GT(camera1, 0.95 * sync_camera1) << rate;
    EXPECT_LT(err_mixed, 1.15 * err_sync) << rate;
    // At 50 Hz the decision stage finds nothing. At 24 Hz 2–3 reference frames share each pair
    // of camera frames, so that camera's interpolated noise is correlated from frame to frame and
    // the landmarks' whiteness test sees it at this σ of 0.1 px (measured: 15 landmarks) — a
    // real property of the resampled data, not a calibration error; see below for σ 0.03 px.
    if (rate == 50.0) {
      const Diagnosis d = DiagnoseScene(mixed);
      EXPECT_FALSE(d.systematic);
      for (const auto& f : d.findings) std::printf("  %s\n", f.c_str());
    }
  }
  // At the tracker's noise on rendered footage (σ ≈ 0.03 px) the correlated part of the 24 Hz
  // camera's interpolated noise stays below the landmarks' practical floor: random.
  const DiagScene slow = MakeDiagScene(41, {}, 1.0, 2.0, 0.03, {60.0, 24.0, 60.0, 60.0});
  const Diagnosis d = DiagnoseScene(slow);
  for (const auto& f : d.findings) std::printf("  24 Hz, σ 0.03 px: %s\n", f.c_str());
  EXPECT_FALSE(d.systematic);

  const std::vector<std::vector<vision::TagDetection>> two(2);
  EXPECT_THROW(ResampleDetections(two, {0.0}, 60.0, 2, 0.1), Error);       // sizes differ
  EXPECT_THROW(ResampleDetections(two, {0.1, 0.1}, 60.0, 2, 0.1), Error);  // not increasing
  EXPECT_THROW(ResampleDetections(two, {0.0, 0.02}, 0.0, 2, 0.1), Error);  // fps
  EXPECT_THROW(ResampleDetections(two, {0.0, 0.02}, 60.0, 2, std::nan("")), Error);
  // Linear between two frames, nothing across a gap wider than max_gap_s.
  std::vector<std::vector<vision::TagDetection>> frames(2);
  vision::TagDetection a;
  a.id = 5;
  for (int k = 0; k < 4; ++k) a.corners[k] = Eigen::Vector2d(10.0 * k, 0.0);
  vision::TagDetection b = a;
  for (int k = 0; k < 4; ++k) b.corners[k] += Eigen::Vector2d(3.0, 6.0);
  frames[0].push_back(a);
  frames[1].push_back(b);
  long lost = -1;
  const auto r = ResampleDetections(frames, {0.0, 0.03}, 100.0, 4, 0.05, &lost);
  ASSERT_EQ(r.size(), 4u);
  ASSERT_EQ(r[1].size(), 1u);  // t = 0.01: a third of the way
  EXPECT_NEAR((r[1][0].corners[2] - Eigen::Vector2d(21.0, 2.0)).norm(), 0.0, 1e-12);
  EXPECT_EQ(r[3].size(), 1u);  // t = 0.03: frame 1 itself
  EXPECT_EQ(lost, 0);
  const auto g = ResampleDetections(frames, {0.0, 0.03}, 100.0, 4, 0.02, &lost);
  EXPECT_TRUE(g[1].empty());
  EXPECT_EQ(g[0].size(), 1u);  // frames 0 and 3 are the camera's frames themselves
  EXPECT_EQ(g[3].size(), 1u);
  EXPECT_EQ(lost, 2);  // frames 1 and 2 fall in the gap
  // Timestamps rounded to microseconds still hit their frames, the tag first seen in the later
  // one included.
  frames[0].clear();
  const auto h = ResampleDetections(frames, {0.0, 0.030001}, 100.0, 4, 0.0, &lost);
  EXPECT_TRUE(h[2].empty());
  ASSERT_EQ(h[3].size(), 1u);
  EXPECT_EQ(h[3][0].corners[2], b.corners[2]);
  EXPECT_EQ(lost, 0);
}

TEST(Diagnose, FixRetimesALateCamera) {
  const DiagScene clean = MakeDiagScene(31);
  const DiagScene late = MakeDiagScene(31, {"camera=3,time_offset_ms=8"});
  const double e_clean = LandmarkRmsError(clean, clean.result.landmarks);
  const double e_late = LandmarkRmsError(late, late.result.landmarks);
  const Diagnosis d = DiagnoseScene(late);
  ASSERT_TRUE(d.cameras[3].systematic);
  ASSERT_EQ(d.cameras[3].kind, ErrorKind::kTimeOffset);
  const FixResult f = ApplyFixes(late.claimed, late.result.landmarks, late.result.observations, d);
  EXPECT_TRUE(f.changed);
  EXPECT_NEAR(f.time_shift_s[3], -0.008, 0.0005);
  EXPECT_TRUE(f.dropped_cameras.empty());
  const double e_fixed = LandmarkRmsError(late, f.landmarks);
  std::printf("landmark RMS error: clean %.3f mm, late %.3f mm, fixed %.3f mm\n", 1e3 * e_clean,
              1e3 * e_late, 1e3 * e_fixed);
  EXPECT_GT(e_late, 2.0 * e_clean);
  EXPECT_LT(e_fixed, 1.25 * e_clean);
  // The fixed data diagnoses random.
  const Diagnosis after = Diagnose(late.claimed, f.landmarks, f.observations, late.map.tag_size_m);
  EXPECT_FALSE(after.systematic) << after.findings.front();
}

TEST(Diagnose, FixDropsABiasedCamera) {
  const DiagScene s = MakeDiagScene(41, {"camera=1,bias_px=1,0"});
  const Diagnosis d = DiagnoseScene(s);
  ASSERT_EQ(d.cameras[1].kind, ErrorKind::kCameraBias);
  const FixResult f = ApplyFixes(s.claimed, s.result.landmarks, s.result.observations, d);
  ASSERT_EQ(f.dropped_cameras, std::vector<int>{1});
  for (const ObservationRecord& r : f.observations) ASSERT_NE(r.camera, 1);
  EXPECT_LT(LandmarkRmsError(s, f.landmarks), LandmarkRmsError(s, s.result.landmarks));
}

// The verified fix keeps a rotated camera and re-orients it from the trial itself: the error
// comes back to the clean level with all 4 cameras, and the camera is no longer faulty.
TEST(Diagnose, VerifiedFixReorientsARotatedCamera) {
  const DiagScene clean = MakeDiagScene(2001);
  const DiagScene s = MakeDiagScene(2001, {"camera=2,rotate_deg=0.3"});
  const Diagnosis d = DiagnoseScene(s);
  ASSERT_TRUE(d.cameras[2].systematic) << (d.findings.empty() ? "" : d.findings.front());
  Diagnosis after;
  const FixResult f = ApplyFixesVerified(s.claimed, s.result.landmarks, s.result.observations, d,
                                         s.map.tag_size_m, {}, &after);
  ASSERT_EQ(f.reoriented_cameras, std::vector<int>{2});
  EXPECT_TRUE(f.dropped_cameras.empty());
  EXPECT_FALSE(after.cameras[2].systematic) << ToString(after.cameras[2].kind);
  // The re-oriented camera's pose is back near the truth: its optical axis within 0.06°.
  const Eigen::Vector3d axis_true = s.scene.true_rig.camera(2).rotation().row(2);
  const Eigen::Vector3d axis_claimed = s.claimed.camera(2).rotation().row(2);
  const Eigen::Vector3d axis_fixed = f.rig.camera(2).rotation().row(2);
  const auto deg = [](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    return std::acos(std::clamp(a.dot(b), -1.0, 1.0)) * 180.0 / std::numbers::pi;
  };
  const double e_clean = LandmarkRmsError(clean, clean.result.landmarks);
  const double e_fault = LandmarkRmsError(s, s.result.landmarks);
  const double e_fixed = LandmarkRmsError(s, f.landmarks);
  std::printf(
      "re-orient: optical axis %.3f° → %.3f° off; landmarks clean %.3f, rotated %.3f, fixed %.3f "
      "mm\n",
      deg(axis_claimed, axis_true), deg(axis_fixed, axis_true), 1e3 * e_clean, 1e3 * e_fault,
      1e3 * e_fixed);
  EXPECT_GT(deg(axis_claimed, axis_true), 0.25);
  EXPECT_LT(deg(axis_fixed, axis_true), 0.06);
  EXPECT_GT(e_fault, 2.0 * e_clean);
  EXPECT_LT(e_fixed, 1.25 * e_clean);
}

TEST(Diagnose, DeterministicForAnyThreadCount) {
  const DiagScene s = MakeDiagScene(51, {"camera=2,rotate_deg=0.2"});
  Diagnosis a = DiagnoseScene(s, 1);
  Diagnosis b = DiagnoseScene(s, 2);
  Diagnosis c = DiagnoseScene(s, 7);
  a.seconds = b.seconds = c.seconds = 0.0;
  EXPECT_EQ(DiagnosisJson(a), DiagnosisJson(b));
  EXPECT_EQ(DiagnosisJson(a), DiagnosisJson(c));
}

// A rotated camera also makes segment distances vary with the position, but the cameras disagree
// where the tags are: that is the camera's error, never soft tissue.
TEST(Diagnose, ASystematicCameraIsNeverCalledSoftTissue) {
  const Diagnosis d = DiagnoseScene(MakeDiagScene(51, {"camera=2,rotate_deg=0.2"}));
  EXPECT_TRUE(d.systematic);
  for (const DistanceDiagnosis& dd : d.distances) {
    EXPECT_NE(dd.kind, ErrorKind::kSoftTissue) << dd.pair;
  }
  for (const std::string& f : d.findings) EXPECT_EQ(f.find("soft tissue"), std::string::npos) << f;
}

TEST(Diagnose, ReportJsonHasTheIssueKeys) {
  const DiagScene s = MakeDiagScene(61, {"camera=1,bias_px=1,0"});
  const Diagnosis d = DiagnoseScene(s);
  kt::testing::TempDir dir;
  const std::string path = dir.file("report.json");
  WriteDiagnosisJson(path, d);
  std::ifstream in(path);
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j.at("overall"), "systematic");
  ASSERT_EQ(j.at("cameras").size(), 4u);
  for (const auto& c : j.at("cameras")) {
    for (const char* k :
         {"name", "verdict", "kind", "bias_px", "held_out_rms_px", "time_offset_ms"})
      EXPECT_TRUE(c.contains(k)) << k;
  }
  // The biased camera's corrections explain its residuals well above the floor.
  EXPECT_GT(j["cameras"][1]["explained_px"].get<double>(), DiagnoseOptions().explained_floor_px);
  EXPECT_EQ(j["cameras"][1]["verdict"], "systematic");
  EXPECT_EQ(j["cameras"][1]["kind"], "camera_bias");
  EXPECT_EQ(j["cameras"][0]["verdict"], "random");
  EXPECT_TRUE(j["cameras"][0]["kind"].is_null());
  // Each camera's noise model, with its cells (an open end null).
  for (const auto& c : j.at("cameras")) {
    const auto& n = c.at("noise");
    EXPECT_NEAR(n.at("sigma_px").get<double>(), 0.1, 0.02);
    EXPECT_GT(n.at("ratio").get<double>(), 0.8);
    EXPECT_TRUE(n.at("ratio_se").is_number());
    EXPECT_TRUE(n.at("lag1").is_number());
    ASSERT_FALSE(n.at("cells").empty());
    bool open_end = false;
    for (const auto& cell : n.at("cells")) {
      ASSERT_EQ(cell.at("tag_px").size(), 2u);
      ASSERT_EQ(cell.at("speed_px_per_frame").size(), 2u);
      EXPECT_GT(cell.at("observations").get<long>(), 0);
      open_end |= cell.at("speed_px_per_frame")[1].is_null();
    }
    EXPECT_TRUE(open_end);  // the fastest speeds, [8, ∞)
  }
  ASSERT_EQ(j.at("landmarks").size(), s.result.landmarks.num_markers());
  for (const auto& l : j.at("landmarks")) {
    for (const char* k : {"name", "verdict", "noise_sigma_m", "lag1_autocorr"})
      EXPECT_TRUE(l.contains(k)) << k;
  }
  ASSERT_FALSE(j.at("distances").empty());
  for (const auto& x : j.at("distances")) {
    for (const char* k : {"pair", "bias_m", "sd_m"}) EXPECT_TRUE(x.contains(k)) << k;
  }
  EXPECT_TRUE(j.at("windows").is_array());
}

// The scene's observations without those of `camera`, re-triangulated (as a reconstruction
// where that camera saw nothing, e.g. a black video).
ReconstructionResult WithoutCamera(const DiagScene& s, int camera) {
  std::vector<ObservationRecord> obs;
  for (const ObservationRecord& o : s.result.observations) {
    if (o.camera != camera) obs.push_back(o);
  }
  return TriangulateObservations(s.claimed, obs, s.scene.num_frames,
                                 s.result.landmarks.marker_names(), s.scene.fps);
}

bool HasFinding(const Diagnosis& d, const std::string& text) {
  return std::any_of(d.findings.begin(), d.findings.end(),
                     [&](const std::string& f) { return f.find(text) != std::string::npos; });
}

TEST(Diagnose, CameraWithoutObservationsIsInsufficient) {
  const DiagScene s = MakeDiagScene(81);
  const ReconstructionResult rr = WithoutCamera(s, 2);
  const Diagnosis d = Diagnose(s.claimed, rr.landmarks, rr.observations, s.map.tag_size_m);
  ASSERT_EQ(d.cameras.size(), 4u);
  EXPECT_TRUE(d.cameras[2].insufficient);
  EXPECT_FALSE(d.cameras[2].systematic);
  EXPECT_EQ(d.cameras[2].joint_observations, 0);
  EXPECT_EQ(VerdictOf(d.cameras[2]), Verdict::kInsufficient);
  for (int c : {0, 1, 3}) {
    EXPECT_EQ(VerdictOf(d.cameras[c]), Verdict::kRandom) << c;
    EXPECT_GE(d.cameras[c].joint_observations, DiagnoseOptions().min_camera_observations) << c;
  }
  EXPECT_FALSE(d.systematic);
  EXPECT_TRUE(d.insufficient);
  EXPECT_EQ(VerdictOf(d), Verdict::kInsufficient);
  EXPECT_TRUE(HasFinding(d, "cam_2: 0 observations (needs ≥ 30)")) << d.findings.front();
  EXPECT_FALSE(HasFinding(d, "random:"));
  const nlohmann::json j = nlohmann::json::parse(DiagnosisJson(d));
  EXPECT_EQ(j["overall"], "insufficient");
  EXPECT_EQ(j["cameras"][2]["verdict"], "insufficient");
  EXPECT_EQ(j["cameras"][2]["joint_observations"], 0);
  EXPECT_EQ(j["cameras"][0]["verdict"], "random");

  // A camera a fix dropped on purpose is not part of what is diagnosed.
  DiagnoseOptions o;
  o.dropped_cameras = {2};
  const Diagnosis dropped = Diagnose(s.claimed, rr.landmarks, rr.observations, s.map.tag_size_m, o);
  EXPECT_FALSE(dropped.cameras[2].insufficient);
  EXPECT_EQ(dropped.cameras[2].reasons.front(), "dropped: not tested");
  EXPECT_EQ(VerdictOf(dropped), Verdict::kRandom) << dropped.findings.front();
}

TEST(Diagnose, EvidenceOfAnErrorStaysSystematicBesideAnUntestedCamera) {
  const DiagScene s = MakeDiagScene(82, {"camera=1,bias_px=1,0"});
  const ReconstructionResult rr = WithoutCamera(s, 3);
  const Diagnosis d = Diagnose(s.claimed, rr.landmarks, rr.observations, s.map.tag_size_m);
  EXPECT_TRUE(d.cameras[1].systematic);
  EXPECT_TRUE(d.cameras[3].insufficient);
  EXPECT_EQ(VerdictOf(d), Verdict::kSystematic);
  EXPECT_FALSE(d.insufficient);
  EXPECT_TRUE(HasFinding(d, "cam_3: 0 observations")) << d.findings.front();
}

TEST(Diagnose, NoObservationsIsInsufficientNotRandom) {
  const DiagScene s = MakeDiagScene(83, {}, 1.0, 0.5);
  for (double noise_px : {0.0, 0.1}) {
    DiagnoseOptions o;
    o.noise_px = noise_px;
    const Diagnosis d = Diagnose(s.claimed, s.result.landmarks, {}, s.map.tag_size_m, o);
    EXPECT_EQ(VerdictOf(d), Verdict::kInsufficient) << noise_px;
    EXPECT_EQ(d.noise_points, 0);
    for (const CameraDiagnosis& c : d.cameras) {
      EXPECT_TRUE(c.insufficient) << c.name;
      ASSERT_FALSE(c.reasons.empty());
    }
    EXPECT_EQ(HasFinding(d, "noise estimate: 0 points seen by ≥ 2 cameras (needs ≥ 100)"),
              noise_px == 0.0);
    EXPECT_FALSE(HasFinding(d, "random:"));
    for (const LandmarkDiagnosis& l : d.landmarks) EXPECT_TRUE(l.insufficient) << l.name;
  }
}

TEST(Diagnose, CleanSceneHasEvidenceEverywhere) {
  const DiagScene s = MakeDiagScene(84);
  const Diagnosis d = DiagnoseScene(s);
  EXPECT_EQ(VerdictOf(d), Verdict::kRandom) << d.findings.front();
  EXPECT_GE(d.noise_points, DiagnoseOptions().min_noise_points);
  for (const CameraDiagnosis& c : d.cameras) EXPECT_FALSE(c.insufficient) << c.name;
}

TEST(Diagnose, LandmarksMustBelongToTheResidualTable) {
  const DiagScene s = MakeDiagScene(85, {}, 1.0, 0.5);
  const double tol = DiagnoseOptions().landmark_tolerance_m;
  // A reconstruction and its own table (also re-triangulated from the table) agree.
  EXPECT_NO_THROW(CheckLandmarksMatchObservations(s.claimed, s.result.landmarks,
                                                  s.result.observations, tol, "lm.c3d", "t.csv"));
  const ReconstructionResult rr = WithoutCamera(s, 0);
  EXPECT_NO_THROW(
      CheckLandmarksMatchObservations(s.claimed, rr.landmarks, rr.observations, tol, "a", "b"));
  // Landmarks shifted 300 mm (and 2 mm) against the table do not.
  for (double shift_m : {0.3, 0.002}) {
    MarkerTrajectories shifted = s.result.landmarks;
    for (std::size_t f = 0; f < shifted.num_frames(); ++f) {
      for (std::size_t m = 0; m < shifted.num_markers(); ++m) {
        if (!shifted.valid(f, m)) continue;
        shifted.SetSample(f, m, shifted.position(f, m) + Eigen::Vector3d(shift_m, 0.0, 0.0),
                          shifted.residual(f, m), shifted.camera_mask(f, m));
      }
    }
    try {
      CheckLandmarksMatchObservations(s.claimed, shifted, s.result.observations, tol, "lm.c3d",
                                      "t.csv");
      ADD_FAILURE() << "accepted landmarks shifted by " << shift_m << " m";
    } catch (const kt::Error& e) {
      EXPECT_EQ(e.kind(), kt::Error::Kind::kBadInput);
      EXPECT_EQ(e.file(), "lm.c3d");
      const std::string what = e.what();
      EXPECT_NE(what.find("landmarks and residual table do not belong together"), std::string::npos)
          << what;
      EXPECT_NE(what.find("t.csv"), std::string::npos) << what;
    }
  }
}

TEST(Diagnose, RejectsBadInput) {
  const DiagScene s = MakeDiagScene(71, {}, 1.0, 0.5);
  std::vector<ObservationRecord> obs = s.result.observations;
  obs[3].camera = 9;
  EXPECT_THROW(Diagnose(s.claimed, s.result.landmarks, obs, 0.06), kt::Error);
  DiagnoseOptions o;
  o.false_alarm_rate = 0.0;
  EXPECT_THROW(Diagnose(s.claimed, s.result.landmarks, s.result.observations, 0.06, o), kt::Error);
  o = {};
  o.explained_floor_px = -1.0;
  EXPECT_THROW(Diagnose(s.claimed, s.result.landmarks, s.result.observations, 0.06, o), kt::Error);
}

}  // namespace
}  // namespace kt::reconstruct
