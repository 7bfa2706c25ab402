#include "kinetrace/core/rig.h"

#include "kinetrace/core/error.h"

#include <utility>

namespace kt {

Rig::Rig(std::vector<Camera> cameras, LengthUnit source_unit) : source_unit_(source_unit) {
  cameras_.reserve(cameras.size());
  for (Camera& camera : cameras) Add(std::move(camera));
}

void Rig::Add(Camera camera) {
  if (camera.name().empty()) {
    throw Error(Error::Kind::kBadInput,
                "camera " + std::to_string(cameras_.size()) + " of the rig has no name");
  }
  if (IndexOf(camera.name())) {
    throw Error(Error::Kind::kBadInput, "two cameras of the rig are named '" + camera.name() + "'");
  }
  cameras_.push_back(std::move(camera));
}

const Camera& Rig::camera(std::size_t i) const {
  if (i >= cameras_.size()) {
    throw Error::Usage("camera index " + std::to_string(i) + " out of range (the rig has " +
                       std::to_string(cameras_.size()) + " cameras)");
  }
  return cameras_[i];
}

void Rig::set_camera(std::size_t i, Camera camera) {
  if (i >= cameras_.size()) {
    throw Error::Usage("camera index " + std::to_string(i) + " out of range (the rig has " +
                       std::to_string(cameras_.size()) + " cameras)");
  }
  if (camera.name().empty()) {
    throw Error(Error::Kind::kBadInput, "camera " + std::to_string(i) + " of the rig has no name");
  }
  const auto other = IndexOf(camera.name());
  if (other && *other != i) {
    throw Error(Error::Kind::kBadInput, "two cameras of the rig are named '" + camera.name() + "'");
  }
  cameras_[i] = std::move(camera);
}

std::optional<std::size_t> Rig::IndexOf(std::string_view name) const {
  for (std::size_t i = 0; i < cameras_.size(); ++i) {
    if (cameras_[i].name() == name) return i;
  }
  return std::nullopt;
}

const Camera& Rig::camera(std::string_view name) const {
  const auto i = IndexOf(name);
  if (!i) throw Error::Usage("the rig has no camera named '" + std::string(name) + "'");
  return cameras_[*i];
}

}  // namespace kt
