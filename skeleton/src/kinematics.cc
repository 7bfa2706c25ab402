#include "kinetrace/skeleton/kinematics.h"

#include <Eigen/Geometry>
#include <algorithm>

namespace kt::skeleton {

Kinematics::Kinematics(const Model& model) : model_(model) {
  const std::size_t ns = model.segments.size();
  segment_axes_.resize(ns);
  axis_begin_.resize(ns);
  for (std::size_t s = 0; s < ns; ++s) {
    const Segment& seg = model.segments[s];
    if (seg.parent >= 0) segment_axes_[s] = segment_axes_[seg.parent];
    axis_begin_[s] = static_cast<int>(axes_.size());
    for (const JointAxis& a : seg.joint.axes) {
      if (a.coordinate < 0) continue;  // constant axes move nothing
      segment_axes_[s].push_back(static_cast<int>(axes_.size()));
      axes_.push_back({a.coordinate, a.kind == JointAxis::Kind::kRotation, Eigen::Vector3d::Zero(),
                       Eigen::Vector3d::Zero(), 0.0});
    }
  }
}

void Kinematics::UpdateAxes(const Eigen::VectorXd& q) {
  const std::size_t ns = model_.segments.size();
  poses_.resize(ns);
  for (std::size_t s = 0; s < ns; ++s) {
    const Segment& seg = model_.segments[s];
    const Joint& joint = seg.joint;
    Pose<double> parent;
    if (seg.parent >= 0) parent = poses_[seg.parent];
    // World frame of the parent's joint frame (parent_offset).
    const Eigen::Matrix3d r_po = parent.rotation * joint.parent_offset.rotation;
    const Eigen::Vector3d t_po =
        parent.rotation * joint.parent_offset.translation + parent.translation;
    // Joint translation first (all translation axes are in the parent-offset frame).
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    int k = axis_begin_[s];
    for (const JointAxis& a : joint.axes) {
      if (a.kind != JointAxis::Kind::kTranslation) continue;
      double value = 0.0, d = 0.0;
      a.function.Evaluate(a.coordinate >= 0 ? q[a.coordinate] : 0.0, &value, &d);
      p += value * a.axis;
    }
    const Eigen::Vector3d origin = t_po + r_po * p;  // world origin of the moving joint frame
    Eigen::Matrix3d r = r_po;                        // accumulates R_po·R1·R2…
    for (const JointAxis& a : joint.axes) {
      double value = 0.0, d = 0.0;
      a.function.Evaluate(a.coordinate >= 0 ? q[a.coordinate] : 0.0, &value, &d);
      if (a.coordinate >= 0) {
        AxisState& st = axes_[k++];
        st.derivative = d;
        if (a.kind == JointAxis::Kind::kRotation) {
          st.axis = r * a.axis;
          st.origin = origin;
        } else {
          st.axis = r_po * a.axis;
        }
      }
      if (a.kind == JointAxis::Kind::kRotation) r = r * AxisAngleRotation(a.axis, value);
    }
    const RigidTransform child_inv = joint.child_offset.Inverse();
    poses_[s].rotation = r * child_inv.rotation;
    poses_[s].translation = r * child_inv.translation + origin;
  }
}

void Kinematics::Evaluate(const Eigen::VectorXd& q, const std::vector<int>& markers,
                          Eigen::Matrix3Xd* positions, Eigen::MatrixXd* jacobian) {
  UpdateAxes(q);
  const int n = static_cast<int>(markers.size());
  positions->resize(3, n);
  if (jacobian != nullptr) jacobian->setZero(3 * n, num_coordinates());
  for (int i = 0; i < n; ++i) {
    const Marker& m = model_.markers[markers[i]];
    if (m.segment < 0) {
      positions->col(i) = m.location;
      continue;
    }
    const Eigen::Vector3d x = poses_[m.segment].Apply(m.location);
    positions->col(i) = x;
    if (jacobian == nullptr) continue;
    for (int ai : segment_axes_[m.segment]) {
      const AxisState& st = axes_[ai];
      const Eigen::Vector3d dx =
          st.rotation ? Eigen::Vector3d(st.axis.cross(x - st.origin)) : st.axis;
      jacobian->block<3, 1>(3 * i, st.coordinate) += st.derivative * dx;
    }
  }
}

std::vector<Pose<double>> Kinematics::SegmentPoses(const Eigen::VectorXd& q) const {
  std::vector<Pose<double>> poses;
  ComputeSegmentPoses(model_, q.data(), &poses);
  return poses;
}

}  // namespace kt::skeleton
