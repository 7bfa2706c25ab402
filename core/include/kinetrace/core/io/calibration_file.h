// Calibration files of every format kinetrace reads (README "Supported formats"), told apart by
// their extension and content, for the callers that take any of them (`calibrate
// --fix-intrinsics`).
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "kinetrace/core/rig.h"

namespace kt {

enum class CalibrationFormat {
  kCalibrationToml,  // anipose / Pose2Sim / kinetrace (calibration_toml.h)
  kCaliscope,        // caliscope camera_array.toml or config.toml (caliscope.h)
  kOpenCvYaml,       // one cv::FileStorage camera (opencv_yaml.h)
};
std::string_view ToString(CalibrationFormat format);  // "calibration TOML", "caliscope", ...

// The format of the calibration file `path` holding `text`: .yml/.yaml → OpenCV YAML; .toml with
// a [cameras.N] table (caliscope's camera_array.toml) or a [charuco] table (caliscope's
// config.toml) → caliscope; any other .toml → calibration TOML. Throws kt::Error (kUsage naming
// the file) for another extension.
CalibrationFormat DetectCalibrationFormat(const std::string& path, std::string_view text);

// The cameras of one or more calibration files of any of these formats, for their intrinsics
// (matrix, distortion, image size): an OpenCV YAML file holds one camera. The poses come along
// but their translation unit does not matter here, so a file that states none is read as metres.
// Throws kt::Error as the format's reader does (kIo when a file cannot be read, kBadInput naming
// it), kBadInput for a camera name given by two files, kUsage for an empty list.
Rig ReadCameraIntrinsics(const std::vector<std::string>& paths);

}  // namespace kt
