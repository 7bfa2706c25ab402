#include "kinetrace/synthetic/bodies.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

namespace kt::synthetic {
namespace {

constexpr double kMinAxisOffset = 0.02;  // m: shorter child offsets / centroids do not count
constexpr double kWidthFraction = 0.9;
constexpr double kBorderHalf = 0.625;  // half the tag quad with its white border, × size_m
// A limb's axis nearer than this (sine of its angle from the tag normal) leaves the tag flat.
constexpr double kMinAxisInPlane = 0.5;
constexpr double kMinLength = 0.02;
constexpr double kMinThickness = 0.01;

// The eight corners of [lo, hi].
std::array<Eigen::Vector3d, 8> Corners(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  std::array<Eigen::Vector3d, 8> c;
  for (int k = 0; k < 8; ++k) {
    c[k] = Eigen::Vector3d((k & 1) ? hi.x() : lo.x(), (k & 2) ? hi.y() : lo.y(),
                           (k & 4) ? hi.z() : lo.z());
  }
  return c;
}

using Tags = std::vector<const skeleton::TagAttachment*>;

// The clearance each tag's plane needs behind it (metres): kTagClearance plus how far its bent
// surface reaches behind the plane. Indexed like Model::tags.
struct Clearance {
  const skeleton::TagAttachment* first = nullptr;
  std::vector<double> behind;

  double of(const skeleton::TagAttachment* t) const {
    return kTagClearance + (behind.empty() ? 0.0 : behind[static_cast<std::size_t>(t - first)]);
  }
};

// The tags of the model attached to segment `s`.
Tags SegmentTags(const skeleton::Model& model, int s) {
  Tags tags;
  for (const auto& t : model.tags) {
    if (t.segment == s) tags.push_back(&t);
  }
  return tags;
}

// The long axis of segment `s` (not normalised), a point `origin` of it and its `length` (the
// longest child offset; 0 when the axis comes from the tags).
void LongAxis(const skeleton::Model& model, int s, const Tags& tags, Eigen::Vector3d* axis_out,
              Eigen::Vector3d* origin_out, double* length_out) {
  const int ns = static_cast<int>(model.segments.size());
  Eigen::Vector3d axis = Eigen::Vector3d::Zero();
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();  // a point of the axis
  double length = 0.0;
  for (int c = 0; c < ns; ++c) {
    if (model.segments[c].parent != s) continue;
    const Eigen::Vector3d& off = model.segments[c].joint.parent_offset.translation;
    if (off.norm() > length) {
      length = off.norm();
      axis = off;
    }
  }
  if (length < kMinAxisOffset) {
    length = 0.0;
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (const auto* t : tags) centroid += t->pose.translation;
    centroid /= static_cast<double>(tags.size());
    // The segment frame axis best aligned with the centroid (its sign), else +y.
    axis = Eigen::Vector3d::UnitY();
    if (centroid.norm() >= kMinAxisOffset) {
      Eigen::Index k = 0;
      centroid.cwiseAbs().maxCoeff(&k);
      axis = Eigen::Vector3d::Unit(k) * (centroid[k] >= 0.0 ? 1.0 : -1.0);
    }
    // The axis passes through the body's estimated core: the mean of the tag centres pushed
    // into the body (along their z axes) by 0.9 × their smallest distance from the centroid.
    double rho = std::numeric_limits<double>::infinity();
    for (const auto* t : tags) rho = std::min(rho, (t->pose.translation - centroid).norm());
    Eigen::Vector3d core = Eigen::Vector3d::Zero();
    for (const auto* t : tags) {
      core += t->pose.translation + kWidthFraction * rho * t->pose.rotation.col(2);
    }
    core /= static_cast<double>(tags.size());
    origin = core - core.dot(axis) * axis;  // axial coordinates still count from the origin
  }
  *axis_out = axis;
  *origin_out = origin;
  *length_out = length;
}

// The box frame: cross axes e1, e2 (columns 0, 1) perpendicular to the unit long axis `a`
// (column 2).
Eigen::Matrix3d BoxFrame(const Eigen::Vector3d& a) {
  Eigen::Vector3d e1 = Eigen::Vector3d::UnitZ();
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d u = Eigen::Vector3d::Unit(k);
    if (std::abs(u.dot(a)) < 0.8) {
      e1 = (u - u.dot(a) * a).normalized();
      break;
    }
  }
  const Eigen::Vector3d e2 = a.cross(e1);
  Eigen::Matrix3d R;
  R.col(0) = e1;
  R.col(1) = e2;
  R.col(2) = a;
  return R;
}

// Half-widths per face (+e1, −e1, +e2, −e2) inside the tags, and the axial span [l0, l1]
// covering the axis and the tags.
void FaceBounds(const Tags& tags, const Eigen::Matrix3d& R, const Eigen::Vector3d& origin,
                double length, double (&face)[4], double* l0_out, double* l1_out) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  double l0 = 0.0, l1 = length;
  for (const auto* t : tags) {
    const Eigen::Vector3d p = R.transpose() * (t->pose.translation - origin);
    const double h = kBorderHalf * t->size_m;
    l0 = std::min(l0, p.z() - h);
    l1 = std::max(l1, p.z() + h);
    if (std::abs(p.x()) >= std::abs(p.y())) {
      double& f = face[p.x() >= 0.0 ? 0 : 1];
      f = std::min(f, kWidthFraction * std::abs(p.x()));
    } else {
      double& f = face[p.y() >= 0.0 ? 2 : 3];
      f = std::min(f, kWidthFraction * std::abs(p.y()));
    }
  }
  for (int axis_k = 0; axis_k < 2; ++axis_k) {
    double& fp = face[2 * axis_k];
    double& fm = face[2 * axis_k + 1];
    if (fp == kInf) fp = fm;
    if (fm == kInf) fm = fp;
  }
  const double any = std::min(std::min(face[0], face[1]), std::min(face[2], face[3]));
  for (double& f : face) {
    if (f == kInf) f = any;
  }
  *l0_out = l0;
  *l1_out = l1;
}

