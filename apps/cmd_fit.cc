// kinetrace fit --model MODEL(.osim|.toml) --markers IN(.trc|.c3d|.csv) [--setup IK_SETUP.xml]
//   [--time-range A B] [--out OUT.mot] [--errors OUT_errors.sto] [--report FILE.json]
//   [--threads N] [--robust huber|cauchy] [--robust-scale M] [--data-up y|z] [--quiet]
#include <cmath>
#include <iostream>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "commands.h"
#include "kinetrace/core/error.h"
#include "kinetrace/pipeline/fit_file.h"
#include "kinetrace/skeleton/inverse_kinematics.h"
#include "options.h"

namespace kt::app {
namespace {

// Exit code when the fit failed: more than half of its frames failed (documented in --help).
constexpr int kExitFitFailed = 1;

// Metres as "X mm", or "-" when undefined.
std::string Millimetres(double metres) {
  if (!std::isfinite(metres)) return "-";
  std::ostringstream os;
  os << 1000.0 * metres << " mm";
  return os.str();
}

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
  pipeline::FitFileOptions o;
  o.model = c.model;
  o.markers = c.markers;
  o.setup = c.setup;
  o.out = c.out;
  o.errors = c.errors;
  o.report = c.report;
  if (!c.time_range.empty()) {
    if (c.time_range.size() != 2) {
      throw Error::Usage("fit: --time-range takes two times A ≤ B (seconds)");
    }
    o.time_range = std::make_pair(c.time_range[0], c.time_range[1]);
  }
  o.data_z_up = c.data_up == "z";
  o.ik.threads = c.threads;
  if (c.robust == "huber") {
    o.ik.robust_loss = skeleton::IkOptions::RobustLoss::kHuber;
  } else if (c.robust == "cauchy") {
    o.ik.robust_loss = skeleton::IkOptions::RobustLoss::kCauchy;
  }
  o.ik.robust_scale_m = c.robust_scale;
  const pipeline::FitFileResult result = pipeline::FitFile(o);
  const std::vector<std::string>& ignored = result.ignored_model_elements;
  const skeleton::IkResult& r = result.fit.ik;
  if (!c.quiet) {
    std::cerr << "fit: " << r.summary.frames << " frames (" << r.summary.frames_failed
              << " failed), marker RMS mean " << Millimetres(r.summary.marker_rms_mean_m)
              << ", max " << Millimetres(r.summary.marker_max_m) << ", " << r.summary.seconds
              << " s on " << r.summary.threads << " thread(s)\n";
    for (const std::string& s : ignored) std::cerr << "fit: model: " << s << "\n";
    if (!r.summary.model_markers_without_data.empty()) {
      std::cerr << "fit: " << r.summary.model_markers_without_data.size()
                << " model markers have no data\n";
    }
    if (!r.summary.unobserved_coordinates.empty()) {
      const std::size_t n = r.summary.unobserved_coordinates.size();
      std::cerr << "fit: " << n << (n == 1 ? " coordinate" : " coordinates")
                << " no marker moves, written as NaN:";
      for (const std::string& name : r.summary.unobserved_coordinates) std::cerr << " " << name;
      std::cerr << "\n";
    }
    for (const auto& f : r.frames) {
      if (!f.valid) std::cerr << "fit: frame at " << f.time_s << " s failed: " << f.reason << "\n";
    }
  }
  if (!result.fit.ok) {
    std::cerr << "fit: the fit failed: " << result.fit.failure << "\n";
    return kExitFitFailed;
  }
  return 0;
}

}  // namespace

void RegisterFit(CLI::App& app, Runner* runner) {
  auto o = std::make_shared<FitCli>();
  CLI::App* cmd = app.add_subcommand(
      "fit",
      "Inverse kinematics: fit a skeleton model to marker trajectories (OpenSim's objective). "
      "Exit code 1 when the fit failed (more than half of the frames failed; the outputs are "
      "written), 3 when no model marker matches a label of the marker data.");
  cmd->add_option("--model", o->model, "body model (.osim or .toml)");
  cmd->add_option("--markers", o->markers, "marker trajectories (.trc, .c3d, .csv)");
  cmd->add_option("--setup", o->setup, "OpenSim IK setup XML (tasks, time range, files)");
  cmd->add_option("--time-range", o->time_range, "first and last time (s)")->expected(2);
  cmd->add_option("--out", o->out, "coordinates (.mot, degrees for rotations)");
  cmd->add_option("--errors", o->errors,
                  "marker errors (.sto; default <out>_marker_errors.sto beside --out)");
  cmd->add_option("--report", o->report, "summary JSON");
  AddThreadsOption(cmd, &o->threads);
  cmd->add_option("--robust", o->robust, "robust loss against mislabelled markers")
      ->check(CLI::IsMember({"huber", "cauchy"}));
  cmd->add_option("--robust-scale", o->robust_scale, "robust loss scale (m)")
      ->check(PositiveNumber());
  cmd->add_option("--data-up", o->data_up, "up axis of the marker data (z: rotated to Y-up)")
      ->check(CLI::IsMember({"y", "z"}));
  AddQuietFlag(cmd, &o->quiet, "print nothing on success");
  cmd->callback([o, runner] { *runner = [o] { return RunFit(*o); }; });
}

}  // namespace kt::app
