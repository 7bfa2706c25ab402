// Internals of Diagnose() (diagnose.cc): the state its steps share and the steps themselves, one
// statistic per diagnose_*.cc file. Every step is deterministic and does not depend on the
// thread count (parallel steps write per index, in chunks of kChunk).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdio>
#include <limits>
#include <numbers>
#include <string>
#include <utility>
#include <vector>

#include "diagnose_internal.h"
#include "kinetrace/core/marker_trajectories.h"
#include "kinetrace/core/rig.h"
#include "kinetrace/reconstruct/diagnose.h"

namespace kt::reconstruct::internal {

inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
inline constexpr double kRadToDeg = 180.0 / std::numbers::pi;
// Observations, points or landmarks per ParallelFor chunk: fixed, so results do not depend on
// the thread count.
inline constexpr long kChunk = 256;

// printf-style text of up to three numbers (at most 255 characters).
inline std::string Fmt(const char* format, double a, double b = 0.0, double c = 0.0) {
  char buf[256];
  std::snprintf(buf, sizeof buf, format, a, b, c);
  return buf;
}

// The median (upper median for an even count) of v; NaN when empty.
double Median(std::vector<double> v);

// One 2-D observation of a landmark in a camera, with what the steps derive from it.
struct Obs {
  int frame = 0, landmark = 0, camera = 0;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  Eigen::Vector2d residual = Eigen::Vector2d::Constant(kNaN);  // from the table (px)
  Eigen::Vector2d velocity = Eigen::Vector2d::Constant(kNaN);  // image velocity (px/s)
  Eigen::Vector2d held_out = Eigen::Vector2d::Constant(kNaN);  // px
  // held_out whitened by its predictive covariance (1 + J_c H⁻¹ J_cᵀ in units of σ²).
  Eigen::Vector2d held_out_white = Eigen::Vector2d::Constant(kNaN);
  bool used = false;     // used by the claimed triangulation, with a finite residual
  bool inlier = false;   // finite residual within the outlier bound (for the estimates)
  bool outlier = false;  // robust outlier count (held-out residual)
  // Of a point seen by two cameras (no held-out residual): tested by the pair's triangulation
  // residual, and a gross error of either camera.
  bool pair_tested = false, pair_outlier = false;
  int point = -1;  // index of its (frame, landmark)
};

// One (frame, landmark): its observations are obs[begin, end).
struct Point {
  int frame = 0, landmark = 0;
  int begin = 0, end = 0;
};

// Cluster-robust mean of 2-D values; values of one cluster are added consecutively (a new id
// starts a new cluster).
struct ClusterMean {
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  long n = 0;
  std::vector<std::pair<Eigen::Vector2d, long>> clusters;  // (Σ v, count) per cluster
  int last_id = -1;
  void Add(int id, const Eigen::Vector2d& v);
  // Σ v / n; zero when empty.
  Eigen::Vector2d Mean() const;
  // Cluster-robust covariance of the mean (with the G / (G − 1) correction); NaN for fewer
  // than 2 clusters.
  Eigen::Matrix2d Covariance() const;
  // mᵀ V⁻¹ m; 0 when V is not finite and positive definite.
  double Chi2() const;
};

// Gauss–Newton refinement of x over n ≥ 2 observations (pixels against rig cameras), at most
// `iterations` steps (stops early below a 1e-10 m step). *hessian receives Σ JᵀJ at the last
// linearisation. False when a projection fails or a step is not finite.
bool RefinePoint(const Rig& rig, const Obs* const* obs, int n, Eigen::Vector3d* x, int iterations,
                 Eigen::Matrix3d* hessian);

// The per-test levels: false_alarm_rate / tests (Bonferroni) and its quantiles.
struct Thresholds {
  double alpha = 0.0;
  double z_alpha = 0.0;                 // one-sided normal quantile
  double q1 = 0.0, q2 = 0.0, q3 = 0.0;  // χ² quantiles with 1, 2, 3 dof
  double p_outlier = 0.0;               // P(|z| > outlier_sigma) for a 2-D Gaussian: exp(−k²/2)
  double outlier_fraction_floor = 0.0;
  // `count` gross errors among n tests are systematic: fraction above the floor and count
  // beyond the Poisson bound λ + z_α √λ + 1 with λ = n · p_outlier. False for n = 0.
  bool OutliersSignificant(double count, long n) const;
};
Thresholds MakeThresholds(int tests, const DiagnoseOptions& options);

// A known or unknown rigid distance between two landmarks.
struct RigidPair {
  int a, b;
  double expected;  // m; NaN: unknown (distances between tag centres of one segment)
};

// Parsed tag landmark name `<segment>_<id>_<k>` (k = c, 0..3).
struct TagName {
  bool ok = false;
  std::string segment, tag;  // tag = "<segment>_<id>"
  int corner = -1;           // -1 = centre
};
TagName ParseTagName(const std::string& name);
// The rigid pairs of tag landmarks: each tag's sides (tag_size_m) and diagonals (√2 ·
// tag_size_m) when tag_size_m > 0, tags in lexicographic order; then per segment (lexicographic)
// every pair of its tags in order of first appearance, by centre, else corner 0 (expected NaN).
std::vector<RigidPair> RigidPairs(const std::vector<std::string>& names, double tag_size_m);

// One camera's detection-noise model (EstimateCameraNoise).
struct CameraNoise {
  double sigma_px = kNaN;  // per coordinate, the camera's cells weighted by their observations
  double ratio = kNaN, ratio_se = kNaN;  // see CameraDiagnosis::noise_ratio
  bool matched = false;  // ratio from cells the other cameras fill (else their pooled noise)
  double lag1 = kNaN;
  int clusters = 0;  // frame blocks of the sandwich
  std::vector<NoiseCell> cells;
};

// The state the steps share, filled in the order of Diagnose().
struct DiagnoseContext {
  // Validates the options and resolves threads (throws Error::Usage for invalid options, a rig
  // of fewer than 2 cameras or threads < 0, Error::BadInput for landmarks without a frame rate).
  DiagnoseContext(const Rig& rig, const MarkerTrajectories& landmarks,
                  const DiagnoseOptions& options);

