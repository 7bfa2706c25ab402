#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>

#include "kinetrace/core/axes.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/marker_trajectories.h"
#include "kinetrace/core/time_base.h"
#include "kinetrace/core/units.h"

namespace kt {
namespace {

TEST(Error, FormatsFileLineAndByte) {
  EXPECT_STREQ(Error::BadInputAtLine("a.trc", 7, "missing column").what(),
               "a.trc:7: missing column");
  EXPECT_STREQ(Error::BadInputAtByte("b.c3d", 1024, "bad key").what(),
               "b.c3d (byte 1024): bad key");
  EXPECT_EQ(Error::BadInput("x", "y").exit_code(), 3);
  EXPECT_EQ(Error::Usage("y").exit_code(), 2);
  EXPECT_EQ(Error::Io("x", "y").exit_code(), 1);
  const Error e = Error(Error::Kind::kBadInput, "bad", "", 12).WithFile("f.c3d");
  EXPECT_EQ(e.file(), "f.c3d");
  EXPECT_EQ(*e.byte_offset(), 12);
}

TEST(Units, ParseAndScale) {
  LengthUnit u;
  ASSERT_TRUE(ParseLengthUnit("mm  ", &u));
  EXPECT_EQ(u, LengthUnit::kMillimetre);
  ASSERT_TRUE(ParseLengthUnit(std::string_view("M\0\0", 3), &u));
  EXPECT_EQ(u, LengthUnit::kMetre);
  ASSERT_TRUE(ParseLengthUnit("Centimeters", &u));
  EXPECT_EQ(u, LengthUnit::kCentimetre);
  EXPECT_FALSE(ParseLengthUnit("inch", &u));
  EXPECT_DOUBLE_EQ(MetresPer(LengthUnit::kMillimetre), 1e-3);
  EXPECT_EQ(ToString(LengthUnit::kCentimetre), "cm");
}

TEST(TimeBase, ConstantAndExplicit) {
  const TimeBase c = TimeBase::Constant(50.0, 0.5);
  EXPECT_DOUBLE_EQ(c.time_s(10), 0.7);
  EXPECT_TRUE(c.is_constant());
  const TimeBase e = TimeBase::Explicit({0.0, 0.1, 0.3});
  EXPECT_FALSE(e.is_constant());
  EXPECT_DOUBLE_EQ(e.rate_hz(), 2.0 / 0.3);
  EXPECT_DOUBLE_EQ(e.time_s(2), 0.3);
  EXPECT_THROW(TimeBase::Explicit({0.0, 0.0}), Error);
  EXPECT_THROW(TimeBase::Constant(0.0), Error);
}

TEST(MarkerTrajectories, SamplesStartInvalidAndValidFractionCounts) {
  MarkerTrajectories d(4, {"A", "B"}, TimeBase::Constant(100));
  EXPECT_EQ(d.num_frames(), 4u);
  EXPECT_EQ(d.num_markers(), 2u);
  EXPECT_FALSE(d.valid(3, 1));
  EXPECT_TRUE(std::isnan(d.position(0, 0).x()));
  d.SetSample(1, 1, {1, 2, 3}, 0.001, 0b101);
  d.SetSample(2, 0, {4, 5, 6});
  EXPECT_TRUE(d.valid(1, 1));
  EXPECT_EQ(d.camera_mask(1, 1), 0b101u);
  EXPECT_DOUBLE_EQ(d.residual(1, 1), 0.001);
  EXPECT_TRUE(std::isnan(d.residual(2, 0)));
  EXPECT_DOUBLE_EQ(d.ValidFraction(), 2.0 / 8.0);
  d.SetMissing(1, 1);
  EXPECT_FALSE(d.valid(1, 1));
  EXPECT_EQ(*d.FindMarker("B"), 1u);
  EXPECT_FALSE(d.FindMarker("C").has_value());
}

TEST(Axes, ZUpToYUpIsAProperRotationMappingUpToUp) {
  const Eigen::Matrix3d R = ZUpToYUpRotation();
  EXPECT_NEAR(R.determinant(), 1.0, 1e-15);
  EXPECT_TRUE((R * R.transpose()).isIdentity(1e-15));
  EXPECT_TRUE((R * Eigen::Vector3d::UnitZ()).isApprox(Eigen::Vector3d::UnitY()));
  EXPECT_TRUE((R * Eigen::Vector3d::UnitX()).isApprox(Eigen::Vector3d::UnitX()));
  EXPECT_TRUE((YUpToZUpRotation() * R).isIdentity(1e-15));
  MarkerTrajectories d(1, {"A", "B"}, TimeBase::Constant(100));
  d.SetSample(0, 0, {1, 2, 3});
  ConvertZUpToYUp(&d);
  EXPECT_TRUE(d.position(0, 0).isApprox(Eigen::Vector3d(1, 3, -2)));
  EXPECT_TRUE(std::isnan(d.position(0, 1).x()));
  ConvertYUpToZUp(&d);
  EXPECT_TRUE(d.position(0, 0).isApprox(Eigen::Vector3d(1, 2, 3)));
}

}  // namespace
}  // namespace kt
