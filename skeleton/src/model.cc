#include "kinetrace/skeleton/model.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <set>
#include <string>

#include "kinetrace/core/error.h"

namespace kt::skeleton {
namespace {

bool Finite(const Eigen::MatrixXd& m) { return m.allFinite(); }

bool Orthonormal(const Eigen::Matrix3d& r) {
  return r.allFinite() &&
         (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-6 &&
         r.determinant() > 0.0;
}

template <typename Items>
int FindByName(const Items& items, const std::string& name) {
  for (std::size_t i = 0; i < items.size(); ++i) {
    if (items[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

}  // namespace

Eigen::Matrix3d RotationFromBodyFixedXyz(const Eigen::Vector3d& a) {
  return (Eigen::AngleAxisd(a.x(), Eigen::Vector3d::UnitX()) *
          Eigen::AngleAxisd(a.y(), Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(a.z(), Eigen::Vector3d::UnitZ()))
      .toRotationMatrix();
}

Eigen::Vector3d BodyFixedXyzFromRotation(const Eigen::Matrix3d& r) {
  // R = Rx(a)·Ry(b)·Rz(c): r02 = sin b, r12 = −sin a cos b, r22 = cos a cos b,
  // r01 = −cos b sin c, r00 = cos b cos c.
  const double sb = std::clamp(r(0, 2), -1.0, 1.0);
  const double b = std::asin(sb);
  if (std::abs(sb) < 1.0 - 1e-12) {
    return {std::atan2(-r(1, 2), r(2, 2)), b, std::atan2(-r(0, 1), r(0, 0))};
  }
  // Gimbal lock: only a ± c is determined; take c = 0.
  return {std::atan2(r(2, 1), r(1, 1)), b, 0.0};
}

int Model::FindSegment(const std::string& n) const { return FindByName(segments, n); }
int Model::FindCoordinate(const std::string& n) const { return FindByName(coordinates, n); }
int Model::FindMarker(const std::string& n) const { return FindByName(markers, n); }

Eigen::VectorXd Model::DefaultCoordinates() const {
  Eigen::VectorXd q(coordinates.size());
  for (std::size_t i = 0; i < coordinates.size(); ++i) q[i] = coordinates[i].default_value;
  return q;
}

void Model::Validate(const std::string& source) const {
  auto fail = [&](const std::string& msg) { throw Error::BadInput(source, "model: " + msg); };
  const int ns = static_cast<int>(segments.size());
  const int nc = static_cast<int>(coordinates.size());
  std::set<std::string> names;
  for (int s = 0; s < ns; ++s) {
    const Segment& seg = segments[s];
    if (seg.name.empty()) fail("segment " + std::to_string(s) + " has no name");
    if (seg.name == "ground") fail("a segment may not be called 'ground'");
    if (!names.insert(seg.name).second) fail("duplicate segment name '" + seg.name + "'");
    if (seg.parent < -1 || seg.parent >= s) {
      fail("segment '" + seg.name + "': parent must be ground or an earlier segment");
    }
    const Joint& j = seg.joint;
    for (const RigidTransform* t : {&j.parent_offset, &j.child_offset}) {
      if (!Orthonormal(t->rotation) || !Finite(t->translation)) {
        fail("joint '" + j.name + "' of segment '" + seg.name +
             "': offset frame is not a finite rigid transform");
      }
    }
    for (const JointAxis& a : j.axes) {
      if (!a.axis.allFinite() || std::abs(a.axis.norm() - 1.0) > 1e-9) {
        fail("joint '" + j.name + "': axis is not a unit vector");
      }
      if (a.coordinate < -1 || a.coordinate >= nc) {
        fail("joint '" + j.name + "': coordinate index out of range");
      }
      if (a.coordinate == -1 && !a.function.IsConstant()) {
        fail("joint '" + j.name + "': an axis without a coordinate must have a constant function");
      }
    }
  }
  names.clear();
  for (const Coordinate& c : coordinates) {
    if (c.name.empty()) fail("a coordinate has no name");
    if (!names.insert(c.name).second) fail("duplicate coordinate name '" + c.name + "'");
    if (!std::isfinite(c.default_value) || std::isnan(c.range_min) || std::isnan(c.range_max) ||
        c.range_min > c.range_max) {
      fail("coordinate '" + c.name + "': invalid default or range");
    }
    if (c.clamped && (c.default_value < c.range_min || c.default_value > c.range_max)) {
      fail("coordinate '" + c.name + "': default value outside its clamped range");
    }
  }
  names.clear();
  for (const Marker& m : markers) {
    if (m.name.empty()) fail("a marker has no name");
    if (!names.insert(m.name).second) fail("duplicate marker name '" + m.name + "'");
    if (m.segment < -1 || m.segment >= ns) fail("marker '" + m.name + "': segment out of range");
    if (!m.location.allFinite()) fail("marker '" + m.name + "': location not finite");
    if (!(m.weight >= 0.0) || !std::isfinite(m.weight)) {
      fail("marker '" + m.name + "': weight must be finite and ≥ 0");
    }
  }
  std::set<int> ids;
  for (const TagAttachment& t : tags) {
    if (t.segment < 0 || t.segment >= ns) {
      fail("tag " + std::to_string(t.id) + ": segment out of range");
    }
    if (!(t.size_m > 0.0) || !std::isfinite(t.size_m)) {
      fail("tag " + std::to_string(t.id) + ": size must be positive");
    }
    if (!Orthonormal(t.pose.rotation) || !Finite(t.pose.translation)) {
      fail("tag " + std::to_string(t.id) + ": pose is not a rigid transform");
    }
    if (!ids.insert(t.id).second) fail("tag id " + std::to_string(t.id) + " used twice");
  }
}

std::vector<std::string> TagLandmarkNames(const std::string& segment_name, int tag_id) {
  const std::string base = segment_name + "_" + std::to_string(tag_id) + "_";
  return {base + "c", base + "0", base + "1", base + "2", base + "3"};
}

std::vector<Eigen::Vector3d> TagLandmarkOffsets(double size_m) {
  const double h = 0.5 * size_m;
  return {Eigen::Vector3d::Zero(), {-h, -h, 0.0}, {h, -h, 0.0}, {h, h, 0.0}, {-h, h, 0.0}};
}

int Model::AddTagLandmarkMarkers(double weight) {
  int added = 0;
  for (const TagAttachment& t : tags) {
    const auto names = TagLandmarkNames(segments.at(t.segment).name, t.id);
    const auto offsets = TagLandmarkOffsets(t.size_m);
    for (std::size_t k = 0; k < names.size(); ++k) {
      if (FindMarker(names[k]) >= 0) continue;
      Marker m;
      m.name = names[k];
      m.segment = t.segment;
      m.location = t.pose * offsets[k];
      m.weight = weight;
      markers.push_back(m);
      ++added;
    }
  }
  return added;
}

}  // namespace kt::skeleton