// K of a tag normal `n`: Σ over both cross axes of |n·e|·(the face bound n points away from).
double CrossK(const Eigen::Vector3d& n, const Eigen::Vector3d& e1, const Eigen::Vector3d& e2,
              const double (&face)[4]) {
  const double n1 = n.dot(e1), n2 = n.dot(e2);
  return (n1 < 0.0 ? face[0] * -n1 : face[1] * n1) + (n2 < 0.0 ? face[2] * -n2 : face[3] * n2);
}

// Clearance behind every tag plane (n = tag z, into the body): n·(v − c) ≥ δ. For the axis
// point l·a the worst corner of the cross-section gives n·(l·a − c) − K (CrossK). Trims the
// axial span [l0, l1] so that half the cross-section fits (n·(l·a − c) ≥ δ + K/2).
void TrimAxis(const Tags& tags, const Clearance& clearance, const Eigen::Matrix3d& R,
              const Eigen::Vector3d& origin, const double (&face)[4], double* l0, double* l1) {
  const Eigen::Vector3d e1 = R.col(0), e2 = R.col(1), a = R.col(2);
  for (const auto* t : tags) {
    const Eigen::Vector3d n = t->pose.rotation.col(2);
    const double K = CrossK(n, e1, e2, face);
    const double na = n.dot(a);
    const double base = n.dot(origin - t->pose.translation);
    const double need = clearance.of(t) + 0.5 * K;
    if (na > 1e-12) {
      *l0 = std::max(*l0, (need - base) / na);
    } else if (na < -1e-12) {
      *l1 = std::min(*l1, (need - base) / na);
    } else if (base < need) {
      *l1 = *l0;  // infeasible: no box
    }
  }
}

