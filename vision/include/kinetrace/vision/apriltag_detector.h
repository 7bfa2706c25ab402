// AprilTag detection in 8-bit grey images: libapriltag 3.3 behind OpenCV's pixel convention and
// one corner order, and the full-resolution corner refinement (RefineTagCorners).
//
// Pixel convention (every function here): OpenCV's — pixel centres at integer coordinates, (0, 0)
// is the centre of the top-left pixel, so the image spans [−0.5, width − 0.5] × [−0.5, height −
// 0.5]. libapriltag 3.3 reports corners with (0, 0) at the top-left corner of the first pixel
// (+0.5 px in both axes with quad_decimate 1 and refine_edges off); its corner order p[0..3] is
// bottom-left, bottom-right, top-right, top-left of the upright tag, so our corner k is
// libapriltag's p[3 − k] − (0.5, 0.5). Its raw corners keep a blur-dependent bias on top
// (measured offsets +0.437 / +0.466 / +0.484 px for blur σ 0 / 0.8 / 1.5 px), which the default
// full-resolution refinement (RefineTagCorners) removes (bias < 0.001 px, RMS 0.06 → 0.01 px on
// 160 px tags; with quad_decimate 2 on a 720p frame, RMS 0.60 → 0.04 px). Tests on supersampled
// synthetic images with corners at known coordinates prove the conversion
// (tests/vision/apriltag_detector_test.cc).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace kt::vision {

// One AprilTag.
struct TagDetection {
  int id = -1;
  // Corners of the tag's black square, OpenCV convention. Order as the tag is seen from the
  // front in its upright orientation (the tag's own frame: x right, y down): 0 = top-left,
  // 1 = top-right, 2 = bottom-right, 3 = bottom-left.
  std::array<Eigen::Vector2d, 4> corners;
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();  // libapriltag's centre, OpenCV convention
  double decision_margin = 0.0;                      // libapriltag's decoding quality
  int hamming = 0;                                   // bits corrected
};

struct AprilTagOptions {
  double quad_decimate = 1.0;  // ≥ 1
  int threads = 1;             // 1…256
  // libapriltag's own edge snapping. It mixes pixel conventions (see the file comment): leave it
  // off for corners in a known convention.
  bool libapriltag_refine_edges = false;
  // Full-resolution refinement (RefineTagCorners) of every detected tag; families with a
  // reversed border (tagStandard*, tagCircle*, tagCustom*) are left unrefined.
  bool refine_corners = true;
  // libapriltag's quad-threshold qtp.min_white_black_diff (0…255; default = libapriltag's, 5): a
  // 4 × 4-pixel tile (of the decimated image) whose grey-level range over its 3 × 3 tile
  // neighbourhood is below this is left out of the segmentation, so tags of lower contrast are
  // lost. The default segments nearly every texture edge of a busy background, and segmentation
  // (union-find + clusters) is ≈ 80 % of libapriltag's time on a textured 720p frame; 40 cut
  // decimation 1 from 54 to 21 ms CPU per frame on the rendered walking clip
  // (bench/detect_bench.cc) with the same tags found.
  int min_white_black_diff = 5;
  // libapriltag's qtp.min_cluster_pixels (≥ 0; default = libapriltag's, 5): smaller boundary
  // clusters are not fitted.
  int min_cluster_pixels = 5;
};

// libapriltag detector for one tag family. Owns the apriltag_detector_t and its family.
// Thread-compatible (one Detect at a time per object); move-only.
class AprilTagDetector {
 public:
  // Families: tag36h11, tag25h9, tag16h5, tag36h10, tagStandard41h12, tagStandard52h13,
  // tagCircle21h7, tagCircle49h12, tagCustom48h12. Throws kt::Error (kBadInput) for an unknown
  // family, kUsage for quad_decimate < 1, threads outside 1…256, min_white_black_diff outside
  // 0…255 or min_cluster_pixels < 0.
  explicit AprilTagDetector(const std::string& family, const AprilTagOptions& options = {});
  ~AprilTagDetector();
  AprilTagDetector(AprilTagDetector&& other) noexcept;
  AprilTagDetector& operator=(AprilTagDetector&& other) noexcept;
  AprilTagDetector(const AprilTagDetector&) = delete;
  AprilTagDetector& operator=(const AprilTagDetector&) = delete;

  const std::string& family() const { return family_; }
  const AprilTagOptions& options() const { return options_; }
  // Cells across the tag's black square (8 for tag36h11) and whether the family's black border
  // lies inside a white one (then RefineTagCorners does not apply).
  int cells_across() const;
  bool reversed_border() const;
  // Changes the decimation of later Detect calls (≥ 1; kt::Error kUsage otherwise, or for a
  // moved-from detector). Cheap, unlike constructing a detector (libapriltag builds its decoding
  // table then: ≈ 0.4 M entries for tag36h11).
  void set_quad_decimate(double quad_decimate);

  // Detects every tag of the family (any id) in a grey image (row stride in bytes ≥ width).
  // Returns no tags for an empty image; kt::Error (kUsage) for a null buffer with a non-zero size
  // or stride < width, or a moved-from detector.
  std::vector<TagDetection> Detect(const std::uint8_t* gray, int width, int height,
                                   int stride) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string family_;
  AprilTagOptions options_;
};

// Refines the four corners of a tag's black square at full resolution: each edge is located with
// subpixel precision (mid-level crossing of the intensity profile across it, sampled ≈ every
// pixel along the middle 70 % of the edge), a line is fitted to each edge (outliers > 0.75 px
// dropped) and adjacent lines are intersected. The black square must be darker than what
// surrounds it (a white ring or Kalibr gaps); `cells_across` (8 for tag36h11) bounds the profile
// length so that it stays within the border cell. Unbiased under symmetric blur. Returns false
// and leaves `corners` unchanged when an edge has too few usable samples or a corner would move
// more than the profile half-length.
bool RefineTagCorners(const std::uint8_t* gray, int width, int height, int stride, int cells_across,
                      std::array<Eigen::Vector2d, 4>* corners);

}  // namespace kt::vision
