// The built-in lower-body + trunk model.
//
// Anatomical assumptions (all lengths proportional to the subject's height H; Winter,
// "Biomechanics and Motor Control of Human Movement", segment-length diagram, and typical
// anthropometric girths):
//   - ground frame: Y up, X forward, Z to the subject's right (OpenSim); every segment frame has
//     the same orientation in the neutral pose (all angles zero).
//   - pelvis frame: origin midway between the hip joint centres, which sit ±0.048 H apart along Z
//     (≈ 0.17 m between hip centres for H = 1.75 m). Neutral hip-centre height 0.530 H
//     (ankle 0.039 H + shank 0.246 H + thigh 0.245 H), the default of pelvis_ty, which puts the
//     soles on the floor y = 0.
//   - femur: origin at the hip centre, knee centre 0.245 H below (−Y).
//   - tibia: origin at the knee centre, ankle centre 0.246 H below.
//   - foot: origin at the ankle centre, sole 0.039 H below it, heel 0.035 H behind, toe tip
//     0.117 H ahead (foot length 0.152 H). The subtalar axis is OpenSim gait2354's oblique axis
//     (mirrored for the left side), applied after the ankle flexion axis (Z).
//   - torso: origin at the lumbosacral joint, 0.02 H behind and 0.06 H above the pelvis origin.
//   - Joint axes and sign conventions follow gait2354: hip flexion, knee angle, ankle angle and
//     lumbar extension about +Z (knee flexion is negative, ankle dorsiflexion positive); hip
//     adduction about +X (right) / −X (left), hip rotation about +Y / −Y (internal rotation
//     positive on both sides); lumbar bending about X, rotation about Y.
// Tags sit on an idealised skin surface: the thigh and shank are frusta (circular cross
// sections tapering from the proximal to the distal end), the pelvis and the trunk vertical
// elliptic cylinders, the foot a sloped dorsum plane and a vertical lateral face. A tag's plane
// is tangent to that surface at its centre, its z axis points into the body, its y axis runs down
// the segment (along the surface generator) and its x axis around it.
#include "kinetrace/skeleton/builtin_model.h"

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"

