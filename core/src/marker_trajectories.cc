#include "kinetrace/core/marker_trajectories.h"

#include <limits>
#include <utility>

namespace kt {

namespace {
const Eigen::Vector3d kNaN3 = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
}  // namespace

MarkerTrajectories::MarkerTrajectories(std::size_t num_frames,
                                       std::vector<std::string> marker_names, TimeBase time_base)
    : num_frames_(num_frames),
      names_(std::move(marker_names)),
      descriptions_(names_.size()),
      time_base_(std::move(time_base)),
      positions_(num_frames * names_.size(), kNaN3),
      valid_(num_frames * names_.size(), 0),
      residuals_(num_frames * names_.size(), kUnknownResidual),
      camera_masks_(num_frames * names_.size(), 0) {}

void MarkerTrajectories::set_marker_name(std::size_t marker, std::string name) {
  names_.at(marker) = std::move(name);
}

std::optional<std::size_t> MarkerTrajectories::FindMarker(std::string_view name) const {
  for (std::size_t i = 0; i < names_.size(); ++i) {
    if (names_[i] == name) return i;
  }
  return std::nullopt;
}

void MarkerTrajectories::set_marker_description(std::size_t marker, std::string description) {
  descriptions_.at(marker) = std::move(description);
}

void MarkerTrajectories::SetSample(std::size_t frame, std::size_t marker,
                                   const Eigen::Vector3d& position_m, double residual_m,
                                   std::uint64_t camera_mask) {
  const std::size_t i = Index(frame, marker);
  positions_[i] = position_m;
  valid_[i] = 1;
  residuals_[i] = residual_m;
  camera_masks_[i] = camera_mask;
}

void MarkerTrajectories::SetMissing(std::size_t frame, std::size_t marker) {
  const std::size_t i = Index(frame, marker);
  positions_[i] = kNaN3;
  valid_[i] = 0;
  residuals_[i] = kUnknownResidual;
  camera_masks_[i] = 0;
}

double MarkerTrajectories::ValidFraction() const {
  if (valid_.empty()) return 0.0;
  std::size_t n = 0;
  for (std::uint8_t v : valid_) n += v;
  return static_cast<double>(n) / static_cast<double>(valid_.size());
}

}  // namespace kt
