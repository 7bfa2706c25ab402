// kinetrace info FILE [--json]: what a marker file holds.
#include <cctype>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <string>
#include "kinetrace/core/json.h"

#include "commands.h"
#include "kinetrace/core/io/marker_file.h"
#include "kinetrace/core/trajectory_stats.h"

namespace kt::app {
namespace {

struct InfoOptions {
  std::string file;
  bool json = false;
  bool markers = false;
};

nlohmann::json MmOrNull(const std::optional<double>& metres) {
  if (!metres) return nullptr;
  return *metres * 1000.0;
}

std::string Fixed(double v, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*f", decimals, v);
  return buf;
}

int RunInfo(const InfoOptions& o) {
  const MarkerFile f = ReadMarkerFile(o.file);
  const MarkerTrajectories& d = f.data;
  const TrajectoryStats s = ComputeTrajectoryStats(d);
  const double rate = d.time_base().rate_hz();
  const std::string units(ToString(d.source_unit()));

  if (o.json) {
    nlohmann::json j;
    j["file"] = o.file;
    j["format"] = std::string(ToString(f.format));
    j["points"] = s.markers;
    j["frames"] = s.frames;
    j["rate_hz"] = rate;
    j["start_time_s"] = d.time_base().start_time_s();
    j["duration_s"] =
        s.frames > 1 ? d.time_base().time_s(s.frames - 1) - d.time_base().time_s(0) : 0.0;
    j["units"] = units;
    j["labels"] = d.marker_names();
    j["valid_fraction"] = s.valid_fraction;
    j["residual_samples"] = s.residual_samples;
    j["residual_median_mm"] = MmOrNull(s.residual_median_m);
    j["residual_p95_mm"] = MmOrNull(s.residual_p95_m);
    j["residual_max_mm"] = MmOrNull(s.residual_max_m);
    j["gaps"] = s.gaps;
    j["longest_gap_frames"] = s.longest_gap_frames;
    j["markers_never_valid"] = s.markers_never_valid;
    j["analog_channels"] = d.analog.num_channels();
    j["analog_rate_hz"] =
        d.analog.empty() ? nlohmann::json(nullptr) : nlohmann::json(d.analog.rate_hz);
    j["events"] = d.events.size();
    if (f.c3d) {
      std::string processor(ToString(f.c3d->processor));  // "Intel", "DEC", "MIPS"
      for (char& c : processor) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      j["processor"] = processor;
      j["storage"] = std::string(ToString(f.c3d->storage));
    } else {
      j["processor"] = nullptr;
      j["storage"] = nullptr;
    }
    nlohmann::json markers = nlohmann::json::array();
    for (const MarkerStats& m : s.per_marker) {
      markers.push_back({{"name", m.name},
                         {"valid_fraction", m.valid_fraction},
                         {"gaps", m.gaps},
                         {"longest_gap_frames", m.longest_gap_frames},
                         {"residual_median_mm", MmOrNull(m.residual_median_m)}});
    }
    j["markers"] = std::move(markers);
    std::cout << kt::json::ToText(j);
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
      "valid fraction, residuals, gaps.");
  cmd->add_option("file", opts->file, "C3D, TRC or CSV file")->required();
  cmd->add_flag("--json", opts->json, "print one JSON object instead of text");
  cmd->add_flag("--markers", opts->markers, "text output: a table per marker");
  cmd->callback([opts, runner] { *runner = [opts] { return RunInfo(*opts); }; });
}

}  // namespace kt::app
