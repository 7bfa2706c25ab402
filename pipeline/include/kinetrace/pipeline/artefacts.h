// The artefacts of a pipeline output folder, each named once. A stage reads its inputs from
// the artefacts of earlier stages and writes its own, so any stage can be resumed from the
// files left by an earlier run:
//
//   calibrate     calibration.toml, calibration_report.json (from footage only)
//   reconstruct   landmarks_raw.c3d, residuals.csv, reconstruct.json
//   diagnose      diagnosis.json (+ with fixes: diagnosis_after_fix.json, landmarks_fixed.c3d,
//                 residuals_fixed.csv, calibration_fixed.toml when a camera was re-oriented)
//   smooth        landmarks_smoothed.c3d, landmarks_smoothed.trc, derivatives.csv, smoothing.json
//   fit           coordinates.mot, marker_errors.sto, fit.json
//   report        report.html
//   (the run)     run.json, after every stage (timings, verdict, stop)
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/session.h"

namespace kt::pipeline {

enum class Artefact {
  kCalibration = 0,       // calibration.toml: the rig used (anipose TOML, metres)
  kCalibrationReport,     // calibration_report.json (calib::WriteCalibrationReport)
  kCalibrationSync,       // calibration_sync.json: the calibration footage's timing ([sync] auto)
  kLandmarksRaw,          // landmarks_raw.c3d (mm; residuals, camera masks)
  kResiduals,             // residuals.csv: the observation table
  kReconstructReport,     // reconstruct.json (reconstruct::WriteReconstructionReport)
  kSyncReport,            // sync.json: the cameras' timing found from the footage ([sync] auto)
  kDiagnosis,             // diagnosis.json (reconstruct::WriteDiagnosisJson)
  kDiagnosisAfterFix,     // diagnosis_after_fix.json: the verdict on the fixed data
  kLandmarksFixed,        // landmarks_fixed.c3d (mm)
  kResidualsFixed,        // residuals_fixed.csv
  kCalibrationFixed,      // calibration_fixed.toml: the rig with re-oriented cameras
  kLandmarksSmoothed,     // landmarks_smoothed.c3d (mm)
  kLandmarksSmoothedTrc,  // landmarks_smoothed.trc (mm)
  kDerivatives,           // derivatives.csv: t, per landmark x y z vx vy vz ax ay az (SI)
  kSmoothingReport,       // smoothing.json
  kCoordinates,           // coordinates.mot (degrees for rotations)
  kMarkerErrors,          // marker_errors.sto (m)
  kFitReport,             // fit.json
  kReport,                // report.html
  kRunState,              // run.json
};
inline constexpr int kNumArtefacts = static_cast<int>(Artefact::kRunState) + 1;

// The paths of the artefacts of one output folder. By default every artefact is the file
// FileName(a) in `dir`; a single command can give any artefact a path of its own with Set (an
// empty path: the artefact is not written by a stage that treats it as optional).
class ArtefactLayout {
 public:
  explicit ArtefactLayout(std::string dir = ".");

  // The artefact's file name in an output folder ("landmarks_raw.c3d", ...).
  static const char* FileName(Artefact artefact);

  const std::string& dir() const { return dir_; }
  // The path the artefact is written to and read from: the one given to StageAt, else
  // FinalPath.
  std::string Path(Artefact artefact) const;
  // The artefact's path once committed: the one Set, else dir/FileName.
  std::string FinalPath(Artefact artefact) const;
  // Path(artefact) is not empty.
  bool Wanted(Artefact artefact) const { return !Path(artefact).empty(); }
  // Path(artefact) names an existing file.
  bool Exists(Artefact artefact) const;
  // Gives the artefact its own path ("" = not written where optional).
  void Set(Artefact artefact, std::string path);
  // Writes the artefact to `path` (a staging file) until CommitStaged moves it to FinalPath.
  // No effect when the artefact is not Wanted.
  void StageAt(Artefact artefact, std::string path);

 private:
  friend void CommitStaged(ArtefactLayout& layout);
  std::string dir_;
  std::array<std::optional<std::string>, kNumArtefacts> paths_;
  std::array<std::optional<std::string>, kNumArtefacts> staged_;
};

// Renames every staged artefact file that exists to its FinalPath (replacing what is there) and
// ends the staging. Throws kt::Error (kIo, naming the artefact's path) when a rename fails.
void CommitStaged(ArtefactLayout& layout);

// Every artefact path of `layout` that is written (non-empty), named by its file name
// ("landmarks_raw.c3d"), for CheckOutputsDistinct.
std::vector<NamedPath> ArtefactPaths(const ArtefactLayout& layout);

// Every file a session reads: the session file itself, its calibration file, board, body model
// and per camera the trial and calibration footage and timestamps (empty ones left out), named
// by their role ("cam_0 trial footage"), for CheckOutputsDistinct.
std::vector<NamedPath> SessionInputFiles(const Session& session);

}  // namespace kt::pipeline
