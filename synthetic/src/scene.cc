#include "kinetrace/synthetic/scene.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <numbers>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <tuple>
#include "kinetrace/core/json.h"

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/io/csv_table.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/mot.h"
#include "kinetrace/core/marker_trajectories.h"
#include "kinetrace/skeleton/kinematics.h"

namespace kt::synthetic {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
// A tag36h11 tag is 10 cells wide including its white border; the black square (size_m) is 8.
constexpr double kQuadScale = 10.0 / 8.0;
// A tag is front-facing when the angle between its outward normal and the direction to the
// camera is below 85°.
const double kFrontFacingCos = std::cos(85.0 * kDeg);

Camera WithPose(const Camera& c, const Eigen::Matrix3d& r, const Eigen::Vector3d& t) {
  return Camera(c.name(), c.width(), c.height(), c.fx(), c.fy(), c.cx(), c.cy(), c.skew(),
                c.model(), c.distortion(), r, t);
}

Camera WithIntrinsics(const Camera& c, double fx, double fy, double cx, double cy,
                      std::vector<double> d) {
  return Camera(c.name(), c.width(), c.height(), fx, fy, cx, cy, c.skew(), c.model(), std::move(d),
                c.rotation(), c.translation());
}

// Which tag each model marker belongs to (−1: not a tag landmark).
std::vector<int> MarkerTags(const skeleton::Model& model) {
  std::vector<int> tag_of(model.markers.size(), -1);
  for (std::size_t t = 0; t < model.tags.size(); ++t) {
    const auto& tag = model.tags[t];
    for (const std::string& n :
         skeleton::TagLandmarkNames(model.segments[tag.segment].name, tag.id)) {
      const int m = model.FindMarker(n);
      if (m >= 0) tag_of[m] = static_cast<int>(t);
    }
  }
  return tag_of;
}

std::vector<skeleton::RigidTransform> SegmentPoses(const Scene& scene, double t) {
  Eigen::VectorXd q, qd, qdd;
  scene.motion.Evaluate(t, &q, &qd, &qdd);
  std::vector<skeleton::Pose<double>> poses;
  skeleton::ComputeSegmentPoses(scene.model, q.data(), &poses);
  std::vector<skeleton::RigidTransform> out;
  out.reserve(poses.size());
  for (const auto& p : poses) out.push_back({p.rotation, p.translation});
  return out;
}

// The tags' world poses from the segments' at coordinates `q` and time `t` (s; soft-tissue
// offsets applied).
std::vector<skeleton::RigidTransform> TagPoses(const Scene& scene,
                                               const std::vector<skeleton::RigidTransform>& poses,
                                               const double* q, double t) {
  std::vector<skeleton::RigidTransform> out;
  out.reserve(scene.model.tags.size());
  for (std::size_t i = 0; i < scene.model.tags.size(); ++i) {
    const auto& tag = scene.model.tags[i];
    const auto& p = poses[tag.segment];
    const Eigen::Vector3d local =
        tag.pose.translation + SoftTissueOffset(scene, static_cast<int>(i), q, t);
    out.push_back({p.rotation * tag.pose.rotation, p.rotation * local + p.translation});
  }
  return out;
}

std::vector<skeleton::RigidTransform> TagPoses(const Scene& scene, double t) {
  Eigen::VectorXd q, qd, qdd;
  scene.motion.Evaluate(t, &q, &qd, &qdd);
  return TagPoses(scene, SegmentPoses(scene, t), q.data(), t);
}

bool Occluded(const Scene& scene, int camera, double t, int tag) {
  for (const Fault& f : scene.faults) {
    if (f.kind != Fault::Kind::kOcclusion || f.camera != camera) continue;
    if (t < f.value[0] || t > f.value[1]) continue;
    if (f.segment.empty() ||
        scene.model.segments[scene.model.tags[tag].segment].name == f.segment) {
      return true;
    }
  }
  return false;
}

bool FrontFacing(const skeleton::RigidTransform& pose, const Eigen::Vector3d& centre) {
  const Eigen::Vector3d outward = -pose.rotation.col(2);
  const Eigen::Vector3d to_camera = (centre - pose.translation).normalized();
  return outward.dot(to_camera) > kFrontFacingCos;
}

}  // namespace

Eigen::Vector3d SoftTissueOffset(const Scene& scene, int tag, const double* q, double t_s) {
  Eigen::Vector3d d = Eigen::Vector3d::Zero();
  if (scene.soft_tissue.empty()) return d;
  for (const SoftTissueTerm& t : scene.soft_tissue.at(tag)) {
    d += t.gain_m_per_rad * (q[t.coordinate] - t.reference);
  }
  if (static_cast<std::size_t>(tag) < scene.soft_tissue_wobble.size()) {
    for (const SoftTissueWobble& w : scene.soft_tissue_wobble[tag]) {
      const double dt = t_s - w.time_s;
      if (!(dt > 0.0)) continue;
      d += w.amplitude_m *
           (std::exp(-dt / w.decay_s) * std::sin(2.0 * std::numbers::pi * w.frequency_hz * dt));
    }
  }
  return d;
}

