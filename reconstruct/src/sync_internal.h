// The steps of EstimateSync (sync.h): the points prepared per camera, the integer search and the
// sub-frame and rate refinement.
#pragma once

#include <Eigen/Core>
#include <cstdio>
#include <limits>
#include <string>
#include <unordered_map>
#include <vector>

#include "kinetrace/core/camera.h"
#include "kinetrace/core/rig.h"
#include "kinetrace/reconstruct/sync.h"

namespace kt::reconstruct::internal {

// `v` with 3 significant digits, for messages.
inline std::string MessageNumber(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", v);
  return buf;
}

// A point ready for scoring: normalized undistorted coordinates and its row's time offset (s).
struct SyncPt {
  long key = 0;
  int kid = 0;       // the key's dense index (SyncKeys)
  int partner = -1;  // a tag corner: the dense index of the next corner's key (else −1)
  Eigen::Vector2d x = Eigen::Vector2d::Zero();
  double row_s = 0.0;
};

// Every key of every camera, in a dense index; with tags, each corner's next corner.
struct SyncKeys {
  std::unordered_map<long, int> index;
  std::vector<int> partner;  // by dense index: the next corner's, −1 for none
  int size() const { return static_cast<int>(partner.size()); }
};
// `tags`: the keys are SyncPointsOfTags' (id·5 + 0 … 4).
SyncKeys CollectSyncKeys(const std::vector<SyncFrames>& tracks, bool tags);

// A camera's timing on the reference clock (sync.h's model).
struct SyncTiming {
  int frame_offset = 0;
  double time_offset_s = 0.0;
  double rate_ratio = 1.0;
  // Reference time of frame position k (s) and its inverse.
  double Time(double k, double fps) const {
    return (k / rate_ratio - frame_offset) / fps + time_offset_s;
  }
  double Frame(double t, double fps) const {
    return rate_ratio * ((t - time_offset_s) * fps + frame_offset);
  }
};

struct SyncCamera {
  std::vector<std::vector<SyncPt>> frames;  // by frame, sorted by key
  int keys = 0;                             // SyncKeys::size()
  std::vector<int> slot;                    // [frame · keys + kid]: index into frames, or −1
  // The point with dense key `kid` in frame `frame` (in range), or nullptr.
  const SyncPt* At(long frame, int kid) const {
    const int i = slot[static_cast<std::size_t>(frame) * keys + kid];
    return i < 0 ? nullptr : &frames[frame][i];
  }
  double focal_px = 1.0;  // mean focal length
  SyncTiming timing;
  bool usable = true;          // synchronised (or the reference)
  std::vector<bool> repeated;  // frames found to repeat the previous one
};

SyncCamera PrepareSyncCamera(const SyncFrames& frames, const Camera& camera, const SyncKeys& keys);

// How much two cameras could share: Σ over keys both saw of min(frames of a, frames of b).
double SharedKeyScore(const SyncCamera& a, const SyncCamera& b);

// The essential matrix E with x_a^T E x_b = 0 for normalized points of cameras a and b.
Eigen::Matrix3d EssentialBetween(const Camera& a, const Camera& b);

// Sampson distance (normalized units) of the correspondence x_a ↔ x_b under E.
double SampsonDistance(const Eigen::Matrix3d& E, const Eigen::Vector2d& xa,
                       const Eigen::Vector2d& xb);

// The point `key` of camera `cam` at frame position `phi` (frames): cubic (Catmull–Rom) through
// the four frames around it when all carry the point, else linear between the two, else false.
// `weight_sq` (optional): the sum of the squared interpolation weights (1 on a frame; the
// interpolated point's noise variance over a sample's).
bool InterpolatePoint(const SyncCamera& cam, int kid, double phi, Eigen::Vector2d* x,
                      double* weight_sq = nullptr);

// How well camera `c`'s points agree with the synchronised cameras `synced` at given instants:
// a point seen by two or more of them is triangulated from their views and reprojected into
// camera c (the 2-D distance), a point seen by one scores its epipolar (Sampson) distance. The
// other cameras' points are taken at their frame nearest the instant, or interpolated
// (InterpolatePoint) to it.
class AgreementScorer {
 public:
  // tag_size_m > 0: the points are tag points keyed as SyncPointsOfTags keys them, of this
  // size; a tag corner seen by one synchronised camera has its side checked too (TagSidePenalty).
  // Distances at or beyond cap_px may be returned at any value ≥ cap_px (their checks skipped).
  AgreementScorer(const std::vector<SyncCamera>& cams, int c, const std::vector<int>& synced,
                  const Rig& rig, double fps, double tag_size_m = 0.0,
                  double cap_px = std::numeric_limits<double>::infinity());
  // The distance (px) of point `p` of camera c taken at reference time `t_s` (its row offset
  // already added), or a negative value when no synchronised camera carries it then.
  // `views` (optional): how many synchronised cameras carried it (0: none; 1: the epipolar
  // distance; more: the reprojection distance).
  // `frame`: camera c's frame that carries p (for the tag-side check; −1: none).
  double Distance(const SyncPt& p, double t_s, bool interpolate, int* views = nullptr,
                  int frame = -1) const;

