#include "kinetrace/core/io/calibration_file.h"

#include <optional>
#include <regex>

#include "calibration_toml_internal.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/io/caliscope.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/opencv_yaml.h"

namespace kt {

std::string_view ToString(CalibrationFormat format) {
  switch (format) {
    case CalibrationFormat::kCalibrationToml:
      return "calibration TOML";
    case CalibrationFormat::kCaliscope:
      return "caliscope";
    case CalibrationFormat::kOpenCvYaml:
      return "OpenCV YAML";
  }
  return "calibration TOML";
}

namespace {

// Whether the file's text holds a line starting (after blanks) with `pattern`.
bool HasLine(std::string_view text, const std::regex& pattern) {
  return std::regex_search(text.begin(), text.end(), pattern);
}

// The cameras of one file; a translation without a stated unit is read as metres.
Rig ReadOne(const std::string& path) {
  const std::string text = ReadFileToString(path);
  switch (DetectCalibrationFormat(path, text)) {
    case CalibrationFormat::kCaliscope:
      return ParseCaliscopeCameras(text, path);
    case CalibrationFormat::kOpenCvYaml: {
      static const std::regex unit(R"((^|\n)[ \t]*length_unit[ \t]*:)");
      const std::optional<LengthUnit> assume =
          HasLine(text, unit) ? std::nullopt : std::optional(LengthUnit::kMetre);
      Rig rig;
      rig.Add(ParseOpenCvYamlCamera(text, path, assume));
      return rig;
    }
    case CalibrationFormat::kCalibrationToml:
      break;
  }
  const toml::table doc = internal::ParseTomlText(text, path);
  const bool stated = doc.at_path("metadata.length_unit").is_value();
  return ParseCalibrationToml(text, path,
                              stated ? std::nullopt : std::optional(LengthUnit::kMetre));
}

}  // namespace

CalibrationFormat DetectCalibrationFormat(const std::string& path, std::string_view text) {
  const std::string ext = FileExtension(path);
  if (ext == "yml" || ext == "yaml") return CalibrationFormat::kOpenCvYaml;
  if (ext != "toml") {
    throw Error(Error::Kind::kUsage,
                "unknown calibration file type '." + ext +
                    "' (expected .toml: calibration TOML or caliscope; .yml/.yaml: OpenCV YAML)",
                path);
  }
  static const std::regex caliscope(R"((^|\n)[ \t]*\[[ \t]*(cameras\.|charuco[ \t]*\]))");
  return HasLine(text, caliscope) ? CalibrationFormat::kCaliscope
                                  : CalibrationFormat::kCalibrationToml;
}

Rig ReadCameraIntrinsics(const std::vector<std::string>& paths) {
  if (paths.empty()) throw Error::Usage("no calibration file given");
  Rig rig;
  std::vector<std::string> source;  // the file of each camera
  for (const std::string& path : paths) {
    const Rig one = ReadOne(path);
    for (const Camera& camera : one.cameras()) {
      if (const auto i = rig.IndexOf(camera.name())) {
        throw Error::BadInput(path,
                              "camera '" + camera.name() + "' is in '" + source[*i] + "' too");
      }
      rig.Add(camera);
      source.push_back(path);
    }
  }
  return rig;
}

}  // namespace kt
