#include "kinetrace/core/trajectory_stats.h"

#include <algorithm>
#include <cmath>

namespace kt {

std::optional<double> Quantile(std::vector<double>* values, double q) {
  if (values->empty()) return std::nullopt;
  q = std::clamp(q, 0.0, 1.0);
  const double pos = q * static_cast<double>(values->size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(pos));
  const double frac = pos - static_cast<double>(lo);
  std::nth_element(values->begin(), values->begin() + static_cast<std::ptrdiff_t>(lo),
                   values->end());
  const double a = (*values)[lo];
  if (frac == 0.0 || lo + 1 >= values->size()) return a;
  // The next order statistic is the minimum of the upper part after nth_element.
  const double b =
      *std::min_element(values->begin() + static_cast<std::ptrdiff_t>(lo) + 1, values->end());
  return a + frac * (b - a);
}

TrajectoryStats ComputeTrajectoryStats(const MarkerTrajectories& data) {
  TrajectoryStats s;
  s.frames = data.num_frames();
  s.markers = data.num_markers();
  s.valid_fraction = data.ValidFraction();
  s.per_marker.resize(s.markers);
  std::vector<double> all_residuals;
  std::vector<double> marker_residuals;
  for (std::size_t m = 0; m < s.markers; ++m) {
    MarkerStats& ms = s.per_marker[m];
    ms.name = data.marker_names()[m];
    marker_residuals.clear();
    bool seen_valid = false;
    std::size_t run = 0;  // current run of invalid frames after a valid one
    for (std::size_t t = 0; t < s.frames; ++t) {
      if (data.valid(t, m)) {
        if (seen_valid && run > 0) {
          ++ms.gaps;
          ms.longest_gap_frames = std::max(ms.longest_gap_frames, run);
        }
        seen_valid = true;
        run = 0;
        ++ms.valid_samples;
        const double r = data.residual(t, m);
        if (std::isfinite(r)) marker_residuals.push_back(r);
      } else if (seen_valid) {
        ++run;
      }
    }
    ms.valid_fraction =
        s.frames ? static_cast<double>(ms.valid_samples) / static_cast<double>(s.frames) : 0.0;
    if (ms.valid_samples == 0) ++s.markers_never_valid;
    s.gaps += ms.gaps;
    s.longest_gap_frames = std::max(s.longest_gap_frames, ms.longest_gap_frames);
    all_residuals.insert(all_residuals.end(), marker_residuals.begin(), marker_residuals.end());
    ms.residual_median_m = Quantile(&marker_residuals, 0.5);
  }
  s.residual_samples = all_residuals.size();
  if (!all_residuals.empty()) {
    s.residual_max_m = *std::max_element(all_residuals.begin(), all_residuals.end());
    s.residual_median_m = Quantile(&all_residuals, 0.5);
    s.residual_p95_m = Quantile(&all_residuals, 0.95);
  }
  return s;
}

}  // namespace kt
