#include "kinetrace/skeleton/model_toml.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/skeleton/builtin_model.h"
#include "kinetrace/skeleton/coordinate_function.h"
#include "kinetrace/skeleton/kinematics.h"
#include "kinetrace/skeleton/model.h"
#include "test_support.h"

namespace kt::skeleton {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// |a − b| ≤ tol·max(1, |a|, |b|); exact equality for infinities.
bool Near(double a, double b, double tol) {
  if (a == b) return true;
  return std::abs(a - b) <= tol * std::max({1.0, std::abs(a), std::abs(b)});
}

void ExpectFunctionsNear(const CoordinateFunction& a, const CoordinateFunction& b, double tol,
                         const std::string& where) {
  ASSERT_EQ(a.type(), b.type()) << where;
  using T = CoordinateFunction::Type;
  switch (a.type()) {
    case T::kConstant:
      EXPECT_TRUE(Near(a.constant(), b.constant(), tol)) << where;
      break;
    case T::kLinear:
      EXPECT_TRUE(Near(a.slope(), b.slope(), tol)) << where;
      EXPECT_TRUE(Near(a.intercept(), b.intercept(), tol)) << where;
      break;
    case T::kPolynomial:
      ASSERT_EQ(a.coefficients().size(), b.coefficients().size()) << where;
      for (std::size_t k = 0; k < a.coefficients().size(); ++k) {
        EXPECT_TRUE(Near(a.coefficients()[k], b.coefficients()[k], tol)) << where << " c" << k;
      }
      break;
    case T::kNaturalCubicSpline:
    case T::kSimmSpline:
      ASSERT_EQ(a.knots_x().size(), b.knots_x().size()) << where;
      for (std::size_t k = 0; k < a.knots_x().size(); ++k) {
        EXPECT_TRUE(Near(a.knots_x()[k], b.knots_x()[k], tol)) << where << " x" << k;
        EXPECT_TRUE(Near(a.knots_y()[k], b.knots_y()[k], tol)) << where << " y" << k;
      }
      break;
    case T::kMultiplier:
      EXPECT_TRUE(Near(a.scale(), b.scale(), tol)) << where;
      ExpectFunctionsNear(a.inner(), b.inner(), tol, where + " inner");
      break;
  }
  // The values agree too (spline coefficients are recomputed from the knots).
  for (double q : {-2.0, -0.3, 0.0, 0.4, 1.7}) {
    EXPECT_TRUE(Near(a(q), b(q), 1e3 * tol)) << where << " at q = " << q;
  }
}

void ExpectTransformsNear(const RigidTransform& a, const RigidTransform& b, double tol,
                          const std::string& where) {
  EXPECT_LE((a.rotation - b.rotation).cwiseAbs().maxCoeff(), tol) << where;
  EXPECT_LE((a.translation - b.translation).cwiseAbs().maxCoeff(), tol) << where;
}

// Every field of the two models agrees within `tol`.
void ExpectModelsNear(const Model& a, const Model& b, double tol) {
  EXPECT_EQ(a.name, b.name);
  ASSERT_EQ(a.coordinates.size(), b.coordinates.size());
  for (std::size_t i = 0; i < a.coordinates.size(); ++i) {
    const Coordinate &x = a.coordinates[i], &y = b.coordinates[i];
    EXPECT_EQ(x.name, y.name);
    EXPECT_EQ(x.type, y.type) << x.name;
    EXPECT_TRUE(Near(x.default_value, y.default_value, tol)) << x.name;
    EXPECT_TRUE(Near(x.range_min, y.range_min, tol)) << x.name;
    EXPECT_TRUE(Near(x.range_max, y.range_max, tol)) << x.name;
    EXPECT_EQ(x.clamped, y.clamped) << x.name;
    EXPECT_EQ(x.locked, y.locked) << x.name;
  }
  ASSERT_EQ(a.segments.size(), b.segments.size());
  for (std::size_t i = 0; i < a.segments.size(); ++i) {
    const Segment &x = a.segments[i], &y = b.segments[i];
    EXPECT_EQ(x.name, y.name);
    EXPECT_EQ(x.parent, y.parent) << x.name;
    EXPECT_TRUE(Near(x.mass_kg, y.mass_kg, tol)) << x.name;
    EXPECT_EQ(x.joint.name, y.joint.name) << x.name;
    EXPECT_EQ(x.joint.type, y.joint.type) << x.name;
    ExpectTransformsNear(x.joint.parent_offset, y.joint.parent_offset, tol, x.name + " parent");
    ExpectTransformsNear(x.joint.child_offset, y.joint.child_offset, tol, x.name + " child");
    ASSERT_EQ(x.joint.axes.size(), y.joint.axes.size()) << x.name;
    for (std::size_t k = 0; k < x.joint.axes.size(); ++k) {
      const JointAxis &p = x.joint.axes[k], &r = y.joint.axes[k];
      const std::string where = x.name + " axis " + std::to_string(k);
      EXPECT_EQ(p.kind, r.kind) << where;
      EXPECT_LE((p.axis - r.axis).cwiseAbs().maxCoeff(), tol) << where;
      EXPECT_EQ(p.coordinate, r.coordinate) << where;
      ExpectFunctionsNear(p.function, r.function, tol, where);
    }
  }
  ASSERT_EQ(a.markers.size(), b.markers.size());
  for (std::size_t i = 0; i < a.markers.size(); ++i) {
    const Marker &x = a.markers[i], &y = b.markers[i];
    EXPECT_EQ(x.name, y.name);
    EXPECT_EQ(x.segment, y.segment) << x.name;
    EXPECT_LE((x.location - y.location).cwiseAbs().maxCoeff(), tol) << x.name;
    EXPECT_TRUE(Near(x.weight, y.weight, tol)) << x.name;
    EXPECT_EQ(x.fixed, y.fixed) << x.name;
  }
  ASSERT_EQ(a.tags.size(), b.tags.size());
  for (std::size_t i = 0; i < a.tags.size(); ++i) {
    const TagAttachment &x = a.tags[i], &y = b.tags[i];
    EXPECT_EQ(x.id, y.id);
    EXPECT_EQ(x.family, y.family);
    EXPECT_EQ(x.segment, y.segment);
    EXPECT_TRUE(Near(x.size_m, y.size_m, tol));
    ExpectTransformsNear(x.pose, y.pose, tol, "tag " + std::to_string(x.id));
  }
}

// The 1-based line of `text` holding `needle` (its first or last occurrence).
std::int64_t LineOf(const std::string& text, const std::string& needle, bool last = false) {
  const std::size_t at = last ? text.rfind(needle) : text.find(needle);
  EXPECT_NE(at, std::string::npos) << needle;
  std::int64_t line = 1;
  for (std::size_t i = 0; i < at && i < text.size(); ++i) line += text[i] == '\n';
  return line;
}

// A hip (pin about z, 1 m above the ground) and a knee whose joint frame is turned 90° about y,
// with a coupled slide along x of 1 mm per degree of knee angle + 10 mm. The same model is
// written in metres and in millimetres.
const char* kLegMetres = R"(# a two-segment leg
[model]
name = "leg"
length_unit = "m"

[[coordinate]]
name = "hip"
type = "rotational"
default = 10
range = [-30, 120]
clamped = true

[[coordinate]]
name = "knee"
range = [-120.0, 10.0]
clamped = true
locked = false

[[coordinate]]
name = "slide"
type = "translational"
default = 0.25
range = [-1, 1]

[[segment]]
name = "thigh"
parent = "ground"
mass_kg = 7.5
[segment.joint]
name = "hip_joint"
type = "pin"
coordinates = ["hip"]
parent_offset = { translation = [0, 1, 0] }

[[segment]]
name = "shank"
parent = "thigh"
[segment.joint]
name = "knee_joint"
parent_offset = { translation = [0, -0.4, 0], rotation_xyz_deg = [0, 90, 0] }
[[segment.joint.axis]]
kind = "rotation"
axis = [0, 0, 2]
coordinate = "knee"
[[segment.joint.axis]]
kind = "translation"
axis = [1, 0, 0]
coordinate = "knee"
function = { type = "linear", slope = 0.001, intercept = 0.01 }

[[segment]]
name = "block"
parent = "shank"
[segment.joint]
type = "free"
coordinates = ["hip", "knee", "hip", "slide", "slide", "slide"]

[[marker]]
name = "ankle"
segment = "shank"
location = [0, -0.4, 0]
weight = 2

[[marker]]
name = "origin"
segment = "ground"
location = [0.1, 0.2, 0.3]
fixed = true

[[tag]]
id = 7
segment = "thigh"
size = 0.06
translation = [0.05, -0.2, 0]
rotation_xyz_deg = [0, -90, 0]
)";

