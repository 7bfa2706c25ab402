#include "kinetrace/synthetic/scene.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/io/csv_table.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/marker_file.h"
#include "kinetrace/reconstruct/error_kind.h"
#include "kinetrace/skeleton/builtin_model.h"
#include "kinetrace/skeleton/kinematics.h"
#include "kinetrace/synthetic/faults.h"
#include "test_models.h"
#include "test_support.h"

namespace kt::synthetic {
namespace {

SceneOptions Small(double seconds = 0.5) {
  SceneOptions o;
  o.seconds = seconds;
  o.rig.cameras = 4;
  return o;
}

TEST(Faults, ParseAndPrint) {
  const Fault r = ParseFault("camera=2,rotate_deg=0.3");
  EXPECT_EQ(r.kind, Fault::Kind::kRotate);
  EXPECT_EQ(r.camera, 2);
  EXPECT_DOUBLE_EQ(r.value[0], 0.3);
  EXPECT_TRUE(r.IsSystematic());
  const Fault b = ParseFault("camera=1,bias_px=1.5,0");
  EXPECT_EQ(b.kind, Fault::Kind::kBias);
  EXPECT_DOUBLE_EQ(b.value[0], 1.5);
  EXPECT_DOUBLE_EQ(b.value[1], 0.0);
  EXPECT_EQ(b.Category(), "camera_bias");
  EXPECT_EQ(ParseFault("outliers=0.01").camera, -1);
  EXPECT_FALSE(ParseFault("outliers=0.01").IsSystematic());
  for (const char* s :
       {"camera=3,time_offset_ms=8", "camera=0,noise_px=1", "camera=1,drop=0.05",
        "camera=2,occlude=0.1,0.4,segment=femur_r", "camera=0,translate_mm=5,0,-2",
        "camera=0,rotate_deg=0.2,axis=x", "camera=1,omit_distortion=1",
        "camera=2,start_offset_s=-1.25", "camera=3,fps_actual=59.94", "camera=1,drift_ppm=80"}) {
    const Fault f = ParseFault(s);
    EXPECT_EQ(FaultSpec(f), s);
  }
  for (const char* bad :
       {"rotate_deg=0.3", "camera=1,bias_px=1.5", "camera=1,wobble=2", "camera=1,rotate_deg=x",
        "camera=1,rotate_deg=1,focal_pct=1", "camera=99,noise_px=1", "outliers=0.9", "camera=1",
        "camera=1,start_offset_s=10.5", "camera=1,fps_actual=0", "camera=1,drift_ppm=20000",
        "start_offset_s=1"}) {
    EXPECT_THROW(ParseFault(bad), kt::Error) << bad;
  }
}

// Clock faults: a camera started later records fewer frames (its recording stops with camera
// 0's), one started earlier more; its frame k is exposed at start + k / actual rate; faults.json
// records both.
TEST(Scene, ClockFaultsMoveAndStretchACamerasFrames) {
  SceneOptions o = Small(2.0);
  o.faults = {ParseFault("camera=1,start_offset_s=0.5"),
              ParseFault("camera=2,start_offset_s=-0.25"), ParseFault("camera=3,fps_actual=59.94"),
              ParseFault("camera=3,drift_ppm=100")};
  const Scene scene = GenerateScene(testing::TaggedLeg(), o);
  EXPECT_EQ(scene.CameraFrames(0), 120);
  EXPECT_EQ(scene.CameraFrames(1), 90);   // 1.5 s
  EXPECT_EQ(scene.CameraFrames(2), 135);  // 2.25 s
  const double rate3 = 59.94 * (1.0 + 100e-6);
  EXPECT_EQ(scene.CameraFrames(3), static_cast<int>(std::floor(2.0 * rate3)));
  EXPECT_DOUBLE_EQ(scene.CaptureTime(1, 0), 0.5);
  EXPECT_DOUBLE_EQ(scene.CaptureTime(1, 30), 0.5 + 30.0 / 60.0);
  EXPECT_DOUBLE_EQ(scene.CaptureTime(2, 15), -0.25 + 15.0 / 60.0);
  EXPECT_NEAR(scene.CaptureTime(3, 100), 100.0 / rate3, 1e-12);
  EXPECT_NEAR(scene.clock_rate[3], rate3 / 60.0, 1e-12);
  kt::testing::TempDir dir;
  WriteSceneTruth(scene, dir.path());
  std::ifstream in(dir.path().string() + "/truth/faults.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_DOUBLE_EQ(j["cameras"][1]["time_offset_ms"].get<double>(), 500.0);
  EXPECT_NEAR(j["cameras"][3]["rate_ratio"].get<double>(), rate3 / 60.0, 1e-12);
  EXPECT_EQ(j["cameras"][2]["frames"].get<int>(), 135);
  // Starting after the take ends, or a clock 10 % off, is refused.
  o.faults = {ParseFault("camera=1,start_offset_s=2.5")};
  EXPECT_THROW(GenerateScene(testing::TaggedLeg(), o), kt::Error);
  o.faults = {ParseFault("camera=1,fps_actual=54")};
  EXPECT_THROW(GenerateScene(testing::TaggedLeg(), o), kt::Error);
}

// Each fault type's kind in the decision stage's vocabulary, and the truth file's category
// spelled alike where there is one.
TEST(Faults, ExpectedKindOfEachFaultType) {
  using reconstruct::ErrorKind;
  const std::vector<std::pair<const char*, std::optional<ErrorKind>>> cases = {
      {"camera=2,rotate_deg=0.3", ErrorKind::kCameraPose},
      {"camera=2,rotate_deg=0.3,axis=z", ErrorKind::kCameraPose},
      {"camera=0,translate_mm=5,0,-2", ErrorKind::kCameraPose},
      {"camera=1,focal_pct=1", std::nullopt},
      {"camera=1,principal_px=3,0", std::nullopt},
      {"camera=1,omit_distortion=1", ErrorKind::kDistortion},
      {"camera=1,bias_px=1.5,0", ErrorKind::kCameraBias},
      {"camera=3,time_offset_ms=8", ErrorKind::kTimeOffset},
      {"camera=0,noise_px=1", ErrorKind::kCameraNoise},
      {"camera=1,drop=0.05", std::nullopt},
      {"camera=2,occlude=0.1,0.4", std::nullopt},
      {"outliers=0.01", ErrorKind::kOutliers},
      {"camera=1,outliers=0.01", ErrorKind::kOutliers},
  };
  for (const auto& [spec, expected] : cases) {
    const Fault f = ParseFault(spec);
    EXPECT_EQ(f.ExpectedKind(), expected) << spec;
    if (expected) {
      EXPECT_EQ(f.Category(), reconstruct::ToString(*expected)) << spec;
    }
  }
  EXPECT_EQ(ParseFault("camera=1,focal_pct=1").Category(), "intrinsics");
  EXPECT_EQ(ParseFault("camera=1,principal_px=3,0").Category(), "intrinsics");
  EXPECT_EQ(ParseFault("camera=1,drop=0.05").Category(), "dropped_frames");
  EXPECT_EQ(ParseFault("camera=2,occlude=0.1,0.4").Category(), "occlusion");
}

TEST(Scene, TruthFilesAreConsistent) {
  const Scene scene = GenerateScene(testing::TaggedLeg(), Small());
  kt::testing::TempDir dir;
  WriteSceneTruth(scene, dir.path());
  // projections.csv = landmarks.c3d projected through calibration_true.toml (clean scene).
  const Rig rig = ReadCalibrationToml(dir.path().string() + "/calibration_true.toml");
  const C3dFile c3d = ReadC3d(dir.path().string() + "/truth/landmarks.c3d");
  const MarkerTrajectories& traj = c3d.data;
  std::ifstream in(dir.path().string() + "/truth/projections.csv");
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "frame,camera,landmark,u,v,visible");
  int rows = 0, visible = 0;
  double worst = 0.0;
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::string f, cam, lm, u, v, vis;
    std::getline(ss, f, ',');
    std::getline(ss, cam, ',');
    std::getline(ss, lm, ',');
    std::getline(ss, u, ',');
    std::getline(ss, v, ',');
    std::getline(ss, vis, ',');
    const auto m = traj.FindMarker(lm);
    ASSERT_TRUE(m.has_value()) << lm;
    const auto px = rig.camera(cam).Project(traj.position(std::stoi(f), *m));
    if (!px) continue;
    worst = std::max(worst, std::abs((*px)[0] - std::stod(u)));
    worst = std::max(worst, std::abs((*px)[1] - std::stod(v)));
    ++rows;
    visible += vis == "1";
  }
  EXPECT_EQ(rows, scene.num_frames * 4 * static_cast<int>(scene.model.markers.size()));
  EXPECT_LT(worst, 1e-9);
  EXPECT_GT(visible, rows / 4);  // every camera sees a good part of the subject
  EXPECT_LT(visible, rows);      // back-facing tags are not visible

