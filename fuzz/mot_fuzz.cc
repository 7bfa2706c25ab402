// libFuzzer target for the MOT/STO reader. Malformed input must end in kt::Error; anything else
// is a bug. Tables that parse are written back with 17 digits and re-read: the values must come
// back bit-exact.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/mot.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  kt::Table parsed;
  try {
    parsed = kt::ParseMot(text, "fuzz.mot");
  } catch (const kt::Error&) {
    return 0;
  }
  if (static_cast<std::size_t>(parsed.values.cols()) != parsed.column_labels.size()) std::abort();
  std::string written;
  try {
    kt::MotWriteOptions options;
    options.significant_digits = 17;
    written = kt::SerializeMot(parsed, options);
  } catch (const kt::Error&) {
    return 0;  // labels with blanks, names the writer refuses
  }
  kt::Table again;
  try {
    again = kt::ParseMot(written, "fuzz-rewritten.mot");
  } catch (const kt::Error&) {
    std::abort();
  }
  if (again.column_labels != parsed.column_labels || again.in_degrees != parsed.in_degrees ||
      again.values.rows() != parsed.values.rows() || again.values.cols() != parsed.values.cols()) {
    std::abort();
  }
  for (Eigen::Index i = 0; i < parsed.values.size(); ++i) {
    const double a = parsed.values.data()[i];
    const double b = again.values.data()[i];
    if (!(a == b || (std::isnan(a) && std::isnan(b)))) std::abort();
  }
  return 0;
}
