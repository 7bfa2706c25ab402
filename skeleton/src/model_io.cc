#include "kinetrace/skeleton/model_io.h"

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/skeleton/model_toml.h"
#include "kinetrace/skeleton/osim_import.h"

namespace kt::skeleton {

Model ReadModelFile(const std::string& path, std::vector<std::string>* ignored) {
  const std::string ext = FileExtension(path);
  if (ignored != nullptr) ignored->clear();
  if (ext == "osim") {
    OsimModel m = ReadOsimModel(path);
    if (ignored != nullptr) *ignored = m.report.ignored;
    return std::move(m.model);
  }
  if (ext == "toml") return ReadModelToml(path);
  throw Error::Usage("model '" + path + "': unknown model type (.osim or .toml)");
}

}  // namespace kt::skeleton
