#include "kinetrace/core/axes.h"

namespace kt {

Eigen::Matrix3d ZUpToYUpRotation() {
  Eigen::Matrix3d R;
  R << 1, 0, 0,  //
      0, 0, 1,   //
      0, -1, 0;
  return R;
}

Eigen::Matrix3d YUpToZUpRotation() { return ZUpToYUpRotation().transpose(); }

Eigen::Matrix3d UpAxisRotation(UpAxis from, UpAxis to) {
  if (from == to) return Eigen::Matrix3d::Identity();
  return from == UpAxis::kZ ? ZUpToYUpRotation() : YUpToZUpRotation();
}

void RotatePositions(const Eigen::Matrix3d& R, MarkerTrajectories* data) {
  for (std::size_t t = 0; t < data->num_frames(); ++t) {
    for (std::size_t m = 0; m < data->num_markers(); ++m) {
      if (data->valid(t, m)) data->SetPosition(t, m, R * data->position(t, m));
    }
  }
}

void ConvertZUpToYUp(MarkerTrajectories* data) { RotatePositions(ZUpToYUpRotation(), data); }
void ConvertYUpToZUp(MarkerTrajectories* data) { RotatePositions(YUpToZUpRotation(), data); }

}  // namespace kt
