#include "kinetrace/reconstruct/error_kind.h"

#include <string>

#include "kinetrace/core/error.h"

namespace kt::reconstruct {
namespace {

constexpr ErrorKind kAllKinds[] = {
    ErrorKind::kNone,       ErrorKind::kCameraPose,  ErrorKind::kCameraBias,
    ErrorKind::kTimeOffset, ErrorKind::kDistortion,  ErrorKind::kOutliers,
    ErrorKind::kScale,      ErrorKind::kUnexplained, ErrorKind::kRollingShutter,
    ErrorKind::kSoftTissue, ErrorKind::kCameraNoise,
};

}  // namespace

const char* ToString(ErrorKind kind) {
  switch (kind) {
    case ErrorKind::kNone:
      return "";
    case ErrorKind::kCameraPose:
      return "camera_pose";
    case ErrorKind::kCameraBias:
      return "camera_bias";
    case ErrorKind::kTimeOffset:
      return "time_offset";
    case ErrorKind::kDistortion:
      return "distortion";
    case ErrorKind::kOutliers:
      return "outliers";
    case ErrorKind::kScale:
      return "scale";
    case ErrorKind::kUnexplained:
      return "unexplained";
    case ErrorKind::kRollingShutter:
      return "rolling_shutter";
    case ErrorKind::kSoftTissue:
      return "soft_tissue";
    case ErrorKind::kCameraNoise:
      return "camera_noise";
  }
  return "?";
}

ErrorKind ErrorKindFromString(std::string_view text) {
  std::string known;
  for (ErrorKind k : kAllKinds) {
    if (text == ToString(k)) return k;
    if (k != ErrorKind::kNone) known += std::string(known.empty() ? "" : ", ") + ToString(k);
  }
  throw Error::BadInput(
      "", "unknown error kind '" + std::string(text) + "' (" + known + ", or empty for none)");
}

}  // namespace kt::reconstruct
