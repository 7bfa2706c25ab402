// Scores of a pipeline's outputs against a synthetic session's exact truth: calibration error,
// landmark position RMS, derivative RMS and joint-coordinate RMS. Used by `kinetrace demo` and
// the benchmarks. Every RMS is over the samples where both sides are finite; NaN when none.
#pragma once

#include <limits>
#include <string>

#include "kinetrace/core/io/mot.h"
#include "kinetrace/core/marker_trajectories.h"
#include "kinetrace/core/rig.h"
#include "kinetrace/skeleton/model.h"

namespace kt::synthetic {

// Worst camera of the rig: focal length error (% of the true fx or fy), principal point distance
// (px), orientation angle (degrees) and centre distance (mm). Cameras are matched by name.
struct CalibrationError {
  double focal_pct = 0.0, principal_px = 0.0, rotation_deg = 0.0, position_mm = 0.0;
};
// Throws kt::Error (kBadInput, naming `estimate_file`) when a camera of `truth` is missing.
CalibrationError CompareCalibration(const Rig& truth, const Rig& estimate,
                                    const std::string& estimate_file);

// Which samples PositionRms scores: all valid ones, or only those where `raw` (the same markers
// and frames) has a sample, or only those where it has none (gaps bridged by the smoothing).
enum class Samples { kAll, kRawValid, kRawMissing };

struct PositionScore {
  double rms_m = 0.0;           // 3-D RMS (m) over the scored samples; NaN when none
  double valid_fraction = 0.0;  // scored samples / (markers matched × frames)
  long samples = 0;             // samples scored
};
// Landmark positions of `estimate` against `truth`, markers matched by name, frames by index.
// `raw` is needed for kRawValid / kRawMissing (ignored for kAll; nullptr = kAll).
PositionScore PositionRms(const MarkerTrajectories& truth, const MarkerTrajectories& estimate,
                          Samples which = Samples::kAll, const MarkerTrajectories* raw = nullptr);

// 3-D RMS of the velocity (m/s) and acceleration (m/s²) columns (labels ending in `_v?` and
// `_a?`, as derivatives.csv has them) of `estimate` against the same columns of `truth`.
struct DerivativeScore {
  double velocity_rms = 0.0, acceleration_rms = 0.0;
};
DerivativeScore DerivativeRms(const Table& truth, const Table& estimate);

// RMS over the model's rotational coordinates (degrees, as MOT files store them) and over its
// translations (m) of two coordinate tables; `worst` names the rotational coordinate of the
// largest RMS ("knee_angle_r 0.12°"; empty when none).
struct CoordinateScore {
  double rotation_deg = 0.0, translation_m = 0.0;
  std::string worst;
};
CoordinateScore CoordinateRms(const skeleton::Model& model, const Table& truth,
                              const Table& estimate);

// The files a pipeline run wrote on a synthetic session. The last three are empty when the
// run stopped before smoothing.
struct RunOutputFiles {
  std::string calibration;         // calibration TOML
  std::string landmarks_raw;       // triangulated landmarks (C3D)
  std::string landmarks_smoothed;  // smoothed landmarks (C3D)
  std::string derivatives;         // derivatives.csv (t, then x y z vx … az per landmark)
  std::string coordinates;         // joint coordinates (MOT)
};

// Every score of a run against the truth of the session in `session_dir`
// (calibration_true.toml, truth/landmarks.c3d, truth/derivatives.csv, truth/coordinates.mot).
// The scores of the smoothing and fit are NaN (0 samples) when their files are not given.
struct RunScores {
  CalibrationError calibration;
  PositionScore raw;              // raw landmarks, every valid sample
  PositionScore smoothed;         // smoothed landmarks, every valid sample
  PositionScore smoothed_on_raw;  // smoothed, where the raw landmarks have a sample
  PositionScore bridged;          // smoothed, in the gaps of the raw landmarks
  DerivativeScore derivatives{std::numeric_limits<double>::quiet_NaN(),
                              std::numeric_limits<double>::quiet_NaN()};
  CoordinateScore coordinates{std::numeric_limits<double>::quiet_NaN(),
                              std::numeric_limits<double>::quiet_NaN(), ""};
};
// Throws the readers' kt::Error for a missing or malformed file.
RunScores ScoreRun(const skeleton::Model& model, const std::string& session_dir,
                   const RunOutputFiles& outputs);

}  // namespace kt::synthetic
