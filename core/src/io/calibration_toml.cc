#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/io/toml_text.h"

#include "calibration_toml_internal.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/rotation.h"
#include "translation_unit.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace kt {
namespace internal {

toml::table ParseTomlText(std::string_view text, const std::string& file) {
  try {
    return toml::parse(text, file);
  } catch (const toml::parse_error& e) {
    const auto& begin = e.source().begin;
    std::string message = "malformed TOML: " + std::string(e.description());
    if (begin.line > 0) {
      message += " (column " + std::to_string(begin.column) + ")";
      throw Error::BadInputAtLine(file, static_cast<std::int64_t>(begin.line), message);
    }
    throw Error::BadInput(file, message);
  }
}

Error TomlNodeError(const std::string& file, const toml::node* node, const std::string& message) {
  if (node && node->source().begin.line > 0) {
    return Error::BadInputAtLine(file, static_cast<std::int64_t>(node->source().begin.line),
                                 message);
  }
  return Error::BadInput(file, message);
}

std::vector<std::pair<std::string, const toml::table*>> TablesInFileOrder(
    const toml::table& table) {
  struct Entry {
    toml::source_position position;
    std::string key;
    const toml::table* table;
  };
  std::vector<Entry> entries;
  for (const auto& [key, node] : table) {
    if (const toml::table* t = node.as_table()) {
      entries.push_back({key.source().begin, std::string(key.str()), t});
    }
  }
  std::stable_sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) {
    if (a.position.line != b.position.line) return a.position.line < b.position.line;
    return a.position.column < b.position.column;
  });
  std::vector<std::pair<std::string, const toml::table*>> out;
  out.reserve(entries.size());
  for (const Entry& e : entries) out.emplace_back(e.key, e.table);
  return out;
}

namespace {

double NumberOf(const toml::node& node, const std::string& file, const std::string& what) {
  double v;
  if (const auto* f = node.as_floating_point()) {
    v = f->get();
  } else if (const auto* i = node.as_integer()) {
    v = static_cast<double>(i->get());
  } else {
    throw TomlNodeError(file, &node, what + " must be a number");
  }
  if (!std::isfinite(v)) throw TomlNodeError(file, &node, what + " must be finite");
  return v;
}

// The numbers of the array `node`, which must have between min_size and max_size elements.
std::vector<double> NumberArray(const toml::node& node, std::size_t min_size, std::size_t max_size,
                                const std::string& file, const std::string& what) {
  const toml::array* a = node.as_array();
  if (!a) throw TomlNodeError(file, &node, what + " must be an array");
  if (a->size() < min_size || a->size() > max_size) {
    const std::string expected = min_size == max_size
                                     ? std::to_string(min_size)
                                     : std::to_string(min_size) + " to " + std::to_string(max_size);
    throw TomlNodeError(
        file, &node, what + " must have " + expected + " values, got " + std::to_string(a->size()));
  }
  std::vector<double> out;
  out.reserve(a->size());
  for (const toml::node& e : *a) out.push_back(NumberOf(e, file, what));
  return out;
}

Eigen::Matrix3d Matrix3(const toml::node& node, const std::string& file, const std::string& what) {
  const toml::array* rows = node.as_array();
  if (!rows || rows->size() != 3) {
    throw TomlNodeError(file, &node, what + " must be a 3×3 matrix (an array of 3 rows)");
  }
  Eigen::Matrix3d m;
  for (int i = 0; i < 3; ++i) {
    const toml::node& row = *rows->get(static_cast<std::size_t>(i));
    if (!row.is_array()) {
      throw TomlNodeError(file, &row, what + " must be a 3×3 matrix (an array of 3 rows)");
    }
    const std::vector<double> v = NumberArray(row, 3, 3, file, what + " row");
    for (int j = 0; j < 3; ++j) m(i, j) = v[static_cast<std::size_t>(j)];
  }
  return m;
}

const toml::node& Required(const toml::table& table, std::string_view key, const std::string& where,
                           const std::string& file) {
  const toml::node* node = table.get(key);
  if (!node) throw TomlNodeError(file, &table, where + " has no '" + std::string(key) + "'");
  return *node;
}

int PixelCount(const toml::node& node, const std::string& file, const std::string& what) {
  const double v = NumberOf(node, file, what);
  if (v != std::floor(v) || v < 1.0 || v > 1e6) {
    throw TomlNodeError(file, &node, what + " must be a whole number of pixels in [1, 1e6]");
  }
  return static_cast<int>(v);
}

}  // namespace

