// Frame-to-frame AprilTag tracking for video: a full-frame libapriltag detection every
// `redetect_interval` frames; in between, each tag seen in the previous frame is first fitted at
// its predicted corners (RefineTagCorners, then the whole-pattern fit
// TagTemplateRefiner, whose residual check rejects a wrong or absent tag), and libapriltag
// runs on small regions of interest around the predicted quads (of the tags the fit did not
// find, and every region_search_interval frames of the others, which finds new tags near them);
// every detection gets the full-resolution corner refinement (edges, then the pattern fit).
//
// Measured (bench/detect_bench.cc BM_DetectVideo720p*: 60 rendered 720p frames of camera 0 of
// the synthetic walking scene, textured backdrop, 12–20 px tags, CPU time on the 2-core machine
// of 2026-12-22, all in one run), pattern fit included: the defaults find 99.8 % of the
// (frame, tag) plain decimation 1 finds (the one left is a detection whose pattern fit is
// rejected, which the tracker drops as ReconstructSession does), corner RMS 0.044 px vs the
// exact projections, 7.5 ms per frame (75 k region pixels per frame); libapriltag searching
// every region each frame (fit_predicted off) 9.2 ms (117 k px); plain libapriltag at decimation
// 1 (edge refinement only) 84.9 ms, RMS 0.314 px, at decimation 2 16.8 ms, 68 % of the tags.
// (On a machine where decimation 1 took 41–53 ms the previous defaults took 4.5–7 ms.)

// Pixel convention: OpenCV's (pixel centres at integers), as TagDetection.
//
// Exactness of regions: libapriltag's pipeline is not translation invariant in general — it
// subsamples the image on a grid of `quad_decimate` pixels anchored at the image origin and
// thresholds in 4 × 4 tiles of the decimated image anchored there too. DetectTagsInRegion
// therefore grows every region outward to multiples of kRegionAlignmentPx (= 4 · the largest
// decimation used, 8), so that a tag whose neighbourhood (its quad plus one threshold tile) lies
// inside the region gives the quad of a full-frame detection at the same decimation; the corners
// are mapped back by adding the region's integer origin, then refined on the full frame. The only
// difference left is libapriltag's float32 rounding of crop vs frame coordinates (≤ 1 float ulp:
// 4e-6 px at 64–128 px, measured mean 3.8e-6 px; tests/vision/tag_tracker_test.cc).
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "kinetrace/vision/apriltag_detector.h"
#include "kinetrace/vision/tag_template_refine.h"

