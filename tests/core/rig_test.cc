#include "kinetrace/core/rig.h"

#include "kinetrace/core/error.h"

#include <gtest/gtest.h>

namespace kt {
namespace {

Camera Named(const std::string& name, double fx = 500.0) {
  return Camera(name, 640, 480, fx, fx, 320.0, 240.0, 0.0, DistortionModel::kRadialTangential,
                {0, 0, 0, 0});
}

TEST(RigTest, KeepsOrderAndFindsByName) {
  const Rig rig({Named("left", 400.0), Named("right", 600.0), Named("top", 700.0)},
                LengthUnit::kMillimetre);
  ASSERT_EQ(rig.size(), 3u);
  EXPECT_EQ(rig.camera(0).name(), "left");
  EXPECT_EQ(rig.camera(2).name(), "top");
  EXPECT_EQ(rig.camera("right").fx(), 600.0);
  EXPECT_EQ(rig.IndexOf("top"), 2u);
  EXPECT_FALSE(rig.IndexOf("bottom").has_value());
  EXPECT_EQ(rig.source_unit(), LengthUnit::kMillimetre);
}

TEST(RigTest, RejectsDuplicateAndEmptyNamesAndBadIndices) {
  EXPECT_THROW(Rig({Named("a"), Named("a")}), Error);
  Rig rig;
  EXPECT_TRUE(rig.empty());
  EXPECT_THROW(rig.Add(Named("")), Error);
  rig.Add(Named("a"));
  rig.Add(Named("b"));
  EXPECT_THROW(rig.Add(Named("b")), Error);
  try {
    rig.camera(2);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), Error::Kind::kUsage);
  }
  try {
    rig.camera("zzz");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("zzz"), std::string::npos);
  }
  EXPECT_THROW(rig.set_camera(0, Named("b")), Error);  // would duplicate "b"
  rig.set_camera(0, Named("a", 900.0));                // same name: a replacement
  EXPECT_EQ(rig.camera(0).fx(), 900.0);
  EXPECT_THROW(rig.set_camera(5, Named("c")), Error);
}

}  // namespace
}  // namespace kt
