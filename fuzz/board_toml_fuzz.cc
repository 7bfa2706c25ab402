// Fuzzes the calibration-board TOML reader, the board geometry of whatever it accepts and the
// writer's round trip.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "kinetrace/calib/board.h"
#include "kinetrace/core/error.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    const kt::calib::Board b = kt::calib::ParseBoardToml(text, "/fuzz/board.toml");
    b.Validate("/fuzz/board.toml");
    if (b.rows * b.cols <= 10000) {  // the geometry of boards a lab could print
      (void)b.Corners();
      (void)b.Markers();
    }
    (void)kt::calib::ParseBoardToml(kt::calib::SerializeBoardToml(b), "/fuzz/board.toml");
  } catch (const kt::Error&) {
    // Malformed input: expected.
  }
  return 0;
}
