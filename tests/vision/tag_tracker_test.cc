// TagTracker and DetectTagsInRegion on rendered footage, scored against the exact projections
// (synthetic::ComputeProjections) and against plain libapriltag at decimation 1.
#include "kinetrace/vision/tag_tracker.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <set>
#include <utility>

#include "kinetrace/core/error.h"
#include "kinetrace/synthetic/planar_object.h"
#include "kinetrace/synthetic/render.h"
#include "kinetrace/synthetic/tag_texture.h"
#include "kinetrace/vision/tag_template_refine.h"
#include "rendered_clip.h"

namespace kt::vision {
namespace {

using kt::testing::ClipScore;
using kt::testing::RenderedClip;

AprilTagOptions Plain(double decimate, bool refine, double sharpening = 0.0) {
  AprilTagOptions o;
  o.quad_decimate = decimate;
  o.refine_corners = refine;
  o.sharpening = sharpening;
  return o;
}

// Camera 0 of the walking scene, 0.5 s at 60 fps (30 frames, 12–20 px tags, textured backdrop).
const RenderedClip& WalkClip() {
  static const RenderedClip clip = [] {
    kt::testing::ClipOptions o;
    o.seconds = 0.5;
    return kt::testing::RenderClip(o);
  }();
  return clip;
}

using Detections = std::vector<std::vector<TagDetection>>;

Detections RunPlain(const RenderedClip& clip, double decimate) {
  const AprilTagDetector det("tag36h11", Plain(decimate, true));
  Detections out;
  for (const auto& im : clip.frames) {
    out.push_back(det.Detect(im.pixels.data(), im.width, im.height, im.width));
  }
  return out;
}

Detections RunTracker(const RenderedClip& clip, const TagTrackerOptions& o = {},
                      TagTracker::Stats* stats = nullptr) {
  TagTracker tracker("tag36h11", o);
  Detections out;
  for (const auto& im : clip.frames) {
    out.push_back(tracker.Track(im.pixels.data(), im.width, im.height, im.width));
  }
  if (stats) *stats = tracker.stats();
  return out;
}

ClipScore Score(const RenderedClip& clip, const Detections& d) {
  ClipScore s;
  for (std::size_t f = 0; f < d.size(); ++f) kt::testing::ScoreFrame(clip.truth[f], d[f], &s);
  return kt::testing::FinishScore(s);
}

std::set<int> Ids(const std::vector<TagDetection>& d) {
  std::set<int> ids;
  for (const auto& t : d) ids.insert(t.id);
  return ids;
}

TEST(AlignRect, GrowsToTheGridAndClips) {
  const PixelRect r = AlignRect({13, 7, 50, 41}, 8, 100, 60);
  EXPECT_EQ(r.x0, 8);
  EXPECT_EQ(r.y0, 0);
  EXPECT_EQ(r.x1, 56);
  EXPECT_EQ(r.y1, 48);
  const PixelRect c = AlignRect({-13, -3, 130, 61}, 8, 100, 60);
  EXPECT_EQ(c.x0, 0);
  EXPECT_EQ(c.y0, 0);
  EXPECT_EQ(c.x1, 100);
  EXPECT_EQ(c.y1, 60);
  EXPECT_TRUE(AlignRect({120, 0, 140, 10}, 8, 100, 60).empty());
}

// A region requested at odd offsets gives the full frame's corners (raw and refined) at
// decimation 1 and 2: the +0.5 px conventions and the crop origin cancel exactly, up to
// libapriltag's float32 coordinates (one float ulp: 4e-6 px at 64–128 px, 6e-5 px at 1280 px —
// the crop's coordinates round differently from the frame's). Bound: 2 float ulps of the
// coordinate; measured mean 3.8e-6 px, max 1.5e-5 px (≤ 1 ulp). The same with the sharpened
// passes (the region sharpened from the whole frame).
TEST(DetectTagsInRegion, OddOffsetRegionEqualsFullFrame) {
  const RenderedClip& clip = WalkClip();
  const auto& im = clip.frames[0];
  double sum_diff = 0.0, max_diff = 0.0;
  long n_diff = 0;
  for (const auto& [dec, sharpening] :
       {std::pair{1.0, 0.0}, std::pair{2.0, 0.0}, std::pair{1.0, 3.0}, std::pair{2.0, 3.0}}) {
    const AprilTagDetector det("tag36h11", Plain(dec, false, sharpening));
    const auto full = det.Detect(im.pixels.data(), im.width, im.height, im.width);
    ASSERT_GE(full.size(), dec == 1.0 ? 5u : 3u);
    for (const TagDetection& t : full) {
      double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
      for (const auto& c : t.corners) {
        x0 = std::min(x0, c.x());
        y0 = std::min(y0, c.y());
        x1 = std::max(x1, c.x());
        y1 = std::max(y1, c.y());
      }
      // Odd origin and odd size.
      const PixelRect roi{(static_cast<int>(x0) - 21) | 1, (static_cast<int>(y0) - 19) | 1,
                          (static_cast<int>(x1) + 23) | 1, (static_cast<int>(y1) + 17) | 1};
      std::array<Eigen::Vector2d, 4> refined = t.corners;
      const bool refined_ok = RefineTagCorners(im.pixels.data(), im.width, im.height, im.width,
                                               det.cells_across(), &refined);
      for (const bool refine : {false, true}) {
        const auto in_roi =
            DetectTagsInRegion(det, im.pixels.data(), im.width, im.height, im.width, roi, refine);
        const auto it = std::find_if(in_roi.begin(), in_roi.end(),
                                     [&](const TagDetection& d) { return d.id == t.id; });
        ASSERT_NE(it, in_roi.end()) << "tag " << t.id << " decimate " << dec;
        const auto& expected = refine && refined_ok ? refined : t.corners;
        for (int k = 0; k < 4; ++k) {
          for (int a = 0; a < 2; ++a) {
            const double ulp = std::ldexp(1.0, -23) * std::max(64.0, std::abs(expected[k][a]));
            EXPECT_NEAR(it->corners[k][a], expected[k][a], 2 * ulp) << t.id << " corner " << k;
            sum_diff += std::abs(it->corners[k][a] - expected[k][a]);
            max_diff = std::max(max_diff, std::abs(it->corners[k][a] - expected[k][a]));
            ++n_diff;
          }
        }
        EXPECT_LT((it->centre - t.centre).norm(), 1e-4);
      }
    }
  }
  ASSERT_GT(n_diff, 0);
  std::printf("  region vs full frame: mean |Δ| %.2e px, max %.2e px over %ld coordinates\n",
              sum_diff / n_diff, max_diff, n_diff);
}

// Tracking vs plain libapriltag on the walking clip (all tags moving; tags 12–20 px).
TEST(TagTracker, WalkingClipRecallAndAccuracy) {
  const RenderedClip& clip = WalkClip();
  const Detections d1 = RunPlain(clip, 1.0);
  const Detections d2 = RunPlain(clip, 2.0);
  TagTracker::Stats st;
  const Detections tr = RunTracker(clip, {}, &st);
  const ClipScore s1 = Score(clip, d1), s2 = Score(clip, d2), st_score = Score(clip, tr);
  std::printf(
      "  truth-visible %ld; found: decimate 1 %ld, decimate 2 %ld, tracker %ld (%ld full-frame "
      "passes, %ld regions)\n  corner bias/RMS px: decimate 1 (%.3f, %.3f)/%.3f, tracker "
      "(%.3f, %.3f)/%.3f\n",
      s1.visible, s1.detected, s2.detected, st_score.detected, st.full_frame_passes, st.regions,
      s1.bias_x, s1.bias_y, s1.rms, st_score.bias_x, st_score.bias_y, st_score.rms);
  // By default most tags between full-frame passes are found by the pattern fit at the
  // prediction (fit_predicted); without it, libapriltag searches every region each frame.
  TagTrackerOptions regions;
  regions.fit_predicted = false;
  regions.region_search_interval = 1;
  TagTracker::Stats st_regions;
  const Detections tr_regions = RunTracker(clip, regions, &st_regions);
  std::printf("  %ld tags found by fitting at the predicted corners; regions only: %ld found\n",
              st.fitted, Score(clip, tr_regions).detected);
  EXPECT_GT(st.fitted, 100);
  EXPECT_EQ(st_regions.fitted, 0);
  EXPECT_GE(Score(clip, tr_regions).detected, s2.detected);
  // The fits save at least a quarter of the region pixels (measured: 31 %; 265 tags tracked of
  // 420 visible, with the sharpened passes finding small tags that then need more searches).
  EXPECT_LT(st.region_pixels, st_regions.region_pixels * 3 / 4);
  EXPECT_EQ(st_score.spurious, 0);
  EXPECT_EQ(st.frames, static_cast<long>(clip.frames.size()));
  EXPECT_GE(st_score.detected, s2.detected);
  // Once found, a tag is not lost while decimation 1 still finds it: every tag of frame f − 1's
  // output that decimation 1 finds in frame f is in the tracker's output of frame f.
  long continued = 0;
  for (std::size_t f = 1; f < tr.size(); ++f) {
    const std::set<int> prev = Ids(tr[f - 1]), now = Ids(tr[f]);
    for (int id : Ids(d1[f])) {
      if (!prev.count(id)) continue;
      ++continued;
      EXPECT_TRUE(now.count(id)) << "tag " << id << " lost in frame " << f;
    }
  }
  EXPECT_GT(continued, 100);
  // At least the corner accuracy of full-frame decimation 1 with the edge refinement (RMS 0.285
  // px, bias ≤ 0.04 px — that refinement's limit on tags of 12–20 px); the tracker adds the
  // whole-pattern fit (TagTrackerOptions::template_refine). Over the tags decimation 1 finds too:
  // measured RMS 0.05 px, bias ≤ 0.006 px; over all it finds (sharpened passes and the pattern
  // search add smaller, more oblique tags), RMS 0.10 px.
  Detections common(tr.size());
  for (std::size_t f = 0; f < tr.size(); ++f) {
    const std::set<int> plain = Ids(d1[f]);
    for (const TagDetection& t : tr[f]) {
      if (plain.count(t.id)) common[f].push_back(t);
    }
  }
  const ClipScore sc = Score(clip, common);
  std::printf("  tracker over decimation 1's tags: %ld, bias (%.3f, %.3f), RMS %.3f px\n",
              sc.detected, sc.bias_x, sc.bias_y, sc.rms);
  EXPECT_GT(sc.detected, 180);
  EXPECT_LT(sc.rms, 0.07);
  EXPECT_LT(std::abs(sc.bias_x), 0.02);
  EXPECT_LT(std::abs(sc.bias_y), 0.02);
  EXPECT_LT(st_score.rms, s1.rms + 0.03);
  EXPECT_LT(st_score.rms, 0.15);
  EXPECT_LT(std::abs(st_score.bias_x), 0.02);
  EXPECT_LT(std::abs(st_score.bias_y), 0.02);
}

// Plain decimation 1 (edge-refined) with the rule the tracker and ReconstructSession share: a
// detection whose pattern fit ran and was rejected is dropped.
Detections RunPlainAccepted(const RenderedClip& clip) {
  const TagTemplateRefiner refiner("tag36h11");
  Detections d = RunPlain(clip, 1.0);
  for (std::size_t f = 0; f < d.size(); ++f) {
    const auto& im = clip.frames[f];
    std::vector<TagDetection> kept;
    for (TagDetection t : d[f]) {
      if (refiner.RefineDetection(im.pixels.data(), im.width, im.height, im.width, t.id,
                                  &t.corners) != TemplateFitOutcome::kRejected) {
        kept.push_back(t);
      }
    }
    d[f] = std::move(kept);
  }
  return d;
}

// Tags that come into view between full-frame passes (on this clip: the feet and a torso tag,
// turning or coming from behind the other leg, 30–85 px from a tracked tag) are found in the
// frame they appear: with the defaults (a full-frame pass every 30 frames, regions of 3 tag edges
// round the tracked tags, each searched every third frame, staggered) the tracker finds every
// (frame, tag) that plain decimation 1 finds and keeps. The previous defaults (a pass every 10
// frames, regions of 0.35 tag edges, libapriltag on the unsharpened image) missed 8 of them here
// (tags 10 and 18, frames 2–9 and 17–19).
TEST(TagTracker, FindsEveryTagDecimate1FindsOnTheWalkingClip) {
  const RenderedClip& clip = WalkClip();
  const Detections d1 = RunPlainAccepted(clip);
  TagTracker::Stats st;
  const Detections tr = RunTracker(clip, {}, &st);
  ASSERT_EQ(tr.size(), d1.size());
  long in_d1 = 0, missed = 0;
  for (std::size_t f = 0; f < tr.size(); ++f) {
    const std::set<int> ids = Ids(tr[f]);
    for (int id : Ids(d1[f])) {
      ++in_d1;
      if (!ids.count(id)) {
        ++missed;
        ADD_FAILURE() << "frame " << f << " tag " << id;
      }
    }
  }
  std::printf("  %ld (frame, tag) of decimation 1, %ld missed; %ld full-frame passes\n", in_d1,
              missed, st.full_frame_passes);
  EXPECT_GT(in_d1, 200);
  EXPECT_EQ(st.full_frame_passes, 1);  // every tag after frame 0 found by the regions
  TagTrackerOptions old;
  old.redetect_interval = 10;
  old.roi_padding_fraction = 0.35;
  old.fit_predicted = true;
  old.region_search_interval = 1;
  old.sharpening = 0.0;
  const Detections tr_old = RunTracker(clip, old);
  long missed_old = 0;
  for (std::size_t f = 0; f < tr_old.size(); ++f) {
    const std::set<int> ids = Ids(tr_old[f]);
    for (int id : Ids(d1[f])) missed_old += ids.count(id) ? 0 : 1;
  }
  EXPECT_GT(missed_old, 0);  // the clip does test the appearing tags
}

// The tracker's corners carry no camera-wide bias: on camera 1 of the walking scene (the camera
// the decision stage once flagged on the demo trial) the mean signed corner error against the
// exact projections is within 0.02 px on both axes, and matches full-frame detection with the
// same refinement (decimation 1, edge refinement, pattern fit) to 0.005 px.
TEST(TagTracker, NoMeanCornerErrorOnAnotherCamera) {
  kt::testing::ClipOptions co;
  co.camera = 1;
  co.seconds = 0.5;
  const RenderedClip clip = kt::testing::RenderClip(co);
  const Detections tr = RunTracker(clip);
  Detections full = RunPlainAccepted(clip);
  const TagTemplateRefiner refiner("tag36h11");
  for (std::size_t f = 0; f < full.size(); ++f) {
    const auto& im = clip.frames[f];
    for (TagDetection& t : full[f]) {
      refiner.Refine(im.pixels.data(), im.width, im.height, im.width, t.id, &t.corners);
    }
  }
  const ClipScore s = Score(clip, tr), sf = Score(clip, full);
  EXPECT_GT(s.detected, 100);
  EXPECT_GE(s.detected, sf.detected);
  // Every detection is of a real tag and accurate, also one partly hidden (which the score counts
  // as spurious: the fit at the prediction keeps a tag with one corner just hidden when its
  // pattern still fits, as a 0.2 px detection of tag 6 here).
  EXPECT_LE(s.spurious, sf.spurious + 2);
  for (std::size_t f = 0; f < tr.size(); ++f) {
    for (const TagDetection& d : tr[f]) {
      const auto it = clip.truth[f].find(d.id);
      ASSERT_NE(it, clip.truth[f].end()) << "frame " << f << " tag " << d.id;
      for (int k = 0; k < 4; ++k) {
        EXPECT_LT((d.corners[k] - it->second.corners[k]).norm(), 0.5)
            << "frame " << f << " tag " << d.id << " corner " << k;
      }
    }
  }
  EXPECT_LE(std::abs(s.bias_x), 0.02);
  EXPECT_LE(std::abs(s.bias_y), 0.02);
  EXPECT_NEAR(s.bias_x, sf.bias_x, 0.005);
  EXPECT_NEAR(s.bias_y, sf.bias_y, 0.005);
  EXPECT_LE(s.rms, 0.1);
}

// With a full-frame decimation-1 pass in every frame the tracker finds at least what
// decimation 1 finds, frame by frame (regions only add tags).
TEST(TagTracker, EveryFrameRedetectionContainsDecimate1) {
  const RenderedClip& clip = WalkClip();
  const Detections d1 = RunPlain(clip, 1.0);
  TagTrackerOptions o;
  o.redetect_interval = 1;
  o.full_frame_decimate = 1.0;
  const Detections tr = RunTracker(clip, o);
  for (std::size_t f = 0; f < tr.size(); ++f) {
    const std::set<int> ids = Ids(tr[f]);
    for (int id : Ids(d1[f])) EXPECT_TRUE(ids.count(id)) << "frame " << f << " tag " << id;
  }
}

TEST(TagTracker, DeterministicAndOrderedById) {
  const RenderedClip& clip = WalkClip();
  const Detections a = RunTracker(clip), b = RunTracker(clip);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t f = 0; f < a.size(); ++f) {
    ASSERT_EQ(a[f].size(), b[f].size());
    for (std::size_t i = 0; i < a[f].size(); ++i) {
      EXPECT_EQ(a[f][i].id, b[f][i].id);
      if (i > 0) {
        EXPECT_LT(a[f][i - 1].id, a[f][i].id);
      }
      for (int k = 0; k < 4; ++k) EXPECT_EQ(a[f][i].corners[k], b[f][i].corners[k]);
    }
  }
}

// Every tag hidden in camera 0 for 0.10–0.20 s (frames 6–12): the tracker reports nothing
// there. Without the pattern search it drops the tracks and finds the tags again — as new tags —
// by the next full-frame pass; with it (the default: tracks kept 10 frames) the pattern search
// finds them in the first frame they are back, at their corners.
TEST(TagTracker, RecoversTagsAfterOcclusion) {
  kt::testing::ClipOptions co;
  co.seconds = 0.5;
  co.faults.push_back(synthetic::ParseFault("camera=0,occlude=0.095,0.205"));
  const RenderedClip clip = kt::testing::RenderClip(co);
  const Detections d1 = RunPlain(clip, 1.0);
  TagTrackerOptions o;
  o.redetect_interval = 10;
  o.pattern_search_frames = 0;
  TagTracker::Stats st;
  const Detections tr = RunTracker(clip, o, &st);
  ASSERT_EQ(tr.size(), 30u);
  EXPECT_GE(tr[5].size(), 3u);
  for (int f = 6; f <= 12; ++f) {
    EXPECT_TRUE(d1[f].empty()) << f;
    EXPECT_TRUE(tr[f].empty()) << f;
  }
  EXPECT_GE(st.lost, static_cast<long>(tr[5].size()));
  // Frames 13…19 only keep searching (tracks dropped); frame 20 is a full-frame pass.
  EXPECT_GE(tr[20].size(), 3u);
  ClipScore after;
  for (std::size_t f = 20; f < tr.size(); ++f)
    kt::testing::ScoreFrame(clip.truth[f], tr[f], &after);
  after = kt::testing::FinishScore(after);
  EXPECT_EQ(after.spurious, 0);
  // From the pass on, the tags tracked again are not lost while decimation 1 sees them.
  for (std::size_t f = 21; f < tr.size(); ++f) {
    const std::set<int> prev = Ids(tr[f - 1]), now = Ids(tr[f]);
    for (int id : Ids(d1[f])) {
      if (prev.count(id)) {
        EXPECT_TRUE(now.count(id)) << "tag " << id << " frame " << f;
      }
    }
  }
  // The pattern search: nothing while hidden, the tags of frame 5 that decimation 1 sees in
  // frame 13 found there, none spurious.
  o.pattern_search_frames = 10;
  TagTracker::Stats st_search;
  const Detections ts = RunTracker(clip, o, &st_search);
  for (int f = 6; f <= 12; ++f) EXPECT_TRUE(ts[f].empty()) << f;
  long back = 0;
  const std::set<int> before = Ids(ts[5]), at13 = Ids(ts[13]);
  for (int id : Ids(d1[13])) {
    if (!before.count(id)) continue;
    ++back;
    EXPECT_TRUE(at13.count(id)) << "tag " << id;
  }
  EXPECT_GE(back, 3);
  EXPECT_GE(st_search.searched, back);
  ClipScore early, late;
  for (std::size_t f = 13; f < ts.size(); ++f)
    kt::testing::ScoreFrame(clip.truth[f], ts[f], f < 20 ? &early : &late);
  early = kt::testing::FinishScore(early);
  late = kt::testing::FinishScore(late);
  std::printf(
      "  after the occlusion, frames 20–29: %ld tags at RMS %.3f px without the search, %ld at "
      "%.3f px with it; frames 13–19 (search only): %ld at %.3f px, worst %.3f px\n",
      after.detected, after.rms, late.detected, late.rms, early.detected, early.rms,
      early.max_error);
  EXPECT_EQ(early.spurious + late.spurious, 0);
  EXPECT_GE(late.detected, after.detected);
  EXPECT_LT(late.rms, after.rms + 0.03);
  EXPECT_LT(early.rms, 0.15);
}

// One segment's tags hidden (the others stay tracked); redetect_on_loss triggers a full-frame
// pass right after the loss.
TEST(TagTracker, SegmentOcclusionWithRedetectOnLoss) {
  kt::testing::ClipOptions co;
  co.seconds = 0.35;
  co.faults.push_back(synthetic::ParseFault("camera=0,occlude=0.095,0.205,segment=pelvis"));
  const RenderedClip clip = kt::testing::RenderClip(co);
  const Detections d1 = RunPlain(clip, 1.0);
  TagTrackerOptions o;
  o.redetect_interval = 100;
  o.redetect_on_loss = true;
  TagTracker::Stats st;
  const Detections tr = RunTracker(clip, o, &st);
  // The first frame and the frames after the losses (hidden at frame 6, reappearing at 13).
  EXPECT_GE(st.full_frame_passes, 2);
  EXPECT_LE(st.full_frame_passes, 8);
  const ClipScore s = Score(clip, tr), s1 = Score(clip, d1);
  EXPECT_EQ(s.spurious, 0);
  std::printf("  segment occlusion: tracker %ld, decimate 1 %ld of %ld, %ld full-frame passes\n",
              s.detected, s1.detected, s1.visible, st.full_frame_passes);
  EXPECT_GE(s.detected, s1.detected * 2 / 3);
}

// TagTrackerOptions::template_fit reaches every whole-pattern fit the tracker runs: with a
// residual bound no fit meets (and no tag too small to fit), every fit is rejected, so no tag is
// found by fitting at the prediction or by the pattern search and every detection is dropped;
// the defaults find tags on every frame. Options the fit refuses are refused by the tracker.
TEST(TagTracker, TemplateFitOptionsReachTheFits) {
  const RenderedClip& clip = WalkClip();
  TagTracker::Stats st_default;
  const Detections found = RunTracker(clip, {}, &st_default);
  long found_tags = 0;
  for (const auto& f : found) found_tags += static_cast<long>(f.size());
  EXPECT_GT(found_tags, 100);
  EXPECT_GT(st_default.fitted, 0);
  TagTrackerOptions o;
  o.template_fit.max_rms_fraction = 1e-9;
  o.template_fit.min_edge_px = 0.0;
  TagTracker::Stats st;
  const Detections none = RunTracker(clip, o, &st);
  ASSERT_EQ(none.size(), clip.frames.size());
  for (std::size_t f = 0; f < none.size(); ++f) EXPECT_TRUE(none[f].empty()) << "frame " << f;
  EXPECT_EQ(st.fitted, 0);
  EXPECT_EQ(st.searched, 0);
  EXPECT_GT(st.full_frame_passes + st.regions, 0);  // libapriltag still ran
  // Without the whole-pattern fit the options are unused.
  o.template_refine = false;
  const Detections edges = RunTracker(clip, o);
  long edge_tags = 0;
  for (const auto& f : edges) edge_tags += static_cast<long>(f.size());
  EXPECT_GT(edge_tags, 100);
  o = {};
  o.template_fit.max_iterations = 0;
  EXPECT_THROW(TagTracker("tag36h11", o), kt::Error);
  o.template_refine = false;
  EXPECT_NO_THROW(TagTracker("tag36h11", o));
}

// A tag crossing the image at 20 px per frame with an exposure of 0.3 of the frame interval (a
// 6 px smear, rendered continuous): the tracker gives its fits the track's motion, so from the
// second frame on its corners are those of the exposure's middle; without fit_motion_blur they
// slide along the smear.
TEST(TagTracker, FastTagsAreFittedWithTheirSmear) {
  const Camera cam("c", 960, 540, 900.0, 900.0, 479.5, 269.5, 0.0,
                   DistortionModel::kRadialTangential, {0.0, 0.0, 0.0, 0.0});
  const synthetic::Renderer renderer(cam, 1);
  const synthetic::TagPattern pattern = synthetic::MakeTagPattern("tag36h11", 7);
  const Eigen::Matrix3d R = (Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()))
                                .toRotationMatrix();
  const double depth = 2.0, size = 0.08;
  const Eigen::Vector3d step = depth / cam.fx() * Eigen::Vector3d(16.0, 12.0, 0.0);  // 20 px
  std::vector<synthetic::GrayImage> frames;
  std::vector<std::array<Eigen::Vector2d, 4>> truth;
  for (int f = 0; f < 8; ++f) {
    const Eigen::Vector3d t = Eigen::Vector3d(-0.35, -0.2, depth) + f * step;
    constexpr int kSubs = 31;
    std::vector<std::vector<synthetic::PlanarObject>> exposures;
    for (int k = 0; k < kSubs; ++k) {
      const double u = 0.3 * ((k + 0.5) / kSubs - 0.5);
      exposures.push_back({synthetic::MakeTagObject(pattern, size, R, t + u * step)});
    }
    synthetic::RenderOptions ro;
    ro.supersampling = 4;
    ro.blur_sigma_px = 0.7;
    ro.noise_sigma_dn = 2.0;
    ro.seed = 100 + f;
    frames.push_back(renderer.RenderMotionBlurred(exposures, ro));
    const auto world = synthetic::TagCornersWorld(size, R, t);
    std::array<Eigen::Vector2d, 4> c;
    for (int k = 0; k < 4; ++k) c[k] = *cam.Project(world[k]);
    truth.push_back(c);
  }
  const auto run = [&](bool smear, int* found) {
    TagTrackerOptions o;
    o.template_fit.fit_motion_blur = smear;
    TagTracker tracker("tag36h11", o);
    double sum2 = 0.0;
    int n = 0;
    *found = 0;
    for (int f = 0; f < 8; ++f) {
      const auto& img = frames[f];
      const auto dets = tracker.Track(img.pixels.data(), img.width, img.height, img.width);
      for (const auto& d : dets) {
        if (d.id != 7 || f < 2) continue;
        ++*found;
        for (int k = 0; k < 4; ++k) sum2 += (d.corners[k] - truth[f][k]).squaredNorm();
        n += 4;
      }
    }
    return n > 0 ? std::sqrt(sum2 / n) : 0.0;
  };
  int found_smear = 0, found_iso = 0;
  const double rms_smear = run(true, &found_smear), rms_iso = run(false, &found_iso);
  std::printf(
      "  frames 2-7: with the smear %d found, RMS %.3f px; isotropic %d found, RMS %.3f px\n",
      found_smear, rms_smear, found_iso, rms_iso);
  EXPECT_EQ(found_smear, 6);
  EXPECT_LT(rms_smear, 0.06);
  if (found_iso > 0) {
    EXPECT_GT(rms_iso, 2.0 * rms_smear);
  }
}

