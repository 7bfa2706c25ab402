// Fuzzes the calibration TOML reader (and the camera math on whatever cameras it accepts).
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/calibration_toml.h"

#include <cstddef>
#include <cstdint>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    const kt::Rig rig = kt::ParseCalibrationToml(text, "fuzz.toml", kt::LengthUnit::kMetre);
    for (const kt::Camera& cam : rig.cameras()) {
      // Undistort the image corners and centre, then project a few points: must not crash or
      // hang whatever the (valid) coefficients are.
      const double w = cam.width(), h = cam.height();
      for (const Eigen::Vector2d& p : {Eigen::Vector2d(-0.5, -0.5), Eigen::Vector2d(w, h),
                                       Eigen::Vector2d(w / 2, h / 2), Eigen::Vector2d(0, h)}) {
        const auto n = cam.Undistort(p);
        if (n) (void)cam.DistortToPixel(*n);
      }
      Eigen::Matrix<double, 2, 3> J;
      (void)cam.Project(Eigen::Vector3d(0.1, -0.2, 1.0), &J);
      (void)cam.Project(Eigen::Vector3d(5.0, 3.0, 0.5), &J);
    }
    (void)kt::SerializeCalibrationToml(rig, kt::LengthUnit::kMillimetre);
  } catch (const kt::Error&) {
    // Malformed input: expected.
  }
  return 0;
}
