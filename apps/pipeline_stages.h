// The pipeline stages that wrap whole library stages with their artefacts: calibration from
// footage, the decision stage, and the HTML report (used by pipeline.cc).
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "kinetrace/core/session.h"

namespace kt::app {

struct CalibrationStageResult {
  bool ok = false;      // the calibration's own verdict
  std::string summary;  // one line in words
};

// Calibrates the session's cameras from their calibration footage and board; writes the
// calibration TOML and the JSON report atomically.
CalibrationStageResult CalibrateFromSessionFootage(const Session& session, int threads, bool quiet,
                                                   const std::string& calibration_path,
                                                   const std::string& report_path);

struct DiagnoseStageResult {
  std::string verdict;               // "random" | "systematic" (before any fix)
  std::string verdict_after_fix;     // after the fixes ("" when none were applied)
  bool fixed = false;                // fixes applied, fixed landmarks/residuals written
  std::vector<std::string> fixes;    // what was done, in words
  std::vector<std::string> reasons;  // why systematic, in words
  std::string summary;
};

// The decision stage on the reconstruct artefacts; with `fix`, applies the safe corrections,
// re-triangulates and writes the fixed landmarks and residuals (and the calibration with the
// re-oriented cameras, when a camera was re-oriented).
DiagnoseStageResult DiagnoseArtefacts(const Session& session, const std::string& calibration,
                                      const std::string& landmarks, const std::string& residuals,
                                      bool fix, int threads, const std::string& diagnosis_path,
                                      const std::string& fixed_landmarks_path,
                                      const std::string& fixed_residuals_path,
                                      const std::string& fixed_calibration_path);

// Builds report.html in `dir` from the artefacts there and the run state; returns a one-line
// summary.
std::string WriteRunReport(const Session& session, const std::string& dir,
                           const nlohmann::json& state);

}  // namespace kt::app
