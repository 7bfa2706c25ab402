// One camera in OpenCV's cv::FileStorage YAML layout, read and written without OpenCV.
//
//   %YAML:1.0
//   ---
//   image_width: 640                      # optional (with image_height); 0×0 = unknown
//   image_height: 480
//   camera_matrix: !!opencv-matrix        # required, 3×3
//      rows: 3
//      cols: 3
//      dt: d
//      data: [ fx, 0., cx, 0., fy, cy, 0., 0., 1. ]
//   distortion_coefficients: !!opencv-matrix   # required, 1×n or n×1, n = 4, 5 or 8
//      rows: 1                                 # (n = 4 with fisheye_model: 1 is fisheye)
//      cols: 5
//      dt: d
//      data: [ k1, k2, p1, p2, k3 ]
//   fisheye_model: 1                      # optional, default 0
//   camera_name: "A"                      # optional; else the file's stem
//   rvec / tvec: !!opencv-matrix          # optional pose (world → camera), 3×1 or 1×3, or
//   R / T: !!opencv-matrix                #   3×3 rotation and 3×1 translation
//   length_unit: "m"                      # kinetrace's key: unit of tvec / T
//
// The parser accepts the YAML subset cv::FileStorage writes: the "%YAML:1.0" directive, an
// optional "---", block mappings by indentation, "- " block sequences, flow sequences and flow
// mappings (possibly spanning lines), plain / single- / double-quoted scalars, "!!opencv-matrix"
// and other "!!" tags, and "#" comments. Anything else (anchors, aliases, multi-line scalars,
// block scalars "|" / ">", tabs as indentation) is rejected with a kt::Error naming the line.
// Unknown keys are ignored.
#pragma once

#include "kinetrace/core/camera.h"
#include "kinetrace/core/units.h"

#include <optional>
#include <string>
#include <string_view>

namespace kt {

// Parses one camera from FileStorage YAML `text`; `file_name` names the file in errors and
// gives the default camera name (its stem). A translation (tvec or T) is converted from
// `length_unit` when the file has it, else from `assume_unit`; when neither is known and a
// translation is present, throws kt::Error ("translation unit unknown: add length_unit or pass
// --units"); when both are given and differ, throws too. Throws kt::Error (kBadInput) with the
// line on malformed YAML, missing or wrongly shaped matrices, a matrix value or size that is NaN
// (.nan, nan), infinite (.inf, inf) or overflows a double, or an invalid camera.
Camera ParseOpenCvYamlCamera(std::string_view text, const std::string& file_name,
                             std::optional<LengthUnit> assume_unit = std::nullopt);

// Reads and parses the file at `path` (kt::Error kIo when it cannot be read).
Camera ReadOpenCvYamlCamera(const std::string& path,
                            std::optional<LengthUnit> assume_unit = std::nullopt);

// The FileStorage YAML text of `camera`: image_width, image_height, camera_name,
// camera_matrix, distortion_coefficients (1×n), fisheye_model, R (3×3), T (3×1, in `unit`)
// and length_unit; numbers in their shortest exact form (std::to_chars, ≤ 17 digits).
std::string SerializeOpenCvYamlCamera(const Camera& camera, LengthUnit unit = LengthUnit::kMetre);

// Writes SerializeOpenCvYamlCamera(...) atomically to `path` (kt::Error kIo on failure).
void WriteOpenCvYamlCamera(const std::string& path, const Camera& camera,
                           LengthUnit unit = LengthUnit::kMetre);

}  // namespace kt