const char* kLegMillimetres = R"(
[model]
name = "leg"
length_unit = "mm"
[[coordinate]]
name = "hip"
default = 10
range = [-30, 120]
clamped = true
[[coordinate]]
name = "knee"
range = [-120, 10]
clamped = true
[[coordinate]]
name = "slide"
type = "translational"
default = 250
range = [-1000, 1000]
[[segment]]
name = "thigh"
parent = "ground"
mass_kg = 7.5
joint = { name = "hip_joint", type = "pin", coordinates = ["hip"], parent_offset = { translation = [0, 1000, 0] } }
[[segment]]
name = "shank"
parent = "thigh"
[segment.joint]
name = "knee_joint"
parent_offset = { translation = [0, -400, 0], rotation_xyz_deg = [0, 90, 0] }
axis = [ { kind = "rotation", axis = [0, 0, 1], coordinate = "knee" },
         { kind = "translation", axis = [1, 0, 0], coordinate = "knee", function = { slope = 1, intercept = 10 } } ]
[[segment]]
name = "block"
parent = "shank"
[segment.joint]
type = "free"
coordinates = ["hip", "knee", "hip", "slide", "slide", "slide"]
[[marker]]
name = "ankle"
segment = "shank"
location = [0, -400, 0]
weight = 2.0
[[marker]]
name = "origin"
segment = "ground"
location = [100, 200, 300]
fixed = true
[[tag]]
id = 7
family = "tag36h11"
segment = "thigh"
size = 60
translation = [50, -200, 0]
rotation_xyz_deg = [0, -90, 0]
)";

