#include "kinetrace/skeleton/kinematics.h"

#include <ceres/jet.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>

#include "kinetrace/core/error.h"
#include "kinetrace/skeleton/coordinate_function.h"
#include "kinetrace/skeleton/model.h"

namespace kt::skeleton {
namespace {

constexpr double kPi = std::numbers::pi;

JointAxis Rot(Eigen::Vector3d axis, int coordinate, CoordinateFunction f = {}) {
  return {JointAxis::Kind::kRotation, axis.normalized(), coordinate, std::move(f)};
}
JointAxis Trans(Eigen::Vector3d axis, int coordinate, CoordinateFunction f = {}) {
  return {JointAxis::Kind::kTranslation, axis.normalized(), coordinate, std::move(f)};
}

// A planar two-link arm on a free-ish base: base translation x (coord 0), shoulder rotation
// about z (coord 1), elbow about z (coord 2) with a coupled slide along the forearm.
Model TwoLinkArm() {
  Model m;
  m.name = "arm";
  m.coordinates = {{"base_tx", Coordinate::Type::kTranslational},
                   {"shoulder", Coordinate::Type::kRotational},
                   {"elbow", Coordinate::Type::kRotational}};
  Segment upper;
  upper.name = "upper";
  upper.joint.name = "shoulder";
  upper.joint.axes = {Trans({1, 0, 0}, 0), Rot({0, 0, 1}, 1)};
  Segment fore;
  fore.name = "fore";
  fore.parent = 0;
  fore.joint.name = "elbow";
  fore.joint.parent_offset.translation = {0.3, 0, 0};
  // Coupled slide of 0.01 m per radian along x of the parent joint frame.
  fore.joint.axes = {Rot({0, 0, 1}, 2), Trans({1, 0, 0}, 2, CoordinateFunction::Linear(0.01, 0))};
  m.segments = {upper, fore};
  m.markers = {{"elbow_m", 0, {0.3, 0, 0}}, {"hand", 1, {0.25, 0, 0}}, {"fixed", -1, {1, 2, 3}}};
  m.Validate();
  return m;
}

TEST(Kinematics, TwoLinkArmClosedForm) {
  const Model m = TwoLinkArm();
  const double q[3] = {0.1, kPi / 2, -kPi / 2};
  const Eigen::Matrix3Xd x = ComputeMarkerPositions(m, q);
  // Elbow at (0.1, 0.3); forearm slides by 0.01·(−π/2) along the upper arm's x (world y), then
  // points back along world x.
  EXPECT_NEAR(x(0, 0), 0.1, 1e-15);
  EXPECT_NEAR(x(1, 0), 0.3, 1e-15);
  EXPECT_NEAR(x(0, 1), 0.1 + 0.25, 1e-15);
  EXPECT_NEAR(x(1, 1), 0.3 - 0.01 * kPi / 2, 1e-15);
  EXPECT_EQ(x.col(2), Eigen::Vector3d(1, 2, 3));
}

TEST(Kinematics, AnalyticJacobianMatchesAutoDiff) {
  Model m = TwoLinkArm();
  // Add a 3-rotation joint with a spline coupling and offsets to exercise every path.
  m.coordinates.push_back({"wrist_a", Coordinate::Type::kRotational});
  m.coordinates.push_back({"wrist_b", Coordinate::Type::kRotational});
  Segment hand;
  hand.name = "hand_seg";
  hand.parent = 1;
  hand.joint.parent_offset.translation = {0.25, 0.01, -0.02};
  hand.joint.parent_offset.rotation = RotationFromBodyFixedXyz({0.1, -0.2, 0.3});
  hand.joint.child_offset.translation = {-0.01, 0.02, 0.0};
  hand.joint.child_offset.rotation = RotationFromBodyFixedXyz({-0.3, 0.2, 0.1});
  hand.joint.axes = {
      Rot({1, 0, 0}, 3), Rot({0, 1, 1}, 4),
      Rot({0, 0, 1}, 3,
          CoordinateFunction::SimmSpline({-2, -1, 0, 1, 2}, {0.3, -0.1, 0, 0.2, 0.5})),
      Trans({0, 1, 0}, 4,
            CoordinateFunction::Multiplier(
                0.5, CoordinateFunction::NaturalCubicSpline({-1, 0, 1.5}, {0, 0.02, 0.01})))};
  m.segments.push_back(hand);
  m.markers.push_back({"finger", 2, {0.05, 0.02, 0.01}});
  m.Validate();

  Eigen::VectorXd q(5);
  q << 0.05, 0.4, -0.7, 0.3, -0.2;
  Kinematics kin(m);
  const std::vector<int> which = {0, 1, 2, 3};
  Eigen::Matrix3Xd pos;
  Eigen::MatrixXd jac;
  kin.Evaluate(q, which, &pos, &jac);

  using Jet = ceres::Jet<double, 5>;
  Jet qj[5];
  for (int i = 0; i < 5; ++i) qj[i] = Jet(q[i], i);
  const auto xj = ComputeMarkerPositions(m, qj);
  for (int i = 0; i < 4; ++i) {
    for (int r = 0; r < 3; ++r) {
      EXPECT_NEAR(pos(r, i), xj(r, i).a, 1e-14);
      for (int c = 0; c < 5; ++c) {
        EXPECT_NEAR(jac(3 * i + r, c), xj(r, i).v[c], 1e-12) << "marker " << i << " row " << r;
      }
    }
  }
}

TEST(CoordinateFunction, SplinesInterpolateAndReproduceCubics) {
  // A cubic is reproduced exactly by the FMM spline (its end conditions are exact for cubics).
  std::vector<double> x = {-1.0, -0.3, 0.2, 0.9, 1.4, 2.0};
  std::vector<double> y;
  auto cubic = [](double t) { return 0.5 - t + 0.3 * t * t - 0.2 * t * t * t; };
  for (double t : x) y.push_back(cubic(t));
  const auto simm = CoordinateFunction::SimmSpline(x, y);
  for (double t = -0.99; t < 1.99; t += 0.05) EXPECT_NEAR(simm(t), cubic(t), 1e-12);
  // Natural spline: interpolates, zero curvature at the ends, linear continuation.
  const auto nat = CoordinateFunction::NaturalCubicSpline(x, y);
  for (std::size_t i = 0; i < x.size(); ++i) EXPECT_NEAR(nat(x[i]), y[i], 1e-14);
  double v0, d0, v1, d1;
  nat.Evaluate(2.0, &v0, &d0);
  nat.Evaluate(3.0, &v1, &d1);
  EXPECT_NEAR(v1 - v0, d0, 1e-12);
  EXPECT_NEAR(d1, d0, 1e-15);
  // Second derivative at the left end ≈ 0 (finite differences of the derivative).
  double va, da, vb, db;
  nat.Evaluate(-1.0 + 1e-6, &va, &da);
  nat.Evaluate(-1.0 + 2e-6, &vb, &db);
  EXPECT_NEAR((db - da) / 1e-6, 0.0, 1e-4);
  EXPECT_THROW(CoordinateFunction::SimmSpline({0, 0}, {1, 2}), kt::Error);
  EXPECT_THROW(CoordinateFunction::NaturalCubicSpline({0, 1}, {1}), kt::Error);
}

TEST(Model, ValidateRejectsBrokenModels) {
  Model m = TwoLinkArm();
  Model bad = m;
  bad.segments[1].parent = 1;
  EXPECT_THROW(bad.Validate("x.toml"), kt::Error);
  bad = m;
  bad.markers[1].name = "elbow_m";
  EXPECT_THROW(bad.Validate(), kt::Error);
  bad = m;
  bad.segments[0].joint.axes[0].axis = {1, 1, 0};
  EXPECT_THROW(bad.Validate(), kt::Error);
}

TEST(Model, BodyFixedXyzRoundTrip) {
  const Eigen::Vector3d a(0.3, -1.2, 2.5);
  const Eigen::Matrix3d r = RotationFromBodyFixedXyz(a);
  EXPECT_NEAR((BodyFixedXyzFromRotation(r) - a).norm(), 0.0, 1e-12);
  // R = Rx·Ry·Rz.
  const Eigen::Matrix3d expect = (Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()) *
                                  Eigen::AngleAxisd(-1.2, Eigen::Vector3d::UnitY()) *
                                  Eigen::AngleAxisd(2.5, Eigen::Vector3d::UnitZ()))
                                     .toRotationMatrix();
  EXPECT_NEAR((r - expect).norm(), 0.0, 1e-15);
}

TEST(Model, TagLandmarks) {
  Model m = TwoLinkArm();
  TagAttachment t;
  t.id = 7;
  t.segment = 1;
  t.size_m = 0.04;
  t.pose.translation = {0.1, 0.0, 0.02};
  m.tags.push_back(t);
  EXPECT_EQ(m.AddTagLandmarkMarkers(), 5);
  EXPECT_EQ(m.AddTagLandmarkMarkers(), 0);
  const int c2 = m.FindMarker("fore_7_2");
  ASSERT_GE(c2, 0);
  EXPECT_NEAR((m.markers[c2].location - Eigen::Vector3d(0.12, 0.02, 0.02)).norm(), 0, 1e-15);
}

}  // namespace
}  // namespace kt::skeleton
