// Segment bodies: construction invariants, face orientation against an independent ray–box
// test, and occlusion of tags by another segment in both the truth and the rendered image.
#include "kinetrace/synthetic/bodies.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "kinetrace/skeleton/builtin_model.h"
#include "kinetrace/skeleton/kinematics.h"
#include "kinetrace/synthetic/render.h"
#include "kinetrace/synthetic/scene.h"
#include "kinetrace/synthetic/tag_texture.h"

namespace kt::synthetic {
namespace {

// A pinhole camera at `centre` looking along `forward` (world), image up ≈ world +Y.
Camera LookingCamera(const Eigen::Vector3d& centre, const Eigen::Vector3d& forward, int w = 320,
                     int h = 240, double f = 300.0) {
  const Eigen::Vector3d z = forward.normalized();
  Eigen::Vector3d up = Eigen::Vector3d::UnitY();
  if (std::abs(z.dot(up)) > 0.99) up = Eigen::Vector3d::UnitX();
  const Eigen::Vector3d x = (-up).cross(z).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d R;
  R.row(0) = x;
  R.row(1) = y;
  R.row(2) = z;
  return Camera("cam", w, h, f, f, 0.5 * (w - 1), 0.5 * (h - 1), 0.0,
                DistortionModel::kRadialTangential, std::vector<double>(5, 0.0), R, -(R * centre));
}

// Distance from a point to the box (0 inside), in the box frame.
double DistanceToBox(const SegmentBox& b, const Eigen::Vector3d& p_segment) {
  const Eigen::Vector3d p = b.frame.rotation.transpose() * (p_segment - b.frame.translation);
  const Eigen::Vector3d d = (b.lo - p).cwiseMax(p - b.hi).cwiseMax(0.0);
  return d.norm();
}

TEST(Bodies, EverySegmentOfTheBuiltinModelGetsABoxBehindItsTags) {
  const skeleton::Model model = skeleton::BuiltinLowerBodyModel({1.75, 0.06, 0});
  const auto boxes = MakeSegmentBoxes(model);
  ASSERT_EQ(boxes.size(), model.segments.size());
  for (const SegmentBox& b : boxes) {
    const std::string& name = model.segments[b.segment].name;
    // Sizes of a body: at least 3 cm thick and 10 cm long, at most 40 cm thick.
    const Eigen::Vector3d size = b.hi - b.lo;
    EXPECT_GT(std::min(size.x(), size.y()), 0.03) << name;
    EXPECT_LT(std::max(size.x(), size.y()), 0.40) << name;
    EXPECT_GT(size.z(), 0.10) << name;
    EXPECT_TRUE((b.frame.rotation.transpose() * b.frame.rotation).isIdentity(1e-12)) << name;
    EXPECT_NEAR(b.frame.rotation.determinant(), 1.0, 1e-12) << name;
    for (const auto& t : model.tags) {
      if (t.segment != b.segment) continue;
      // Every corner of the box behind the tag's plane by the clearance (z into the body)...
      for (int k = 0; k < 8; ++k) {
        const Eigen::Vector3d v((k & 1) ? b.hi.x() : b.lo.x(), (k & 2) ? b.hi.y() : b.lo.y(),
                                (k & 4) ? b.hi.z() : b.lo.z());
        const Eigen::Vector3d x = b.frame.rotation * v + b.frame.translation;
        EXPECT_GE(t.pose.rotation.col(2).dot(x - t.pose.translation), kTagClearance - 1e-9)
            << name << " tag " << t.id;
      }
      // ... yet the tag sits close in front of the body's surface.
      const double d = DistanceToBox(b, t.pose.translation);
      EXPECT_GT(d, kTagClearance - 1e-9) << name << " tag " << t.id;
      EXPECT_LT(d, 0.05) << name << " tag " << t.id;
    }
  }
  // The thigh box runs from the hip to the knee.
  const int femur = model.FindSegment("femur_r");
  const int tibia = model.FindSegment("tibia_r");
  for (const SegmentBox& b : boxes) {
    if (b.segment != femur) continue;
    const Eigen::Vector3d knee = model.segments[tibia].joint.parent_offset.translation;
    EXPECT_TRUE((b.frame.rotation.col(2) - knee.normalized()).isZero(1e-12));
    EXPECT_NEAR(b.lo.z(), 0.0, 1e-12);
    EXPECT_NEAR(b.hi.z(), knee.norm(), 1e-12);
  }
}

TEST(Bodies, FacesRenderExactlyWhereTheRayBoxTestHits) {
  SegmentBox box;
  box.segment = 0;
  box.frame.rotation = Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized()).matrix();
  box.frame.translation = Eigen::Vector3d(0.05, -0.02, 0.01);
  box.lo = Eigen::Vector3d(-0.08, -0.05, -0.2);
  box.hi = Eigen::Vector3d(0.06, 0.07, 0.25);
  box.grey_dn = 90.0f;
  skeleton::RigidTransform segment;
  segment.rotation = Eigen::AngleAxisd(-0.3, Eigen::Vector3d::UnitY()).matrix();
  segment.translation = Eigen::Vector3d(0.1, 1.0, -0.2);
  const auto faces = BoxFaces(box, segment);
  ASSERT_EQ(faces.size(), 6u);
  RenderOptions ro;
  ro.supersampling = 1;  // one sample at the pixel centre
  ro.noise_sigma_dn = 0.0;
  ro.background_dn = 200.0f;
  const Eigen::Vector3d target = segment * box.frame.translation;
  // From all six sides and two oblique directions: back-face culling must keep exactly the
  // faces that bound the box towards the camera.
  const Eigen::Vector3d dirs[] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0.01}, {0, -1, 0.01},
                                  {0, 0, 1}, {0, 0, -1}, {1, 1, 1},    {-1, 0.3, -0.7}};
  for (const Eigen::Vector3d& dir : dirs) {
    const Eigen::Vector3d centre = target - 1.5 * dir.normalized();
    const Camera cam = LookingCamera(centre, dir);
    const Renderer renderer(cam);
    const FloatImage img = renderer.RenderRadiance(faces, ro);
    int hits = 0, mismatches = 0;
    for (int v = 0; v < cam.height(); ++v) {
      for (int u = 0; u < cam.width(); ++u) {
        const Eigen::Vector3d ray((u - cam.cx()) / cam.fx(), (v - cam.cy()) / cam.fy(), 1.0);
        const Eigen::Vector3d far = centre + 10.0 * (cam.rotation().transpose() * ray);
        const bool blocked = BoxBlocksPath(box, segment, centre, far);
        const float value = img.at(u, v);
        hits += blocked;
        if (blocked != (value == 90.0f)) ++mismatches;
        if (!blocked) {
          EXPECT_EQ(value, 200.0f);
        }
      }
    }
    EXPECT_GT(hits, 500) << dir.transpose();
    EXPECT_LE(mismatches, 2) << dir.transpose();  // rays grazing an edge
  }
}

