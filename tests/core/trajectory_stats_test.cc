#include "kinetrace/core/trajectory_stats.h"

#include <gtest/gtest.h>

namespace kt {
namespace {

TEST(Quantile, MatchesType7Definition) {
  std::vector<double> v = {5, 1, 4, 2, 3};
  EXPECT_DOUBLE_EQ(*Quantile(&v, 0.5), 3.0);
  v = {1, 2, 3, 4};
  EXPECT_DOUBLE_EQ(*Quantile(&v, 0.5), 2.5);
  v = {10, 0, 20, 30, 40};
  EXPECT_DOUBLE_EQ(*Quantile(&v, 0.95), 38.0);  // numpy.quantile([0,10,20,30,40], .95)
  v = {};
  EXPECT_FALSE(Quantile(&v, 0.5).has_value());
}

TEST(TrajectoryStats, CountsGapsButNotLeadingOrTrailingInvalidRuns) {
  // Marker A: . x x . . x . .   (x valid)  → one gap of 2 frames between the valid samples.
  // Marker B: never valid.
  MarkerTrajectories d(8, {"A", "B"}, TimeBase::Constant(10));
  d.SetSample(1, 0, {0, 0, 0}, 0.001);
  d.SetSample(2, 0, {0, 0, 0}, 0.003);
  d.SetSample(5, 0, {0, 0, 0});
  const TrajectoryStats s = ComputeTrajectoryStats(d);
  EXPECT_EQ(s.per_marker[0].gaps, 1u);
  EXPECT_EQ(s.per_marker[0].longest_gap_frames, 2u);
  EXPECT_EQ(s.per_marker[0].valid_samples, 3u);
  EXPECT_EQ(s.markers_never_valid, 1u);
  EXPECT_EQ(s.residual_samples, 2u);
  EXPECT_DOUBLE_EQ(*s.residual_median_m, 0.002);
  EXPECT_DOUBLE_EQ(*s.residual_max_m, 0.003);
  EXPECT_DOUBLE_EQ(s.valid_fraction, 3.0 / 16.0);
  EXPECT_FALSE(s.per_marker[1].residual_median_m.has_value());
}

}  // namespace
}  // namespace kt