TEST(ModelToml, HandWrittenModelParsesToTheExpectedModel) {
  const Model m = ParseModelToml(kLegMetres, "leg.toml");
  EXPECT_EQ(m.name, "leg");
  ASSERT_EQ(m.coordinates.size(), 3u);
  EXPECT_EQ(m.coordinates[0].type, Coordinate::Type::kRotational);
  EXPECT_NEAR(m.coordinates[0].default_value, 10 * kDeg, 1e-15);
  EXPECT_NEAR(m.coordinates[0].range_min, -30 * kDeg, 1e-15);
  EXPECT_NEAR(m.coordinates[0].range_max, 120 * kDeg, 1e-15);
  EXPECT_TRUE(m.coordinates[0].clamped);
  EXPECT_FALSE(m.coordinates[1].locked);
  EXPECT_EQ(m.coordinates[2].type, Coordinate::Type::kTranslational);
  EXPECT_EQ(m.coordinates[2].default_value, 0.25);
  EXPECT_FALSE(m.coordinates[2].clamped);

  ASSERT_EQ(m.segments.size(), 3u);
  const Segment& thigh = m.segments[0];
  EXPECT_EQ(thigh.parent, -1);
  EXPECT_EQ(thigh.mass_kg, 7.5);
  EXPECT_EQ(thigh.joint.name, "hip_joint");
  EXPECT_EQ(thigh.joint.type, "pin");
  ASSERT_EQ(thigh.joint.axes.size(), 1u);
  EXPECT_EQ(thigh.joint.axes[0].axis, Eigen::Vector3d::UnitZ());
  EXPECT_EQ(thigh.joint.axes[0].coordinate, 0);
  EXPECT_EQ(thigh.joint.parent_offset.translation, Eigen::Vector3d(0, 1, 0));

  const Segment& shank = m.segments[1];
  EXPECT_EQ(shank.parent, 0);
  EXPECT_EQ(shank.joint.type, "custom");
  ASSERT_EQ(shank.joint.axes.size(), 2u);
  EXPECT_EQ(shank.joint.axes[0].axis, Eigen::Vector3d::UnitZ());  // normalised from [0, 0, 2]
  EXPECT_EQ(shank.joint.axes[0].function.type(), CoordinateFunction::Type::kLinear);
  EXPECT_NEAR(shank.joint.axes[0].function.slope(), 1.0, 1e-15);
  EXPECT_EQ(shank.joint.axes[1].kind, JointAxis::Kind::kTranslation);
  // 0.001 m per degree = 0.001·180/π m per radian.
  EXPECT_NEAR(shank.joint.axes[1].function.slope(), 0.001 / kDeg, 1e-15);
  EXPECT_NEAR(shank.joint.axes[1].function.intercept(), 0.01, 1e-17);
  const Eigen::Matrix3d ry90 = (Eigen::Matrix3d() << 0, 0, 1, 0, 1, 0, -1, 0, 0).finished();
  EXPECT_LE((shank.joint.parent_offset.rotation - ry90).cwiseAbs().maxCoeff(), 1e-15);

  const Segment& block = m.segments[2];
  EXPECT_EQ(block.joint.type, "free");
  ASSERT_EQ(block.joint.axes.size(), 6u);
  EXPECT_EQ(block.joint.axes[1].axis, Eigen::Vector3d::UnitY());
  EXPECT_EQ(block.joint.axes[1].coordinate, 1);
  EXPECT_EQ(block.joint.axes[4].kind, JointAxis::Kind::kTranslation);
  EXPECT_EQ(block.joint.axes[4].axis, Eigen::Vector3d::UnitY());

  ASSERT_EQ(m.markers.size(), 2u);
  EXPECT_EQ(m.markers[0].weight, 2.0);
  EXPECT_EQ(m.markers[1].segment, -1);
  EXPECT_TRUE(m.markers[1].fixed);
  ASSERT_EQ(m.tags.size(), 1u);
  EXPECT_EQ(m.tags[0].id, 7);
  EXPECT_EQ(m.tags[0].family, "tag36h11");
  EXPECT_EQ(m.tags[0].size_m, 0.06);
}

