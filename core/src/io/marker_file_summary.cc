#include "kinetrace/core/io/marker_file_summary.h"

#include <cctype>
#include <optional>
#include <string>
#include <vector>

#include "kinetrace/core/json.h"

namespace kt {
namespace {

nlohmann::json MmOrNull(const std::optional<double>& metres) {
  if (!metres) return nullptr;
  return *metres * 1000.0;
}

}  // namespace

std::string MarkerFileSummaryJson(const std::string& path, const MarkerFile& file,
                                  const TrajectoryStats& stats) {
  const MarkerTrajectories& data = file.data;
  nlohmann::json j;
  j["file"] = path;
  j["format"] = std::string(ToString(file.format));
  j["points"] = stats.markers;
  j["frames"] = stats.frames;
  j["rate_hz"] = data.time_base().rate_hz();
  j["start_time_s"] = data.time_base().start_time_s();
  j["duration_s"] = stats.frames > 1
                        ? data.time_base().time_s(stats.frames - 1) - data.time_base().time_s(0)
                        : 0.0;
  j["units"] = std::string(ToString(data.source_unit()));
  j["labels"] = data.marker_names();
  j["valid_fraction"] = stats.valid_fraction;
  j["residual_samples"] = stats.residual_samples;
  j["residual_median_mm"] = MmOrNull(stats.residual_median_m);
  j["residual_p95_mm"] = MmOrNull(stats.residual_p95_m);
  j["residual_max_mm"] = MmOrNull(stats.residual_max_m);
  j["gaps"] = stats.gaps;
  j["longest_gap_frames"] = stats.longest_gap_frames;
  j["markers_never_valid"] = stats.markers_never_valid;
  j["analog_channels"] = data.analog.num_channels();
  j["analog_rate_hz"] =
      data.analog.empty() ? nlohmann::json(nullptr) : nlohmann::json(data.analog.rate_hz);
  j["events"] = data.events.size();
  const C3dRotations* rotations = file.c3d ? &file.c3d->rotations : nullptr;
  const bool has_rotations = rotations && !rotations->empty();
  j["rotations"] = has_rotations ? rotations->num_rotations() : 0;
  j["rotation_rate_hz"] =
      has_rotations ? nlohmann::json(rotations->rate_hz) : nlohmann::json(nullptr);
  j["rotation_labels"] = has_rotations ? rotations->labels : std::vector<std::string>();
  j["rotation_valid_fraction"] =
      has_rotations ? nlohmann::json(rotations->valid_fraction()) : nlohmann::json(nullptr);
  if (file.c3d) {
    std::string processor(ToString(file.c3d->processor));  // "Intel", "DEC", "MIPS"
    for (char& c : processor) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    j["processor"] = processor;
    j["storage"] = std::string(ToString(file.c3d->storage));
  } else {
    j["processor"] = nullptr;
    j["storage"] = nullptr;
  }
  nlohmann::json markers = nlohmann::json::array();
  for (const MarkerStats& m : stats.per_marker) {
    markers.push_back({{"name", m.name},
                       {"valid_fraction", m.valid_fraction},
                       {"gaps", m.gaps},
                       {"longest_gap_frames", m.longest_gap_frames},
                       {"residual_median_mm", MmOrNull(m.residual_median_m)}});
  }
  j["markers"] = std::move(markers);
  return kt::json::ToText(j);
}

}  // namespace kt
