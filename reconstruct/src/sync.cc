#include "kinetrace/reconstruct/sync.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"
#include "sync_internal.h"
#include "tag_centre.h"

namespace kt::reconstruct {

using internal::SyncCamera;
using internal::SyncPt;
using internal::SyncTiming;

std::string_view ToString(SyncStatus status) {
  switch (status) {
    case SyncStatus::kReference:
      return "reference";
    case SyncStatus::kSynced:
      return "synced";
    case SyncStatus::kAmbiguous:
      return "ambiguous";
    case SyncStatus::kNoOverlap:
      return "no_overlap";
    case SyncStatus::kInsufficient:
      return "insufficient";
  }
  return "insufficient";
}

bool SyncResult::ok() const {
  for (const CameraSync& c : cameras) {
    if (c.status != SyncStatus::kReference && c.status != SyncStatus::kSynced) return false;
  }
  return true;
}

SyncFrames SyncPointsOfTags(const std::vector<std::vector<vision::TagDetection>>& frames,
                            const MarkerMap& map, const Camera& camera) {
  SyncFrames out(frames.size());
  for (std::size_t k = 0; k < frames.size(); ++k) {
    for (const vision::TagDetection& d : frames[k]) {
      if (map.TagIndex(d.id) < 0) continue;
      const long base = 5L * d.id;
      Eigen::Vector2d centre;
      if (internal::TagCentre(camera, d, &centre)) out[k].push_back({base, centre});
      for (int i = 0; i < 4; ++i) out[k].push_back({base + 1 + i, d.corners[i]});
    }
    std::sort(out[k].begin(), out[k].end(),
              [](const SyncPoint& a, const SyncPoint& b) { return a.key < b.key; });
  }
  return out;
}

namespace {

// The next camera to synchronise: the unsynchronised one sharing the most point keys (weighted
// by how often both saw them) with the synchronised ones; −1 when none shares any.
int NextCamera(const std::vector<SyncCamera>& cams, const std::vector<bool>& done) {
  int best = -1;
  double best_score = 0.0;
  for (std::size_t c = 0; c < cams.size(); ++c) {
    if (done[c]) continue;
    double score = 0.0;
    for (std::size_t s = 0; s < cams.size(); ++s) {
      if (!done[s] || !cams[s].usable) continue;
      score += internal::SharedKeyScore(cams[c], cams[s]);
    }
    if (score > best_score) {
      best_score = score;
      best = static_cast<int>(c);
    }
  }
  return best;
}

std::vector<int> SyncedList(const std::vector<SyncCamera>& cams, const std::vector<bool>& done) {
  std::vector<int> out;
  for (std::size_t s = 0; s < done.size(); ++s) {
    if (done[s] && cams[s].usable) out.push_back(static_cast<int>(s));
  }
  return out;
}

// Synchronises camera c against the cameras synchronised so far; `searched` (optional): its
// integer search against exactly those cameras, already done (with its multi-view choice).
void SynchroniseCamera(std::vector<SyncCamera>& cams, int c, const Rig& rig, const SyncOptions& o,
                       std::vector<bool>* done, CameraSync* out,
                       const CameraSync* searched = nullptr, bool searched_multi_view = false) {
  const std::vector<int> synced = SyncedList(cams, *done);
  bool multi_view_only = searched_multi_view;
  if (searched != nullptr) {
    *out = *searched;
  } else {
    internal::SearchIntegerOffset(cams, c, synced, rig, o, out, nullptr, &multi_view_only);
  }
  (*done)[c] = true;
  if (out->status != SyncStatus::kSynced) {
    cams[c].usable = false;  // tried; it cannot help the others
    return;
  }
  if (o.integer_only) {
    cams[c].timing = {out->frame_offset, 0.0, 1.0};
    out->message = "frame_offset " + std::to_string(out->frame_offset) + " (integer search only)";
    return;
  }
  internal::RefineTiming(cams, c, synced, rig, o, multi_view_only, false, out);
  if (out->status != SyncStatus::kSynced) return;
  cams[c].timing = {out->frame_offset, out->time_offset_s, out->rate_ratio};
}

void Validate(const std::vector<SyncFrames>& tracks, const Rig& rig, const SyncOptions& o) {
  if (tracks.size() != rig.size()) {
    throw Error::Usage("sync: " + std::to_string(tracks.size()) + " point tracks for " +
                       std::to_string(rig.size()) + " cameras");
  }
  if (!(o.fps > 0.0) || !std::isfinite(o.fps)) throw Error::Usage("sync: fps must be positive");
  if (o.reference < 0 || o.reference >= static_cast<int>(tracks.size())) {
    throw Error::Usage("sync: reference camera " + std::to_string(o.reference) + " out of range");
  }
  if (!(o.max_offset_s > 0.0) || !(o.cap_px > 0.0) || !(o.window_s > 0.0)) {
    throw Error::Usage("sync: max_offset_s, cap_px and window_s must be positive");
  }
}

}  // namespace

SyncResult EstimateSync(const std::vector<SyncFrames>& tracks, const Rig& rig,
                        const SyncOptions& o) {
  Validate(tracks, rig, o);
  const auto t0 = std::chrono::steady_clock::now();
  const int nc = static_cast<int>(tracks.size());
  std::vector<SyncCamera> cams;
  cams.reserve(nc);
  const internal::SyncKeys keys = internal::CollectSyncKeys(tracks, o.tag_size_m > 0.0);
  for (int c = 0; c < nc; ++c) {
    cams.push_back(internal::PrepareSyncCamera(tracks[c], rig.camera(c), keys));
  }
  SyncResult result;
  result.cameras.resize(nc);
  std::vector<bool> done(nc, false);
  for (int c = 0; c < nc; ++c) result.cameras[c].name = rig.camera(c).name();
  CameraSync& ref = result.cameras[o.reference];
  ref.status = SyncStatus::kReference;
  ref.message = "the reference camera";
  cams[o.reference].timing = SyncTiming{};
  done[o.reference] = true;

  // The first camera against the reference alone: of all, the one whose agreement curve has
  // the clearest minimum (two views see only the motion across their epipolar lines).
  // Its search is kept: at step 1 the reference is the only synchronised camera.
  int first = -1;
  double first_clarity = -1.0;
  CameraSync first_search;
  bool first_multi_view = false;
  for (int c = 0; c < nc; ++c) {
    if (done[c]) continue;
    CameraSync trial = result.cameras[c];
    double clarity = 0.0;
    bool multi_view = false;
    internal::SearchIntegerOffset(cams, c, {o.reference}, rig, o, &trial, &clarity, &multi_view);
    if (trial.status == SyncStatus::kSynced && clarity > first_clarity) {
      first_clarity = clarity;
      first = c;
      first_search = std::move(trial);
      first_multi_view = multi_view;
    }
  }
  for (int step = 1; step < nc; ++step) {
    const bool first_step = step == 1 && first >= 0;
    const int c = first_step ? first : NextCamera(cams, done);
    if (c < 0) break;
    SynchroniseCamera(cams, c, rig, o, &done, &result.cameras[c],
                      first_step ? &first_search : nullptr, first_multi_view);
  }
  // Once every camera is placed, each is refined again against all the others: the first one was
  // placed against the reference alone (epipolar distances only).
  for (int round = 0; round < (o.integer_only ? 0 : o.refine_rounds); ++round) {
    for (int c = 0; c < nc; ++c) {
      if (c == o.reference || result.cameras[c].status != SyncStatus::kSynced) continue;
      std::vector<int> others;
      for (int s = 0; s < nc; ++s) {
        if (s != c && cams[s].usable && done[s]) others.push_back(s);
      }
      int multi = 0;
      for (const int s : others) multi += s != o.reference;
      CameraSync refined = result.cameras[c];
      internal::RefineTiming(cams, c, others, rig, o, multi > 0 && others.size() >= 2, true,
                             &refined);
      if (refined.status != SyncStatus::kSynced) continue;
      refined.candidate_offsets = result.cameras[c].candidate_offsets;
      result.cameras[c] = std::move(refined);
      cams[c].timing = {result.cameras[c].frame_offset, result.cameras[c].time_offset_s,
                        result.cameras[c].rate_ratio};
    }
  }
  for (int c = 0; c < nc; ++c) {
    CameraSync& out = result.cameras[c];
    if (!done[c]) {
      out.status = SyncStatus::kNoOverlap;
      out.message = "shares no tag or board point with any synchronised camera";
    }
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return result;
}

}  // namespace kt::reconstruct
