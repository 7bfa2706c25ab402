// What a marker file holds, as one JSON object (`kinetrace info --json`).
#pragma once

#include <string>

#include "kinetrace/core/io/marker_file.h"
#include "kinetrace/core/trajectory_stats.h"

namespace kt {

// The summary of `file` (read from `path`) with its statistics `stats`: file, format, points,
// frames, rate_hz, start_time_s, duration_s, units (the file's), labels, valid_fraction,
// residual_samples, residual_{median,p95,max}_mm, gaps, longest_gap_frames,
// markers_never_valid, analog_channels, analog_rate_hz, events, rotations (C3D ROTATION group:
// count, 0 when none), rotation_rate_hz and rotation_valid_fraction (null when none),
// rotation_labels, processor and storage (C3D: "intel"/"dec"/"mips", "float"/"int16"; else
// null) and per marker name, valid_fraction, gaps, longest_gap_frames, residual_median_mm.
// Unknown values are null. Indented text, one trailing newline.
std::string MarkerFileSummaryJson(const std::string& path, const MarkerFile& file,
                                  const TrajectoryStats& stats);

}  // namespace kt
