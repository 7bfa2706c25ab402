#include "kinetrace/synthetic/motion.h"

#include <gtest/gtest.h>

#include <cmath>

#include "kinetrace/core/error.h"
#include "kinetrace/skeleton/builtin_model.h"
#include "kinetrace/skeleton/kinematics.h"
#include "kinetrace/synthetic/rig_generator.h"
#include "test_models.h"

namespace kt::synthetic {
namespace {

using testing::SmallLeg;

TEST(Motion, DerivativesAreExact) {
  const skeleton::Model m = SmallLeg();
  const Motion motion = ImpactMotion(m, {}, 0.5, 0.03, 0.012);
  const double h = 1e-5;
  std::vector<double> times;
  for (double t : {0.1, 0.37, 0.5, 0.505, 0.9}) {
    times.insert(times.end(), {t - h, t, t + h});
  }
  const LandmarkTruth truth = EvaluateLandmarks(m, motion, times);
  for (std::size_t k = 0; k < times.size(); k += 3) {
    for (Eigen::Index c = 0; c < truth.position.cols(); ++c) {
      const double fd1 = (truth.position(k + 2, c) - truth.position(k, c)) / (2 * h);
      const double fd2 =
          (truth.position(k + 2, c) - 2 * truth.position(k + 1, c) + truth.position(k, c)) /
          (h * h);
      const double v = truth.velocity(k + 1, c), a = truth.acceleration(k + 1, c);
      EXPECT_NEAR(v, fd1, 1e-6 * (1 + std::abs(v)));
      EXPECT_NEAR(a, fd2, 2e-3 * (1 + std::abs(a)));
    }
  }
  // The impact is a real peak: pelvis vertical acceleration ≈ drop / width² at the pulse centre.
  const LandmarkTruth at = EvaluateLandmarks(m, motion, {0.5});
  EXPECT_GT(at.acceleration(0, 1), 0.8 * 0.03 / (0.012 * 0.012));
}

TEST(Motion, WalkAdvancesAndStaysInRange) {
  skeleton::Model m = SmallLeg();
  const Motion walk = WalkMotion(m);
  Eigen::VectorXd q0, q1, qd, qdd;
  walk.Evaluate(0.0, &q0, &qd, &qdd);
  walk.Evaluate(1.0, &q1, &qd, &qdd);
  EXPECT_NEAR(q1[3] - q0[3], 1.2, 1e-12);  // 1.2 m/s forward
  EXPECT_LT(q0[7], 0.0);                   // knee flexed (OpenSim sign: negative)
  // Pelvis height puts the lowest landmark ≈ 2 cm above the floor at the default pose.
  Eigen::VectorXd q = m.DefaultCoordinates();
  q[4] = q0[4];
  const Eigen::Matrix3Xd x = skeleton::ComputeMarkerPositions(m, q.data());
  EXPECT_NEAR(x.row(1).minCoeff(), 0.02, 0.0151 + 1e-9);
  // A range the gait cannot satisfy is refused.
  m.coordinates[7].range_max = -1.5;
  m.coordinates[7].range_min = -2.0;
  m.coordinates[7].default_value = -1.6;
  EXPECT_THROW(WalkMotion(m), kt::Error);
}

TEST(RigGenerator, CamerasSeeTheVolumeCentre) {
  RigOptions o;
  o.cameras = 6;
  const Rig rig = GenerateRig(o);
  ASSERT_EQ(rig.size(), 6u);
  for (const Camera& c : rig.cameras()) {
    const auto px = c.Project(o.target);
    ASSERT_TRUE(px.has_value());
    EXPECT_NEAR((*px)[0], 0.5 * (o.width - 1), 9.0);
    EXPECT_NEAR((*px)[1], 0.5 * (o.height - 1), 9.0);
    // A point 1 m above the target appears higher in the image (smaller v).
    const auto up = c.Project(o.target + Eigen::Vector3d(0, 1, 0));
    ASSERT_TRUE(up.has_value());
    EXPECT_LT((*up)[1], (*px)[1] - 50.0);
    EXPECT_NEAR(c.Centre().y(), o.camera_height_m, 1e-12);
  }
  // Deterministic for a seed.
  EXPECT_EQ(GenerateRig(o).camera(2).fx(), rig.camera(2).fx());
  o.seed = 2;
  EXPECT_NE(GenerateRig(o).camera(2).fx(), rig.camera(2).fx());
}

}  // namespace
}  // namespace kt::synthetic

namespace kt::synthetic {
namespace {

TEST(Motion, BuiltinModelWalksAndImpactsInsideItsRanges) {
  const skeleton::Model m = skeleton::BuiltinLowerBodyModel();
  for (const Motion& motion : {WalkMotion(m), ImpactMotion(m)}) {
    const LandmarkTruth t = EvaluateLandmarks(m, motion, {0.0, 0.5, 1.0, 1.5, 2.0});
    // Feet stay near the floor (no ground contact is modelled, but the gait is plausible): the
    // lowest landmark over the trial is within 15 cm of the floor, never below −5 cm.
    double lowest = 1e9;
    for (Eigen::Index f = 0; f < t.position.rows(); ++f) {
      for (Eigen::Index k = 1; k < t.position.cols(); k += 3)
        lowest = std::min(lowest, t.position(f, k));
    }
    EXPECT_GT(lowest, -0.05) << motion.name;
    EXPECT_LT(lowest, 0.15) << motion.name;
  }
}

}  // namespace
}  // namespace kt::synthetic
