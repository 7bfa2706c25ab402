#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"
#include "sync_internal.h"

namespace kt::reconstruct::internal {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Up to `limit` evenly spaced frames of `cam` that carry points.
std::vector<int> ScoredFrames(const SyncCamera& cam, int limit) {
  std::vector<int> carrying;
  for (std::size_t k = 0; k < cam.frames.size(); ++k) {
    if (!cam.frames[k].empty()) carrying.push_back(static_cast<int>(k));
  }
  if (static_cast<int>(carrying.size()) <= limit) return carrying;
  std::vector<int> out(limit);
  for (int i = 0; i < limit; ++i) {
    out[i] = carrying[static_cast<std::size_t>(static_cast<double>(i) * carrying.size() / limit)];
  }
  return out;
}

}  // namespace

void SearchIntegerOffset(const std::vector<SyncCamera>& cams, int c, const std::vector<int>& synced,
                         const Rig& rig, const SyncOptions& o, CameraSync* out, double* clarity,
                         bool* multi_view_only) {
  if (clarity) *clarity = 0.0;
  const SyncCamera& cam = cams[c];
  const int reach = static_cast<int>(std::ceil(o.max_offset_s * o.fps));
  const std::vector<int> frames = ScoredFrames(cam, std::max(1, o.search_frames));
  const AgreementScorer scorer(cams, c, synced, rig, o.fps, o.tag_size_m, o.cap_px);
  out->candidate_offsets.clear();
  out->agreement_px.clear();
  // Per candidate: the sums over points seen by one synchronised camera (epipolar distance) and
  // by two or more (reprojection distance).
  std::vector<double> sum1, sum2;
  std::vector<long> n1, n2, in1, in2;
  std::vector<int> first_frame, last_frame;  // the scored frames that shared points
  long most_multi = 0;
  for (int d = -reach; d <= reach; ++d) {
    double s1 = 0.0, s2 = 0.0;
    long c1 = 0, c2 = 0, i1 = 0, i2 = 0;
    int first = -1, last = -1;
    for (const int j : frames) {
      const double t = static_cast<double>(j - d) / o.fps;
      const long before = c1 + c2;
      for (const SyncPt& p : cam.frames[j]) {
        int views = 0;
        const double dist = std::min(scorer.Distance(p, t, false, &views, j), o.cap_px);
        const bool inlier = dist <= o.inlier_px;
        if (views == 1) {
          s1 += dist;
          ++c1;
          i1 += inlier;
        } else if (views > 1) {
          s2 += dist;
          ++c2;
          i2 += inlier;
        }
      }
      if (c1 + c2 > before) {
        if (first < 0) first = j;
        last = j;
      }
    }
    first_frame.push_back(first);
    last_frame.push_back(last);
    out->candidate_offsets.push_back(d);
    sum1.push_back(s1);
    sum2.push_back(s2);
    n1.push_back(c1);
    n2.push_back(c2);
    in1.push_back(i1);
    in2.push_back(i2);
    most_multi = std::max(most_multi, c2);
  }
  // Two views see only the motion across their epipolar planes (none along the baseline): where
  // points seen by two or more synchronised cameras are the norm — enough of them at least at
  // half the candidates with enough points — only those count. (A board that the synchronised
  // cameras see together only now and then gives them at a few candidates, not necessarily the
  // right one.)
  long valid_candidates = 0, multi_candidates = 0;
  for (std::size_t k = 0; k < n1.size(); ++k) {
    valid_candidates += n1[k] + n2[k] >= o.min_points;
    multi_candidates += n2[k] >= o.min_points;
  }
  const bool multi_only = most_multi >= o.min_points && 2 * multi_candidates >= valid_candidates;
  std::vector<long> counts, inliers;
  for (std::size_t k = 0; k < sum1.size(); ++k) {
    inliers.push_back(multi_only ? in2[k] : in1[k] + in2[k]);
    const long n = multi_only ? n2[k] : n1[k] + n2[k];
    const double sum = multi_only ? sum2[k] : sum1[k] + sum2[k];
    out->agreement_px.push_back(n >= o.min_points ? sum / static_cast<double>(n) : kNaN);
    counts.push_back(n);
  }
  if (multi_view_only) *multi_view_only = multi_only;
  // The best candidate and the curve's median.
  std::vector<double> valid;
  int best = -1;
  for (std::size_t k = 0; k < out->agreement_px.size(); ++k) {
    const double v = out->agreement_px[k];
    if (!std::isfinite(v)) continue;
    valid.push_back(v);
    if (best < 0 || v < out->agreement_px[best]) best = static_cast<int>(k);
  }
  if (best < 0) {
    out->status = SyncStatus::kNoOverlap;
    out->message = "no offset within ±" + MessageNumber(o.max_offset_s) + " s gives " +
                   std::to_string(o.min_points) +
                   " points seen together with a synchronised camera";
    return;
  }
  std::nth_element(valid.begin(), valid.begin() + valid.size() / 2, valid.end());
  const double median = valid[valid.size() / 2];
  const double low = out->agreement_px[best];
  const double depth = median - low;
  out->frame_offset = out->candidate_offsets[best];
  out->points = counts[best];
  double most = -1.0;
  for (const int s : synced) {
    const double score = SharedKeyScore(cam, cams[s]);
    if (score > most) {
      most = score;
      out->synced_against = s;
    }
  }
  if (valid.size() < 5 || !(depth >= o.min_depth_fraction * median)) {
    out->status = SyncStatus::kInsufficient;
    out->message = "no offset agrees distinctly better than the others (best " +
                   MessageNumber(low) + " px, median " + MessageNumber(median) + " px over " +
                   std::to_string(valid.size()) +
                   " offsets): too little motion or too short footage";
    return;
  }
  const double overlap_s = (last_frame[best] - first_frame[best] + 1) / o.fps;
  if (overlap_s < o.min_overlap_s) {
    out->status = SyncStatus::kInsufficient;
    out->message = "too short to decide: at its best offset, " + std::to_string(out->frame_offset) +
                   " frames, it shares points with the others over " + MessageNumber(overlap_s) +
                   " s only (at least " + MessageNumber(o.min_overlap_s) + " s needed)";
    return;
  }
  const double inlier_fraction =
      static_cast<double>(inliers[best]) / static_cast<double>(counts[best]);
  // Nearest frames, not instants: a fast point is up to half a frame's motion off, so half the
  // final requirement.
  if (inlier_fraction < 0.5 * o.min_inlier_fraction) {
    out->status = SyncStatus::kInsufficient;
    out->message = "no offset within ±" + MessageNumber(o.max_offset_s) +
                   " s makes the cameras agree: at the best, " + std::to_string(out->frame_offset) +
                   " frames, only " + MessageNumber(100.0 * inlier_fraction) +
                   " % of the points lie within " + MessageNumber(o.inlier_px) +
                   " px (too short an overlap, or an offset beyond the search)";
    return;
  }
  // Rivals: other local minima nearly as deep; clarity: how far the deepest other local
  // minimum lies above the best, in units of the curve's depth.
  std::vector<int> rivals;
  const int nk = static_cast<int>(out->agreement_px.size());
  double second = median;
  for (int k = 0; k < nk; ++k) {
    if (std::abs(k - best) <= 2) continue;
    const double v = out->agreement_px[k];
    if (!std::isfinite(v)) continue;
    bool local_min = true;
    for (int q = std::max(0, k - 2); q <= std::min(nk - 1, k + 2) && local_min; ++q) {
      if (q != k && std::isfinite(out->agreement_px[q]) && out->agreement_px[q] < v)
        local_min = false;
    }
    if (!local_min) continue;
    second = std::min(second, v);
    if (v < low + o.ambiguity_fraction * depth) rivals.push_back(k);
  }
  if (clarity) *clarity = (second - low) / depth;
  if (!rivals.empty()) {
    std::sort(rivals.begin(), rivals.end(),
              [&](int a, int b) { return out->agreement_px[a] < out->agreement_px[b]; });
    out->rivals.push_back(out->candidate_offsets[best]);
    std::string list = std::to_string(out->candidate_offsets[best]);
    for (const int k : rivals) {
      out->rivals.push_back(out->candidate_offsets[k]);
      list += ", " + std::to_string(out->candidate_offsets[k]);
    }
    out->status = SyncStatus::kAmbiguous;
    out->message = "frame offsets " + list + " agree about equally well (" + MessageNumber(low) +
                   " vs " + MessageNumber(out->agreement_px[rivals[0]]) +
                   " px): a periodic or slow motion";
    return;
  }
  out->status = SyncStatus::kSynced;
}

}  // namespace kt::reconstruct::internal
