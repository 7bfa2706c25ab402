// Fuzzes the reader of another detector's observations (`reconstruct --observations`, both
// table shapes) against a fixed two-camera rig, and triangulates what it accepts.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "kinetrace/core/error.h"
#include "kinetrace/reconstruct/observation_import.h"
#include "two_camera_rig.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const kt::Rig& rig = TwoCameraRig();
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    const kt::reconstruct::ImportedObservations in = kt::reconstruct::ParseObservationImport(
        text, "/fuzz/observations.csv", rig, kt::reconstruct::PixelConvention::kCorner);
    // Bounded work: frame numbers are up to 10^8, so only small tables are triangulated.
    if (in.frames <= 1000) {
      (void)kt::reconstruct::TriangulateImported(in, rig, kt::reconstruct::MarkerMapOfTags(in),
                                                 30.0);
    }
  } catch (const kt::Error&) {
    // Malformed input: expected.
  }
  return 0;
}
