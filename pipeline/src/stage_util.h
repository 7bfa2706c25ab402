// Helpers shared by the stage implementations (not installed).
#pragma once

#include <cmath>
#include <string>
#include "kinetrace/core/json.h"

#include "kinetrace/pipeline/artefacts.h"

namespace kt::pipeline {

// Throws kt::Error (kBadInput) naming the artefact's path and the stage that writes it when
// the artefact does not exist.
void RequireArtefact(const ArtefactLayout& layout, Artefact artefact, const char* producer);

// Parses a JSON file; throws kt::Error (kBadInput) naming the file when it is not JSON.
nlohmann::json ReadJsonFile(const std::string& path);

// Writes `j` (indented by 2, newline-terminated) atomically.
void WriteJsonFile(const std::string& path, const nlohmann::json& j);

}  // namespace kt::pipeline
