#include "kinetrace/pipeline/fit_file.h"

#include <filesystem>
#include <string>
#include <vector>

#include "kinetrace/core/axes.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/marker_file.h"
#include "kinetrace/core/io/mot.h"
#include "kinetrace/core/session.h"
#include "kinetrace/skeleton/ik_setup.h"
#include "kinetrace/skeleton/model_io.h"

namespace kt::pipeline {
namespace {

// The IK tasks, accuracy and time range of an IK setup (its coordinate file read when it names
// one) for the frames of `data`.
void ApplySetup(const skeleton::IkSetup& setup, const skeleton::Model& model,
                const MarkerTrajectories& data, skeleton::IkTasks* tasks,
                skeleton::IkOptions* options) {
  Table coordinate_file;
  const Table* cf = nullptr;
  if (!setup.coordinate_file.empty()) {
    coordinate_file = ReadMot(setup.coordinate_file);
    cf = &coordinate_file;
  }
  std::vector<double> times(data.num_frames());
  for (std::size_t f = 0; f < times.size(); ++f) times[f] = data.time_base().time_s(f);
  *tasks = skeleton::IkTasksFromSetup(setup, model, cf, times);
  options->accuracy = setup.accuracy;
  if (setup.time_range) {
    options->time_range_begin_s = setup.time_range->first;
    options->time_range_end_s = setup.time_range->second;
  }
}

}  // namespace

FitFileResult FitFile(const FitFileOptions& o) {
  skeleton::IkSetup setup;
  const bool have_setup = !o.setup.empty();
  if (have_setup) setup = skeleton::ReadIkSetup(o.setup);
  const std::string model_path = !o.model.empty() ? o.model : setup.model_file;
  const std::string marker_path = !o.markers.empty() ? o.markers : setup.marker_file;
  if (model_path.empty()) throw Error::Usage("fit: no model (--model, or model_file in --setup)");
  if (marker_path.empty()) {
    throw Error::Usage("fit: no marker data (--markers, or marker_file in --setup)");
  }
  std::string out = o.out;
  if (out.empty() && have_setup && !setup.output_motion_file.empty()) {
    out = setup.output_motion_file;
  }
  if (!out.empty() && FileExtension(out) != "mot" && FileExtension(out) != "sto") {
    throw Error::Usage("fit: --out must be a .mot or .sto file");
  }

  std::string errors = o.errors;
  if (errors.empty() && !out.empty()) {
    const std::filesystem::path p(out);
    errors = (p.parent_path() / (p.stem().string() + "_marker_errors.sto")).string();
  }
  CheckOutputsDistinct({{"--model", model_path},
                        {"--markers", marker_path},
                        {"--setup", o.setup},
                        {"the setup's coordinate file", setup.coordinate_file}},
                       {{"--out", out}, {"--errors", errors}, {"--report", o.report}});
  CreateParentFolders({out, errors, o.report});  // a bad folder fails before any file is written

  FitFileResult result;
  const skeleton::Model model = skeleton::ReadModelFile(model_path, &result.ignored_model_elements);
  MarkerFile data = ReadMarkerFile(marker_path);
  RequireMarkers(data, marker_path);  // a C3D file of analog channels or rotations only
  if (o.data_z_up) RotatePositions(UpAxisRotation(UpAxis::kZ, UpAxis::kY), &data.data);

  FitStageOptions fit;
  fit.ik = o.ik;
  if (have_setup) ApplySetup(setup, model, data.data, &fit.tasks, &fit.ik);
  if (o.time_range) {
    if (!(o.time_range->first <= o.time_range->second)) {
      throw Error::Usage("fit: --time-range takes two times A ≤ B (seconds)");
    }
    fit.ik.time_range_begin_s = o.time_range->first;
    fit.ik.time_range_end_s = o.time_range->second;
  }
  ArtefactLayout layout;
  layout.Set(Artefact::kCoordinates, out);
  layout.Set(Artefact::kMarkerErrors, errors);
  layout.Set(Artefact::kFitReport, o.report);
  fit.model = model;
  fit.model_source = model_path;
  fit.ignored_model_elements = result.ignored_model_elements;
  fit.markers = &data.data;
  fit.markers_source = marker_path;
  result.fit = FitStage(Session(), layout, fit);
  return result;
}

}  // namespace kt::pipeline
