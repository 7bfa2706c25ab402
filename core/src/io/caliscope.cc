#include "kinetrace/core/io/caliscope.h"

#include "calibration_toml_internal.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"

#include <utility>

namespace kt {
namespace {

// Reads the cameras of `tables` (key, table) into `rig`. `prefix` is the key prefix used in
// messages ("cameras." or "").
void AddCameras(const std::vector<std::pair<std::string, const toml::table*>>& tables,
                const std::string& prefix, const std::string& file, Rig* rig) {
  for (const auto& [key, table] : tables) {
    const std::string where = "[" + prefix + key + "]";
    if (const toml::node* ignore = table->get("ignore")) {
      const auto* b = ignore->as_boolean();
      if (!b) throw internal::TomlNodeError(file, ignore, where + " ignore must be a boolean");
      if (b->get()) continue;
    }
    if (!table->contains("matrix")) continue;  // not calibrated
    std::string id = key.rfind("cam_", 0) == 0 ? key.substr(4) : key;
    if (const toml::node* cam_id = table->get("cam_id")) {
      const auto* i = cam_id->as_integer();
      if (!i) throw internal::TomlNodeError(file, cam_id, where + " cam_id must be an integer");
      id = std::to_string(i->get());
    }
    Camera camera = internal::CameraFromToml(*table, "cam_" + id, where, file, 1.0);
    try {
      rig->Add(std::move(camera));
    } catch (const Error& e) {
      throw internal::TomlNodeError(file, table, e.message());
    }
  }
}

}  // namespace

Rig ParseCaliscopeCameras(std::string_view text, const std::string& file_name) {
  const toml::table doc = internal::ParseTomlText(text, file_name);
  Rig rig({}, LengthUnit::kMetre);
  if (const toml::node* cameras = doc.get("cameras")) {
    const toml::table* t = cameras->as_table();
    if (!t) throw internal::TomlNodeError(file_name, cameras, "'cameras' must be a table");
    AddCameras(internal::TablesInFileOrder(*t), "cameras.", file_name, &rig);
  } else {
    std::vector<std::pair<std::string, const toml::table*>> cams;
    for (const auto& entry : internal::TablesInFileOrder(doc)) {
      if (entry.first.rfind("cam_", 0) == 0) cams.push_back(entry);
    }
    AddCameras(cams, "", file_name, &rig);
  }
  if (rig.empty()) {
    throw Error::BadInput(file_name, "no calibrated camera ([cameras.N] or [cam_N]) found");
  }
  return rig;
}

Rig ReadCaliscopeCameras(const std::string& path) {
  return ParseCaliscopeCameras(ReadFileToString(path), path);
}

}  // namespace kt