// Shrinks, tag by tag, only the face bounds that tag's plane cuts (those its normal points
// away from); bounds only shrink, so tags already satisfied stay satisfied.
void ShrinkFaces(const Tags& tags, const Clearance& clearance, const Eigen::Matrix3d& R,
                 const Eigen::Vector3d& origin, double l0, double l1, double (&face)[4]) {
  const Eigen::Vector3d e1 = R.col(0), e2 = R.col(1), a = R.col(2);
  for (const auto* t : tags) {
    const Eigen::Vector3d n = t->pose.rotation.col(2);
    const double K = CrossK(n, e1, e2, face);
    if (!(K > 0.0)) continue;
    const double na = n.dot(a);
    const double axial = n.dot(origin - t->pose.translation) + std::min(l0 * na, l1 * na);
    const double need = clearance.of(t);
    if (axial - need >= K) continue;
    const double f = std::max(0.0, (axial - need) / K);
    const double n1 = n.dot(e1), n2 = n.dot(e2);
    face[n1 < 0.0 ? 0 : 1] *= n1 != 0.0 ? f : 1.0;
    face[n2 < 0.0 ? 2 : 3] *= n2 != 0.0 ? f : 1.0;
  }
}

// Whether every corner of `box` keeps the clearance behind every tag plane (guards the
// construction).
bool CornersClear(const SegmentBox& box, const Tags& tags, const Clearance& clearance) {
  const Eigen::Matrix3d& R = box.frame.rotation;
  const Eigen::Vector3d& origin = box.frame.translation;
  bool clear = true;
  for (const Eigen::Vector3d& v : Corners(box.lo, box.hi)) {
    const Eigen::Vector3d x = R * v + origin;
    for (const auto* t : tags) {
      clear &= t->pose.rotation.col(2).dot(x - t->pose.translation) >= clearance.of(t) - 1e-9;
    }
  }
  return clear;
}

}  // namespace

Bend LimbBend(const skeleton::Model& model, int tag, double radius_m) {
  Bend bend;
  if (!(radius_m > 0.0)) return bend;
  const skeleton::TagAttachment& t = model.tags.at(tag);
  Eigen::Vector3d axis, origin;
  double length = 0.0;
  LongAxis(model, t.segment, SegmentTags(model, t.segment), &axis, &origin, &length);
  const Eigen::Vector3d in_tag = t.pose.rotation.transpose() * axis.normalized();
  const Eigen::Vector2d along(in_tag.x(), in_tag.y());
  if (along.norm() < kMinAxisInPlane) return bend;
  bend.radius_m = radius_m;
  bend.axis = along.normalized();
  return bend;
}

double BendReach(const Bend& bend, double size_m) {
  if (!bend.bent()) return 0.0;
  return kBorderHalf * size_m * (std::abs(bend.axis.x()) + std::abs(bend.axis.y()));
}

double BendDepth(const Bend& bend, double size_m) {
  if (!bend.bent()) return 0.0;
  const double r = bend.radius_m;
  return r * (1.0 - std::cos(std::min(BendReach(bend, size_m) / r, 0.5 * M_PI)));
}

std::vector<SegmentBox> MakeSegmentBoxes(const skeleton::Model& model, double tag_bend_radius_m) {
  std::vector<SegmentBox> boxes;
  const int ns = static_cast<int>(model.segments.size());
  Clearance clearance;
  if (!model.tags.empty() && tag_bend_radius_m > 0.0) {
    clearance.first = model.tags.data();
    for (int i = 0; i < static_cast<int>(model.tags.size()); ++i) {
      clearance.behind.push_back(
          BendDepth(LimbBend(model, i, tag_bend_radius_m), model.tags[i].size_m));
    }
  }
  for (int s = 0; s < ns; ++s) {
    const Tags tags = SegmentTags(model, s);
    if (tags.empty()) continue;
    // 1. Long axis.
    Eigen::Vector3d axis, origin;
    double length = 0.0;
    LongAxis(model, s, tags, &axis, &origin, &length);
    const Eigen::Vector3d a = axis.normalized();
    // 2. Cross axes.
    const Eigen::Matrix3d R = BoxFrame(a);
    // 3. Half-widths per face (+e1, −e1, +e2, −e2) and the axial span.
    constexpr double kInf = std::numeric_limits<double>::infinity();
    double face[4] = {kInf, kInf, kInf, kInf};
    double l0 = 0.0, l1 = 0.0;
    FaceBounds(tags, R, origin, length, face, &l0, &l1);
    // 4. Clearance behind every tag plane: trim the axis, then shrink the faces.
    TrimAxis(tags, clearance, R, origin, face, &l0, &l1);
    if (!(l1 - l0 >= kMinLength)) continue;
    ShrinkFaces(tags, clearance, R, origin, l0, l1, face);
    SegmentBox box;
    box.segment = s;
    box.frame.rotation = R;
    box.frame.translation = origin;
    box.lo = Eigen::Vector3d(-face[1], -face[3], l0);
    box.hi = Eigen::Vector3d(face[0], face[2], l1);
    if (!(std::min(box.hi.x() - box.lo.x(), box.hi.y() - box.lo.y()) >= kMinThickness)) {
      continue;
    }
    // Verify the clearance of every corner (guards the construction above).
    if (!CornersClear(box, tags, clearance)) continue;
    box.grey_dn = 78.0f + 8.0f * static_cast<float>(s % 4);
    boxes.push_back(box);
  }
  return boxes;
}

