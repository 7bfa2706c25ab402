// The anipose / Pose2Sim calibration TOML (see formats.md "Calibration TOML").
//
//   [cam_0]
//   name = "A"
//   size = [1920, 1080]                    # width, height (px); integers or integral floats
//   matrix = [[fx, skew, cx], [0, fy, cy], [0, 0, 1]]
//   distortions = [k1, k2, p1, p2, k3]     # 4, 5 or 8 values (OpenCV order); 4 + fisheye
//   fisheye = true                         # optional, default false
//   rotation = [rx, ry, rz]                # Rodrigues vector, world → camera (a 3×3 matrix
//                                          # [[..],[..],[..]] is accepted too, as caliscope's
//                                          # config.toml writes it)
//   translation = [tx, ty, tz]             # world → camera, in metadata.length_unit
//   [metadata]
//   length_unit = "m"                      # kinetrace's key: "m", "cm" or "mm"
//   error = 0.87                           # optional reprojection error, px
//   adjusted = false                       # optional (anipose)
//
// Every top-level table other than [metadata] whose key starts with "cam" or that has a
// `matrix` key is a camera; other tables (e.g. caliscope's [charuco]) are ignored. Cameras keep
// the order of their tables in the file. A camera without `name` is named after its table key.
// Translation units differ between tools (Pose2Sim writes metres, FreeMoCap millimetres), so
// the unit must be explicit: metadata.length_unit, or the caller's assume_unit.
#pragma once

#include "kinetrace/core/rig.h"
#include "kinetrace/core/units.h"

#include <optional>
#include <string>
#include <string_view>

namespace kt {

struct CalibrationMetadata {
  std::optional<double> error_px;  // metadata.error: reprojection error, pixels
  std::optional<bool> adjusted;    // metadata.adjusted (anipose's bundle-adjustment flag)
};

// Parses calibration TOML `text`; `file_name` is used in error messages only. The translation
// unit is metadata.length_unit when present, else `assume_unit`; when the file states a unit
// and `assume_unit` is given and differs, that is an error (conflicting units). Throws
// kt::Error (kBadInput) naming the file — with the line when toml++ or the node gives one — on
// malformed TOML, a missing unit ("translation unit unknown: add metadata.length_unit or pass
// --units"), missing or wrongly shaped keys, a number (matrix, distortion, rotation,
// translation, size, metadata.error) that is NaN or infinite, invalid cameras, duplicate names,
// or no camera. The returned rig's source_unit() is the unit used. `metadata`, when given, receives
// the [metadata] values.
Rig ParseCalibrationToml(std::string_view text, const std::string& file_name,
                         std::optional<LengthUnit> assume_unit = std::nullopt,
                         CalibrationMetadata* metadata = nullptr);

// Reads and parses the file at `path` (kt::Error kIo when it cannot be read).
Rig ReadCalibrationToml(const std::string& path,
                        std::optional<LengthUnit> assume_unit = std::nullopt,
                        CalibrationMetadata* metadata = nullptr);

// The TOML text of `rig`: tables [cam_0] … [cam_N−1] in rig order, translation converted to
// `unit`, rotation as a Rodrigues vector, every number printed in its shortest form that reads
// back exactly (std::to_chars; at most max_digits10 = 17 significant digits), then [metadata]
// with length_unit = ToString(unit) and the given metadata values (a non-finite error_px is left
// out). Throws kt::Error (kUsage)
// when a camera's image size is unknown (0×0).
std::string SerializeCalibrationToml(const Rig& rig, LengthUnit unit = LengthUnit::kMetre,
                                     const CalibrationMetadata* metadata = nullptr);

// Writes SerializeCalibrationToml(...) atomically to `path` (kt::Error kIo on failure).
void WriteCalibrationToml(const std::string& path, const Rig& rig,
                          LengthUnit unit = LengthUnit::kMetre,
                          const CalibrationMetadata* metadata = nullptr);

}  // namespace kt
