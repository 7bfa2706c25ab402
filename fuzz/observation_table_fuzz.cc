// Fuzzes the observation (residual) table reader against a fixed two-camera rig and three
// landmark names.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/reconstruct/reconstruction.h"
#include "two_camera_rig.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const kt::Rig& rig = TwoCameraRig();
  static const std::vector<std::string> names = {"pelvis_0_c", "pelvis_0_0", "femur_r_3_c"};
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    (void)kt::reconstruct::ParseObservationTable(text, "/fuzz/residuals.csv", names, rig);
  } catch (const kt::Error&) {
    // Malformed input: expected.
  }
  return 0;
}
