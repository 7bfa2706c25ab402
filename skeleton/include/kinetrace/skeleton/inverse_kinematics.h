// Inverse kinematics: the model coordinates that best fit measured marker positions, frame by
// frame, with Ceres (Levenberg–Marquardt, dense QR, analytic Jacobian of class Kinematics).
//
// Objective of a frame (exactly OpenSim's InverseKinematicsTool, ../shared/docs/methods.md
// "Skeleton fit"):
//   J(q) = Σᵢ wᵢ ‖pᵢ(q) − xᵢ‖² / (2 Σᵢ wᵢ)  +  Σⱼ ωⱼ (qⱼ − q̂ⱼ)² / 2
// over the model markers i with valid data in that frame (Σ over those markers only) and the
// coordinate tasks j with a target in that frame. Each valid marker contributes the residual
// sqrt(wᵢ/Σwᵢ)·(pᵢ(q) − xᵢ), each coordinate task sqrt(ωⱼ)·(qⱼ − q̂ⱼ). Clamped coordinates are
// bounded to [range_min, range_max]; locked coordinates stay at their default value and are not
// parameters. Unlocked coordinates that no used marker and no coordinate task can move at all
// are not parameters either: they are listed in IkSummary::unobserved_coordinates, the
// kinematics evaluate them at their default, and they are NaN in every frame's result.
//
// Determined coordinates: the result never reports a value of an unlocked coordinate that the
// data do not determine. An unlocked coordinate is determined in a frame when (structurally) some
// used marker's segment chain or a weighted coordinate task depends on it, and (at the solution)
// its column of the weighted Jacobian of the frame's residuals — the markers valid in that frame
// and the active coordinate tasks — has norm > 1e-12 and the columns pass the rank test
// (IkOptions::rank_tolerance). Structurally unobserved coordinates are NaN in every valid frame;
// a frame where some other coordinate is undetermined fails (kRankDeficient), or with
// IkOptions::partial_solutions leaves exactly those coordinates NaN; a frame in which no
// coordinate can be determined fails (kTooFewMarkers). The rule changes no determined value:
// those are the minimiser of the objective above, with or without undetermined coordinates.
//
// Frames are solved in fixed-size chunks (IkOptions::chunk_frames), in parallel over
// std::threads; every chunk starts with the robust initialisation, and a frame warm-starts from
// the previous frame's solution otherwise, so the result is bitwise identical for any thread
// count (it depends on chunk_frames). Robust initialisation: the root segment's pose from its
// markers by a rigid SVD fit (rigid_fit.h), converted to the root joint's coordinates by a small
// least-squares solve from several starting points (covering the ±180° branches of every
// rotation), then every child segment with ≥ 3 valid non-collinear markers the same way
// relative to its (already placed) parent; segments without enough markers keep the default
// coordinates of their joint; then the full inverse kinematics.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <string>
#include <vector>

#include "kinetrace/core/io/mot.h"
#include "kinetrace/core/marker_trajectories.h"
#include "kinetrace/skeleton/ik_setup.h"
#include "kinetrace/skeleton/model.h"

namespace kt::skeleton {

// A coordinate task: pulls coordinate `name` towards a target with weight ω (the residual is
// sqrt(ω)·(q − q̂); units of ω: 1/rad² or 1/m², as in OpenSim).
struct IkCoordinateGoal {
  std::string name;
  double weight = 0.0;  // ω ≥ 0; 0 disables the task
  double value = 0.0;   // constant target q̂ (radians or metres)
  // Optional per-frame targets, one per frame of the MarkerTrajectories (not of the time range),
  // overriding `value`; a NaN entry disables the task in that frame. Empty = use `value`.
  std::vector<double> per_frame;
};

struct IkTasks {
  // Per-marker weights wᵢ by model marker name (IkMarkerTask from ik_setup.h: name, apply,
  // weight). A task with apply = false or weight 0 removes the marker from the fit. Markers
  // without a task use Marker::weight, unless only_tasked_markers is set.
  std::vector<IkMarkerTask> marker_tasks;
  bool only_tasked_markers = false;
  std::vector<IkCoordinateGoal> coordinate_goals;
};

// The tasks of an OpenSim setup: its marker tasks, and for every applied coordinate task a goal
// with target the coordinate's default value (kDefaultValue) or the given value (kManualValue).
// kFromFile tasks take their per-frame targets from `coordinate_file` (a coordinates table with
// a "time" column, degrees converted when in_degrees), matched to `frame_times_s` by nearest
// time within half a frame; without a table such tasks throw kt::Error (kUsage), as does a
// task naming a coordinate the model lacks.
IkTasks IkTasksFromSetup(const IkSetup& setup, const Model& model,
                         const kt::Table* coordinate_file = nullptr,
                         const std::vector<double>& frame_times_s = {});

struct IkOptions {
  // Convergence accuracy in OpenSim's sense (IK setup <accuracy>, default 1e-5). Mapped to Ceres
  // as parameter_tolerance = accuracy/100 (LM stops when a proposed step is below
  // tol·(|q| + tol), |q| the Euclidean norm of the free coordinates), function_tolerance =
  // accuracy²/100 and gradient_tolerance = 1e-4·accuracy²; with the default, noise-free data are
  // recovered to about 1e-7 rad.
  double accuracy = 1e-5;
  int max_iterations = 200;  // Levenberg–Marquardt iterations per frame (and per IRLS pass)

