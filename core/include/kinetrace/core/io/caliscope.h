// caliscope's camera files (read only).
//
// camera_array.toml:
//   [cameras.0]
//   cam_id = 0
//   size = [1280, 720]
//   matrix = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]
//   distortions = [k1, k2, p1, p2, k3]
//   rotation = [[r00, r01, r02], [r10, r11, r12], [r20, r21, r22]]   # world → camera
//   translation = [tx, ty, tz]                                         # metres
//   (error, exposure, grid_count, ignore, ... are ignored)
// config.toml holds the same cameras as top-level tables [cam_N]; both layouts are read.
// Cameras are named "cam_<cam_id>" (or "cam_<N>" after the table key when cam_id is absent)
// and ordered by table order in the file. Translations are metres (caliscope's unit); cameras
// with `ignore = true` are skipped. Uncalibrated cameras (no matrix) are skipped too.
#pragma once

#include "kinetrace/core/rig.h"

#include <string>
#include <string_view>

namespace kt {

// Parses caliscope TOML `text` (camera_array.toml or config.toml layout); `file_name` is for
// error messages. Throws kt::Error (kBadInput) naming the file (and line) on malformed TOML,
// wrongly shaped keys, a number that is NaN or infinite, invalid cameras, or when no camera is
// found.
Rig ParseCaliscopeCameras(std::string_view text, const std::string& file_name);

// Reads and parses the file at `path` (kt::Error kIo when it cannot be read).
Rig ReadCaliscopeCameras(const std::string& path);

}  // namespace kt