 private:
  // Synchronised camera si's view of point `key` at t_s (normalized; nearest frame or
  // interpolated) and its interpolation weights' sum of squares; false when it has none.
  bool View(std::size_t si, int kid, double t_s, bool interpolate, Eigen::Vector2d* x,
            double* weight_sq) const;
  // For a tag corner p seen by synchronised camera si only (at x_other): the side from p to the
  // next corner, triangulated from the two views, against the tag size — |side / size − 1| times
  // the side's image length in camera c (px); 0 when it cannot be checked.
  double TagSidePenalty(const SyncPt& p, const Eigen::Vector2d& x_other, std::size_t si, double t_s,
                        bool interpolate, int frame) const;

  const std::vector<SyncCamera>& cams_;
  const SyncCamera& own_;
  std::vector<int> synced_;
  double fps_;
  double focal_;
  double tag_size_m_;
  double cap_px_;
  Eigen::Matrix3d R_;  // camera c
  Eigen::Vector3d t_;
  std::vector<Eigen::Matrix3d> R_s_, E_;  // per synchronised camera: pose, essential with c
  std::vector<Eigen::Vector3d> t_s_;
  std::vector<double> focal_pair_;
};

// Step 1: the integer frame offset of camera `c` against the synchronised cameras `synced`;
// sets out->status (kSynced, kAmbiguous, kNoOverlap, kInsufficient), frame_offset, the agreement
// curve, rivals, points, synced_against and message; `clarity` (optional): how far the deepest
// other local minimum lies above the best in units of the curve's depth (median − best; 1 when
// there is none), 0 unless the search found a distinct minimum; `multi_view_only` (optional):
// whether only points seen by two or more synchronised cameras were scored (enough of them).
void SearchIntegerOffset(const std::vector<SyncCamera>& cams, int c, const std::vector<int>& synced,
                         const Rig& rig, const SyncOptions& o, CameraSync* out,
                         double* clarity = nullptr, bool* multi_view_only = nullptr);

// Steps 2 and 3: sub-frame offset, rate ratio (with standard errors) and repeated frames of camera
// `c` from its integer offset in `out`; sets frame_offset, time_offset_s, rate_ratio, the
// standard errors, repeated_frames, residual_px and message.
// `multi_view_only`: score only points seen by two or more synchronised cameras; `again`: start
// from the timing in `out` (a refinement round) instead of the windows' fit.
void RefineTiming(std::vector<SyncCamera>& cams, int c, const std::vector<int>& synced,
                  const Rig& rig, const SyncOptions& o, bool multi_view_only, bool again,
                  CameraSync* out);

}  // namespace kt::reconstruct::internal
