#include "kinetrace/vision/tag_tracker.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <map>
#include <utility>

#include "kinetrace/core/error.h"
#include "kinetrace/vision/detection_sharpening.h"
#include "pattern_geometry.h"

namespace kt::vision {
namespace {

AprilTagOptions Unrefined(double decimate, int min_white_black_diff, double sharpening) {
  AprilTagOptions o;
  o.quad_decimate = std::isfinite(decimate) && decimate >= 1.0 ? decimate : 1.0;
  o.threads = 1;
  o.libapriltag_refine_edges = false;
  o.refine_corners = false;
  o.min_white_black_diff = min_white_black_diff;
  o.sharpening = sharpening;
  return o;
}

}  // namespace

std::vector<TagDetection> DetectTagsInRegion(const AprilTagDetector& detector,
                                             const std::uint8_t* gray, int width, int height,
                                             int stride, const PixelRect& roi, bool refine) {
  const PixelRect r = AlignRect(roi, kRegionAlignmentPx, width, height);
  if (r.empty()) return {};
  if (gray == nullptr) throw Error::Usage("DetectTagsInRegion: null image buffer");
  if (stride < width) throw Error::Usage("DetectTagsInRegion: stride < width");
  std::vector<TagDetection> tags;
  if (detector.options().sharpening > 0.0) {
    std::vector<std::uint8_t> crop;
    SharpenForDetection(gray, width, height, stride, r.x0, r.y0, r.width(), r.height(),
                        detector.options().sharpening, &crop);
    tags = detector.DetectPrepared(crop.data(), r.width(), r.height(), r.width());
  } else {
    const std::uint8_t* origin = gray + static_cast<std::ptrdiff_t>(r.y0) * stride + r.x0;
    tags = detector.DetectPrepared(origin, r.width(), r.height(), stride);
  }
  const Eigen::Vector2d shift(r.x0, r.y0);
  const bool can_refine = refine && !detector.reversed_border();
  const int cells = detector.cells_across();
  for (TagDetection& t : tags) {
    for (Eigen::Vector2d& c : t.corners) c += shift;
    t.centre += shift;
    if (can_refine) RefineTagCorners(gray, width, height, stride, cells, &t.corners);
  }
  return tags;
}

namespace {

int FloorTo(int v, int a) { return v >= 0 ? v / a * a : -((-v + a - 1) / a) * a; }
int CeilTo(int v, int a) { return -FloorTo(-v, a); }

bool Overlap(const PixelRect& a, const PixelRect& b) {
  return a.x0 < b.x1 && b.x0 < a.x1 && a.y0 < b.y1 && b.y0 < a.y1;
}

// True when, of the four cyclic orders of `found`, its own is nearest `predicted`.
bool SameOrder(const std::array<Eigen::Vector2d, 4>& found,
               const std::array<Eigen::Vector2d, 4>& predicted) {
  double cost[4];
  for (int r = 0; r < 4; ++r) {
    cost[r] = 0.0;
    for (int k = 0; k < 4; ++k) cost[r] += (found[(k + r) % 4] - predicted[k]).squaredNorm();
  }
  return cost[0] <= cost[1] && cost[0] <= cost[2] && cost[0] <= cost[3];
}

void SortById(std::vector<TagDetection>* d) {
  std::stable_sort(d->begin(), d->end(),
                   [](const TagDetection& a, const TagDetection& b) { return a.id < b.id; });
}

}  // namespace

PixelRect AlignRect(const PixelRect& r, int alignment, int width, int height) {
  const int a = std::max(1, alignment);
  PixelRect out{FloorTo(r.x0, a), FloorTo(r.y0, a), CeilTo(r.x1, a), CeilTo(r.y1, a)};
  out.x0 = std::clamp(out.x0, 0, std::max(0, width));
  out.y0 = std::clamp(out.y0, 0, std::max(0, height));
  out.x1 = std::clamp(out.x1, 0, std::max(0, width));
  out.y1 = std::clamp(out.y1, 0, std::max(0, height));
  return out;
}

TagTracker::TagTracker(const std::string& family, const TagTrackerOptions& options)
    : options_(options),
      detector_(family, Unrefined(options.full_frame_decimate, options.min_white_black_diff,
                                  options.sharpening)) {
  if (options.redetect_interval < 1)
    throw Error::Usage("TagTracker: redetect_interval must be ≥ 1");
  if (!(options.full_frame_decimate >= 1.0) || !std::isfinite(options.full_frame_decimate)) {
    throw Error::Usage("TagTracker: full_frame_decimate must be ≥ 1");
  }
  if (!(options.roi_padding_px >= 0.0) || !(options.roi_padding_fraction >= 0.0) ||
      !std::isfinite(options.roi_padding_px) || !std::isfinite(options.roi_padding_fraction)) {
    throw Error::Usage("TagTracker: ROI paddings must be finite and ≥ 0");
  }
  if (options.region_search_interval < 1) {
    throw Error::Usage("TagTracker: region_search_interval must be ≥ 1");
  }
  if (options.max_missed_frames < 0)
    throw Error::Usage("TagTracker: max_missed_frames must be ≥ 0");
  if (options.pattern_search_frames < 0)
    throw Error::Usage("TagTracker: pattern_search_frames must be ≥ 0");
  if (!(options.pattern_search_min_correlation >= -1.0 &&
        options.pattern_search_min_correlation <= 1.0)) {
    throw Error::Usage("TagTracker: pattern_search_min_correlation must be in −1…1");
  }
  if (options.refine_corners && options.template_refine && TagTemplateRefiner::Supports(family)) {
    template_.emplace(family, options.template_fit);
    TemplateRefineOptions wide = options.template_fit;
    wide.max_corner_shift_px = kSearchFitShiftPx;
    search_template_.emplace(family, wide);
  }
}

namespace {

using internal::DiagonalCrossing;
using internal::MeanEdge;
using Quad = std::array<Eigen::Vector2d, 4>;

// A region of interest (px, aligned) and the smallest predicted mean tag edge in it (px).
struct Region {
  PixelRect rect;
  double min_edge;
};

// The steps below take the tracker's (private) track type as a template parameter `Track`:
// id, corners and velocity (px, px per frame), missed (frames), decision_margin, hamming.

// Index of the track with tag `id` in `tracks`, −1 when none.
template <typename Track>
int FindTrack(const std::vector<Track>& tracks, int id) {
  const int nt = static_cast<int>(tracks.size());
  for (int i = 0; i < nt; ++i) {
    if (tracks[i].id == id) return i;
  }
  return -1;
}

// The largest of a track's corner speeds (px per frame).
template <typename Track>
double MaxCornerSpeed(const Track& t) {
  double motion = 0.0;
  for (int k = 0; k < 4; ++k) motion = std::max(motion, t.velocity[k].norm());
  return motion;
}

// A track's image motion (px per frame): the mean of its corners' velocities, for the pattern
// fit's motion blur (TemplateRefineOptions::fit_motion_blur).
template <typename Track>
Eigen::Vector2d TrackMotion(const Track& t) {
  return 0.25 * (t.velocity[0] + t.velocity[1] + t.velocity[2] + t.velocity[3]);
}

// What a track tells its tag's next fit: its motion and its last fit's bend.
template <typename Track>
TagFitHint HintOf(const Track& t) {
  TagFitHint hint;
  hint.motion_px = TrackMotion(t);
  hint.bend = t.bend;
  return hint;
}

// The bend each tag's accepted fit of this frame found (id → TemplateRefineStats::bend).
using FrameBends = std::map<int, std::array<double, 3>>;

// The detection of a track's tag found by a pattern fit at corners `c` (px) with centre offset
// `centre_offset` (px; TemplateRefineStats::centre_offset_px): its decoding figures are those of
// the track's last libapriltag detection.
template <typename Track>
TagDetection FittedDetection(const Track& t, const Quad& c, const Eigen::Vector2d& centre_offset) {
  TagDetection d;
  d.id = t.id;
  d.corners = c;
  d.centre_offset_px = centre_offset;
  d.centre = DiagonalCrossing(c) + centre_offset;
  d.decision_margin = t.decision_margin;
  d.hamming = t.hamming;
  return d;
}

// Each track's corners predicted for this frame (px), at constant velocity over its missed
// frames + 1.
template <typename Track>
std::vector<Quad> PredictCorners(const std::vector<Track>& tracks) {
  const int nt = static_cast<int>(tracks.size());
  std::vector<Quad> predicted(nt);
  for (int i = 0; i < nt; ++i) {
    const double gap = tracks[i].missed + 1.0;
    for (int k = 0; k < 4; ++k) {
      predicted[i][k] = tracks[i].corners[k] + gap * tracks[i].velocity[k];
    }
  }
  return predicted;
}

// Fits the tag's pattern at the predicted corners of the tracks seen in the
// previous frame and not yet matched; each fit is appended to `found`, marked in `matched` and
// counted in `fitted_count`. Returns the fitted ids.
template <typename Track>
std::vector<int> FitAtPredictions(const TagTemplateRefiner& refiner, const std::uint8_t* gray,
                                  int width, int height, int stride,
                                  const std::vector<Track>& tracks,
                                  const std::vector<Quad>& predicted, std::vector<char>* matched,
                                  std::vector<TagDetection>* found, long* fitted_count,
                                  FrameBends* bends) {
  const int nt = static_cast<int>(tracks.size());
  std::vector<int> fitted;
  for (int i = 0; i < nt; ++i) {
    if ((*matched)[i] || tracks[i].missed != 0) continue;
    // The fit starts at the prediction itself: the edge refinement's straight lines would pull
    // the corners of a smeared or bent tag off (docs/decisions.md, "Fitting at the prediction").
    Quad c = predicted[i];
    const TagFitHint hint = HintOf(tracks[i]);
    TemplateRefineStats st;
    if (!refiner.Refine(gray, width, height, stride, tracks[i].id, &c, &st, &hint)) continue;
    (*bends)[tracks[i].id] = st.bend;
    (*matched)[i] = 1;
    ++*fitted_count;
    fitted.push_back(tracks[i].id);
    found->push_back(FittedDetection(tracks[i], c, st.centre_offset_px));
  }
  return fitted;
}

// Regions of interest (px, within width × height) of the tracks found neither by a full-frame
// pass nor by fitting, plus a fitted track's every region_search_interval frames.
template <typename Track>
std::vector<Region> RegionsOfInterest(const std::vector<Track>& tracks,
                                      const std::vector<Quad>& predicted,
                                      const std::vector<char>& matched,
                                      const std::vector<int>& fitted, long frame,
                                      const TagTrackerOptions& options, int width, int height) {
  const int nt = static_cast<int>(tracks.size());
  std::vector<Region> regions;
  for (int i = 0; i < nt; ++i) {
    // A fitted track's region is still searched every region_search_interval frames (staggered
    // by id): that finds new tags near the known ones (the same body) before the next full pass.
    const bool was_fitted = std::find(fitted.begin(), fitted.end(), tracks[i].id) != fitted.end();
    if (matched[i] &&
        !(was_fitted && (frame + tracks[i].id) % options.region_search_interval == 0)) {
      continue;
    }
    const Track& t = tracks[i];
    if (t.missed > options.max_missed_frames) continue;  // kept for the pattern search only
    const double motion = MaxCornerSpeed(t);
    const double edge = MeanEdge(predicted[i]);
    // A missed tag may have changed its motion: widen by its speed once more per missed frame.
    const double pad =
        options.roi_padding_px + options.roi_padding_fraction * edge + motion * (1.0 + t.missed);
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
    for (const Eigen::Vector2d& p : predicted[i]) {
      x0 = std::min(x0, p.x());
      y0 = std::min(y0, p.y());
      x1 = std::max(x1, p.x());
      y1 = std::max(y1, p.y());
    }
    if (!(std::isfinite(x0) && std::isfinite(y0) && std::isfinite(x1) && std::isfinite(y1))) {
      continue;
    }
    const auto lo = [](double v) { return static_cast<int>(std::floor(std::max(v, -1e6))); };
    const auto hi = [](double v) { return static_cast<int>(std::ceil(std::min(v, 1e6))) + 1; };
    const PixelRect r = AlignRect({lo(x0 - pad), lo(y0 - pad), hi(x1 + pad), hi(y1 + pad)},
                                  kRegionAlignmentPx, width, height);
    if (!r.empty()) regions.push_back({r, edge});
  }
  return regions;
}

// Merges overlapping regions until none overlap (the union's bounding box, realigned).
void MergeOverlapping(std::vector<Region>* regions_in) {
  std::vector<Region>& regions = *regions_in;
  for (bool merged = true; merged;) {
    merged = false;
    for (std::size_t a = 0; a < regions.size() && !merged; ++a) {
      for (std::size_t b = a + 1; b < regions.size() && !merged; ++b) {
        if (!Overlap(regions[a].rect, regions[b].rect)) continue;
        PixelRect& ra = regions[a].rect;
        const PixelRect& rb = regions[b].rect;
        ra = {std::min(ra.x0, rb.x0), std::min(ra.y0, rb.y0), std::max(ra.x1, rb.x1),
              std::max(ra.y1, rb.y1)};
        regions[a].min_edge = std::min(regions[a].min_edge, regions[b].min_edge);
        regions.erase(regions.begin() + static_cast<std::ptrdiff_t>(b));
        merged = true;
      }
    }
  }
}

// Runs the detector on each region (decimated 2× when its smallest edge is
// ≥ roi_decimate2_min_edge_px), appending to `found` the unmatched tracks' tags in their
// predicted corner order and tags of new ids; counts regions and their pixels in `stats`.
template <typename Track>
void SearchRegions(AprilTagDetector& detector, const std::vector<Region>& regions,
                   const TagTrackerOptions& options, const std::uint8_t* gray, int width,
                   int height, int stride, const std::vector<Track>& tracks,
                   const std::vector<Quad>& predicted, std::vector<char>* matched,
                   std::vector<TagDetection>* found, TagTracker::Stats* stats) {
  for (const Region& region : regions) {
    detector.set_quad_decimate(region.min_edge >= options.roi_decimate2_min_edge_px ? 2.0 : 1.0);
    ++stats->regions;
    stats->region_pixels += static_cast<long>(region.rect.width()) * region.rect.height();
    for (TagDetection& d : DetectTagsInRegion(detector, gray, width, height, stride, region.rect,
                                              options.refine_corners)) {
      const int i = FindTrack(tracks, d.id);
      if (i >= 0) {
        if ((*matched)[i] || !SameOrder(d.corners, predicted[i])) continue;
        (*matched)[i] = 1;
      } else if (std::any_of(found->begin(), found->end(),
                             [&](const TagDetection& f) { return f.id == d.id; })) {
        continue;
      }
      found->push_back(std::move(d));
    }
  }
}

// The tracks found by none of the passes above and missed for fewer than pattern_search_frames
// frames: their pattern is placed near the predicted corners (TagTemplateRefiner::Locate within
// 3 px + half the track's largest corner motion over the frames since it was found, at most one
// predicted tag edge) and fitted there (first by `wide`, which allows larger corner moves, then by
// `refiner`); each accepted fit is appended to `found` and `fitted`,
// marked in `matched` and counted in `searched`.
template <typename Track>
void SearchLostByPattern(const TagTemplateRefiner& refiner, const TagTemplateRefiner& wide,
                         const TagTrackerOptions& options, const std::uint8_t* gray, int width,
                         int height, int stride, const std::vector<Track>& tracks,
                         const std::vector<Quad>& predicted, std::vector<char>* matched,
                         std::vector<TagDetection>* found, std::vector<int>* fitted, long* searched,
                         FrameBends* bends) {
  const int nt = static_cast<int>(tracks.size());
  for (int i = 0; i < nt; ++i) {
    const Track& t = tracks[i];
    // (An unmatched track's id is not in `found`: the passes above add a track's tag only when
    // they match it.)
    if ((*matched)[i] || t.missed >= options.pattern_search_frames) continue;
    const double motion = MaxCornerSpeed(t);
    const double edge = MeanEdge(predicted[i]);
    const double radius = std::min(3.0 + 0.5 * motion * (t.missed + 1.0), std::max(3.0, edge));
    if (!std::isfinite(radius)) continue;
    Quad c = predicted[i];
    if (!refiner.Locate(gray, width, height, stride, t.id,
                        std::min(64, static_cast<int>(std::ceil(radius))),
                        options.pattern_search_min_correlation, &c)) {
      continue;
    }
    // The predicted shape may be more than refiner's max_corner_shift_px off: a first fit allowed
    // kSearchFitShiftPx, then the tracker's own from its result (the pixels it fits are chosen
    // from the starting corners).
    const TagFitHint hint = HintOf(t);
    TemplateRefineStats st;
    if (!wide.Refine(gray, width, height, stride, t.id, &c, nullptr, &hint) ||
        !refiner.Refine(gray, width, height, stride, t.id, &c, &st, &hint)) {
      continue;
    }
    (*bends)[t.id] = st.bend;
    (*matched)[i] = 1;
    ++*searched;
    fitted->push_back(t.id);
    found->push_back(FittedDetection(t, c, st.centre_offset_px));
  }
}

// Sorts `found` by id, keeping one detection per id (the best decoded when libapriltag reports
// an id twice).
void KeepBestPerId(std::vector<TagDetection>* found_in) {
  std::vector<TagDetection>& found = *found_in;
  SortById(&found);
  std::size_t kept = 0;
  for (std::size_t j = 0; j < found.size(); ++j) {
    if (kept > 0 && found[kept - 1].id == found[j].id) {
      if (found[j].decision_margin > found[kept - 1].decision_margin) {
        found[kept - 1] = found[j];
      }
      continue;
    }
    found[kept++] = found[j];
  }
  found.resize(kept);
}

// Pattern-fits the detections not yet fitted (with their track's motion when they have one),
// dropping those whose fit ran but was rejected (typically partly hidden), as the plain
// reconstruct path does.
template <typename Track>
void DropRejectedFits(const TagTemplateRefiner& refiner, const std::uint8_t* gray, int width,
                      int height, int stride, const std::vector<int>& fitted,
                      const std::vector<Track>& tracks, std::vector<TagDetection>* found_in,
                      FrameBends* bends) {
  std::vector<TagDetection>& found = *found_in;
  std::size_t n = 0;
  for (std::size_t j = 0; j < found.size(); ++j) {
    TagDetection& d = found[j];
    if (std::find(fitted.begin(), fitted.end(), d.id) == fitted.end()) {
      const int i = FindTrack(tracks, d.id);
      const TagFitHint hint = i >= 0 ? HintOf(tracks[i]) : TagFitHint();
      TemplateRefineStats st;
      const TemplateFitOutcome outcome =
          refiner.RefineDetection(gray, width, height, stride, d.id, &d.corners, &st, &hint);
      if (outcome == TemplateFitOutcome::kRejected) continue;
      if (outcome == TemplateFitOutcome::kFitted) {
        (*bends)[d.id] = st.bend;
        d.centre_offset_px = st.centre_offset_px;
      }
    }
    if (n != j) found[n] = std::move(d);
    ++n;
  }
  found.resize(n);
}

// The tracks after this frame, by id: one per detection in `found` (velocity in px per frame
// from its previous track; bend from `bends`, else kept from its previous track), then the missed
// tracks kept up to max(max_missed_frames,
// pattern_search_frames) frames (the others counted in `lost`); sets `force_full` when a track is
// first missed and redetect_on_loss.
template <typename Track>
std::vector<Track> NextTracks(const std::vector<Track>& tracks,
                              const std::vector<TagDetection>& found, const FrameBends& bends,
                              const TagTrackerOptions& options, int pattern_search_frames,
                              bool* force_full, long* lost) {
  const int nt = static_cast<int>(tracks.size());
  std::vector<Track> next;
  next.reserve(found.size() + tracks.size());
  const int keep_frames = std::max(options.max_missed_frames, pattern_search_frames);
  for (const TagDetection& d : found) {
    Track t;
    t.id = d.id;
    t.corners = d.corners;
    t.decision_margin = d.decision_margin;
    t.hamming = d.hamming;
    const int i = FindTrack(tracks, d.id);
    for (int k = 0; k < 4; ++k) {
      t.velocity[k] =
          i >= 0 ? Eigen::Vector2d((d.corners[k] - tracks[i].corners[k]) / (tracks[i].missed + 1.0))
                 : Eigen::Vector2d::Zero();
    }
    const auto b = bends.find(d.id);
    if (b != bends.end()) {
      t.bend = b->second;
    } else if (i >= 0) {
      t.bend = tracks[i].bend;
    }
    next.push_back(t);
  }
  for (int i = 0; i < nt; ++i) {
    if (std::any_of(found.begin(), found.end(),
                    [&](const TagDetection& d) { return d.id == tracks[i].id; })) {
      continue;
    }
    Track t = tracks[i];
    if (t.missed == 0 && options.redetect_on_loss) *force_full = true;
    if (++t.missed > keep_frames) {
      ++*lost;
      continue;
    }
    next.push_back(t);
  }
  std::stable_sort(next.begin(), next.end(),
                   [](const Track& a, const Track& b) { return a.id < b.id; });
  return next;
}

}  // namespace

void TagTracker::Reset() {
  tracks_.clear();
  force_full_ = true;
  stats_ = {};
}

std::vector<TagDetection> TagTracker::FullFramePass(const std::uint8_t* gray, int width, int height,
                                                    int stride) {
  ++stats_.full_frame_passes;
  last_full_ = frame_;
  detector_.set_quad_decimate(options_.full_frame_decimate);
  std::vector<TagDetection> tags = detector_.Detect(gray, width, height, stride);
  if (options_.refine_corners && !detector_.reversed_border()) {
    const int cells = detector_.cells_across();
    for (TagDetection& t : tags) {
      RefineTagCorners(gray, width, height, stride, cells, &t.corners);
    }
  }
  return tags;
}

std::vector<TagDetection> TagTracker::Track(const std::uint8_t* gray, int width, int height,
                                            int stride) {
  if (width <= 0 || height <= 0) return {};
  if (gray == nullptr) throw Error::Usage("TagTracker::Track: null image buffer");
  if (stride < width) throw Error::Usage("TagTracker::Track: stride < width");
  if (width != width_ || height != height_) {
    Reset();
    width_ = width;
    height_ = height;
  }
  ++stats_.frames;
  const bool full = force_full_ || frame_ - last_full_ >= options_.redetect_interval;
  force_full_ = false;

  // Predictions (constant velocity in pixels).
  const int nt = static_cast<int>(tracks_.size());
  const std::vector<Quad> predicted = PredictCorners(tracks_);

  std::vector<TagDetection> found;
  if (full) found = FullFramePass(gray, width, height, stride);
  std::vector<char> matched(nt, 0);
  for (const TagDetection& d : found) {
    const int i = FindTrack(tracks_, d.id);
    if (i >= 0) matched[i] = 1;
  }

  // Tracks seen in the previous frame and not found by a full-frame pass: fit the tag's pattern
  // at its predicted corners first (the whole-pattern fit, whose residual
  // check rejects a wrong or missing tag); only the tracks that fail go to a region search.
  std::vector<int> fitted;  // ids whose corners are already pattern-fitted
  FrameBends bends;         // and the bends their fits found
  if (template_ && options_.fit_predicted && !detector_.reversed_border()) {
    fitted = FitAtPredictions(*template_, gray, width, height, stride, tracks_, predicted, &matched,
                              &found, &stats_.fitted, &bends);
  }

  // Regions of interest of the tracks found neither by a full-frame pass nor by fitting.
  std::vector<Region> regions =
      RegionsOfInterest(tracks_, predicted, matched, fitted, frame_, options_, width, height);
  MergeOverlapping(&regions);
  SearchRegions(detector_, regions, options_, gray, width, height, stride, tracks_, predicted,
                &matched, &found, &stats_);

  // Tracks that neither found: their pattern near the prediction (blurred tags libapriltag
  // cannot decode).
  const bool search_lost = template_ && !detector_.reversed_border();
  if (search_lost) {
    SearchLostByPattern(*template_, *search_template_, options_, gray, width, height, stride,
                        tracks_, predicted, &matched, &found, &fitted, &stats_.searched, &bends);
  }

  // One detection per id (the best decoded when libapriltag reports an id twice).
  KeepBestPerId(&found);
  if (template_) {
    DropRejectedFits(*template_, gray, width, height, stride, fitted, tracks_, &found, &bends);
  }

  // Update the tracks.
  tracks_ =
      NextTracks(tracks_, found, bends, options_, search_lost ? options_.pattern_search_frames : 0,
                 &force_full_, &stats_.lost);
  ++frame_;
  return found;
}

}  // namespace kt::vision