Camera CameraFromToml(const toml::table& table, std::string name, const std::string& where,
                      const std::string& file, double metres_per_unit) {
  const toml::node& size_node = Required(table, "size", where, file);
  const toml::array* size = size_node.as_array();
  if (!size || size->size() != 2) {
    throw TomlNodeError(file, &size_node, where + " size must be [width, height]");
  }
  const int width = PixelCount(*size->get(0), file, where + " width");
  const int height = PixelCount(*size->get(1), file, where + " height");

  const Eigen::Matrix3d K =
      Matrix3(Required(table, "matrix", where, file), file, where + " matrix");

  bool fisheye = false;
  if (const toml::node* f = table.get("fisheye")) {
    const auto* b = f->as_boolean();
    if (!b) throw TomlNodeError(file, f, where + " fisheye must be true or false");
    fisheye = b->get();
  }
  const toml::node& dist_node = Required(table, "distortions", where, file);
  std::vector<double> dist = NumberArray(dist_node, 4, 8, file, where + " distortions");
  const DistortionModel model =
      fisheye ? DistortionModel::kFisheye : DistortionModel::kRadialTangential;
  if (!IsValidDistortionCount(model, dist.size())) {
    throw TomlNodeError(file, &dist_node,
                        where + " distortions: the " + ToString(model) + " model takes " +
                            (fisheye ? "4" : "4, 5 or 8") + " values, got " +
                            std::to_string(dist.size()));
  }

  const toml::node& rot_node = Required(table, "rotation", where, file);
  Eigen::Matrix3d R;
  const toml::array* rot = rot_node.as_array();
  if (rot && rot->size() == 3 && rot->get(0)->is_array()) {
    R = Matrix3(rot_node, file, where + " rotation");
    if (!IsRotationMatrix(R, 1e-6)) {
      throw TomlNodeError(file, &rot_node,
                          where + " rotation is not a rotation matrix (orthonormal, det +1)");
    }
  } else {
    const std::vector<double> r =
        NumberArray(rot_node, 3, 3, file, where + " rotation (Rodrigues vector)");
    R = RotationFromRodrigues(Eigen::Vector3d(r[0], r[1], r[2]));
  }
  const toml::node& t_node = Required(table, "translation", where, file);
  const std::vector<double> t = NumberArray(t_node, 3, 3, file, where + " translation");
  const Eigen::Vector3d translation = Eigen::Vector3d(t[0], t[1], t[2]) * metres_per_unit;
  if (!translation.allFinite()) {
    throw TomlNodeError(file, &t_node, where + " translation overflows in metres");
  }

  double line_delay_s = 0.0;
  const toml::node* delay_node = table.get("line_delay_us");
  if (delay_node) {
    line_delay_s = 1e-6 * NumberOf(*delay_node, file, where + " line_delay_us");
    if (!(line_delay_s >= 0.0 && line_delay_s <= 1e-3)) {
      throw TomlNodeError(file, delay_node,
                          where + " line_delay_us (rolling shutter, µs per row) must be 0–1000");
    }
  }
  try {
    Camera camera;
    camera.set_name(std::move(name));
    camera.set_image_size(width, height);
    camera.set_K(K);
    camera.set_distortion(model, std::move(dist));
    camera.set_pose(R, translation);
    camera.set_line_delay(line_delay_s);
    return camera;
  } catch (const Error& e) {
    throw TomlNodeError(file, &table, where + ": " + e.message());
  }
}

}  // namespace internal

namespace {

bool IsCameraTable(const std::string& key, const toml::table& table) {
  if (key == "metadata") return false;
  return key.rfind("cam", 0) == 0 || table.contains("matrix");
}

}  // namespace