  // Seconds; only frames with time in [time_range_begin_s, time_range_end_s] (1 µs slack) are
  // solved. Defaults: the whole trial.
  double time_range_begin_s = -1e300;
  double time_range_end_s = 1e300;

  // Frames per chunk; each chunk begins with the robust initialisation. Independent of
  // threads, so the output does not depend on the thread count.
  int chunk_frames = 256;
  // Worker threads (kt::ParallelFor over chunks); 0 = all cores.
  int threads = 0;

  // After failed frames, the next frame is warm-started from the last solution when at most
  // max_gap_frames frames in a row failed since it, else initialised robustly. Default 0: every
  // failure is followed by a robust initialisation.
  int max_gap_frames = 0;

  // Optional robust loss on the marker distance dᵢ = ‖pᵢ − xᵢ‖ (metres) against mislabelled
  // markers: the marker term becomes Σ wᵢ ρ(dᵢ²) / (2Σwᵢ) with, for scale c = robust_scale_m,
  // Huber ρ(s) = s (s ≤ c²), 2c√s − c² (s > c²); Cauchy ρ(s) = c² ln(1 + s/c²). Minimised by
  // iteratively reweighted least squares (each pass a full Ceres solve with weights ρ'(dᵢ²)
  // fixed, warm-started; stops when no weight changes by more than 1e-6 or after
  // robust_max_passes passes); its fixed point is a stationary point of the robust objective.
  enum class RobustLoss { kNone, kHuber, kCauchy };
  RobustLoss robust_loss = RobustLoss::kNone;
  double robust_scale_m = 0.02;
  int robust_max_passes = 20;

  // Optional temporal regularisation: adds (λ/2)·‖q_free − (2·q_{t−1} − q_{t−2})‖² (λ =
  // temporal_weight; radians and metres mixed as they come, so λ weighs an angle error of 1 rad
  // like a translation error of 1 m) when both previous frames were solved in the same chunk.
  // It biases the solution towards constant velocity: it damps noise but lags and flattens
  // real accelerations, and it makes results depend on the chunk boundaries (still not on the
  // thread count). 0 = off (OpenSim's objective).
  double temporal_weight = 0.0;

  // Rank test at the solution: the Jacobian of the residuals (markers and coordinate tasks, no
  // regularisation) with unit-norm columns must have full column rank under a column-pivoting
  // QR with this relative threshold, else the frame fails (kRankDeficient).
  double rank_tolerance = 1e-7;
  // Partial solutions: coordinates on which no valid marker (and no coordinate task) depends in
  // a frame — e.g. the ankle and subtalar angles while every tag of that foot is unseen — are
  // left out of the rank test instead of failing the frame; the frame is solved for the others
  // (valid, status kSolved/kMaxIterations), those coordinates are NaN in the output and named
  // in IkFrameResult::undetermined and the reason ("partial: undetermined …"). The determined
  // coordinates are exactly those of the full problem restricted to them. Also left out: the
  // joints of a chain of two or more segments without a valid marker and of the seen segment
  // below it (thigh and shank unseen, foot seen: the knee could be bent either way). Off by default
  // (every free coordinate must be determined, as the rank test above says).
  bool partial_solutions = false;