TEST(TagTracker, RejectsBadOptionsAndInput) {
  TagTrackerOptions o;
  o.redetect_interval = 0;
  EXPECT_THROW(TagTracker("tag36h11", o), kt::Error);
  o = {};
  o.full_frame_decimate = 0.5;
  EXPECT_THROW(TagTracker("tag36h11", o), kt::Error);
  o = {};
  o.roi_padding_px = -1;
  EXPECT_THROW(TagTracker("tag36h11", o), kt::Error);
  o = {};
  o.region_search_interval = 0;
  EXPECT_THROW(TagTracker("tag36h11", o), kt::Error);
  o = {};
  o.min_white_black_diff = 256;
  EXPECT_THROW(TagTracker("tag36h11", o), kt::Error);
  EXPECT_THROW(TagTracker("tag99h99"), kt::Error);
  TagTracker t("tag36h11");
  EXPECT_THROW(t.Track(nullptr, 10, 10, 10), kt::Error);
  std::vector<std::uint8_t> px(100, 128);
  EXPECT_THROW(t.Track(px.data(), 10, 10, 5), kt::Error);
  EXPECT_TRUE(t.Track(px.data(), 10, 10, 10).empty());
  EXPECT_TRUE(t.Track(px.data(), 0, 0, 0).empty());
}

}  // namespace
}  // namespace kt::vision