TEST(ModelToml, MarkerPositionMatchesClosedForm) {
  const Model m = ParseModelToml(kLegMetres, "leg.toml");
  const double h = 30 * kDeg, k = -60 * kDeg;
  const double q[3] = {h, k, 0.0};
  const Eigen::Matrix3Xd x = ComputeMarkerPositions(m, q);
  // In the knee joint frame: Rz(k)·(0, −0.4, 0) + d·x with d = 0.001·k[deg] + 0.01; turned by
  // Ry(90°): (x, y, z) → (z, y, −x); shifted 0.4 m down the thigh; turned by Rz(h); lifted 1 m.
  const double d = 0.001 * (-60.0) + 0.01;
  const double a = 0.0, b = -0.4 - 0.4 * std::cos(k), c = -(0.4 * std::sin(k) + d);
  const Eigen::Vector3d expected(a * std::cos(h) - b * std::sin(h),
                                 a * std::sin(h) + b * std::cos(h) + 1.0, c);
  EXPECT_LE((x.col(0) - expected).norm(), 1e-15);
  EXPECT_EQ(x.col(1), Eigen::Vector3d(0.1, 0.2, 0.3));
}

TEST(ModelToml, MillimetresAndMetresGiveTheSameModel) {
  const Model m = ParseModelToml(kLegMetres, "leg.toml");
  const Model mm = ParseModelToml(kLegMillimetres, "leg_mm.toml");
  ExpectModelsNear(m, mm, 1e-15);
  // The knee slide slope stated as 1 mm/° is the same 0.001·180/π m/rad.
  EXPECT_NEAR(mm.segments[1].joint.axes[1].function.slope(), 0.001 / kDeg, 1e-15);
}

