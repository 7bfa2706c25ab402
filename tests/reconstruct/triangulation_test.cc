#include "kinetrace/reconstruct/triangulation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "kinetrace/synthetic/rig_generator.h"

namespace kt::reconstruct {
namespace {

Rig TestRig() {
  synthetic::RigOptions o;
  o.cameras = 4;
  return synthetic::GenerateRig(o);
}

std::vector<Observation2D> Observe(const Rig& rig, const Eigen::Vector3d& x, double sigma,
                                   std::mt19937_64* rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<Observation2D> obs;
  for (int c = 0; c < static_cast<int>(rig.size()); ++c) {
    const auto px = rig.camera(c).Project(x);
    if (!px) continue;
    obs.push_back({c, *px + sigma * Eigen::Vector2d(n(*rng), n(*rng))});
  }
  return obs;
}

TEST(Triangulation, ExactWithoutNoise) {
  const Rig rig = TestRig();
  const Triangulator tri(rig);
  std::mt19937_64 rng(3);
  for (const Eigen::Vector3d& x : {Eigen::Vector3d(0.3, 1.2, -0.4), Eigen::Vector3d(-1.5, 0.1, 1.0),
                                   Eigen::Vector3d(1.9, 1.7, 1.4)}) {
    const TriangulatedPoint p = tri.Triangulate(Observe(rig, x, 0.0, &rng));
    ASSERT_TRUE(p.valid);
    EXPECT_LT((p.position - x).norm(), 1e-9);
    EXPECT_LT(p.rms_px, 1e-6);
    EXPECT_LT(p.ray_distance_m, 1e-9);
    EXPECT_EQ(p.camera_mask, 0xFu);
    EXPECT_GT(p.angle_deg, 30.0);
  }
}

TEST(Triangulation, RefinedPointsReachTheCramerRaoBound) {
  const Rig rig = TestRig();
  const Triangulator refined(rig);
  TriangulationOptions lin;
  lin.refine = false;
  lin.max_dropped_cameras = 0;
  const Triangulator linear(rig, lin);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> ux(-2.0, 2.0), uy(0.0, 1.8), uz(-1.5, 1.5);
  const double sigma = 0.5;
  double se_refined = 0.0, se_linear = 0.0, crb = 0.0;
  int n = 0;
  for (int i = 0; i < 4000; ++i) {
    const Eigen::Vector3d x(ux(rng), uy(rng), uz(rng));
    const auto obs = Observe(rig, x, sigma, &rng);
    if (obs.size() < 4) continue;
    const TriangulatedPoint p = refined.Triangulate(obs);
    const TriangulatedPoint q = linear.Triangulate(obs);
    ASSERT_TRUE(p.valid && q.valid);
    se_refined += (p.position - x).squaredNorm();
    se_linear += (q.position - x).squaredNorm();
    crb += TriangulationCramerRao(rig, {0, 1, 2, 3}, x, sigma).trace();
    ++n;
  }
  ASSERT_GT(n, 3000);
  const double rms_refined = std::sqrt(se_refined / n), rms_crb = std::sqrt(crb / n);
  const double rms_linear = std::sqrt(se_linear / n);
  std::printf("3-D RMS error: refined %.4f mm, linear %.4f mm, Cramér–Rao %.4f mm (n = %d)\n",
              1e3 * rms_refined, 1e3 * rms_linear, 1e3 * rms_crb, n);
  EXPECT_LE(rms_refined, 1.05 * rms_crb);
  EXPECT_GE(rms_refined, 0.95 * rms_crb);  // and not better than possible: the bound is real
  EXPECT_GE(rms_linear, rms_refined);
}

TEST(Triangulation, DropsAnOutlierCamera) {
  const Rig rig = TestRig();
  const Triangulator tri(rig);
  std::mt19937_64 rng(5);
  const Eigen::Vector3d x(0.2, 1.0, 0.3);
  auto obs = Observe(rig, x, 0.3, &rng);
  obs[2].pixel += Eigen::Vector2d(15.0, -9.0);
  const TriangulatedPoint p = tri.Triangulate(obs);
  ASSERT_TRUE(p.valid);
  ASSERT_EQ(p.dropped_cameras.size(), 1u);
  EXPECT_EQ(p.dropped_cameras[0], obs[2].camera);
  EXPECT_EQ(p.cameras.size(), 3u);
  EXPECT_EQ(p.camera_mask & (1u << obs[2].camera), 0u);
  EXPECT_LT((p.position - x).norm(), 2e-3);
  // Without robust selection the outlier pulls the point and shows in the residuals.
  TriangulationOptions o;
  o.max_dropped_cameras = 0;
  const TriangulatedPoint q = Triangulator(rig, o).Triangulate(obs);
  EXPECT_GT(q.rms_px, 3.0);
  EXPECT_GT(q.ray_distance_m, p.ray_distance_m);
}

TEST(Triangulation, TooFewCamerasOrNarrowRaysAreInvalid) {
  const Rig rig = TestRig();
  const Triangulator tri(rig);
  std::mt19937_64 rng(1);
  auto obs = Observe(rig, Eigen::Vector3d(0, 1, 0), 0.0, &rng);
  obs.resize(1);
  EXPECT_FALSE(tri.Triangulate(obs).valid);
  // The same camera twice does not count as two views.
  obs.push_back(obs[0]);
  EXPECT_FALSE(tri.Triangulate(obs).valid);
}

}  // namespace
}  // namespace kt::reconstruct
