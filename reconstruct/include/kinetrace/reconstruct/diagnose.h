// The decision stage: tells systematic error (fix the cause) from random error (smooth it) using
// the residuals that triangulation leaves, before smoothing runs.
//
// Inputs are what `kinetrace reconstruct` writes: the triangulated landmarks (C3D: positions,
// camera masks), the per-observation residual table (ReadObservationTable) and the claimed
// calibration, plus the tag size for the known rigid distances. Checks:
//  * per camera, held out: every observation is compared with the point triangulated from the
//    OTHER cameras (Gauss–Newton from the reconstructed position), so a biased camera does not
//    smear its bias into its own residual. Mean signed held-out residual with a cluster-robust
//    standard error (frames are the clusters), and the held-out residual regressed on the
//    landmark's image velocity (px/s, central differences of the camera's own pixel track),
//    which estimates the camera's time offset.
//  * jointly (Ceres): small per-camera corrections — rotation about the camera centre (3),
//    2-D pixel offset (2), time offset (1, times the image velocity) — with the 3-D points free.
//    Gauge: the time offsets sum to zero (a common offset is a shift of the whole capture and
//    unobservable); rotations and offsets have weak priors (σ 1.1°, 20 px) that pin nearly
//    unobservable combinations. Reported time offsets are relative to the median camera. The
//    covariance of the corrections comes from the Schur complement of the points; a camera is
//    systematic when a correction is significant (Wald test) AND larger than its practical
//    floor, kind = the component with the largest image effect (`camera_pose`, `camera_bias`,
//    `time_offset`). A pan/tilt rotation and a 2-D pixel offset move the image alike up to
//    the rotation's second-order field, which for a subject filling a small part of the image
//    is far below the noise: the verdict tests their well-determined sum (the equivalent image
//    shift) and the roll (always `camera_pose`); a shift is `camera_pose` only when the
//    second-order field demands a rotation, otherwise `camera_bias` with kind_ambiguous set
//    unless the field demands an offset.
//  * residual field over a grid of image cells after the joint corrections: significant
//    spatial structure above a floor is `distortion`.
//  * per landmark: lag-1 autocorrelation of the residual series (seed eq. 23; systematic when
//    above the 10 % tolerance, significant, and its correlated part above landmark_floor_px),
//    chi-square of the residuals normalized by the
//    detector noise, robust outlier counts; the noise level σ per coordinate in metres (pixel
//    noise propagated through the triangulation geometry, Cramér–Rao).
//  * rigid distances: tag sides (= tag size) and diagonals (= √2·tag size) from the landmark
//    names `<segment>_<id>_0..3`, and distances between tag centres of one segment (length
//    unknown: spread and position dependence only). A pooled relative bias is `scale`, a pooled
//    dependence on the position in the volume is `scale` (position dependent).
//  * per time window: transient per-camera shifts of the held-out residual (`camera_bias`) and
//    bursts of outliers (`outliers`).
// Evidence: a camera whose tests rest on fewer than min_camera_observations observations, a
// landmark with fewer than min_landmark_samples residual components, and a run whose noise
// estimate rests on fewer than min_noise_points points are `insufficient`, never `random`: what
// could not be checked is not reported as fine. The overall verdict is systematic when anything
// is systematic (evidence of an error stays evidence), else insufficient when the run or any
// camera could not be tested (a landmark alone does not decide it), else random.
// Thresholds: every test runs at the level false_alarm_rate / (number of tests) (Bonferroni), so
// a capture with random errors only gets a systematic verdict with probability at most
// false_alarm_rate when the noise is independent between frames; practical-size floors keep
// statistically significant but negligible effects random. Results do not depend on the thread
// count.
#pragma once

#include <Eigen/Core>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include "kinetrace/core/marker_trajectories.h"
#include "kinetrace/core/rig.h"
#include "kinetrace/reconstruct/error_kind.h"
#include "kinetrace/reconstruct/reconstruction.h"
#include "kinetrace/reconstruct/triangulation.h"

