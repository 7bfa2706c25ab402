// The pipeline's stages, one function each: calibrate, reconstruct, diagnose (+ fix), smooth,
// fit, report. Each takes the session, the artefact layout of the output folder (its inputs
// are read from there, its outputs written there, each file atomically) and its options, and
// returns what it did. Every stage throws kt::Error naming the file and the problem on bad
// input (a missing artefact of an earlier stage names the stage that writes it).
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "kinetrace/core/marker_trajectories.h"
#include "kinetrace/core/session.h"
#include "kinetrace/core/units.h"
#include "kinetrace/pipeline/artefacts.h"
#include "kinetrace/reconstruct/diagnose.h"
#include "kinetrace/reconstruct/observation_import.h"
#include "kinetrace/reconstruct/reconstruction.h"
#include "kinetrace/reconstruct/sync.h"
#include "kinetrace/skeleton/inverse_kinematics.h"
#include "kinetrace/skeleton/model.h"
#include "kinetrace/smoothing/trajectory_smoothing.h"

namespace kt::pipeline {

// Progress of a long stage: `done` of `total` units (frames); may be empty.
using ProgressFn = std::function<void(long done, long total)>;

// ---------------------------------------------------------------------------------------------
// calibrate: writes kCalibration (and kCalibrationReport when calibrating from footage).

struct CalibrateStageOptions {
  // Calibrate from the session's calibration footage even when it names a calibration file
  // (by default a given file is used as it is, and footage only when there is no file).
  bool recalibrate = false;
  int threads = 0;  // 0 = all cores
  ProgressFn progress;
};

struct CalibrateStageResult {
  bool from_footage = false;  // false: the session's calibration file, copied
  std::string source;         // "footage" or the session's calibration file
  bool ok = true;             // footage: the calibration's own verdict; a given file: true
  std::size_t cameras = 0;
  std::string summary;  // one line in words
  // [sync] auto with calibration footage: the calibration footage's timing found first
  // (reconstruct::SyncCalibrationFootage), also written to kCalibrationSync.
  std::optional<reconstruct::SyncResult> calibration_sync;
};

// Throws kt::Error (kBadInput) when the session's calibration file lacks a session camera, or
// there is neither a calibration file nor a board with calibration footage for every camera, or
// (calibrating from footage with [sync] auto) when a camera's calibration footage cannot be
// synchronised, naming it.
CalibrateStageResult CalibrateStage(const Session& session, const ArtefactLayout& layout,
                                    const CalibrateStageOptions& options);

// ---------------------------------------------------------------------------------------------
// reconstruct: reads kCalibration; writes kLandmarksRaw, kResiduals and, when wanted,
// kReconstructReport. With the session's [sync] auto, the cameras' timing is first estimated
// from the detections (reconstruct/sync_session.h; the session's frame_offset, time_offset_ms and
// rate_ratio are replaced) and written to kSyncReport when wanted.

struct ReconstructStageOptions {
  // Threads, tag tracking, triangulation settings, progress (used as given: the caller applies
  // the session's [reconstruct] settings).
  reconstruct::ReconstructOptions reconstruct;
  LengthUnit unit = LengthUnit::kMillimetre;  // of the landmarks C3D
};

struct ReconstructStageResult {
  reconstruct::ReconstructionSummary summary;
  std::optional<reconstruct::SyncResult> sync;  // [sync] auto: what the sync found
  double footage_seconds = 0.0;                 // frames / session fps
  std::string summary_line;                     // one line in words
};

// Throws kt::Error (kBadInput) when kCalibration is missing or the marker map lists no tag, and
// with [sync] auto when a camera cannot be synchronised (naming each with its status and why).
// A reconstruction with no triangulated landmark is written and returned (valid_fraction 0).
ReconstructStageResult ReconstructStage(const Session& session, const ArtefactLayout& layout,
                                        const ReconstructStageOptions& options);

// The reconstruct stage on 2-D observations from another detector (an observation table, see
// reconstruct/observation_import.h) instead of footage: reads kCalibration and the table;
// writes kLandmarksRaw, kResiduals and, when wanted, kReconstructReport.
struct ObservationsInput {
  std::string table;  // the observation table CSV
  reconstruct::PixelConvention pixels = reconstruct::PixelConvention::kOpenCv;
  double fps = 0.0;  // Hz, > 0: frame f at f / fps
  // A tag-corner table's marker map; nullopt: every tag of the table (MarkerMapOfTags). Unused
  // for a landmark table.
  std::optional<reconstruct::MarkerMap> markers;
};

// Throws kt::Error (kBadInput) as reconstruct::ReadObservationImport, for a missing
// kCalibration, and for a tag table none of whose tags is in `markers`; kUsage for fps ≤ 0.
// Observations skipped for a missing u or v are a warning in the summary.
ReconstructStageResult ReconstructObservationsStage(const ObservationsInput& input,
                                                    const ArtefactLayout& layout,
                                                    const ReconstructStageOptions& options);

// ---------------------------------------------------------------------------------------------
// diagnose: reads kCalibration, kLandmarksRaw, kResiduals; writes kDiagnosis (when wanted) and,
// with fixes applied, kLandmarksFixed, kResidualsFixed and kDiagnosisAfterFix (each when
// wanted) and kCalibrationFixed (when a camera was re-oriented). The tag size for the known
// rigid distances is the session's.

struct DiagnoseStageOptions {
  // Apply the safe corrections (reconstruct::ApplyFixesVerified) when the verdict is
  // systematic, re-triangulate and write the fixed artefacts when anything changed; a fixed
  // calibration left by an earlier run is removed when no camera is re-oriented now.
  bool fix = false;
  // With `fix`: run the fixer whatever the verdict, and write the fixed landmarks (and
  // residuals) even when nothing changed (the contract of `kinetrace diagnose --fix`); no
  // stale file is removed.
  bool fix_always = false;
  // With `fix`: write kCalibrationFixed even when no camera was re-oriented.
  bool write_unchanged_calibration = false;
  // Unit of the fixed landmarks C3D; nullopt = that of the input landmarks.
  std::optional<LengthUnit> fixed_unit = LengthUnit::kMillimetre;
  reconstruct::DiagnoseOptions diagnose;
};

struct DiagnoseStageResult {
  reconstruct::Diagnosis diagnosis;                 // on the input landmarks
  std::optional<reconstruct::Diagnosis> after_fix;  // when the fixer ran
  std::optional<reconstruct::FixResult> fix;        // when the fixer ran
  bool fixed = false;  // corrections applied and the fixed landmarks written
  reconstruct::Verdict verdict = reconstruct::Verdict::kRandom;  // before any fix
  std::optional<reconstruct::Verdict> verdict_after_fix;         // after the fixes, when applied
  std::vector<std::string> fixes;                                // what was done, in words
  std::string summary;                                           // one line in words
};

// Throws kt::Error (kBadInput) for missing or malformed inputs, landmarks without a frame rate,
// and landmarks and residuals that do not belong together
// (reconstruct::CheckLandmarksMatchObservations with the calibration, naming both files).
DiagnoseStageResult DiagnoseStage(const Session& session, const ArtefactLayout& layout,
                                  const DiagnoseStageOptions& options);

// ---------------------------------------------------------------------------------------------
// smooth: reads `input` (kLandmarksRaw or kLandmarksFixed) and, for the spline's variance mode
// without a value, the noise σ per landmark from kDiagnosis; writes kLandmarksSmoothed,
// kLandmarksSmoothedTrc, kDerivatives and kSmoothingReport.

struct SmoothStageOptions {
  Artefact input = Artefact::kLandmarksRaw;
  int threads = 0;  // across landmarks; the result does not depend on it
};

struct SmoothStageResult {
  int smoothed_landmarks = 0;
  int landmarks = 0;
  std::optional<double> median_cutoff_hz;  // over the smoothed landmarks' main segments
  std::string summary;                     // one line in words
};

// The smoothing settings of the session's [smoothing] table (derivatives up to 2).
smoothing::SeriesSmoothingOptions SessionSmoothingOptions(const Session& session);

// Throws kt::Error (kBadInput) when the input is missing, or the variance mode needs noise
// estimates that kDiagnosis does not hold.
SmoothStageResult SmoothStage(const Session& session, const ArtefactLayout& layout,
                              const SmoothStageOptions& options);

// ---------------------------------------------------------------------------------------------
// fit: reads kLandmarksSmoothed (unless markers are given); writes kCoordinates,
// kMarkerErrors and kFitReport, each when wanted.

struct FitStageOptions {
  // The model; nullopt = the session's ([model] file or builtin, SessionModel).
  std::optional<skeleton::Model> model;
  std::string model_source;  // names the model in the report (default: the session's)
  std::vector<std::string> ignored_model_elements;  // reported as they are
  // The marker data (default nullptr: read kLandmarksSmoothed); markers_source names it.
  const MarkerTrajectories* markers = nullptr;
  std::string markers_source;
  skeleton::IkTasks tasks;
  skeleton::IkOptions ik;
};

struct FitStageResult {
  skeleton::IkResult ik;
  // False when the fit failed (FitFailure): more than half of its frames failed. The artefacts
  // are written all the same.
  bool ok = true;
  std::string failure;  // FitFailure's words; empty when ok
  // One line in words: frames, failed frames, mean marker RMS ("-" when undefined), the
  // coordinates no marker moves, and the failure.
  std::string summary;
};

// Why a fit failed, in words ("every frame failed (N)", "K of N frames failed (more than
// half)"), or "" when at most half of its frames failed.
std::string FitFailure(const skeleton::IkSummary& summary);

// The session's body model: its [model] file, or the builtin lower-body model scaled to the
// subject with the session's tag size and first tag id. Throws kt::Error (kBadInput) when the
// session names none.
skeleton::Model SessionModel(const Session& session);

// Throws kt::Error (kUsage) when no frame lies in the time range, (kBadInput) for a missing
// input, and kt::Error (kBadInput, naming the marker data) when the model has no markers or no
// model marker's name matches a marker label of the data (the message lists some of both).
// A fit in which more than half of the frames fail is not thrown: the artefacts are written
// and the result says so (ok, failure).
FitStageResult FitStage(const Session& session, const ArtefactLayout& layout,
                        const FitStageOptions& options);

// Writes the fit report JSON atomically: `model`, `markers` (the sources as given), `frames`,
// `frames_failed`, `verdict` {`ok`, `reasons`} (not ok: FitFailure's words), `marker_rms_mean_m`,
// `marker_max_m` (m; null when undefined: no valid frame), `coordinates`, `seconds`, `threads`,
// `model_markers_without_data`, `data_markers_not_in_model`, `unobserved_coordinates` (NaN in
// every frame), `ignored_model_elements`, `failed_frames` [{`time_s`, `status`, `reason`}].
void WriteFitReport(const std::string& path, const skeleton::IkResult& result,
                    const FitStageOptions& options);

// ---------------------------------------------------------------------------------------------
// report: reads whatever artefacts exist; writes kReport.

// One stage of a run, as recorded in run.json.
struct StageRecord {
  std::string stage;     // "calibrate", "reconstruct", ...
  double seconds = 0.0;  // wall clock
  std::string summary;   // one line in words
};

struct ReportStageOptions {
  std::vector<StageRecord> stages;  // timings shown, in stage order
  bool stopped = false;             // the run stopped before smoothing
  std::string stop_reason;
  bool fixed = false;              // the fixed landmarks went on to smoothing
  std::vector<std::string> fixes;  // corrections applied, in words
};

struct ReportStageResult {
  int plots = 0;
  std::string summary;  // one line in words
};

ReportStageResult ReportStage(const Session& session, const ArtefactLayout& layout,
                              const ReportStageOptions& options);

}  // namespace kt::pipeline
