// kinetrace — the one way the libraries and the command line write and read JSON reports.
//
// Internal: this header exposes nlohmann::json, so it is not installed and no public header
// includes it (link the CMake target kt_json PRIVATE). One NaN policy for every report: a
// number that is not finite (NaN, ±inf: "not measured", "undefined") is written as null, and
// null reads back as NaN. Text is UTF-8; invalid bytes in strings are replaced by U+FFFD
// instead of failing the write.
#pragma once

#include <nlohmann/json.hpp>

#include <cmath>
#include <limits>
#include <string>

namespace kt::json {

using Json = nlohmann::json;

// v, or null when v is not finite.
inline Json Number(double v) { return std::isfinite(v) ? Json(v) : Json(nullptr); }

// A JSON array of Number(x) for every element of a container of doubles (std::vector,
// std::array, Eigen vectors: anything with size() and operator[]).
template <typename Vector>
Json NumberArray(const Vector& values) {
  Json a = Json::array();
  for (decltype(values.size()) i = 0; i < values.size(); ++i) {
    a.push_back(Number(static_cast<double>(values[i])));
  }
  return a;
}

// The report text: 2-space indentation, keys in nlohmann's (sorted) order, a final newline.
inline std::string ToText(const Json& j) {
  return j.dump(2, ' ', false, Json::error_handler_t::replace) + "\n";
}

// The same on one line without whitespace and without the final newline (for embedding).
inline std::string ToCompactText(const Json& j) {
  return j.dump(-1, ' ', false, Json::error_handler_t::replace);
}

// j[key] as a double: NaN when the key is missing or null. Throws nlohmann's type_error when
// it holds something else (callers that read user files catch it and name the file).
inline double ReadNumber(const Json& j, const char* key) {
  const auto it = j.find(key);
  if (it == j.end() || it->is_null()) return std::numeric_limits<double>::quiet_NaN();
  return it->get<double>();
}

}  // namespace kt::json