std::vector<PlanarObject> BoxFaces(const SegmentBox& box,
                                   const skeleton::RigidTransform& segment_pose) {
  const Eigen::Matrix3d Rw = segment_pose.rotation * box.frame.rotation;
  const Eigen::Vector3d tw =
      segment_pose.rotation * box.frame.translation + segment_pose.translation;
  std::vector<PlanarObject> faces;
  faces.reserve(6);
  for (int k = 0; k < 3; ++k) {
    const int i = (k + 1) % 3, j = (k + 2) % 3;
    for (const double sigma : {1.0, -1.0}) {
      // Plane frame: z into the box (−σ e_k), y = e_j, x = y × z = −σ e_i.
      Eigen::Matrix3d P;
      P.col(0) = -sigma * Eigen::Vector3d::Unit(i);
      P.col(1) = Eigen::Vector3d::Unit(j);
      P.col(2) = -sigma * Eigen::Vector3d::Unit(k);
      Eigen::Vector3d origin = Eigen::Vector3d::Zero();
      origin[k] = sigma > 0.0 ? box.hi[k] : box.lo[k];
      GridTexture g;
      g.cols = 1;
      g.rows = 1;
      g.cell_size = box.hi[i] - box.lo[i];
      g.cell_height = box.hi[j] - box.lo[j];
      g.x0 = sigma > 0.0 ? -box.hi[i] : box.lo[i];
      g.y0 = box.lo[j];
      g.values = {box.grey_dn};
      PlanarObject o;
      o.rotation = Rw * P;
      o.translation = Rw * origin + tw;
      o.texture = std::move(g);
      faces.push_back(std::move(o));
    }
  }
  return faces;
}

bool BoxBlocksPath(const SegmentBox& box, const skeleton::RigidTransform& segment_pose,
                   const Eigen::Vector3d& from, const Eigen::Vector3d& to) {
  const Eigen::Matrix3d Rw = segment_pose.rotation * box.frame.rotation;
  const Eigen::Vector3d tw =
      segment_pose.rotation * box.frame.translation + segment_pose.translation;
  const Eigen::Vector3d p = Rw.transpose() * (from - tw);
  const Eigen::Vector3d d = Rw.transpose() * (to - from);
  double s_in = 0.0, s_out = 1.0 - 1e-9;
  for (int k = 0; k < 3; ++k) {
    if (std::abs(d[k]) < 1e-15) {
      if (p[k] < box.lo[k] || p[k] > box.hi[k]) return false;
      continue;
    }
    double a = (box.lo[k] - p[k]) / d[k], b = (box.hi[k] - p[k]) / d[k];
    if (a > b) std::swap(a, b);
    s_in = std::max(s_in, a);
    s_out = std::min(s_out, b);
    if (s_in > s_out) return false;
  }
  return s_in < s_out;
}

}  // namespace kt::synthetic