std::vector<FootStrike> FindFootStrikes(const skeleton::Model& model, const Motion& motion,
                                        double seconds, double impact_time_s) {
  const int ns = static_cast<int>(model.segments.size());
  std::vector<int> leaves;
  for (int seg = 0; seg < ns; ++seg) {
    if (model.segments[seg].parent < 0) continue;
    bool leaf = true;
    for (int c = 0; c < ns; ++c) leaf = leaf && model.segments[c].parent != seg;
    if (leaf) leaves.push_back(seg);
  }
  std::vector<FootStrike> out;
  if (leaves.empty() || !(seconds > 0.0)) return out;
  constexpr double kStep = 0.001;
  const int steps = static_cast<int>(std::floor(seconds / kStep)) + 1;
  std::vector<std::vector<double>> height(leaves.size(), std::vector<double>(steps));
  Eigen::VectorXd q, qd, qdd;
  std::vector<skeleton::Pose<double>> poses;
  for (int k = 0; k < steps; ++k) {
    motion.Evaluate(k * kStep, &q, &qd, &qdd);
    skeleton::ComputeSegmentPoses(model, q.data(), &poses);
    for (std::size_t j = 0; j < leaves.size(); ++j) height[j][k] = poses[leaves[j]].translation.y();
  }
  double floor = std::numeric_limits<double>::infinity();
  for (const std::vector<double>& h : height)
    floor = std::min(floor, *std::min_element(h.begin(), h.end()));
  for (std::size_t j = 0; j < leaves.size(); ++j) {
    const std::vector<double>& h = height[j];
    const double lowest = *std::min_element(h.begin(), h.end());
    if (lowest > floor + 0.15) continue;  // not a foot: never near the floor
    const int window = static_cast<int>(std::lround(0.1 / kStep));
    for (int k = 1; k < steps; ++k) {
      const double v = (h[k] - h[k - 1]) / kStep;
      const double v_before = (h[k - 1] - h[std::max(0, k - 2)]) / kStep;
      if (!(v >= -0.05 && v_before < -0.05) || h[k] > lowest + 0.05) continue;
      double fastest = 0.0;
      for (int i = std::max(1, k - window); i < k; ++i) {
        fastest = std::min(fastest, (h[i] - h[i - 1]) / kStep);
      }
      if (fastest < -0.3) out.push_back({k * kStep, leaves[j]});
    }
    if (impact_time_s >= 0.0 && impact_time_s <= seconds && h.front() <= lowest + 0.05) {
      out.push_back({impact_time_s, leaves[j]});
    }
  }
  std::stable_sort(out.begin(), out.end(),
                   [](const FootStrike& a, const FootStrike& b) { return a.time_s < b.time_s; });
  return out;
}

double Scene::CaptureTime(int camera, int frame) const {
  const int shown = source_frame.at(camera).at(frame);
  return shown / (camera_fps.at(camera) * clock_rate.at(camera)) + time_offset_s.at(camera);
}

