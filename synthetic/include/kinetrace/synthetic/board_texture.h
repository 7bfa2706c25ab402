// Calibration boards as renderable planar objects with exact (analytic) textures.
#pragma once

#include <Eigen/Core>

#include "kinetrace/calib/board.h"
#include "kinetrace/synthetic/planar_object.h"

namespace kt::synthetic {

// The printed board (calib::Board, board frame = plane frame: origin at the pattern's top-left,
// x right, y down, z into the board) placed by the board→world pose, black at `black_dn`, white
// at `white_dn`, with a white margin of `margin_m` around the pattern (AprilGrid: around its
// outer ring of gap squares). AprilGrid tags use libapriltag's code book (MakeTagPattern),
// ChArUco markers OpenCV's predefined dictionary bits. An inverted board swaps the two levels
// (the margin too: white on black card). Throws kt::Error for an invalid board.
PlanarObject MakeBoardObject(const calib::Board& board, const Eigen::Matrix3d& rotation,
                             const Eigen::Vector3d& translation, double margin_m = 0.02,
                             float black_dn = 30.0f, float white_dn = 230.0f);

}  // namespace kt::synthetic
