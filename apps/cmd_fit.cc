// kinetrace fit --model MODEL(.osim|.toml) --markers IN(.trc|.c3d|.csv) [--setup IK_SETUP.xml]
//   [--time-range A B] [--out OUT.mot] [--errors OUT_errors.sto] [--report FILE.json]
//   [--threads N] [--robust huber|cauchy] [--robust-scale M] [--data-up y|z] [--quiet]
#include <cmath>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "commands.h"
#include "kinetrace/core/axes.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/marker_file.h"
#include "kinetrace/core/io/mot.h"
#include "kinetrace/core/session.h"
#include "kinetrace/pipeline/stages.h"
#include "kinetrace/skeleton/ik_setup.h"
#include "kinetrace/skeleton/inverse_kinematics.h"
#include "kinetrace/skeleton/model_io.h"

namespace kt::app {
namespace {

struct FitCli {
  std::string model;
  std::string markers;
  std::string setup;
  std::vector<double> time_range;
  std::string out;
  std::string errors;
  std::string report;
  int threads = 1;
  std::string robust;
  double robust_scale = 0.02;
  std::string data_up = "y";
  bool quiet = false;
};

int RunFit(const FitCli& c) {
  skeleton::IkSetup setup;
  const bool have_setup = !c.setup.empty();
  if (have_setup) setup = skeleton::ReadIkSetup(c.setup);
  const std::string model_path = !c.model.empty() ? c.model : setup.model_file;
  const std::string marker_path = !c.markers.empty() ? c.markers : setup.marker_file;
  if (model_path.empty()) throw Error::Usage("fit: no model (--model, or model_file in --setup)");
  if (marker_path.empty()) {
    throw Error::Usage("fit: no marker data (--markers, or marker_file in --setup)");
  }
  std::string out = c.out;
  if (out.empty() && have_setup && !setup.output_motion_file.empty()) {
    out = setup.output_motion_file;
  }
  if (!out.empty() && FileExtension(out) != "mot" && FileExtension(out) != "sto") {
    throw Error::Usage("fit: --out must be a .mot or .sto file");
  }

  std::vector<std::string> ignored;
  const skeleton::Model model = skeleton::ReadModelFile(model_path, &ignored);
  MarkerFile data = ReadMarkerFile(marker_path);
  if (c.data_up == "z") RotatePositions(UpAxisRotation(UpAxis::kZ, UpAxis::kY), &data.data);

  skeleton::IkTasks tasks;
  skeleton::IkOptions options;
  options.threads = c.threads;
  if (have_setup) {
    Table coordinate_file;
    const Table* cf = nullptr;
    if (!setup.coordinate_file.empty()) {
      coordinate_file = ReadMot(setup.coordinate_file);
      cf = &coordinate_file;
    }
    std::vector<double> times(data.data.num_frames());
    for (std::size_t f = 0; f < times.size(); ++f) times[f] = data.data.time_base().time_s(f);
    tasks = skeleton::IkTasksFromSetup(setup, model, cf, times);
    options.accuracy = setup.accuracy;
    if (setup.time_range) {
      options.time_range_begin_s = setup.time_range->first;
      options.time_range_end_s = setup.time_range->second;
    }
  }
  if (!c.time_range.empty()) {
    if (c.time_range.size() != 2 || !(c.time_range[0] <= c.time_range[1])) {
      throw Error::Usage("fit: --time-range takes two times A ≤ B (seconds)");
    }
    options.time_range_begin_s = c.time_range[0];
    options.time_range_end_s = c.time_range[1];
  }
  if (c.robust == "huber") {
    options.robust_loss = skeleton::IkOptions::RobustLoss::kHuber;
  } else if (c.robust == "cauchy") {
    options.robust_loss = skeleton::IkOptions::RobustLoss::kCauchy;
  }
  options.robust_scale_m = c.robust_scale;

  std::string errors = c.errors;
  if (errors.empty() && !out.empty()) {
    const std::filesystem::path p(out);
    errors = (p.parent_path() / (p.stem().string() + "_marker_errors.sto")).string();
  }
  pipeline::ArtefactLayout layout;
  layout.Set(pipeline::Artefact::kCoordinates, out);
  layout.Set(pipeline::Artefact::kMarkerErrors, errors);
  layout.Set(pipeline::Artefact::kFitReport, c.report);
  pipeline::FitStageOptions fit;
  fit.model = model;
  fit.model_source = model_path;
  fit.ignored_model_elements = ignored;
  fit.markers = &data.data;
  fit.markers_source = marker_path;
  fit.tasks = tasks;
  fit.ik = options;
  const pipeline::FitStageResult result = pipeline::FitStage(Session(), layout, fit);
  const skeleton::IkResult& r = result.ik;
  if (!c.quiet) {
    std::cerr << "fit: " << r.summary.frames << " frames (" << r.summary.frames_failed
              << " failed), marker RMS mean " << 1000.0 * r.summary.marker_rms_mean_m << " mm, max "
              << 1000.0 * r.summary.marker_max_m << " mm, " << r.summary.seconds << " s on "
              << r.summary.threads << " thread(s)\n";
    for (const std::string& s : ignored) std::cerr << "fit: model: " << s << "\n";
    if (!r.summary.model_markers_without_data.empty()) {
      std::cerr << "fit: " << r.summary.model_markers_without_data.size()
                << " model markers have no data\n";
    }
    for (const auto& f : r.frames) {
      if (!f.valid) std::cerr << "fit: frame at " << f.time_s << " s failed: " << f.reason << "\n";
    }
  }
  return r.summary.frames_failed == r.summary.frames ? 1 : 0;
}

}  // namespace

void RegisterFit(CLI::App& app, Runner* runner) {
  auto o = std::make_shared<FitCli>();
  CLI::App* cmd = app.add_subcommand(
      "fit",
      "Inverse kinematics: fit a skeleton model to marker trajectories (OpenSim's objective)");
  cmd->add_option("--model", o->model, "body model (.osim or .toml)");
  cmd->add_option("--markers", o->markers, "marker trajectories (.trc, .c3d, .csv)");
  cmd->add_option("--setup", o->setup, "OpenSim IK setup XML (tasks, time range, files)");
  cmd->add_option("--time-range", o->time_range, "first and last time (s)")->expected(2);
  cmd->add_option("--out", o->out, "coordinates (.mot, degrees for rotations)");
  cmd->add_option("--errors", o->errors,
                  "marker errors (.sto; default <out>_marker_errors.sto beside --out)");
  cmd->add_option("--report", o->report, "summary JSON");
  cmd->add_option("--threads", o->threads, "worker threads (0 = all cores)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--robust", o->robust, "robust loss against mislabelled markers")
      ->check(CLI::IsMember({"huber", "cauchy"}));
  cmd->add_option("--robust-scale", o->robust_scale, "robust loss scale (m)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--data-up", o->data_up, "up axis of the marker data (z: rotated to Y-up)")
      ->check(CLI::IsMember({"y", "z"}));
  cmd->add_flag("-q,--quiet", o->quiet, "print nothing on success");
  cmd->callback([o, runner] { *runner = [o] { return RunFit(*o); }; });
}

}  // namespace kt::app
