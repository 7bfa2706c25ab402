// A libapriltag detector with the quad-threshold parameters exposed that AprilTagDetector
// leaves at libapriltag's defaults — used for speed on video (reconstruct::TagTracker).
//
// Output as AprilTagDetector: OpenCV's pixel convention (libapriltag's corners − 0.5 px, exact
// for integer decimation since libapriltag 3.3 maps decimated quads back with
// (p − 0.5)·d + 0.5 on a point-subsampled image) and kinetrace's corner order (our corner k is
// libapriltag's p[3 − k]).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "kinetrace/calib/detection.h"

namespace kt::calib {

struct TunedAprilTagOptions {
  AprilTagOptions base;  // decimation, threads, refinement (RefineTagCorners) as AprilTagDetector
  // libapriltag qtp.min_white_black_diff: a 4 × 4-pixel tile (decimated image) whose grey-level
  // range over its 3 × 3 tile neighbourhood is below this is left out of the segmentation, so
  // tags of lower contrast are lost. The default 5 segments nearly every texture edge of a busy
  // background, and segmentation (union-find + clusters) is ≈ 80 % of libapriltag's time on a
  // textured 720p frame; 40 cut decimation 1 from 59.6 to 21.6 ms CPU per frame on the rendered
  // walking clip (bench/detect_bench.cc) with the same tags found. 0…255.
  int min_white_black_diff = 5;
  // libapriltag qtp.min_cluster_pixels (≥ 0): smaller boundary clusters are not fitted.
  int min_cluster_pixels = 5;
};

// Thread-compatible (one Detect at a time per object); move-only.
class TunedAprilTagDetector {
 public:
  // Throws kt::Error (kBadInput) for an unknown family (the names of AprilTagDetector), kUsage
  // for quad_decimate < 1, nthreads outside 1…256, or the qtp values outside their ranges.
  explicit TunedAprilTagDetector(const std::string& family,
                                 const TunedAprilTagOptions& options = {});
  ~TunedAprilTagDetector();
  TunedAprilTagDetector(TunedAprilTagDetector&& other) noexcept;
  TunedAprilTagDetector& operator=(TunedAprilTagDetector&& other) noexcept;
  TunedAprilTagDetector(const TunedAprilTagDetector&) = delete;
  TunedAprilTagDetector& operator=(const TunedAprilTagDetector&) = delete;

  const TunedAprilTagOptions& options() const { return options_; }
  // Changes the decimation of later Detect calls (≥ 1; kt::Error kUsage otherwise). Cheap, unlike
  // constructing a detector (libapriltag builds its decoding table then: ≈ 0.4 M entries for
  // tag36h11).
  void set_quad_decimate(double quad_decimate);
  int cells_across() const;  // 8 for tag36h11
  bool reversed_border() const;

  // As AprilTagDetector::Detect (same errors).
  std::vector<TagDetection> Detect(const std::uint8_t* gray, int width, int height,
                                   int stride) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  TunedAprilTagOptions options_;
};

}  // namespace kt::calib
