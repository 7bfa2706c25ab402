// Whole-pattern refinement of AprilGrid board tags (private to kinetrace::calib).
#pragma once

#include <opencv2/core.hpp>

#include <Eigen/Core>
#include <array>

#include "kinetrace/calib/board.h"
#include "kinetrace/vision/tag_template_refine.h"

namespace kt::calib::internal {

// Refines the corners of tag `tag_id` of `board` (an AprilGrid) in `gray` (8-bit grey) by
// fitting the tag's known pattern with its board surroundings — the black square, the data bits,
// the white ring and the gap squares at the ring's corners (vision::TagTemplateRefiner with
// grid_gap_squares) — through one homography. `corners` (OpenCV convention, vision::TagDetection
// order) are the start, good to about a pixel, and are overwritten only when the fit is accepted
// (kFitted). kKept, corners unchanged: the fit could not run (family not modelled, gap narrower
// than one cell, tag under 8 px, pattern with its ring not wholly inside the image). kRejected:
// the fit ran and failed (no convergence, a corner moved > 3 px, RMS residual > 12 % of the
// contrast overall, or one poorly fitted pattern quadrant): the tag is not a reliable observation.
vision::TemplateFitOutcome FitGridTag(const cv::Mat& gray, const Board& board, int tag_id,
                                      std::array<Eigen::Vector2d, 4>* corners);

}  // namespace kt::calib::internal
