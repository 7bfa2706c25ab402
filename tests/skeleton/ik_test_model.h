// An in-code lower-body + trunk model of gait2354's size for the inverse-kinematics tests and
// benchmark: 12 segments, 23 coordinates (pelvis 3 rotations + 3 translations, ball hips, knees
// with coupled translations, ankles, oblique subtalar axes, locked mtp joints, 3-rotation
// lumbar), 31 markers; Y up, X forward, Z to the right.
#pragma once

#include <Eigen/Core>
#include <random>
#include <string>
#include <vector>

#include "kinetrace/core/marker_trajectories.h"
#include "kinetrace/core/time_base.h"
#include "kinetrace/skeleton/kinematics.h"
#include "kinetrace/skeleton/model.h"

namespace kt::skeleton::testing {

inline JointAxis RotAxis(Eigen::Vector3d axis, int coordinate, CoordinateFunction f = {}) {
  return {JointAxis::Kind::kRotation, axis.normalized(), coordinate, std::move(f)};
}
inline JointAxis TransAxis(Eigen::Vector3d axis, int coordinate, CoordinateFunction f = {}) {
  return {JointAxis::Kind::kTranslation, axis.normalized(), coordinate, std::move(f)};
}

inline Model LegsModel() {
  using T = Coordinate::Type;
  constexpr double d = 3.141592653589793 / 180.0;
  Model m;
  m.name = "legs23";
  auto coord = [&](const std::string& name, T type, double lo, double hi) {
    Coordinate c;
    c.name = name;
    c.type = type;
    c.range_min = lo;
    c.range_max = hi;
    m.coordinates.push_back(c);
    return static_cast<int>(m.coordinates.size()) - 1;
  };
  auto segment = [&](const std::string& name, int parent, Eigen::Vector3d offset,
                     std::vector<JointAxis> axes) {
    Segment s;
    s.name = name;
    s.parent = parent;
    s.joint.name = name + "_joint";
    s.joint.parent_offset.translation = offset;
    s.joint.axes = std::move(axes);
    m.segments.push_back(std::move(s));
    return static_cast<int>(m.segments.size()) - 1;
  };
  const int tilt = coord("pelvis_tilt", T::kRotational, -90 * d, 90 * d);
  const int list = coord("pelvis_list", T::kRotational, -90 * d, 90 * d);
  const int rot = coord("pelvis_rotation", T::kRotational, -90 * d, 90 * d);
  const int tx = coord("pelvis_tx", T::kTranslational, -5, 5);
  const int ty = coord("pelvis_ty", T::kTranslational, -1, 2);
  const int tz = coord("pelvis_tz", T::kTranslational, -3, 3);
  const int pelvis =
      segment("pelvis", -1, {0, 0, 0},
              {RotAxis({0, 0, 1}, tilt), RotAxis({1, 0, 0}, list), RotAxis({0, 1, 0}, rot),
               TransAxis({1, 0, 0}, tx), TransAxis({0, 1, 0}, ty), TransAxis({0, 0, 1}, tz)});
  for (int side = 0; side < 2; ++side) {
    const std::string s = side == 0 ? "_r" : "_l";
    const double z = side == 0 ? 1.0 : -1.0;
    const int hf = coord("hip_flexion" + s, T::kRotational, -120 * d, 120 * d);
    const int ha = coord("hip_adduction" + s, T::kRotational, -120 * d, 120 * d);
    const int hr = coord("hip_rotation" + s, T::kRotational, -120 * d, 120 * d);
    const int femur =
        segment("femur" + s, pelvis, {-0.07, -0.066, 0.083 * z},
                {RotAxis({0, 0, 1}, hf), RotAxis({z, 0, 0}, ha), RotAxis({0, z, 0}, hr)});
    const int knee = coord("knee_angle" + s, T::kRotational, -120 * d, 10 * d);
    // Knee translations coupled to the knee angle (a SimmSpline like gait2354's).
    const int tibia = segment(
        "tibia" + s, femur, {0, -0.4, 0},
        {RotAxis({0, 0, 1}, knee),
         TransAxis({1, 0, 0}, knee,
                   CoordinateFunction::SimmSpline({-2.09, -1.22, -0.52, 0.0, 0.17},
                                                  {-0.0032, 0.00179, 0.00411, -0.0052, -0.0041})),
         TransAxis({0, 1, 0}, knee,
                   CoordinateFunction::SimmSpline({-2.09, -1.5, -0.79, 0.0, 0.17},
                                                  {-0.4226, -0.4082, -0.399, -0.3953, -0.396}))});
    m.segments[tibia].joint.parent_offset.translation = {0, 0, 0};
    const int ankle = coord("ankle_angle" + s, T::kRotational, -90 * d, 90 * d);
    const int talus =
        segment("talus" + s, tibia, {0, -0.43, 0}, {RotAxis({-0.1, -0.17, z}, ankle)});
    const int sub = coord("subtalar_angle" + s, T::kRotational, -90 * d, 90 * d);
    const int calcn = segment("calcn" + s, talus, {-0.049, -0.042, 0.008 * z},
                              {RotAxis({0.787, 0.605, -0.12 * z}, sub)});
    const int mtp = coord("mtp_angle" + s, T::kRotational, -90 * d, 90 * d);
    m.coordinates[mtp].locked = true;
    const int toes = segment("toes" + s, calcn, {0.179, -0.002, 0.001 * z},
                             {RotAxis({-0.58, 0, 0.81 * z}, mtp)});
    auto marker = [&](const std::string& name, int seg, Eigen::Vector3d at) {
      Marker k;
      k.name = name;
      k.segment = seg;
      k.location = at;
      m.markers.push_back(k);
    };
    const std::string p = side == 0 ? "R." : "L.";
    marker(p + "ASIS", pelvis, {0.01, 0.0, 0.128 * z});
    marker(p + "Thigh.Upper", femur, {0.0, -0.19, 0.077 * z});
    marker(p + "Thigh.Front", femur, {0.08, -0.30, 0.02 * z});
    marker(p + "Thigh.Rear", femur, {-0.01, -0.32, 0.068 * z});
    marker(p + "Shank.Upper", tibia, {0.0, -0.12, 0.065 * z});
    marker(p + "Shank.Front", tibia, {0.03, -0.2, 0.0});
    marker(p + "Shank.Rear", tibia, {-0.02, -0.25, 0.06 * z});
    marker(p + "Heel", calcn, {-0.02, 0.01, -0.005 * z});
    marker(p + "Midfoot.Sup", calcn, {0.1, 0.06, -0.01 * z});
    marker(p + "Midfoot.Lat", calcn, {0.1, 0.02, 0.05 * z});
    marker(p + "Toe.Lat", toes, {0.01, 0.0, 0.04 * z});
    marker(p + "Toe.Med", toes, {0.02, 0.0, -0.03 * z});
    marker(p + "Toe.Tip", toes, {0.06, 0.0, 0.0});
  }
  const int le = coord("lumbar_extension", T::kRotational, -90 * d, 90 * d);
  const int lb = coord("lumbar_bending", T::kRotational, -90 * d, 90 * d);
  const int lr = coord("lumbar_rotation", T::kRotational, -90 * d, 90 * d);
  const int torso =
      segment("torso", pelvis, {-0.1, 0.08, 0},
              {RotAxis({0, 0, 1}, le), RotAxis({1, 0, 0}, lb), RotAxis({0, 1, 0}, lr)});
  auto marker = [&](const std::string& name, int seg, Eigen::Vector3d at) {
    Marker k;
    k.name = name;
    k.segment = seg;
    k.location = at;
    m.markers.push_back(k);
  };
  marker("V.Sacral", pelvis, {-0.17, 0.02, 0.0});
  marker("Sternum", torso, {0.14, 0.35, 0.0});
  marker("R.Acromium", torso, {0.0, 0.43, 0.17});
  marker("L.Acromium", torso, {0.0, 0.43, -0.17});
  marker("Top.Head", torso, {0.05, 0.72, 0.0});
  m.Validate("legs23");
  return m;
}

// A walking-like smooth coordinate trajectory (radians / metres) for frame f at rate_hz.
inline Eigen::VectorXd GaitLikePose(const Model& m, std::size_t f, double rate_hz) {
  const double t = static_cast<double>(f) / rate_hz;
  const double w = 2.0 * 3.141592653589793 * 0.9;  // stride frequency
  Eigen::VectorXd q = m.DefaultCoordinates();
  auto set = [&](const std::string& name, double v) { q[m.FindCoordinate(name)] = v; };
  set("pelvis_tilt", -0.05 + 0.03 * std::sin(2 * w * t));
  set("pelvis_list", 0.04 * std::sin(w * t));
  set("pelvis_rotation", 0.08 * std::sin(w * t + 0.3));
  set("pelvis_tx", 1.2 * t);
  set("pelvis_ty", 0.93 + 0.02 * std::sin(2 * w * t));
  set("pelvis_tz", 0.01 * std::sin(w * t));
  for (int side = 0; side < 2; ++side) {
    const std::string s = side == 0 ? "_r" : "_l";
    const double ph = side == 0 ? 0.0 : 3.141592653589793;
    set("hip_flexion" + s, 0.2 + 0.45 * std::sin(w * t + ph));
    set("hip_adduction" + s, 0.05 * std::sin(w * t + ph + 0.5));
    set("hip_rotation" + s, 0.08 * std::sin(w * t + ph + 1.0));
    set("knee_angle" + s, -0.6 - 0.5 * std::sin(w * t + ph + 1.2));
    set("ankle_angle" + s, 0.1 * std::sin(w * t + ph + 0.4));
    set("subtalar_angle" + s, 0.05 * std::sin(w * t + ph + 0.8));
  }
  set("lumbar_extension", -0.1 + 0.03 * std::sin(2 * w * t));
  set("lumbar_bending", 0.03 * std::sin(w * t));
  set("lumbar_rotation", 0.05 * std::sin(w * t + 0.2));
  return q;
}

// Marker data by forward kinematics of poses[f] (all model markers, in model order), with
// Gaussian noise of standard deviation noise_m on every coordinate.
inline MarkerTrajectories SyntheticMarkers(const Model& m,
                                           const std::vector<Eigen::VectorXd>& poses,
                                           double rate_hz, double noise_m = 0.0,
                                           unsigned seed = 1) {
  std::vector<std::string> names;
  for (const Marker& k : m.markers) names.push_back(k.name);
  MarkerTrajectories data(poses.size(), names, TimeBase::Constant(rate_hz));
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  for (std::size_t f = 0; f < poses.size(); ++f) {
    const Eigen::Matrix3Xd x = ComputeMarkerPositions(m, poses[f].data());
    for (std::size_t i = 0; i < names.size(); ++i) {
      Eigen::Vector3d p = x.col(static_cast<Eigen::Index>(i));
      if (noise_m > 0.0) p += Eigen::Vector3d(noise(rng), noise(rng), noise(rng)) * noise_m;
      data.SetSample(f, i, p);
    }
  }
  return data;
}

}  // namespace kt::skeleton::testing
