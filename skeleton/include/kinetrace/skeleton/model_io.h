// Reading a body model by file type: OpenSim .osim or kinetrace's model TOML.
#pragma once

#include <string>
#include <vector>

#include "kinetrace/skeleton/model.h"

namespace kt::skeleton {

// Reads `path` by extension (.osim → ReadOsimModel, .toml → ReadModelToml). `ignored`, when
// given, receives the importer's list of ignored OpenSim elements (empty for TOML). Throws
// kt::Error (kUsage) for another extension, else the reader's errors.
Model ReadModelFile(const std::string& path, std::vector<std::string>* ignored = nullptr);

}  // namespace kt::skeleton
