// Segment bodies: one closed box per segment, drawn in the trial footage so that segments hide
// tags (and each other) as a real body would.
//
// Construction (deterministic, from the model alone; everything in the segment's frame):
//   1. Long axis a: from the segment origin to the joint origin (Joint::parent_offset
//      translation) of the child segment farthest from it, when that is ≥ 2 cm away (its
//      length L). Leaf segments (and segments whose children all sit at the origin): a is the
//      segment frame axis (±x, ±y or ±z) best aligned with the centroid of the segment's tag
//      centres (+y when the centroid is within 2 cm of the origin), L = 0, and the axis line
//      passes through the body's estimated core (the mean of the tag centres pushed into the
//      body along their z axes by 0.9 × their smallest distance from the centroid) instead of
//      the origin.
//   2. Cross axes: e1 = the first of the segment's x, y, z axes with |·a| < 0.8, made
//      orthogonal to a; e2 = a × e1. Box frame: x = e1, y = e2, z = a, origin on the axis line
//      (the segment origin, or its projection onto a leaf's shifted axis).
//   3. Half-widths: every tag centre c is split into its position along the axis and its cross
//      offset (p1, p2); it belongs to the ±e1 face when |p1| ≥ |p2|, else to the ±e2 face. Each
//      face lies at 0.9 × the smallest offset of its tags (a face without tags mirrors the
//      opposite face; an axis without tags takes the other axis's smallest half-width). Along
//      the axis the box spans [min(0, lowest tag − h), max(L, highest tag + h)], h = half the
//      tag's quad with its white border (0.625 × size_m).
//   4. Own tags always in front: the whole box must lie behind every tag plane of its segment
//      by kTagClearance (2 mm) — plus, for tags bent round the limb, the depth their surface
//      reaches behind their plane (BendDepth) — so no camera that sees a tag's front can have the
//      tag hidden by its own segment's box. The axis ends are trimmed until the axis leaves room
//      for half the cross-section behind every tag plane, then the cross-section shrinks until
//      every box corner clears every tag plane: tag by tag, the face bounds that the tag's plane
//      cuts (those its inward normal points away from) shrink by the factor that gives clearance.
//      Segments without tags, or whose box would be shorter than 2 cm or thinner than 1 cm,
//      get no box.
// Grey levels: 78 + 8·(segment index mod 4) DN (78, 86, 94, 102), uniform on all faces.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "kinetrace/skeleton/model.h"
#include "kinetrace/synthetic/planar_object.h"

namespace kt::synthetic {

// Every box corner lies at least this far behind each tag plane of its segment (metres).
inline constexpr double kTagClearance = 0.002;

struct SegmentBox {
  int segment = -1;                // index into Model::segments
  skeleton::RigidTransform frame;  // box frame in the segment frame (x = e1, y = e2, z = a)
  Eigen::Vector3d lo = Eigen::Vector3d::Zero();  // box = [lo, hi] in the box frame (m)
  Eigen::Vector3d hi = Eigen::Vector3d::Zero();
  float grey_dn = 90.0f;
};

// The boxes of every segment that can have one (see above), in segment order. Every tag is taken
// as bent round its limb with radius `tag_bend_radius_m` (LimbBend; 0 = flat).
std::vector<SegmentBox> MakeSegmentBoxes(const skeleton::Model& model,
                                         double tag_bend_radius_m = 0.0);

// The bend of tag `tag` (index into Model::tags) stuck on its limb, a cylinder of radius
// `radius_m` (m; ≤ 0 = flat): the cylinder's axis is the segment's long axis (step 1 above)
// projected into the tag's plane (tag frame x, y). Flat when the long axis lies within 30° of the
// tag's normal (a tag on a limb's end).
Bend LimbBend(const skeleton::Model& model, int tag, double radius_m);

// For a tag of black-square edge `size_m` with that bend: the arc its quad with the white border
// reaches across the axis (metres; the texture must stay within π/2·radius of it), and how far its
// surface reaches behind the tag's plane (metres). 0 for a flat bend.
double BendReach(const Bend& bend, double size_m);
double BendDepth(const Bend& bend, double size_m);

// The six outward-facing faces of `box` (front faces only, uniform 1×1 grid textures) with its
// segment at `segment_pose` (segment → world).
std::vector<PlanarObject> BoxFaces(const SegmentBox& box,
                                   const skeleton::RigidTransform& segment_pose);

// True when the straight path from `from` to `to` (world, metres) passes through the box (its
// segment at `segment_pose`) before reaching `to`: a point of the box lies at a path parameter
// s ∈ (0, 1 − 1e-9). Exactly when a ray cast from `from` towards `to` hits one of BoxFaces'
// front faces nearer than `to`.
bool BoxBlocksPath(const SegmentBox& box, const skeleton::RigidTransform& segment_pose,
                   const Eigen::Vector3d& from, const Eigen::Vector3d& to);

}  // namespace kt::synthetic