namespace {

// The frame rate, time offset (none yet) and source frame (itself) of every camera's frames.
// Throws kt::Error (usage) on bad frame rates or a camera with fewer than 2 frames.
void SetUpCameraTiming(const SceneOptions& o, int nc, Scene* sp) {
  Scene& s = *sp;
  if (!o.camera_fps.empty() && static_cast<int>(o.camera_fps.size()) != nc) {
    throw Error::Usage("scene: " + std::to_string(o.camera_fps.size()) +
                       " camera frame rates for " + std::to_string(nc) + " cameras");
  }
  s.camera_fps.assign(nc, o.fps);
  for (int c = 0; c < static_cast<int>(o.camera_fps.size()); ++c) {
    const double r = o.camera_fps[c];
    if (!(r > 0.0) || !(r < 100000.0)) {
      throw Error::Usage("scene: camera " + std::to_string(c) + " frame rate must be positive");
    }
    s.camera_fps[c] = r;
  }
  s.time_offset_s.assign(nc, 0.0);
  s.clock_rate.assign(nc, 1.0);
  s.calibration_start_s.assign(nc, 0.0);
  if (o.line_delay_s.size() > 1 && static_cast<int>(o.line_delay_s.size()) != nc) {
    throw Error::Usage("scene: " + std::to_string(o.line_delay_s.size()) +
                       " rolling-shutter line delays for " + std::to_string(nc) + " cameras");
  }
  s.line_delay_s.assign(nc, o.line_delay_s.size() == 1 ? o.line_delay_s[0] : 0.0);
  for (int c = 0; c < static_cast<int>(o.line_delay_s.size()) && o.line_delay_s.size() > 1; ++c) {
    s.line_delay_s[c] = o.line_delay_s[c];
  }
  for (int c = 0; c < nc; ++c) {
    const double d = s.line_delay_s[c];
    if (!(d >= 0.0) || d * o.rig.height > 1.0 / s.camera_fps[c] + 1e-12) {
      throw Error::Usage("scene: camera " + std::to_string(c) +
                         " line delay must be ≥ 0 and its readout (line delay × rows) at most "
                         "the frame interval");
    }
  }
  s.source_frame.resize(nc);
  for (int c = 0; c < nc; ++c) {
    const int n = static_cast<int>(std::floor(o.seconds * s.camera_fps[c] + 1e-9));
    if (n < 2)
      throw Error::Usage("scene: camera " + std::to_string(c) + " has fewer than 2 frames");
    s.source_frame[c].resize(n);
    for (int f = 0; f < n; ++f) s.source_frame[c][f] = f;
  }
}

// The clock faults (start_offset_s, fps_actual, drift_ppm) of camera timing: each camera's
// start and rate, and its frame count (its recording stops with camera 0's). Throws kt::Error
// (usage) for a rate more than 5 % off the nominal or a camera that starts after the take ends.
void ApplyClockFaults(const SceneOptions& o, int nc, Scene* sp) {
  Scene& s = *sp;
  std::vector<double> start(nc, 0.0);
  for (const Fault& f : o.faults) {
    if (f.camera < 0 || f.camera >= nc) continue;  // ApplyFault names the camera
    if (f.kind == Fault::Kind::kStartOffset) start[f.camera] += f.value[0];
    if (f.kind == Fault::Kind::kCalibrationStartOffset) {
      s.calibration_start_s[f.camera] += f.value[0];
    }
    if (f.kind == Fault::Kind::kFpsActual)
      s.clock_rate[f.camera] *= f.value[0] / s.camera_fps[f.camera];
    if (f.kind == Fault::Kind::kDriftPpm) s.clock_rate[f.camera] *= 1.0 + 1e-6 * f.value[0];
  }
  for (int c = 0; c < nc; ++c) {
    if (!(std::abs(s.clock_rate[c] - 1.0) <= 0.05)) {
      throw Error::Usage("scene: camera " + std::to_string(c) +
                         "'s actual frame rate is more than 5 % off its nominal one");
    }
    if (start[c] == 0.0 && s.clock_rate[c] == 1.0) continue;
    s.time_offset_s[c] += start[c];
    const double end = start[0] + o.seconds;  // the take ends with camera 0's recording
    const int n =
        static_cast<int>(std::floor((end - start[c]) * s.camera_fps[c] * s.clock_rate[c] + 1e-9));
    if (n < 2) {
      throw Error::Usage("scene: camera " + std::to_string(c) + " starts " +
                         FormatNumber(start[c]) + " s after camera 0, too late for the take of " +
                         FormatNumber(o.seconds) + " s");
    }
    s.source_frame[c].resize(n);
    for (int f = 0; f < n; ++f) s.source_frame[c][f] = f;
  }
}

// Applies fault `f` (the `fi`-th of the scene) to the claimed or true rig, the camera timing or
// the tag displacements of `s`, drawing from its own generator seeded with `seed` and `fi`.
void ApplyFault(const Fault& f, std::size_t fi, std::uint64_t seed, int nc, Scene* sp) {
  Scene& s = *sp;
  std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + 7919 * (fi + 1));
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::normal_distribution<double> normal(0.0, 1.0);
  const int c = f.camera;
  switch (f.kind) {
    case Fault::Kind::kRotate: {
      const Camera& cam = s.claimed_rig.camera(c);
      const Eigen::Vector3d axis = f.axis == 'x'   ? Eigen::Vector3d::UnitX()
                                   : f.axis == 'z' ? Eigen::Vector3d::UnitZ()
                                                   : Eigen::Vector3d::UnitY();
      const Eigen::Matrix3d r =
          Eigen::AngleAxisd(f.value[0] * kDeg, axis).toRotationMatrix() * cam.rotation();
      s.claimed_rig.set_camera(c, WithPose(cam, r, -(r * cam.Centre())));
      break;
    }
    case Fault::Kind::kTranslate: {
      const Camera& cam = s.claimed_rig.camera(c);
      const Eigen::Vector3d centre = cam.Centre() + 1e-3 * f.value;
      s.claimed_rig.set_camera(c, WithPose(cam, cam.rotation(), -(cam.rotation() * centre)));
      break;
    }
    case Fault::Kind::kFocal: {
      const Camera& cam = s.claimed_rig.camera(c);
      const double k = 1.0 + f.value[0] / 100.0;
      s.claimed_rig.set_camera(
          c, WithIntrinsics(cam, cam.fx() * k, cam.fy() * k, cam.cx(), cam.cy(), cam.distortion()));
      break;
    }
    case Fault::Kind::kPrincipalPoint: {
      const Camera& cam = s.claimed_rig.camera(c);
      s.claimed_rig.set_camera(c, WithIntrinsics(cam, cam.fx(), cam.fy(), cam.cx() + f.value[0],
                                                 cam.cy() + f.value[1], cam.distortion()));
      break;
    }
    case Fault::Kind::kOmitDistortion: {
      const Camera& cam = s.claimed_rig.camera(c);
      s.claimed_rig.set_camera(c,
                               WithIntrinsics(cam, cam.fx(), cam.fy(), cam.cx(), cam.cy(),
                                              std::vector<double>(cam.distortion().size(), 0.0)));
      break;
    }
    case Fault::Kind::kBias: {
      const Camera& cam = s.true_rig.camera(c);
      s.true_rig.set_camera(c, WithIntrinsics(cam, cam.fx(), cam.fy(), cam.cx() + f.value[0],
                                              cam.cy() + f.value[1], cam.distortion()));
      break;
    }
    case Fault::Kind::kTimeOffset:
      s.time_offset_s[c] += f.value[0] / 1000.0;
      break;
    case Fault::Kind::kStartOffset:
    case Fault::Kind::kCalibrationStartOffset:
    case Fault::Kind::kFpsActual:
    case Fault::Kind::kDriftPpm:
      break;  // ApplyClockFaults
    case Fault::Kind::kDrop:
      for (int fr = 1; fr < s.CameraFrames(c); ++fr) {
        if (uniform(rng) < f.value[0]) s.source_frame[c][fr] = s.source_frame[c][fr - 1];
      }
      break;
    case Fault::Kind::kPixelNoise:
      for (int fr = 0; fr < s.CameraFrames(c); ++fr) {
        for (int t = 0; t < static_cast<int>(s.model.tags.size()); ++t) {
          const double du = f.value[0] * normal(rng), dv = f.value[0] * normal(rng);
          s.displacements.push_back({c, fr, t, {du, dv}, false});
        }
      }
      break;
    case Fault::Kind::kOutliers:
      for (int cam = 0; cam < nc; ++cam) {
        if (c >= 0 && cam != c) continue;
        for (int fr = 0; fr < s.CameraFrames(cam); ++fr) {
          for (int t = 0; t < static_cast<int>(s.model.tags.size()); ++t) {
            if (uniform(rng) >= f.value[0]) continue;
            const double mag = 4.0 + 8.0 * uniform(rng);
            const double ang = 2.0 * std::numbers::pi * uniform(rng);
            s.displacements.push_back(
                {cam, fr, t, {mag * std::cos(ang), mag * std::sin(ang)}, true});
          }
        }
      }
      break;
    case Fault::Kind::kOcclusion:
      break;  // applied at view time
  }
}

}  // namespace

