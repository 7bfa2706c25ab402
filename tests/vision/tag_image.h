// Synthetic AprilTag images for the detector tests (tests/vision/apriltag_detector_test.cc) and
// the board-detection tests (tests/calib/detection_test.cc): exact-coverage rendering of a texture
// seen through a homography, tag36h11 cells from libapriltag's code book, corner error statistics.
#pragma once

#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>
#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <Eigen/Dense>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <string>
#include <vector>

namespace kt::testing {

// ---------------------------------------------------------------------------------------------
// Synthetic rendering: texture(X, Y) ∈ [0, 1] (0 black, 1 white) on the board plane (metres),
// seen through a homography H (board → pixel, OpenCV convention: pixel (u, v) covers
// [u − 0.5, u + 0.5] × [v − 0.5, v + 0.5]). Exact area coverage by 16×16 supersampling (pixels
// whose 5×5 probe grid is uniform are taken as uniform: every feature is several pixels wide).

using Texture = std::function<double(double, double)>;

inline Eigen::Vector2d Apply(const Eigen::Matrix3d& H, const Eigen::Vector2d& p) {
  const Eigen::Vector3d q = H * Eigen::Vector3d(p.x(), p.y(), 1.0);
  return q.head<2>() / q.z();
}

// Renders into a float image in DN (black 30, white 220), then blurs (σ px) and adds Gaussian
// noise (σ DN, fixed seed); 8-bit result. A pixel is taken as uniform when the texture agrees at
// all 16 pixel corners of its 3×3 neighbourhood (any feature larger than a pixel that reaches
// into it crosses a neighbour's sides); every other pixel is supersampled 16×16.
inline cv::Mat Render(int width, int height, const Eigen::Matrix3d& H, const Texture& tex,
                      double blur_sigma, double noise_sigma, std::uint64_t seed = 1) {
  const Eigen::Matrix3d Hi = H.inverse();
  double h[9];
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) h[3 * r + c] = Hi(r, c);
  }
  auto sample = [&](double x, double y) {
    const double w = h[6] * x + h[7] * y + h[8];
    return tex((h[0] * x + h[1] * y + h[2]) / w, (h[3] * x + h[4] * y + h[5]) / w);
  };
  // Texture at the pixel corners (u − 0.5, v − 0.5), u = 0…width, v = 0…height.
  cv::Mat corner(height + 1, width + 1, CV_32F);
  for (int v = 0; v <= height; ++v) {
    for (int u = 0; u <= width; ++u)
      corner.at<float>(v, u) = static_cast<float>(sample(u - 0.5, v - 0.5));
  }
  cv::Mat mixed(height, width, CV_8U);
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      const float a = corner.at<float>(v, u);
      const bool same = a == corner.at<float>(v, u + 1) && a == corner.at<float>(v + 1, u) &&
                        a == corner.at<float>(v + 1, u + 1);
      mixed.at<std::uint8_t>(v, u) = same ? 0 : 1;
    }
  }
  cv::dilate(mixed, mixed, cv::Mat::ones(3, 3, CV_8U));
  cv::Mat img(height, width, CV_32F);
  constexpr int kS = 16;
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      double val = corner.at<float>(v, u);
      if (mixed.at<std::uint8_t>(v, u) != 0) {
        double sum = 0.0;
        for (int j = 0; j < kS; ++j) {
          for (int i = 0; i < kS; ++i) {
            sum += sample(u - 0.5 + (i + 0.5) / kS, v - 0.5 + (j + 0.5) / kS);
          }
        }
        val = sum / (kS * kS);
      }
      img.at<float>(v, u) = static_cast<float>(30.0 + 190.0 * val);
    }
  }
  if (blur_sigma > 0.0) cv::GaussianBlur(img, img, cv::Size(0, 0), blur_sigma);
  if (noise_sigma > 0.0) {
    cv::Mat noise(height, width, CV_32F);
    cv::RNG rng(seed);
    rng.fill(noise, cv::RNG::NORMAL, 0.0, noise_sigma);
    img += noise;
  }
  cv::Mat out;
  img.convertTo(out, CV_8U);  // rounds and saturates
  return out;
}

// Homography taking the board rectangle [0, w] × [0, h] to the image quad q[0..3] (TL, TR, BR, BL).
inline Eigen::Matrix3d QuadHomography(double w, double h, const std::array<Eigen::Vector2d, 4>& q) {
  std::vector<cv::Point2d> src = {{0, 0}, {w, 0}, {w, h}, {0, h}}, dst;
  for (const auto& p : q) dst.emplace_back(p.x(), p.y());
  const cv::Mat m = cv::findHomography(src, dst, 0);
  Eigen::Matrix3d H;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) H(r, c) = m.at<double>(r, c);
  }
  return H;
}

// tag36h11 cells of the black square (8×8, value 1 = white) from libapriltag's code book.
inline std::vector<std::uint8_t> TagCells(const apriltag_family_t* f, int id) {
  const int n = f->width_at_border;
  std::vector<std::uint8_t> cells(n * n, 0);
  // The family's bit coordinates count cells from the black border's outer edge (libapriltag
  // places bit i at (bit_x, bit_y) + border_start in the full tag with its white ring).
  const std::uint64_t code = f->codes[id];
  for (std::uint32_t i = 0; i < f->nbits; ++i) {
    const bool white = (code >> (f->nbits - 1 - i)) & 1u;
    const int x = static_cast<int>(f->bit_x[i]), y = static_cast<int>(f->bit_y[i]);
    cells[y * n + x] = white ? 1 : 0;
  }
  return cells;
}

struct FamilyHolder {
  apriltag_family_t* f = tag36h11_create();
  ~FamilyHolder() { tag36h11_destroy(f); }
};

// Accumulates corner errors (detected − truth) over several views.
struct ErrorStats {
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  double sum_sq = 0.0;
  int n = 0;
  void Add(const Eigen::Vector2d& e) {
    sum += e;
    sum_sq += e.squaredNorm();
    ++n;
  }
  Eigen::Vector2d bias() const {
    return n > 0 ? Eigen::Vector2d(sum / n) : Eigen::Vector2d::Zero();
  }
  double rms() const { return n > 0 ? std::sqrt(sum_sq / n) : 0.0; }
};

inline void ExpectAccurate(const ErrorStats& s) {
  EXPECT_LE(std::abs(s.bias().x()), 0.02);
  EXPECT_LE(std::abs(s.bias().y()), 0.02);
  EXPECT_LE(s.rms(), 0.1);
}

inline void Report(const std::string& what, const ErrorStats& s) {
  std::printf("  %-48s n=%4d bias=(%+.4f, %+.4f) px rms=%.4f px\n", what.c_str(), s.n, s.bias().x(),
              s.bias().y(), s.rms());
}

inline constexpr int kViews = 3;  // views with random sub-pixel placement, to average phase effects

}  // namespace kt::testing
