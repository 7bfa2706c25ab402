// libapriltag behind OpenCV's pixel convention: corner order and convention on supersampled
// synthetic tags, the upstream reference corners of real photos, options and errors.
#include "kinetrace/vision/apriltag_detector.h"

#include <apriltag/apriltag.h>
#include <apriltag/common/image_u8.h>
#include <apriltag/tag36h11.h>
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"
#include "tag_image.h"
#include "test_support.h"

namespace kt::vision {
namespace {

using testing::Apply;
using testing::ErrorStats;
using testing::ExpectAccurate;
using testing::FamilyHolder;
using testing::kViews;
using testing::QuadHomography;
using testing::Render;
using testing::Report;
using testing::TagCells;
using testing::Texture;

TEST(TagRender, MatchesLibapriltagsOwnTagImage) {
  FamilyHolder fam;
  for (int id : {0, 1, 17, 586}) {
    const std::vector<std::uint8_t> cells = TagCells(fam.f, id);
    image_u8_t* im = apriltag_to_image(fam.f, id);
    ASSERT_NE(im, nullptr);
    ASSERT_EQ(im->width, fam.f->total_width);
    const int off = (fam.f->total_width - fam.f->width_at_border) / 2;
    const int n = fam.f->width_at_border;
    for (int y = 0; y < im->height; ++y) {
      for (int x = 0; x < im->width; ++x) {
        const int cx = x - off, cy = y - off;
        const bool inside = cx >= 0 && cy >= 0 && cx < n && cy < n;
        const int expect = inside ? cells[cy * n + cx] * 255 : 255;  // white ring outside
        EXPECT_EQ(im->buf[y * im->stride + x], expect) << "id " << id << " cell " << x << "," << y;
      }
    }
    image_u8_destroy(im);
  }
}

// Standalone tags at four rotations (several views each): corner order (corner 0 = top-left of
// the upright tag's black square) and OpenCV's convention, raw libapriltag and refined.
TEST(AprilTagDetector, CornerOrderAndPixelConventionOnSyntheticTags) {
  FamilyHolder fam;
  const int W = 480, Hh = 400;
  const double cell = 1.0 / 8.0;  // black square = 1 × 1 board unit, white around it
  AprilTagOptions raw_options;
  raw_options.refine_corners = false;
  const AprilTagDetector raw("tag36h11", raw_options);
  const AprilTagDetector refined("tag36h11");
  ErrorStats raw_stats, refined_stats;
  for (int view = 0; view < 4 * kViews; ++view) {
    const int turn = view % 4;
    const int id = 5 + view;
    const std::vector<std::uint8_t> cells = TagCells(fam.f, id);
    const Texture tex = [&](double x, double y) -> double {
      const double cx = x / cell, cy = y / cell;
      if (cx >= 0 && cx < 8 && cy >= 0 && cy < 8) {
        return cells[static_cast<int>(cy) * 8 + static_cast<int>(cx)];
      }
      return 1.0;
    };
    // Tag about 160 px, rotated by turn·90° + a view-dependent angle, mild perspective.
    cv::RNG rng(view + 1);
    const double a = turn * M_PI / 2 + rng.uniform(-0.4, 0.4);
    const Eigen::Vector2d ctr(240 + rng.uniform(-3.0, 3.0), 200 + rng.uniform(-3.0, 3.0));
    const Eigen::Vector2d base[4] = {{-80, -80}, {80, -76}, {78, 83}, {-82, 80}};
    std::array<Eigen::Vector2d, 4> q;
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector2d& p = base[k];
      q[k] = ctr + Eigen::Vector2d(std::cos(a) * p.x() - std::sin(a) * p.y(),
                                   std::sin(a) * p.x() + std::cos(a) * p.y());
    }
    const Eigen::Matrix3d H = QuadHomography(1.0, 1.0, q);
    const cv::Mat img = Render(W, Hh, H, tex, 0.8, 2.0, 10 + view);
    for (const AprilTagDetector* det : {&raw, &refined}) {
      const std::vector<TagDetection> tags = det->Detect(img.data, img.cols, img.rows, img.step);
      ASSERT_EQ(tags.size(), 1u) << "view " << view;
      EXPECT_EQ(tags[0].id, id);
      EXPECT_EQ(tags[0].hamming, 0);
      for (int k = 0; k < 4; ++k) {
        const Eigen::Vector2d e = tags[0].corners[k] - q[k];
        EXPECT_LT(e.norm(), 0.25) << "view " << view << " corner " << k;
        (det == &raw ? raw_stats : refined_stats).Add(e);
      }
      EXPECT_LT((tags[0].centre - Apply(H, {0.5, 0.5})).norm(), 0.25);
    }
  }
  const Eigen::Vector2d raw_offset = raw_stats.bias() + Eigen::Vector2d(0.5, 0.5);
  std::printf("  libapriltag raw offset (before our -0.5 px shift): (%+.4f, %+.4f) px\n",
              raw_offset.x(), raw_offset.y());
  Report("standalone tag36h11, raw libapriltag", raw_stats);
  Report("standalone tag36h11, edge-line refined", refined_stats);
  // Raw libapriltag: +0.5 px up to a blur-dependent part (measured 0.03 px at σ 0.8).
  EXPECT_LT(std::abs(raw_stats.bias().x()), 0.06);
  EXPECT_LT(std::abs(raw_stats.bias().y()), 0.06);
  ExpectAccurate(refined_stats);
}

// ---------------------------------------------------------------------------------------------
// Real photos.

struct RefTag {
  std::array<Eigen::Vector2d, 4> p;  // libapriltag order and convention
};

std::vector<RefTag> ReadReference(const std::string& path) {
  std::ifstream in(path);
  std::vector<RefTag> out;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    RefTag t;
    int id = -1;
    double v[8];
    const int got = std::sscanf(line.c_str(), "%d, (%lf %lf), (%lf %lf), (%lf %lf), (%lf %lf)", &id,
                                &v[0], &v[1], &v[2], &v[3], &v[4], &v[5], &v[6], &v[7]);
    if (got != 9) continue;
    for (int k = 0; k < 4; ++k) t.p[k] = Eigen::Vector2d(v[2 * k], v[2 * k + 1]);
    out.push_back(t);
  }
  return out;
}