namespace {

// The rotational coordinates that drive segment `seg`'s own joint.
std::vector<int> JointRotations(const skeleton::Model& m, int seg) {
  std::vector<int> out;
  for (const skeleton::JointAxis& a : m.segments[seg].joint.axes) {
    if (a.kind == skeleton::JointAxis::Kind::kRotation && a.coordinate >= 0 &&
        m.coordinates[a.coordinate].type == skeleton::Coordinate::Type::kRotational &&
        std::find(out.begin(), out.end(), a.coordinate) == out.end()) {
      out.push_back(a.coordinate);
    }
  }
  return out;
}

// A random unit vector (three normal draws, normalised).
Eigen::Vector3d RandomDirection(std::mt19937_64& rng, std::normal_distribution<double>& normal) {
  Eigen::Vector3d v(normal(rng), normal(rng), normal(rng));
  return v.normalized();
}

// `v` along the skin under tag `tag`: its component along the tag's normal removed (a tag does not
// sink into its segment or lift off it).
Eigen::Vector3d AlongSkin(const skeleton::Model& m, int tag, const Eigen::Vector3d& v) {
  const Eigen::Vector3d n = m.tags[tag].pose.rotation.col(2);
  return v - n * n.dot(v);
}

// Scene::foot_strikes and Scene::soft_tissue_wobble from SceneOptions::soft_tissue (see there):
// per struck leg segment a frequency, and per tag and strike an amplitude along the skin (the
// segment's random direction, a third of the tag's own), drawn from their own random stream.
void SetUpWobble(const SceneOptions& o, Scene* s) {
  constexpr double kPeak = 0.003, kDecay = 0.06;  // metres at soft_tissue 1; seconds
  const skeleton::Model& m = s->model;
  const double impact =
      o.motion == "impact" ? (o.impact_time_s >= 0.0 ? o.impact_time_s : 0.6 * o.seconds) : -1.0;
  s->foot_strikes = FindFootStrikes(m, s->motion, o.seconds, impact);
  s->soft_tissue_wobble.assign(m.tags.size(), {});
  std::mt19937_64 rng(o.seed * 0x9E3779B97F4A7C15ull + 0x30BB1Eull);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  auto direction = [&]() { return RandomDirection(rng, normal); };
  const int ns = static_cast<int>(m.segments.size());
  std::vector<double> frequency(ns);
  for (double& f : frequency) f = 12.0 + 6.0 * uniform(rng);
  for (const FootStrike& strike : s->foot_strikes) {
    // The struck leg: the foot's ancestors below the root.
    std::vector<char> struck(ns, 0);
    for (int seg = m.segments[strike.segment].parent; seg >= 0 && m.segments[seg].parent >= 0;
         seg = m.segments[seg].parent) {
      struck[seg] = 1;
    }
    std::vector<Eigen::Vector3d> shared(ns);
    for (Eigen::Vector3d& d : shared) d = direction();
    for (std::size_t i = 0; i < m.tags.size(); ++i) {
      const int seg = m.tags[i].segment;
      const Eigen::Vector3d own = direction();
      if (!struck[seg]) continue;
      const Eigen::Vector3d a =
          AlongSkin(m, static_cast<int>(i), o.soft_tissue * kPeak * (shared[seg] + own / 3.0));
      s->soft_tissue_wobble[i].push_back({strike.time_s, frequency[seg], kDecay, a});
    }
  }
}

// Scene::soft_tissue from SceneOptions::soft_tissue (see there): per tag, the rotations of its
// segment's joint (not the root's: that is the body's orientation in the room) and of its child
// segments' joints, each with the cluster's and the tag's own random gain, along the skin (in the
// tag's plane).
void SetUpSoftTissue(const SceneOptions& o, Scene* s) {
  if (!(o.soft_tissue >= 0.0 && o.soft_tissue <= 5.0)) {
    throw Error::Usage("scene: soft tissue must be 0–5 (1 = typical walking)");
  }
  if (o.soft_tissue == 0.0) return;
  constexpr double kClusterGain = 0.008, kTagGain = 0.002;  // metres per radian at 1
  const skeleton::Model& m = s->model;
  Eigen::VectorXd q, qd, qdd;
  s->motion.Evaluate(0.0, &q, &qd, &qdd);
  std::mt19937_64 rng(o.seed * 0x9E3779B97F4A7C15ull + 0x50F7115ull);
  std::normal_distribution<double> normal;
  auto direction = [&]() { return RandomDirection(rng, normal); };
  const int ns = static_cast<int>(m.segments.size());
  std::vector<std::vector<int>> drivers(ns);
  std::vector<std::vector<Eigen::Vector3d>> cluster(ns);
  for (int seg = 0; seg < ns; ++seg) {
    if (m.segments[seg].parent >= 0) drivers[seg] = JointRotations(m, seg);
    for (int child = 0; child < ns; ++child) {
      if (m.segments[child].parent != seg) continue;
      for (int c : JointRotations(m, child)) {
        if (std::find(drivers[seg].begin(), drivers[seg].end(), c) == drivers[seg].end()) {
          drivers[seg].push_back(c);
        }
      }
    }
    for (std::size_t k = 0; k < drivers[seg].size(); ++k) {
      cluster[seg].push_back(o.soft_tissue * kClusterGain * direction());
    }
  }
  s->soft_tissue.assign(m.tags.size(), {});
  for (std::size_t i = 0; i < m.tags.size(); ++i) {
    const int seg = m.tags[i].segment;
    for (std::size_t k = 0; k < drivers[seg].size(); ++k) {
      const int c = drivers[seg][k];
      const Eigen::Vector3d g = AlongSkin(m, static_cast<int>(i),
                                          cluster[seg][k] + o.soft_tissue * kTagGain * direction());
      s->soft_tissue[i].push_back({c, q[c], g});
    }
  }
  SetUpWobble(o, s);
}

// Bends every tag round its limb (SceneOptions::tag_bend_radius_m): Scene::tag_bend, and the
// model's tag corner landmarks moved onto the bent surface.
void BendTags(double radius_m, Scene* s) {
  if (!std::isfinite(radius_m) || radius_m < 0.0) {
    throw Error::Usage("scene: the tags' bend radius must be ≥ 0 (0 = flat)");
  }
  if (radius_m == 0.0) return;
  skeleton::Model& m = s->model;
  for (int i = 0; i < static_cast<int>(m.tags.size()); ++i) {
    const skeleton::TagAttachment& t = m.tags[i];
    PlanarObject shape;
    shape.bend = LimbBend(m, i, radius_m);
    const double reach = BendReach(shape.bend, t.size_m);
    if (reach > 0.5 * std::numbers::pi * radius_m) {
      char need[32];
      std::snprintf(need, sizeof need, "%.3f", reach / (0.5 * std::numbers::pi));
      throw Error::Usage("scene: a bend radius of " + std::to_string(radius_m) + " m wraps tag " +
                         std::to_string(t.id) +
                         " more than a quarter turn round its limb (needs ≥ " + need + " m)");
    }
    const auto names = skeleton::TagLandmarkNames(m.segments.at(t.segment).name, t.id);
    const auto offsets = skeleton::TagLandmarkOffsets(t.size_m);
    for (std::size_t k = 0; k < names.size(); ++k) {
      const int mk = m.FindMarker(names[k]);
      if (mk >= 0) {
        m.markers[mk].location = t.pose * SurfacePoint(shape, offsets[k].x(), offsets[k].y());
      }
    }
    s->tag_bend.push_back(shape.bend);
  }
}

}  // namespace