Rig ParseCalibrationToml(std::string_view text, const std::string& file_name,
                         std::optional<LengthUnit> assume_unit, CalibrationMetadata* metadata) {
  const toml::table doc = internal::ParseTomlText(text, file_name);

  std::optional<LengthUnit> file_unit;
  CalibrationMetadata meta;
  if (const toml::node* m = doc.get("metadata")) {
    const toml::table* mt = m->as_table();
    if (!mt) throw internal::TomlNodeError(file_name, m, "metadata must be a table");
    if (const toml::node* u = mt->get("length_unit")) {
      const auto* s = u->as_string();
      LengthUnit unit;
      if (!s || !ParseLengthUnit(s->get(), &unit)) {
        throw internal::TomlNodeError(file_name, u,
                                      "metadata.length_unit must be \"m\", \"cm\" or \"mm\"");
      }
      file_unit = unit;
    }
    if (const toml::node* e = mt->get("error")) {
      meta.error_px = internal::NumberOf(*e, file_name, "metadata.error");
    }
    if (const toml::node* a = mt->get("adjusted")) {
      const auto* b = a->as_boolean();
      if (!b) throw internal::TomlNodeError(file_name, a, "metadata.adjusted must be a boolean");
      meta.adjusted = b->get();
    }
  }
  const std::optional<LengthUnit> unit =
      io_detail::ResolveTranslationUnit(file_name, file_unit, assume_unit, "metadata.length_unit");

  Rig rig({}, *unit);
  for (const auto& [key, table] : internal::TablesInFileOrder(doc)) {
    if (!IsCameraTable(key, *table)) continue;
    const std::string where = "[" + key + "]";
    std::string name = key;
    if (const toml::node* n = table->get("name")) {
      const auto* s = n->as_string();
      if (!s || s->get().empty()) {
        throw internal::TomlNodeError(file_name, n, where + " name must be a non-empty string");
      }
      name = s->get();
    }
    Camera camera =
        internal::CameraFromToml(*table, std::move(name), where, file_name, MetresPer(*unit));
    try {
      rig.Add(std::move(camera));
    } catch (const Error& e) {
      throw internal::TomlNodeError(file_name, table, e.message());
    }
  }
  if (rig.empty()) throw Error::BadInput(file_name, "no camera table ([cam_0], ...) found");
  if (metadata) *metadata = meta;
  return rig;
}

Rig ReadCalibrationToml(const std::string& path, std::optional<LengthUnit> assume_unit,
                        CalibrationMetadata* metadata) {
  return ParseCalibrationToml(ReadFileToString(path), path, assume_unit, metadata);
}

std::string SerializeCalibrationToml(const Rig& rig, LengthUnit unit,
                                     const CalibrationMetadata* metadata) {
  const double scale = UnitsPerMetre(unit);
  std::string out;
  for (std::size_t i = 0; i < rig.size(); ++i) {
    const Camera& c = rig.camera(i);
    if (c.width() <= 0 || c.height() <= 0) {
      throw Error::Usage("camera '" + c.name() +
                         "' has no image size; the calibration TOML needs one");
    }
    out += "[cam_" + std::to_string(i) + "]\n";
    out += "name = " + TomlString(c.name()) + "\n";
    out += "size = [" + std::to_string(c.width()) + ", " + std::to_string(c.height()) + "]\n";
    out += "matrix = [[" + TomlFloat(c.fx()) + ", " + TomlFloat(c.skew()) + ", " +
           TomlFloat(c.cx()) + "], [0.0, " + TomlFloat(c.fy()) + ", " + TomlFloat(c.cy()) +
           "], [0.0, 0.0, 1.0]]\n";
    out += "distortions = [";
    for (std::size_t k = 0; k < c.distortion().size(); ++k) {
      if (k) out += ", ";
      out += TomlFloat(c.distortion()[k]);
    }
    out += "]\n";
    const Eigen::Vector3d r = RodriguesFromRotation(c.rotation());
    out += "rotation = [" + TomlFloat(r.x()) + ", " + TomlFloat(r.y()) + ", " + TomlFloat(r.z()) +
           "]\n";
    const Eigen::Vector3d t = c.translation() * scale;
    out += "translation = [" + TomlFloat(t.x()) + ", " + TomlFloat(t.y()) + ", " +
           TomlFloat(t.z()) + "]\n";
    out += std::string("fisheye = ") + (c.model() == DistortionModel::kFisheye ? "true" : "false") +
           "\n";
    if (c.line_delay_s() > 0.0)
      out += "line_delay_us = " + TomlFloat(1e6 * c.line_delay_s()) + "\n";
    out += "\n";
  }
  out += "[metadata]\n";
  out += "length_unit = \"" + std::string(ToString(unit)) + "\"\n";
  if (metadata && metadata->adjusted) {
    out += std::string("adjusted = ") + (*metadata->adjusted ? "true" : "false") + "\n";
  }
  if (metadata && metadata->error_px && std::isfinite(*metadata->error_px))
    out += "error = " + TomlFloat(*metadata->error_px) + "\n";
  return out;
}

void WriteCalibrationToml(const std::string& path, const Rig& rig, LengthUnit unit,
                          const CalibrationMetadata* metadata) {
  WriteFileAtomically(path, SerializeCalibrationToml(rig, unit, metadata));
}

}  // namespace kt
