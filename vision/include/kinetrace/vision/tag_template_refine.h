// Model-based AprilTag corner refinement: the whole known tag pattern (black border, data bits and
// the white ring, from libapriltag's code book) is fitted to the image by direct image alignment.
//
// Model of the grey level of pixel x (OpenCV convention: pixel centres at integers, the pixel
// covers [x − 0.5, x + 0.5]²):  m(x) = lo + (hi − lo) · W(x), where W is the pattern's white
// fraction (1 = white) seen through the homography H (pattern → image) and convolved with an
// isotropic image-space Gaussian of variance σ² + 1/12 (σ = lens/defocus blur, 1/12 = the pixel's
// box integration). The blur is carried into pattern coordinates with the local affine part of
// H⁻¹ at the pixel (covariance σ_eff² A Aᵀ, A = ∂s/∂x), where the axis-aligned cells make the
// Gaussian integral a sum of products of normal CDFs; the correlation of the two axes (oblique,
// rotated views) is added by the tetrachoric series of the bivariate normal CDF up to ρ⁴.
// H is parameterised by the four corners of the black square; the 11 unknowns (8 corner
// coordinates, σ, lo, hi) are found by Levenberg–Marquardt with analytic derivatives of W.
// Cost per tag: one pass over the pixels per iteration gives sums from which the cost, the
// normal equations and the best (lo, hi) for the geometry follow in closed form (no separate
// photometric pass); derivatives are taken with respect to the 8 homography entries (cheap per
// pixel: ∂s/∂h = −(∂s/∂x) ∂x/∂h) and mapped to the corners once per pass through the constant
// ∂h/∂corners; the per-pixel rows are reduced with one matrix product; scratch buffers are
// per thread and reused; the pass is also compiled for AVX2 + FMA (chosen at load time).
// Pixels used: those whose blur footprint (2.5 σ in pattern units) stays inside the pattern
// (black square plus its white ring); what lies outside the ring is never modelled.
//
// Accuracy and cost on rendered footage: docs/decisions.md, "The whole-pattern template fit".
//
// Images: 8-bit grey, row-major, row stride in bytes ≥ width, only read. Corners: px, OpenCV
// convention, in TagDetection order. Families: those whose AprilTagFamily::template_fit is set
// (apriltag_family.h).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

