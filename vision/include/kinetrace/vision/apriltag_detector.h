// AprilTag detection in 8-bit grey images: libapriltag 3.3 behind OpenCV's pixel convention and
// one corner order, and the full-resolution corner refinement (RefineTagCorners).
//
// Pixel convention (every function here): OpenCV's — pixel centres at integer coordinates, (0, 0)
// is the centre of the top-left pixel, so the image spans [−0.5, width − 0.5] × [−0.5, height −
// 0.5]. libapriltag reports corners with (0, 0) at the top-left corner of the first pixel and in
// the order bottom-left, bottom-right, top-right, top-left of the upright tag; our corner k is
// libapriltag's p[3 − k] − (0.5, 0.5) (with quad_decimate 1 and libapriltag_refine_edges off;
// the measurements behind this are in docs/decisions.md, "libapriltag's pixel origin").
// Tests on supersampled synthetic images with corners at known coordinates prove the conversion
// (tests/vision/apriltag_detector_test.cc).
//
// Images are grey, 8 bits per pixel, row-major, with a row stride in bytes ≥ width; they are only
// read.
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
  int id = -1;  // index into the family's code book (0 … codes − 1)
  // Corners of the tag's detection quad (the black square of a normal-border family), px, OpenCV
  // convention. Order as the tag is seen from the front in its upright orientation (the tag's own
  // frame: x right, y down): 0 = top-left, 1 = top-right, 2 = bottom-right, 3 = bottom-left.
  std::array<Eigen::Vector2d, 4> corners;
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();  // libapriltag's centre, px, OpenCV convention
  // Where the image of the tag's centre lies from the crossing of the corners' diagonals (px):
  // zero for a flat tag. A tag bent round a limb has its corners behind its centre's tangent
  // plane, so the diagonals of its corners miss its centre; the whole-pattern fit of a bent tag
  // sets it (TemplateRefineStats::centre_offset_px).
  Eigen::Vector2d centre_offset_px = Eigen::Vector2d::Zero();
  double decision_margin = 0.0;  // libapriltag's decoding quality (≥ 0)
  int hamming = 0;               // bits corrected (≥ 0)
};

// libapriltag's settings. The defaults are libapriltag's own; callers with a reason to differ set
// their value where they build their options (board detection: calib::DetectionOptions; the
// tracker: TagTrackerOptions).
struct AprilTagOptions {
  double quad_decimate = 1.0;  // ≥ 1: libapriltag detects quads on an image subsampled this much
  int threads = 1;             // libapriltag worker threads, 1…256
  // libapriltag's own edge snapping. It mixes pixel conventions: leave it off for corners in a
  // known convention.
  bool libapriltag_refine_edges = false;
  // Full-resolution refinement (RefineTagCorners) of every detected tag; families with a
  // reversed border (tagStandard*, tagCircle*, tagCustom*) are left unrefined.
  bool refine_corners = true;
  // libapriltag's quad-threshold qtp.min_white_black_diff (grey levels, DN, 0…255): a 4 × 4-pixel
  // tile (of the decimated image) whose grey-level range over its 3 × 3 tile neighbourhood is
  // below this is left out of the segmentation, so tags of lower black–white contrast are lost.
  // Higher values skip more of a textured background and run faster (docs/decisions.md, "The
  // libapriltag contrast threshold").
  int min_white_black_diff = 5;
  // libapriltag's qtp.min_cluster_pixels (≥ 0): smaller boundary clusters are not fitted.
  int min_cluster_pixels = 5;
  // Bit errors a decode may correct, 0…3 (libapriltag's default 2). libapriltag builds a table of
  // every code word with up to this many bits flipped when the detector is made: at 2 that takes
  // seconds and hundreds of MB for the families of tens of thousands of codes (tagStandard52h13,
  // tagCircle49h12, tagCustom48h12), and 3 is only practical for small families.
  int max_bits_corrected = 2;
  // Unsharp-mask amount (0…16) of the copy of the image libapriltag segments and decodes
  // (SharpenForDetection, detection_sharpening.h); corners are refined on the original. 0 =
  // libapriltag on the image as given. Blurred, compressed small tags form quads and decode
  // more often when sharpened (docs/decisions.md, "Sharpening the image libapriltag sees").
  double sharpening = 0.0;
};

// libapriltag detector for one tag family. Owns the apriltag_detector_t and its family.
// Thread-compatible (one Detect at a time per object); move-only.
class AprilTagDetector {
 public:
  // Families: AprilTagFamilyNames() (apriltag_family.h). Throws kt::Error (kBadInput) for an
  // unknown family, kUsage for quad_decimate < 1 (or not finite), threads outside 1…256,
  // min_white_black_diff outside 0…255, min_cluster_pixels < 0, max_bits_corrected outside 0…3
  // or sharpening outside 0…16 (or not finite).
  explicit AprilTagDetector(const std::string& family, const AprilTagOptions& options = {});
  ~AprilTagDetector();
  AprilTagDetector(AprilTagDetector&& other) noexcept;
  AprilTagDetector& operator=(AprilTagDetector&& other) noexcept;
  AprilTagDetector(const AprilTagDetector&) = delete;
  AprilTagDetector& operator=(const AprilTagDetector&) = delete;

  const std::string& family() const { return family_; }
  const AprilTagOptions& options() const { return options_; }
  // Cells across the tag's detection quad (8 for tag36h11) and whether the family's black border
  // lies inside a white one (then RefineTagCorners does not apply). 0 / false when moved from.
  int cells_across() const;
  bool reversed_border() const;
  // Changes the decimation of later Detect calls (≥ 1; kt::Error kUsage otherwise, or for a
  // moved-from detector). Cheap, unlike constructing a detector (libapriltag builds its decoding
  // table then: ≈ 0.4 M entries for tag36h11).
  void set_quad_decimate(double quad_decimate);

  // Detects every tag of the family (any id) in a grey image, in libapriltag's order. Returns no
  // tags for an empty image (width or height ≤ 0); kt::Error (kUsage) for a null buffer with a
  // non-zero size or stride < width, or a moved-from detector. Never throws for image content.
  std::vector<TagDetection> Detect(const std::uint8_t* gray, int width, int height,
                                   int stride) const;
  // libapriltag's detections in `image` exactly as given: no sharpening and no corner
  // refinement whatever the options say, corners and centre in the image's own coordinates
  // (OpenCV convention). For callers that prepare the image themselves (DetectTagsInRegion
  // sharpens a crop from the whole frame). Errors as Detect.
  std::vector<TagDetection> DetectPrepared(const std::uint8_t* image, int width, int height,
                                           int stride) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string family_;
  AprilTagOptions options_;
};

// Refines the four corners (px, OpenCV convention, TagDetection order) of a tag's black square at
// full resolution: each edge is located with subpixel precision (mid-level crossing of the
// intensity profile across it, sampled ≈ every pixel along the middle 70 % of the edge), a line
// is fitted to each edge (outliers > 0.75 px dropped) and adjacent lines are intersected. The
// black square must be darker than what surrounds it (a white ring or Kalibr gaps);
// `cells_across` (8 for tag36h11) bounds the profile length so that it stays within the border
// cell. Unbiased under symmetric blur. Returns false and leaves `corners` unchanged for a null
// buffer, an image under 4 × 4 px, cells_across < 3, non-finite corners, when an edge has too few
// usable samples or a corner would move more than the profile half-length (≤ 3 px). Never throws.
bool RefineTagCorners(const std::uint8_t* gray, int width, int height, int stride, int cells_across,
                      std::array<Eigen::Vector2d, 4>* corners);

}  // namespace kt::vision
