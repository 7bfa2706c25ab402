// kinetrace's native body-model format (TOML), written by hand or by kinetrace, documented in
// the README ("Body model TOML"). Lengths in the file are in the unit of `length_unit`
// (default "m"), angles in degrees; inside, metres and radians.
#pragma once

#include <string>
#include <string_view>

#include "kinetrace/skeleton/model.h"

namespace kt::skeleton {

// Parses model TOML text; `source` names the file in errors (kBadInput with the line).
Model ParseModelToml(std::string_view text, const std::string& source);
Model ReadModelToml(const std::string& path);

// Serialises a model so that ParseModelToml(SerializeModelToml(m)) reproduces it (numbers
// written with round-trip precision).
std::string SerializeModelToml(const Model& model);
// Writes atomically (temporary file + rename).
void WriteModelToml(const Model& model, const std::string& path);

}  // namespace kt::skeleton