Scene GenerateScene(const skeleton::Model& model, const SceneOptions& o) {
  if (!(o.fps > 0.0) || !(o.seconds > 0.0))
    throw Error::Usage("scene: fps and seconds must be > 0");
  if (model.tags.empty()) throw Error::Usage("scene: the model carries no tags");
  Scene s;
  s.model = model;
  s.model.AddTagLandmarkMarkers();
  if (!(o.print_scale >= 0.8 && o.print_scale <= 1.2)) {
    throw Error::Usage("scene: the tags' print scale must be 0.8–1.2");
  }
  if (o.print_scale != 1.0) {  // the tags as printed: every size and landmark scaled
    for (skeleton::TagAttachment& t : s.model.tags) {
      t.size_m *= o.print_scale;
      const auto names = skeleton::TagLandmarkNames(s.model.segments.at(t.segment).name, t.id);
      const auto offsets = skeleton::TagLandmarkOffsets(t.size_m);
      for (std::size_t k = 0; k < names.size(); ++k) {
        const int m = s.model.FindMarker(names[k]);
        if (m >= 0) s.model.markers[m].location = t.pose * offsets[k];
      }
    }
  }
  BendTags(o.tag_bend_radius_m, &s);
  s.model.Validate("scene model");
  s.fps = o.fps;
  s.num_frames = static_cast<int>(std::floor(o.seconds * o.fps + 1e-9));
  if (s.num_frames < 2) throw Error::Usage("scene: fewer than 2 frames");
  s.seed = o.seed;
  s.faults = o.faults;
  if (o.render_bodies) s.bodies = MakeSegmentBoxes(s.model, o.tag_bend_radius_m);
  if (o.motion == "walk") {
    s.motion = WalkMotion(s.model, o.walk);
  } else if (o.motion == "impact") {
    const double ti = o.impact_time_s >= 0.0 ? o.impact_time_s : 0.6 * o.seconds;
    s.motion = ImpactMotion(s.model, o.walk, ti);
  } else {
    throw Error::Usage("scene: unknown motion '" + o.motion + "' (walk or impact)");
  }
  SetUpSoftTissue(o, &s);
  RigOptions ro = o.rig;
  ro.seed = o.seed;
  const Rig base = GenerateRig(ro);
  const int nc = static_cast<int>(base.size());
  for (const Fault& f : s.faults) {
    if (f.camera >= nc) {
      throw Error::Usage("fault '" + f.spec + "': the rig has only " + std::to_string(nc) +
                         " cameras");
    }
  }
  s.true_rig = base;
  s.claimed_rig = base;
  SetUpCameraTiming(o, nc, &s);
  // The cameras' rolling shutter, in the truth and in the lab's calibration (it measured it).
  for (int c = 0; c < nc; ++c) {
    for (Rig* rig : {&s.true_rig, &s.claimed_rig}) {
      Camera cam = rig->camera(c);
      cam.set_line_delay(s.line_delay_s[c]);
      rig->set_camera(c, std::move(cam));
    }
  }
  ApplyClockFaults(o, nc, &s);
  for (std::size_t fi = 0; fi < s.faults.size(); ++fi) {
    ApplyFault(s.faults[fi], fi, o.seed, nc, &s);
  }
  std::stable_sort(s.displacements.begin(), s.displacements.end(),
                   [](const TagDisplacement& a, const TagDisplacement& b) {
                     return std::tie(a.camera, a.frame, a.tag) < std::tie(b.camera, b.frame, b.tag);
                   });
  return s;
}

std::vector<TagView> TagViews(const Scene& scene, int camera, int frame, double time_shift_s) {
  const Camera& cam = scene.true_rig.camera(camera);
  const double t = scene.CaptureTime(camera, frame) + time_shift_s;
  const auto poses = TagPoses(scene, t);
  const Eigen::Vector3d centre = cam.Centre();
  std::vector<TagView> views(poses.size());
  for (std::size_t i = 0; i < poses.size(); ++i) {
    TagView& v = views[i];
    v.tag = static_cast<int>(i);
    v.id = scene.model.tags[i].id;
    v.size_m = scene.model.tags[i].size_m;
    v.pose = poses[i];
    v.front_facing = FrontFacing(poses[i], centre);
    v.occluded = Occluded(scene, camera, t, static_cast<int>(i));
    if (!scene.tag_bend.empty()) v.bend = scene.tag_bend[i];
  }
  // Displacements of this camera frame: move the tag parallel to the image plane.
  const auto lo = std::lower_bound(
      scene.displacements.begin(), scene.displacements.end(), std::make_pair(camera, frame),
      [](const TagDisplacement& d, const std::pair<int, int>& k) {
        return std::tie(d.camera, d.frame) < std::tie(k.first, k.second);
      });
  for (auto it = lo; it != scene.displacements.end() && it->camera == camera && it->frame == frame;
       ++it) {
    TagView& v = views[it->tag];
    const double depth = cam.WorldToCamera(v.pose.translation).z();
    if (!(depth > 0.0)) continue;
    const Eigen::Vector3d shift_cam(it->offset_px.x() * depth / cam.fx(),
                                    it->offset_px.y() * depth / cam.fy(), 0.0);
    v.pose.translation += cam.rotation().transpose() * shift_cam;
  }
  return views;
}

