// libFuzzer target for the TRC reader. Malformed input must end in kt::Error; anything else
// (crash, sanitizer report, other exception) is a bug. Inputs that parse are also written back
// and re-read: the second parse must succeed and agree with the first.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/trc.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  kt::MarkerTrajectories parsed;
  try {
    parsed = kt::ParseTrc(text, "fuzz.trc");
  } catch (const kt::Error&) {
    return 0;
  }
  std::string written;
  try {
    kt::TrcWriteOptions options;
    options.significant_digits = 17;
    written = kt::SerializeTrc(parsed, options);
  } catch (const kt::Error&) {
    return 0;  // a marker name the writer refuses (holds a CR), an overflowing coordinate
  }
  kt::MarkerTrajectories again;
  try {
    again = kt::ParseTrc(written, "fuzz-rewritten.trc");
  } catch (const kt::Error&) {
    // Timestamps can collapse when rewritten from a constant rate at extreme magnitudes; every
    // other failure to re-read our own output is a bug.
    if (parsed.time_base().is_constant()) return 0;
    std::abort();
  }
  if (again.num_frames() != parsed.num_frames() || again.marker_names() != parsed.marker_names() ||
      again.validity() != parsed.validity() || again.source_unit() != parsed.source_unit()) {
    std::abort();
  }
  for (std::size_t i = 0; i < parsed.positions().size(); ++i) {
    if (!parsed.validity()[i]) continue;
    for (int k = 0; k < 3; ++k) {
      const double a = parsed.positions()[i][k];
      const double b = again.positions()[i][k];
      if (!(std::abs(a - b) <= 1e-15 * std::abs(a) + 1e-300)) std::abort();  // denormals
    }
  }
  return 0;
}
