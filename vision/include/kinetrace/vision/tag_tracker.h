// Frame-to-frame AprilTag tracking for video: a full-frame libapriltag detection every
// `redetect_interval` frames; in between, each tag seen in the previous frame is first fitted at
// its predicted corners (the whole-pattern fit TagTemplateRefiner, started there, whose residual
// check rejects a wrong or absent tag), and libapriltag runs on small regions of interest around
// the predicted quads (of the tags the fit did not find, and every region_search_interval frames
// of the others, which finds new tags near them);
// every detection gets the full-resolution corner refinement (edges, then the pattern fit).
//
// Recall, accuracy and cost on rendered footage: docs/decisions.md, "The tag tracker".

// Pixel convention: OpenCV's (pixel centres at integers), as TagDetection. Images: 8-bit grey,
// row-major, row stride in bytes ≥ width, only read.
//
// Exactness of regions: libapriltag's pipeline is not translation invariant in general — it
// subsamples the image on a grid of `quad_decimate` pixels anchored at the image origin and
// thresholds in 4 × 4 tiles of the decimated image anchored there too. DetectTagsInRegion
// therefore grows every region outward to multiples of kRegionAlignmentPx (= 4 · the largest
// decimation used, 8), so that a tag whose neighbourhood (its quad plus one threshold tile) lies
// inside the region gives the quad of a full-frame detection at the same decimation; the corners
// are mapped back by adding the region's integer origin, then refined on the full frame. What
// is left differs from a full-frame detection only by libapriltag's float32 rounding of crop vs
// frame coordinates (≤ 1 float ulp; docs/decisions.md, "Region exactness").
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
// How far (px) the pattern search's first fit may move a corner from where Locate placed it (a
// predicted shape after lost frames is off by more than a fit at the prediction allows).
inline constexpr double kSearchFitShiftPx = 4.0;

// An axis-aligned pixel rectangle [x0, x1) × [y0, y1) (integer pixel indices).
struct PixelRect {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  int width() const { return x1 - x0; }
  int height() const { return y1 - y0; }
  bool empty() const { return x1 <= x0 || y1 <= y0; }
};

// Grows `r` outward to multiples of `alignment` (≥ 1) and clips it to [0, width) × [0, height).
PixelRect AlignRect(const PixelRect& r, int alignment, int width, int height);

// Runs `detector` (its refine_corners is not used: corners are refined here on the full frame)
// on the region `roi` of a grey image (row stride in bytes ≥ width), after growing it by
// AlignRect(roi, kRegionAlignmentPx, ...); with detector.options().sharpening the region is
// sharpened from the whole frame (SharpenForDetection), as a full-frame Detect sharpens it. Returns
// the tags found there with corners and centre in full-frame coordinates, refined with
// RefineTagCorners on the full image when `refine` is set and the detector's family has a normal
// border (a tag whose refinement fails keeps libapriltag's corners). Empty for an empty region.
// Errors as AprilTagDetector::Detect.
std::vector<TagDetection> DetectTagsInRegion(const AprilTagDetector& detector,
                                             const std::uint8_t* gray, int width, int height,
                                             int stride, const PixelRect& roi, bool refine = true);

