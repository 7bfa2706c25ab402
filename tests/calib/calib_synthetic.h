// Synthetic board observations for the calibration tests: Board::Corners() projected through
// known cameras at known board poses, with Gaussian pixel noise.
#pragma once

#include "kinetrace/calib/board.h"
#include "kinetrace/calib/observations.h"
#include "kinetrace/core/camera.h"

#include <Eigen/Geometry>

#include <bit>
#include <cmath>
#include <cstdint>
#include <functional>
#include <initializer_list>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

namespace kt::calib::testing {

inline Board SyntheticBoard() {
  Board b = CharucoBoard(7, 9, 0.1, 0.07);
  return b;
}

// A camera at `centre` looking at `target` (world Y up), with the test's lens.
inline Camera LookAtCamera(const std::string& name, const Eigen::Vector3d& centre,
                           const Eigen::Vector3d& target, double fx, double cx, double cy,
                           std::vector<double> distortion) {
  const Eigen::Vector3d z = (target - centre).normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitY()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d R;
  R.row(0) = x;
  R.row(1) = y;
  R.row(2) = z;
  return Camera(name, 1280, 720, fx, fx * 1.001, cx, cy, 0.0, DistortionModel::kRadialTangential,
                std::move(distortion), R, -R * centre);
}

// The corners of `board` at world pose (R_wb, t_wb) as seen by `cam`: corners behind the
// camera, outside the image or on a board facing away are dropped; noise σ px per axis.
inline ViewObservation Observe(const Board& board, const Camera& cam, int camera, int frame,
                               const Eigen::Matrix3d& R_wb, const Eigen::Vector3d& t_wb,
                               double sigma, std::mt19937* rng) {
  ViewObservation v;
  v.camera = camera;
  v.frame = frame;
  v.image_width = cam.width();
  v.image_height = cam.height();
  const Eigen::Vector3d front = -R_wb.col(2);  // the printed side faces −z_board
  const Eigen::Vector3d centre =
      R_wb * Eigen::Vector3d(board.Width() / 2, board.Height() / 2, 0) + t_wb;
  const Eigen::Vector3d to_cam = (cam.Centre() - centre).normalized();
  if (front.dot(to_cam) < std::cos(75.0 * 3.14159265358979 / 180.0)) return v;
  std::normal_distribution<double> noise(0.0, sigma);
  for (const Board::Corner& c : board.Corners()) {
    const auto px = cam.Project(R_wb * c.position + t_wb);
    if (!px) continue;
    const Eigen::Vector2d p = *px + Eigen::Vector2d(noise(*rng), noise(*rng));
    if (p.x() < 2 || p.y() < 2 || p.x() > cam.width() - 3 || p.y() > cam.height() - 3) continue;
    v.corner_ids.push_back(c.id);
    v.pixels.push_back(p);
  }
  return v;
}

// A rotation from yaw (about world Y), pitch (about the new x) and roll (about the new z).
inline Eigen::Matrix3d Ypr(double yaw, double pitch, double roll) {
  return (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitX()) *
          Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()))
      .toRotationMatrix();
}

// The four test cameras around a 4 m × 3 m volume, 3 m from its centre, 2 m high.
inline std::vector<Camera> RigCameras() {
  const Eigen::Vector3d target(0, 1, 0);
  return {
      LookAtCamera("A", {3, 2, 0}, target, 900, 641.3, 358.2, {-0.2, 0.05, 0.001, -0.0005, 0}),
      LookAtCamera("B", {0, 2, 3}, target, 905, 637.9, 362.4, {-0.21, 0.055, -0.0008, 0.0006, 0}),
      LookAtCamera("C", {-3, 2, 0}, target, 895, 643.0, 355.1, {-0.19, 0.045, 0.0005, 0.0009, 0}),
      LookAtCamera("D", {0, 2, -3}, target, 902, 639.5, 361.7, {-0.2, 0.05, -0.0012, -0.0003, 0})};
}