namespace kt::reconstruct {

// The decision stage's verdict: the residuals are consistent with random detection noise, they
// show a systematic error, or there are too few observations to tell. One spelling in reports
// and run state: ToString / FromString.
enum class Verdict { kRandom, kSystematic, kInsufficient };
const char* ToString(Verdict verdict);  // "random", "systematic", "insufficient"
// The inverse of ToString; throws kt::Error (kBadInput, no file) for any other text.
Verdict VerdictFromString(std::string_view text);
// Systematic wins over insufficient: evidence of an error stays evidence.
inline Verdict VerdictOf(bool systematic, bool insufficient = false) {
  return systematic ? Verdict::kSystematic
                    : (insufficient ? Verdict::kInsufficient : Verdict::kRandom);
}

struct DiagnoseOptions {
  // Probability that data with random errors only gets any systematic verdict.
  double false_alarm_rate = 0.001;
  // Detector noise σ (px, per image coordinate). ≤ 0: estimated robustly from the residuals
  // after the joint corrections.
  double noise_px = 0.0;
  // Practical-size floors: smaller effects stay random however significant.
  // |equivalent image shift| of a camera, and the RMS image displacement of a roll correction
  // (px): above the ≈ 0.3 px a good calibration from footage leaves, which long trials resolve.
  double bias_floor_px = 0.5;
  double pose_floor_px = 0.5;
  double time_offset_floor_ms = 2.0;  // |time offset| of a camera
  // RMS image displacement of a camera's rolling-shutter misfit (px; see ErrorKind
  // kRollingShutter).
  double rolling_shutter_floor_px = 0.3;
  // … and the part of it that the fit's other terms (offsets, affine image fields, time offsets)
  // could not explain as well (CameraDiagnosis::line_delay_unique_px): where few points are seen
  // by three cameras, the delay's column is nearly a combination of the others, and a large
  // delay that those cancel is no shutter.
  double rolling_shutter_unique_floor_px = 0.1;
  // A camera's joint-estimate verdicts (shift, roll, time offset) also need its corrections to
  // explain this much of its residuals (CameraDiagnosis::explained_px, px): shifts along the
  // epipolar lines of points seen by two cameras can be large and significant yet explain almost
  // nothing (docs/decisions.md, "Diagnose: explained-residual floor").
  double explained_floor_px = 0.1;
  double distortion_floor_px = 0.25;  // largest |mean residual| of a grid cell
  // A camera's detection noise over the other cameras' at the same tag size and image speed
  // (CameraDiagnosis::noise_ratio) above this is `camera_noise` (when significant): cameras of
  // one make in one rig differ by well under this where focus, exposure and mount are right.
  double camera_noise_ratio_floor = 2.0;
  // The noise model's cells (tag side in px by half octaves × image speed) hold at least this
  // many observations of a camera; the rest of its observations share one cell.
  int min_noise_cell_observations = 30;
  double scale_floor = 0.003;           // |relative bias| of known distances (0.3 %)
  double position_scale_floor = 0.003;  // relative distance change across the volume (±1 sd)
  double autocorr_tolerance = 0.1;      // lag-1 autocorrelation tolerance (seed eq. 23)
  // A landmark's residuals that are not white are systematic only when their correlated part
  // is of practical size as well (px; its RMS √ρ₁ · RMS for a slow component under white noise,
  // as the image error it shows: over √((2n − 3) / 2n) for points seen by n cameras):
  // a precise detector's errors on a slowly moving tag keep their pixel phase from frame to
  // frame, a few hundredths of a pixel that a long trial makes significant but that move the
  // landmark by well under a tenth of a millimetre.
  double landmark_floor_px = 0.1;
  // … and above this many times the detector noise σ (noise_px, or the one estimated): the
  // detections of clean footage keep their error from frame to frame (compression, tracking,
  // warm-started fits), single landmarks a correlated part of up to about 3.3 σ
  // (docs/decisions.md, "Sharpening the image libapriltag sees…").
  double landmark_floor_sigmas = 4.0;
  double outlier_sigma = 5.0;            // residual beyond this many σ is an outlier
  double outlier_fraction_floor = 0.01;  // fraction of outliers that counts as systematic
  // An outlier is also off by more than this (px; held-out residual less the camera's fitted
  // bias and time terms): the few tenths of a pixel a detector errs on an oblique or partly
  // hidden tag are beyond 5 σ of a precise detector's noise, but not a gross error.
  double outlier_floor_px = 0.5;
  // A landmark's, or a time window's, outliers are systematic only when they occur in at least
  // this many frames.
  int min_outlier_points = 3;
  // A known distance of one landmark pair is off only by more than this as well (m): the
  // sub-millimetre bias one tag's corner detection can carry is not a calibration error (the
  // pooled scale test over all pairs keeps the relative scale_floor alone).
  double distance_floor_m = 0.0005;
  // … and by more than this in the image (px: the bias times the mean of (fx + fy)/2 over depth
  // of the cameras that see the pair): 0.3 px of a tag's side is 0.15 px at each corner, what a
  // detector's bias on a small, blurred, compressed tag can be.
  double distance_floor_px = 0.3;
  double transient_floor_px = 0.5;  // |shift| of a camera within a time window
  int grid_cells = 4;               // residual field: cells per image axis
  int window_frames = 0;            // time windows; ≤ 0: one second of frames (≥ 10)
  int max_joint_points = 800;       // points (frame, landmark) in the joint Ceres estimate
  // Minimum evidence (see above; < 0 is kUsage). A camera's pose, bias and time-offset tests
  // are Wald tests on its 6 joint corrections from its observations in the joint estimate
  // (joint_observations): where each point is seen by only two cameras a point leaves 1 residual
  // dof, so 30 observations over-determine the 6 corrections five times, and its robust outlier
  // test needs ≥ 10 held-out residuals.
  int min_camera_observations = 30;
  // The estimated noise σ scales every χ² test: from points seen by ≥ 2 cameras (2n − 3 dof
  // each, ≥ 1), 100 points give ≥ 100 dof, σ to ≈ ±10 % (robust MAD); needed only when
  // noise_px ≤ 0 (estimated).
  int min_noise_points = 100;
  // A landmark's χ², whiteness and outlier tests need this many residual components (the same
  // 20 below which its metric noise falls back to the detector σ).
  int min_landmark_samples = 20;
  // Rig indices of cameras left out of the reconstruction on purpose (FixResult::
  // dropped_cameras; ApplyFixesVerified sets it for its diagnoses): not tested and not
  // insufficient, their first reason says so.
  std::vector<int> dropped_cameras;
  // CheckLandmarksMatchObservations (> 0): the largest distance (m) between a landmark position
  // and the point its observations' residuals imply: well above the table's and the C3D's
  // rounding (≈ 1e-6 m), well below any mix-up of files.
  double landmark_tolerance_m = 0.001;
  // Worker threads: 0 = all cores (kt::ResolveThreads; < 0 is kUsage). Results do not depend on
  // it.
  int threads = 0;
};

// One cell of a camera's detection-noise model: observations whose tag side in the image lies
// in [tag_px_min, tag_px_max) px and whose image speed lies in [speed_min, speed_max) px per
// frame; a tag without all four corners in that frame, or a landmark that is no tag corner, has
// the size range [0, ∞), an unknown speed [0, ∞). The cell of a camera's remaining observations
// (pooled = true: cells of too few samples) has 0 and ∞ for both. observations: the frames
// whose high-pass it holds (gross ones removed).
struct NoiseCell {
  double tag_px_min = 0.0, tag_px_max = std::numeric_limits<double>::infinity();
  double speed_min = 0.0, speed_max = std::numeric_limits<double>::infinity();
  bool pooled = false;
  long observations = 0;
  double sigma_px = std::numeric_limits<double>::quiet_NaN();  // per coordinate
};

struct CameraDiagnosis {
  std::string name;
  bool systematic = false;
  // Not systematic, and fewer than min_camera_observations joint_observations (or no joint
  // estimate): untested; the first reason says what is missing.
  bool insufficient = false;
  // kNone when random; else kCameraPose, kCameraBias, kTimeOffset, kRollingShutter,
  // kDistortion, kCameraNoise or kOutliers.
  ErrorKind kind = ErrorKind::kNone;
  // Of `kind`: camera_pose degrees, camera_bias px (equivalent shift), time_offset ms,
  // distortion px (largest cell), camera_noise px (noise_sigma_px), outliers fraction.
  double magnitude = 0.0;
  long observations = 0;  // inlier observations with a held-out residual
  // Inlier observations in the joint estimate: what its pose, bias and time-offset tests use.
  long joint_observations = 0;
  // Held-out residuals (observed − projection of the point triangulated without this camera).
  Eigen::Vector2d bias_px = Eigen::Vector2d::Zero();  // mean signed held-out residual
  Eigen::Vector2d bias_se_px = Eigen::Vector2d::Zero();
  double bias_chi2 = 0.0;  // mᵀ V⁻¹ m (2 dof)
  double held_out_rms_px = 0.0;
  double held_out_time_offset_ms = 0.0;  // regression on image velocity (with intercept)
  double held_out_time_offset_se_ms = 0.0;
  // Rolling shutter from the held-out residuals (HeldOutRollingShutter): the line delay the
  // camera's rows show (its claimed one plus the misfit; µs per row), the misfit's standard
  // error and its χ²₁ (design-effect corrected), and its RMS image effect (px).
  double line_delay_us = 0.0;
  double line_delay_se_us = 0.0;
  double line_delay_chi2 = 0.0;
  double line_delay_effect_px = 0.0;
  double line_delay_unique_px = 0.0;  // of it, what no other term of the fit explains (px RMS)
  // Joint estimate (corrections that make the claimed calibration fit; camera exposes at
  // t + time_offset_ms, relative to the median camera).
  Eigen::Vector3d rotation_deg = Eigen::Vector3d::Zero();  // axis-angle, camera frame
  Eigen::Vector2d offset_px = Eigen::Vector2d::Zero();
  double time_offset_ms = 0.0;
  double time_offset_se_ms = 0.0;
  // The well-determined summary of rotation + offset: the mean image displacement of the
  // correction (px) with its Wald χ² (2 dof), the same as a pan/tilt angle, and the roll. Both
  // χ² are divided by design_effect: the variance of the mean fitted residual with frames as
  // clusters over its variance for independent residuals (≥ 1; correlated detector errors).
  double design_effect = 1.0;
  Eigen::Vector2d shift_px = Eigen::Vector2d::Zero();
  double shift_chi2 = 0.0;
  double equivalent_rotation_deg = 0.0;
  double roll_deg = 0.0;
  double roll_chi2 = 0.0;
  double roll_effect_px = 0.0;
  double pan_tilt_chi2 = 0.0;  // Wald on (ω_x, ω_y) alone: weakly determined
  // camera_bias verdict where a pan/tilt error fits as well: the split between rotation and
  // 2-D offset is not determined by the data (only the rotation's second-order field tells).
  bool kind_ambiguous = false;
  double pose_effect_px = 0.0;  // RMS image displacement of the rotation + offset correction
  // What the joint corrections explain of this camera's residuals: √(max(0, Σ|r_claimed|² −
  // Σ|r_corrected|²) / n) over its joint observations that the claimed triangulation used (px).
  // Small where the corrections move along a direction the data barely sees (e.g. along the
  // epipolar lines of points seen by two cameras), however large they are.
  double explained_px = 0.0;
  // The image effect of the systematic verdict's kind (px RMS; 0 when random).
  double effect_px = 0.0;
  double pose_chi2 = 0.0;    // Wald, 3 dof
  double offset_chi2 = 0.0;  // Wald, 2 dof
  double time_chi2 = 0.0;    // Wald, 1 dof
  double grid_max_px = 0.0;  // largest |mean residual| of a grid cell after corrections
  double grid_chi2 = 0.0;    // Σ cells n·|mean|²/σ²
  int grid_dof = 0;
  // Outliers: observations whose held-out residual is a gross error (`outliers`), and points
  // seen by this camera and one other whose pair residual is (`pair_outliers`, the error of
  // either camera). outlier_fraction: the camera's estimated rate of gross errors among its
  // observations tested either way, with each pair outlier shared between its two cameras in
  // proportion to their estimated rates (an even split where the data cannot tell them apart).
  long outliers = 0;
  long pair_outliers = 0;
  double outlier_fraction = 0.0;
  // Detection noise of this camera from its own pixel tracks — what a cubic through 5
  // consecutive frames does not follow, so no other camera's error and no calibration error is
  // in it: the part of each detection's error that is new in its frame (an error kept from frame
  // to frame, as compression and tracking keep part of it, is not in it). By cells of tag size in
  // the image and image speed (blur); px per coordinate, NaN where no track has 5 consecutive
  // frames.
  double noise_sigma_px = std::numeric_limits<double>::quiet_NaN();
  // Its σ over another camera's in the cells both fill (the other's pooled where they share too
  // few) — of the other cameras the (lower) median one, so that with ≥ 4 cameras a second noisy
  // camera does not hide the first — with the standard error of that ratio (frame blocks as
  // clusters). Measured from one frame to the next and from one frame to the next but one (a
  // camera whose detections were interpolated onto the reference frames scatters far less at
  // the first only), the smaller of the two; NaN unless both can be compared. The image speed of
  // a cell is the camera's own: a noisier camera's slow tags read faster, which biases its
  // ratio down, not up.
  double noise_ratio = std::numeric_limits<double>::quiet_NaN();
  double noise_ratio_se = std::numeric_limits<double>::quiet_NaN();
  // Lag-1 autocorrelation of its triangulation residuals along each landmark's track (each
  // track about its own mean): how much of a residual the next frame keeps.
  double noise_lag1 = std::numeric_limits<double>::quiet_NaN();
  std::vector<NoiseCell> noise_cells;
  std::vector<std::string> reasons;
};

struct LandmarkDiagnosis {
  std::string name;
  bool systematic = false;
  // Not systematic, and fewer than min_landmark_samples samples: untested (first reason).
  bool insufficient = false;
  // kNone when random; else the kind of the systematic camera that explains it, kOutliers or
  // kUnexplained.
  ErrorKind kind = ErrorKind::kNone;
  long samples = 0;  // residual components used
  double noise_sigma_px = std::numeric_limits<double>::quiet_NaN();
  // Random noise per coordinate (m): the landmark's pixel noise through the geometry.
  double noise_sigma_m = std::numeric_limits<double>::quiet_NaN();
  double lag1_autocorr = std::numeric_limits<double>::quiet_NaN();
  double chi2_ratio = std::numeric_limits<double>::quiet_NaN();  // (σ_landmark / σ_detector)²
  // Gross errors per observation tested (held out, or by the pair residual of a point seen by
  // two cameras, which counts as one error in its two observations).
  double outlier_fraction = 0.0;
  std::vector<std::string> reasons;
};

struct DistanceDiagnosis {
  std::string pair;                                              // "A-B"
  int a = 0, b = 0;                                              // landmark indices
  double expected_m = std::numeric_limits<double>::quiet_NaN();  // NaN: unknown (segment pair)
  long samples = 0;
  // samples over the variance inflation of their lag-1 autocorrelation (AR(1): n (1 − ρ)/(1 + ρ),
  // ρ the pair's own about its mean, at least the known distances' pooled one, clamped to
  // [0, 0.9]); the known-length test is a Student-t test on this many.
  double effective_samples = 0.0;
  double mean_m = std::numeric_limits<double>::quiet_NaN();
  double bias_m = std::numeric_limits<double>::quiet_NaN();  // mean − expected
  double sd_m = std::numeric_limits<double>::quiet_NaN();
  Eigen::Vector3d slope = Eigen::Vector3d::Zero();  // d distance / d midpoint (m per m)
  bool systematic = false;
  ErrorKind kind = ErrorKind::kNone;  // kNone when random, else kScale
  std::vector<std::string> reasons;
};

struct WindowDiagnosis {
  int first_frame = 0, last_frame = 0;  // inclusive
  double start_s = 0.0, end_s = 0.0;
  bool systematic = false;
  // kNone when random; kCameraBias (transient shift of `camera`) or kOutliers.
  ErrorKind kind = ErrorKind::kNone;
  std::string camera;
  double magnitude = 0.0;  // px, or the outlier fraction (counted as for the landmarks)
  std::vector<std::string> reasons;
};

struct Diagnosis {
  bool systematic = false;  // overall
  // Overall, not systematic, and the run (noise_points < min_noise_points with the noise
  // estimated) or a camera could not be tested; findings say what is missing.
  bool insufficient = false;
  long noise_points = 0;              // points with ≥ 2 used observations (the noise estimate)
  std::vector<ErrorKind> kinds;       // distinct systematic kinds found (never kNone)
  std::vector<std::string> findings;  // reasons in words
  double noise_px = 0.0;              // detector noise used (given or estimated)
  double noise_px_estimated = 0.0;
  double scale_bias = std::numeric_limits<double>::quiet_NaN();  // pooled relative bias
  double scale_bias_se = std::numeric_limits<double>::quiet_NaN();
  Eigen::Vector3d scale_slope = Eigen::Vector3d::Zero();  // relative error per metre
  double threshold_alpha = 0.0;                           // per-test level
  int tests = 0;
  std::vector<CameraDiagnosis> cameras;
  std::vector<LandmarkDiagnosis> landmarks;
  std::vector<DistanceDiagnosis> distances;
  std::vector<WindowDiagnosis> windows;  // every window (systematic or not)
  double seconds = 0.0;
};

inline Verdict VerdictOf(const Diagnosis& d) { return VerdictOf(d.systematic, d.insufficient); }
inline Verdict VerdictOf(const CameraDiagnosis& c) {
  return VerdictOf(c.systematic, c.insufficient);
}
inline Verdict VerdictOf(const LandmarkDiagnosis& l) {
  return VerdictOf(l.systematic, l.insufficient);
}

// Runs every check. `landmarks` are the reconstructed landmarks (positions in metres, the time
// base gives the frame rate; names `<segment>_<id>_c|0..3` give the rigid distances),
// `observations` their 2-D observations with residuals (landmark indices into
// landmarks.marker_names(), camera indices into `claimed_rig`), `tag_size_m` the tag edge
// (≤ 0: tag distances not checked). Throws kt::Error (kBadInput) when an observation refers to
// a frame, landmark or camera outside the inputs, (kUsage) for invalid options. The residuals
// are taken to be those of `landmarks` under `claimed_rig` (CheckLandmarksMatchObservations
// verifies it; DiagnoseStage calls it).
Diagnosis Diagnose(const Rig& claimed_rig, const MarkerTrajectories& landmarks,
                   const std::vector<ObservationRecord>& observations, double tag_size_m,
                   const DiagnoseOptions& options = {});

// Checks that `observations` are the observation table of `landmarks` under `rig`: the table
// does not store the triangulated point, but its residuals do (observed − projected), so for
// every (frame, landmark) with ≥ 2 observations with a finite residual the point whose
// projections are pixel − residual (Gauss–Newton from the landmark position, ≤ 10 steps) must
// be within tolerance_m of the landmark position, and the landmark must be valid there. Throws
// kt::Error (kBadInput, file landmarks_file) naming both files, the count of disagreeing points
// and the worst otherwise: "landmarks and residual table do not belong together". Observations
// outside the inputs are skipped (Diagnose rejects them).
void CheckLandmarksMatchObservations(const Rig& rig, const MarkerTrajectories& landmarks,
                                     const std::vector<ObservationRecord>& observations,
                                     double tolerance_m, const std::string& landmarks_file,
                                     const std::string& observations_file);

// Writes the report JSON atomically: overall (random|systematic|insufficient), kinds (ToString of
// each), findings, noise_px, noise_points,
// scale, cameras [{name, verdict, kind, magnitude, bias_px [u,v], bias_se_px,
// held_out_rms_px, time_offset_ms, time_offset_se_ms, held_out_time_offset_ms,
// held_out_time_offset_se_ms, line_delay_us, line_delay_se_us, line_delay_effect_px,
// line_delay_unique_px, effect_px,
// rotation_deg, offset_px, kind_ambiguous, shift_px,
// equivalent_rotation_deg, roll_deg, pose_effect_px, explained_px, grid_max_px, outlier_fraction,
// noise {sigma_px, ratio, ratio_se, lag1, cells [{tag_px [min, max], speed_px_per_frame [min,
// max], pooled, observations, sigma_px}]}, observations, joint_observations, reasons}], landmarks
// [{name, verdict, kind, noise_sigma_m, noise_sigma_px, lag1_autocorr, chi2_ratio,
// outlier_fraction, samples, reasons}], distances
// [{pair, expected_m, bias_m, sd_m, samples, slope_m_per_m, verdict, kind, reasons}], windows
// [{first_frame, last_frame, start_s, end_s, verdict, kind, camera, magnitude, reasons}]. Every
// kind is its ToString spelling, null for kNone. Unknown numbers are null.
void WriteDiagnosisJson(const std::string& path, const Diagnosis& diagnosis);
// The same JSON as text.
std::string DiagnosisJson(const Diagnosis& diagnosis);

struct FixOptions {
  TriangulationOptions triangulation;
  bool drop_faulty_cameras = true;  // camera_pose, camera_bias, distortion verdicts
  bool apply_time_offsets = true;   // time_offset verdicts
  // camera_pose and camera_bias verdicts: re-orient the camera with the diagnosis' joint
  // estimate instead of dropping it. kJointEstimate: as fitted — rotated about its centre by
  // rotation_deg and the principal point shifted by offset_px (the model pixel
  // π(exp(ω)(R X + t)) + o); kRotationOnly: the offset turned into the pan/tilt that moves the
  // image centre alike (a bumped camera rotates; its principal point does not move). Only worth
  // it when verified: see ApplyFixesVerified. kOff: such cameras are dropped.
  enum class Reorientation { kOff, kJointEstimate, kRotationOnly };
  Reorientation reorient = Reorientation::kOff;
};

struct FixResult {
  MarkerTrajectories landmarks;                 // re-triangulated
  std::vector<ObservationRecord> observations;  // the corrected observations with residuals
  std::vector<std::string> actions;             // what was done, in words
  std::vector<int> dropped_cameras;
  std::vector<int> reoriented_cameras;
  std::vector<double> time_shift_s;  // per camera: observations re-timed by this (s)
  Rig rig;                           // the rig used for re-triangulation (re-oriented cameras)
  bool changed = false;
};

// Applies the safe corrections of `diagnosis`: cameras with a time_offset verdict get their
// observations re-timed (the camera exposed at t + δ, so frame f's pixel is interpolated from
// its own track at frame f − δ·fps: cubic Lagrange over 4 frames, linear at track ends,
// dropped without a neighbour); cameras with a camera_pose, camera_bias or distortion verdict
// are dropped (while at least 2 cameras remain; the worst first). Then every landmark is
// re-triangulated with the claimed rig. Scale and outlier verdicts are not fixed (the
// triangulator's robust camera subsets handle outliers).
FixResult ApplyFixes(const Rig& claimed_rig, const MarkerTrajectories& landmarks,
                     const std::vector<ObservationRecord>& observations, const Diagnosis& diagnosis,
                     const FixOptions& options = {});

// ApplyFixes with re-oriented cameras where the diagnosis localises a pose or bias error (both
// re-orientations tried; the one whose Diagnose of the result with the corrected rig has fewer
// systematic cameras, then fewer findings, then the lower outlier fraction, is kept, into
// *after). A re-oriented camera that is still systematic with a pose or bias error there is
// dropped instead (ApplyFixes without re-orientation, diagnosed again). A lab's 3-camera rig
// keeps all its cameras this way, where dropping one leaves most landmarks seen by a single
// camera. `tag_size_m` and `diagnose` as for Diagnose (its dropped_cameras replaced by those of
// the fix diagnosed); options.reorient is ignored.
FixResult ApplyFixesVerified(const Rig& claimed_rig, const MarkerTrajectories& landmarks,
                             const std::vector<ObservationRecord>& observations,
                             const Diagnosis& diagnosis, double tag_size_m,
                             const DiagnoseOptions& diagnose, Diagnosis* after,
                             const FixOptions& options = {});

// Triangulates every (frame, landmark) of `observations` (which need not be sorted) with the
// rig: positions, ray-distance residuals and camera masks in a MarkerTrajectories with
// `names` at `fps`, and the observations (sorted by frame, landmark, camera) with their
// residuals and used flags, as TriangulateDetections makes them.
ReconstructionResult TriangulateObservations(const Rig& rig,
                                             const std::vector<ObservationRecord>& observations,
                                             int num_frames, const std::vector<std::string>& names,
                                             double fps, const TriangulationOptions& options = {});

}  // namespace kt::reconstruct