TEST(ModelToml, HandWrittenModelRoundTrips) {
  const Model m = ParseModelToml(kLegMetres, "leg.toml");
  const std::string text = SerializeModelToml(m);
  EXPECT_NE(text.find("type = \"pin\""), std::string::npos) << text;
  EXPECT_NE(text.find("type = \"free\""), std::string::npos) << text;
  ExpectModelsNear(m, ParseModelToml(text, "again.toml"), 1e-12);
}

TEST(ModelToml, BuiltinModelRoundTripsThroughAFile) {
  const Model m = BuiltinLowerBodyModel();
  const kt::testing::TempDir dir;
  const std::string path = dir.file("builtin.toml");
  WriteModelToml(m, path);
  const Model back = ReadModelToml(path);
  ExpectModelsNear(m, back, 1e-12);
  // The tag landmarks are regenerated from the tags, not listed.
  const std::string text = SerializeModelToml(m);
  EXPECT_NE(text.find("tag_landmark_markers = true"), std::string::npos);
  EXPECT_EQ(text.find("[[marker]]"), std::string::npos);
  // Ranges in degrees are written as the numbers they were made from.
  EXPECT_NE(text.find("range = [-120.0, 10.0]"), std::string::npos);
  // Rotations may move by an ulp per round trip; a second one stays within the tolerance.
  ExpectModelsNear(m, ParseModelToml(SerializeModelToml(back), "again.toml"), 1e-12);
}

