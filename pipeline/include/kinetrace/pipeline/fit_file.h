// The skeleton fit on files outside a session (`kinetrace fit`): a body model (.osim or .toml)
// and marker trajectories (C3D, TRC, CSV), optionally driven by an OpenSim IK setup XML.
#pragma once

#include <optional>
#include <string>
#include <utility>

#include "kinetrace/pipeline/stages.h"
#include "kinetrace/skeleton/inverse_kinematics.h"

namespace kt::pipeline {

struct FitFileOptions {
  std::string model;    // body model; empty: the setup's model_file
  std::string markers;  // marker data; empty: the setup's marker_file
  std::string setup;    // OpenSim IK setup XML (tasks, accuracy, time range, files); may be empty
  std::string out;      // .mot/.sto; empty: the setup's output_motion_file, else none
  // Marker errors (.sto); empty: <out stem>_marker_errors.sto beside `out` (none without out).
  std::string errors;
  std::string report;  // fit report JSON; empty: none
  // First and last time (s), overriding the setup's time range.
  std::optional<std::pair<double, double>> time_range;
  bool data_z_up = false;  // the marker data is Z-up (rotated to the model's Y-up)
  // Threads, robust loss and scale (the setup's accuracy and time range replace the defaults).
  skeleton::IkOptions ik;
};

struct FitFileResult {
  FitStageResult fit;
  std::vector<std::string> ignored_model_elements;  // model elements the reader skipped
};

// Resolves the inputs (explicit options before the setup's), reads them, fits every frame and
// writes the outputs, each atomically. Throws kt::Error: kUsage for no model or marker data,
// an output that is not .mot/.sto, a time range with first > last; the readers' and FitStage's
// errors.
FitFileResult FitFile(const FitFileOptions& options);

}  // namespace kt::pipeline
