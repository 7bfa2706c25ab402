// Summary statistics of a MarkerTrajectories: coverage, gaps and residuals. Used by
// `kinetrace info` and by reports.
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include "kinetrace/core/marker_trajectories.h"

namespace kt {

struct MarkerStats {
  std::string name;
  std::size_t valid_samples = 0;
  double valid_fraction = 0.0;
  // A gap is a maximal run of invalid frames with valid frames on both sides (leading and
  // trailing invalid runs are not gaps: the marker was simply not yet / no longer seen).
  std::size_t gaps = 0;
  std::size_t longest_gap_frames = 0;
  std::optional<double> residual_median_m;  // over valid samples with a known residual
};

struct TrajectoryStats {
  std::size_t frames = 0;
  std::size_t markers = 0;
  double valid_fraction = 0.0;
  std::size_t gaps = 0;                // total over markers
  std::size_t longest_gap_frames = 0;  // over all markers
  std::size_t markers_never_valid = 0;
  // Residual statistics over every valid sample with a known (finite) residual; empty when
  // the data carry no residuals.
  std::size_t residual_samples = 0;
  std::optional<double> residual_median_m;
  std::optional<double> residual_p95_m;
  std::optional<double> residual_max_m;
  std::vector<MarkerStats> per_marker;
};

// One pass over the data; O(T·M) plus the median selections.
TrajectoryStats ComputeTrajectoryStats(const MarkerTrajectories& data);

// The q-quantile (0 ≤ q ≤ 1) of `values` by linear interpolation between order statistics
// (the "type 7" definition used by numpy and R). Reorders `values`. Empty input → nullopt.
std::optional<double> Quantile(std::vector<double>* values, double q);

}  // namespace kt