// The board's origin for its centre at `centre` under rotation R.
inline Eigen::Vector3d OriginFor(const Board& board, const Eigen::Matrix3d& R,
                                 const Eigen::Vector3d& centre) {
  return centre - R * Eigen::Vector3d(board.Width() / 2, board.Height() / 2, 0);
}

// Board x → world X, board y → world Z, board z → world −Y: the printed side (−z_board) up.
inline Eigen::Matrix3d FaceUp() {
  Eigen::Matrix3d F;
  F << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  return F;
}

// The board's world pose (R_wb, t_wb) at time t (s).
using BoardPoseFn = std::function<void(double t, Eigen::Matrix3d* R, Eigen::Vector3d* origin)>;

// A camera's own clock: its frame k exposed at start_s + k / (fps · rate) (s).
struct CameraClock {
  double start_s = 0.0;
  double rate = 1.0;
  double fps = 30.0;
  double At(double k) const { return start_s + k / (fps * rate); }
  // Frames 0 … Frames(end_s) − 1 are exposed at or before end_s.
  int Frames(double end_s) const {
    int n = 0;
    while (At(n) <= end_s + 1e-9) ++n;
    return n;
  }
};

// Each camera's views (its own frame numbers) of the board moving by `pose`, from frame 0 to its
// last frame exposed at or before end_s (Observe, noise σ px drawn from `seed`); views with fewer
// than `min_corners` corners are left out.
inline std::vector<std::vector<ViewObservation>> FilmBoard(
    const Board& board, const std::vector<Camera>& cams, const std::vector<CameraClock>& clocks,
    double end_s, const BoardPoseFn& pose, double sigma, unsigned seed, int min_corners = 8) {
  std::mt19937 rng(seed);
  std::vector<std::vector<ViewObservation>> views(cams.size());
  for (std::size_t c = 0; c < cams.size(); ++c) {
    const int frames = clocks[c].Frames(end_s);
    for (int k = 0; k < frames; ++k) {
      Eigen::Matrix3d R;
      Eigen::Vector3d origin;
      pose(clocks[c].At(k), &R, &origin);
      ViewObservation v = Observe(board, cams[c], static_cast<int>(c), k, R, origin, sigma, &rng);
      if (static_cast<int>(v.corner_ids.size()) >= min_corners) views[c].push_back(std::move(v));
    }
  }
  return views;
}

// Runs `f` on a new thread after fragmenting that thread's heap (blocks of many sizes, every
// other one freed), so that anything `f` allocates lands at addresses unrelated to a run on
// the calling thread. Returns f's result.
template <typename F>
auto OnOtherThreadWithFragmentedHeap(F f) -> decltype(f()) {
  decltype(f()) out;
  std::thread worker([&] {
    std::vector<std::unique_ptr<char[]>> blocks;
    for (int k = 0; k < 4000; ++k) blocks.emplace_back(new char[16 + (k * 7919) % 3000]);
    for (std::size_t k = 0; k < blocks.size(); k += 2) blocks[k].reset();
    out = f();
  });
  worker.join();
  return out;
}

// Appends the bits of every value to `bits` (to compare doubles exactly, NaN included).
inline void AppendBits(std::vector<std::uint64_t>* bits, std::initializer_list<double> values) {
  for (double v : values) bits->push_back(std::bit_cast<std::uint64_t>(v));
}

inline void AppendCameraBits(std::vector<std::uint64_t>* bits, const Camera& c) {
  AppendBits(bits, {c.fx(), c.fy(), c.cx(), c.cy(), c.skew()});
  for (double d : c.distortion()) AppendBits(bits, {d});
  for (int k = 0; k < 9; ++k) AppendBits(bits, {c.rotation()(k)});
  for (int k = 0; k < 3; ++k) AppendBits(bits, {c.translation()(k)});
}

}  // namespace kt::calib::testing