TEST(Bodies, TheNearLegHidesTheFarLegsMedialTags) {
  const skeleton::Model model = skeleton::BuiltinLowerBodyModel({1.75, 0.06, 0});
  for (const bool bodies : {true, false}) {
    SceneOptions so;
    so.rig.cameras = 1;
    so.seconds = 0.1;
    so.render_bodies = bodies;
    Scene scene = GenerateScene(model, so);
    // Standing still at the origin (every coordinate at its default).
    for (std::size_t c = 0; c < scene.motion.coordinates.size(); ++c) {
      scene.motion.coordinates[c] = {};
      scene.motion.coordinates[c].offset = scene.model.coordinates[c].default_value;
    }
    // The medial shank tag of the right leg (third tibia_r tag).
    int medial = -1;
    for (std::size_t t = 0, k = 0; t < scene.model.tags.size(); ++t) {
      if (scene.model.segments[scene.model.tags[t].segment].name == "tibia_r" && k++ == 2) {
        medial = static_cast<int>(t);
      }
    }
    ASSERT_GE(medial, 0);
    const Eigen::Vector3d target = TagViews(scene, 0, 0)[medial].pose.translation;
    // A camera 1 m to the subject's left (−Z), 0.7 m above the tag, looking at it: the left
    // shank is between them, and the line of sight passes just above the left shank's own
    // medial tag (whose back would hide the tag even without bodies).
    const Eigen::Vector3d eye(0.0, target.y() + 0.7, -1.0);
    const Camera cam = LookingCamera(eye, target - eye, 640, 480, 1200.0);
    scene.true_rig = Rig({cam});
    const auto projections = ComputeProjections(scene);
    const auto& tag = scene.model.tags[medial];
    const int centre = scene.model.FindMarker(skeleton::TagLandmarkNames("tibia_r", tag.id)[0]);
    const Projection* p = nullptr;
    for (const Projection& q : projections) {
      if (q.landmark == centre && q.frame == 0) p = &q;
    }
    ASSERT_NE(p, nullptr);
    // The tag faces the camera (medial side) and is inside the image.
    const auto views = TagViews(scene, 0, 0);
    ASSERT_TRUE(views[medial].front_facing);
    ASSERT_GT(p->u, 0.0);
    ASSERT_LT(p->u, cam.width() - 1.0);
    EXPECT_EQ(p->visible, !bodies);
    // Its corners: with bodies at least three of them hidden (one may peek past the edge of
    // the near shank; without bodies the lower ones fall behind the near shank's medial tag).
    int hidden_corners = 0;
    for (const std::string& n : skeleton::TagLandmarkNames("tibia_r", tag.id)) {
      const int m = scene.model.FindMarker(n);
      if (m == centre) continue;
      for (const Projection& q : projections) {
        if (q.landmark != m || q.frame != 0) continue;
        hidden_corners += !q.visible;
      }
    }
    if (bodies) {
      EXPECT_GE(hidden_corners, 3);
    }
    // The rendered pixel at the tag centre: the near leg's grey with bodies, else the tag.
    std::vector<PlanarObject> objects = BodyObjects(scene, 0, 0);
    EXPECT_EQ(objects.size(), bodies ? 6 * model.segments.size() : 0u);
    for (const TagView& v : views) {
      objects.push_back(MakeTagObject(MakeTagPattern(scene.model.tags[v.tag].family, v.id),
                                      v.size_m, v.pose.rotation, v.pose.translation));
    }
    RenderOptions ro;
    ro.noise_sigma_dn = 0.0;
    const Renderer renderer(cam);
    const FloatImage img = renderer.RenderRadiance(objects, ro);
    const int u = static_cast<int>(std::lround(p->u)), v = static_cast<int>(std::lround(p->v));
    const float grey = 78.0f + 8.0f * static_cast<float>(model.FindSegment("tibia_l") % 4);
    // A 3×3 neighbourhood: all body grey (with bodies) or none of it (the tag's black/white
    // cells and their mixtures never equal the body grey exactly).
    int body_pixels = 0;
    for (int dv = -1; dv <= 1; ++dv) {
      for (int du = -1; du <= 1; ++du) body_pixels += img.at(u + du, v + dv) == grey;
    }
    EXPECT_EQ(body_pixels, bodies ? 9 : 0);
  }
}

}  // namespace
}  // namespace kt::synthetic