std::vector<PlanarObject> BodyObjects(const Scene& scene, int camera, int frame,
                                      double time_shift_s) {
  std::vector<PlanarObject> out;
  if (scene.bodies.empty()) return out;
  const auto poses = SegmentPoses(scene, scene.CaptureTime(camera, frame) + time_shift_s);
  out.reserve(6 * scene.bodies.size());
  for (const SegmentBox& b : scene.bodies) {
    for (PlanarObject& f : BoxFaces(b, poses[b.segment])) out.push_back(std::move(f));
  }
  return out;
}

namespace {

// The world displacement of a landmark of tag `tag` (−1: not a tag landmark) by soft tissue.
Eigen::Vector3d SkinShift(const Scene& scene, const std::vector<skeleton::RigidTransform>& poses,
                          int tag, const double* q, double t) {
  if (tag < 0 || scene.soft_tissue.empty()) return Eigen::Vector3d::Zero();
  return poses[scene.model.tags[tag].segment].rotation * SoftTissueOffset(scene, tag, q, t);
}

// The image of landmark `m` in camera `c` with a rolling shutter: the point at the time of the row
// it lands on, t + (v − (height − 1)/2)·line delay (fixed-point iteration; it contracts by
// line delay × the image's vertical speed, a small fraction). Float32-rounded positions as in
// ComputeProjections.
std::optional<Eigen::Vector2d> RollingShutterProjection(const Scene& scene, int c, double t, int m,
                                                        int tag) {
  const Camera& cam = scene.true_rig.camera(c);
  const double delay = scene.line_delay_s[c];
  const double mid = 0.5 * (cam.height() - 1);
  Eigen::VectorXd q, qd, qdd;
  std::optional<Eigen::Vector2d> px;
  double tr = t;
  for (int it = 0; it < 8; ++it) {
    scene.motion.Evaluate(tr, &q, &qd, &qdd);
    const Eigen::Vector3d x =
        skeleton::ComputeMarkerPositions(scene.model, q.data()).col(m).cast<float>().cast<double>();
    px = cam.Project(x + SkinShift(scene, SegmentPoses(scene, tr), tag, q.data(), tr));
    if (!px) return px;
    const double next = t + ((*px)[1] - mid) * delay;
    if (std::abs(next - tr) < 1e-10) break;
    tr = next;
  }
  return px;
}

// Whether the straight path from `from` to `to` (world) crosses, at a path parameter in
// (0, 1 − 1e-9), the quad of half-width `half` (metres, texture coordinates) of a tag at `pose`
// with bend `bend`.
bool PathHitsQuad(const skeleton::RigidTransform& pose, double half, const Bend& bend,
                  const Eigen::Vector3d& from, const Eigen::Vector3d& to) {
  const Eigen::Vector3d o = pose.rotation.transpose() * (from - pose.translation);
  const Eigen::Vector3d d = pose.rotation.transpose() * (to - from);
  auto inside = [&](const Eigen::Vector2d& x) {
    return std::abs(x.x()) <= half && std::abs(x.y()) <= half;
  };
  if (!bend.bent()) {
    if (std::abs(d.z()) < 1e-12) return false;
    const double s = -o.z() / d.z();
    return s > 0.0 && s < 1.0 - 1e-9 && inside((o + s * d).head<2>());
  }
  // The cylinder (across coordinate u = p·c, depth w = p_z) u² + (w − r)² = r².
  const double r = bend.radius_m;
  const Eigen::Vector2d c(bend.axis.y(), -bend.axis.x());
  const double u = o.x() * c.x() + o.y() * c.y(), du = d.x() * c.x() + d.y() * c.y();
  const double w = o.z() - r, dw = d.z();
  const double qa = du * du + dw * dw, qb = 2.0 * (u * du + w * dw), qc = u * u + w * w - r * r;
  const double disc = qb * qb - 4.0 * qa * qc;
  if (!(qa > 0.0) || disc < 0.0) return false;
  PlanarObject shape;
  shape.bend = bend;
  for (const double sign : {-1.0, 1.0}) {
    const double s = (-qb + sign * std::sqrt(disc)) / (2.0 * qa);
    if (s > 0.0 && s < 1.0 - 1e-9 && inside(TexturePointOf(shape, o + s * d))) return true;
  }
  return false;
}

}  // namespace

