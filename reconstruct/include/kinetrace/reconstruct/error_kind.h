// The kind of a systematic error the decision stage reports (diagnose.h): one value per cause,
// one spelling in reports (ToString / ErrorKindFromString).
#pragma once

#include <string_view>

namespace kt::reconstruct {

// What the diagnosis structs' `magnitude` holds for each kind (CameraDiagnosis, and
// WindowDiagnosis for camera_bias and outliers; landmarks and distances carry no magnitude):
enum class ErrorKind {
  kNone,            // "": no systematic error (random); magnitude 0
  kCameraPose,      // "camera_pose": the claimed camera orientation is off (a roll, or a pan/tilt
                    // that the image's second-order field demands); degrees
  kCameraBias,      // "camera_bias": the camera's image is shifted (a 2-D pixel offset, or a
                    // pan/tilt indistinguishable from one; in a time window: a transient shift);
                    // px of the equivalent image shift
  kTimeOffset,      // "time_offset": the camera exposes at a different time than the median
                    // camera; ms (positive: later)
  kDistortion,      // "distortion": the residual field varies over the image after the camera's
                    // corrections; px, the largest |mean residual| of a grid cell
  kOutliers,        // "outliers": more gross errors than the outlier tolerance; the fraction of
                    // the observations tested
  kScale,           // "scale": rigid distances biased or dependent on the position in the volume
                    // (the relative bias is Diagnosis::scale_bias)
  kUnexplained,     // "unexplained": a landmark's residuals are not white and no systematic camera
                    // explains them
  kRollingShutter,  // "rolling_shutter": the camera's rows are exposed one after another at a
                    // line delay its calibration does not model (no line_delay_us); µs per
                    // row, the estimated line delay
  kSoftTissue,      // "soft_tissue": distances between tags of one segment change with the motion
                    // while every tag keeps its size and the cameras agree — the skin moving the
                    // markers against the bone. Not a measurement error: reported, never
                    // systematic (never in Diagnosis::kinds); the relative change over ±1 sd
  kCameraNoise,     // "camera_noise": the camera's detections scatter more than the other
                    // cameras' at the same tag size and image speed (defocus, a shaking mount,
                    // heavy compression, a poorer camera); px, its noise σ per coordinate
};

// The report spelling: "" for kNone (the JSON writes it as null), else the quoted names above.
const char* ToString(ErrorKind kind);
// The inverse of ToString (including "" → kNone); throws kt::Error (kBadInput, no file) for any
// other text.
ErrorKind ErrorKindFromString(std::string_view text);

}  // namespace kt::reconstruct
