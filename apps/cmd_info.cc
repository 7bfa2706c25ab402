// kinetrace info FILE [--json]: what a marker file holds.
#include <cmath>
#include <cstdio>
#include <iostream>
#include <string>

#include "commands.h"
#include "kinetrace/core/io/marker_file.h"
#include "kinetrace/core/io/marker_file_summary.h"
#include "kinetrace/core/trajectory_stats.h"
#include "options.h"

namespace kt::app {
namespace {

struct InfoOptions {
  std::string file;
  bool json = false;
  bool markers = false;
};

int RunInfo(const InfoOptions& o) {
  const MarkerFile f = ReadMarkerFile(o.file);
  const MarkerTrajectories& d = f.data;
  const TrajectoryStats s = ComputeTrajectoryStats(d);
  const double rate = d.time_base().rate_hz();
  const std::string units(ToString(d.source_unit()));

  if (o.json) {
    std::cout << MarkerFileSummaryJson(o.file, f, s);
    return 0;
  }

  std::cout << "file       " << o.file << "\n";
  std::cout << "format     " << ToString(f.format);
  if (f.c3d)
    std::cout << " (" << ToString(f.c3d->processor) << ", " << ToString(f.c3d->storage) << ")";
  std::cout << "\n";
  std::cout << "points     " << s.markers << " markers x " << s.frames << " frames\n";
  std::cout << "rate       " << Fixed(rate, 3) << " Hz"
            << (d.time_base().is_constant() ? "" : " (mean of explicit timestamps)") << ", start "
            << Fixed(d.time_base().start_time_s(), 4) << " s\n";
  std::cout << "units      " << units << " (in the file)\n";
  std::cout << "valid      " << Fixed(100.0 * s.valid_fraction, 1) << " % of samples";
  if (s.markers_never_valid) std::cout << ", " << s.markers_never_valid << " markers never valid";
  std::cout << "\n";
  if (s.residual_median_m) {
    std::cout << "residuals  median " << Fixed(*s.residual_median_m * 1e3, 3) << " mm, p95 "
              << Fixed(*s.residual_p95_m * 1e3, 3) << " mm, max "
              << Fixed(*s.residual_max_m * 1e3, 3) << " mm (" << s.residual_samples
              << " samples)\n";
  } else {
    std::cout << "residuals  none recorded\n";
  }
  std::cout << "gaps       " << s.gaps << " (longest " << s.longest_gap_frames << " frames)\n";
  if (!d.analog.empty()) {
    std::cout << "analog     " << d.analog.num_channels() << " channels at "
              << Fixed(d.analog.rate_hz, 3) << " Hz\n";
  } else {
    std::cout << "analog     none\n";
  }
  if (f.c3d && !f.c3d->rotations.empty()) {
    const C3dRotations& r = f.c3d->rotations;
    std::cout << "rotations  " << r.num_rotations() << " at " << Fixed(r.rate_hz, 3) << " Hz, "
              << Fixed(100.0 * r.valid_fraction(), 1) << " % of samples valid:";
    for (const std::string& label : r.labels) std::cout << " " << label;
    std::cout << "\n";
  }
  if (!d.events.empty()) std::cout << "events     " << d.events.size() << "\n";
  if (o.markers) {
    std::printf("\n%-24s %8s %6s %8s %14s\n", "marker", "valid %", "gaps", "longest",
                "residual mm");
    for (const MarkerStats& m : s.per_marker) {
      std::printf("%-24s %8.1f %6zu %8zu %14s\n", m.name.c_str(), 100.0 * m.valid_fraction, m.gaps,
                  m.longest_gap_frames,
                  m.residual_median_m ? Fixed(*m.residual_median_m * 1e3, 3).c_str() : "-");
    }
  } else {
    std::cout << "labels     ";
    for (std::size_t i = 0; i < d.marker_names().size(); ++i) {
      std::cout << (i ? " " : "") << d.marker_names()[i];
    }
    std::cout << "\n";
  }
  return 0;
}

}  // namespace

void RegisterInfo(CLI::App& app, Runner* runner) {
  auto opts = std::make_shared<InfoOptions>();
  CLI::App* cmd = app.add_subcommand(
      "info",
      "Summarise a marker file (C3D, TRC or CSV): points, frames, rate, units, labels, "
      "valid fraction, residuals, gaps, analog channels, C3D rotations.");
  cmd->add_option("file", opts->file, "C3D, TRC or CSV file")->required();
  cmd->add_flag("--json", opts->json, "print one JSON object instead of text");
  cmd->add_flag("--markers", opts->markers, "text output: a table per marker");
  cmd->callback([opts, runner] { *runner = [opts] { return RunInfo(*opts); }; });
}

}  // namespace kt::app