std::vector<Projection> ComputeProjections(const Scene& scene) {
  const auto tag_of = MarkerTags(scene.model);
  const int nc = static_cast<int>(scene.true_rig.size());
  const int nm = static_cast<int>(scene.model.markers.size());
  std::vector<Projection> out;
  int max_frames = 0;
  std::size_t total = 0;
  for (int c = 0; c < nc; ++c) {
    max_frames = std::max(max_frames, scene.CameraFrames(c));
    total += static_cast<std::size_t>(scene.CameraFrames(c)) * nm;
  }
  out.reserve(total);
  Eigen::VectorXd q, qd, qdd;
  for (int f = 0; f < max_frames; ++f) {
    for (int c = 0; c < nc; ++c) {
      if (f >= scene.CameraFrames(c)) continue;
      const Camera& cam = scene.true_rig.camera(c);
      const double t = scene.CaptureTime(c, f);
      scene.motion.Evaluate(t, &q, &qd, &qdd);
      // Rounded to float32 as truth/landmarks.c3d stores them, so that projecting the file's
      // positions reproduces these projections exactly.
      const Eigen::Matrix3Xd x =
          skeleton::ComputeMarkerPositions(scene.model, q.data()).cast<float>().cast<double>();
      const auto segment_poses = SegmentPoses(scene, t);
      const auto poses = TagPoses(scene, segment_poses, q.data(), t);
      const Eigen::Vector3d centre = cam.Centre();
      for (int m = 0; m < nm; ++m) {
        Projection p;
        p.frame = f;
        p.camera = c;
        p.landmark = m;
        p.u = p.v = std::numeric_limits<double>::quiet_NaN();
        // Where the landmark is: on its bone, moved by the skin when it is a tag's.
        const Eigen::Vector3d xm =
            x.col(m) + SkinShift(scene, segment_poses, tag_of[m], q.data(), t);
        const auto px = scene.line_delay_s[c] > 0.0
                            ? RollingShutterProjection(scene, c, t, m, tag_of[m])
                            : cam.Project(xm);
        if (px) {
          p.u = (*px)[0];
          p.v = (*px)[1];
        }
        bool vis = px && p.u >= -0.5 && p.v >= -0.5 && p.u <= cam.width() - 0.5 &&
                   p.v <= cam.height() - 0.5;
        const int own = tag_of[m];
        if (vis && own >= 0) {
          vis = FrontFacing(poses[own], centre) && !Occluded(scene, c, t, own);
        }
        if (vis) {
          // Hidden by another tag's quad between the camera and the landmark?
          for (std::size_t k = 0; k < poses.size() && vis; ++k) {
            if (static_cast<int>(k) == own) continue;
            const Bend bend = scene.tag_bend.empty() ? Bend{} : scene.tag_bend[k];
            if (PathHitsQuad(poses[k], 0.5 * kQuadScale * scene.model.tags[k].size_m, bend, centre,
                             xm)) {
              vis = false;
            }
          }
          // Hidden by a segment body? (A tag's own box lies behind the tag's plane.)
          const int own_segment = scene.model.markers[m].segment;
          for (std::size_t k = 0; k < scene.bodies.size() && vis; ++k) {
            const SegmentBox& b = scene.bodies[k];
            if (own < 0 && b.segment == own_segment) continue;
            if (BoxBlocksPath(b, segment_poses[b.segment], centre, xm)) vis = false;
          }
        }
        p.visible = vis;
        out.push_back(p);
      }
    }
  }
  return out;
}

