// Forward kinematics of a Model: segment poses and marker positions in the world for any q.
//
// The templated functions work for double and for ceres::Jet (automatic differentiation); the
// Kinematics class precomputes the tree once and gives marker positions with their analytic
// Jacobian ∂x/∂q, which inverse kinematics uses.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <vector>

#include "kinetrace/skeleton/model.h"

namespace kt::skeleton {

template <typename T>
struct Pose {
  Eigen::Matrix<T, 3, 3> rotation = Eigen::Matrix<T, 3, 3>::Identity();
  Eigen::Matrix<T, 3, 1> translation = Eigen::Matrix<T, 3, 1>::Zero();

  Eigen::Matrix<T, 3, 1> Apply(const Eigen::Matrix<T, 3, 1>& x) const {
    return rotation * x + translation;
  }
};

// Rotation by `angle` (radians) about the unit `axis` (Rodrigues' formula).
template <typename T>
Eigen::Matrix<T, 3, 3> AxisAngleRotation(const Eigen::Vector3d& axis, const T& angle) {
  using std::cos;
  using std::sin;
  const T c = cos(angle), s = sin(angle), v = T(1.0) - c;
  const T x(axis.x()), y(axis.y()), z(axis.z());
  Eigen::Matrix<T, 3, 3> r;
  r << c + x * x * v, x * y * v - z * s, x * z * v + y * s,  //
      y * x * v + z * s, c + y * y * v, y * z * v - x * s,   //
      z * x * v - y * s, z * y * v + x * s, c + z * z * v;
  return r;
}

// The joint transform X_joint(q) of `joint` (see model.h), q = the model's full coordinate vector.
template <typename T>
Pose<T> JointTransform(const Joint& joint, const T* q) {
  Pose<T> x;
  for (const JointAxis& a : joint.axes) {
    const T value = a.coordinate >= 0 ? a.function(q[a.coordinate]) : a.function(T(0.0));
    if (a.kind == JointAxis::Kind::kRotation) {
      x.rotation = x.rotation * AxisAngleRotation(a.axis, value);
    } else {
      x.translation += a.axis.cast<T>() * value;
    }
  }
  return x;
}

// World poses of all segments (poses->size() becomes model.segments.size()).
template <typename T>
void ComputeSegmentPoses(const Model& model, const T* q, std::vector<Pose<T>>* poses) {
  poses->resize(model.segments.size());
  for (std::size_t s = 0; s < model.segments.size(); ++s) {
    const Segment& seg = model.segments[s];
    Pose<T> parent;
    if (seg.parent >= 0) parent = (*poses)[seg.parent];
    const Pose<T> joint = JointTransform(seg.joint, q);
    const RigidTransform& po = seg.joint.parent_offset;
    const RigidTransform child_inv = seg.joint.child_offset.Inverse();
    // parent · parent_offset
    Pose<T> a;
    a.rotation = parent.rotation * po.rotation.cast<T>();
    a.translation = parent.rotation * po.translation.cast<T>() + parent.translation;
    // · X_joint(q)
    Pose<T> b;
    b.rotation = a.rotation * joint.rotation;
    b.translation = a.rotation * joint.translation + a.translation;
    // · child_offset⁻¹
    Pose<T>& out = (*poses)[s];
    out.rotation = b.rotation * child_inv.rotation.cast<T>();
    out.translation = b.rotation * child_inv.translation.cast<T>() + b.translation;
  }
}

// World positions of all markers (3 × markers) at q.
template <typename T>
Eigen::Matrix<T, 3, Eigen::Dynamic> ComputeMarkerPositions(const Model& model, const T* q) {
  std::vector<Pose<T>> poses;
  ComputeSegmentPoses(model, q, &poses);
  Eigen::Matrix<T, 3, Eigen::Dynamic> out(3, model.markers.size());
  for (std::size_t i = 0; i < model.markers.size(); ++i) {
    const Marker& m = model.markers[i];
    const Eigen::Matrix<T, 3, 1> local = m.location.cast<T>();
    out.col(i) = m.segment >= 0 ? poses[m.segment].Apply(local) : local;
  }
  return out;
}

// Precomputed forward kinematics with analytic Jacobians. Thread-compatible: one instance per
// thread (Evaluate uses internal scratch); construction is cheap relative to a trial.
class Kinematics {
 public:
  // Keeps a reference to `model`, which must outlive this object.
  explicit Kinematics(const Model& model);

  const Model& model() const { return model_; }
  int num_coordinates() const { return static_cast<int>(model_.coordinates.size()); }

  // Positions (3 × markers.size()) of the markers with the given indices at q (full coordinate
  // vector), and if `jacobian` is not null their Jacobian (3·markers.size() × num_coordinates(),
  // rows x,y,z of marker 0, then marker 1, …): ∂x/∂q_j including every axis driven by q_j
  // (coupled functions such as knee translations of the knee angle).
  void Evaluate(const Eigen::VectorXd& q, const std::vector<int>& markers,
                Eigen::Matrix3Xd* positions, Eigen::MatrixXd* jacobian);

  // World poses of all segments at q.
  std::vector<Pose<double>> SegmentPoses(const Eigen::VectorXd& q) const;

 private:
  struct AxisState {
    int coordinate;          // driving coordinate (−1: none)
    bool rotation;           // rotation or translation axis
    Eigen::Vector3d axis;    // world direction at the current q
    Eigen::Vector3d origin;  // world point on a rotation axis at the current q
    double derivative;       // df/dq at the current q
  };
  void UpdateAxes(const Eigen::VectorXd& q);

  const Model& model_;
  std::vector<std::vector<int>> segment_axes_;  // axis-state indices of each segment's chain
  std::vector<int> axis_begin_;                 // first axis state of each segment's own joint
  std::vector<AxisState> axes_;
  std::vector<Pose<double>> poses_;
};

}  // namespace kt::skeleton
