// Unit tests of inlier selection, held-out residuals, pair tests and the time-offset
// regression on hand-built observations.
#include <gtest/gtest.h>

#include "diagnose_steps_fixture.h"

namespace kt::reconstruct {
namespace {

using internal::Obs;
using steptest::CircleRig;
using steptest::StepInputs;

// Landmark 0 at a few positions near the origin over `frames` frames.
void Place(StepInputs* in, int frames) {
  for (int f = 0; f < frames; ++f) {
    in->lm.SetSample(f, 0,
                     Eigen::Vector3d(0.1 * std::sin(f), 0.05 * f / frames, 0.2 * std::cos(f)));
  }
}

TEST(DiagnoseHeldOut, BiasedCameraShowsItsOffsetAgainstTheOthers) {
  StepInputs in(CircleRig(3), 5, {"a"});
  Place(&in, 5);
  std::vector<ObservationRecord> rec;
  for (int f = 0; f < 5; ++f) {
    for (int c = 0; c < 3; ++c) {
      rec.push_back(
          in.Observe(f, 0, c, c == 2 ? Eigen::Vector2d(1.0, -0.5) : Eigen::Vector2d(0, 0)));
    }
  }
  auto& ctx = in.Context();
  internal::CollectObservations(rec, &ctx);
  for (Obs& o : ctx.obs) o.inlier = true;
  internal::ComputeHeldOutResiduals(&ctx);
  for (const Obs& o : ctx.obs) {
    ASSERT_TRUE(o.held_out.allFinite());
    EXPECT_TRUE(o.held_out_white.allFinite());
    // Whitening by 1 + J H⁻¹ Jᵀ ≥ 1 shrinks the residual.
    EXPECT_LE(o.held_out_white.norm(), o.held_out.norm() + 1e-12);
    if (o.camera == 2) {
      EXPECT_LT((o.held_out - Eigen::Vector2d(1.0, -0.5)).norm(), 1e-6);
    }
  }
  CameraDiagnosis cd;
  internal::HeldOutBias(ctx.obs, 2, &cd);
  EXPECT_EQ(cd.observations, 5);
  EXPECT_LT((cd.bias_px - Eigen::Vector2d(1.0, -0.5)).norm(), 1e-6);
  EXPECT_NEAR(cd.held_out_rms_px, std::sqrt(1.25), 1e-6);
}

TEST(DiagnoseHeldOut, NeedsTwoOtherInliers) {
  StepInputs in(CircleRig(3), 1, {"a"});
  Place(&in, 1);
  std::vector<ObservationRecord> rec;
  for (int c = 0; c < 3; ++c) rec.push_back(in.Observe(0, 0, c, Eigen::Vector2d(0, 0)));
  auto& ctx = in.Context();
  internal::CollectObservations(rec, &ctx);
  ctx.obs[0].inlier = false;
  ctx.obs[1].inlier = ctx.obs[2].inlier = true;
  internal::ComputeHeldOutResiduals(&ctx);
  EXPECT_TRUE(ctx.obs[0].held_out.allFinite());  // from cameras 1 and 2
  EXPECT_FALSE(ctx.obs[1].held_out.allFinite());
  EXPECT_FALSE(ctx.obs[2].held_out.allFinite());
}

TEST(DiagnoseInliers, WithinTheOutlierBoundOfAnExactRig) {
  StepInputs in(CircleRig(3), 20, {"a"});
  Place(&in, 20);
  std::vector<ObservationRecord> rec;
  for (int f = 0; f < 20; ++f) {
    for (int c = 0; c < 3; ++c) {
      const double r = (f + c) % 2 ? 0.1 : -0.1;
      rec.push_back(in.Observe(f, 0, c, Eigen::Vector2d(0, 0), Eigen::Vector2d(r, -r)));
    }
  }
  rec[4].residual = Eigen::Vector2d(3.0, 0.0);  // beyond 5 σ_tri
  rec[7].residual.setConstant(internal::kNaN);
  auto& ctx = in.Context();
  internal::CollectObservations(rec, &ctx);
  ctx.sigma_tri = 0.2;
  internal::SelectInliers(&ctx);
  EXPECT_EQ(ctx.stride, 1);
  for (std::size_t i = 0; i < ctx.obs.size(); ++i)
    EXPECT_EQ(ctx.obs[i].inlier, i != 4 && i != 7) << i;
}

TEST(DiagnoseInliers, JointStrideKeepsAtMostMaxPoints) {
  StepInputs in(CircleRig(2), 10, {"a"});
  Place(&in, 10);
  std::vector<internal::Point> points(10);
  for (int f = 0; f < 10; ++f) points[f].frame = f;
  EXPECT_EQ(internal::JointStride(in.lm, points, 800), 1);
  EXPECT_EQ(internal::JointStride(in.lm, points, 3), 4);
}

TEST(DiagnosePairs, AGrossPairResidualMarksBothObservations) {
  StepInputs in(CircleRig(2), 30, {"a"});
  Place(&in, 30);
  std::vector<ObservationRecord> rec;
  for (int f = 0; f < 30; ++f) {
    const double r = f == 17 ? 5.0 : 0.1 * ((f % 3) - 1);
    rec.push_back(in.Observe(f, 0, 0, Eigen::Vector2d(0, 0), Eigen::Vector2d(r, 0.05)));
    rec.push_back(in.Observe(f, 0, 1, Eigen::Vector2d(0, 0), Eigen::Vector2d(-r, 0.05)));
  }
  auto& ctx = in.Context();
  internal::CollectObservations(rec, &ctx);
  ctx.sigma = 0.1;
  internal::TestPairs(&ctx);
  ASSERT_EQ(ctx.pair_outlier_cameras.size(), 1u);
  EXPECT_EQ(ctx.pair_outlier_cameras[0], (std::array<int, 2>{0, 1}));
  for (const Obs& o : ctx.obs) {
    EXPECT_TRUE(o.pair_tested);
    EXPECT_EQ(o.pair_outlier, o.frame == 17);
  }
}

TEST(DiagnosePairs, FewerThanTenPairsAreNotTested) {
  StepInputs in(CircleRig(2), 9, {"a"});
  Place(&in, 9);
  std::vector<ObservationRecord> rec;
  for (int f = 0; f < 9; ++f) {
    for (int c = 0; c < 2; ++c) rec.push_back(in.Observe(f, 0, c, {0, 0}, {9.0, 0.0}));
  }
  auto& ctx = in.Context();
  internal::CollectObservations(rec, &ctx);
  ctx.sigma = 0.1;
  internal::TestPairs(&ctx);
  EXPECT_TRUE(ctx.pair_outlier_cameras.empty());
  for (const Obs& o : ctx.obs) EXPECT_FALSE(o.pair_tested);
}

// Held-out residuals a + v Δt of camera c.
std::vector<Obs> VelocityResiduals(int c, const Eigen::Vector2d& a, double dt, double noise) {
  std::vector<Obs> obs;
  for (int f = 0; f < 200; ++f) {
    for (int k = 0; k < 3; ++k) {
      Obs o;
      o.frame = f;
      o.camera = c;
      o.inlier = true;
      o.velocity = Eigen::Vector2d(300.0 * std::sin(0.1 * f + k), 200.0 * std::cos(0.07 * f - k));
      const double e = noise * (((f * 7 + k * 3) % 5) - 2.0);
      o.held_out = a + o.velocity * dt + Eigen::Vector2d(e, -e);
      obs.push_back(o);
    }
  }
  return obs;
}

TEST(DiagnoseTimeOffset, RegressionOnVelocityTimesOffset) {
  const std::vector<Obs> obs = VelocityResiduals(1, Eigen::Vector2d(0.2, -0.1), 0.004, 0.0);
  const internal::TimeOffsetFit fit = internal::HeldOutTimeOffset(obs, 1);
  ASSERT_TRUE(fit.ok);
  EXPECT_NEAR(fit.delta_s, 0.004, 1e-12);
  EXPECT_LT((fit.a - Eigen::Vector2d(0.2, -0.1)).norm(), 1e-10);
  EXPECT_LT(fit.delta_se_s, 1e-12);
  const internal::TimeOffsetFit noisy =
      internal::HeldOutTimeOffset(VelocityResiduals(1, Eigen::Vector2d(0.2, -0.1), 0.004, 0.1), 1);
  EXPECT_NEAR(noisy.delta_s, 0.004, 5 * noisy.delta_se_s);
  EXPECT_GT(noisy.delta_se_s, 1e-6);
  EXPECT_FALSE(internal::HeldOutTimeOffset(obs, 0).ok);  // no observations of camera 0
}

TEST(DiagnoseTimeOffset, RelativeToTheMedianCamera) {
  internal::JointEstimate j;
  j.correction.assign(3, Eigen::Matrix<double, 6, 1>::Zero());
  j.correction[0][5] = 0.001;
  j.correction[1][5] = 0.010;
  j.correction[2][5] = 0.003;
  j.covariance = 1e-6 * Eigen::MatrixXd::Identity(18, 18);
  const auto dt = internal::RelativeTimeOffsets(j, 3);
  EXPECT_NEAR(dt[0].first, -0.002, 1e-15);
  EXPECT_NEAR(dt[1].first, 0.007, 1e-15);
  EXPECT_EQ(dt[2].first, 0.0);
  EXPECT_NEAR(dt[0].second, 2e-6, 1e-18);
  EXPECT_EQ(dt[2].second, 0.0);
  // Even count: the mean of the two middle cameras.
  j.correction.push_back(Eigen::Matrix<double, 6, 1>::Zero());
  j.correction[3][5] = 0.005;
  j.covariance = 1e-6 * Eigen::MatrixXd::Identity(24, 24);
  const auto dt4 = internal::RelativeTimeOffsets(j, 4);
  EXPECT_NEAR(dt4[2].first, -0.001, 1e-15);
  EXPECT_NEAR(dt4[3].first, 0.001, 1e-15);
  EXPECT_NEAR(dt4[2].second, 0.5e-6, 1e-18);  // (1 − ½)² + (½)²
}

}  // namespace
}  // namespace kt::reconstruct
