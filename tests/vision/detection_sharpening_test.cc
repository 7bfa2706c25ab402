// SharpenForDetection against hand-computed values (an impulse through the 5 × 5 binomial unsharp
// mask), crops against the whole image, and its errors; AprilTagDetector's sharpening option.
#include "kinetrace/vision/detection_sharpening.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/vision/apriltag_detector.h"

namespace kt::vision {
namespace {

std::vector<std::uint8_t> Impulse(int w, int h, int x, int y, int background, int peak) {
  std::vector<std::uint8_t> im(static_cast<std::size_t>(w) * h,
                               static_cast<std::uint8_t>(background));
  im[static_cast<std::size_t>(y) * w + x] = static_cast<std::uint8_t>(peak);
  return im;
}

TEST(SharpenForDetection, ConstantImageIsUnchanged) {
  const std::vector<std::uint8_t> im(40 * 30, 77);
  std::vector<std::uint8_t> out;
  SharpenForDetection(im.data(), 40, 30, 40, 0, 0, 40, 30, 3.0, &out);
  ASSERT_EQ(out.size(), im.size());
  for (std::uint8_t v : out) EXPECT_EQ(v, 77);
}

// An impulse of +100 on 50: blur weights (1 4 6 4 1)²/256, so at offset (dx, dy) from the peak
// s = v + (v − 50 − 100 · w(dx) w(dy) / 256), w = (6, 4, 1) at |d| = 0, 1, 2.
TEST(SharpenForDetection, ImpulseMatchesTheBinomialUnsharpMask) {
  const int w = 21, h = 17, px = 10, py = 8;
  const std::vector<std::uint8_t> im = Impulse(w, h, px, py, 50, 150);
  std::vector<std::uint8_t> out;
  SharpenForDetection(im.data(), w, h, w, 0, 0, w, h, 1.0, &out);
  const double wt[3] = {6, 4, 1};
  for (int dy = -3; dy <= 3; ++dy) {
    for (int dx = -3; dx <= 3; ++dx) {
      const double b =
          (std::abs(dx) <= 2 && std::abs(dy) <= 2) ? wt[std::abs(dx)] * wt[std::abs(dy)] : 0.0;
      const double v = (dx == 0 && dy == 0) ? 150.0 : 50.0;
      const double expected = std::floor(v + (v - 50.0 - 100.0 * b / 256.0) + 0.5);
      EXPECT_EQ(out[static_cast<std::size_t>(py + dy) * w + px + dx], expected) << dx << "," << dy;
    }
  }
  EXPECT_EQ(out[static_cast<std::size_t>(py) * w + px], 236);  // 150 + 150 − 64.0625
  EXPECT_EQ(out[static_cast<std::size_t>(py) * w + px + 1], 41);
  // Clamped to 0…255: amount 3 drives the peak above 255 and its neighbours below 0 on a dark
  // background.
  const std::vector<std::uint8_t> dark = Impulse(w, h, px, py, 0, 200);
  SharpenForDetection(dark.data(), w, h, w, 0, 0, w, h, 3.0, &out);
  EXPECT_EQ(out[static_cast<std::size_t>(py) * w + px], 255);
  EXPECT_EQ(out[static_cast<std::size_t>(py) * w + px + 1], 0);
}

// A crop (at the image border too, and with a stride wider than the image) is exactly the same
// pixels of the sharpened whole image; a rectangle partly outside the image is clipped.
TEST(SharpenForDetection, CropEqualsTheWholeImage) {
  const int w = 64, h = 48, stride = 70;
  std::vector<std::uint8_t> im(static_cast<std::size_t>(stride) * h);
  std::mt19937 rng(5);
  for (auto& v : im) v = static_cast<std::uint8_t>(rng() % 256);
  std::vector<std::uint8_t> whole, crop;
  SharpenForDetection(im.data(), w, h, stride, 0, 0, w, h, 2.5, &whole);
  ASSERT_EQ(whole.size(), static_cast<std::size_t>(w * h));
  struct Rect {
    int x0, y0, rw, rh;
  };
  for (const Rect r : {Rect{13, 7, 21, 19}, Rect{0, 0, 9, 5}, Rect{55, 40, 9, 8}}) {
    SharpenForDetection(im.data(), w, h, stride, r.x0, r.y0, r.rw, r.rh, 2.5, &crop);
    ASSERT_EQ(crop.size(), static_cast<std::size_t>(r.rw * r.rh));
    for (int y = 0; y < r.rh; ++y) {
      for (int x = 0; x < r.rw; ++x) {
        ASSERT_EQ(crop[static_cast<std::size_t>(y) * r.rw + x],
                  whole[static_cast<std::size_t>(r.y0 + y) * w + r.x0 + x])
            << r.x0 + x << "," << r.y0 + y;
      }
    }
  }
  SharpenForDetection(im.data(), w, h, stride, 60, -3, 10, 6, 2.5, &crop);
  ASSERT_EQ(crop.size(), 4u * 3u);  // columns 60…63, rows 0…2
  EXPECT_EQ(crop[0], whole[60]);
  EXPECT_EQ(crop[4 * 2 + 3], whole[2 * w + 63]);
  SharpenForDetection(im.data(), w, h, stride, 70, 0, 10, 6, 2.5, &crop);
  EXPECT_TRUE(crop.empty());
  // Amount 0 copies.
  SharpenForDetection(im.data(), w, h, stride, 3, 4, 5, 6, 0.0, &crop);
  for (int y = 0; y < 6; ++y) {
    for (int x = 0; x < 5; ++x) {
      EXPECT_EQ(crop[static_cast<std::size_t>(y) * 5 + x],
                im[static_cast<std::size_t>(4 + y) * stride + 3 + x]);
    }
  }
}

TEST(SharpenForDetection, RejectsBadArguments) {
  const std::vector<std::uint8_t> im(16, 0);
  std::vector<std::uint8_t> out;
  EXPECT_THROW(SharpenForDetection(im.data(), 4, 4, 4, 0, 0, 4, 4, -1.0, &out), Error);
  EXPECT_THROW(SharpenForDetection(im.data(), 4, 4, 4, 0, 0, 4, 4,
                                   std::numeric_limits<double>::quiet_NaN(), &out),
               Error);
  EXPECT_THROW(SharpenForDetection(nullptr, 4, 4, 4, 0, 0, 4, 4, 1.0, &out), Error);
  EXPECT_THROW(SharpenForDetection(im.data(), 4, 4, 3, 0, 0, 4, 4, 1.0, &out), Error);
  SharpenForDetection(nullptr, 0, 0, 0, 0, 0, 4, 4, 1.0, &out);  // empty image: nothing
  EXPECT_TRUE(out.empty());
}

TEST(AprilTagDetectorSharpening, RejectsAmountsOutsideItsRange) {
  AprilTagOptions o;
  o.sharpening = -0.5;
  EXPECT_THROW(AprilTagDetector("tag36h11", o), Error);
  o.sharpening = 16.5;
  EXPECT_THROW(AprilTagDetector("tag36h11", o), Error);
  o.sharpening = std::numeric_limits<double>::infinity();
  EXPECT_THROW(AprilTagDetector("tag36h11", o), Error);
  o.sharpening = 16.0;
  EXPECT_NO_THROW(AprilTagDetector("tag36h11", o));
}

}  // namespace
}  // namespace kt::vision
