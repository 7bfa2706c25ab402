// Rendered calibration boards are detected by kinetrace's board detectors at the true corners.
#include "kinetrace/synthetic/board_texture.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

#include "kinetrace/calib/detection.h"
#include "kinetrace/synthetic/render.h"
#include "kinetrace/synthetic/rig_generator.h"

namespace kt::synthetic {
namespace {

void CheckBoard(const calib::Board& board) {
  const Camera cam("c", 1280, 720, 1000, 1000, 639.5, 359.5, 0, DistortionModel::kRadialTangential,
                   {-0.1, 0.02, 0, 0, 0});
  // Board 1.1 m in front of the camera, tilted 25° about its x axis and 15° about y.
  const Eigen::Matrix3d r = (Eigen::AngleAxisd(0.26, Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(0.44, Eigen::Vector3d::UnitX()))
                                .toRotationMatrix();
  const Eigen::Vector3d t =
      Eigen::Vector3d(0, 0, 1.1) - r * Eigen::Vector3d(board.Width() / 2, board.Height() / 2, 0);
  const Renderer renderer(cam);
  RenderOptions o;
  o.blur_sigma_px = 0.8;
  o.noise_sigma_dn = 2.0;
  o.seed = 3;
  const GrayImage img = renderer.Render({MakeBoardObject(board, r, t)}, o);
  const auto obs = calib::DetectBoard(board, img.pixels.data(), img.width, img.height, img.width);
  ASSERT_TRUE(obs.has_value()) << calib::ToString(board.type);
  const auto corners = board.Corners();
  EXPECT_GT(obs->corner_ids.size(), corners.size() * 3 / 4);
  double ss = 0.0;
  Eigen::Vector2d bias = Eigen::Vector2d::Zero();
  for (std::size_t i = 0; i < obs->corner_ids.size(); ++i) {
    const int id = obs->corner_ids[i];
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    for (const auto& c : corners) {
      if (c.id == id) p = c.position;
    }
    const auto truth = cam.Project(r * p + t);
    ASSERT_TRUE(truth.has_value());
    const Eigen::Vector2d d = obs->pixels[i] - *truth;
    ss += d.squaredNorm();
    bias += d;
  }
  const double n = obs->corner_ids.size();
  const double rms = std::sqrt(ss / n);
  bias /= n;
  std::printf("[ %s ] %d corners: bias (%+.4f, %+.4f) px, RMS %.4f px\n",
              calib::ToString(board.type), static_cast<int>(n), bias.x(), bias.y(), rms);
  EXPECT_LT(std::abs(bias.x()), 0.03);
  EXPECT_LT(std::abs(bias.y()), 0.03);
  EXPECT_LT(rms, 0.15);
}

TEST(BoardTexture, RenderedAprilGridIsDetectedAtTheTrueCorners) {
  calib::Board b;  // 6×6 tags of 8.8 cm
  b.tag_size_m = 0.06;
  CheckBoard(b);
}

TEST(BoardTexture, RenderedCharucoIsDetectedAtTheTrueCorners) {
  calib::Board b = calib::CharucoBoard(7, 5, 0.08, 0.06);
  CheckBoard(b);
}

TEST(BoardTexture, RenderedChessboardIsDetectedAtTheTrueCorners) {
  calib::Board b;
  b.type = calib::Board::Type::kChessboard;
  b.rows = 6;
  b.cols = 9;
  b.square_size_m = 0.06;
  CheckBoard(b);
}

}  // namespace
}  // namespace kt::synthetic
