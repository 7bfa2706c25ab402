// Unit tests of the landmark statistics (chi-square sums, lag-1 whiteness), the cluster-robust
// mean and the design effect on constructed series.
#include <gtest/gtest.h>

#include "diagnose_steps_fixture.h"

namespace kt::reconstruct {
namespace {

using internal::Obs;
using steptest::CircleRig;
using steptest::StepInputs;

TEST(DiagnoseClusterMean, MeanAndClusterCovariance) {
  internal::ClusterMean cm;
  cm.Add(0, Eigen::Vector2d(1, 2));
  cm.Add(0, Eigen::Vector2d(1, 0));
  cm.Add(1, Eigen::Vector2d(3, 4));
  EXPECT_EQ(cm.n, 3);
  ASSERT_EQ(cm.clusters.size(), 2u);
  EXPECT_LT((cm.Mean() - Eigen::Vector2d(5.0 / 3, 2.0)).norm(), 1e-15);
  // Cluster sums less size × mean: (−4/3, −2), (4/3, 2); Σ d dᵀ / n² · G / (G − 1).
  const Eigen::Matrix2d v = cm.Covariance();
  EXPECT_NEAR(v(0, 0), 2.0 * 16.0 / 9.0 / 9.0 * 2.0, 1e-14);
  EXPECT_NEAR(v(1, 1), 2.0 * 4.0 / 9.0 * 2.0, 1e-14);
  EXPECT_NEAR(v(0, 1), 2.0 * 8.0 / 3.0 / 9.0 * 2.0, 1e-14);
  // Singleton clusters m + (±1, 0), m + (0, ±1): V = diag(2, 2) / 16 · 4/3, χ² = 6 |m|².
  internal::ClusterMean star;
  const Eigen::Vector2d m(0.5, 0.0);
  int id = 0;
  for (const Eigen::Vector2d& e : {Eigen::Vector2d(1, 0), Eigen::Vector2d(-1, 0),
                                   Eigen::Vector2d(0, 1), Eigen::Vector2d(0, -1)}) {
    star.Add(id++, m + e);
  }
  EXPECT_NEAR(star.Chi2(), 1.5, 1e-12);
  internal::ClusterMean one;
  one.Add(5, Eigen::Vector2d(1, 1));
  EXPECT_FALSE(one.Covariance().allFinite());
  EXPECT_EQ(one.Chi2(), 0.0);
}

TEST(DiagnoseDesignEffect, OneForIndependentValuesClusterSizeForCopies) {
  internal::ClusterMean indep, copies;
  double ss_i = 0.0, ss_c = 0.0;
  for (int f = 0; f < 400; ++f) {
    const Eigen::Vector2d v(std::sin(1.7 * f * f), std::cos(2.3 * f * f + 1.0));
    indep.Add(f, v);
    ss_i += v.squaredNorm();
    for (int k = 0; k < 4; ++k) {
      copies.Add(f, v);
      ss_c += v.squaredNorm();
    }
  }
  EXPECT_NEAR(internal::DesignEffect(indep, ss_i), 1.0, 0.2);
  EXPECT_NEAR(internal::DesignEffect(copies, ss_c), 4.0, 0.6);
  internal::ClusterMean few;
  for (int f = 0; f < 5; ++f) few.Add(f, Eigen::Vector2d(f, 0));
  EXPECT_EQ(internal::DesignEffect(few, 30.0), 1.0);  // ≤ 10 clusters
}

// One landmark seen by 2 cameras over `frames` frames, residual u(f) in camera 0 (−u(f) in 1).
template <typename F>
StepInputs& SeriesScene(StepInputs& in, int frames, F u) {
  std::vector<ObservationRecord> rec;
  for (int f = 0; f < frames; ++f) {
    in.lm.SetSample(f, 0, Eigen::Vector3d(0.0, 0.0, 0.0));
    for (int c = 0; c < 2; ++c) {
      const double r = c == 0 ? u(f) : -u(f);
      rec.push_back(in.Observe(f, 0, c, Eigen::Vector2d(0, 0), Eigen::Vector2d(r, 0.0)));
    }
  }
  auto& ctx = in.Context();
  internal::CollectObservations(rec, &ctx);
  internal::ComputeImageVelocities(&ctx);
  for (Obs& o : ctx.obs) o.inlier = true;
  return in;
}

TEST(DiagnoseWhiteness, AlternatingSeriesIsMinusOneSlowSeriesNearOne) {
  StepInputs white(CircleRig(2), 200, {"a"});
  const auto w =
      internal::Lag1Sums(*SeriesScene(white, 200, [](int f) { return f % 2 ? 0.1 : -0.1; }).ctx);
  EXPECT_NEAR(w.num[0] / w.den[0], -199.0 / 200.0, 1e-12);  // 199 pairs over 200 squares
  EXPECT_EQ(w.comps[0], 2 * 2 * 200);
  // Points of 2 cameras: pairs weighted (2·2 − 3) / (2·2) per component, 2 components.
  EXPECT_NEAR(w.pairs_n[0], 2 * 199 * 2 * 0.25, 1e-9);

  StepInputs slow(CircleRig(2), 400, {"a"});
  const double omega = 2.0 * std::numbers::pi / 100.0;  // 4 whole periods
  const auto s = internal::Lag1Sums(
      *SeriesScene(slow, 400, [&](int f) { return 0.1 * std::cos(omega * f); }).ctx);
  // Σ cos(ωf) cos(ω(f + 1)) over whole periods less the last product, over Σ cos².
  EXPECT_NEAR(s.num[0] / s.den[0], std::cos(omega) * 199.0 / 200.0, 1e-9);
}

TEST(DiagnoseWhiteness, GapsBreakThePairs) {
  StepInputs in(CircleRig(2), 10, {"a"});
  SeriesScene(in, 10, [](int f) { return f % 2 ? 0.1 : -0.1; });
  auto& ctx = *in.ctx;
  for (Obs& o : ctx.obs) o.inlier = o.frame != 5;
  const auto w = internal::Lag1Sums(ctx);
  // Frames 0–4 and 6–9: 4 + 3 consecutive pairs per camera.
  EXPECT_NEAR(w.pairs_n[0], 2 * 7 * 2 * 0.25, 1e-12);
}

TEST(DiagnoseChiSquare, SumsAndDegreesOfFreedom) {
  StepInputs in(CircleRig(3), 4, {"a"});
  std::vector<ObservationRecord> rec;
  for (int f = 0; f < 4; ++f) {
    in.lm.SetSample(f, 0, Eigen::Vector3d::Zero());
    for (int c = 0; c < 3; ++c) rec.push_back(in.Observe(f, 0, c, {0, 0}, {0.3, 0.4}));
  }
  auto& ctx = in.Context();
  internal::CollectObservations(rec, &ctx);
  for (Obs& o : ctx.obs) o.inlier = true;
  ctx.obs[0].outlier = true;  // held-out outlier of frame 0
  ctx.obs[0].held_out = Eigen::Vector2d(1, 1);
  ctx.obs[4].pair_tested = ctx.obs[4].pair_outlier = true;  // frame 1
  const internal::LandmarkSums s = internal::ChiSquareSums(ctx);
  EXPECT_NEAR(s.ss[0], 12 * 0.25, 1e-12);
  EXPECT_NEAR(s.dof[0], 12 * 3.0 / 3.0, 1e-12);  // (2·3 − 3) / 3 per observation
  EXPECT_EQ(s.used_components[0], 24.0);
  EXPECT_EQ(s.total[0], 2);
  EXPECT_EQ(s.outl[0], 1.5);
  EXPECT_EQ(s.outl_points[0], 2);
}

TEST(DiagnoseLandmarks, WhiteNoiseAtTheDetectorLevelIsRandomCorrelatedIsNot) {
  auto verdict = [](auto u) {
    StepInputs in(CircleRig(2), 400, {"a"});
    SeriesScene(in, 400, u);
    auto& ctx = *in.ctx;
    ctx.sigma = 0.1 * std::sqrt(2.0);  // 2 cameras: residuals 0.1 keep half of σ²
    ctx.th = internal::MakeThresholds(10, in.opt);
    return internal::DiagnoseLandmarks(ctx)[0];
  };
  const LandmarkDiagnosis white = verdict([](int f) { return f % 2 ? 0.1 : -0.1; });
  EXPECT_FALSE(white.systematic);
  EXPECT_NEAR(white.chi2_ratio, 1.0, 1e-12);
  EXPECT_NEAR(white.noise_sigma_px, 0.1 * std::sqrt(2.0), 1e-12);
  // A slow error of the detector noise's size: what clean compressed footage shows (its
  // correlated part 0.2 px, below 3 σ), random; 0.8 px is not.
  const LandmarkDiagnosis small =
      verdict([](int f) { return 0.2 * std::cos(2.0 * std::numbers::pi * f / 100.0); });
  EXPECT_GT(small.lag1_autocorr, 0.9);
  EXPECT_FALSE(small.systematic);
  const LandmarkDiagnosis slow =
      verdict([](int f) { return 0.8 * std::cos(2.0 * std::numbers::pi * f / 100.0); });
  EXPECT_TRUE(slow.systematic);
  EXPECT_EQ(slow.kind, ErrorKind::kUnexplained);
  EXPECT_GT(slow.lag1_autocorr, 0.9);
}

}  // namespace
}  // namespace kt::reconstruct
