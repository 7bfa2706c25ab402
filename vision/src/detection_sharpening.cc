// SharpenForDetection: unsharp mask with the 5 × 5 binomial blur, rows then columns.

#include "kinetrace/vision/detection_sharpening.h"

#include <algorithm>
#include <cmath>
#include <cstddef>

#include "kinetrace/core/error.h"

namespace kt::vision {

void SharpenForDetection(const std::uint8_t* gray, int width, int height, int stride, int x0,
                         int y0, int rw, int rh, double amount, std::vector<std::uint8_t>* out) {
  if (!(amount >= 0.0) || !std::isfinite(amount)) {
    throw Error::Usage("SharpenForDetection: amount must be finite and ≥ 0");
  }
  out->clear();
  const int xa = std::max(0, x0), ya = std::max(0, y0);
  const int xb = std::min(width, x0 + std::max(0, rw)), yb = std::min(height, y0 + std::max(0, rh));
  if (width <= 0 || height <= 0 || xb <= xa || yb <= ya) return;
  if (gray == nullptr) throw Error::Usage("SharpenForDetection: null image buffer");
  if (stride < width) throw Error::Usage("SharpenForDetection: stride < width");
  const int ow = xb - xa, oh = yb - ya;
  out->resize(static_cast<std::size_t>(ow) * oh);
  const float a = static_cast<float>(amount);
  // Column sums of one output row over the five source rows, for columns xa − 2 … xb + 1
  // (clamped to the image): index i holds column xa − 2 + i.
  std::vector<int> column(static_cast<std::size_t>(ow) + 4);
  const auto row_ptr = [&](int y) {
    return gray + static_cast<std::ptrdiff_t>(std::clamp(y, 0, height - 1)) * stride;
  };
  for (int y = ya; y < yb; ++y) {
    const std::uint8_t* r[5] = {row_ptr(y - 2), row_ptr(y - 1), row_ptr(y), row_ptr(y + 1),
                                row_ptr(y + 2)};
    for (int i = 0; i < ow + 4; ++i) {
      const int x = std::clamp(xa - 2 + i, 0, width - 1);
      column[i] = r[0][x] + 4 * r[1][x] + 6 * r[2][x] + 4 * r[3][x] + r[4][x];
    }
    std::uint8_t* o = out->data() + static_cast<std::ptrdiff_t>(y - ya) * ow;
    const std::uint8_t* src = r[2];
    for (int i = 0; i < ow; ++i) {
      const int blur256 =
          column[i] + 4 * column[i + 1] + 6 * column[i + 2] + 4 * column[i + 3] + column[i + 4];
      const float v = src[xa + i];
      const float s = v + a * (v - static_cast<float>(blur256) * (1.0f / 256.0f));
      o[i] = static_cast<std::uint8_t>(std::clamp(std::floor(s + 0.5f), 0.0f, 255.0f));
    }
  }
}

}  // namespace kt::vision
