// When each frame of a recording was sampled.
#pragma once

#include <cstddef>
#include <vector>

namespace kt {

// Either a constant frame rate (time of frame i = start_time_s + i / rate_hz) or explicit,
// strictly increasing timestamps, one per frame. Seconds throughout.
class TimeBase {
 public:
  // A constant rate. rate_hz must be > 0 and finite.
  static TimeBase Constant(double rate_hz, double start_time_s = 0.0);
  // Explicit timestamps (seconds), strictly increasing and finite.
  static TimeBase Explicit(std::vector<double> timestamps_s);

  TimeBase() = default;  // 1 Hz, starting at 0: a placeholder until set

  bool is_constant() const { return timestamps_s_.empty(); }
  // Constant rate; for explicit timestamps, the mean rate (frames − 1) / duration, or 0 when
  // fewer than two frames.
  double rate_hz() const;
  double start_time_s() const;
  // Time of frame `frame` (no bounds check for constant rate; explicit requires frame < size).
  double time_s(std::size_t frame) const;
  // The explicit timestamps (empty for a constant rate).
  const std::vector<double>& timestamps_s() const { return timestamps_s_; }

  bool operator==(const TimeBase& other) const = default;

 private:
  double rate_hz_ = 1.0;
  double start_time_s_ = 0.0;
  std::vector<double> timestamps_s_;
};

}  // namespace kt
