// Writing TOML values: the pieces every kinetrace TOML writer (calibration, session, board, body
// model) shares.
#pragma once

#include <string>
#include <string_view>

namespace kt {

// A TOML float: the shortest text that reads back to exactly `value` (std::to_chars), with ".0"
// appended when it would otherwise read as an integer; inf, -inf and nan as TOML spells them.
std::string TomlFloat(double value);

// A TOML basic string in double quotes, with ", \ and control characters escaped.
std::string TomlString(std::string_view text);

}  // namespace kt
