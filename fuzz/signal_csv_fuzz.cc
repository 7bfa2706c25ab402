// libFuzzer target for the signal CSV table reader (`kinetrace smooth` input). Malformed input
// must end in kt::Error; anything else is a bug. Tables that parse hold no infinite value (an
// infinite or overflowing cell is an error, empty or NaN a missing value) and non-empty, unique
// labels; written back (15 digits) and re-read they keep their labels, shape and missing cells,
// and every value to 1e-14 relative.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <set>
#include <string>
#include <string_view>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/csv_table.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  kt::Table parsed;
  try {
    parsed = kt::ParseCsvTable(text, "fuzz.csv");
  } catch (const kt::Error&) {
    return 0;
  }
  if (static_cast<std::size_t>(parsed.values.cols()) != parsed.column_labels.size()) std::abort();
  std::set<std::string> labels;
  for (const std::string& label : parsed.column_labels) {
    if (label.empty() || !labels.insert(label).second) std::abort();
  }
  for (Eigen::Index i = 0; i < parsed.values.size(); ++i) {
    if (std::isinf(parsed.values.data()[i])) std::abort();
  }
  // Labels with line breaks cannot be re-read as one header line; the writer quotes the rest.
  for (const std::string& label : parsed.column_labels) {
    if (label.find_first_of("\r\n") != std::string::npos) return 0;
  }
  kt::Table again;
  try {
    again = kt::ParseCsvTable(kt::SerializeCsvTable(parsed), "fuzz-rewritten.csv");
  } catch (const kt::Error&) {
    std::abort();
  }
  if (again.column_labels != parsed.column_labels || again.values.rows() != parsed.values.rows() ||
      again.values.cols() != parsed.values.cols()) {
    std::abort();
  }
  for (Eigen::Index i = 0; i < parsed.values.size(); ++i) {
    const double a = parsed.values.data()[i];
    const double b = again.values.data()[i];
    if (std::isnan(a) != std::isnan(b)) std::abort();
    if (!std::isnan(a) && !(std::fabs(a - b) <= 1e-14 * std::fabs(a) + 1e-300)) std::abort();
  }
  return 0;
}