namespace kt::skeleton {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// Fractions of the height H.
constexpr double kThigh = 0.245;
constexpr double kShank = 0.246;
constexpr double kAnkleHeight = 0.039;
constexpr double kHipHalfWidth = 0.048;
constexpr double kHipCentreHeight = kAnkleHeight + kShank + kThigh;  // 0.530
const Eigen::Vector3d kLumbarInPelvis(-0.02, 0.06, 0.0);

// Subtalar axis of gait2354's right foot in the foot frame; the left foot's axis has x and y
// negated (gait2354's left axis), so that positive angles are inversion on both sides.
const Eigen::Vector3d kSubtalarRight(0.78717961, 0.60474746, -0.12094949);

JointAxis Rotation(const Eigen::Vector3d& axis, int coordinate) {
  JointAxis a;
  a.kind = JointAxis::Kind::kRotation;
  a.axis = axis.normalized();
  a.coordinate = coordinate;
  return a;
}

JointAxis Translation(const Eigen::Vector3d& axis, int coordinate) {
  JointAxis a = Rotation(axis, coordinate);
  a.kind = JointAxis::Kind::kTranslation;
  return a;
}

// A tag pose from its centre, its y axis (down the segment) and its outward surface normal; the
// y axis is made orthogonal to the normal, z = −normal, x = y × z.
RigidTransform TagPose(const Eigen::Vector3d& centre, const Eigen::Vector3d& down,
                       const Eigen::Vector3d& outward) {
  const Eigen::Vector3d z = -outward.normalized();
  const Eigen::Vector3d y = (down - down.dot(z) * z).normalized();
  RigidTransform pose;
  pose.rotation.col(0) = y.cross(z);
  pose.rotation.col(1) = y;
  pose.rotation.col(2) = z;
  pose.translation = centre;
  // Round-off of cos(π/2) and the like to exact zeros (keeps the model files clean).
  for (double& v : pose.rotation.reshaped()) v = std::abs(v) < 1e-15 ? 0.0 : v;
  for (double& v : pose.translation) v = std::abs(v) < 1e-15 ? 0.0 : v;
  return pose;
}

// A tag on a frustum whose axis runs from `top` (radius r_top) to `bottom` (radius r_bottom),
// at fraction t of the way down, at azimuth phi (radians) measured from the anterior direction
// (+X projected onto the cross-section) towards the lateral side (`side` = +1 right, −1 left).
RigidTransform TagOnFrustum(const Eigen::Vector3d& top, const Eigen::Vector3d& bottom, double r_top,
                            double r_bottom, double t, double phi, double side) {
  const Eigen::Vector3d d = (bottom - top).normalized();
  const Eigen::Vector3d anterior =
      (Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitX().dot(d) * d).normalized();
  const Eigen::Vector3d lateral = side * d.cross(anterior);  // +Z for the right side
  const Eigen::Vector3d u = std::cos(phi) * anterior + std::sin(phi) * lateral;
  const double r = r_top + t * (r_bottom - r_top);
  const Eigen::Vector3d centre = top + t * (bottom - top) + r * u;
  // Down the surface generator; the outward normal is u tilted against the taper.
  const Eigen::Vector3d generator = ((bottom - top) + (r_bottom - r_top) * u).normalized();
  const Eigen::Vector3d outward = (u - u.dot(generator) * generator).normalized();
  return TagPose(centre, generator, outward);
}

// A tag on a vertical elliptic cylinder (axis along Y through (x0, ·, 0), semi-axes a along X
// and b along Z) at height y and azimuth phi from +X towards +Z.
RigidTransform TagOnEllipticCylinder(double x0, double a, double b, double y, double phi) {
  const Eigen::Vector3d centre(x0 + a * std::cos(phi), y, b * std::sin(phi));
  const Eigen::Vector3d outward(std::cos(phi) / a, 0.0, std::sin(phi) / b);
  return TagPose(centre, -Eigen::Vector3d::UnitY(), outward);
}

struct TagAdder {
  Model* model;
  double size;
  int next_id;
  void Add(int segment, const RigidTransform& pose) {
    TagAttachment t;
    t.id = next_id++;
    t.segment = segment;
    t.pose = pose;
    t.size_m = size;
    model->tags.push_back(t);
  }
};

// Throws unless options' height, tag size and first tag id are in range.
void ValidateOptions(const BuiltinModelOptions& options) {
  const double H = options.height_m;
  if (!(H >= 0.5 && H <= 2.5)) {
    throw Error::Usage("builtin model: height_m must be in [0.5, 2.5] m, got " + FormatNumber(H));
  }
  if (!(options.tag_size_m >= 0.005 && options.tag_size_m <= 0.08)) {
    throw Error::Usage("builtin model: tag_size_m must be in [0.005, 0.08] m, got " +
                       FormatNumber(options.tag_size_m));
  }
  if (options.first_tag_id < 0 || options.first_tag_id > 1000000) {
    throw Error::Usage("builtin model: first_tag_id must be in [0, 1000000]");
  }
}

// Appends a coordinate to m; returns its index.
int AddCoordinate(Model* m, const std::string& name, Coordinate::Type type, double lo, double hi,
                  bool clamped, double def = 0.0) {
  Coordinate c;
  c.name = name;
  c.type = type;
  c.range_min = lo;
  c.range_max = hi;
  c.clamped = clamped;
  c.default_value = def;
  m->coordinates.push_back(c);
  return static_cast<int>(m->coordinates.size()) - 1;
}

// Adds the pelvis coordinates and segment (a free body) of a subject of height H; returns 0.
int AddPelvis(Model* m, double H) {
  using CT = Coordinate::Type;
  const Eigen::Vector3d X = Eigen::Vector3d::UnitX(), Y = Eigen::Vector3d::UnitY(),
                        Z = Eigen::Vector3d::UnitZ();
  // Pelvis: a free body (no hard limits on its pose).
  const int tilt = AddCoordinate(m, "pelvis_tilt", CT::kRotational, -90 * kDeg, 90 * kDeg, false);
  const int list = AddCoordinate(m, "pelvis_list", CT::kRotational, -90 * kDeg, 90 * kDeg, false);
  const int rot =
      AddCoordinate(m, "pelvis_rotation", CT::kRotational, -180 * kDeg, 180 * kDeg, false);
  const int tx = AddCoordinate(m, "pelvis_tx", CT::kTranslational, -20.0, 20.0, false);
  const int ty =
      AddCoordinate(m, "pelvis_ty", CT::kTranslational, -1.0, 3.0, false, kHipCentreHeight * H);
  const int tz = AddCoordinate(m, "pelvis_tz", CT::kTranslational, -20.0, 20.0, false);

  Segment pelvis;
  pelvis.name = "pelvis";
  pelvis.joint.name = "ground_pelvis";
  pelvis.joint.axes = {Rotation(Z, tilt),  Rotation(X, list),  Rotation(Y, rot),
                       Translation(X, tx), Translation(Y, ty), Translation(Z, tz)};
  m->segments.push_back(pelvis);
  return 0;
}

// Segment indices of one leg.
struct LegIndices {
  int femur, tibia, foot;
};

// Adds leg s (0 right, 1 left): hip, knee, ankle coordinates and femur, tibia, foot segments.
LegIndices AddLeg(Model* m, double H, int s, int pelvis_index) {
  using CT = Coordinate::Type;
  const Eigen::Vector3d X = Eigen::Vector3d::UnitX(), Y = Eigen::Vector3d::UnitY(),
                        Z = Eigen::Vector3d::UnitZ();
  const char* suffix[2] = {"_r", "_l"};
  LegIndices leg;
  const double side = s == 0 ? 1.0 : -1.0;
  const std::string sx = suffix[s];
  // Ranges (degrees): hip flexion −30…120, adduction −45 (abduction)…30, rotation −40…45,
  // knee −120 (flexion)…10, ankle −50 (plantarflexion)…30, subtalar −25…25.
  const int hf =
      AddCoordinate(m, "hip_flexion" + sx, CT::kRotational, -30 * kDeg, 120 * kDeg, true);
  const int ha =
      AddCoordinate(m, "hip_adduction" + sx, CT::kRotational, -45 * kDeg, 30 * kDeg, true);
  const int hr =
      AddCoordinate(m, "hip_rotation" + sx, CT::kRotational, -40 * kDeg, 45 * kDeg, true);
  const int kn = AddCoordinate(m, "knee_angle" + sx, CT::kRotational, -120 * kDeg, 10 * kDeg, true);
  const int an = AddCoordinate(m, "ankle_angle" + sx, CT::kRotational, -50 * kDeg, 30 * kDeg, true);
  const int st =
      AddCoordinate(m, "subtalar_angle" + sx, CT::kRotational, -25 * kDeg, 25 * kDeg, true);

  Segment femur;
  femur.name = "femur" + sx;
  femur.parent = pelvis_index;
  femur.joint.name = "hip" + sx;
  femur.joint.parent_offset.translation = Eigen::Vector3d(0.0, 0.0, side * kHipHalfWidth * H);
  femur.joint.axes = {Rotation(Z, hf), Rotation(side * X, ha), Rotation(side * Y, hr)};
  leg.femur = static_cast<int>(m->segments.size());
  m->segments.push_back(femur);

  Segment tibia;
  tibia.name = "tibia" + sx;
  tibia.parent = leg.femur;
  tibia.joint.name = "knee" + sx;
  tibia.joint.parent_offset.translation = Eigen::Vector3d(0.0, -kThigh * H, 0.0);
  tibia.joint.axes = {Rotation(Z, kn)};
  leg.tibia = static_cast<int>(m->segments.size());
  m->segments.push_back(tibia);

  Segment foot;
  foot.name = "foot" + sx;
  foot.parent = leg.tibia;
  foot.joint.name = "ankle" + sx;
  foot.joint.parent_offset.translation = Eigen::Vector3d(0.0, -kShank * H, 0.0);
  const Eigen::Vector3d subtalar(kSubtalarRight.x() * side, kSubtalarRight.y() * side,
                                 kSubtalarRight.z());
  foot.joint.axes = {Rotation(Z, an), Rotation(subtalar, st)};
  leg.foot = static_cast<int>(m->segments.size());
  m->segments.push_back(foot);
  return leg;
}

// Adds the lumbar coordinates and the torso segment; returns its index.
int AddTorso(Model* m, double H, int pelvis_index) {
  using CT = Coordinate::Type;
  const Eigen::Vector3d X = Eigen::Vector3d::UnitX(), Y = Eigen::Vector3d::UnitY(),
                        Z = Eigen::Vector3d::UnitZ();
  const int le = AddCoordinate(m, "lumbar_extension", CT::kRotational, -80 * kDeg, 30 * kDeg, true);
  const int lb = AddCoordinate(m, "lumbar_bending", CT::kRotational, -35 * kDeg, 35 * kDeg, true);
  const int lr = AddCoordinate(m, "lumbar_rotation", CT::kRotational, -45 * kDeg, 45 * kDeg, true);
  Segment torso;
  torso.name = "torso";
  torso.parent = pelvis_index;
  torso.joint.name = "lumbar";
  torso.joint.parent_offset.translation = kLumbarInPelvis * H;
  torso.joint.axes = {Rotation(Z, le), Rotation(X, lb), Rotation(Y, lr)};
  const int torso_index = static_cast<int>(m->segments.size());
  m->segments.push_back(torso);
  return torso_index;
}

// Pelvis tags: sacrum, both iliac crests, lower abdomen.
void AddPelvisTags(TagAdder* tags_out, int pelvis_index, double H) {
  TagAdder& tags = *tags_out;
  const double x0 = -0.01 * H, a = 0.055 * H, b = 0.085 * H;
  tags.Add(pelvis_index, TagOnEllipticCylinder(x0, a, b, 0.04 * H, std::numbers::pi));
  tags.Add(pelvis_index, TagOnEllipticCylinder(x0, a, b, 0.06 * H, 0.5 * std::numbers::pi));
  tags.Add(pelvis_index, TagOnEllipticCylinder(x0, a, b, 0.06 * H, -0.5 * std::numbers::pi));
  tags.Add(pelvis_index, TagOnEllipticCylinder(x0, a, b, 0.03 * H, 0.0));
}

// Thigh tags of one side: front, lateral, medial-front.
void AddThighTags(TagAdder* tags_out, int femur_index, double H, double side) {
  TagAdder& tags = *tags_out;
  const Eigen::Vector3d top(0.0, 0.0, side * 0.02 * H), bottom(0.0, -kThigh * H, 0.0);
  const double r0 = 0.050 * H, r1 = 0.034 * H;
  tags.Add(femur_index, TagOnFrustum(top, bottom, r0, r1, 0.45, 0.0, side));
  tags.Add(femur_index, TagOnFrustum(top, bottom, r0, r1, 0.35, 0.5 * std::numbers::pi, side));
  tags.Add(femur_index, TagOnFrustum(top, bottom, r0, r1, 0.70, -0.25 * std::numbers::pi, side));
}

// Shank tags of one side: front, lateral, medial.
void AddShankTags(TagAdder* tags_out, int tibia_index, double H, double side) {
  TagAdder& tags = *tags_out;
  const Eigen::Vector3d top = Eigen::Vector3d::Zero(), bottom(0.0, -kShank * H, 0.0);
  const double r0 = 0.033 * H, r1 = 0.021 * H;
  tags.Add(tibia_index, TagOnFrustum(top, bottom, r0, r1, 0.30, 0.0, side));
  tags.Add(tibia_index, TagOnFrustum(top, bottom, r0, r1, 0.55, 0.5 * std::numbers::pi, side));
  tags.Add(tibia_index, TagOnFrustum(top, bottom, r0, r1, 0.45, -100.0 * kDeg, side));
}

// Foot tags of one side: dorsum and lateral face.
void AddFootTags(TagAdder* tags_out, int foot_index, double H, double side, double size) {
  TagAdder& tags = *tags_out;
  const Eigen::Vector3d Y = Eigen::Vector3d::UnitY(), Z = Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d a(0.025 * H, 0.0, 0.0), b(0.100 * H, -0.027 * H, 0.0);
  const Eigen::Vector3d along = (b - a).normalized();
  const Eigen::Vector3d up = Z.cross(along);  // perpendicular to the dorsum, upwards
  const double xc = 0.065 * H;
  const Eigen::Vector3d centre = a + along * ((xc - a.x()) / along.x());
  tags.Add(foot_index, TagPose(centre, along, up));
  const Eigen::Vector3d lateral_centre(0.015 * H, -kAnkleHeight * H + 0.008 + 0.5 * size,
                                       side * 0.026 * H);
  tags.Add(foot_index, TagPose(lateral_centre, -Y, side * Z));
}

// Torso tags: sternum, between the scapulae, both sides over the lower ribs.
void AddTorsoTags(TagAdder* tags_out, int torso_index, double H) {
  TagAdder& tags = *tags_out;
  const double a = 0.065 * H, b = 0.080 * H;
  tags.Add(torso_index, TagOnEllipticCylinder(0.0, a, b, 0.13 * H, 0.0));
  tags.Add(torso_index, TagOnEllipticCylinder(0.0, a, b, 0.11 * H, std::numbers::pi));
  tags.Add(torso_index, TagOnEllipticCylinder(0.0, a, b, 0.055 * H, 0.5 * std::numbers::pi));
  tags.Add(torso_index, TagOnEllipticCylinder(0.0, a, b, 0.055 * H, -0.5 * std::numbers::pi));
}

// Throws when two tags of one segment are closer than 1.2 edge lengths.
void CheckTagSpacing(const Model& m, double size, double H) {
  // Tags of one segment must not overlap (centres at least 1.2 edge lengths apart); only very
  // large tags on a short subject violate it.
  for (std::size_t i = 0; i < m.tags.size(); ++i) {
    for (std::size_t k = i + 1; k < m.tags.size(); ++k) {
      if (m.tags[i].segment == m.tags[k].segment &&
          (m.tags[i].pose.translation - m.tags[k].pose.translation).norm() < 1.2 * size) {
        throw Error::Usage("builtin model: tags of " + FormatNumber(size) +
                           " m do not fit on segment '" + m.segments[m.tags[i].segment].name +
                           "' of a " + FormatNumber(H) + " m subject");
      }
    }
  }
}

}  // namespace

