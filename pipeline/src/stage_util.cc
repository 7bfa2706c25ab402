#include "stage_util.h"

#include <filesystem>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"

namespace kt::pipeline {

void RequireArtefact(const ArtefactLayout& layout, Artefact artefact, const char* producer) {
  if (!std::filesystem::exists(layout.Path(artefact))) {
    throw Error::BadInput(layout.Path(artefact),
                          std::string("missing: run the '") + producer +
                              "' stage first (or start earlier with --from)");
  }
}

nlohmann::json ReadJsonFile(const std::string& path) {
  try {
    return nlohmann::json::parse(ReadFileToString(path));
  } catch (const nlohmann::json::exception& e) {
    throw Error::BadInput(path, std::string("not valid JSON: ") + e.what());
  }
}

void WriteJsonFile(const std::string& path, const nlohmann::json& j) {
  WriteFileAtomically(path, kt::json::ToText(j));
}

}  // namespace kt::pipeline