  // Rotational coordinates are unwrapped over time (a 2π multiple added so that each value is
  // within π of the previous solved frame) when the shifted value stays inside the range of a
  // clamped coordinate (unclamped coordinates are always unwrapped).
  bool unwrap_angles = true;
};

enum class IkFrameStatus {
  kSolved,         // converged to the accuracy
  kMaxIterations,  // usable solution, iteration limit reached
  kTooFewMarkers,  // 3·valid markers + active coordinate tasks < free coordinates, or no used
                   // marker or task moves any unlocked coordinate (none is a parameter)
  kRankDeficient,  // Jacobian at the solution rank-deficient (see reason)
  kSolverFailed,   // Ceres reported a failure (see reason)
};

// "solved", "max_iterations", "too_few_markers", "rank_deficient", "solver_failed".
const char* IkFrameStatusName(IkFrameStatus status);

struct IkFrameResult {
  std::size_t data_frame = 0;  // index into the MarkerTrajectories
  double time_s = 0.0;
  bool valid = false;  // status is kSolved or kMaxIterations
  IkFrameStatus status = IkFrameStatus::kSolverFailed;
  std::string reason;        // empty when solved; else what went wrong, naming coordinates
  bool initialised = false;  // the robust initialisation ran before this frame's solve
  // All model coordinates (rad / m), model order. NaN when !valid; when valid, NaN exactly for
  // the coordinates the frame does not determine (`undetermined` and
  // IkSummary::unobserved_coordinates); locked coordinates hold their default.
  Eigen::VectorXd coordinates;
  int valid_markers = 0;  // used markers with valid data in this frame
  // OpenSim's _ik_marker_errors.sto, over the used markers with valid data (metres; NaN when
  // !valid): Σ dᵢ², sqrt(Σ dᵢ² / n), max dᵢ, and the marker with the largest dᵢ.
  double total_squared_error = 0.0;
  double marker_error_rms = 0.0;
  double marker_error_max = 0.0;
  std::string worst_marker;
  // Model − data (metres), one column per IkResult::marker_names entry; NaN columns for markers
  // missing in this frame (all NaN when !valid).
  Eigen::Matrix3Xd marker_residuals;
  // Coordinates left undetermined by a partial solution (IkOptions::partial_solutions); NaN in
  // `coordinates`.
  std::vector<std::string> undetermined;
  int iterations = 0;  // Levenberg–Marquardt iterations (summed over IRLS passes)
  double cost = 0.0;   // final J(q) (including any regularisation), NaN when !valid
};

struct IkSummary {
  std::size_t frames = 0;          // frames solved (inside the time range)
  std::size_t frames_failed = 0;   // frames with valid == false
  double marker_rms_mean_m = 0.0;  // mean over valid frames of marker_error_rms (NaN if none)
  double marker_max_m = 0.0;       // max over valid frames of marker_error_max (NaN if none)
  double seconds = 0.0;            // wall-clock time of the solve
  int threads = 1;                 // worker threads used (at most the number of chunks)
  std::size_t chunks = 0;          // chunks of IkOptions::chunk_frames frames
  std::vector<std::string> model_markers_without_data;  // never used
  std::vector<std::string> data_markers_not_in_model;   // ignored
  // Unlocked coordinates no used marker and no coordinate task moves: NaN in every frame.
  std::vector<std::string> unobserved_coordinates;
};

struct IkResult {
  std::vector<std::string> coordinate_names;  // model order (the rows of coordinates)
  std::vector<std::string> marker_names;      // the used markers (columns of marker_residuals)
  std::vector<IkFrameResult> frames;
  IkSummary summary;
};

// Solves inverse kinematics for every frame of `markers` inside the time range. Markers are
// matched to model markers by name. Throws kt::Error (kBadInput, from Model::Validate) when the
// model is invalid, and kt::Error (kUsage) when a task names an unknown marker or coordinate, a
// weight is negative or not finite, per_frame has the wrong length, or an option is out of range
// (accuracy ≤ 0, chunk_frames < 1, threads < 0, robust_scale_m ≤ 0 with a robust loss,
// temporal_weight < 0). Failed frames are reported in the result, not thrown.
IkResult SolveInverseKinematics(const Model& model, const kt::MarkerTrajectories& markers,
                                const IkTasks& tasks = {}, const IkOptions& options = {});

// The coordinates as an OpenSim-compatible table: name "Coordinates", "time" then every model
// coordinate in model order, rotational coordinates in degrees, in_degrees = yes; failed frames
// are rows of NaN coordinates, and undetermined coordinates of valid frames are NaN (written
// "nan" by kt::WriteMot).
kt::Table IkCoordinatesTable(const Model& model, const IkResult& result);
// The marker errors as OpenSim's _ik_marker_errors.sto: name "Model Marker Errors from IK",
// columns time, total_squared_error (m²), marker_error_RMS (m), marker_error_max (m);
// in_degrees = no.
kt::Table IkMarkerErrorsTable(const IkResult& result);

// Write those tables atomically with kt::WriteMot (kIo on failure).
void WriteIkCoordinates(const std::string& path, const Model& model, const IkResult& result);
void WriteIkMarkerErrors(const std::string& path, const IkResult& result);

}  // namespace kt::skeleton
