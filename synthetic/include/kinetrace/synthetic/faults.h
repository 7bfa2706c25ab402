// Faults injected into synthetic scenes (for validating the decision stage), parsed from
// `--fault` specifications and recorded in the ground truth (truth/faults.json).
//
// A specification is a comma-separated list of key=value pairs; a value may itself be a
// comma-separated vector (`bias_px=1.5,0`). Keys:
//   camera=N             the camera the fault applies to (required for camera faults)
//   rotate_deg=A         claimed calibration: camera rotated by A degrees about its own
//                        axis (axis=x|y|z, default y = pan); the footage uses the true pose
//   translate_mm=X,Y,Z   claimed calibration: camera centre moved by (X, Y, Z) mm (world frame)
//   focal_pct=P          claimed calibration: fx and fy scaled by (1 + P/100)
//   principal_px=DX,DY   claimed calibration: principal point moved by (DX, DY) px
//   omit_distortion=1    claimed calibration: distortion coefficients set to zero
//   bias_px=DX,DY        the camera's images are shifted by (DX, DY) px against the claimed
//                        (and the lab's) calibration: every detection in it is biased
//   time_offset_ms=T     the camera exposes at t + T (claimed: synchronous)
//   start_offset_s=S     the camera's trial video starts S s (±10) after camera 0's and stops
//                        with it (one recording per take; S < 0: it started earlier): its
//                        frame k is exposed at S + k / (its actual rate); claimed: synchronous
//   calibration_start_offset_s=S
//                        the camera's calibration video starts S s (±10) after camera 0's and
//                        stops with it (a recording of its own, at the same clock rate as the
//                        trial's); claimed: synchronous
//   fps_actual=F         the camera's clock runs at F Hz (within ±5 % of its nominal rate)
//                        while its container says the nominal rate
//   drift_ppm=P          the camera's clock runs P ppm (±10000) fast: its actual rate is
//                        nominal × (1 + P·10⁻⁶); with fps_actual, both multiply
//   noise_px=S           extra random 2-D jitter (σ = S px, per tag and frame) in this camera
//   drop=P               each frame of this camera is dropped (repeats the previous frame)
//                        with probability P
//   occlude=T0,T1        the camera sees no tag during [T0, T1] s (segment=NAME: only the
//                        tags of that segment)
//   outliers=P           a fraction P of all tag observations (of one camera if camera= is
//                        given) is displaced by 4–12 px in a random direction
// Clean scenes have no faults.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "kinetrace/reconstruct/error_kind.h"

namespace kt::synthetic {

struct Fault {
  enum class Kind {
    kRotate,
    kTranslate,
    kFocal,
    kPrincipalPoint,
    kOmitDistortion,
    kBias,
    kTimeOffset,
    kStartOffset,
    kCalibrationStartOffset,
    kFpsActual,
    kDriftPpm,
    kPixelNoise,
    kDrop,
    kOcclusion,
    kOutliers,
  };
  Kind kind = Kind::kRotate;
  int camera = -1;                                  // −1: every camera (outliers only)
  std::string spec;                                 // the original specification text
  Eigen::Vector3d value = Eigen::Vector3d::Zero();  // the numbers (degrees, mm, px, ms, …)
  char axis = 'y';                                  // kRotate: camera axis x, y or z
  std::string segment;  // kOcclusion: only this segment's tags (empty: all)

  // True for faults that make the claimed calibration or timing wrong or bias a camera, i.e.
  // the systematic errors the decision stage must find (not noise, drops, outliers).
  bool IsSystematic() const;
  // The kind the decision stage should report for this fault: kCameraPose (rotate, translate),
  // kCameraBias (bias_px), kTimeOffset (time_offset_ms, start_offset_s, fps_actual,
  // drift_ppm), kDistortion (omit_distortion), kCameraNoise (noise_px),
  // kOutliers; nullopt for faults that are none of its kinds (claimed intrinsics off, drops,
  // occlusion, the calibration footage's start).
  std::optional<reconstruct::ErrorKind> ExpectedKind() const;
  // The category recorded in truth/faults.json: reconstruct::ToString(ExpectedKind()) where
  // there is one, else "intrinsics", "dropped_frames", "occlusion" or "calibration_timing".
  std::string Category() const;
};

// Parses one specification (see the file comment). Throws kt::Error (kUsage) naming the
// specification and the problem: unknown key, malformed number, missing camera, two fault
// kinds in one specification, a value outside its sensible range.
Fault ParseFault(const std::string& spec);

// The key=value text of a fault (ParseFault(FaultSpec(f)) == f).
std::string FaultSpec(const Fault& fault);

}  // namespace kt::synthetic
