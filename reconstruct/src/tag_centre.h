// The image of a tag's centre from its detection (shared by the reconstruction and the sync).
#pragma once

#include <Eigen/Core>

#include "kinetrace/core/camera.h"
#include "kinetrace/vision/apriltag_detector.h"

namespace kt::reconstruct::internal {

// The image of the tag centre (px, OpenCV convention): the crossing of the corners' diagonals in
// undistorted coordinates of `cam`, distorted back and moved by the detection's centre_offset_px
// (a bent tag's centre lies off its corners' diagonals). false when a corner cannot be
// undistorted or the diagonals are parallel.
bool TagCentre(const Camera& cam, const vision::TagDetection& d, Eigen::Vector2d* centre);

}  // namespace kt::reconstruct::internal