namespace {

// Writes truth/landmarks.c3d: the true landmark positions (m) of every frame.
void WriteLandmarksC3d(const Scene& scene, const std::filesystem::path& root,
                       const std::vector<std::string>& names, const LandmarkTruth& truth) {
  const int nf = scene.num_frames;
  const int nm = static_cast<int>(names.size());
  MarkerTrajectories traj(nf, names, TimeBase::Constant(scene.fps));
  traj.set_source_unit(LengthUnit::kMetre);
  for (int f = 0; f < nf; ++f) {
    for (int m = 0; m < nm; ++m) {
      traj.SetSample(f, m, truth.position.block<1, 3>(f, 3 * m).transpose());
    }
  }
  WriteC3d((root / "truth" / "landmarks.c3d").string(), traj);
}

// With soft tissue, writes truth/landmarks_skin.c3d: the landmarks where the skin carried them
// (tag landmarks moved by their tag's soft-tissue offset), every frame (m).
void WriteSkinLandmarksC3d(const Scene& scene, const std::filesystem::path& root,
                           const std::vector<std::string>& names, const LandmarkTruth& truth) {
  if (scene.soft_tissue.empty()) return;
  const std::vector<int> tag_of = MarkerTags(scene.model);
  const int nf = scene.num_frames;
  const int nm = static_cast<int>(names.size());
  MarkerTrajectories traj(nf, names, TimeBase::Constant(scene.fps));
  traj.set_source_unit(LengthUnit::kMetre);
  Eigen::VectorXd q, qd, qdd;
  for (int f = 0; f < nf; ++f) {
    const double t = scene.FrameTime(f);
    scene.motion.Evaluate(t, &q, &qd, &qdd);
    const auto poses = SegmentPoses(scene, t);
    for (int m = 0; m < nm; ++m) {
      const Eigen::Vector3d bone = truth.position.block<1, 3>(f, 3 * m).transpose();
      traj.SetSample(f, m, bone + SkinShift(scene, poses, tag_of[m], q.data(), t));
    }
  }
  WriteC3d((root / "truth" / "landmarks_skin.c3d").string(), traj);
}

// Writes truth/derivatives.csv: t, then per landmark x y z vx vy vz ax ay az (m, m/s, m/s²).
void WriteDerivativesCsv(const std::filesystem::path& root, const std::vector<std::string>& names,
                         const std::vector<double>& times, const LandmarkTruth& truth) {
  const int nf = static_cast<int>(times.size());
  const int nm = static_cast<int>(names.size());
  Table deriv;
  deriv.column_labels.push_back("t");
  for (const std::string& n : names) {
    for (const char* s : {"_x", "_y", "_z", "_vx", "_vy", "_vz", "_ax", "_ay", "_az"}) {
      deriv.column_labels.push_back(n + s);
    }
  }
  deriv.values.resize(nf, 1 + 9 * nm);
  for (int f = 0; f < nf; ++f) {
    deriv.values(f, 0) = times[f];
    for (int m = 0; m < nm; ++m) {
      for (int r = 0; r < 3; ++r) {
        deriv.values(f, 1 + 9 * m + r) = truth.position(f, 3 * m + r);
        deriv.values(f, 4 + 9 * m + r) = truth.velocity(f, 3 * m + r);
        deriv.values(f, 7 + 9 * m + r) = truth.acceleration(f, 3 * m + r);
      }
    }
  }
  WriteCsvTable((root / "truth" / "derivatives.csv").string(), deriv);
}

// Writes truth/coordinates.mot: the true model coordinates (rotations in degrees).
void WriteCoordinatesMot(const skeleton::Model& model, const std::filesystem::path& root,
                         const std::vector<double>& times, const LandmarkTruth& truth) {
  const int nf = static_cast<int>(times.size());
  Table mot;
  mot.name = "Coordinates";
  mot.in_degrees = true;
  mot.column_labels.push_back("time");
  for (const auto& c : model.coordinates) mot.column_labels.push_back(c.name);
  mot.values.resize(nf, 1 + model.coordinates.size());
  for (int f = 0; f < nf; ++f) {
    mot.values(f, 0) = times[f];
    for (std::size_t c = 0; c < model.coordinates.size(); ++c) {
      const bool rot = model.coordinates[c].type == skeleton::Coordinate::Type::kRotational;
      mot.values(f, 1 + c) = truth.coordinates(f, c) * (rot ? 180.0 / std::numbers::pi : 1.0);
    }
  }
  WriteMot((root / "truth" / "coordinates.mot").string(), mot, {17});
}

// Writes truth/projections.csv: the true image position and visibility of every landmark.
void WriteProjectionsCsv(const Scene& scene, const std::filesystem::path& root) {
  const skeleton::Model& model = scene.model;
  const auto projections = ComputeProjections(scene);
  WriteFileAtomically((root / "truth" / "projections.csv").string(), [&](std::ostream& os) {
    os.precision(17);
    os << "frame,camera,landmark,u,v,visible\n";
    for (const Projection& p : projections) {
      os << p.frame << ',' << scene.true_rig.camera(p.camera).name() << ','
         << model.markers[p.landmark].name << ',' << p.u << ',' << p.v << ',' << (p.visible ? 1 : 0)
         << '\n';
    }
  });
}

// Writes truth/faults.json: the injected faults, camera timing and tag displacements.
void WriteFaultsJson(const Scene& scene, const std::filesystem::path& root) {
  const skeleton::Model& model = scene.model;
  const int nf = scene.num_frames;
  nlohmann::json j;
  j["seed"] = scene.seed;
  j["fps"] = scene.fps;
  j["frames"] = nf;
  j["faults"] = nlohmann::json::array();
  for (const Fault& f : scene.faults) {
    nlohmann::json jf;
    jf["spec"] = FaultSpec(f);
    jf["category"] = f.Category();
    jf["systematic"] = f.IsSystematic();
    jf["camera"] = f.camera >= 0 ? nlohmann::json(scene.true_rig.camera(f.camera).name())
                                 : nlohmann::json(nullptr);
    jf["camera_index"] = f.camera;
    jf["value"] = {f.value[0], f.value[1], f.value[2]};
    j["faults"].push_back(jf);
  }
  nlohmann::json cams = nlohmann::json::array();
  for (int c = 0; c < static_cast<int>(scene.true_rig.size()); ++c) {
    nlohmann::json jc;
    jc["name"] = scene.true_rig.camera(c).name();
    jc["fps"] = scene.camera_fps[c];
    jc["frames"] = scene.CameraFrames(c);
    jc["time_offset_ms"] = 1000.0 * scene.time_offset_s[c];  // frame 0's exposure time
    jc["rate_ratio"] = scene.clock_rate[c];                  // actual over nominal rate
    // Calibration frame 0's exposure time against camera 0's.
    jc["calibration_time_offset_ms"] =
        1000.0 * (scene.calibration_start_s[c] - scene.calibration_start_s[0]);
    jc["line_delay_us"] = 1e6 * scene.line_delay_s[c];
    std::vector<int> dropped;
    for (int f = 1; f < scene.CameraFrames(c); ++f) {
      if (scene.source_frame[c][f] != f) dropped.push_back(f);
    }
    jc["dropped_frames"] = dropped;
    cams.push_back(jc);
  }
  j["cameras"] = cams;
  nlohmann::json disp = nlohmann::json::array();
  for (const TagDisplacement& d : scene.displacements) {
    disp.push_back({{"camera", scene.true_rig.camera(d.camera).name()},
                    {"frame", d.frame},
                    {"tag_id", model.tags[d.tag].id},
                    {"offset_px", {d.offset_px.x(), d.offset_px.y()}},
                    {"outlier", d.outlier}});
  }
  j["displacements"] = disp;
  WriteFileAtomically((root / "truth" / "faults.json").string(), kt::json::ToText(j));
}

}  // namespace

void WriteSceneTruth(const Scene& scene, const std::string& dir) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(fs::path(dir) / "truth", ec);
  if (ec) throw Error::Io(dir, "cannot create the folder: " + ec.message());
  const fs::path root(dir);
  WriteCalibrationToml((root / "calibration_true.toml").string(), scene.true_rig);
  WriteCalibrationToml((root / "calibration_claimed.toml").string(), scene.claimed_rig);

  const skeleton::Model& model = scene.model;
  const int nf = scene.num_frames;
  std::vector<double> times(nf);
  for (int f = 0; f < nf; ++f) times[f] = scene.FrameTime(f);
  const LandmarkTruth truth = EvaluateLandmarks(model, scene.motion, times);

  std::vector<std::string> names;
  for (const auto& m : model.markers) names.push_back(m.name);
  WriteLandmarksC3d(scene, root, names, truth);
  WriteSkinLandmarksC3d(scene, root, names, truth);
  WriteDerivativesCsv(root, names, times, truth);
  WriteCoordinatesMot(model, root, times, truth);
  WriteProjectionsCsv(scene, root);
  WriteFaultsJson(scene, root);
}

}  // namespace kt::synthetic