namespace kt::vision {

// Alignment (px) of every region DetectTagsInRegion and TagTracker hand to libapriltag.
inline constexpr int kRegionAlignmentPx = 8;

// An axis-aligned pixel rectangle [x0, x1) × [y0, y1) (integer pixel indices).
struct PixelRect {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  int width() const { return x1 - x0; }
  int height() const { return y1 - y0; }
  bool empty() const { return x1 <= x0 || y1 <= y0; }
};

// Grows `r` outward to multiples of `alignment` (≥ 1) and clips it to [0, width) × [0, height).
PixelRect AlignRect(const PixelRect& r, int alignment, int width, int height);

// Runs `detector` (whose refine_corners should be off: corners are refined here on the full
// frame) on the region `roi` of a grey image (row stride in bytes ≥ width), after growing it by
// AlignRect(roi, kRegionAlignmentPx, ...). Returns the tags found there with corners and centre
// in full-frame coordinates, refined with RefineTagCorners on the full image when
// `refine` is set and the detector's family has a normal border (a tag whose refinement fails
// keeps libapriltag's corners). Empty for an empty region. Errors as AprilTagDetector::Detect.
std::vector<TagDetection> DetectTagsInRegion(const AprilTagDetector& detector,
                                             const std::uint8_t* gray, int width, int height,
                                             int stride, const PixelRect& roi, bool refine = true);

struct TagTrackerOptions {
  // A full-frame detection runs on the first frame, then whenever `redetect_interval` frames have
  // passed since the last one (≥ 1; 1 = every frame). Tags appearing near tracked ones are found
  // by the regions (roi_padding_fraction); the full-frame passes are for tags far from any
  // tracked tag (another body, a body entering the image, or, on the demo trial's cam_3, a foot
  // and a shank tag 270–290 px from the three tracked tags, which waited up to 60 frames at
  // redetect_interval 60). A decimation-1 pass on 720p costs ≈ 42 ms, i.e. 1.4 ms per frame at
  // 30.
  int redetect_interval = 30;
  // Also run a full-frame detection on the frame after a tracked tag was lost (not found in its
  // region of interest).
  bool redetect_on_loss = false;
  // libapriltag decimation of the full-frame pass (≥ 1). Tags too small for it are still found
  // once tracked (their regions run at decimation 1), but new small tags wait for a pass that
  // can see them: libapriltag drops quads under ≈ 8 × 8 decimated pixels, so decimation 2 misses
  // every tag under ≈ 16 px. Measured on the walking clip (12–20 px tags; recall relative to
  // full-frame decimation 1): 1 → 94 %, 1.5 → 90 %, 2 → 75 % at K = 10.
  double full_frame_decimate = 1.0;
  // Region of interest around a predicted quad: its bounding box grown by
  // roi_padding_px + roi_padding_fraction · (tag edge in px) + |predicted motion| px; regions
  // that overlap are merged into their bounding box. The region is also the search for new
  // tags: a tag that comes into view (from behind a leg, turning towards the camera) within
  // ≈ roi_padding_fraction tag edges of a tracked one is found in the frame it appears, not at
  // the next full-frame pass. The cost grows with the area this covers (≈ 27 ns per pixel at
  // decimation 1): on the walking clip of bench/detect_bench.cc (12–20 px tags) 0.35 → 33 k px
  // per frame, 97.1 % of the (frame, tag) plain decimation 1 finds; 2 → 83 k px, 98.4 %;
  // 3 → 118 k px, 99.8 % (the one left: a detection whose pattern fit is rejected, which the
  // tracker drops as ReconstructSession does — 100 % of those it keeps).
  double roi_padding_px = 6.0;
  double roi_padding_fraction = 3.0;
  // A region whose smallest predicted tag edge is at least this many pixels runs at decimation
  // 2, smaller ones at decimation 1.
  double roi_decimate2_min_edge_px = 60.0;
  // A tag not found in its region stays in the search (region grown by its unknown motion,
  // predicted with zero velocity) for this many frames before it is dropped (≥ 0).
  int max_missed_frames = 2;
  // libapriltag's qtp.min_white_black_diff for every pass (see AprilTagOptions; 0…255).
  int min_white_black_diff = 40;
  // Full-resolution refinement of every detection (RefineTagCorners).
  bool refine_corners = true;
  // Then fit the whole tag pattern (TagTemplateRefiner, families tag36h11, tag25h9,
  // tag16h5, tag36h10; ignored for others) from the edge-refined corners; a tag whose fit ran
  // but was rejected (typically partly hidden) is dropped, as in ReconstructSession; a tag too
  // small or too near the image edge to fit keeps its edge-refined corners. Needs
  // refine_corners. Measured on the rendered walking clip (12–20 px tags): corner RMS
  // vs truth 0.285 → 0.044 px, bias 0.03 → 0.006 px, for ≈ 0.15 ms CPU per tag.
  bool template_refine = true;
  // With template_refine: a tag found in the previous frame is first looked for by fitting its
  // pattern at the predicted corners (RefineTagCorners, then TagTemplateRefiner, whose residual
  // and quadrant checks reject a wrong or absent tag, and one whose hidden part spoils a quadrant;
  // one with just a corner tip hidden can pass, its corners within 0.2 px in the tests);
  // libapriltag searches its region only when that fails. Stats::fitted counts the tags found this
  // way. On the rendered 10 s demo trial (4 cameras, 18 600–18 900 detections) it changes no
  // accuracy figure: corner error against the truth RMS 0.024 px, worst 0.37 px, with or without
  // it, and it finds 1 % more tags (those libapriltag fails to decode in a blurred frame).
  bool fit_predicted = true;
  // A tag found by that fit still has its region searched by libapriltag every this many frames
  // (≥ 1; staggered by tag id), which finds new tags near the known ones before the next
  // full-frame pass: a new tag near a tracked one waits up to region_search_interval − 1
  // frames (less when several tags are tracked nearby, as the staggered regions overlap). The
  // region searches are most of the tracker's cost, so 3 takes about a third of their pixels.
  // Walking clip of bench/detect_bench.cc: libapriltag on every region each frame (fit_predicted
  // off) 18.9 ms per frame, fit_predicted with 1 15.6 ms, with 3 10.7 ms, all three finding
  // 99.8 % of the (frame, tag) plain decimation 1 finds (2 → 96.7 %, 4 → 96.3 %: which new tags
  // wait depends on the stagger). Demo trial detections: fit_predicted off 18 639; with it,
  // 2 → 18 892, 3 → 18 817, 4 → 18 758.
  int region_search_interval = 3;
};

// Per-camera tracker: feed it the camera's frames in order. Deterministic (the output for a frame
// depends only on the frames fed so far and the options); one thread. Move-only.
class TagTracker {
 public:
  // Throws kt::Error (kBadInput) for an unknown family, kUsage for impossible options
  // (redetect_interval < 1, region_search_interval < 1, full_frame_decimate < 1, negative
  // paddings or max_missed_frames,
  // min_white_black_diff outside 0…255).
  explicit TagTracker(const std::string& family, const TagTrackerOptions& options = {});

