// Fuzzes the observation (residual) table reader against a fixed two-camera rig and three
// landmark names.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "kinetrace/core/camera.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/rig.h"
#include "kinetrace/reconstruct/reconstruction.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const kt::Rig rig = [] {
    kt::Rig r;
    for (const char* name : {"cam_0", "cam_1"}) {
      r.Add(kt::Camera(name, 640, 480, 500.0, 500.0, 320.0, 240.0, 0.0,
                       kt::DistortionModel::kRadialTangential, {0.0, 0.0, 0.0, 0.0, 0.0}));
    }
    return r;
  }();
  static const std::vector<std::string> names = {"pelvis_0_c", "pelvis_0_0", "femur_r_3_c"};
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    (void)kt::reconstruct::ParseObservationTable(text, "/fuzz/residuals.csv", names, rig);
  } catch (const kt::Error&) {
    // Malformed input: expected.
  }
  return 0;
}