TEST(AprilTagDetector, ReproducesUpstreamReferenceCorners) {
  const std::string dir = testing::SharedData("camera/apriltag_tag36h11_photos");
  AprilTagOptions raw;
  raw.refine_corners = false;  // the references are libapriltag's own corners
  AprilTagDetector det("tag36h11", raw);
  int files = 0, matched = 0;
  double worst = 0.0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.path().extension() != ".jpg") continue;
    std::filesystem::path txt = e.path();
    txt.replace_extension(".txt");
    const std::vector<RefTag> ref = ReadReference(txt.string());
    ASSERT_FALSE(ref.empty()) << txt;
    const cv::Mat img = cv::imread(e.path().string(), cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(img.empty());
    const std::vector<TagDetection> tags = det.Detect(img.data, img.cols, img.rows, img.step);
    EXPECT_EQ(tags.size(), ref.size()) << e.path();
    ++files;
    for (const RefTag& r : ref) {
      // Documented mapping: ours[k] = libapriltag p[3 − k] − (0.5, 0.5).
      double best = 1e9;
      for (const TagDetection& t : tags) {
        double m = 0.0;
        for (int k = 0; k < 4; ++k) {
          m = std::max(m, (t.corners[k] - (r.p[3 - k] - Eigen::Vector2d(0.5, 0.5))).norm());
        }
        best = std::min(best, m);
      }
      EXPECT_LT(best, 0.25) << e.path();
      if (best < 0.25) ++matched;
      worst = std::max(worst, best);
    }
  }
  EXPECT_EQ(files, 3);
  std::printf("  upstream photos: %d reference tags matched, worst corner %.4f px\n", matched,
              worst);
  EXPECT_EQ(matched, 47);
}

TEST(AprilTagDetector, UnknownFamilyAndBadOptionsThrow) {
  EXPECT_THROW(AprilTagDetector("tag99h99"), Error);
  AprilTagOptions bad;
  bad.quad_decimate = 0.5;
  EXPECT_THROW(AprilTagDetector("tag36h11", bad), Error);
  AprilTagDetector det("tag36h11");
  EXPECT_TRUE(det.Detect(nullptr, 0, 0, 0).empty());
  EXPECT_THROW(det.Detect(nullptr, 10, 10, 10), Error);
  AprilTagDetector moved = std::move(det);
  EXPECT_EQ(moved.family(), "tag36h11");
}

// A 400 × 360 image of one tag's 8 × 8 cells (1 = white) on the quad kTagQuad (blur 0.8 px,
// noise 2 DN, seed 3).
const std::array<Eigen::Vector2d, 4> kTagQuad = {
    Eigen::Vector2d(150.3, 120.8), {271.6, 126.1}, {266.2, 244.7}, {146.9, 239.4}};

cv::Mat RenderTagCells(const std::vector<std::uint8_t>& cells) {
  const double cell = 1.0 / 8.0;
  const Texture tex = [&](double x, double y) -> double {
    const double cx = x / cell, cy = y / cell;
    if (cx >= 0 && cx < 8 && cy >= 0 && cy < 8) {
      return cells[static_cast<int>(cy) * 8 + static_cast<int>(cx)];
    }
    return 1.0;
  };
  return Render(400, 360, QuadHomography(1.0, 1.0, kTagQuad), tex, 0.8, 2.0, 3);
}

