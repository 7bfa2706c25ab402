// Unit tests of the decision stage's observation, velocity and noise steps on hand-built inputs.
#include <gtest/gtest.h>

#include <random>

#include "diagnose_steps_fixture.h"
#include "kinetrace/core/error.h"

namespace kt::reconstruct {
namespace {

using internal::Obs;
using internal::Point;
using steptest::CircleRig;
using steptest::StepInputs;

TEST(DiagnoseMedian, UpperMedianAndEmpty) {
  EXPECT_EQ(internal::Median({3.0, 1.0, 2.0}), 2.0);
  EXPECT_EQ(internal::Median({4.0, 1.0, 3.0, 2.0}), 3.0);
  EXPECT_TRUE(std::isnan(internal::Median({})));
}

TEST(DiagnoseObservations, SortsDropsRepeatsAndGroupsPoints) {
  StepInputs in(CircleRig(3), 4, {"a", "b"});
  auto& ctx = in.Context();
  std::vector<ObservationRecord> rec(5);
  rec[0] = {2, 1, 2, {1, 1}, {0, 0}, true};
  rec[1] = {0, 0, 1, {2, 2}, {0, 0}, true};
  rec[2] = {0, 0, 0, {3, 3}, {0, 0}, false};
  rec[3] = {0, 0, 1, {9, 9}, {0, 0}, true};  // repeat: the first one is kept
  rec[4] = {1, 0, 0, {kt::reconstruct::internal::kNaN, 0}, {0, 0}, true};  // no pixel
  internal::CollectObservations(rec, &ctx);
  ASSERT_EQ(ctx.obs.size(), 3u);
  EXPECT_EQ(ctx.obs[0].camera, 0);
  EXPECT_EQ(ctx.obs[1].pixel, Eigen::Vector2d(2, 2));
  EXPECT_FALSE(ctx.obs[0].used);
  ASSERT_EQ(ctx.points.size(), 2u);
  EXPECT_EQ(ctx.points[0].begin, 0);
  EXPECT_EQ(ctx.points[0].end, 2);
  EXPECT_EQ(ctx.points[1].frame, 2);
  EXPECT_EQ(ctx.obs[2].point, 1);
  rec[0].camera = 3;
  EXPECT_THROW(internal::CollectObservations(rec, &ctx), Error);
}

TEST(DiagnoseObservations, OptionsAreChecked) {
  StepInputs in(CircleRig(3), 4, {"a"});
  in.opt.threads = -1;
  EXPECT_THROW(in.Context(), Error);
  in.opt.threads = 1;
  in.opt.outlier_sigma = 1.0;
  EXPECT_THROW(in.Context(), Error);
  StepInputs one(CircleRig(1), 4, {"a"});
  EXPECT_THROW(one.Context(), Error);
}

TEST(DiagnoseVelocity, LinearTrackGivesItsVelocityEverywhere) {
  StepInputs in(CircleRig(2), 6, {"a"}, 50.0);
  auto& ctx = in.Context();
  std::vector<ObservationRecord> rec;
  const Eigen::Vector2d v(30.0, -12.5);  // px/s
  for (int f : {0, 1, 2, 3, 5}) {        // frame 4 missing: frame 5 has no neighbour
    ObservationRecord r;
    r.frame = f;
    r.camera = 1;
    r.pixel = Eigen::Vector2d(100, 200) + v * (f / 50.0);
    rec.push_back(r);
  }
  internal::CollectObservations(rec, &ctx);
  internal::ComputeImageVelocities(&ctx);
  ASSERT_EQ(ctx.obs.size(), 5u);
  for (int i = 0; i < 4; ++i) EXPECT_LT((ctx.obs[i].velocity - v).norm(), 1e-9) << i;
  EXPECT_FALSE(ctx.obs[4].velocity.allFinite());
}

// Points of n cameras whose residual components have the variance σ² (2n − 3) / (2n) that a
// triangulation of noise σ leaves.
std::vector<Obs> TriangulationResiduals(double sigma, int points, int n, std::vector<Point>* pts) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> g(0.0, sigma * std::sqrt((2.0 * n - 3.0) / (2.0 * n)));
  std::vector<Obs> obs;
  for (int p = 0; p < points; ++p) {
    Point pt;
    pt.frame = p;
    pt.begin = static_cast<int>(obs.size());
    for (int c = 0; c < n; ++c) {
      Obs o;
      o.frame = p;
      o.camera = c;
      o.residual = Eigen::Vector2d(g(rng), g(rng));
      o.used = true;
      obs.push_back(o);
    }
    pt.end = static_cast<int>(obs.size());
    pts->push_back(pt);
  }
  return obs;
}

TEST(DiagnoseNoise, RecoversAKnownSigma) {
  for (int n : {2, 3, 4}) {
    std::vector<Point> points;
    const std::vector<Obs> obs = TriangulationResiduals(0.3, 20000, n, &points);
    EXPECT_NEAR(internal::EstimateTriangulationNoise(obs, points, 5.0), 0.3, 0.006) << n;
  }
}

TEST(DiagnoseNoise, GrossAndUnusedResidualsDoNotCount) {
  std::vector<Point> points;
  std::vector<Obs> obs = TriangulationResiduals(0.3, 20000, 3, &points);
  for (std::size_t i = 0; i < obs.size(); i += 100) obs[i].residual = Eigen::Vector2d(40.0, -30.0);
  // Points whose observations the triangulation did not use.
  for (int p = 0; p < 500; ++p) {
    Point pt;
    pt.begin = static_cast<int>(obs.size());
    for (int c = 0; c < 3; ++c) {
      Obs o;
      o.residual = Eigen::Vector2d(100.0, 50.0);
      obs.push_back(o);
    }
    pt.end = static_cast<int>(obs.size());
    points.push_back(pt);
  }
  EXPECT_NEAR(internal::EstimateTriangulationNoise(obs, points, 5.0), 0.3, 0.01);
}

TEST(DiagnoseNoise, WithoutResidualsIsOne) {
  std::vector<Point> points;
  std::vector<Obs> obs = TriangulationResiduals(0.3, 10, 3, &points);
  for (Obs& o : obs) o.used = false;
  EXPECT_EQ(internal::EstimateTriangulationNoise(obs, points, 5.0), 1.0);
}

TEST(DiagnoseNoise, RobustSigmaOfKnownComponents) {
  // Median |component| 1, leverage 0.5 per residual: 1.4826 / √0.5.
  EXPECT_DOUBLE_EQ(internal::RobustSigma({0.5, 1.0, 2.0}, 1.0, 2), 1.4826 / std::sqrt(0.5));
}

}  // namespace
}  // namespace kt::reconstruct
