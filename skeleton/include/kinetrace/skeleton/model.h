// The kinetrace body model: a tree of rigid segments connected by joints whose generalized
// coordinates drive rotation and translation axes, with markers fixed in segments.
//
// Conventions (SI inside): lengths in metres, angles in radians. A segment's frame is placed in
// the world ("ground") by the chain
//   X_world_child = X_world_parent · parent_offset · X_joint(q) · child_offset⁻¹,
// where parent_offset is the joint frame expressed in the parent segment, child_offset the joint
// frame expressed in the child segment, and X_joint(q) = [R(q), p(q)] with
//   R(q) = Rot(a₁, f₁(q)) · Rot(a₂, f₂(q)) · …   (rotation axes in order, body-fixed, successive)
//   p(q) = Σ f_k(q) · a_k                        (translation axes, in the parent's joint frame)
// exactly OpenSim's CustomJoint / SpatialTransform semantics (../shared/docs/formats.md). Every
// other joint type (pin, universal, ball, free, weld) is represented by its equivalent axes.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "kinetrace/skeleton/coordinate_function.h"

namespace kt::skeleton {

// A rigid transform x ↦ rotation·x + translation (double precision, metres).
struct RigidTransform {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Eigen::Vector3d operator*(const Eigen::Vector3d& x) const { return rotation * x + translation; }
  RigidTransform operator*(const RigidTransform& o) const {
    return {rotation * o.rotation, rotation * o.translation + translation};
  }
  RigidTransform Inverse() const {
    return {rotation.transpose(), -(rotation.transpose() * translation)};
  }
};

// OpenSim's frame orientation: body-fixed X-Y-Z rotation angles (radians),
// R = Rx(θx)·Ry(θy)·Rz(θz).
Eigen::Matrix3d RotationFromBodyFixedXyz(const Eigen::Vector3d& angles);
// The body-fixed X-Y-Z angles of a rotation (θy in [−π/2, π/2]).
Eigen::Vector3d BodyFixedXyzFromRotation(const Eigen::Matrix3d& rotation);

struct Coordinate {
  enum class Type { kRotational, kTranslational, kCoupled };
  std::string name;
  // kRotational (radians, reported in degrees in MOT files), kTranslational (metres). kCoupled:
  // dimensionless (OpenSim's "coupled" motion type); written unconverted.
  Type type = Type::kRotational;
  double default_value = 0.0;
  double range_min = -1e300;  // radians or metres
  double range_max = 1e300;
  bool clamped = false;  // the range is a hard bound in inverse kinematics
  bool locked = false;   // fixed at default_value in inverse kinematics
};

struct JointAxis {
  enum class Kind { kRotation, kTranslation };
  Kind kind = Kind::kRotation;
  // Unit vector in the joint frame. For rotations: the axis after the preceding rotations of the
  // same joint (body-fixed, successive); for translations: in the parent's joint frame.
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  // Index into Model::coordinates of the driving coordinate, or −1 for an axis that depends on
  // no coordinate (its function must then be constant).
  int coordinate = -1;
  CoordinateFunction function;  // angle (rad) or displacement (m) as a function of q
};

struct Joint {
  std::string name;
  // The source joint type for reports ("CustomJoint", "PinJoint", "WeldJoint", "BallJoint",
  // "UniversalJoint", "FreeJoint", or "custom" for native models).
  std::string type = "custom";
  RigidTransform parent_offset;  // joint frame in the parent segment's frame
  RigidTransform child_offset;   // joint frame in the child segment's frame
  // All rotation axes of the joint in application order, and the translation axes; the order of
  // rotations among themselves matters, translations are summed.
  std::vector<JointAxis> axes;
};

struct Segment {
  std::string name;
  int parent = -1;  // index of the parent segment in Model::segments; −1 = ground
  Joint joint;      // connects the parent (or ground) to this segment
  double mass_kg = 0.0;
};

struct Marker {
  std::string name;
  int segment = -1;  // index into Model::segments; −1 = fixed in ground
  Eigen::Vector3d location = Eigen::Vector3d::Zero();  // in the segment frame (m)
  double weight = 1.0;  // IK weight w_i (multiplies the squared distance)
  bool fixed = false;   // OpenSim's <fixed> flag (marker placement only; kept for round trips)
};

// A square fiducial (AprilTag tag36h11 by default) rigidly attached to a segment. Tag frame:
// origin at the tag centre, x to the tag's right and y to the tag's bottom as the tag image is
// seen from the front, z = x × y pointing into the surface (away from a viewer facing the tag).
// Its landmarks, in this order, are the centre and the corners 0 = (−h, −h), 1 = (h, −h),
// 2 = (h, h), 3 = (−h, h) with h = size_m/2 (top-left, top-right, bottom-right, bottom-left
// seen from the front: OpenCV's ArUco corner order), named `<segment>_<id>_c`, `_0` … `_3`.
struct TagAttachment {
  int id = 0;
  std::string family = "tag36h11";
  int segment = -1;
  RigidTransform pose;  // tag frame in the segment frame
  double size_m = 0.0;  // edge length of the black square (the decoded region's outer border)
};

struct Model {
  std::string name;
  // Segments in topological order: a segment's parent always comes before it.
  std::vector<Segment> segments;
  std::vector<Coordinate> coordinates;
  std::vector<Marker> markers;
  std::vector<TagAttachment> tags;
  // Gravity and other dynamics data are not modelled.

  // Index lookups; −1 when absent. "ground" is not a segment (FindSegment("ground") == −1).
  int FindSegment(const std::string& name) const;
  int FindCoordinate(const std::string& name) const;
  int FindMarker(const std::string& name) const;

  // Checks the model's invariants and throws kt::Error (kBadInput, naming `source` as the file)
  // on the first violation: unique non-empty names, parents before children, coordinate and
  // segment indices in range, unit axes, rotation matrices orthonormal, axes without a coordinate
  // constant, defaults inside clamped ranges, finite numbers, tags with positive size.
  void Validate(const std::string& source = {}) const;

  // Appends the 5 landmark markers (centre + 4 corners, names as described at TagAttachment) of
  // every tag to `markers`, skipping names already present. Returns the number added.
  int AddTagLandmarkMarkers(double weight = 1.0);

  // The default coordinate vector (Coordinate::default_value for each coordinate).
  Eigen::VectorXd DefaultCoordinates() const;
};

// The landmark names and tag-frame positions of a tag (centre, corners 0…3).
std::vector<std::string> TagLandmarkNames(const std::string& segment_name, int tag_id);
std::vector<Eigen::Vector3d> TagLandmarkOffsets(double size_m);

}  // namespace kt::skeleton