namespace kt::vision {

struct TemplateRefineOptions {
  // A fit whose corners move further than this (px) from the starting corners is rejected; a bent
  // fit (fit_bend) of a radius of at least the black square's edge may move them further by twice
  // that edge's sagitta (px).
  double max_corner_shift_px = 1.5;
  int max_iterations = 15;  // Levenberg–Marquardt iterations (≥ 1)
  // Converged once a step would move no corner coordinate by more than this (px, > 0); that
  // last step is taken without another evaluation.
  double step_tolerance_px = 0.02;
  // Starting blur σ (px, image space); the fit estimates it (kept within [0.05, 3] px).
  double initial_blur_px = 0.8;
  // Tags whose black square is shorter than this (mean edge, px, ≥ 0) are left unrefined.
  double min_edge_px = 8.0;
  // Fits whose RMS residual exceeds this fraction (> 0) of the fitted contrast (hi − lo) are
  // rejected (occlusion, wrong id, a pattern that is not there).
  double max_rms_fraction = 0.12;
  // A tag with one corner hidden by another object fits the rest of its pattern well, so its
  // overall RMS stays low while the hidden corner is extrapolated. Fits are also rejected when
  // the RMS residual of one quadrant of the pattern exceeds max_quadrant_rms_fraction of the
  // contrast and min_quadrant_rms_ratio times the best quadrant's (the ratio keeps fits in noisy
  // footage, whose quadrants are all alike). Fractions of the contrast, > 0; ratio ≥ 1.
  double max_quadrant_rms_fraction = 0.06;
  double min_quadrant_rms_ratio = 2.5;
  // A hidden corner tip spoils too little of its quadrant for that test, but the square of
  // 3 × 3 cells round the corner (half white ring, half black border) is poorly fitted: fits are
  // also rejected when that square's RMS residual, at one corner, exceeds
  // max_corner_rms_fraction of the contrast and min_corner_rms_ratio times the whole fit's RMS.
  // Fraction > 0; ratio ≥ 1 (∞: off).
  double max_corner_rms_fraction = 0.09;
  double min_corner_rms_ratio = 1.8;
  // AprilGrid (Kalibr) board tags: the four corner cells of the white ring are black, because
  // the board's gap squares touch every tag corner diagonally (each black-square corner is then
  // an X-junction). Needs a gap of at least one cell (tag_spacing · width_at_border ≥ 1).
  bool grid_gap_squares = false;
  // RefineDetection drops a tag whose pattern is cut by the image border (its corners are often
  // poor: a hidden ring cannot be checked). Off for board tags, whose X-junction corners do not
  // depend on the pattern and which carry the lens distortion at the border.
  bool reject_cut_by_border = true;
  // A tag stuck on a limb is bent round it, and a flat pattern fitted to it misplaces its corners
  // (by 0.4–1 px on a 60 mm tag round a 10–15 cm radius, and most such fits are rejected).
  // fit_bend: the tag's surface may also be bent: a tag wrapped without stretching round a
  // cylinder, to fourth order in its curvature, described by a curvature tensor B (3
  // coefficients in 1/cells of the pattern; B = κ c cᵀ for a cylinder of curvature κ across the
  // pattern direction c), seen through the camera's pinhole intrinsics below; the corners
  // returned are then the bent surface's. Each detection is fitted flat as without fit_bend, and
  // flat and bent again on pixels half a cell inside the white ring (the flat start misjudges
  // the ring's outer edge of a bent tag) from the flat corners and from cylinders across four
  // directions; the bent fit is used only when it lowers the residual sum of squares by more
  // than 30 × 3 σ² (a flat tag's small misfit of the model stays below it), then refitted on
  // pixels chosen for the bent surface. A bend must curve the tag away from the camera, as a
  // cylinder behind it does (the smaller curvature at least −1/4 of the larger, which is
  // positive): a bend towards it, the mirror of a small tag's pose, is not accepted, and is tried
  // once from the opposite bend. A tag whose bend is evident but that has no accepted bend away
  // from the camera is rejected (its flat fit is biased). A bent fit that moved a corner beyond
  // max_corner_shift_px (straight edges misplace a bent tag's corners) is fitted once more, all of
  // the above, from where it ended. Each coefficient has a zero-mean prior: a bend of
  // bend_prior_per_cell (1/cells, > 0) costs what a residual of 2 % of the contrast over the
  // whole fit does. Costs 3 fits per flat tag, up to 9 per bent one (twice that when fitted once
  // more). Accuracy: docs/decisions.md, "Tags bent round a limb" and "A bent tag's corners lie
  // off its straight-edged quad".
  bool fit_bend = false;
  double bend_prior_per_cell = 0.3;
  // A tag moving during the exposure is smeared along its image motion, which the isotropic blur
  // above does not describe (a fast foot: a box of 5–10 px along the motion). fit_motion_blur:
  // when the caller gives the tag's image motion (TagFitHint::motion_px, px per frame) and it is
  // at least min_motion_px, the pattern is also fitted smeared by a blur vector b (px, image
  // space, 2 fitted coefficients): the mean of the isotropically blurred pattern over the
  // positions x − t·b, t uniform in [−1/2, 1/2] (the midpoint rule, samples ≤ 0.5 px apart); its
  // corners are those of the exposure's middle. |b| stays within max_exposure_fraction ·
  // |motion_px| + 1 px and 16 px. The fitted pixels are those whose smeared footprint stays inside
  // the white ring, chosen for the smear the isotropic fit's extra blur suggests (σ² ≈ 0.6² +
  // |b|²/24), and once more for the smear found when that differs by more than 1 px. Not tried
  // when the isotropic fit is accepted with a blur that leaves no room for a 3 px smear. The
  // smeared fit is used when its smear is at least 3 px and it lowers the residual sum of
  // squares of an isotropic fit on the same pixels by more than 10 × 2 σ², or only it is
  // accepted; a tag whose smear is used is not also fitted bent (fit_bend). Costs 2–4 fits, half of
  // them over up to 33 samples of the pattern per pixel. min_motion_px ≥ 0, max_exposure_fraction
  // in (0, 1]. Accuracy: docs/decisions.md, "Motion blur in the pattern fit".
  bool fit_motion_blur = true;
  double min_motion_px = 2.0;
  double max_exposure_fraction = 1.0;
  // The camera's pinhole intrinsics (px, this image's OpenCV convention): focal lengths and
  // principal point. camera_fx ≤ 0: unknown, taken as fx = fy = the image's larger side with the
  // principal point at the image centre (the bend's direction in the image is then approximate).
  double camera_fx = 0.0, camera_fy = 0.0, camera_cx = 0.0, camera_cy = 0.0;
};

// What a fit found (filled also when it was rejected, as far as it got).
struct TemplateRefineStats {
  bool converged = false;
  bool cut_by_border = false;  // the pattern with its white ring is not wholly inside the image
  int iterations = 0;
  int pixels = 0;                    // pixels fitted
  double blur_px = 0.0;              // fitted σ (px)
  double black_dn = 0.0;             // fitted lo
  double white_dn = 0.0;             // fitted hi
  double rms_dn = 0.0;               // RMS residual (DN)
  double max_quadrant_rms_dn = 0.0;  // largest RMS residual of a pattern quadrant (DN)
  double min_quadrant_rms_dn = 0.0;  // smallest RMS residual of a pattern quadrant (DN)
  // Largest and smallest RMS residual (DN) of the square of 3 × 3 cells round a corner.
  double max_corner_rms_dn = 0.0;
  double min_corner_rms_dn = 0.0;
  double max_shift_px = 0.0;  // largest corner move
  // With fit_bend: the radius of the fitted bend's strongest curvature (cells of the pattern;
  // ∞ when flat or not fitted), and the bend's coefficients (b0, b1, b2 of B, 1/cells of the
  // pattern, in the pattern's own axes; zero when flat or not fitted).
  double bend_radius_cells = std::numeric_limits<double>::infinity();
  std::array<double, 3> bend = {0.0, 0.0, 0.0};
  // The image of the tag's centre minus the crossing of the fitted corners' diagonals (px): zero
  // for a flat or smeared fit; for a bent one, where the centre of the bent surface lies off the
  // diagonals of its corners (the centre of its tangent plane's homography).
  Eigen::Vector2d centre_offset_px = Eigen::Vector2d::Zero();
  // Levenberg–Marquardt fits Refine ran for this detection (1 for a flat tag without fit_bend or
  // a smear; more with them: the options say how many).
  int fits = 0;
  // With a motion fit used: the fitted blur vector b (px, image space; its sign is arbitrary);
  // zero otherwise.
  Eigen::Vector2d smear_px = Eigen::Vector2d::Zero();
};

// The cells of one tag, white ring included: total_width² values, row-major, 1 = white.
struct TagCellPattern {
  int total_width = 0;      // cells across the whole pattern (10 for tag36h11)
  int width_at_border = 0;  // cells across the black square (8 for tag36h11)
  std::vector<std::uint8_t> white;
};

// What a caller knows of a tag from earlier frames (a tracker, of its track), for Refine.
struct TagFitHint {
  // The tag's image motion per frame (px; e.g. the track's velocity), for fit_motion_blur;
  // zero: unknown.
  Eigen::Vector2d motion_px = Eigen::Vector2d::Zero();
  // The tag's bend as an earlier fit found it (TemplateRefineStats::bend; all zero: unknown or
  // flat). With fit_bend the bent fit also starts from it; the four cylinder starts are left out
  // when that fit is accepted and its bend evident (a tag keeps its bend from frame to frame,
  // which also keeps a bend's mirror solution from being chosen in one frame).
  std::array<double, 3> bend = {0.0, 0.0, 0.0};
};

// What TagTemplateRefiner::RefineDetection did with a detection.
enum class TemplateFitOutcome {
  kFitted,    // the fit was accepted; the corners are the fitted ones
  kKept,      // the fit could not run (unknown id, tag smaller than min_edge_px): the
              // edge-refined corners are kept as given
  kRejected,  // the fit ran and was rejected (too few usable pixels, no convergence, corners
              // moved too far, poor fit overall or in one quadrant: typically a tag partly
              // hidden by another), or could not run because the pattern with its white ring is
              // not wholly inside the image: the detection is not a reliable observation and
              // should be dropped
};

// Refines AprilTag corners by fitting the tag's pattern. Holds the code book of one family with a
// normal (black-inside-white) border. Thread-compatible; Refine is const and may run in parallel.
class TagTemplateRefiner {
 public:
  // Families: tag36h11, tag25h9, tag16h5, tag36h10. Throws kt::Error (kBadInput) for another
  // family, kUsage for impossible options (max_iterations < 1, non-positive or non-finite
  // max_corner_shift_px / initial_blur_px / step_tolerance_px, negative min_edge_px or
  // min_motion_px, max_rms_fraction ≤ 0, max_exposure_fraction outside (0, 1]).
  explicit TagTemplateRefiner(const std::string& family, const TemplateRefineOptions& options = {});

