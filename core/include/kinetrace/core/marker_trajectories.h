// MarkerTrajectories: the 3D marker data of one trial, the value type every stage passes on.
//
// T frames × M markers. Each sample has a position (metres, lab frame), a validity flag, a
// residual (metres; NaN = unknown / not recorded) and a camera mask (bit k set = camera k
// contributed; up to 64 cameras; 0 = unknown). Frames are sampled on a TimeBase. Optional
// analog channels and events ride along. Everything inside is SI; `source_unit` only
// remembers the length unit of the file the data came from, so that writers can use it.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "kinetrace/core/time_base.h"
#include "kinetrace/core/units.h"

namespace kt {

// Analog channels sampled at their own rate (often a multiple of the frame rate).
struct AnalogChannels {
  double rate_hz = 0.0;
  std::vector<std::string> labels;
  std::vector<std::string> units;         // one per channel, as given by the source ("V", "N")
  std::vector<std::string> descriptions;  // one per channel (may be empty strings)
  // samples(i, c): sample i of channel c, in channel units (offset and scales applied).
  Eigen::MatrixXd samples;

  std::size_t num_channels() const { return labels.size(); }
  std::size_t num_samples() const { return static_cast<std::size_t>(samples.rows()); }
  bool empty() const { return labels.empty(); }
};

// A labelled instant (foot strike, ...).
struct Event {
  std::string label;
  std::string context;  // "Left", "Right", "General" or empty
  double time_s = 0.0;
};

class MarkerTrajectories {
 public:
  MarkerTrajectories() = default;
  // All samples start invalid (position NaN, residual NaN, mask 0).
  MarkerTrajectories(std::size_t num_frames, std::vector<std::string> marker_names,
                     TimeBase time_base);

  std::size_t num_frames() const { return num_frames_; }
  std::size_t num_markers() const { return names_.size(); }

  const std::vector<std::string>& marker_names() const { return names_; }
  void set_marker_name(std::size_t marker, std::string name);
  // Index of the first marker with exactly this name.
  std::optional<std::size_t> FindMarker(std::string_view name) const;

  // Per-marker free text (C3D POINT:DESCRIPTIONS); empty strings when unknown.
  const std::vector<std::string>& marker_descriptions() const { return descriptions_; }
  void set_marker_description(std::size_t marker, std::string description);

  const TimeBase& time_base() const { return time_base_; }
  void set_time_base(TimeBase time_base) { time_base_ = std::move(time_base); }

  LengthUnit source_unit() const { return source_unit_; }
  void set_source_unit(LengthUnit unit) { source_unit_ = unit; }

  // Sample access. Positions in metres; residual in metres.
  const Eigen::Vector3d& position(std::size_t frame, std::size_t marker) const {
    return positions_[Index(frame, marker)];
  }
  bool valid(std::size_t frame, std::size_t marker) const {
    return valid_[Index(frame, marker)] != 0;
  }
  double residual(std::size_t frame, std::size_t marker) const {
    return residuals_[Index(frame, marker)];
  }
  std::uint64_t camera_mask(std::size_t frame, std::size_t marker) const {
    return camera_masks_[Index(frame, marker)];
  }

  // Marks the sample valid with this position (metres), residual (metres, NaN = unknown) and
  // camera mask (0 = unknown).
  void SetSample(std::size_t frame, std::size_t marker, const Eigen::Vector3d& position_m,
                 double residual_m = kUnknownResidual, std::uint64_t camera_mask = 0);
  // Marks the sample invalid: position and residual NaN, mask 0.
  void SetMissing(std::size_t frame, std::size_t marker);
  // Changes only the position of a sample (e.g. an axis conversion); keeps validity.
  void SetPosition(std::size_t frame, std::size_t marker, const Eigen::Vector3d& position_m) {
    positions_[Index(frame, marker)] = position_m;
  }

  // Fraction of valid samples over all frames and markers (0 when empty).
  double ValidFraction() const;

  // Frame-major contiguous storage (index frame * num_markers + marker), for hot loops.
  const std::vector<Eigen::Vector3d>& positions() const { return positions_; }
  const std::vector<std::uint8_t>& validity() const { return valid_; }
  const std::vector<double>& residuals() const { return residuals_; }
  const std::vector<std::uint64_t>& camera_masks() const { return camera_masks_; }

  AnalogChannels analog;
  std::vector<Event> events;

  static constexpr double kUnknownResidual = std::numeric_limits<double>::quiet_NaN();

 private:
  std::size_t Index(std::size_t frame, std::size_t marker) const {
    return frame * names_.size() + marker;
  }

  std::size_t num_frames_ = 0;
  std::vector<std::string> names_;
  std::vector<std::string> descriptions_;
  TimeBase time_base_;
  LengthUnit source_unit_ = LengthUnit::kMetre;
  std::vector<Eigen::Vector3d> positions_;
  std::vector<std::uint8_t> valid_;
  std::vector<double> residuals_;
  std::vector<std::uint64_t> camera_masks_;
};

}  // namespace kt