  // derivatives.csv: central differences of its positions match its velocities to O(h²).
  const Table d = ReadCsvTable(dir.path().string() + "/truth/derivatives.csv");
  const std::size_t x = d.column(scene.model.markers[4].name + "_x");
  const std::size_t vx = d.column(scene.model.markers[4].name + "_vx");
  const double h = 1.0 / scene.fps;
  double err = 0.0;
  for (Eigen::Index f = 1; f + 1 < d.values.rows(); ++f) {
    const double fd = (d.values(f + 1, x) - d.values(f - 1, x)) / (2 * h);
    err = std::max(err, std::abs(fd - d.values(f, vx)));
  }
  EXPECT_LT(err, 5e-3);  // m/s; the h² term at 60 Hz
  EXPECT_GT(err, 1e-7);  // and not zero: the velocities are analytic, not differences
}

TEST(Scene, EachCameraRunsAtItsOwnFrameRate) {
  SceneOptions o = Small(0.5);
  o.camera_fps = {60.0, 50.0, 60.0, 30.0};
  o.faults.push_back(ParseFault("camera=1,time_offset_ms=3"));
  const Scene scene = GenerateScene(testing::TaggedLeg(), o);
  EXPECT_EQ(scene.num_frames, 30);  // the truth stays at the nominal rate
  const int expected_frames[] = {30, 25, 30, 15};
  for (int c = 0; c < 4; ++c) EXPECT_EQ(scene.CameraFrames(c), expected_frames[c]);
  EXPECT_DOUBLE_EQ(scene.CaptureTime(1, 7), 7.0 / 50.0 + 0.003);
  EXPECT_DOUBLE_EQ(scene.CaptureTime(3, 14), 14.0 / 30.0);
  // Projections: each camera's own frames, each at its own capture time (independent check:
  // forward kinematics at k/fps_c, float32 positions, the camera's projection).
  const auto projections = ComputeProjections(scene);
  const int nm = static_cast<int>(scene.model.markers.size());
  int rows[4] = {0, 0, 0, 0};
  double worst = 0.0;
  Eigen::VectorXd q, qd, qdd;
  for (const Projection& p : projections) {
    ++rows[p.camera];
    ASSERT_LT(p.frame, expected_frames[p.camera]);
    if (p.camera != 1 || p.landmark != 3) continue;
    scene.motion.Evaluate(p.frame / 50.0 + 0.003, &q, &qd, &qdd);
    const Eigen::Vector3d x =
        skeleton::ComputeMarkerPositions(scene.model, q.data()).col(3).cast<float>().cast<double>();
    const auto px = scene.true_rig.camera(1).Project(x);
    ASSERT_TRUE(px.has_value());
    worst = std::max({worst, std::abs((*px)[0] - p.u), std::abs((*px)[1] - p.v)});
  }
  // float32 rounding of the positions (≤ 1 ulp ≈ 3e-5 px); the wrong rate would be ≳ 1 px off.
  EXPECT_LT(worst, 1e-4);
  for (int c = 0; c < 4; ++c) EXPECT_EQ(rows[c], expected_frames[c] * nm);
  // faults.json records every camera's rate and frame count.
  kt::testing::TempDir dir;
  WriteSceneTruth(scene, dir.path());
  std::ifstream in(dir.path().string() + "/truth/faults.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_DOUBLE_EQ(j["fps"].get<double>(), 60.0);
  EXPECT_EQ(j["frames"].get<int>(), 30);
  EXPECT_DOUBLE_EQ(j["cameras"][1]["fps"].get<double>(), 50.0);
  EXPECT_EQ(j["cameras"][1]["frames"].get<int>(), 25);
  EXPECT_EQ(j["cameras"][3]["frames"].get<int>(), 15);
  EXPECT_EQ(ReadC3d(dir.path().string() + "/truth/landmarks.c3d").data.num_frames(), 30u);
  // One rate per camera, each positive.
  o.camera_fps = {60.0, 50.0};
  EXPECT_THROW(GenerateScene(testing::TaggedLeg(), o), kt::Error);
  o.camera_fps = {60.0, 50.0, 0.0, 60.0};
  EXPECT_THROW(GenerateScene(testing::TaggedLeg(), o), kt::Error);
  o.camera_fps = {60.0, 50.0, 2.0, 60.0};  // 1 frame in 0.5 s
  EXPECT_THROW(GenerateScene(testing::TaggedLeg(), o), kt::Error);
}

TEST(Scene, DerivativesConvergeAtSecondOrder) {
  // Halving the frame interval divides the central-difference error by ≈ 4.
  auto max_err = [](double fps) {
    SceneOptions o = Small(0.6);
    o.fps = fps;
    const Scene s = GenerateScene(testing::TaggedLeg(), o);
    std::vector<double> t;
    for (int f = 0; f < s.num_frames; ++f) t.push_back(s.FrameTime(f));
    const LandmarkTruth tr = EvaluateLandmarks(s.model, s.motion, t);
    double e = 0.0;
    for (Eigen::Index f = 1; f + 1 < tr.position.rows(); ++f) {
      for (Eigen::Index c = 0; c < tr.position.cols(); ++c) {
        const double fd = (tr.position(f + 1, c) - tr.position(f - 1, c)) * fps / 2;
        e = std::max(e, std::abs(fd - tr.velocity(f, c)));
      }
    }
    return e;
  };
  const double ratio = max_err(60.0) / max_err(120.0);
  EXPECT_GT(ratio, 3.5);
  EXPECT_LT(ratio, 4.5);
}

TEST(Scene, DeterministicForASeed) {
  SceneOptions o = Small();
  o.faults = {ParseFault("camera=0,noise_px=1"), ParseFault("outliers=0.02"),
              ParseFault("camera=1,drop=0.1")};
  const Scene a = GenerateScene(testing::TaggedLeg(), o);
  const Scene b = GenerateScene(testing::TaggedLeg(), o);
  ASSERT_EQ(a.displacements.size(), b.displacements.size());
  for (std::size_t i = 0; i < a.displacements.size(); ++i) {
    EXPECT_EQ(a.displacements[i].offset_px, b.displacements[i].offset_px);
  }
  EXPECT_EQ(a.source_frame, b.source_frame);
  o.seed = 2;
  const Scene c = GenerateScene(testing::TaggedLeg(), o);
  EXPECT_NE(c.displacements.front().offset_px, a.displacements.front().offset_px);
}

// Tags printed 3 % too large: the scene's tags and their landmarks are 3 % larger about each tag's
// centre, so the truth's corner distances are 1.03 × the nominal edge.
TEST(Scene, PrintScaleScalesTheTagsAndTheirLandmarks) {
  SceneOptions o = Small();
  o.print_scale = 1.03;
  const skeleton::Model nominal = testing::TaggedLeg();
  const Scene s = GenerateScene(nominal, o);
  ASSERT_FALSE(s.model.tags.empty());
  for (std::size_t i = 0; i < s.model.tags.size(); ++i) {
    const skeleton::TagAttachment& t = s.model.tags[i];
    EXPECT_DOUBLE_EQ(t.size_m, 1.03 * nominal.tags[i].size_m);
    const auto names = skeleton::TagLandmarkNames(s.model.segments[t.segment].name, t.id);
    const Eigen::Vector3d c = s.model.markers[s.model.FindMarker(names[0])].location;
    const Eigen::Vector3d p0 = s.model.markers[s.model.FindMarker(names[1])].location;
    const Eigen::Vector3d p1 = s.model.markers[s.model.FindMarker(names[2])].location;
    EXPECT_NEAR((p1 - p0).norm(), t.size_m, 1e-12);
    EXPECT_NEAR((t.pose.translation - c).norm(), 0.0, 1e-12);
  }
  o.print_scale = 1.5;
  EXPECT_THROW(GenerateScene(nominal, o), Error);
}

// Tags bent round their limbs: every tag of the built-in model whose limb axis lies along its
// plane is wrapped round a cylinder of the given radius. Independent checks: its corner landmarks
// lie on that cylinder (axis through the centre pushed r along the normal, direction the bend
// axis) at the arc length the flat tag had across the axis, and its centre stays put; the bend
// axis is perpendicular to the normal and within the plane of the normal and the segment's long
// axis; every segment box stays behind the bent surfaces; the session would keep flat tags (the
// input model is untouched); too small a radius names the one needed.
TEST(Scene, BentTagsLieOnTheirLimbsCylinder) {
  SceneOptions o = Small();
  o.tag_bend_radius_m = 0.06;
  const skeleton::Model flat = skeleton::BuiltinLowerBodyModel();
  const Scene s = GenerateScene(flat, o);
  ASSERT_EQ(s.tag_bend.size(), s.model.tags.size());
  int bent = 0;
  for (std::size_t i = 0; i < s.model.tags.size(); ++i) {
    const skeleton::TagAttachment& t = s.model.tags[i];
    const Bend& b = s.tag_bend[i];
    const auto names = skeleton::TagLandmarkNames(s.model.segments[t.segment].name, t.id);
    const auto at = [&](int k) { return s.model.markers[s.model.FindMarker(names[k])].location; };
    EXPECT_NEAR((at(0) - t.pose.translation).norm(), 0.0, 1e-12);
    if (!b.bent()) continue;
    ++bent;
    const Eigen::Vector3d n = t.pose.rotation.col(2);
    const Eigen::Vector3d a = t.pose.rotation * Eigen::Vector3d(b.axis.x(), b.axis.y(), 0.0);
    EXPECT_NEAR(a.dot(n), 0.0, 1e-12);
    // The segment's long axis (its farthest child joint, else none to check) lies in span(a, n).
    Eigen::Vector3d limb = Eigen::Vector3d::Zero();
    for (const auto& seg : s.model.segments) {
      if (&seg - s.model.segments.data() == 0) continue;
      if (seg.parent == t.segment && seg.joint.parent_offset.translation.norm() > limb.norm()) {
        limb = seg.joint.parent_offset.translation;
      }
    }
    if (limb.norm() > 0.02) {
      EXPECT_NEAR(limb.normalized().dot(a.cross(n)), 0.0, 1e-9) << "tag " << t.id;
    }
    const Eigen::Vector3d axis_point = t.pose.translation + 0.06 * n;
    const Eigen::Vector3d across = a.cross(n);  // in the plane, perpendicular to the axis
    const double h = 0.5 * t.size_m;
    for (int k = 1; k <= 4; ++k) {
      const Eigen::Vector3d p = at(k) - axis_point;
      EXPECT_NEAR((p - p.dot(a) * a).norm(), 0.06, 1e-12) << "tag " << t.id << " corner " << k;
      // The flat corner's coordinates across and along the axis: kept as arc length and length.
      const Eigen::Vector3d flat_corner =
          t.pose.rotation * skeleton::TagLandmarkOffsets(t.size_m)[k];
      EXPECT_NEAR(p.dot(a), flat_corner.dot(a), 1e-12);
      const double angle = std::atan2(p.dot(across), -p.dot(n));
      EXPECT_NEAR(0.06 * std::abs(angle), std::abs(flat_corner.dot(across)), 1e-12);
      EXPECT_GT((at(k) - (t.pose.translation + flat_corner)).norm(), 1e-3);
    }
    EXPECT_LT(h, 0.06);
  }
  EXPECT_GE(bent, static_cast<int>(s.model.tags.size()) / 2);
  // Boxes behind the bent surfaces: every box corner behind each of its segment's tags by the
  // surface's depth plus the clearance.
  ASSERT_FALSE(s.bodies.empty());
  for (const SegmentBox& box : s.bodies) {
    for (std::size_t i = 0; i < s.model.tags.size(); ++i) {
      const skeleton::TagAttachment& t = s.model.tags[i];
      if (t.segment != box.segment) continue;
      const double depth = BendDepth(s.tag_bend[i], t.size_m);
      for (int k = 0; k < 8; ++k) {
        const Eigen::Vector3d v((k & 1) ? box.hi.x() : box.lo.x(),
                                (k & 2) ? box.hi.y() : box.lo.y(),
                                (k & 4) ? box.hi.z() : box.lo.z());
        const Eigen::Vector3d x = box.frame.rotation * v + box.frame.translation;
        EXPECT_GE(t.pose.rotation.col(2).dot(x - t.pose.translation), depth + kTagClearance - 1e-9);
      }
    }
  }
  // The caller's model (what the session writes) keeps its flat tags.
  for (const skeleton::TagAttachment& t : flat.tags) {
    const auto names = skeleton::TagLandmarkNames(flat.segments[t.segment].name, t.id);
    const int m = flat.FindMarker(names[1]);
    if (m < 0) continue;
    EXPECT_NEAR(
        (flat.markers[m].location - t.pose * skeleton::TagLandmarkOffsets(t.size_m)[1]).norm(), 0.0,
        1e-12);
  }
  o.tag_bend_radius_m = 0.02;
  try {
    GenerateScene(flat, o);
    ADD_FAILURE() << "no error for a 2 cm radius";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("quarter turn"), std::string::npos) << e.what();
  }
}

// Foot strikes of the walk: each foot strikes once per gait cycle (1.1 s), when it is low; the
// impact motion's impact strikes both feet. After a strike the struck leg's tags (thigh and
// shank, not the foot or the pelvis) wobble along the skin: nothing before it, a damped
// 12–18 Hz oscillation of up to soft_tissue × 3 mm (the part of a random direction along the
// skin) after it, gone 0.3 s later.
TEST(Scene, FootStrikesMakeTheStruckLegsTagsWobble) {
  const skeleton::Model model = skeleton::BuiltinLowerBodyModel({1.75, 0.08, 0});
  SceneOptions o = Small(3.0);
  o.soft_tissue = 1.0;
  const Scene s = GenerateScene(model, o);
  std::vector<double> right, left;
  for (const FootStrike& f : s.foot_strikes) {
    const std::string& name = s.model.segments[f.segment].name;
    EXPECT_TRUE(name.rfind("toes", 0) == 0 || name.rfind("calcn", 0) == 0 ||
                name.rfind("foot", 0) == 0)
        << name;
    (name.back() == 'r' ? right : left).push_back(f.time_s);
  }
  ASSERT_GE(right.size(), 2u);
  ASSERT_GE(left.size(), 2u);
  for (const auto* side : {&right, &left}) {
    for (std::size_t k = 1; k < side->size(); ++k) {
      EXPECT_NEAR((*side)[k] - (*side)[k - 1], o.walk.cycle_s, 0.05);
    }
  }
  // Half a cycle between the feet.
  EXPECT_NEAR(std::fmod(std::abs(left[0] - right[0]), o.walk.cycle_s), 0.5 * o.walk.cycle_s, 0.05);
  const double t0 = s.foot_strikes.front().time_s;
  const int struck_foot = s.foot_strikes.front().segment;
  Eigen::VectorXd q, qd, qdd;
  int wobbling = 0;
  for (std::size_t i = 0; i < s.model.tags.size(); ++i) {
    const int g = s.model.tags[i].segment;
    const std::string& name = s.model.segments[g].name;
    const bool on_leg = (name.rfind("femur", 0) == 0 || name.rfind("tibia", 0) == 0);
    const auto& w = s.soft_tissue_wobble[i];
    if (!on_leg) {
      EXPECT_TRUE(w.empty()) << name;
      continue;
    }
    EXPECT_EQ(w.size(), name.back() == 'r' ? right.size() : left.size()) << name;
    if (w.empty() || w.front().time_s != t0) continue;
    EXPECT_EQ(name.back(), s.model.segments[struck_foot].name.back());
    ++wobbling;
    // The wobble: the offset less its joint-angle part, just before, a quarter period after and
    // 0.3 s after the first strike.
    const auto wobble = [&](double t) {
      s.motion.Evaluate(t, &q, &qd, &qdd);
      Eigen::Vector3d linear = Eigen::Vector3d::Zero();
      for (const SoftTissueTerm& term : s.soft_tissue[i]) {
        linear += term.gain_m_per_rad * (q[term.coordinate] - term.reference);
      }
      return (SoftTissueOffset(s, static_cast<int>(i), q.data(), t) - linear).norm();
    };
    const double f = w.front().frequency_hz;
    EXPECT_GE(f, 12.0);
    EXPECT_LE(f, 18.0);
    EXPECT_LT(wobble(t0 - 1e-3), 1e-12) << name;
    const double peak = wobble(t0 + 0.25 / f);
    EXPECT_GT(peak, 0.0005) << name;
    EXPECT_LT(peak, 0.0045) << name;
    EXPECT_LT(wobble(t0 + 0.3), 0.02 * peak) << name;
    // Along the skin.
    const Eigen::Vector3d n = s.model.tags[i].pose.rotation.col(2);
    EXPECT_LT(std::abs(n.dot(w.front().amplitude_m)), 1e-12);
  }
  EXPECT_GE(wobbling, 2);
  // The impact motion: both feet strike at the impact.
  SceneOptions io = o;
  io.motion = "impact";
  io.impact_time_s = 1.5;
  const Scene si = GenerateScene(model, io);
  int at_impact = 0;
  for (const FootStrike& f : si.foot_strikes) at_impact += f.time_s == 1.5;
  EXPECT_EQ(at_impact, 2);
}

// Soft tissue: the tags move against their bones by a few millimetres, rigidly (a tag keeps its
// shape), from zero at time 0; the truth's projections are those of the skin's landmarks
// (truth/landmarks_skin.c3d), while truth/landmarks.c3d stays on the bones.
TEST(Scene, SoftTissueMovesTagsAgainstTheirBonesAndTheTruthSaysWhere) {
  SceneOptions o = Small(1.0);
  o.soft_tissue = 1.0;
  const skeleton::Model model = testing::TaggedLeg();
  const Scene s = GenerateScene(model, o);
  ASSERT_EQ(s.soft_tissue.size(), s.model.tags.size());
  Eigen::VectorXd q0, q, qd, qdd;
  s.motion.Evaluate(0.0, &q0, &qd, &qdd);
  double sum2 = 0.0, largest = 0.0;
  int n = 0;
  for (int f = 0; f < s.num_frames; ++f) {
    s.motion.Evaluate(s.FrameTime(f), &q, &qd, &qdd);
    for (std::size_t i = 0; i < s.model.tags.size(); ++i) {
      const double d = SoftTissueOffset(s, static_cast<int>(i), q.data(), s.FrameTime(f)).norm();
      sum2 += d * d;
      largest = std::max(largest, d);
      ++n;
    }
  }
  for (std::size_t i = 0; i < s.model.tags.size(); ++i) {
    EXPECT_NEAR(SoftTissueOffset(s, static_cast<int>(i), q0.data(), 0.0).norm(), 0.0, 1e-15);
  }
  const double rms = std::sqrt(sum2 / n);
  EXPECT_GT(rms, 0.001);
  EXPECT_LT(largest, 0.03);
  // The truth files.
  kt::testing::TempDir dir;
  WriteSceneTruth(s, dir.path().string());
  const MarkerTrajectories bone = ReadMarkerFile(dir.file("truth/landmarks.c3d")).data;
  const MarkerTrajectories skin = ReadMarkerFile(dir.file("truth/landmarks_skin.c3d")).data;
  double moved = 0.0;
  int checked = 0;
  for (const Projection& p : ComputeProjections(s)) {
    if (!p.visible || p.camera != 0) continue;
    const Camera& cam = s.true_rig.camera(0);
    const auto at_skin = cam.Project(skin.position(p.frame, p.landmark));
    const auto at_bone = cam.Project(bone.position(p.frame, p.landmark));
    ASSERT_TRUE(at_skin && at_bone);
    EXPECT_NEAR((*at_skin - Eigen::Vector2d(p.u, p.v)).norm(), 0.0, 1e-3);
    moved = std::max(moved, (*at_bone - Eigen::Vector2d(p.u, p.v)).norm());
    ++checked;
  }
  EXPECT_GT(checked, 100);
  EXPECT_GT(moved, 1.0);  // px: the skin's landmarks are not the bone's
  // A tag keeps its shape: its corners move together.
  const auto names = skeleton::TagLandmarkNames(s.model.segments[s.model.tags[0].segment].name,
                                                s.model.tags[0].id);
  const auto i0 = skin.FindMarker(names[1]), i2 = skin.FindMarker(names[3]);
  ASSERT_TRUE(i0 && i2);
  const std::size_t c0 = *i0, c2 = *i2;
  for (int f = 0; f < s.num_frames; f += 7) {
    EXPECT_NEAR((skin.position(f, c0) - skin.position(f, c2)).norm(),
                (bone.position(f, c0) - bone.position(f, c2)).norm(), 1e-6);
  }
  // Without soft tissue no skin file.
  kt::testing::TempDir rigid;
  WriteSceneTruth(GenerateScene(model, Small(1.0)), rigid.path().string());
  EXPECT_FALSE(std::filesystem::exists(rigid.file("truth/landmarks_skin.c3d")));
}

TEST(Scene, EachFaultChangesExactlyWhatItClaims) {
  const Scene clean = GenerateScene(testing::TaggedLeg(), Small());
  auto with = [](const std::string& spec) {
    SceneOptions o = Small();
    o.faults = {ParseFault(spec)};
    return GenerateScene(testing::TaggedLeg(), o);
  };
  auto same_camera = [](const Camera& a, const Camera& b) {
    return a.rotation() == b.rotation() && a.translation() == b.translation() && a.fx() == b.fx() &&
           a.fy() == b.fy() && a.cx() == b.cx() && a.cy() == b.cy() &&
           a.distortion() == b.distortion();
  };
  auto rigs_equal_except = [&](const Rig& a, const Rig& b, int except) {
    for (std::size_t c = 0; c < a.size(); ++c) {
      if (static_cast<int>(c) == except) continue;
      if (!same_camera(a.camera(c), b.camera(c))) return false;
    }
    return true;
  };
  {
    const Scene s = with("camera=2,rotate_deg=0.3");
    EXPECT_TRUE(rigs_equal_except(s.true_rig, clean.true_rig, -1));
    EXPECT_TRUE(rigs_equal_except(s.claimed_rig, clean.claimed_rig, 2));
    const Eigen::Matrix3d d =
        s.claimed_rig.camera(2).rotation() * clean.claimed_rig.camera(2).rotation().transpose();
    EXPECT_NEAR(Eigen::AngleAxisd(d).angle() * 180 / M_PI, 0.3, 1e-9);
    EXPECT_NEAR((s.claimed_rig.camera(2).Centre() - clean.claimed_rig.camera(2).Centre()).norm(),
                0.0, 1e-12);
  }
  {
    const Scene s = with("camera=1,bias_px=1.5,0");
    EXPECT_TRUE(rigs_equal_except(s.claimed_rig, clean.claimed_rig, -1));
    EXPECT_TRUE(rigs_equal_except(s.true_rig, clean.true_rig, 1));
    EXPECT_DOUBLE_EQ(s.true_rig.camera(1).cx() - clean.true_rig.camera(1).cx(), 1.5);
    EXPECT_DOUBLE_EQ(s.true_rig.camera(1).cy(), clean.true_rig.camera(1).cy());
  }
  {
    const Scene s = with("camera=3,time_offset_ms=8");
    EXPECT_TRUE(rigs_equal_except(s.true_rig, clean.true_rig, -1));
    EXPECT_TRUE(rigs_equal_except(s.claimed_rig, clean.claimed_rig, -1));
    EXPECT_NEAR(s.CaptureTime(3, 10) - clean.CaptureTime(3, 10), 0.008, 1e-15);
    EXPECT_EQ(s.CaptureTime(2, 10), clean.CaptureTime(2, 10));
  }
  {
    const Scene s = with("camera=0,noise_px=1.0");
    double ss = 0.0;
    for (const TagDisplacement& d : s.displacements) {
      EXPECT_EQ(d.camera, 0);
      ss += d.offset_px.squaredNorm();
    }
    ASSERT_FALSE(s.displacements.empty());
    EXPECT_NEAR(std::sqrt(ss / (2.0 * s.displacements.size())), 1.0, 0.1);
    // The displaced tag's centre moves by that offset in the image (to first order).
    const auto a = TagViews(s, 0, 3), b = TagViews(clean, 0, 3);
    for (const TagDisplacement& d : s.displacements) {
      if (d.frame != 3) continue;
      const auto pa = s.true_rig.camera(0).Project(a[d.tag].pose.translation);
      const auto pb = clean.true_rig.camera(0).Project(b[d.tag].pose.translation);
      if (!pa || !pb) continue;
      EXPECT_NEAR(((*pa - *pb) - d.offset_px).norm(), 0.0, 0.05 * d.offset_px.norm() + 0.02);
    }
  }
  {
    const Scene s = with("outliers=0.05");
    const double n = 4.0 * s.num_frames * s.model.tags.size();
    EXPECT_NEAR(s.displacements.size() / n, 0.05, 0.02);
    for (const TagDisplacement& d : s.displacements) {
      EXPECT_TRUE(d.outlier);
      EXPECT_GE(d.offset_px.norm(), 4.0 - 1e-12);
      EXPECT_LE(d.offset_px.norm(), 12.0 + 1e-12);
    }
  }
  {
    const Scene s = with("camera=1,drop=0.2");
    int dropped = 0;
    for (int c = 0; c < 4; ++c) {
      for (int f = 0; f < s.num_frames; ++f) {
        if (c != 1) {
          EXPECT_EQ(s.source_frame[c][f], f);
        }
        dropped += s.source_frame[c][f] != f;
      }
    }
    EXPECT_GT(dropped, 0);
  }
  {
    const Scene s = with("camera=2,occlude=0.1,0.2,segment=femur_r");
    for (int f = 0; f < s.num_frames; ++f) {
      for (const TagView& v : TagViews(s, 2, f)) {
        const bool in_window = s.FrameTime(f) >= 0.1 && s.FrameTime(f) <= 0.2;
        EXPECT_EQ(v.occluded, in_window && s.model.tags[v.tag].segment == 1);
      }
    }
  }
  EXPECT_THROW(with("camera=7,noise_px=1"), kt::Error);
}

}  // namespace
}  // namespace kt::synthetic