  // The tags in the next frame (grey, row stride ≥ width), sorted by id; corners in full-frame
  // OpenCV coordinates as AprilTagDetector gives them. Identity check: a tag found in its
  // region keeps its track only when its corner order matches the prediction (of the four cyclic
  // orders, its own is nearest the predicted corners); otherwise the detection is discarded. A
  // frame of another size than the previous one resets the tracker. kt::Error (kUsage) for a null
  // buffer or stride < width.
  std::vector<TagDetection> Track(const std::uint8_t* gray, int width, int height, int stride);

  // Forgets every track and zeroes the stats; the next frame gets a full-frame detection.
  void Reset();

  struct Stats {
    long frames = 0;
    long full_frame_passes = 0;
    long regions = 0;        // libapriltag runs on regions of interest
    long region_pixels = 0;  // pixels of those regions
    long lost = 0;           // tracks dropped after max_missed_frames
    long fitted = 0;         // tags found by fitting at the predicted corners (fit_predicted)
  };
  const Stats& stats() const { return stats_; }
  const TagTrackerOptions& options() const { return options_; }

 private:
  struct TrackState {
    int id = -1;
    std::array<Eigen::Vector2d, 4> corners;   // last detection
    std::array<Eigen::Vector2d, 4> velocity;  // px per frame
    int missed = 0;                           // frames since the last detection − 1
    double decision_margin = 0.0;             // of the last libapriltag detection
    int hamming = 0;
  };
  std::vector<TagDetection> FullFramePass(const std::uint8_t* gray, int width, int height,
                                          int stride);

  TagTrackerOptions options_;
  // One libapriltag detector (unrefined) for every pass, its decimation set per run.
  AprilTagDetector detector_;
  std::optional<TagTemplateRefiner> template_;  // when options_.template_refine applies
  std::vector<TrackState> tracks_;
  int width_ = 0, height_ = 0;
  long frame_ = 0;
  long last_full_ = 0;
  bool force_full_ = true;
  Stats stats_;
};

}  // namespace kt::vision
