#include "kinetrace/calib/footage_timing.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <unordered_map>

#include "calib_internal.h"
#include "kinetrace/core/error.h"

namespace kt::calib {
namespace {

using CornerMap = std::unordered_map<int, Eigen::Vector2d>;
using internal::CornersById;

}  // namespace

std::vector<ViewObservation> ResampleViews(const std::vector<ViewObservation>& views,
                                           const FootageTiming& timing, double fps,
                                           const std::vector<int>& reference_frames,
                                           int min_corners, double max_step_fraction,
                                           double max_error_px) {
  if (!(fps > 0.0) || !(timing.rate_ratio > 0.0)) {
    throw Error::Usage("calibration timing: fps and rate_ratio must be positive");
  }
  std::map<int, const ViewObservation*> at;
  for (const ViewObservation& v : views) at.emplace(v.frame, &v);
  std::map<int, CornerMap> corners;  // built on demand
  auto corners_of = [&](int frame) -> const CornerMap* {
    const auto v = at.find(frame);
    if (v == at.end()) return nullptr;
    auto [it, fresh] = corners.try_emplace(frame);
    if (fresh) it->second = CornersById(*v->second);
    return &it->second;
  };
  const double frames_per_s = fps * timing.rate_ratio;  // the camera's frames per second
  std::vector<ViewObservation> out;
  for (const int f : reference_frames) {
    const double p = timing.FrameAt(f, fps);
    const int k0 = static_cast<int>(std::floor(p));
    const double u = p - k0;
    const CornerMap* base = corners_of(k0);
    const CornerMap* next = corners_of(k0 + 1);
    if (base == nullptr || next == nullptr) continue;
    const CornerMap* prev = corners_of(k0 - 1);
    const CornerMap* after = corners_of(k0 + 2);
    const ViewObservation& source = *at.at(k0);
    const double max_step = max_step_fraction * internal::CornerExtent(source);
    double w[4], dw[4];
    internal::CubicLagrangeWeights(u, w, dw);
    ViewObservation v;
    v.camera = source.camera;
    v.frame = f;
    v.image_width = source.image_width;
    v.image_height = source.image_height;
    for (const auto& [id, x1] : *base) {
      const auto n = next->find(id);
      if (n == next->end()) continue;
      const Eigen::Vector2d x2 = n->second;
      if ((x2 - x1).norm() > max_step) continue;
      Eigen::Vector2d pixel = (1.0 - u) * x1 + u * x2, velocity = (x2 - x1) * frames_per_s;
      const auto a = prev ? prev->find(id) : CornerMap::const_iterator{};
      const auto b = after ? after->find(id) : CornerMap::const_iterator{};
      if (prev && after && a != prev->end() && b != after->end() &&
          (x1 - a->second).norm() <= max_step && (b->second - x2).norm() <= max_step) {
        const Eigen::Vector2d x0 = a->second, x3 = b->second;
        // The cubic's departure from the parabola through the first three frames: where the
        // motion bends this much within four frames, no interpolation is trusted.
        const Eigen::Vector2d third = x3 - 3.0 * x2 + 3.0 * x1 - x0;
        if (third.norm() * std::abs((u + 1.0) * u * (u - 1.0)) / 6.0 > max_error_px) continue;
        pixel = w[0] * x0 + w[1] * x1 + w[2] * x2 + w[3] * x3;
        velocity = (dw[0] * x0 + dw[1] * x1 + dw[2] * x2 + dw[3] * x3) * frames_per_s;
      } else if ((x2 - x1).norm() * std::min(u, 1.0 - u) > max_error_px) {
        continue;  // linear between two frames only where the corner hardly moves
      }
      v.corner_ids.push_back(id);
      v.pixels.push_back(pixel);
      v.velocities_px_s.push_back(velocity);
    }
    if (static_cast<int>(v.corner_ids.size()) < min_corners) continue;
    // Corners in ascending id order, as detections give them.
    std::vector<std::size_t> order(v.corner_ids.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::sort(order.begin(), order.end(),
              [&](std::size_t a, std::size_t b) { return v.corner_ids[a] < v.corner_ids[b]; });
    ViewObservation sorted = v;
    for (std::size_t i = 0; i < order.size(); ++i) {
      sorted.corner_ids[i] = v.corner_ids[order[i]];
      sorted.pixels[i] = v.pixels[order[i]];
      sorted.velocities_px_s[i] = v.velocities_px_s[order[i]];
    }
    out.push_back(std::move(sorted));
  }
  return out;
}

}  // namespace kt::calib
