#include "kinetrace/skeleton/builtin_model.h"

#include <gtest/gtest.h>

#include <Eigen/SVD>
#include <cmath>
#include <map>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/skeleton/kinematics.h"
#include "kinetrace/skeleton/model.h"

namespace kt::skeleton {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

int Seg(const Model& m, const std::string& name) {
  const int s = m.FindSegment(name);
  EXPECT_GE(s, 0) << name;
  return s;
}

TEST(BuiltinModel, StructureCoordinatesAndTags) {
  BuiltinModelOptions options;
  options.first_tag_id = 100;
  const Model m = BuiltinLowerBodyModel(options);
  EXPECT_NO_THROW(m.Validate());
  const std::vector<std::string> coords = {
      "pelvis_tilt",    "pelvis_list",      "pelvis_rotation",  "pelvis_tx",
      "pelvis_ty",      "pelvis_tz",        "hip_flexion_r",    "hip_adduction_r",
      "hip_rotation_r", "knee_angle_r",     "ankle_angle_r",    "subtalar_angle_r",
      "hip_flexion_l",  "hip_adduction_l",  "hip_rotation_l",   "knee_angle_l",
      "ankle_angle_l",  "subtalar_angle_l", "lumbar_extension", "lumbar_bending",
      "lumbar_rotation"};
  ASSERT_EQ(m.coordinates.size(), coords.size());
  for (const std::string& c : coords) EXPECT_GE(m.FindCoordinate(c), 0) << c;
  for (const char* s :
       {"pelvis", "femur_r", "femur_l", "tibia_r", "tibia_l", "foot_r", "foot_l", "torso"}) {
    EXPECT_GE(m.FindSegment(s), 0) << s;
  }
  EXPECT_EQ(m.segments[Seg(m, "pelvis")].parent, -1);
  EXPECT_EQ(m.segments[Seg(m, "tibia_l")].parent, Seg(m, "femur_l"));
  EXPECT_EQ(m.segments[Seg(m, "torso")].parent, Seg(m, "pelvis"));

  const Coordinate& knee = m.coordinates[m.FindCoordinate("knee_angle_r")];
  EXPECT_TRUE(knee.clamped);
  EXPECT_NEAR(knee.range_min, -120 * kDeg, 1e-12);
  EXPECT_NEAR(knee.range_max, 10 * kDeg, 1e-12);
  for (const Coordinate& c : m.coordinates) {
    EXPECT_GE(c.default_value, c.range_min) << c.name;
    EXPECT_LE(c.default_value, c.range_max) << c.name;
    if (c.name.rfind("pelvis", 0) != 0) {
      EXPECT_TRUE(c.clamped) << c.name;
    }
  }

  // Tag counts per segment, consecutive ids, 5 landmarks each.
  std::map<std::string, int> count;
  for (std::size_t i = 0; i < m.tags.size(); ++i) {
    EXPECT_EQ(m.tags[i].id, 100 + static_cast<int>(i));
    EXPECT_EQ(m.tags[i].family, "tag36h11");
    EXPECT_EQ(m.tags[i].size_m, 0.06);
    ++count[m.segments[m.tags[i].segment].name];
  }
  EXPECT_EQ(count["pelvis"], 4);
  EXPECT_EQ(count["torso"], 4);
  for (const char* s : {"femur_r", "femur_l", "tibia_r", "tibia_l"}) EXPECT_EQ(count[s], 3) << s;
  for (const char* s : {"foot_r", "foot_l"}) EXPECT_EQ(count[s], 2) << s;
  EXPECT_EQ(m.markers.size(), 5 * m.tags.size());
  EXPECT_GE(m.FindMarker("tibia_r_" + std::to_string(m.tags[7].id) + "_c"), 0);
}

class BuiltinHeights : public ::testing::TestWithParam<double> {};

TEST_P(BuiltinHeights, FeetOnTheFloorAndTorsoTagsAtChestHeight) {
  const double H = GetParam();
  BuiltinModelOptions options;
  options.height_m = H;
  const Model m = BuiltinLowerBodyModel(options);
  const Eigen::VectorXd q = m.DefaultCoordinates();
  for (int i = 0; i < q.size(); ++i) {
    if (m.coordinates[i].name != "pelvis_ty") {
      EXPECT_EQ(q[i], 0.0) << m.coordinates[i].name;
    }
  }
  const Eigen::Matrix3Xd x = ComputeMarkerPositions(m, q.data());
  double lowest_foot = 1e9, highest_torso = -1e9, lowest_any = 1e9;
  for (std::size_t i = 0; i < m.markers.size(); ++i) {
    const std::string& seg = m.segments[m.markers[i].segment].name;
    if (seg.rfind("foot", 0) == 0) lowest_foot = std::min(lowest_foot, x(1, i));
    if (seg == "torso") highest_torso = std::max(highest_torso, x(1, i));
    lowest_any = std::min(lowest_any, x(1, i));
  }
  EXPECT_GE(lowest_foot, 0.0);
  EXPECT_LE(lowest_foot, 0.03);
  EXPECT_EQ(lowest_any, lowest_foot);
  EXPECT_GT(highest_torso, 0.6 * H);
  EXPECT_LT(highest_torso, 0.85 * H);
}

TEST_P(BuiltinHeights, TagsFaceOutwardsAndDoNotOverlap) {
  BuiltinModelOptions options;
  options.height_m = GetParam();
  const Model m = BuiltinLowerBodyModel(options);
  const Eigen::VectorXd q = m.DefaultCoordinates();
  std::vector<Pose<double>> poses;
  ComputeSegmentPoses(m, q.data(), &poses);
  auto origin = [&](const std::string& s) { return poses[Seg(m, s)].translation; };
  for (const TagAttachment& t : m.tags) {
    const std::string& seg = m.segments[t.segment].name;
    SCOPED_TRACE(seg + " tag " + std::to_string(t.id));
    const Pose<double>& p = poses[t.segment];
    const Eigen::Vector3d c = p.Apply(t.pose.translation);
    const Eigen::Vector3d normal = -(p.rotation * t.pose.rotation.col(2));
    const Eigen::Vector3d x_axis = p.rotation * t.pose.rotation.col(0);
    EXPECT_NEAR(normal.norm(), 1.0, 1e-12);
    const double side = seg.back() == 'l' ? -1.0 : 1.0;
    if (seg.rfind("foot", 0) == 0) {
      // Dorsum tags face up, lateral tags sideways out.
      const bool top = normal.y() > 0.5;
      if (top) {
        EXPECT_GT(normal.y(), 0.9);
      } else {
        EXPECT_GT(normal.z() * side, 0.99);
      }
      continue;
    }
    // The segment's long axis: joint centre to the next joint centre, or the vertical through
    // the joint centre for the pelvis and the torso.
    Eigen::Vector3d a0, dir;
    if (seg == "pelvis" || seg == "torso") {
      a0 = p.translation;
      dir = p.rotation.col(1);
    } else {
      const std::string next = seg.rfind("femur", 0) == 0 ? "tibia" : "foot";
      a0 = p.translation;
      dir = (origin(next + seg.substr(seg.size() - 2)) - a0).normalized();
    }
    Eigen::Vector3d radial = c - a0;
    radial -= radial.dot(dir) * dir;
    EXPECT_GT(radial.norm(), 0.02);  // on the skin, not inside the bone
    EXPECT_LT(radial.norm(), 0.25);
    EXPECT_GT(normal.dot(radial.normalized()), 0.9);
    // Tag x roughly horizontal in the standing pose.
    EXPECT_LT(std::abs(x_axis.y()), 0.2);
  }
  for (std::size_t i = 0; i < m.tags.size(); ++i) {
    for (std::size_t k = i + 1; k < m.tags.size(); ++k) {
      if (m.tags[i].segment != m.tags[k].segment) continue;
      EXPECT_GE((m.tags[i].pose.translation - m.tags[k].pose.translation).norm(),
                1.2 * m.tags[i].size_m)
          << m.tags[i].id << " vs " << m.tags[k].id;
    }
  }
}

TEST_P(BuiltinHeights, LeftIsTheMirrorImageOfRight) {
  BuiltinModelOptions options;
  options.height_m = GetParam();
  const Model m = BuiltinLowerBodyModel(options);
  const Eigen::VectorXd q = m.DefaultCoordinates();
  const Eigen::Matrix3Xd x = ComputeMarkerPositions(m, q.data());
  int matched = 0;
  for (std::size_t i = 0; i < m.markers.size(); ++i) {
    const std::string& seg = m.segments[m.markers[i].segment].name;
    if (seg.back() != 'r') continue;
    const Eigen::Vector3d mirrored(x(0, i), x(1, i), -x(2, i));
    double best = 1e9;
    for (std::size_t k = 0; k < m.markers.size(); ++k) {
      if (m.segments[m.markers[k].segment].name.back() == 'l') {
        best = std::min(best, (x.col(k) - mirrored).norm());
      }
    }
    EXPECT_LT(best, 1e-12) << m.markers[i].name;
    ++matched;
  }
  EXPECT_EQ(matched, 5 * 8);
}

INSTANTIATE_TEST_SUITE_P(Heights, BuiltinHeights, ::testing::Values(1.5, 1.75, 1.95));

TEST(BuiltinModel, JointSignsFollowOpenSim) {
  const Model m = BuiltinLowerBodyModel();
  const Eigen::VectorXd q0 = m.DefaultCoordinates();
  auto origin = [&](const Eigen::VectorXd& q, const std::string& s) {
    std::vector<Pose<double>> poses;
    ComputeSegmentPoses(m, q.data(), &poses);
    return Eigen::Vector3d(poses[Seg(m, s)].translation);
  };
  auto with = [&](const std::string& c, double deg) {
    Eigen::VectorXd q = q0;
    q[m.FindCoordinate(c)] = deg * kDeg;
    return q;
  };
  // Knee flexion is negative: the ankle moves backwards and up, by the closed form of a shank
  // of length 0.246 H turning about the knee.
  const double shank = 0.246 * 1.75;
  const Eigen::Vector3d a0 = origin(q0, "foot_r");
  const Eigen::Vector3d a1 = origin(with("knee_angle_r", -60), "foot_r");
  EXPECT_NEAR(a1.x() - a0.x(), -shank * std::sin(60 * kDeg), 1e-12);
  EXPECT_NEAR(a1.y() - a0.y(), shank * (1 - std::cos(60 * kDeg)), 1e-12);
  EXPECT_NEAR(a1.z(), a0.z(), 1e-12);
  // Hip flexion is positive: the knee moves forwards. Right hip adduction moves the right knee
  // medially (−Z), left hip adduction the left knee medially (+Z).
  EXPECT_GT(origin(with("hip_flexion_r", 30), "tibia_r").x(), origin(q0, "tibia_r").x() + 0.1);
  EXPECT_LT(origin(with("hip_adduction_r", 10), "tibia_r").z(), origin(q0, "tibia_r").z() - 0.05);
  EXPECT_GT(origin(with("hip_adduction_l", 10), "tibia_l").z(), origin(q0, "tibia_l").z() + 0.05);
  // Ankle dorsiflexion is positive: the toes (the dorsum tag) rise.
  const int dorsum = m.FindMarker("foot_r_" + std::to_string(m.tags[10].id) + "_c");
  ASSERT_EQ(m.segments[m.markers[dorsum].segment].name, "foot_r");
  const Eigen::VectorXd qd = with("ankle_angle_r", 20);
  EXPECT_GT(ComputeMarkerPositions(m, qd.data())(1, dorsum),
            ComputeMarkerPositions(m, q0.data())(1, dorsum) + 0.01);
  // Lumbar extension is positive: the sternum tag moves backwards.
  const int sternum = m.FindMarker("torso_" + std::to_string(m.tags[20].id) + "_c");
  const Eigen::VectorXd qe = with("lumbar_extension", 20);
  EXPECT_LT(ComputeMarkerPositions(m, qe.data())(0, sternum),
            ComputeMarkerPositions(m, q0.data())(0, sternum) - 0.02);
}

TEST(BuiltinModel, SegmentLengthsScaleWithHeight) {
  BuiltinModelOptions small, tall;
  small.height_m = 1.5;
  tall.height_m = 1.9;
  const Model a = BuiltinLowerBodyModel(small), b = BuiltinLowerBodyModel(tall);
  ASSERT_EQ(a.segments.size(), b.segments.size());
  for (std::size_t s = 0; s < a.segments.size(); ++s) {
    const Eigen::Vector3d ta = a.segments[s].joint.parent_offset.translation;
    const Eigen::Vector3d tb = b.segments[s].joint.parent_offset.translation;
    EXPECT_LE((ta * (1.9 / 1.5) - tb).norm(), 1e-12) << a.segments[s].name;
  }
  // Thigh and shank lengths are Winter's 0.245 H and 0.246 H.
  EXPECT_NEAR(b.segments[b.FindSegment("tibia_r")].joint.parent_offset.translation.norm(),
              0.245 * 1.9, 1e-12);
  EXPECT_NEAR(b.segments[b.FindSegment("foot_l")].joint.parent_offset.translation.norm(),
              0.246 * 1.9, 1e-12);
  const int ty = a.FindCoordinate("pelvis_ty");
  EXPECT_NEAR(b.coordinates[ty].default_value / a.coordinates[ty].default_value, 1.9 / 1.5, 1e-12);
}

TEST(BuiltinModel, EveryCoordinateIsObservableFromTheTags) {
  const Model m = BuiltinLowerBodyModel();
  Kinematics kin(m);
  std::mt19937 rng(20240611);
  std::vector<int> all(m.markers.size());
  for (std::size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
  for (int trial = 0; trial < 5; ++trial) {
    Eigen::VectorXd q(m.coordinates.size());
    for (std::size_t i = 0; i < m.coordinates.size(); ++i) {
      const Coordinate& c = m.coordinates[i];
      const double lo = std::max(c.range_min, -1.0), hi = std::min(c.range_max, 1.0);
      q[i] = std::uniform_real_distribution<double>(lo, hi)(rng);
    }
    Eigen::Matrix3Xd x;
    Eigen::MatrixXd J;
    kin.Evaluate(q, all, &x, &J);
    ASSERT_EQ(J.cols(), 21);
    const Eigen::JacobiSVD<Eigen::MatrixXd> svd(J);
    const Eigen::VectorXd sv = svd.singularValues();
    EXPECT_GT(sv[sv.size() - 1] / sv[0], 1e-3) << "trial " << trial;
  }
}

TEST(BuiltinModel, RejectsImpossibleOptions) {
  BuiltinModelOptions o;
  o.height_m = -1.0;
  EXPECT_THROW(BuiltinLowerBodyModel(o), Error);
  o = {};
  o.tag_size_m = 0.0;
  EXPECT_THROW(BuiltinLowerBodyModel(o), Error);
  o = {};
  o.first_tag_id = -3;
  EXPECT_THROW(BuiltinLowerBodyModel(o), Error);
}

}  // namespace
}  // namespace kt::skeleton