Model BuiltinLowerBodyModel(const BuiltinModelOptions& options) {
  const double H = options.height_m;
  ValidateOptions(options);

  Model m;
  m.name = "kinetrace_lower_body";
  const int pelvis_index = AddPelvis(&m, H);
  int femur_index[2], tibia_index[2], foot_index[2];
  for (int s = 0; s < 2; ++s) {
    const LegIndices leg = AddLeg(&m, H, s, pelvis_index);
    femur_index[s] = leg.femur;
    tibia_index[s] = leg.tibia;
    foot_index[s] = leg.foot;
  }
  const int torso_index = AddTorso(&m, H, pelvis_index);

  // ---- tags ----
  const double size = options.tag_size_m;
  TagAdder tags{&m, size, options.first_tag_id};
  // Pelvis: elliptic cylinder centred 0.01 H behind the hip centres, half depth 0.055 H (skin
  // over the ASIS 0.045 H ahead of the hip centres, over the sacrum 0.065 H behind), half width
  // 0.085 H at the iliac crests. Sacrum (0.04 H above the hip centres), both iliac crests
  // (0.06 H), and the lower abdomen between the ASIS (0.03 H).
  AddPelvisTags(&tags, pelvis_index, H);
  for (int s = 0; s < 2; ++s) {
    const double side = s == 0 ? 1.0 : -1.0;
    // Thigh: radius 0.050 H below the buttock to 0.034 H above the knee; the soft-tissue axis
    // starts 0.02 H lateral of the hip centre (the femoral neck points medially) and ends at
    // the knee centre. Front (45 % down), lateral (35 %), medial-front (70 %, 45° medial).
    AddThighTags(&tags, femur_index[s], H, side);
    // Shank: radius 0.033 H at the calf to 0.021 H above the malleoli, axis knee → ankle.
    // Front over the tibia (30 %), lateral (55 %), medial (45 %, 100° from the front).
    AddShankTags(&tags, tibia_index[s], H, side);
    // Foot: the dorsum is a plane through (0.025 H, 0) and (0.100 H, −0.027 H) (instep to the
    // toes, about 20° down), tag centred 0.065 H ahead of the ankle, y towards the toes. The
    // lateral face is vertical, 0.026 H from the midline; that tag is centred 0.015 H ahead of
    // the ankle with its lower edge 8 mm above the sole, y down.
    AddFootTags(&tags, foot_index[s], H, side, size);
  }
  // Torso: elliptic cylinder about the vertical through the lumbosacral joint, half depth
  // 0.065 H, half width 0.080 H. Sternum (0.13 H above the joint, ≈ 0.72 H from the floor),
  // between the scapulae (0.11 H), both sides over the lower ribs (0.055 H).
  AddTorsoTags(&tags, torso_index, H);

  CheckTagSpacing(m, size, H);
  m.AddTagLandmarkMarkers();
  m.Validate("builtin model");
  return m;
}

}  // namespace kt::skeleton
