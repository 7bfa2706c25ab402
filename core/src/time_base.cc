#include "kinetrace/core/time_base.h"

#include <cmath>
#include <string>
#include <utility>

#include "kinetrace/core/error.h"

namespace kt {

TimeBase TimeBase::Constant(double rate_hz, double start_time_s) {
  if (!(rate_hz > 0.0) || !std::isfinite(rate_hz)) {
    throw Error::Usage("frame rate must be positive and finite, got " + FormatNumber(rate_hz));
  }
  if (!std::isfinite(start_time_s)) throw Error::Usage("start time must be finite");
  TimeBase tb;
  tb.rate_hz_ = rate_hz;
  tb.start_time_s_ = start_time_s;
  return tb;
}

TimeBase TimeBase::Explicit(std::vector<double> timestamps_s) {
  for (std::size_t i = 0; i < timestamps_s.size(); ++i) {
    if (!std::isfinite(timestamps_s[i])) {
      throw Error::Usage("timestamp " + std::to_string(i) + " is not finite");
    }
    if (i > 0 && !(timestamps_s[i] > timestamps_s[i - 1])) {
      throw Error::Usage("timestamps must be strictly increasing (frame " + std::to_string(i) +
                         ")");
    }
  }
  TimeBase tb;
  tb.timestamps_s_ = std::move(timestamps_s);
  if (!tb.timestamps_s_.empty()) tb.start_time_s_ = tb.timestamps_s_.front();
  tb.rate_hz_ = tb.rate_hz();
  return tb;
}

double TimeBase::rate_hz() const {
  if (is_constant()) return rate_hz_;
  if (timestamps_s_.size() < 2) return 0.0;
  return static_cast<double>(timestamps_s_.size() - 1) /
         (timestamps_s_.back() - timestamps_s_.front());
}

double TimeBase::start_time_s() const { return start_time_s_; }

double TimeBase::time_s(std::size_t frame) const {
  if (is_constant()) return start_time_s_ + static_cast<double>(frame) / rate_hz_;
  return timestamps_s_.at(frame);
}

}  // namespace kt
