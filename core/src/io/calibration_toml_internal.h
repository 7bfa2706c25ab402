// Internal helpers shared by the calibration TOML readers (anipose / Pose2Sim and caliscope).
// Not installed: toml++ is a private dependency of kinetrace::core.
#pragma once

#include "kinetrace/core/camera.h"
#include "kinetrace/core/error.h"

#include <toml++/toml.h>

#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace kt::internal {

// Parses `text` as TOML; throws kt::Error (kBadInput) naming `file` and the line and column
// toml++ reports.
toml::table ParseTomlText(std::string_view text, const std::string& file);

// An error naming `file` and the line of `node` (when it has one).
Error TomlNodeError(const std::string& file, const toml::node* node, const std::string& message);

// The sub-tables of `table` in the order they appear in the file (by source position), with
// their keys.
std::vector<std::pair<std::string, const toml::table*>> TablesInFileOrder(const toml::table& table);

// Reads one camera from a TOML table with keys size, matrix, distortions, rotation (Rodrigues
// vector or 3×3 matrix), translation (multiplied by `metres_per_unit`) and the optional
// fisheye flag. `where` describes the table in messages ("[cam_0]").
Camera CameraFromToml(const toml::table& table, std::string name, const std::string& where,
                      const std::string& file, double metres_per_unit);

}  // namespace kt::internal