  const Rig& rig;
  const MarkerTrajectories& lm;
  const DiagnoseOptions& opt;
  int nc = 0, nl = 0, nf = 0;  // cameras, landmarks, frames
  double fps = 0.0;
  int threads = 1;  // resolved

  std::vector<Obs> obs;        // sorted by (frame, landmark, camera), one per camera and point
  std::vector<Point> points;   // in frame, landmark order
  std::vector<int> track;      // obs indices sorted by (landmark, camera, frame)
  double sigma_tri = 1.0;      // robust noise of the triangulation residuals (px)
  int stride = 1;              // frame subsample of the joint estimates
  JointInput joint_in;         // the joint estimate's input (inlier observations)
  std::vector<int> joint_obs;  // obs index per joint observation
  JointEstimate joint;
  double sigma = 0.0;                                    // detector noise used by the tests (px)
  std::vector<std::array<int, 2>> pair_outlier_cameras;  // the two cameras of each outlier pair
  std::vector<RigidPair> pairs;
  int window = 10, nw = 1;  // frames per time window, windows
  Thresholds th;
  // Per camera: the held-out regression r = a + v δ (zero when not estimable) and the number
  // of observations tested for gross errors (held-out or pair residual).
  std::vector<Eigen::Vector2d> camera_fit_a;
  std::vector<double> camera_fit_delta;
  std::vector<long> outlier_tests;
  std::vector<CameraNoise> camera_noise;  // per camera (EstimateCameraNoise; empty: not estimated)
  ErrorKind camera_cause = ErrorKind::kNone;  // kind of the systematic camera with the largest
                                              // effect, or kNone
};

// Observations from the table: throws Error::BadInput for an index outside the inputs; drops
// non-finite pixels and repeated (frame, landmark, camera); fills obs and points.
void CollectObservations(const std::vector<ObservationRecord>& records, DiagnoseContext* ctx);
// True when obs[a] and obs[b] are of one (landmark, camera) track.
bool SameTrack(const std::vector<Obs>& obs, int a, int b);
// Fills ctx->track and each observation's image velocity (px/s): central differences of its
// track at consecutive frames, one-sided at the track's ends, NaN without a neighbour frame.
void ComputeImageVelocities(DiagnoseContext* ctx);

// Robust noise σ (px per coordinate) of the triangulation residuals: 1.4826 · MAD over the
// residual components of used observations of points with ≥ 2, corrected for the 2n − 3 dof,
// then two passes of RMS over dof within outlier_sigma · σ. ≥ 1e-6; 1 without residuals.
double EstimateTriangulationNoise(const std::vector<Obs>& obs, const std::vector<Point>& points,
                                  double outlier_sigma);
// 1.4826 · median(|components|) / √(leverage / n): the MAD noise of n residuals whose summed
// leverage (dof fraction) is `leverage`.
double RobustSigma(const std::vector<double>& components, double leverage, long n);

// Every camera's detection-noise model (CameraDiagnosis::noise_*) from its own pixel tracks,
// so that no other camera's error is in it: at every frame f of a track (tag centres left out:
// they are the corners' mean) whose frames f ± s and f ± 2s are in it too, the high-pass
// h = (3, −12, 18, −12, 3)/35 · p over those 5 frames (what a cubic fit leaves; motion up to a
// cubic leaves nothing), |h|² / (2 · 18/35) an unbiased σ² of white noise; at spacings s = 1 and
// 2. Cells: tag side by half octaves (its four corners in that camera and frame; none: any
// size) × image speed (0.5 / 2 / 8 px per frame, from the camera's own track) with ≥
// min_noise_cell_observations samples, the camera's rest pooled. A sample beyond 20 × its
// cell's positive median is a gross error and goes, with its track's samples within ± 2s
// frames. Ratio at each spacing: camera c's summed samples over another camera's in the cells
// both fill, each cell weighted by c's count (over the other's pooled when those cells hold
// under a fifth of c's samples), its standard error by the sandwich over blocks of 8 frames;
// of the other cameras, the lower-median one. The ratio reported is the smaller of the two
// spacings' (both needed; an interpolated camera's detections scatter far less from one frame
// to the next only). σ and cells: spacing 1. lag1: CameraResidualLag1 of the used inliers.
std::vector<CameraNoise> EstimateCameraNoise(const DiagnoseContext& ctx);

// Sets Obs::inlier and ctx->stride: within outlier_sigma · σ of the claimed rig's residuals, or,
// when a first Huber joint estimate finds a camera off by > 1 px, of the residuals of each point
// re-triangulated with the pre-corrected rig (needs sigma_tri, velocities).
void SelectInliers(DiagnoseContext* ctx);

// Held-out residual (px) of every observation, inlier or not, of a valid point whose OTHER
// inlier observations number ≥ 2: the point refined from those (2 Gauss–Newton steps from the
// reconstructed position) and projected; also whitened by its predictive covariance. Others
// stay NaN. Parallel over points.
void ComputeHeldOutResiduals(DiagnoseContext* ctx);

// Frame stride so that at most max_joint_points valid points enter a joint estimate.
int JointStride(const MarkerTrajectories& lm, const std::vector<Point>& points,
                int max_joint_points);
// A joint-estimate observation (velocity 0 where unknown).
JointObservation MakeJointObservation(const Obs& o, int point);
// The joint estimate on the inlier observations of the subsampled points with ≥ 2 inliers:
// fills joint_in, joint_obs and joint.
void EstimateJoint(DiagnoseContext* ctx);
// Per camera, the joint time offset relative to the median camera (two middle ones averaged
// for an even count) and its variance: (dt s, var s²).
std::vector<std::pair<double, double>> RelativeTimeOffsets(const JointEstimate& joint, int nc);

// Pair tests of points whose two used observations have no held-out residual: sets
// pair_tested, pair_outlier and ctx->pair_outlier_cameras (needs sigma). At least 10 pairs.
void TestPairs(DiagnoseContext* ctx);

// The held-out mean of camera c's inlier held-out residuals (frame clusters), RMS, count.
void HeldOutBias(const std::vector<Obs>& obs, int c, CameraDiagnosis* cd);

// Held-out residuals of camera c regressed on the image velocity, r = a + v δ per coordinate,
// with a frame-cluster sandwich standard error of δ. ok false when the normal matrix is
// singular (then a, δ and se are 0).
struct TimeOffsetFit {
  bool ok = false;
  Eigen::Vector2d a = Eigen::Vector2d::Zero();  // px
  double delta_s = 0.0;
  double delta_se_s = 0.0;
};
TimeOffsetFit HeldOutTimeOffset(const std::vector<Obs>& obs, int c);

// Every camera's rolling-shutter misfit from the held-out residuals, jointly: a held-out
// residual of camera c at pixel (u, v) with image velocity w is modelled, per coordinate, as
//   a_c + B_c (u, v) + w (τ_c − mean_o τ_o)
//       + w ((v − (h_c − 1)/2) Δd_c − mean_o (v_o − (h_o − 1)/2) Δd_o),
// o over the point's other cameras (whose triangulation predicted it; equal weights), a_c an
// offset, B_c an affine field over the image (what another camera's pose or offset error leaves
// in c's held-out residuals), τ a time offset and Δd the line delay (s per row) the claimed
// camera's shutter model is off by. The shutter is told from a field by its velocity: a foot in
// swing shows it, one in stance does not. A shutter all cameras share shows only where the
// cameras see a point at different rows. Solved by least squares (the common shift of τ left
// free: a pseudo-inverse), with frame-cluster sandwich standard errors; effect_px: the RMS image
// displacement of camera c's own term (v − c)·w·Δd_c; unique_px: the same of what the delay
// explains that no other column could (√(2 β² / (XᵀX)⁻¹_jj / rows of c)). ok false when Δd_c is
// not determined.
struct RollingShutterFit {
  bool ok = false;
  double delta_s = 0.0;
  double delta_se_s = 0.0;
  double effect_px = 0.0;
  double unique_px = 0.0;
};
std::vector<RollingShutterFit> HeldOutRollingShutter(const DiagnoseContext& ctx);

// Robust held-out outliers of camera c (sets Obs::outlier): detrended by the camera's fit,
// whitened, beyond outlier_sigma · max(σ, robust spread) from the median and beyond
// outlier_floor_px. Needs ≥ 10 whitened residuals. Returns (tested, outliers).
std::pair<long, long> CameraOutliers(DiagnoseContext* ctx, int c);

// The joint estimate's corrections of camera c as CameraDiagnosis fields: rotation, offset,
// relative time offset, Wald χ², shift / roll / pose effects, design effect, explained_px.
// Returns the time offset's image effect (px RMS).
double CameraJointEffects(const DiagnoseContext& ctx, int c, std::pair<double, double> dt,
                          CameraDiagnosis* cd);
// Variance of the mean of the fitted residuals with frame clusters over that for independent
// residuals (≥ 1); 1 with ≤ 2 residuals or ≤ 10 clusters.
double DesignEffect(const ClusterMean& fitted, double fitted_ss);

// Residual field of camera c after the joint corrections: mean fitted residual per image cell
// (grid_cells², cells with ≥ 20), grid_chi2, grid_dof (2 per cell − 5, ≥ 0), grid_max_px.
void ResidualField(const DiagnoseContext& ctx, int c, CameraDiagnosis* cd);

// Verdict of one camera from its joint-estimate statistics and residual field: the candidate
// kinds that are significant and above their floors, a rolling shutter first, else the one with
// the largest image effect; without one, camera_noise when its noise ratio exceeds
// camera_noise_ratio_floor and the log of its variance ratio exceeds 0 at the Student-t
// quantile (α, clusters − 1 dof). Its noise in words, then the held-out mean, as the last reasons.
void CameraVerdict(const DiagnoseContext& ctx, int c, double time_effect_px, CameraDiagnosis* cd);
// Every camera's diagnosis, in rig order: held-out bias and time-offset regression (fills
// camera_fit_*), robust outliers (marks Obs::outlier, fills outlier_tests), joint effects,
// residual field, verdict. Needs the held-out residuals, joint, sigma and th.
std::vector<CameraDiagnosis> DiagnoseCameras(DiagnoseContext* ctx);
// Shares pair outliers between their cameras by EM on the per-camera rates (a weak prior of
// 200 tests at the pooled rate), sets outlier_fraction (expected gross errors per observation
// tested, in [0, 1]), pair_outliers, and an `outliers` verdict (first reason) for a camera not
// yet systematic whose count is significant (th). Needs outlier_tests, pair_outlier_cameras.
void ShareOutlierRates(const DiagnoseContext& ctx, std::vector<CameraDiagnosis>* cameras);
// Demotes outlier verdicts when another camera has a systematic kind other than outliers and
// camera_noise, and a lone rolling shutter beside a larger finding; returns the kind of the
// systematic camera with the largest magnitude that is neither outliers nor camera_noise (kNone
// if none).
ErrorKind ResolveCameraCause(std::vector<CameraDiagnosis>* cameras);

// Per-landmark residual sums over inlier used observations of points with ≥ 2 such.
struct LandmarkSums {
  std::vector<double> ss, dof, used_components;  // χ²: Σ|r|², Σ (2n − 3)/n, components
  std::vector<long> total;                       // observations tested for gross errors
  std::vector<double> outl;                      // gross errors (pair outlier half)
  std::vector<long> outl_points;                 // points with a gross error
};
LandmarkSums ChiSquareSums(const DiagnoseContext& ctx);
// Lag-1 autocorrelation sums per landmark over its (camera) track series, each series about its
// own mean: Σ products of consecutive frames (num), Σ squares (den), components, and the
// effective count of pairs (pairs_n, weighted by (2n − 3)/(2n)).
struct WhitenessSums {
  std::vector<double> num, den, pairs_n;
  std::vector<long> comps;
};
WhitenessSums Lag1Sums(const DiagnoseContext& ctx);
// Per camera, the lag-1 autocorrelation of the used inlier residuals along its tracks: the same
// series as Lag1Sums (each track of ≥ 3 about its own mean), products of consecutive frames over
// squares, pooled over the camera's tracks; NaN without any.
std::vector<double> CameraResidualLag1(const DiagnoseContext& ctx);
// Landmark verdicts, in landmark order: noise_sigma_px and chi2_ratio (a reason when χ² is
// significant at z_α and the ratio > 1.5), lag1_autocorr (systematic when above
// autocorr_tolerance, significant at z_α and its correlated part > landmark_floor_px and
// > landmark_floor_sigmas · sigma; kind
// camera_cause or "unexplained"), outliers (significant and in ≥ min_outlier_points frames).
// Needs sigma, th, camera_cause; noise_sigma_m is left to LandmarkNoiseMetres.
std::vector<LandmarkDiagnosis> DiagnoseLandmarks(const DiagnoseContext& ctx);
// noise_sigma_m per landmark: its pixel noise (or σ when < 20 samples) through each valid
// frame's Cramér–Rao covariance, RMS over frames, per coordinate (m).
void LandmarkNoiseMetres(const DiagnoseContext& ctx, std::vector<LandmarkDiagnosis>* landmarks);

// Appends one DistanceDiagnosis per ctx->pairs (in order; statistics from ≥ 5 frames where both
// landmarks are valid). Errors of neighbouring frames are correlated (compression, tracking,
// warm-started fits): every test's variance is inflated by (1 + ρ)/(1 − ρ) for the lag-1
// autocorrelation ρ of its series, and its sample size deflated as much — for a known length its
// own ρ with ≥ 10 neighbouring frames, at least the one of all known distances together; for an
// unknown one (which the skin may move) the pooled known one. A known length is
// `scale` when its bias is significant at α (Student t on effective_samples − 1 dof) and above
// scale_floor (relative) and distance_floor_m; an unknown one when its dependence on the
// midpoint (> 10 effective samples) is significant at q3 and above position_scale_floor. Pooled
// over the known pairs' relative errors with frame clusters (inflated by the frame means'
// autocorrelation): scale_bias, scale_bias_se, scale_slope (per m), and "scale" in d->kinds
// (once) with findings. Needs th.
void DiagnoseDistances(const DiagnoseContext& ctx, Diagnosis* d);

// One WindowDiagnosis per window of ctx->window frames (ctx->nw, the last one shorter): a
// transient `camera_bias` of the camera whose detrended held-out mean (≥ 20 inlier residuals in
// ≥ 5 frames) is significant at q2 and largest above transient_floor_px (a reason only where a
// systematic camera explains it), else `outliers` when the window's count is significant and
// its outliers lie in ≥ min_outlier_points frames.
// Needs camera_fit_*, th, camera_cause.
std::vector<WindowDiagnosis> DiagnoseWindows(const DiagnoseContext& ctx);

// Marks as insufficient (first reason: the count and the minimum) every camera not systematic
// and not dropped with fewer than min_camera_observations joint observations (none without a
// joint estimate)
// and every landmark not systematic with fewer than min_landmark_samples samples; sets
// joint_observations and d->noise_points. Needs the camera and landmark diagnoses.
void CheckEvidence(const DiagnoseContext& ctx, Diagnosis* d);

// Overall verdict: appends the distinct kinds of systematic cameras, landmarks ("unexplained"
// only without a systematic camera), distances and windows to d->kinds, the findings in words
// (one per systematic camera, counts of the others), one per insufficient camera and the noise
// estimate's shortfall (noise_points < min_noise_points with noise_px ≤ 0), and sets
// d->systematic = kinds non-empty, d->insufficient = not systematic and a shortfall or an
// insufficient camera; else the random finding at sigma. Runs after DiagnoseDistances (its
// scale kind comes first) and CheckEvidence.
void Summarize(const DiagnoseContext& ctx, Diagnosis* d);

}  // namespace kt::reconstruct::internal
