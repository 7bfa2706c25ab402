// Fuzzes the reader of another detector's observations (`reconstruct --observations`, both
// table shapes) against a fixed two-camera rig, and triangulates what it accepts.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "kinetrace/core/camera.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/rig.h"
#include "kinetrace/reconstruct/observation_import.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const kt::Rig rig = [] {
    kt::Rig r;
    for (const char* name : {"cam_0", "cam_1"}) {
      r.Add(kt::Camera(name, 640, 480, 500.0, 500.0, 320.0, 240.0, 0.0,
                       kt::DistortionModel::kRadialTangential, {0.0, 0.0, 0.0, 0.0, 0.0}));
    }
    return r;
  }();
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
