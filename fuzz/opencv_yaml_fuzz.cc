// Fuzzes the OpenCV FileStorage YAML camera reader (a hand-written parser).
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/opencv_yaml.h"

#include <cstddef>
#include <cstdint>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    const kt::Camera cam = kt::ParseOpenCvYamlCamera(text, "fuzz.yml", kt::LengthUnit::kMetre);
    const auto n = cam.Undistort(Eigen::Vector2d(0.0, 0.0));
    if (n) (void)cam.DistortToPixel(*n);
    (void)kt::SerializeOpenCvYamlCamera(cam);
  } catch (const kt::Error&) {
    // Malformed input: expected.
  }
  return 0;
}