  // Whether the constructor accepts `family`.
  static bool Supports(const std::string& family);

  const std::string& family() const { return family_; }
  const TemplateRefineOptions& options() const { return options_; }
  int codes() const { return static_cast<int>(patterns_.size()); }
  // The pattern of tag `id` (kt::Error kUsage for an id outside [0, codes())).
  const TagCellPattern& pattern(int id) const;

  // Refines `corners` (OpenCV convention, order of TagDetection::corners: top-left, top-right,
  // bottom-right, bottom-left of the upright tag) of tag `id` in a grey image (row stride in
  // bytes ≥ width). Returns true and overwrites `corners` on an accepted fit; returns false and
  // leaves them unchanged when the id is unknown, the tag is smaller than min_edge_px, its
  // pattern (white ring included) is not wholly inside the image, too few pixels are usable, the
  // fit does not converge, moves a corner more than max_corner_shift_px or fits badly (see the
  // options). `hint` (optional): what is known of the tag from earlier frames (TagFitHint). Never
  // throws for image content; kt::Error (kUsage) for a null buffer or stride < width.
  bool Refine(const std::uint8_t* gray, int width, int height, int stride, int id,
              std::array<Eigen::Vector2d, 4>* corners, TemplateRefineStats* stats = nullptr,
              const TagFitHint* hint = nullptr) const;

