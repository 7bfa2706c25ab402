// libFuzzer target for the marker trajectory CSV reader. Malformed input must end in kt::Error;
// anything else is a bug. Trajectories that parse must obey the reader's contract: valid samples
// have finite positions (an infinite or overflowing cell is an error, NaN a missing sample),
// residuals are never infinite, and the frame times are finite and strictly increasing.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/csv.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  kt::MarkerTrajectories parsed;
  try {
    parsed = kt::ParseTrajectoriesCsv(text, "fuzz.csv");
  } catch (const kt::Error&) {
    return 0;
  }
  if (parsed.marker_names().size() != parsed.num_markers()) std::abort();
  double previous = -INFINITY;
  for (std::size_t f = 0; f < parsed.num_frames(); ++f) {
    const double t = parsed.time_base().time_s(f);
    if (!std::isfinite(t) || !(t > previous)) std::abort();
    previous = t;
    for (std::size_t m = 0; m < parsed.num_markers(); ++m) {
      if (!parsed.valid(f, m)) continue;
      if (!parsed.position(f, m).allFinite()) std::abort();
      if (std::isinf(parsed.residual(f, m))) std::abort();
    }
  }
  return 0;
}