// Everything the OpenSim importer can produce: every function type (also nested), coupled
// coordinates, axes without a coordinate (constant), OpenSim joint type names, a weld, offsets
// at gimbal lock, unbounded ranges, markers fixed in ground.
Model EveryFeatureModel() {
  Model m;
  m.name = "every \"feature\"";
  Coordinate c;
  c.name = "rot";
  c.default_value = 0.3;
  c.range_min = -2.0;
  c.range_max = 2.5;
  c.clamped = true;
  m.coordinates.push_back(c);
  c = Coordinate();
  c.name = "trans";
  c.type = Coordinate::Type::kTranslational;
  c.default_value = -0.012;
  c.locked = true;
  m.coordinates.push_back(c);
  c = Coordinate();
  c.name = "coupled";
  c.type = Coordinate::Type::kCoupled;
  c.range_min = -std::numeric_limits<double>::infinity();
  c.range_max = 3.0;
  m.coordinates.push_back(c);

  using F = CoordinateFunction;
  Segment a;
  a.name = "a";
  a.mass_kg = 1.25;
  a.joint.name = "ja";
  a.joint.type = "CustomJoint";
  a.joint.parent_offset.translation = {0.1, -0.2, 0.3};
  a.joint.parent_offset.rotation = RotationFromBodyFixedXyz({0.3, std::numbers::pi / 2, -0.2});
  a.joint.child_offset.rotation = RotationFromBodyFixedXyz({-1.0, 0.7, 2.9});
  a.joint.child_offset.translation = {-0.01, 0.0, 1e-9};
  a.joint.axes = {
      {JointAxis::Kind::kRotation, Eigen::Vector3d(1, 2, 3).normalized(), 0,
       F::SimmSpline({-2.0, -1.0, 0.0, 0.5, 2.0}, {0.1, -0.3, 0.0, 0.2, 0.9})},
      {JointAxis::Kind::kRotation, Eigen::Vector3d::UnitY(), 2,
       F::NaturalCubicSpline({-1.0, 0.0, 1.0}, {0.0, 0.5, 0.2})},
      {JointAxis::Kind::kRotation, Eigen::Vector3d::UnitZ(), -1, F::Constant(0.25)},
      {JointAxis::Kind::kTranslation, Eigen::Vector3d::UnitX(), 0,
       F::Multiplier(0.96, F::SimmSpline({-2.0, 0.0, 2.0}, {-0.004, 0.0, 0.003}))},
      {JointAxis::Kind::kTranslation, Eigen::Vector3d::UnitY(), 1,
       F::Polynomial({0.5, -0.25, 2.0, 0.001})},
      {JointAxis::Kind::kTranslation, Eigen::Vector3d::UnitZ(), -1,
       F::Multiplier(2.0, F::Constant(-0.03))},
  };
  m.segments.push_back(a);
  Segment b;
  b.name = "b";
  b.parent = 0;
  b.joint.name = "jb";
  b.joint.type = "PinJoint";
  b.joint.axes = {
      {JointAxis::Kind::kRotation, Eigen::Vector3d::UnitZ(), 0, F()},
      {JointAxis::Kind::kRotation, Eigen::Vector3d::UnitX(), 2, F::Linear(0.5, 0.1)},
      {JointAxis::Kind::kTranslation, Eigen::Vector3d::UnitX(), 2,
       F::Multiplier(-1.5, F::Multiplier(0.5, F::Polynomial({0.02})))},
      {JointAxis::Kind::kTranslation, Eigen::Vector3d::UnitZ(), 1, F()},
      {JointAxis::Kind::kTranslation, Eigen::Vector3d::UnitY(), 0, F::Linear(-0.003, 0.0001)},
      {JointAxis::Kind::kRotation, Eigen::Vector3d::UnitY(), 1, F::Constant(0.1)}};
  m.segments.push_back(b);
  Segment w;
  w.name = "w";
  w.parent = 1;
  w.joint.name = "weld";
  w.joint.type = "WeldJoint";
  w.joint.parent_offset.translation = {0.0, 0.05, 0.0};
  m.segments.push_back(w);
  m.markers = {{"m1", 0, {0.01, 0.02, -0.03}, 1.0, false},
               {"m2", 1, {1.0 / 3.0, 0.0, 0.0}, 0.0, true},
               {"g", -1, {1.0, 2.0, 3.0}, 10.0, false}};
  TagAttachment t;
  t.id = 12;
  t.family = "tag25h9";
  t.segment = 2;
  t.size_m = 0.035;
  t.pose.translation = {0.01, 0.02, 0.03};
  t.pose.rotation = RotationFromBodyFixedXyz({0.1, -std::numbers::pi / 2, 0.4});
  m.tags.push_back(t);
  t.id = 0;
  t.family = "tag36h11";
  t.segment = 0;
  t.pose.rotation = RotationFromBodyFixedXyz({3.0, 0.2, -3.1});
  m.tags.push_back(t);
  m.Validate();
  return m;
}

TEST(ModelToml, EveryFeatureRoundTrips) {
  const Model m = EveryFeatureModel();
  const std::string text = SerializeModelToml(m);
  const Model back = ParseModelToml(text, "every.toml");
  ExpectModelsNear(m, back, 1e-12);
  // Gimbal-locked frames are written as matrices.
  EXPECT_NE(text.find("rotation_matrix"), std::string::npos);
  // The same forward kinematics at a pose away from zero.
  const double q[3] = {0.7, -0.02, 0.4};
  EXPECT_LE((ComputeMarkerPositions(m, q) - ComputeMarkerPositions(back, q)).cwiseAbs().maxCoeff(),
            1e-12);
  // Converted values read back bit for bit and are written as short as possible.
  EXPECT_EQ(back.coordinates[0].range_min, m.coordinates[0].range_min);
  EXPECT_EQ(back.segments[0].joint.axes[0].function.knots_x()[1], -1.0);
  EXPECT_EQ(back.segments[1].joint.axes[4].function.slope(), -0.003);
  EXPECT_NE(text.find("slope = 28.64788975654116,"), std::string::npos);
  // A second round trip stays within the tolerance.
  ExpectModelsNear(m, ParseModelToml(SerializeModelToml(back), "every2.toml"), 1e-12);
}