struct TagTrackerOptions {
  // A full-frame detection runs on the first frame, then whenever `redetect_interval` frames have
  // passed since the last one (≥ 1; 1 = every frame). Tags appearing near tracked ones are found
  // by the regions (roi_padding_fraction); the full-frame passes are for tags far from any
  // tracked tag (another body, a body entering the image).
  int redetect_interval = 30;
  // Also run a full-frame detection on the frame after a tracked tag was lost (not found in its
  // region of interest).
  bool redetect_on_loss = false;
  // libapriltag decimation of the full-frame pass (≥ 1). Tags too small for it are still found
  // once tracked (their regions run at decimation 1), but new small tags wait for a pass that
  // can see them: libapriltag drops quads under ≈ 8 × 8 decimated pixels, so decimation 2 misses
  // every tag under ≈ 16 px.
  double full_frame_decimate = 1.0;
  // Region of interest around a predicted quad: its bounding box grown by
  // roi_padding_px + roi_padding_fraction · (tag edge in px) + |predicted motion| px; regions
  // that overlap are merged into their bounding box. The region is also the search for new
  // tags: a tag that comes into view (from behind a leg, turning towards the camera) within
  // ≈ roi_padding_fraction tag edges of a tracked one is found in the frame it appears, not at
  // the next full-frame pass. The cost grows with the area this covers. Both ≥ 0 (px; tag edges).
  double roi_padding_px = 6.0;
  double roi_padding_fraction = 3.0;
  // A region whose smallest predicted tag edge is at least this many pixels runs at decimation
  // 2, smaller ones at decimation 1.
  double roi_decimate2_min_edge_px = 60.0;
  // A tag not found in its region stays in the region search (the region grown by its motion
  // once more per missed frame) for this many frames (≥ 0); the pattern search
  // (pattern_search_frames) may keep its track longer.
  int max_missed_frames = 2;
  // libapriltag's qtp.min_white_black_diff for every pass (see AprilTagOptions; 0…255). 40, not
  // libapriltag's 5: the same tags on the rendered footage in less than half the time
  // (docs/decisions.md, "The libapriltag contrast threshold").
  int min_white_black_diff = 40;
  // Unsharp-mask amount of the image every libapriltag pass sees (AprilTagOptions::sharpening,
  // 0…16; corners are fitted on the original). 3, not libapriltag's 0: more blurred and
  // compressed small tags are found, on sharp footage too (docs/decisions.md, "Sharpening the
  // image libapriltag sees").
  double sharpening = 3.0;
  // Full-resolution refinement of every detection (RefineTagCorners).
  bool refine_corners = true;
  // Then fit the whole tag pattern (TagTemplateRefiner; families with AprilTagFamily::template_fit,
  // ignored for others) from the edge-refined corners; a tag whose fit ran but was rejected
  // (typically partly hidden) is dropped, as in reconstruct::ReconstructSession; a tag too small
  // or too near the image edge to fit keeps its edge-refined corners. Needs refine_corners.
  bool template_refine = true;
  // With template_refine: the options of every whole-pattern fit the tracker runs (at the
  // predicted corners, on each detection, and the pattern search's second fit); the pattern
  // search's first fit takes them with max_corner_shift_px = kSearchFitShiftPx. Set fit_bend and
  // the camera's intrinsics here for tags bent round a limb. Every fit of a tracked tag is given
  // its track's motion (the mean of its corners' velocities, px per frame), so that
  // fit_motion_blur (on by default) models a fast tag's smear, and its last fit's bend, so that
  // with fit_bend a bent tag's fit starts from the bend it had (TagFitHint).
  TemplateRefineOptions template_fit;
  // With template_refine: a tag found in the previous frame is first looked for by fitting its
  // pattern at the predicted corners (TagTemplateRefiner started there, whose residual
  // and quadrant checks reject a wrong or absent tag, and one whose hidden part spoils a quadrant;
  // one with just a corner tip hidden can pass, its corners within 0.2 px in the tests);
  // libapriltag searches its region only when that fails. Stats::fitted counts the tags found this
  // way.
  bool fit_predicted = true;
  // A tag found by that fit still has its region searched by libapriltag every this many frames
  // (≥ 1; staggered by tag id), which finds new tags near the known ones before the next
  // full-frame pass: a new tag near a tracked one waits up to region_search_interval − 1
  // frames (less when several tags are tracked nearby, as the staggered regions overlap). The
  // region searches are most of the tracker's cost, so 3 takes about a third of their pixels.
  int region_search_interval = 3;
  // With template_refine: a tag found neither by its fit at the prediction nor in its region
  // (libapriltag loses blurred tags it cannot decode) is looked for by its pattern for up to
  // this many frames after it was last found (≥ 0; 0 = never): TagTemplateRefiner::Locate
  // within 3 px plus half the track's motion over the gap (at most one tag edge) of the
  // predicted corners, then the pattern fit with its checks. Stats::searched counts the tags
  // found this way. Tracks are kept for max(max_missed_frames, this) frames; regions are searched
  // for max_missed_frames.
  int pattern_search_frames = 10;
  // Locate's correlation a place needs before the pattern is fitted there (−1…1).
  double pattern_search_min_correlation = 0.4;
};

// Per-camera tracker: feed it the camera's frames in order. Deterministic (the output for a frame
// depends only on the frames fed so far and the options); one thread. Move-only.
class TagTracker {
 public:
  // Throws kt::Error (kBadInput) for an unknown family, kUsage for impossible options
  // (redetect_interval < 1, region_search_interval < 1, full_frame_decimate < 1, negative
  // paddings, max_missed_frames or pattern_search_frames, min_white_black_diff outside 0…255,
  // sharpening outside 0…16, pattern_search_min_correlation outside −1…1, template_fit that
  // TagTemplateRefiner rejects when the whole-pattern fit applies).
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
    long searched = 0;       // tags found by the pattern search (pattern_search_frames)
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
    std::array<double, 3> bend = {0.0, 0.0, 0.0};  // the last fit's (TemplateRefineStats::bend)
  };
  std::vector<TagDetection> FullFramePass(const std::uint8_t* gray, int width, int height,
                                          int stride);

  TagTrackerOptions options_;
  // One libapriltag detector (unrefined) for every pass, its decimation set per run.
  AprilTagDetector detector_;
  std::optional<TagTemplateRefiner> template_;  // when options_.template_refine applies
  // The pattern search's first fit, allowed kSearchFitShiftPx (with template_).
  std::optional<TagTemplateRefiner> search_template_;
  std::vector<TrackState> tracks_;
  int width_ = 0, height_ = 0;
  long frame_ = 0;
  long last_full_ = 0;
  bool force_full_ = true;
  Stats stats_;
};

}  // namespace kt::vision