  // Places tag `id` near `corners` (a predicted quad: px, OpenCV convention, TagDetection
  // order) for a later Refine: the quad is moved by every integer offset within ±radius_px on
  // both axes, and the offset where the pattern (white ring included, one value per cell at each
  // pixel centre, unblurred) correlates best with the image (Pearson correlation over the
  // pattern's pixels inside the image) is refined by a parabola through its neighbours along
  // each axis; `corners` are moved by that offset and `correlation` (optional) receives the best
  // correlation (−1…1). Returns false and leaves `corners` unchanged when the id is unknown,
  // the quad is degenerate or its mean edge under min_edge_px, fewer than half of the pattern's
  // pixels lie inside the image at the best offset, or the best correlation is below
  // `min_correlation`. Only a fit (Refine) tells whether the tag is there. Never throws for image
  // content; kt::Error (kUsage) for a null buffer, stride < width or radius_px outside 0…64.
  bool Locate(const std::uint8_t* gray, int width, int height, int stride, int id, int radius_px,
              double min_correlation, std::array<Eigen::Vector2d, 4>* corners,
              double* correlation = nullptr) const;

  // The one rule for detections (used by ReconstructSession and TagTracker): runs Refine and
  // tells whether the detection is to be used with fitted corners (kFitted), used with its
  // given corners because the fit could not run (kKept), or dropped (kRejected). `corners` is
  // overwritten only for kFitted. Errors as Refine.
  TemplateFitOutcome RefineDetection(const std::uint8_t* gray, int width, int height, int stride,
                                     int id, std::array<Eigen::Vector2d, 4>* corners,
                                     TemplateRefineStats* stats = nullptr,
                                     const TagFitHint* hint = nullptr) const;

 private:
  std::string family_;
  TemplateRefineOptions options_;
  std::vector<TagCellPattern> patterns_;
};

}  // namespace kt::vision
