// TagTemplateRefiner: whole-pattern corner fit on images from the synthetic renderer
// (single tags at known sub-pixel corners; the rendered walking clip against its exact
// projections) compared with the edge-line refinement (RefineTagCorners).
#include "kinetrace/vision/tag_template_refine.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <limits>
#include <random>
#include <span>

#include "kinetrace/core/error.h"
#include "kinetrace/synthetic/planar_object.h"
#include "kinetrace/synthetic/tag_texture.h"
#include "rendered_clip.h"

namespace kt::vision {
namespace {

using kt::testing::ClipScore;
using kt::testing::RenderedClip;

// One tag36h11 tag in front of a pinhole camera (640 × 480, f = 600 px), tag centre at
// (cx_m, cy_m, 1 m), rotated by `rotation` (tag → camera); plain grey background.
struct SingleTag {
  synthetic::GrayImage image;
  std::array<Eigen::Vector2d, 4> truth;
  Eigen::Vector2d centre_truth = Eigen::Vector2d::Zero();  // RenderBentTag: the tag centre's image
};

// Render options of a single tag on the plain grey background: supersampling, blur σ (px), noise
// σ (DN), noise seed.
synthetic::RenderOptions TagRenderOptions(int supersampling, double blur, double noise,
                                          std::uint64_t seed) {
  synthetic::RenderOptions ro;
  ro.supersampling = supersampling;
  ro.blur_sigma_px = blur;
  ro.noise_sigma_dn = noise;
  ro.seed = seed;
  ro.background_dn = 120.0f;
  return ro;
}

SingleTag RenderSingleTag(int id, double size_m, const Eigen::Matrix3d& rotation, double cx_m,
                          double cy_m, double blur, double noise, std::uint64_t seed) {
  const Camera cam("c", 640, 480, 600.0, 600.0, 319.5, 239.5, 0.0,
                   DistortionModel::kRadialTangential, {0.0, 0.0, 0.0, 0.0});
  const synthetic::Renderer renderer(cam, 1);
  const synthetic::TagPattern pattern = synthetic::MakeTagPattern("tag36h11", id);
  const Eigen::Vector3d t(cx_m, cy_m, 1.0);
  SingleTag out;
  out.image = renderer.Render({synthetic::MakeTagObject(pattern, size_m, rotation, t)},
                              TagRenderOptions(8, blur, noise, seed));
  const auto world = synthetic::TagCornersWorld(size_m, rotation, t);
  for (int k = 0; k < 4; ++k) out.truth[k] = *cam.Project(world[k]);
  return out;
}

Eigen::Matrix3d Rot(double about_z_deg, double tilt_x_deg, double tilt_y_deg) {
  constexpr double d = 3.14159265358979323846 / 180.0;
  return (Eigen::AngleAxisd(tilt_y_deg * d, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(tilt_x_deg * d, Eigen::Vector3d::UnitX()) *
          Eigen::AngleAxisd(about_z_deg * d, Eigen::Vector3d::UnitZ()))
      .toRotationMatrix();
}

// The refiner's cell patterns are the renderer's (synthetic::MakeTagPattern, built independently
// from the same code book): white ring, black border, data bits in the same orientation.
TEST(TagTemplateRefiner, PatternsMatchTheRenderer) {
  const TagTemplateRefiner refiner("tag36h11");
  EXPECT_EQ(refiner.codes(), synthetic::TagFamilySize("tag36h11"));
  for (const int id : {0, 1, 7, 42, 586}) {
    const TagCellPattern& p = refiner.pattern(id);
    const synthetic::TagPattern s = synthetic::MakeTagPattern("tag36h11", id);
    ASSERT_EQ(p.total_width, s.total_width);
    ASSERT_EQ(p.width_at_border, s.width_at_border);
    for (int r = 0; r < p.total_width; ++r) {
      for (int c = 0; c < p.total_width; ++c) {
        EXPECT_EQ(p.white[r * p.total_width + c] != 0, !s.IsBlack(c, r))
            << "id " << id << " cell " << c << "," << r;
      }
    }
  }
  EXPECT_THROW(refiner.pattern(587), kt::Error);
}

// Rotated and oblique single tags (edges 20–45 px, blur σ 0.8 px, noise 2 DN) at known sub-pixel
// corners, started 0.5 px off: corner RMS ≤ 0.03 px, every corner within 0.05 px (measured RMS
// 0.018 px, worst 0.039 px on the 50° oblique 22 px tag — noise-limited with 2 DN).
TEST(TagTemplateRefiner, SingleTagsAtKnownCorners) {
  const TagTemplateRefiner refiner("tag36h11");
  struct Case {
    double size_m, about_z, tilt_x, tilt_y, cx, cy;
  };
  const Case cases[] = {
      {0.04, 17.0, 0.0, 0.0, 0.0113, -0.0071},    // ≈ 24 px, rotated
      {0.04, -33.0, 50.0, 0.0, -0.0207, 0.0139},  // oblique about x
      {0.06, 61.0, 35.0, -40.0, 0.0311, 0.0057},  // oblique about both axes
      {0.075, 8.0, -20.0, 55.0, -0.0402, -0.0263},
      {0.035, 135.0, 45.0, 30.0, 0.0033, 0.0218},  // ≈ 20 px, strongly oblique
  };
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> off(-0.5, 0.5);
  double worst = 0.0, sum2 = 0.0;
  int n = 0;
  for (const Case& c : cases) {
    const SingleTag tag = RenderSingleTag(3 + n, c.size_m, Rot(c.about_z, c.tilt_x, c.tilt_y), c.cx,
                                          c.cy, 0.8, 2.0, 11 + n);
    std::array<Eigen::Vector2d, 4> corners = tag.truth;
    for (auto& p : corners) p += Eigen::Vector2d(off(rng), off(rng));
    TemplateRefineStats st;
    ASSERT_TRUE(refiner.Refine(tag.image.pixels.data(), tag.image.width, tag.image.height,
                               tag.image.width, 3 + n, &corners, &st))
        << "case " << n << " rms " << st.rms_dn << " shift " << st.max_shift_px;
    double case_worst = 0.0;
    for (int k = 0; k < 4; ++k) {
      const double e = (corners[k] - tag.truth[k]).norm();
      case_worst = std::max(case_worst, e);
      sum2 += e * e;
    }
    std::printf("  case %d: edge %.1f px, worst corner error %.4f px, blur %.3f px, %d px, %d it\n",
                n, (tag.truth[1] - tag.truth[0]).norm(), case_worst, st.blur_px, st.pixels,
                st.iterations);
    EXPECT_LT(case_worst, 0.05) << "case " << n;
    EXPECT_NEAR(st.blur_px, 0.8, 0.15) << "case " << n;
    worst = std::max(worst, case_worst);
    ++n;
  }
  std::printf("  single tags: RMS %.4f px, worst %.4f px\n", std::sqrt(sum2 / (4 * n)), worst);
  EXPECT_LE(std::sqrt(sum2 / (4 * n)), 0.03);
}

// One bent tag36h11 tag (a label wrapped round a cylinder of radius `radius_m` whose axis runs
// along tag direction `axis_deg` from the tag's x axis) in front of a 1280 × 720 pinhole camera
// (f = 1100 px), centre at `t`; the truth is the bent surface's corners
// (synthetic::WorldSurfacePoint).
SingleTag RenderBentTag(int id, double size_m, double radius_m, double axis_deg,
                        const Eigen::Matrix3d& rotation, const Eigen::Vector3d& t, double noise,
                        std::uint64_t seed) {
  const Camera cam("c", 1280, 720, 1100.0, 1100.0, 639.5, 359.5, 0.0,
                   DistortionModel::kRadialTangential, {0.0, 0.0, 0.0, 0.0});
  const synthetic::Renderer renderer(cam, 1);
  synthetic::PlanarObject o =
      synthetic::MakeTagObject(synthetic::MakeTagPattern("tag36h11", id), size_m, rotation, t);
  if (radius_m > 0.0) {
    const double a = axis_deg * 3.14159265358979323846 / 180.0;
    o.bend.radius_m = radius_m;
    o.bend.axis = Eigen::Vector2d(std::cos(a), std::sin(a));
  }
  SingleTag out;
  out.image = renderer.Render({o}, TagRenderOptions(8, 0.8, noise, seed));
  const double h = 0.5 * size_m;
  const double x[4] = {-h, h, h, -h}, y[4] = {-h, -h, h, h};
  for (int k = 0; k < 4; ++k)
    out.truth[k] = *cam.Project(synthetic::WorldSurfacePoint(o, x[k], y[k]));
  out.centre_truth = *cam.Project(synthetic::WorldSurfacePoint(o, 0.0, 0.0));
  return out;
}

// The crossing of a quad's diagonals (px).
Eigen::Vector2d DiagonalCrossingOf(const std::array<Eigen::Vector2d, 4>& c) {
  const Eigen::Vector2d d1 = c[2] - c[0], d2 = c[3] - c[1], r = c[1] - c[0];
  const double t = (r.x() * d2.y() - r.y() * d2.x()) / (d1.x() * d2.y() - d1.y() * d2.x());
  return c[0] + t * d1;
}

// Refine on a single tag's image.
bool RefineTag(const TagTemplateRefiner& refiner, const SingleTag& tag, int id,
               std::array<Eigen::Vector2d, 4>* corners, TemplateRefineStats* stats = nullptr,
               const TagFitHint* hint = nullptr) {
  return refiner.Refine(tag.image.pixels.data(), tag.image.width, tag.image.height, tag.image.width,
                        id, corners, stats, hint);
}

// The largest corner error of `c` against `truth` (px); the squared errors are added to *sum2
// when it is given.
double WorstCornerError(const std::array<Eigen::Vector2d, 4>& c,
                        const std::array<Eigen::Vector2d, 4>& truth, double* sum2 = nullptr) {
  double worst = 0.0;
  for (int k = 0; k < 4; ++k) {
    worst = std::max(worst, (c[k] - truth[k]).norm());
    if (sum2 != nullptr) *sum2 += (c[k] - truth[k]).squaredNorm();
  }
  return worst;
}

// Bent single tags (RenderBentTag's arguments): size, radius, bend axis (° from the tag's x axis),
// yaw, pitch, roll (°) and centre (m).
struct BentCase {
  double size_m, radius_m, axis_deg, yaw, pitch, roll, x, y, z;
};
constexpr BentCase kBentCases[] = {
    {0.06, 0.15, 90.0, 35.0, -20.0, 30.0, 0.10, -0.05, 1.2},
    {0.06, 0.20, 0.0, -30.0, 25.0, 10.0, -0.20, 0.10, 1.6},
    {0.05, 0.12, 60.0, 20.0, 30.0, -40.0, 0.05, 0.12, 1.3},
    {0.06, 0.30, 120.0, 45.0, 10.0, 80.0, 0.30, -0.10, 2.0},
    {0.05, 0.15, 30.0, -40.0, -30.0, 170.0, -0.10, -0.15, 1.5},
    {0.06, 0.25, 150.0, 10.0, -45.0, -100.0, 0.00, 0.20, 2.2},
};

TemplateRefineOptions BendOptions() {
  TemplateRefineOptions o;
  o.fit_bend = true;
  o.camera_fx = o.camera_fy = 1100.0;
  o.camera_cx = 639.5;
  o.camera_cy = 359.5;
  return o;
}

// Tags bent round limbs (radius 12–30 cm, 5–6 cm tags, 1.2–2.2 m away, oblique; noise 2 DN),
// started 0.3 px off the true corners as a detection would be: the flat fit misplaces the corners
// by tenths of a pixel or rejects the tag, the bent fit (fit_bend) fits every one with its
// corners within 0.1 px (RMS ≤ 0.05 px) and its curvature within 30 % where the tag is large.
// Flat tags give exactly the flat fit's corners with fit_bend (the bend is not evident), with
// the camera given or not.
TEST(TagTemplateRefiner, BentTagsAreFittedWithTheirBend) {
  const TagTemplateRefiner flat("tag36h11");
  const TagTemplateRefiner bent("tag36h11", BendOptions());
  using Case = BentCase;
  const auto& cases = kBentCases;
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> off(-0.3, 0.3);
  double sum2_bent = 0.0, worst_bent = 0.0, sum2_flat = 0.0;
  int n = 0, flat_fitted = 0, far_crossings = 0;
  for (const Case& c : cases) {
    const SingleTag tag =
        RenderBentTag(20 + n, c.size_m, c.radius_m, c.axis_deg, Rot(c.roll, c.pitch, c.yaw),
                      Eigen::Vector3d(c.x, c.y, c.z), 2.0, 31 + n);
    std::array<Eigen::Vector2d, 4> start = tag.truth;
    for (auto& p : start) p += Eigen::Vector2d(off(rng), off(rng));
    std::array<Eigen::Vector2d, 4> cf = start, cb = start;
    TemplateRefineStats sf, sb;
    const bool ok_flat = flat.Refine(tag.image.pixels.data(), tag.image.width, tag.image.height,
                                     tag.image.width, 20 + n, &cf, &sf);
    ASSERT_TRUE(bent.Refine(tag.image.pixels.data(), tag.image.width, tag.image.height,
                            tag.image.width, 20 + n, &cb, &sb))
        << "case " << n << " rms " << sb.rms_dn;
    const double wf = WorstCornerError(cf, tag.truth, ok_flat ? &sum2_flat : nullptr);
    const double wb = WorstCornerError(cb, tag.truth, &sum2_bent);
    flat_fitted += ok_flat ? 1 : 0;
    const double cells = c.radius_m / (c.size_m / 8.0);
    const double edge = (tag.truth[1] - tag.truth[0]).norm();
    std::printf(
        "  case %d: edge %.0f px, radius %.1f cells: flat %s worst %.3f px (rms %.1f DN), "
        "bent worst %.3f px (rms %.1f DN), fitted radius %.1f cells\n",
        n, edge, cells, ok_flat ? "fitted" : "rejected", ok_flat ? wf : 0.0, sf.rms_dn, wb,
        sb.rms_dn, sb.bend_radius_cells);
    EXPECT_LT(wb, 0.1) << "case " << n;
    // The centre: the fit's, not the crossing of its corners' diagonals.
    const Eigen::Vector2d centre = DiagonalCrossingOf(cb) + sb.centre_offset_px;
    const double crossing_error = (DiagonalCrossingOf(cb) - tag.centre_truth).norm();
    std::printf("    centre %.3f px off (the corners' diagonals cross %.3f px off)\n",
                (centre - tag.centre_truth).norm(), crossing_error);
    EXPECT_LT((centre - tag.centre_truth).norm(), 0.1) << "case " << n;
    far_crossings += crossing_error > 0.2 ? 1 : 0;
    if (ok_flat) {
      EXPECT_GT(wf, 0.15) << "case " << n;
    }
    if (edge > 40.0) {
      EXPECT_NEAR(sb.bend_radius_cells / cells, 1.0, 0.3) << "case " << n;
    }
    worst_bent = std::max(worst_bent, wb);
    ++n;
  }
  const double rms_bent = std::sqrt(sum2_bent / (4 * n));
  std::printf(
      "  bent tags: bent fit RMS %.4f px, worst %.4f px; flat fit %d of %d fitted, RMS %.3f px\n",
      rms_bent, worst_bent, flat_fitted, n,
      flat_fitted > 0 ? std::sqrt(sum2_flat / (4 * flat_fitted)) : 0.0);
  EXPECT_LE(rms_bent, 0.05);
  EXPECT_GE(far_crossings, 2);
  // Flat tags: the same corners with fit_bend as without, camera given or not.
  TemplateRefineOptions no_camera;
  no_camera.fit_bend = true;
  const TagTemplateRefiner guessed("tag36h11", no_camera);
  for (int k = 0; k < 4; ++k) {
    const Case& c = cases[k];
    const SingleTag tag = RenderBentTag(40 + k, c.size_m, 0.0, 0.0, Rot(c.roll, c.pitch, c.yaw),
                                        Eigen::Vector3d(c.x, c.y, c.z), 2.0, 51 + k);
    std::array<Eigen::Vector2d, 4> start = tag.truth;
    for (auto& p : start) p += Eigen::Vector2d(off(rng), off(rng));
    std::array<Eigen::Vector2d, 4> cf = start, cb = start, cg = start;
    TemplateRefineStats sb;
    ASSERT_TRUE(flat.Refine(tag.image.pixels.data(), tag.image.width, tag.image.height,
                            tag.image.width, 40 + k, &cf));
    ASSERT_TRUE(bent.Refine(tag.image.pixels.data(), tag.image.width, tag.image.height,
                            tag.image.width, 40 + k, &cb, &sb));
    ASSERT_TRUE(guessed.Refine(tag.image.pixels.data(), tag.image.width, tag.image.height,
                               tag.image.width, 40 + k, &cg));
    EXPECT_EQ(cb, cf) << "flat case " << k;
    EXPECT_EQ(cg, cf) << "flat case " << k;
    EXPECT_TRUE(std::isinf(sb.bend_radius_cells));
  }
}

// A bent tag fitted in one frame and, turned and moved a little, in the next with the first fit's
// bend as the hint (TagFitHint::bend, as TagTracker gives it): the hinted fit lands on the bent
// corners with the tag's bend. A flat tag given a bend as the hint stays flat.
TEST(TagTemplateRefiner, ABendHintFromTheLastFrameIsFollowed) {
  const TagTemplateRefiner bent("tag36h11", BendOptions());
  int n = 0;
  double sum2 = 0.0;
  for (const BentCase& c : std::span(kBentCases).first(3)) {
    const SingleTag first =
        RenderBentTag(20 + n, c.size_m, c.radius_m, c.axis_deg, Rot(c.roll, c.pitch, c.yaw),
                      Eigen::Vector3d(c.x, c.y, c.z), 2.0, 31 + n);
    std::array<Eigen::Vector2d, 4> c1 = first.truth;
    TemplateRefineStats s1;
    ASSERT_TRUE(bent.Refine(first.image.pixels.data(), first.image.width, first.image.height,
                            first.image.width, 20 + n, &c1, &s1));
    ASSERT_NE(s1.bend, (std::array<double, 3>{0.0, 0.0, 0.0})) << "case " << n;
    // The next frame: turned by 4° about the view axis and 3° out of it, moved 5 mm.
    const SingleTag next = RenderBentTag(20 + n, c.size_m, c.radius_m, c.axis_deg,
                                         Rot(c.roll + 4.0, c.pitch + 3.0, c.yaw),
                                         Eigen::Vector3d(c.x + 0.005, c.y, c.z), 2.0, 41 + n);
    std::array<Eigen::Vector2d, 4> c2 = next.truth;
    for (int k = 0; k < 4; ++k) c2[k] += Eigen::Vector2d(0.2, -0.2);
    TagFitHint hint;
    hint.bend = s1.bend;
    TemplateRefineStats s2;
    ASSERT_TRUE(bent.Refine(next.image.pixels.data(), next.image.width, next.image.height,
                            next.image.width, 20 + n, &c2, &s2, &hint))
        << "case " << n;
    const double worst = WorstCornerError(c2, next.truth, &sum2);
    const double cells = c.radius_m / (c.size_m / 8.0);
    std::printf("  case %d: hinted fit worst %.3f px, radius %.1f cells (truth %.1f), %d fits\n", n,
                worst, s2.bend_radius_cells, cells, s2.fits);
    EXPECT_LT(worst, 0.1) << "case " << n;
    EXPECT_NEAR(s2.bend_radius_cells / cells, 1.0, 0.3) << "case " << n;
    // The hinted start leaves out the cylinder starts a fit without the hint runs.
    std::array<Eigen::Vector2d, 4> c3 = next.truth;
    for (int k = 0; k < 4; ++k) c3[k] += Eigen::Vector2d(0.2, -0.2);
    TemplateRefineStats s3;
    ASSERT_TRUE(bent.Refine(next.image.pixels.data(), next.image.width, next.image.height,
                            next.image.width, 20 + n, &c3, &s3));
    EXPECT_LT(s2.fits, s3.fits) << "case " << n;
    ++n;
  }
  EXPECT_LE(std::sqrt(sum2 / (4 * n)), 0.05);
  // A flat tag with a bend hint: flat corners.
  const TagTemplateRefiner flat("tag36h11");
  const SingleTag tag = RenderBentTag(44, 0.06, 0.0, 0.0, Rot(30.0, 20.0, -25.0),
                                      Eigen::Vector3d(0.1, 0.0, 1.4), 2.0, 55);
  std::array<Eigen::Vector2d, 4> cf = tag.truth, ch = tag.truth;
  TagFitHint hint;
  hint.bend = {0.05, 0.0, 0.0};
  TemplateRefineStats sh;
  ASSERT_TRUE(RefineTag(flat, tag, 44, &cf));
  ASSERT_TRUE(RefineTag(bent, tag, 44, &ch, &sh, &hint));
  EXPECT_EQ(ch, cf);
  EXPECT_TRUE(std::isinf(sh.bend_radius_cells));
}

// Bent tags seen obliquely (8 cm tags round 17–27 cm radii, 1.8–2.4 m away, 19–46 px):
// libapriltag's straight edges put the quad's corners up to 4 px off the bent surface's corners,
// beyond max_corner_shift_px for five of them, and the bent fit from that quad still lands on
// them within 0.1 px (a bent tag's corners may move by twice its edge's sagitta more, and a fit
// that moved them that far is fitted again from its own corners).
TEST(TagTemplateRefiner, BentTagsAreFittedFromLibapriltagsQuad) {
  AprilTagOptions ao;
  ao.refine_corners = true;
  const AprilTagDetector det("tag36h11", ao);
  const TagTemplateRefiner bent("tag36h11", BendOptions());
  const BentCase cases[] = {
      {0.08, 0.17, 94.0, -54.0, 54.0, 328.0, -0.12, 0.03, 2.25},
      {0.08, 0.19, 13.0, -45.0, -44.0, 338.0, -0.08, -0.18, 2.39},
      {0.08, 0.23, 133.0, -43.0, 24.0, 154.0, 0.14, 0.10, 2.12},
      {0.08, 0.27, 66.0, 14.0, -60.0, 128.0, -0.25, 0.08, 1.81},
      {0.08, 0.21, 104.0, 48.0, 37.0, 92.0, -0.25, -0.14, 1.97},
      {0.08, 0.21, 19.0, 1.0, -52.0, 104.0, -0.16, 0.19, 2.02},
      {0.08, 0.26, 84.0, -30.0, 43.0, 198.0, -0.26, -0.01, 2.39},
  };
  int n = 0, far_starts = 0;
  double sum2 = 0.0;
  for (const BentCase& c : cases) {
    const SingleTag tag =
        RenderBentTag(60 + n, c.size_m, c.radius_m, c.axis_deg, Rot(c.roll, c.pitch, c.yaw),
                      Eigen::Vector3d(c.x, c.y, c.z), 2.0, 71 + n);
    const std::vector<TagDetection> d =
        det.Detect(tag.image.pixels.data(), tag.image.width, tag.image.height, tag.image.width);
    ASSERT_EQ(d.size(), 1u) << "case " << n;
    ASSERT_EQ(d[0].id, 60 + n) << "case " << n;
    std::array<Eigen::Vector2d, 4> fitted = d[0].corners;
    const double start = WorstCornerError(fitted, tag.truth);
    TemplateRefineStats st;
    const bool ok = RefineTag(bent, tag, 60 + n, &fitted, &st);
    const double worst = WorstCornerError(fitted, tag.truth, &sum2);
    std::printf(
        "  case %d: edge %.0f px, libapriltag worst %.2f px, bent fit %s, worst %.3f px (shift "
        "%.2f px, radius %.1f cells)\n",
        n, (tag.truth[1] - tag.truth[0]).norm(), start, ok ? "accepted" : "rejected", worst,
        st.max_shift_px, st.bend_radius_cells);
    EXPECT_TRUE(ok) << "case " << n;
    EXPECT_LT(worst, 0.1) << "case " << n;
    far_starts += start > bent.options().max_corner_shift_px ? 1 : 0;
    ++n;
  }
  EXPECT_GE(far_starts, 4);
  EXPECT_LE(std::sqrt(sum2 / (4 * n)), 0.05);
}

// A small tag's pose has a mirror solution: its tilt and its bend traded, the bend then curving
// the tag towards the camera. A tag round a limb always curves away from it, so such a fit is
// not accepted. On these oblique views, fitted from corners 0.36 px off, the fit without that
// rule ended two of the three in the mirror, 0.45 and 0.65 px off. Now each tag is fitted within
// 0.1 px with a bend of the right sign and radius, or rejected.
TEST(TagTemplateRefiner, BentTagsCurveAwayFromTheCamera) {
  const TagTemplateRefiner bent("tag36h11", BendOptions());
  const BentCase cases[] = {
      {0.08, 0.25, 54.0, -7.0, -36.0, 26.0, -0.02, -0.16, 2.52},
      {0.08, 0.27, 54.0, 35.0, -45.0, 208.0, -0.29, 0.08, 2.18},
      {0.08, 0.26, 82.0, 4.0, -51.0, 53.0, 0.01, -0.11, 2.53},
  };
  const int ids[] = {65, 72, 81};
  int fitted = 0;
  for (int i = 0; i < 3; ++i) {
    const BentCase& c = cases[i];
    const SingleTag tag =
        RenderBentTag(ids[i], c.size_m, c.radius_m, c.axis_deg, Rot(c.roll, c.pitch, c.yaw),
                      Eigen::Vector3d(c.x, c.y, c.z), 2.0, 11 + ids[i]);
    std::array<Eigen::Vector2d, 4> corners = tag.truth;
    for (auto& p : corners) p += Eigen::Vector2d(0.3, -0.2);
    TemplateRefineStats st;
    const bool ok = RefineTag(bent, tag, ids[i], &corners, &st);
    const double cells = c.radius_m / (c.size_m / 8.0);
    const double worst = WorstCornerError(corners, tag.truth);
    std::printf("  case %d: %s, worst %.3f px, bend (%.4f, %.4f, %.4f), radius %.1f cells (%.1f)\n",
                i, ok ? "fitted" : "rejected", ok ? worst : 0.0, st.bend[0], st.bend[1], st.bend[2],
                st.bend_radius_cells, cells);
    if (!ok) continue;
    ++fitted;
    EXPECT_LT(worst, 0.1) << "case " << i;
    EXPECT_GT(st.bend[0] + st.bend[2], 0.0) << "case " << i;
    EXPECT_NEAR(st.bend_radius_cells / cells, 1.0, 0.3) << "case " << i;
  }
  EXPECT_GE(fitted, 1);
}

// One tag36h11 tag in front of a 1280 × 720 pinhole camera (f = 1100 px), centre at `t` at the
// exposure's middle, moving parallel to the image plane so that its image travels `smear` (px)
// during the exposure: the mean of sub-exposures 0.2 px apart (a continuous smear), blur σ 0.7 px.
// The truth is the corners at the exposure's middle.
SingleTag RenderSmearedTag(int id, double size_m, const Eigen::Matrix3d& rotation,
                           const Eigen::Vector3d& t, const Eigen::Vector2d& smear, double noise,
                           std::uint64_t seed) {
  const Camera cam("c", 1280, 720, 1100.0, 1100.0, 639.5, 359.5, 0.0,
                   DistortionModel::kRadialTangential, {0.0, 0.0, 0.0, 0.0});
  const synthetic::Renderer renderer(cam, 1);
  const synthetic::TagPattern pattern = synthetic::MakeTagPattern("tag36h11", id);
  const Eigen::Vector3d travel = t.z() / cam.fx() * Eigen::Vector3d(smear.x(), smear.y(), 0.0);
  const int subs = 1 + static_cast<int>(std::ceil(smear.norm() / 0.2));
  std::vector<std::vector<synthetic::PlanarObject>> exposures;
  for (int k = 0; k < subs; ++k) {
    const double f = (k + 0.5) / subs - 0.5;
    exposures.push_back({synthetic::MakeTagObject(pattern, size_m, rotation, t + f * travel)});
  }
  SingleTag out;
  out.image = renderer.RenderMotionBlurred(exposures, TagRenderOptions(6, 0.7, noise, seed));
  const auto world = synthetic::TagCornersWorld(size_m, rotation, t);
  for (int k = 0; k < 4; ++k) out.truth[k] = *cam.Project(world[k]);
  return out;
}

// Tags smeared by 4–9 px of motion (the webcam's fast feet): with the track's motion (3 × the
// smear: an exposure of a third of the frame interval) the fit models the smear and lands on the
// exposure's middle; the isotropic fit is off by several tenths of a pixel or rejected. A still
// tag given a motion keeps the isotropic fit's corners.
TEST(TagTemplateRefiner, SmearedTagsAreFittedAlongTheirMotion) {
  const TagTemplateRefiner refiner("tag36h11");
  struct Case {
    double size_m, smear_px, heading_deg, yaw, pitch, roll, x, y, z;
  };
  const Case cases[] = {
      {0.06, 5.0, 20.0, 35.0, -20.0, 30.0, 0.10, -0.05, 2.0},
      {0.06, 7.0, 100.0, -30.0, 25.0, 10.0, -0.20, 0.10, 2.2},
      {0.08, 9.0, -45.0, 20.0, 30.0, -40.0, 0.05, 0.12, 2.5},
      {0.06, 4.0, 160.0, 45.0, 10.0, 80.0, 0.30, -0.10, 1.8},
      {0.08, 8.0, 60.0, -40.0, -30.0, 170.0, -0.10, -0.15, 2.4},
  };
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> off(-0.4, 0.4);
  double sum2 = 0.0, sum2_iso = 0.0;
  int n = 0, iso_fitted = 0;
  for (const Case& c : cases) {
    const double a = c.heading_deg * 3.14159265358979323846 / 180.0;
    const Eigen::Vector2d smear = c.smear_px * Eigen::Vector2d(std::cos(a), std::sin(a));
    const SingleTag tag = RenderSmearedTag(60 + n, c.size_m, Rot(c.roll, c.pitch, c.yaw),
                                           Eigen::Vector3d(c.x, c.y, c.z), smear, 2.0, 71 + n);
    std::array<Eigen::Vector2d, 4> start = tag.truth;
    for (auto& p : start) p += Eigen::Vector2d(off(rng), off(rng));
    std::array<Eigen::Vector2d, 4> ci = start, cs = start;
    TemplateRefineStats si, ss;
    const bool ok_iso = refiner.Refine(tag.image.pixels.data(), tag.image.width, tag.image.height,
                                       tag.image.width, 60 + n, &ci, &si);
    TagFitHint motion;
    motion.motion_px = 3.0 * smear;
    ASSERT_TRUE(refiner.Refine(tag.image.pixels.data(), tag.image.width, tag.image.height,
                               tag.image.width, 60 + n, &cs, &ss, &motion))
        << "case " << n;
    const double wi = WorstCornerError(ci, tag.truth, ok_iso ? &sum2_iso : nullptr);
    const double ws = WorstCornerError(cs, tag.truth, &sum2);
    iso_fitted += ok_iso ? 1 : 0;
    std::printf(
        "  case %d: smear %.0f px: isotropic %s worst %.3f px (rms %.1f DN); smeared worst %.3f "
        "px (rms %.1f DN), fitted smear %.2f px\n",
        n, c.smear_px, ok_iso ? "fitted" : "rejected", ok_iso ? wi : 0.0, si.rms_dn, ws, ss.rms_dn,
        ss.smear_px.norm());
    EXPECT_LT(ws, 0.15) << "case " << n;
    EXPECT_NEAR(ss.smear_px.norm(), c.smear_px, 0.1 * c.smear_px) << "case " << n;
    // The smear's direction (its sign is arbitrary).
    EXPECT_GT(std::abs(ss.smear_px.normalized().dot(smear.normalized())), std::cos(0.1))
        << "case " << n;
    ++n;
  }
  const double rms = std::sqrt(sum2 / (4 * n));
  const double rms_iso = iso_fitted > 0 ? std::sqrt(sum2_iso / (4 * iso_fitted)) : 0.0;
  std::printf(
      "  smeared tags: smeared fit RMS %.4f px; isotropic fit %d of %d fitted, RMS %.3f px\n", rms,
      iso_fitted, n, rms_iso);
  EXPECT_LE(rms, 0.06);
  if (iso_fitted > 0) {
    EXPECT_GT(rms_iso, 3.0 * rms);
  }
  // A still tag given a fast motion: the isotropic corners.
  const SingleTag still =
      RenderSmearedTag(80, 0.06, Rot(30.0, 20.0, -25.0), Eigen::Vector3d(0.1, 0.0, 2.0),
                       Eigen::Vector2d::Zero(), 2.0, 91);
  std::array<Eigen::Vector2d, 4> ci = still.truth, cs = still.truth;
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector2d d(off(rng), off(rng));
    ci[k] += d;
    cs[k] += d;
  }
  TagFitHint motion;
  motion.motion_px = Eigen::Vector2d(12.0, -5.0);
  TemplateRefineStats ss;
  ASSERT_TRUE(RefineTag(refiner, still, 80, &ci));
  ASSERT_TRUE(RefineTag(refiner, still, 80, &cs, &ss, &motion));
  EXPECT_EQ(cs, ci);
  EXPECT_EQ(ss.smear_px, Eigen::Vector2d::Zero());
  // Without fit_motion_blur the motion is ignored.
  TemplateRefineOptions off_options;
  off_options.fit_motion_blur = false;
  const TagTemplateRefiner plain("tag36h11", off_options);
  const Case& c = cases[2];
  const double a = c.heading_deg * 3.14159265358979323846 / 180.0;
  const SingleTag tag =
      RenderSmearedTag(62, c.size_m, Rot(c.roll, c.pitch, c.yaw), Eigen::Vector3d(c.x, c.y, c.z),
                       c.smear_px * Eigen::Vector2d(std::cos(a), std::sin(a)), 2.0, 73);
  std::array<Eigen::Vector2d, 4> cp = tag.truth, cn = tag.truth;
  TagFitHint fast;
  fast.motion_px = Eigen::Vector2d(30.0, 30.0);
  TemplateRefineStats sp;
  const bool ok_p = plain.Refine(tag.image.pixels.data(), tag.image.width, tag.image.height,
                                 tag.image.width, 62, &cp, &sp, &fast);
  const bool ok_n = plain.Refine(tag.image.pixels.data(), tag.image.width, tag.image.height,
                                 tag.image.width, 62, &cn);
  EXPECT_EQ(ok_p, ok_n);
  EXPECT_EQ(cp, cn);
  EXPECT_EQ(sp.smear_px, Eigen::Vector2d::Zero());
}

// A tag predicted 5–8 px off and 6 % too large (a track after a few lost frames), blurred
// (σ 1.5 px) and noisy: Locate moves the quad to within the prediction's shape error (≈ 1 px at
// the corners), and a fit from there (allowed 4 px, then once more from its result, as
// TagTracker's search fits) lands where the fit started at the true corners does. The wrong id's
// pattern placed the same way does not fit; a blank image gives no place; bad arguments throw.
TEST(TagTemplateRefiner, LocateFindsATagFarFromItsPrediction) {
  TemplateRefineOptions wide;
  wide.max_corner_shift_px = 4.0;
  const TagTemplateRefiner refiner("tag36h11", wide);
  struct Case {
    double size_m, about_z, tilt_x, tilt_y, dx, dy;
  };
  const Case cases[] = {{0.035, 17.0, 0.0, 0.0, 6.3, -4.8},
                        {0.05, -40.0, 45.0, 0.0, -7.6, 5.1},
                        {0.06, 61.0, 35.0, -40.0, 3.2, 7.9}};
  int n = 0;
  for (const Case& c : cases) {
    const int id = 20 + n;
    const SingleTag tag = RenderSingleTag(id, c.size_m, Rot(c.about_z, c.tilt_x, c.tilt_y), 0.01,
                                          -0.005, 1.5, 3.0, 40 + n);
    const Eigen::Vector2d centre =
        0.25 * (tag.truth[0] + tag.truth[1] + tag.truth[2] + tag.truth[3]);
    std::array<Eigen::Vector2d, 4> predicted;
    for (int k = 0; k < 4; ++k) {
      predicted[k] = centre + 1.06 * (tag.truth[k] - centre) + Eigen::Vector2d(c.dx, c.dy);
    }
    const auto& im = tag.image;
    std::array<Eigen::Vector2d, 4> corners = predicted;
    double r = 0.0;
    ASSERT_TRUE(
        refiner.Locate(im.pixels.data(), im.width, im.height, im.width, id, 10, 0.4, &corners, &r))
        << "case " << n;
    double located = 0.0;
    for (int k = 0; k < 4; ++k) located = std::max(located, (corners[k] - tag.truth[k]).norm());
    ASSERT_TRUE(refiner.Refine(im.pixels.data(), im.width, im.height, im.width, id, &corners))
        << "case " << n;
    ASSERT_TRUE(refiner.Refine(im.pixels.data(), im.width, im.height, im.width, id, &corners))
        << "case " << n;
    std::array<Eigen::Vector2d, 4> from_truth = tag.truth;
    ASSERT_TRUE(refiner.Refine(im.pixels.data(), im.width, im.height, im.width, id, &from_truth));
    double fitted = 0.0, same = 0.0;
    for (int k = 0; k < 4; ++k) {
      fitted = std::max(fitted, (corners[k] - tag.truth[k]).norm());
      same = std::max(same, (corners[k] - from_truth[k]).norm());
    }
    std::printf(
        "  case %d: correlation %.2f, located within %.2f px, fitted within %.3f px (%.4f px "
        "from the fit started at the truth)\n",
        n, r, located, fitted, same);
    EXPECT_GT(r, 0.6) << "case " << n;
    EXPECT_LT(located, 2.0) << "case " << n;
    EXPECT_LT(fitted, 0.2) << "case " << n;
    EXPECT_LT(same, 0.05) << "case " << n;  // the fit's step tolerance is 0.02 px
    // Another tag's pattern: placed somewhere, but its fit fails.
    std::array<Eigen::Vector2d, 4> other = predicted;
    if (refiner.Locate(im.pixels.data(), im.width, im.height, im.width, id + 100, 10, 0.4,
                       &other)) {
      EXPECT_FALSE(
          refiner.Refine(im.pixels.data(), im.width, im.height, im.width, id + 100, &other))
          << "case " << n;
    }
    ++n;
  }
  // A blank image: no place, corners unchanged.
  const std::vector<std::uint8_t> blank(640 * 480, 128);
  std::array<Eigen::Vector2d, 4> q = {Eigen::Vector2d(300, 200), Eigen::Vector2d(330, 200),
                                      Eigen::Vector2d(330, 230), Eigen::Vector2d(300, 230)};
  const auto q0 = q;
  EXPECT_FALSE(refiner.Locate(blank.data(), 640, 480, 640, 5, 8, 0.4, &q));
  EXPECT_EQ(q, q0);
  EXPECT_FALSE(refiner.Locate(blank.data(), 640, 480, 640, 100000, 8, 0.4, &q));  // unknown id
  EXPECT_THROW(refiner.Locate(blank.data(), 640, 480, 640, 5, 65, 0.4, &q), kt::Error);
  EXPECT_THROW(refiner.Locate(blank.data(), 640, 480, 639, 5, 8, 0.4, &q), kt::Error);
  EXPECT_THROW(refiner.Locate(nullptr, 640, 480, 640, 5, 8, 0.4, &q), kt::Error);
}

// Bad inputs keep the previous corners: pattern cut by the image border, a tag too small, a
// blank image, an unknown id; usage errors throw.
TEST(TagTemplateRefiner, BadInputsKeepTheCorners) {
  const TagTemplateRefiner refiner("tag36h11");
  // Tag centred 3 px from the left border (most of it outside).
  const SingleTag edge = RenderSingleTag(5, 0.04, Rot(10, 0, 0), -0.53, 0.0, 0.8, 2.0, 1);
  std::array<Eigen::Vector2d, 4> c = edge.truth;
  EXPECT_FALSE(refiner.Refine(edge.image.pixels.data(), 640, 480, 640, 5, &c));
  for (int k = 0; k < 4; ++k) EXPECT_EQ(c[k], edge.truth[k]);
  // A tag of ≈ 5 px.
  const SingleTag tiny = RenderSingleTag(5, 0.008, Rot(10, 0, 0), 0.0, 0.0, 0.8, 2.0, 1);
  c = tiny.truth;
  EXPECT_FALSE(refiner.Refine(tiny.image.pixels.data(), 640, 480, 640, 5, &c));
  for (int k = 0; k < 4; ++k) EXPECT_EQ(c[k], tiny.truth[k]);
  // A blank image where the tag should be.
  const std::vector<std::uint8_t> blank(640 * 480, 128);
  const SingleTag good = RenderSingleTag(5, 0.04, Rot(10, 0, 0), 0.0, 0.0, 0.8, 2.0, 1);
  c = good.truth;
  EXPECT_FALSE(refiner.Refine(blank.data(), 640, 480, 640, 5, &c));
  for (int k = 0; k < 4; ++k) EXPECT_EQ(c[k], good.truth[k]);
  // Unknown id, non-finite and degenerate corners.
  EXPECT_FALSE(refiner.Refine(good.image.pixels.data(), 640, 480, 640, 9999, &c));
  std::array<Eigen::Vector2d, 4> nan = good.truth;
  nan[2].x() = std::nan("");
  EXPECT_FALSE(refiner.Refine(good.image.pixels.data(), 640, 480, 640, 5, &nan));
  std::array<Eigen::Vector2d, 4> flat;
  for (int k = 0; k < 4; ++k) flat[k] = Eigen::Vector2d(100 + 10 * k, 100);
  EXPECT_FALSE(refiner.Refine(good.image.pixels.data(), 640, 480, 640, 5, &flat));
  EXPECT_FALSE(refiner.Refine(good.image.pixels.data(), 640, 480, 640, 5, nullptr));
  // The right tag refines; a wrong id there is rejected by the fit quality.
  c = good.truth;
  EXPECT_TRUE(refiner.Refine(good.image.pixels.data(), 640, 480, 640, 5, &c));
  c = good.truth;
  TemplateRefineStats st;
  EXPECT_FALSE(refiner.Refine(good.image.pixels.data(), 640, 480, 640, 6, &c, &st))
      << "rms " << st.rms_dn;
  EXPECT_THROW(refiner.Refine(nullptr, 640, 480, 640, 5, &c), kt::Error);
  EXPECT_THROW(refiner.Refine(blank.data(), 640, 480, 600, 5, &c), kt::Error);
  EXPECT_THROW(TagTemplateRefiner("tagStandard41h12"), kt::Error);
  TemplateRefineOptions bad;
  bad.max_iterations = 0;
  EXPECT_THROW(TagTemplateRefiner("tag36h11", bad), kt::Error);
  bad = {};
  bad.step_tolerance_px = 0.0;
  EXPECT_THROW(TagTemplateRefiner("tag36h11", bad), kt::Error);
}

// RefineDetection, the rule ReconstructSession and TagTracker share: a clean tag is fitted, a tag
// the fit cannot run on (too small, unknown id) keeps its corners, a tag cut by the border or one
// the fit runs on but rejects (a third of it hidden by a bright block, one corner hidden, the
// wrong id) is to be dropped.
TEST(TagTemplateRefiner, RefineDetectionOutcomes) {
  const TagTemplateRefiner refiner("tag36h11");
  const SingleTag good = RenderSingleTag(5, 0.04, Rot(10, 0, 0), 0.0, 0.0, 0.8, 2.0, 1);
  const auto at = [&](const SingleTag& t, int id, std::array<Eigen::Vector2d, 4>* c) {
    return refiner.RefineDetection(t.image.pixels.data(), t.image.width, t.image.height,
                                   t.image.width, id, c);
  };
  std::array<Eigen::Vector2d, 4> start = good.truth;
  for (auto& p : start) p += Eigen::Vector2d(0.3, -0.2);
  std::array<Eigen::Vector2d, 4> c = start;
  ASSERT_EQ(at(good, 5, &c), TemplateFitOutcome::kFitted);
  for (int k = 0; k < 4; ++k) EXPECT_LT((c[k] - good.truth[k]).norm(), 0.05);
  c = start;
  EXPECT_EQ(at(good, 6, &c), TemplateFitOutcome::kRejected);
  EXPECT_EQ(c, start);
  c = start;
  EXPECT_EQ(at(good, 9999, &c), TemplateFitOutcome::kKept);
  EXPECT_EQ(c, start);
  const SingleTag edge = RenderSingleTag(5, 0.04, Rot(10, 0, 0), -0.53, 0.0, 0.8, 2.0, 1);
  c = edge.truth;
  EXPECT_EQ(at(edge, 5, &c), TemplateFitOutcome::kRejected);
  EXPECT_EQ(c, edge.truth);
  const SingleTag tiny = RenderSingleTag(5, 0.008, Rot(10, 0, 0), 0.0, 0.0, 0.8, 2.0, 1);
  c = tiny.truth;
  EXPECT_EQ(at(tiny, 5, &c), TemplateFitOutcome::kKept);
  // The left third of the tag hidden behind a uniform bright block.
  SingleTag hidden = good;
  double x0 = 1e9, x1 = -1e9, y0 = 1e9, y1 = -1e9;
  for (const auto& p : good.truth) {
    x0 = std::min(x0, p.x());
    x1 = std::max(x1, p.x());
    y0 = std::min(y0, p.y());
    y1 = std::max(y1, p.y());
  }
  const int cut = static_cast<int>(x0 + (x1 - x0) / 3.0);
  for (int y = static_cast<int>(y0) - 6; y <= static_cast<int>(y1) + 6; ++y) {
    for (int x = static_cast<int>(x0) - 6; x <= cut; ++x) {
      hidden.image.pixels[static_cast<std::size_t>(y) * hidden.image.width + x] = 210;
    }
  }
  c = start;
  EXPECT_EQ(at(hidden, 5, &c), TemplateFitOutcome::kRejected);
  EXPECT_EQ(c, start);
  // One corner hidden: a bright block over the top-left fifth of the tag in each direction. The
  // rest of the pattern fits well enough to pass the overall RMS test; the quadrant test rejects.
  SingleTag corner = good;
  const int cx = static_cast<int>(x0 + (x1 - x0) / 5.0),
            cy = static_cast<int>(y0 + (y1 - y0) / 5.0);
  for (int y = static_cast<int>(y0) - 6; y <= cy; ++y) {
    for (int x = static_cast<int>(x0) - 6; x <= cx; ++x) {
      corner.image.pixels[static_cast<std::size_t>(y) * corner.image.width + x] = 210;
    }
  }
  TemplateRefineOptions no_quadrants;
  no_quadrants.max_quadrant_rms_fraction = 1e9;
  no_quadrants.min_corner_rms_ratio = std::numeric_limits<double>::infinity();
  const TagTemplateRefiner overall_only("tag36h11", no_quadrants);
  c = start;
  TemplateRefineStats st;
  EXPECT_EQ(overall_only.RefineDetection(corner.image.pixels.data(), corner.image.width,
                                         corner.image.height, corner.image.width, 5, &c, &st),
            TemplateFitOutcome::kFitted);
  EXPECT_LT(st.rms_dn, 0.12 * (st.white_dn - st.black_dn));
  EXPECT_GT(st.max_quadrant_rms_dn, 2.5 * st.min_quadrant_rms_dn);
  c = start;
  EXPECT_EQ(at(corner, 5, &c), TemplateFitOutcome::kRejected);
  EXPECT_EQ(c, start);
  // Just a corner's tip hidden (a grey disc, as a leg, of 6 % of the tag's width round its
  // first corner): too little of its quadrant for the quadrant test, but the square round that
  // corner is poorly fitted, and the corner check rejects the fit.
  SingleTag tip = good;
  const double radius = 0.06 * (x1 - x0);
  for (int y = static_cast<int>(y0) - 6; y <= static_cast<int>(y1) + 6; ++y) {
    for (int x = static_cast<int>(x0) - 6; x <= static_cast<int>(x1) + 6; ++x) {
      if ((Eigen::Vector2d(x, y) - good.truth[0]).norm() <= radius) {
        tip.image.pixels[static_cast<std::size_t>(y) * tip.image.width + x] = 110;
      }
    }
  }
  TemplateRefineOptions no_corners;
  no_corners.min_corner_rms_ratio = std::numeric_limits<double>::infinity();
  const TagTemplateRefiner quadrants_only("tag36h11", no_corners);
  c = start;
  EXPECT_EQ(quadrants_only.RefineDetection(tip.image.pixels.data(), tip.image.width,
                                           tip.image.height, tip.image.width, 5, &c, &st),
            TemplateFitOutcome::kFitted);
  double tip_error = 0.0;
  for (int k = 0; k < 4; ++k) tip_error = std::max(tip_error, (c[k] - good.truth[k]).norm());
  std::printf(
      "[corner tip] hidden corner tip: corner %.2f px off, corner square RMS %.1f DN "
      "(%.2f × the fit's, %.3f of the contrast)\n",
      tip_error, st.max_corner_rms_dn, st.max_corner_rms_dn / st.rms_dn,
      st.max_corner_rms_dn / (st.white_dn - st.black_dn));
  EXPECT_GT(st.max_corner_rms_dn, 1.8 * st.rms_dn);
  c = start;
  EXPECT_EQ(at(tip, 5, &c), TemplateFitOutcome::kRejected);
  // On the clean tag every corner square fits as well as the rest.
  c = start;
  ASSERT_EQ(refiner.RefineDetection(good.image.pixels.data(), good.image.width, good.image.height,
                                    good.image.width, 5, &c, &st),
            TemplateFitOutcome::kFitted);
  EXPECT_LT(st.max_corner_rms_dn, 1.8 * st.rms_dn);
  TemplateRefineOptions bad_corner;
  bad_corner.min_corner_rms_ratio = 0.5;
  EXPECT_THROW(TagTemplateRefiner("tag36h11", bad_corner), kt::Error);
}

// The rendered walking clip (camera 0, 0.5 s, 12–20 px tags): libapriltag decimation 1, then the
// edge refinement, then the template fit from the edge-refined corners; both scored against the
// exact projections on the same tags.
TEST(TagTemplateRefiner, WalkingClipBeatsEdgeRefinement) {
  kt::testing::ClipOptions o;
  o.seconds = 0.5;
  const RenderedClip clip = kt::testing::RenderClip(o);
  AprilTagOptions ao;
  ao.refine_corners = true;
  const AprilTagDetector det("tag36h11", ao);
  const TagTemplateRefiner refiner("tag36h11");
  ClipScore edges, templ;
  long tags = 0, refined = 0, pixel_sum = 0, iteration_sum = 0;
  double seconds = 0.0;
  for (std::size_t f = 0; f < clip.frames.size(); ++f) {
    const auto& im = clip.frames[f];
    const std::vector<TagDetection> d = det.Detect(im.pixels.data(), im.width, im.height, im.width);
    std::vector<TagDetection> t = d;
    const std::clock_t t0 = std::clock();  // CPU time: the test machine is shared
    for (TagDetection& x : t) {
      TemplateRefineStats st;
      refined +=
          refiner.Refine(im.pixels.data(), im.width, im.height, im.width, x.id, &x.corners, &st)
              ? 1
              : 0;
      pixel_sum += st.pixels;
      iteration_sum += st.iterations;
    }
    seconds += static_cast<double>(std::clock() - t0) / CLOCKS_PER_SEC;
    tags += static_cast<long>(t.size());
    kt::testing::ScoreFrame(clip.truth[f], d, &edges);
    kt::testing::ScoreFrame(clip.truth[f], t, &templ);
  }
  edges = kt::testing::FinishScore(edges);
  templ = kt::testing::FinishScore(templ);
  std::printf(
      "  %ld tags, %ld template-refined (%.3f ms CPU per tag, %.0f px, %.1f iterations)\n  edges:  "
      "  bias (%.4f, %.4f) RMS "
      "%.4f max %.3f px (%ld scored)\n  template: bias (%.4f, %.4f) RMS %.4f max %.3f px (%ld "
      "scored)\n",
      tags, refined, 1e3 * seconds / std::max(1L, tags),
      static_cast<double>(pixel_sum) / std::max(1L, tags),
      static_cast<double>(iteration_sum) / std::max(1L, tags), edges.bias_x, edges.bias_y,
      edges.rms, edges.max_error, edges.detected, templ.bias_x, templ.bias_y, templ.rms,
      templ.max_error, templ.detected);
  EXPECT_EQ(templ.detected, edges.detected);
  EXPECT_EQ(templ.spurious, edges.spurious);
  EXPECT_GT(refined, tags * 9 / 10);
  // Measured: edges bias (0.028, 0.031) RMS 0.285 px; template bias (−0.006, −0.002) RMS 0.044 px,
  // max 0.18 px, every one of the 212 tags refined.
  EXPECT_LE(templ.rms, 0.1);
  EXPECT_LE(std::abs(templ.bias_x), 0.02);
  EXPECT_LE(std::abs(templ.bias_y), 0.02);
}

}  // namespace
}  // namespace kt::vision
