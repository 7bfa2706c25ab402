// Unit tests of the thresholds, rigid distances on a known rigid body, time windows, outlier
// rates and the summary on constructed inputs.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "diagnose_steps_fixture.h"

namespace kt::reconstruct {
namespace {

using internal::Obs;
using steptest::CircleRig;
using steptest::StepInputs;

TEST(DiagnoseThresholds, BonferroniLevelAndOutlierBound) {
  DiagnoseOptions o;
  const internal::Thresholds t = internal::MakeThresholds(50, o);
  EXPECT_DOUBLE_EQ(t.alpha, 0.001 / 50);
  EXPECT_NEAR(internal::NormalSurvival(t.z_alpha), t.alpha, 1e-12);
  EXPECT_NEAR(internal::ChiSquareSurvival(t.q2, 2), t.alpha, 1e-12);
  EXPECT_NEAR(t.p_outlier, std::exp(-12.5), 1e-18);
  // 10 000 tests: λ ≈ 0.037, the Poisson bound ≈ 1.8 gross errors; the fraction floor 1 %.
  EXPECT_FALSE(t.OutliersSignificant(100.0, 10000));
  EXPECT_TRUE(t.OutliersSignificant(101.0, 10000));
  EXPECT_TRUE(t.OutliersSignificant(2.0, 100));
  EXPECT_FALSE(t.OutliersSignificant(1.05, 100));  // above 1 %, below λ + z_α √λ + 1 ≈ 1.08
  EXPECT_FALSE(t.OutliersSignificant(0.0, 0));
}

TEST(DiagnoseThresholds, StudentTAgainstClosedForms) {
  const double pi = std::acos(-1.0);
  for (double t : {0.0, 0.5, 2.0, 30.0, 1e4}) {
    // 1 dof (Cauchy): 1/2 − atan(t)/π; 2 dof: 1/2 − t / (2 √(2 + t²)).
    EXPECT_NEAR(internal::StudentTSurvival(t, 1.0), 0.5 - std::atan(t) / pi,
                1e-12 + 1e-9 * (0.5 - std::atan(t) / pi))
        << t;
    const double s2 = 0.5 - t / (2.0 * std::sqrt(2.0 + t * t));
    EXPECT_NEAR(internal::StudentTSurvival(t, 2.0), s2, 1e-12 + 1e-8 * s2) << t;
  }
  EXPECT_NEAR(internal::StudentTSurvival(-2.0, 2.0), 1.0 - internal::StudentTSurvival(2.0, 2.0),
              1e-14);
  // Many dof: the normal tail.
  EXPECT_NEAR(internal::StudentTSurvival(4.0, 1e6) / internal::NormalSurvival(4.0), 1.0, 1e-4);
  // 5 dof, two-sided 1 %: 4.032 (tables); 10 dof, one-sided 1e-6: far beyond the normal 4.75.
  EXPECT_NEAR(internal::StudentTUpperQuantile(0.005, 5.0), 4.0321, 1e-3);
  EXPECT_NEAR(internal::StudentTSurvival(internal::StudentTUpperQuantile(1e-6, 10.0), 10.0), 1e-6,
              1e-12);
  EXPECT_GT(internal::StudentTUpperQuantile(1e-6, 10.0), 2.0 * internal::NormalUpperQuantile(1e-6));
  EXPECT_NEAR(internal::StudentTUpperQuantile(0.25, 1.0), 1.0, 1e-9);  // tan(π/4)
}

TEST(DiagnoseRigidPairs, TagNamesAndTheirDistances) {
  const internal::TagName t = internal::ParseTagName("thigh_l_12_3");
  EXPECT_TRUE(t.ok);
  EXPECT_EQ(t.segment, "thigh_l");
  EXPECT_EQ(t.tag, "thigh_l_12");
  EXPECT_EQ(t.corner, 3);
  EXPECT_EQ(internal::ParseTagName("shank_4_c").corner, -1);
  EXPECT_FALSE(internal::ParseTagName("shank_4_5").ok);
  EXPECT_FALSE(internal::ParseTagName("shank_x_0").ok);
  EXPECT_FALSE(internal::ParseTagName("knee").ok);
  const std::vector<std::string> names = {"seg_1_c", "seg_1_0", "seg_1_1", "seg_1_2",
                                          "seg_1_3", "seg_2_0", "other"};
  const auto pairs = internal::RigidPairs(names, 0.05);
  ASSERT_EQ(pairs.size(), 7u);  // 4 sides, 2 diagonals, 1 tag pair (centre of 1, corner 0 of 2)
  EXPECT_EQ(pairs[0].a, 1);
  EXPECT_EQ(pairs[0].b, 2);
  EXPECT_EQ(pairs[3].expected, 0.05);
  EXPECT_NEAR(pairs[4].expected, 0.05 * std::sqrt(2.0), 1e-15);
  EXPECT_EQ(pairs[6].a, 0);
  EXPECT_EQ(pairs[6].b, 5);
  EXPECT_TRUE(std::isnan(pairs[6].expected));
  EXPECT_EQ(internal::RigidPairs(names, 0.0).size(), 1u);
}

// A square tag of side `side` × scale translating through the volume, 60 frames; `mask`: the
// cameras recorded as seeing its corners (0 = unknown).
StepInputs& SquareTag(StepInputs& in, double side, double scale, std::uint64_t mask = 0) {
  const double h = 0.5 * side * scale;
  const Eigen::Vector3d corner[4] = {{-h, -h, 0}, {h, -h, 0}, {h, h, 0}, {-h, h, 0}};
  for (int f = 0; f < 60; ++f) {
    const Eigen::Vector3d at(0.01 * f, 0.3 * std::sin(0.2 * f), 1.0);
    for (int k = 0; k < 4; ++k) {
      // ±10 µm along the side: a spread for the standard errors.
      const double e = (f % 2 ? 1e-5 : -1e-5) * (k % 2 ? 1.0 : -1.0);
      in.lm.SetSample(f, k, at + corner[k] * (1.0 + e / side), MarkerTrajectories::kUnknownResidual,
                      mask);
    }
  }
  auto& ctx = in.Context();
  ctx.pairs = internal::RigidPairs(in.lm.marker_names(), side);
  ctx.th = internal::MakeThresholds(20, in.opt);
  return in;
}

TEST(DiagnoseDistances, KnownRigidBodyIsRandomScaledOneIsScale) {
  const std::vector<std::string> names = {"s_1_0", "s_1_1", "s_1_2", "s_1_3"};
  StepInputs rigid(CircleRig(2), 60, names);
  Diagnosis d;
  internal::DiagnoseDistances(*SquareTag(rigid, 0.06, 1.0).ctx, &d);
  ASSERT_EQ(d.distances.size(), 6u);
  for (const DistanceDiagnosis& dd : d.distances) {
    EXPECT_EQ(dd.samples, 60);
    EXPECT_FALSE(dd.systematic) << dd.pair;
    EXPECT_LT(std::abs(dd.bias_m), 2e-5) << dd.pair;
  }
  EXPECT_EQ(d.distances[0].pair, "s_1_0-s_1_1");
  EXPECT_LT(std::abs(d.scale_bias), 1e-3);
  EXPECT_TRUE(d.kinds.empty());

  StepInputs scaled(CircleRig(2), 60, names);
  Diagnosis e;
  internal::DiagnoseDistances(*SquareTag(scaled, 0.06, 1.01).ctx, &e);
  EXPECT_NEAR(e.scale_bias, 0.01, 5e-4);
  EXPECT_TRUE(e.distances[0].systematic);
  EXPECT_EQ(e.distances[0].kind, ErrorKind::kScale);
  ASSERT_FALSE(e.kinds.empty());
  EXPECT_EQ(e.kinds[0], ErrorKind::kScale);
}

// The same tag seen by both cameras (f = 1000 px, about 3 m away: ≈ 350 px per metre): 0.9 % of
// its 60 mm side is 0.54 mm and of its diagonal 0.76 mm — above distance_floor_m — but 0.19 and
// 0.27 px in the image, less than one tag's corner detection can be off (distance_floor_px 0.3):
// random. 3 % (0.6 px on a side) is scale; without the pixel floor the 0.9 % is too.
TEST(DiagnoseDistances, ABiasOneTagsCornersCanCarryIsRandom) {
  const std::vector<std::string> names = {"s_1_0", "s_1_1", "s_1_2", "s_1_3"};
  StepInputs small(CircleRig(2), 60, names);
  Diagnosis d;
  internal::DiagnoseDistances(*SquareTag(small, 0.06, 1.009, 0b11).ctx, &d);
  ASSERT_EQ(d.distances.size(), 6u);
  EXPECT_NEAR(d.distances[0].bias_m, 0.00054, 2e-5);
  for (const DistanceDiagnosis& dd : d.distances) EXPECT_FALSE(dd.systematic) << dd.pair;
  StepInputs large(CircleRig(2), 60, names);
  Diagnosis e;
  internal::DiagnoseDistances(*SquareTag(large, 0.06, 1.03, 0b11).ctx, &e);
  EXPECT_TRUE(e.distances[0].systematic);
  EXPECT_EQ(e.distances[0].kind, ErrorKind::kScale);
  ASSERT_FALSE(e.distances[0].reasons.empty());
  EXPECT_NE(e.distances[0].reasons[0].find("px in the image"), std::string::npos);
  StepInputs no_floor(CircleRig(2), 60, names);
  no_floor.opt.distance_floor_px = 0.0;
  Diagnosis g;
  internal::DiagnoseDistances(*SquareTag(no_floor, 0.06, 1.009, 0b11).ctx, &g);
  EXPECT_TRUE(g.distances[0].systematic);
}

// A tag side whose error drifts slowly (1.5 mm × sin over 80 frames, plus 0.1 mm of white
// noise: a detection that keeps its bias from one frame to the next) about the true length, seen
// in 40 frames: its mean misses by many independent standard errors, yet over its few effective
// samples it is random. The same tag 1 % too large with white noise is `scale`.
TEST(DiagnoseDistances, CorrelatedErrorsAreJudgedOnTheirEffectiveSamples) {
  const std::vector<std::string> names = {"s_1_0", "s_1_1"};
  const double side = 0.08, pi = std::acos(-1.0);
  auto make = [&](StepInputs& in, double scale, double drift_m) {
    std::mt19937 rng(11);
    std::normal_distribution<double> n01;
    for (int f = 0; f < static_cast<int>(in.lm.num_frames()); ++f) {
      const double e = drift_m * std::sin(2.0 * pi * f / 80.0) + 1e-4 * n01(rng);
      const Eigen::Vector3d at(0.002 * f, 0.3 * std::sin(0.02 * f), 1.0);
      in.lm.SetSample(f, 0, at);
      in.lm.SetSample(f, 1, at + Eigen::Vector3d(side * scale + e, 0.0, 0.0));
    }
    auto& ctx = in.Context();
    ctx.pairs = internal::RigidPairs(in.lm.marker_names(), side);
    ctx.th = internal::MakeThresholds(20, in.opt);
    return &ctx;
  };
  StepInputs drift(CircleRig(2), 40, names);
  Diagnosis d;
  internal::DiagnoseDistances(*make(drift, 1.0, 0.0015), &d);
  ASSERT_EQ(d.distances.size(), 1u);
  const DistanceDiagnosis& x = d.distances[0];
  EXPECT_EQ(x.samples, 40);
  // The test on independent samples would call it: |bias| over sd/√n far beyond z_α, above
  // both floors.
  const double naive_z = std::abs(x.bias_m) / (x.sd_m / std::sqrt(40.0));
  EXPECT_GT(naive_z, 2.0 * internal::MakeThresholds(20, drift.opt).z_alpha);
  EXPECT_GT(std::abs(x.bias_m), 0.0005);
  EXPECT_LT(x.effective_samples, 4.0);
  EXPECT_FALSE(x.systematic);
  EXPECT_TRUE(d.kinds.empty());

  StepInputs biased(CircleRig(2), 100, names);
  Diagnosis e;
  internal::DiagnoseDistances(*make(biased, 1.01, 0.0), &e);
  EXPECT_GT(e.distances[0].effective_samples, 60.0);
  EXPECT_TRUE(e.distances[0].systematic);
  EXPECT_EQ(e.distances[0].kind, ErrorKind::kScale);
}

TEST(DiagnoseWindows, TransientShiftOfOneCameraInOneWindow) {
  StepInputs in(CircleRig(3), 60, {"a"});
  in.opt.window_frames = 20;
  auto& ctx = in.Context();
  ctx.window = 20;
  ctx.nw = 3;
  ctx.th = internal::MakeThresholds(20, in.opt);
  ctx.camera_fit_a.assign(3, Eigen::Vector2d::Zero());
  ctx.camera_fit_delta.assign(3, 0.0);
  for (int f = 0; f < 60; ++f) {
    for (int c = 0; c < 3; ++c) {
      Obs o;
      o.frame = f;
      o.camera = c;
      o.inlier = true;
      const double e = 0.05 * (((f * 3 + c) % 5) - 2.0);
      o.held_out = Eigen::Vector2d(e, -e) +
                   (c == 1 && f >= 20 && f < 40 ? Eigen::Vector2d(0.8, 0) : Eigen::Vector2d(0, 0));
      ctx.obs.push_back(o);
    }
  }
  const std::vector<WindowDiagnosis> w = internal::DiagnoseWindows(ctx);
  ASSERT_EQ(w.size(), 3u);
  EXPECT_FALSE(w[0].systematic);
  EXPECT_TRUE(w[1].systematic);
  EXPECT_EQ(w[1].kind, ErrorKind::kCameraBias);
  EXPECT_EQ(w[1].camera, "cam1");
  EXPECT_NEAR(w[1].magnitude, 0.8, 0.02);
  EXPECT_EQ(w[1].first_frame, 20);
  EXPECT_EQ(w[1].last_frame, 39);
  EXPECT_DOUBLE_EQ(w[1].start_s, 0.2);
  EXPECT_FALSE(w[2].systematic);
  // With a systematic camera the shift is its effect, not a transient.
  ctx.camera_cause = ErrorKind::kCameraPose;
  EXPECT_FALSE(internal::DiagnoseWindows(ctx)[1].systematic);
}

// A window's outliers: significant by count, yet one or two awkward frames are not a burst; the
// same count spread over four frames is.
TEST(DiagnoseWindows, OutlierBurstNeedsSeveralFrames) {
  auto window = [](const std::vector<int>& outlier_frames) {
    StepInputs in(CircleRig(3), 30, {"a", "b"});
    in.opt.window_frames = 30;
    auto& ctx = in.Context();
    ctx.window = 30;
    ctx.nw = 1;
    ctx.th = internal::MakeThresholds(20, in.opt);
    ctx.camera_fit_a.assign(3, Eigen::Vector2d::Zero());
    ctx.camera_fit_delta.assign(3, 0.0);
    std::vector<int> left = outlier_frames;  // one outlier per listed frame (listed twice: two)
    for (int f = 0; f < 30; ++f) {
      for (int l = 0; l < 2; ++l) {
        for (int c = 0; c < 3; ++c) {
          Obs o;
          o.frame = f;
          o.landmark = l;
          o.camera = c;
          o.held_out = Eigen::Vector2d(0.01 * c, -0.01 * l);
          const auto it = std::find(left.begin(), left.end(), f);
          o.outlier = it != left.end();
          if (o.outlier) left.erase(it);
          o.inlier = !o.outlier;
          ctx.obs.push_back(o);
        }
      }
    }
    return internal::DiagnoseWindows(ctx)[0];
  };
  // 180 observations: 4 outliers are 2.2 %, far beyond the Poisson bound.
  const WindowDiagnosis two_frames = window({3, 3, 17, 17});
  EXPECT_FALSE(two_frames.systematic);
  const WindowDiagnosis four_frames = window({3, 9, 17, 25});
  EXPECT_TRUE(four_frames.systematic);
  EXPECT_EQ(four_frames.kind, ErrorKind::kOutliers);
  EXPECT_NEAR(four_frames.magnitude, 4.0 / 180.0, 1e-12);
}

TEST(DiagnoseOutlierRates, PairOutliersOfTwoCamerasSplitEvenly) {
  StepInputs in(CircleRig(3), 1, {"a"});
  auto& ctx = in.Context();
  ctx.th = internal::MakeThresholds(20, in.opt);
  ctx.outlier_tests = {1000, 1000, 1000};
  ctx.pair_outlier_cameras.assign(40, {0, 1});
  std::vector<CameraDiagnosis> cams(3);
  for (int c = 0; c < 3; ++c) cams[c].reasons.push_back("held-out");
  internal::ShareOutlierRates(ctx, &cams);
  EXPECT_NEAR(cams[0].outlier_fraction, 0.02, 1e-9);
  EXPECT_NEAR(cams[1].outlier_fraction, 0.02, 1e-9);
  EXPECT_EQ(cams[2].outlier_fraction, 0.0);
  EXPECT_EQ(cams[0].pair_outliers, 40);
  EXPECT_TRUE(cams[0].systematic);
  EXPECT_EQ(cams[0].kind, ErrorKind::kOutliers);
  EXPECT_FALSE(cams[2].systematic);
  // Camera 0's own held-out outliers draw the shared ones to it.
  std::vector<CameraDiagnosis> own(3);
  own[0].outliers = 30;
  internal::ShareOutlierRates(ctx, &own);
  EXPECT_GT(own[0].outlier_fraction, 0.03 + 0.02);
  EXPECT_LT(own[1].outlier_fraction, 0.02);
  // A systematic camera of another kind demotes the outlier verdicts.
  cams[2].systematic = true;
  cams[2].kind = ErrorKind::kTimeOffset;
  cams[2].magnitude = 8.0;
  EXPECT_EQ(internal::ResolveCameraCause(&cams), ErrorKind::kTimeOffset);
  EXPECT_FALSE(cams[0].systematic);
}

TEST(DiagnoseSummary, KindsOnceRandomFindingWithoutThem) {
  StepInputs in(CircleRig(2), 1, {"a"});
  auto& ctx = in.Context();
  ctx.sigma = 0.25;
  Diagnosis none;
  none.cameras.resize(2);
  none.noise_points = in.opt.min_noise_points;  // enough for the noise estimate
  internal::Summarize(ctx, &none);
  EXPECT_FALSE(none.systematic);
  EXPECT_FALSE(none.insufficient);
  ASSERT_EQ(none.findings.size(), 1u);
  EXPECT_EQ(none.findings[0], "random: residuals consistent with detector noise σ = 0.250 px");

  // Too few points for the noise estimate, or a camera that could not be tested: insufficient.
  for (bool camera_untested : {false, true}) {
    Diagnosis few;
    few.cameras.resize(2);
    few.cameras[0].name = "cam0";
    few.noise_points = camera_untested ? in.opt.min_noise_points : 99;
    if (camera_untested) {
      few.cameras[0].insufficient = true;
      few.cameras[0].reasons = {"0 observations (needs ≥ 30)"};
    }
    internal::Summarize(ctx, &few);
    EXPECT_FALSE(few.systematic);
    EXPECT_TRUE(few.insufficient);
    ASSERT_EQ(few.findings.size(), 2u);
    EXPECT_EQ(few.findings[1], camera_untested
                                   ? "cam0: 0 observations (needs ≥ 30)"
                                   : "noise estimate: 99 points seen by ≥ 2 cameras (needs ≥ 100)");
  }

  Diagnosis d;
  d.kinds = {ErrorKind::kScale};
  d.cameras.resize(2);
  d.cameras[1].name = "cam1";
  d.cameras[1].systematic = true;
  d.cameras[1].kind = ErrorKind::kCameraBias;
  d.cameras[1].reasons = {"camera_bias: shifted"};
  d.landmarks.resize(1);
  d.landmarks[0].systematic = true;
  d.landmarks[0].kind = ErrorKind::kUnexplained;
  ctx.camera_cause = ErrorKind::kCameraBias;
  internal::Summarize(ctx, &d);
  EXPECT_TRUE(d.systematic);
  EXPECT_EQ(d.kinds, (std::vector<ErrorKind>{ErrorKind::kScale, ErrorKind::kCameraBias}));
  EXPECT_EQ(d.findings[0], "cam1: camera_bias: shifted");
  EXPECT_EQ(d.findings[1], "1 landmark(s) with systematic residuals");
  EXPECT_FALSE(d.insufficient);  // evidence of an error stays evidence (0 noise points here)
}

}  // namespace
}  // namespace kt::reconstruct
