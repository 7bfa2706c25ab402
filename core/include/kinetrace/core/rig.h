// A rig: the ordered, calibrated cameras of one capture, sharing one world frame.
#pragma once

#include "kinetrace/core/camera.h"
#include "kinetrace/core/units.h"

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace kt {

class Rig {
 public:
  Rig() = default;
  // Takes the cameras in order. Names must be non-empty and unique; throws kt::Error
  // (kBadInput) otherwise. `source_unit` is the length unit the calibration was given in (the
  // cameras' translations are in metres regardless).
  explicit Rig(std::vector<Camera> cameras, LengthUnit source_unit = LengthUnit::kMetre);

  // Appends a camera; throws kt::Error (kBadInput) when its name is empty or already used.
  void Add(Camera camera);

  std::size_t size() const { return cameras_.size(); }
  bool empty() const { return cameras_.empty(); }
  // Camera `i`; throws kt::Error (kUsage) when i ≥ size().
  const Camera& camera(std::size_t i) const;
  // Replaces camera `i` (e.g. after refining its pose); throws kt::Error (kUsage) when
  // i ≥ size(), (kBadInput) when the new name is empty or used by another camera.
  void set_camera(std::size_t i, Camera camera);
  const std::vector<Camera>& cameras() const { return cameras_; }

  // Index of the camera named `name`, or std::nullopt.
  std::optional<std::size_t> IndexOf(std::string_view name) const;
  // The camera named `name`; throws kt::Error (kUsage) naming it when there is none.
  const Camera& camera(std::string_view name) const;

  // The length unit of the file the rig was read from (or is meant to be written in).
  LengthUnit source_unit() const { return source_unit_; }
  void set_source_unit(LengthUnit unit) { source_unit_ = unit; }

 private:
  std::vector<Camera> cameras_;
  LengthUnit source_unit_ = LengthUnit::kMetre;
};

}  // namespace kt
