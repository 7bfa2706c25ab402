#include "calib_internal.h"

#include "kinetrace/core/error.h"
#include "kinetrace/core/rotation.h"

#include <ceres/autodiff_cost_function.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <unordered_set>

namespace kt::calib::internal {

namespace {

template <int kCount>
ceres::CostFunction* NewSizedCost(const Eigen::Vector2d& observed,
                                  const Eigen::Vector3d& board_point, DistortionModel model,
                                  double aspect) {
  return new ceres::AutoDiffCostFunction<BoardCornerCost, 2, 4, 3, 6, 4, kCount>(
      new BoardCornerCost(observed, board_point, model, kCount, aspect));
}

}  // namespace

ceres::CostFunction* NewBoardCornerCost(const Eigen::Vector2d& observed,
                                        const Eigen::Vector3d& board_point, DistortionModel model,
                                        int count, double aspect) {
  switch (count) {
    case 4:
      return NewSizedCost<4>(observed, board_point, model, aspect);
    case 5:
      return NewSizedCost<5>(observed, board_point, model, aspect);
    case 8:
      return NewSizedCost<8>(observed, board_point, model, aspect);
    default:
      throw Error::Internal("board corner cost: unsupported distortion count " +
                            std::to_string(count));
  }
}

Pose PoseFromArray(const double* p) {
  Pose pose;
  pose.R = RotationFromRodrigues(Eigen::Vector3d(p[0], p[1], p[2]));
  pose.t = Eigen::Vector3d(p[3], p[4], p[5]);
  return pose;
}

void PoseToArray(const Pose& pose, double* p) {
  const Eigen::Vector3d r = RodriguesFromRotation(pose.R);
  for (int k = 0; k < 3; ++k) {
    p[k] = r[k];
    p[3 + k] = pose.t[k];
  }
}

double RotationAngleBetween(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const double c = std::clamp(((a * b.transpose()).trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c);
}

std::unordered_map<int, Eigen::Vector3d> CornerMap(const Board& board) {
  std::unordered_map<int, Eigen::Vector3d> map;
  for (const Board::Corner& c : board.Corners()) map.emplace(c.id, c.position);
  return map;
}

void ValidateView(const ViewObservation& view, const std::unordered_map<int, Eigen::Vector3d>& map,
                  int width, int height, const std::string& camera_name) {
  const std::string where = "camera " + camera_name + ", frame " + std::to_string(view.frame);
  if (view.corner_ids.size() != view.pixels.size()) {
    throw Error::BadInput({}, where + ": " + std::to_string(view.corner_ids.size()) +
                                  " corner ids but " + std::to_string(view.pixels.size()) +
                                  " pixels");
  }
  if ((view.image_width != 0 || view.image_height != 0) &&
      (view.image_width != width || view.image_height != height)) {
    throw Error::BadInput({}, where + ": observations are from a " +
                                  std::to_string(view.image_width) + "×" +
                                  std::to_string(view.image_height) + " image but the camera is " +
                                  std::to_string(width) + "×" + std::to_string(height));
  }
  std::unordered_set<int> seen;
  seen.reserve(view.corner_ids.size());
  for (std::size_t i = 0; i < view.corner_ids.size(); ++i) {
    const int id = view.corner_ids[i];
    if (map.find(id) == map.end()) {
      throw Error::BadInput({},
                            where + ": corner id " + std::to_string(id) + " is not on the board");
    }
    if (!seen.insert(id).second) {
      throw Error::BadInput({}, where + ": corner id " + std::to_string(id) + " appears twice");
    }
    const Eigen::Vector2d& p = view.pixels[i];
    if (!std::isfinite(p.x()) || !std::isfinite(p.y()) || p.x() < -0.5 || p.y() < -0.5 ||
        p.x() > width - 0.5 || p.y() > height - 0.5) {
      throw Error::BadInput({}, where + ": corner " + std::to_string(id) + " at (" +
                                    Fixed(p.x(), 2) + ", " + Fixed(p.y(), 2) +
                                    ") lies outside the " + std::to_string(width) + "×" +
                                    std::to_string(height) + " image (mismatched image size?)");
    }
  }
}

double Rms(double sum_squared, int count) {
  return count > 0 ? std::sqrt(sum_squared / count) : 0.0;
}

std::string Fixed(double value, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, value);
  return buf;
}

}  // namespace kt::calib::internal
