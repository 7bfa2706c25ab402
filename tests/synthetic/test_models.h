// A small tagged leg model for synthetic-scene tests (pelvis free joint, right hip and knee,
// built-in model coordinate names).
#pragma once

#include "kinetrace/skeleton/model.h"

namespace kt::synthetic::testing {

inline  // A hand-built chain with the built-in model's naming: pelvis free joint + right leg.
    skeleton::Model
    SmallLeg() {
  using skeleton::Coordinate;
  using skeleton::JointAxis;
  skeleton::Model m;
  const char* names[] = {"pelvis_tilt", "pelvis_list", "pelvis_rotation", "pelvis_tx",
                         "pelvis_ty",   "pelvis_tz",   "hip_flexion_r",   "knee_angle_r"};
  for (int i = 0; i < 8; ++i) {
    Coordinate c;
    c.name = names[i];
    c.type = (i >= 3 && i <= 5) ? Coordinate::Type::kTranslational : Coordinate::Type::kRotational;
    m.coordinates.push_back(c);
  }
  m.coordinates[7].range_min = -2.1;
  m.coordinates[7].range_max = 0.17;
  skeleton::Segment pelvis;
  pelvis.name = "pelvis";
  pelvis.joint.axes = {{JointAxis::Kind::kRotation, Eigen::Vector3d::UnitZ(), 0, {}},
                       {JointAxis::Kind::kRotation, Eigen::Vector3d::UnitX(), 1, {}},
                       {JointAxis::Kind::kRotation, Eigen::Vector3d::UnitY(), 2, {}},
                       {JointAxis::Kind::kTranslation, Eigen::Vector3d::UnitX(), 3, {}},
                       {JointAxis::Kind::kTranslation, Eigen::Vector3d::UnitY(), 4, {}},
                       {JointAxis::Kind::kTranslation, Eigen::Vector3d::UnitZ(), 5, {}}};
  skeleton::Segment femur;
  femur.name = "femur_r";
  femur.parent = 0;
  femur.joint.parent_offset.translation = {0, -0.05, 0.08};
  femur.joint.axes = {{JointAxis::Kind::kRotation, Eigen::Vector3d::UnitZ(), 6, {}}};
  skeleton::Segment tibia;
  tibia.name = "tibia_r";
  tibia.parent = 1;
  tibia.joint.parent_offset.translation = {0, -0.42, 0};
  tibia.joint.axes = {{JointAxis::Kind::kRotation, Eigen::Vector3d::UnitZ(), 7, {}}};
  m.segments = {pelvis, femur, tibia};
  m.markers = {
      {"asis", 0, {0.05, 0, 0.1}}, {"knee", 1, {0, -0.42, 0.05}}, {"ankle", 2, {0, -0.43, 0.04}}};
  m.Validate();
  return m;
}

// SmallLeg with tags on every segment (front, both sides), 6 cm.
inline skeleton::Model TaggedLeg() {
  skeleton::Model m = SmallLeg();
  m.markers.clear();
  int id = 0;
  const double size = 0.06;
  for (int s = 0; s < 3; ++s) {
    const double y = s == 0 ? 0.0 : -0.2;
    const double radius = s == 0 ? 0.13 : 0.06;
    for (int k = 0; k < 3; ++k) {
      // Tag z axis into the body: normal directions +X (front), +Z (right), −Z (left).
      const Eigen::Vector3d out = k == 0   ? Eigen::Vector3d(1, 0, 0)
                                  : k == 1 ? Eigen::Vector3d(0, 0, 1)
                                           : Eigen::Vector3d(0, 0, -1);
      skeleton::TagAttachment t;
      t.id = id++;
      t.segment = s;
      t.size_m = size;
      const Eigen::Vector3d z = -out;
      const Eigen::Vector3d yv = -Eigen::Vector3d::UnitY();  // tag "down" = segment down
      const Eigen::Vector3d x = yv.cross(z);
      t.pose.rotation.col(0) = x;
      t.pose.rotation.col(1) = yv;
      t.pose.rotation.col(2) = z;
      t.pose.translation = Eigen::Vector3d(0, y, 0) + radius * out;
      m.tags.push_back(t);
    }
  }
  m.AddTagLandmarkMarkers();
  m.Validate();
  return m;
}

}  // namespace kt::synthetic::testing