// ---- errors ----

struct BadCase {
  std::string name;
  std::string text;
  std::string line_of;  // the line holding this text is where the error must point
  std::string message;  // a part of the message
  bool last = false;    // the last occurrence of line_of instead of the first
};

// A valid base to mutate.
const std::string kBase = R"([model]
length_unit = "m"
[[coordinate]]
name = "q"
[[segment]]
name = "s"
parent = "ground"
[segment.joint]
type = "pin"
coordinates = ["q"]
[[marker]]
name = "m"
segment = "s"
)";

std::string Replace(std::string text, const std::string& from, const std::string& to) {
  const std::size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return text.replace(at, from.size(), to);
}

TEST(ModelToml, BaseIsValid) { EXPECT_NO_THROW(ParseModelToml(kBase, "base.toml")); }

TEST(ModelToml, ErrorsNameTheFileAndLine) {
  const std::vector<BadCase> cases = {
      {"unknown key", Replace(kBase, "parent = \"ground\"", "parent = \"ground\"\nmas_kg = 3"),
       "mas_kg", "unknown key 'mas_kg'"},
      {"unknown top-level table", kBase + "[[segmnet]]\nname = \"x\"\n", "[[segmnet]]",
       "unknown key 'segmnet'"},
      {"bad unit", Replace(kBase, "\"m\"", "\"furlong\""), "furlong", "length_unit"},
      {"unknown parent", Replace(kBase, "\"ground\"", "\"pelvis\""), "pelvis",
       "unknown parent segment 'pelvis'"},
      {"unknown coordinate", Replace(kBase, "[\"q\"]", "[\"knee\"]"), "knee",
       "unknown coordinate 'knee'"},
      {"unknown axis coordinate",
       Replace(kBase, "type = \"pin\"\ncoordinates = [\"q\"]",
               "[[segment.joint.axis]]\nkind = \"rotation\"\naxis = [0, 0, 1]\ncoordinate = "
               "\"qq\""),
       "\"qq\"", "unknown coordinate 'qq'"},
      {"duplicate segment", kBase + "[[segment]]\nname = \"s\"\nparent = \"ground\"\n",
       "[[segment]]", "duplicate segment name 's'", true},
      {"duplicate coordinate",
       Replace(kBase, "[[segment]]", "[[coordinate]]\nname = \"q\"\n[[segment]]"), "[[coordinate]]",
       "duplicate coordinate name 'q'", true},
      {"duplicate marker", kBase + "[[marker]]\nname = \"m\"\nsegment = \"s\"\n", "[[marker]]",
       "duplicate marker name 'm'", true},
      {"name not a string", Replace(kBase, "name = \"q\"", "name = 5"), "name = 5",
       "must be a string"},
      {"range not numbers", Replace(kBase, "name = \"q\"", "name = \"q\"\nrange = [\"a\", 1]"),
       "range", "must be a number"},
      {"range of 3", Replace(kBase, "name = \"q\"", "name = \"q\"\nrange = [0, 1, 2]"), "range",
       "must have 2 values"},
      {"bool not a bool", Replace(kBase, "name = \"q\"", "name = \"q\"\nclamped = \"yes\""),
       "clamped", "true or false"},
      {"coordinate type", Replace(kBase, "name = \"q\"", "name = \"q\"\ntype = \"angular\""),
       "angular", "rotational, translational or coupled"},
      {"joint type", Replace(kBase, "\"pin\"", "\"hinge\""), "hinge", "unknown type 'hinge'"},
      {"pin needs 1 coordinate", Replace(kBase, "[\"q\"]", "[\"q\", \"q\"]"), "coordinates",
       "needs 1 coordinates"},
      {"malformed toml", Replace(kBase, "segment = \"s\"", "segment = \"s"), "segment = \"s\n",
       "malformed TOML"},
      {"axis without coordinate needs a constant",
       Replace(kBase, "type = \"pin\"\ncoordinates = [\"q\"]",
               "[[segment.joint.axis]]\nkind = \"translation\"\naxis = [1, 0, 0]"),
       "[[segment.joint.axis]]", "constant function"},
      {"spline knots not increasing",
       Replace(kBase, "type = \"pin\"\ncoordinates = [\"q\"]",
               "[[segment.joint.axis]]\nkind = \"rotation\"\naxis = [1, 0, 0]\ncoordinate = "
               "\"q\"\nfunction = { type = \"simm_spline\", x = [0, 0], y = [1, 2] }"),
       "simm_spline", "strictly"},
      {"unknown function key",
       Replace(kBase, "type = \"pin\"\ncoordinates = [\"q\"]",
               "[[segment.joint.axis]]\nkind = \"rotation\"\naxis = [1, 0, 0]\ncoordinate = "
               "\"q\"\nfunction = { type = \"linear\", slop = 2 }"),
       "slop", "unknown key 'slop'"},
      {"zero axis",
       Replace(kBase, "type = \"pin\"\ncoordinates = [\"q\"]",
               "[[segment.joint.axis]]\nkind = \"rotation\"\naxis = [0, 0, 0]\ncoordinate = "
               "\"q\""),
       "axis = [0, 0, 0]", "non-zero"},
      {"marker on unknown segment", Replace(kBase, "segment = \"s\"", "segment = \"t\""),
       "segment = \"t\"", "unknown segment 't'"},
      {"negative tag size", kBase + "[[tag]]\nid = 1\nsegment = \"s\"\nsize = -0.05\n",
       "size = -0.05", "size must be positive"},
      {"tag id not integer", kBase + "[[tag]]\nid = 1.5\nsegment = \"s\"\nsize = 0.05\n",
       "id = 1.5", "whole number"},
      {"duplicate tag id",
       kBase + "[[tag]]\nid = 1\nsegment = \"s\"\nsize = 0.05\n[[tag]]\nid = 1\nsegment = "
               "\"s\"\nsize = 0.05\n",
       "id = 1", "duplicate tag id 1", true},
      {"clamped default outside",
       Replace(kBase, "name = \"q\"",
               "name = \"q\"\ndefault = 50\nrange = [0, 10]\nclamped = true"),
       "[[coordinate]]", "outside its clamped range"},
      {"not a rotation",
       Replace(kBase, "coordinates = [\"q\"]",
               "coordinates = [\"q\"]\nparent_offset = { rotation_matrix = [[1, 0, 0], [0, 2, 0], "
               "[0, 0, 1]] }"),
       "rotation_matrix", "not a rotation"},
      {"deeply nested multiplier",
       Replace(
           kBase, "type = \"pin\"\ncoordinates = [\"q\"]",
           "[[segment.joint.axis]]\nkind = \"rotation\"\naxis = [1, 0, 0]\ncoordinate = "
           "\"q\"\nfunction = " +
               [] {
                 std::string f = "{ type = \"constant\", value = 1 }";
                 for (int i = 0; i < 20; ++i) {
                   f = "{ type = \"multiplier\", scale = 1, function = " + f + " }";
                 }
                 return f;
               }()),
       "function =", "nested too deeply"},
  };
  for (const BadCase& c : cases) {
    SCOPED_TRACE(c.name);
    try {
      ParseModelToml(c.text, "bad.toml");
      ADD_FAILURE() << "no error for:\n" << c.text;
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), Error::Kind::kBadInput) << e.what();
      EXPECT_EQ(e.file(), "bad.toml");
      EXPECT_NE(e.message().find(c.message), std::string::npos) << e.what();
      const std::int64_t line = LineOf(c.text, c.line_of, c.last);
      ASSERT_TRUE(e.line().has_value()) << e.what();
      EXPECT_EQ(*e.line(), line) << e.what();
    }
  }
}

TEST(ModelToml, MissingFileIsAnIoError) {
  try {
    ReadModelToml("/nonexistent/kinetrace/model.toml");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), Error::Kind::kIo);
  }
}

}  // namespace
}  // namespace kt::skeleton