// The quad-threshold options reach libapriltag: on a tag of contrast ≈ 200 DN, min_white_black_diff
// 40 gives the default's detection bit for bit, 255 (no tile can pass) finds nothing; a
// set_quad_decimate(2) detector finds the tag like one constructed with decimation 2.
TEST(AprilTagDetector, QuadThresholdOptionsAndDecimationSetter) {
  FamilyHolder fam;
  const std::vector<std::uint8_t> cells = TagCells(fam.f, 17);
  const std::array<Eigen::Vector2d, 4>& q = kTagQuad;
  const cv::Mat img = RenderTagCells(cells);
  const AprilTagDetector plain("tag36h11");
  AprilTagOptions o;
  o.min_white_black_diff = 40;
  const AprilTagDetector tuned("tag36h11", o);
  o.min_white_black_diff = 255;
  const AprilTagDetector blind("tag36h11", o);
  const std::vector<TagDetection> a = plain.Detect(img.data, img.cols, img.rows, img.step);
  const std::vector<TagDetection> b = tuned.Detect(img.data, img.cols, img.rows, img.step);
  ASSERT_EQ(a.size(), 1u);
  ASSERT_EQ(b.size(), 1u);
  EXPECT_EQ(a[0].id, 17);
  EXPECT_EQ(b[0].id, 17);
  for (int k = 0; k < 4; ++k) {
    EXPECT_EQ(a[0].corners[k], b[0].corners[k]);
    EXPECT_LT((a[0].corners[k] - q[k]).norm(), 0.1);
  }
  EXPECT_TRUE(blind.Detect(img.data, img.cols, img.rows, img.step).empty());

  AprilTagOptions d2;
  d2.quad_decimate = 2.0;
  const AprilTagDetector built2("tag36h11", d2);
  AprilTagDetector set2("tag36h11");
  set2.set_quad_decimate(2.0);
  EXPECT_EQ(set2.options().quad_decimate, 2.0);
  const std::vector<TagDetection> c = built2.Detect(img.data, img.cols, img.rows, img.step);
  const std::vector<TagDetection> d = set2.Detect(img.data, img.cols, img.rows, img.step);
  ASSERT_EQ(c.size(), 1u);
  ASSERT_EQ(d.size(), 1u);
  for (int k = 0; k < 4; ++k) EXPECT_EQ(c[0].corners[k], d[0].corners[k]);

  EXPECT_THROW(set2.set_quad_decimate(0.5), Error);
  EXPECT_THROW(set2.set_quad_decimate(std::nan("")), Error);
  AprilTagOptions bad;
  bad.min_white_black_diff = 256;
  EXPECT_THROW(AprilTagDetector("tag36h11", bad), Error);
  bad.min_white_black_diff = -1;
  EXPECT_THROW(AprilTagDetector("tag36h11", bad), Error);
  bad = {};
  bad.min_cluster_pixels = -1;
  EXPECT_THROW(AprilTagDetector("tag36h11", bad), Error);
  AprilTagDetector moved = std::move(set2);
  EXPECT_THROW(set2.set_quad_decimate(1.0), Error);  // NOLINT(bugprone-use-after-move)
}

// max_bits_corrected reaches libapriltag: a tag with one data cell flipped decodes (hamming 1)
// at the default 2 and is rejected at 0; values outside 0…3 throw.
TEST(AprilTagDetector, MaxBitsCorrected) {
  FamilyHolder fam;
  std::vector<std::uint8_t> cells = TagCells(fam.f, 17);
  cells[3 * 8 + 4] ^= 1;  // a data cell (the border ring is cells 0 and 7)
  const cv::Mat img = RenderTagCells(cells);
  const std::vector<TagDetection> a =
      AprilTagDetector("tag36h11").Detect(img.data, img.cols, img.rows, img.step);
  ASSERT_EQ(a.size(), 1u);
  EXPECT_EQ(a[0].id, 17);
  EXPECT_EQ(a[0].hamming, 1);
  AprilTagOptions exact;
  exact.max_bits_corrected = 0;
  EXPECT_TRUE(
      AprilTagDetector("tag36h11", exact).Detect(img.data, img.cols, img.rows, img.step).empty());
  for (int bad : {-1, 4}) {
    AprilTagOptions o;
    o.max_bits_corrected = bad;
    EXPECT_THROW(AprilTagDetector("tag36h11", o), Error) << bad;
  }
}

}  // namespace
}  // namespace kt::vision
