// Internal: the length unit of a calibration file's translations, which kinetrace never guesses.
#pragma once

#include <optional>
#include <string>

#include "kinetrace/core/error.h"
#include "kinetrace/core/units.h"

namespace kt::io_detail {

// The unit the file states, else the caller's assumption. Throws kt::Error (kBadInput, naming
// the file) when they conflict or when neither is known; `unit_key` names the file's key for
// the message ("metadata.length_unit").
inline LengthUnit ResolveTranslationUnit(const std::string& file_name,
                                         std::optional<LengthUnit> file_unit,
                                         std::optional<LengthUnit> assume_unit,
                                         const std::string& unit_key) {
  if (file_unit && assume_unit && *file_unit != *assume_unit) {
    throw Error::BadInput(file_name, "conflicting translation units: the file says " +
                                         std::string(ToString(*file_unit)) +
                                         ", the caller assumes " +
                                         std::string(ToString(*assume_unit)));
  }
  if (file_unit) return *file_unit;
  if (assume_unit) return *assume_unit;
  throw Error::BadInput(file_name,
                        "translation unit unknown: add " + unit_key + " (\"m\", \"cm\" or \"mm\")");
}

}  // namespace kt::io_detail
