#include "kinetrace/calib/rolling_shutter.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "calib_synthetic.h"
#include "kinetrace/calib/extrinsics.h"
#include "kinetrace/core/error.h"

namespace kt::calib {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;
constexpr double kFps = 30.0;

// The board's pose at time t (s): waved through the volume on a smooth closed path at up to
// ≈ 1.3 m/s, turning slowly.
void BoardPose(const Board& board, double t, Eigen::Matrix3d* R, Eigen::Vector3d* origin) {
  const Eigen::Vector3d centre(1.6 * std::sin(0.7 * t), 1.15 + 0.5 * std::sin(1.3 * t + 0.4),
                               1.2 * std::sin(0.9 * t + 1.0));
  *R = testing::Ypr(std::fmod(25.0 * t, 360.0) * kDeg - 180.0 * kDeg,
                    15.0 * std::sin(0.5 * t) * kDeg, 20.0 * std::sin(0.8 * t) * kDeg);
  *origin = centre - *R * Eigen::Vector3d(board.Width() / 2, board.Height() / 2, 0);
}

// What a rolling-shutter camera (line delay d) sees of the board in frame f: each corner at its
// own row's time t_f + (v − (h − 1)/2)·d, the row found by fixed-point iteration; noise σ px.
ViewObservation ObserveRolling(const Board& board, const Camera& cam, int camera, int frame,
                               double d, double sigma, std::mt19937* rng) {
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
  const double tf = frame / kFps;
  BoardPose(board, tf, &R, &t);
  ViewObservation v = testing::Observe(board, cam, camera, frame, R, t, 0.0, rng);
  std::normal_distribution<double> noise(0.0, sigma);
  for (std::size_t i = 0; i < v.pixels.size(); ++i) {
    const Eigen::Vector3d X = [&] {
      for (const Board::Corner& c : board.Corners()) {
        if (c.id == v.corner_ids[i]) return c.position;
      }
      return Eigen::Vector3d(0, 0, 0);
    }();
    Eigen::Vector2d p = v.pixels[i];
    for (int k = 0; k < 6; ++k) {
      Eigen::Matrix3d Rt;
      Eigen::Vector3d tt;
      BoardPose(board, tf + (p.y() - 0.5 * (cam.height() - 1)) * d, &Rt, &tt);
      p = *cam.Project(Rt * X + tt);
    }
    v.pixels[i] = p + Eigen::Vector2d(noise(*rng), noise(*rng));
  }
  return v;
}

struct RollingRig {
  std::vector<Camera> cameras;         // the truth (poses included)
  std::vector<double> delay_s;         // per camera
  std::vector<ViewObservation> views;  // frames 0, 6, 12, …
  std::vector<ViewObservation> after;  // the frames after them
};

// Four cameras round the volume, A and C with a 30 µs rolling shutter, B and D global; the board
// seen at 5 views per second of 30 fps footage for 24 s, plus every next frame.
RollingRig MakeRig(unsigned seed) {
  RollingRig rig;
  const Board board = testing::SyntheticBoard();
  rig.cameras = testing::RigCameras();
  rig.delay_s = {30e-6, 0.0, 30e-6, 0.0};
  std::mt19937 rng(seed);
  for (int f = 0; f < 24 * 30; f += 6) {
    for (int c = 0; c < 4; ++c) {
      ViewObservation v = ObserveRolling(board, rig.cameras[c], c, f, rig.delay_s[c], 0.15, &rng);
      ViewObservation n =
          ObserveRolling(board, rig.cameras[c], c, f + 1, rig.delay_s[c], 0.15, &rng);
      if (v.corner_ids.size() < 8) continue;
      rig.views.push_back(std::move(v));
      if (n.corner_ids.size() >= 8) rig.after.push_back(std::move(n));
    }
  }
  return rig;
}

std::vector<Camera> Intrinsics(const std::vector<Camera>& cams) {
  std::vector<Camera> out = cams;
  for (Camera& c : out) c.set_pose(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  return out;
}

TEST(LineDelayEstimation, VelocitiesFromTheNextFrame) {
  ViewObservation a, b;
  a.camera = b.camera = 1;
  a.frame = 10;
  b.frame = 11;
  a.image_height = b.image_height = 720;
  a.corner_ids = {3, 4, 5};
  a.pixels = {{100, 200}, {110, 200}, {120, 200}};
  b.corner_ids = {5, 3};  // corner 4 lost in the next frame
  b.pixels = {{123, 199}, {102, 201}};
  std::vector<ViewObservation> views = {a};
  FillCornerVelocities({b}, 30.0, &views);
  ASSERT_EQ(views[0].velocities_px_s.size(), 3u);
  EXPECT_NEAR(views[0].velocities_px_s[0].x(), 60.0, 1e-9);
  EXPECT_NEAR(views[0].velocities_px_s[0].y(), 30.0, 1e-9);
  EXPECT_TRUE(std::isnan(views[0].velocities_px_s[1].x()));
  EXPECT_NEAR(views[0].velocities_px_s[2].x(), 90.0, 1e-9);
  // Moving to the frame's time: row 200 is (200 − 359.5) rows before the centre row.
  ViewObservation moved = views[0];
  MoveToFrameTime(30e-6, &moved);
  EXPECT_NEAR(moved.pixels[0].x(), 100.0 - (200.0 - 359.5) * 30e-6 * 60.0, 1e-12);
  EXPECT_EQ(moved.pixels[1], a.pixels[1]);  // no velocity: not moved
  // A view whose camera has no neighbouring detection has no velocities.
  ViewObservation lonely = a;
  lonely.frame = 40;
  std::vector<ViewObservation> only = {lonely};
  FillCornerVelocities({b}, 30.0, &only);
  EXPECT_TRUE(only[0].velocities_px_s.empty());
  // A jump of more than a fifth of the view's extent (20 px here) is no velocity.
  ViewObservation jump = b;
  jump.pixels[1] += Eigen::Vector2d(0.0, 5.0);
  std::vector<ViewObservation> jumped = {a};
  FillCornerVelocities({jump}, 30.0, &jumped);
  EXPECT_TRUE(jumped[0].velocities_px_s.empty());
}

TEST(LineDelayEstimation, EstimatesEachCamerasLineDelay) {
  const Board board = testing::SyntheticBoard();
  RollingRig rig = MakeRig(5);
  FillCornerVelocities(rig.after, kFps, &rig.views);
  const ExtrinsicsResult seen = CalibrateExtrinsics(board, Intrinsics(rig.cameras), rig.views);
  // As CalibrateFootage does: estimate, move the corners by the estimates, calibrate again; the
  // model is nearly linear in the delays, so a few rounds settle it.
  std::vector<double> delay(4, 0.0);
  ExtrinsicsResult ext = seen;
  std::vector<ViewObservation> moved = rig.views;
  std::vector<LineDelayEstimate> e;
  for (int round = 0; round < 4; ++round) {
    e = EstimateLineDelays(board, ext, moved, {true, true, true, true});
    for (int c = 0; c < 4; ++c) delay[c] += e[c].delta_s;
    moved = rig.views;
    for (ViewObservation& v : moved) MoveToFrameTime(delay[v.camera], &v);
    ext = CalibrateExtrinsics(board, Intrinsics(rig.cameras), moved);
  }
  for (int c = 0; c < 4; ++c) {
    std::printf(
        "[rolling] camera %d: true %.1f µs, estimated %.2f ± %.2f µs (%d corners, %d "
        "views), last change %.3f µs\n",
        c, 1e6 * rig.delay_s[c], 1e6 * delay[c], 1e6 * e[c].sd_s, e[c].corners, e[c].views,
        1e6 * e[c].delta_s);
    EXPECT_GT(e[c].views, 40);
    EXPECT_LT(e[c].sd_s, 8e-6);
    EXPECT_LT(std::abs(e[c].delta_s), 0.2e-6) << "not settled: camera " << c;
    EXPECT_NEAR(delay[c], rig.delay_s[c], 3.0 * e[c].sd_s) << c;
  }
  // Moved to the frame's time, the residual drops to the noise (σ = 0.15 px per axis).
  std::printf("[rolling] RMS %.3f px as seen, %.3f px moved to the frame time\n", seen.rms_px,
              ext.rms_px);
  EXPECT_GT(seen.rms_px, 0.3);
  EXPECT_LT(ext.rms_px, 0.15 * std::sqrt(2.0) * 1.05);
}

TEST(LineDelayEstimation, NothingToEstimateWithoutMotion) {
  const Board board = testing::SyntheticBoard();
  RollingRig rig = MakeRig(7);
  // No neighbouring detections: no velocities, so no estimate.
  const ExtrinsicsResult ext = CalibrateExtrinsics(board, Intrinsics(rig.cameras), rig.views);
  const std::vector<LineDelayEstimate> e =
      EstimateLineDelays(board, ext, rig.views, {true, false, false, false});
  EXPECT_TRUE(std::isinf(e[0].sd_s));
  EXPECT_EQ(e[0].corners, 0);
  EXPECT_EQ(e[1].sd_s, 0.0);  // not estimated
}

// Worst rotation (deg) and position (mm) error of cameras 1… relative to camera 0.
void RelativeErrors(const ExtrinsicsResult& r, const std::vector<Camera>& truth, double* rot_deg,
                    double* pos_mm) {
  *rot_deg = *pos_mm = 0.0;
  const Camera& c0 = r.rig.camera(0);
  for (std::size_t c = 1; c < truth.size(); ++c) {
    const Camera& cam = r.rig.camera(c);
    const Eigen::Matrix3d R = cam.rotation() * c0.rotation().transpose();
    const Eigen::Matrix3d R_true = truth[c].rotation() * truth[0].rotation().transpose();
    const Eigen::Vector3d C = c0.rotation() * (cam.Centre() - c0.Centre());
    const Eigen::Vector3d C_true = truth[0].rotation() * (truth[c].Centre() - truth[0].Centre());
    const double angle = Eigen::AngleAxisd(R * R_true.transpose()).angle() / kDeg;
    *rot_deg = std::max(*rot_deg, angle);
    *pos_mm = std::max(*pos_mm, 1000.0 * (C - C_true).norm());
  }
}

TEST(LineDelayEstimation, GivenDelayFitsTheBoardMotionOfStills) {
  // Stills (no next frame, so no velocities): with the line delays given, every frame's board
  // motion is fitted with its pose, and the rig comes out as from a global shutter.
  const Board board = testing::SyntheticBoard();
  const RollingRig rig = MakeRig(11);
  double rot_global, pos_global, rot_given, pos_given;
  const ExtrinsicsResult global = CalibrateExtrinsics(board, Intrinsics(rig.cameras), rig.views);
  RelativeErrors(global, rig.cameras, &rot_global, &pos_global);
  ExtrinsicsOptions o;
  o.line_delays_s = rig.delay_s;
  const ExtrinsicsResult given = CalibrateExtrinsics(board, Intrinsics(rig.cameras), rig.views, o);
  RelativeErrors(given, rig.cameras, &rot_given, &pos_given);
  std::printf(
      "[rolling] stills, shutter ignored: %.3f° / %.2f mm, RMS %.3f px; given delays with the "
      "board motion: %.3f° / %.2f mm, RMS %.3f px\n",
      rot_global, pos_global, global.rms_px, rot_given, pos_given, given.rms_px);
  // From stills the motion is known only where several cameras see the board (with the true
  // velocities below: 0.01° / 0.5 mm).
  EXPECT_GT(rot_global, 0.1);
  EXPECT_LT(rot_given, 0.25 * rot_global);
  EXPECT_LT(pos_given, 0.25 * pos_global);
  EXPECT_LT(given.rms_px, 0.15 * std::sqrt(2.0) * 1.05);
  EXPECT_TRUE(given.verdict.ok) << (given.verdict.reasons.empty() ? "" : given.verdict.reasons[0]);
  for (int c = 1; c < 4; ++c) {
    EXPECT_GT(given.cameras[c].rotation_stddev_deg, 0.0);
    EXPECT_LT(given.cameras[c].rotation_stddev_deg, 0.05);
    EXPECT_LT(rot_given, 4.0 * given.cameras[c].rotation_stddev_deg);
  }
  // A corner with a velocity counts as moved to its frame's time already: given the delays,
  // corners moved by the true velocities come out as without a shutter.
  std::vector<ViewObservation> moved = rig.views;
  FillCornerVelocities(rig.after, kFps, &moved);
  for (ViewObservation& v : moved) MoveToFrameTime(rig.delay_s[v.camera], &v);
  const ExtrinsicsResult both = CalibrateExtrinsics(board, Intrinsics(rig.cameras), moved, o);
  double rot_both, pos_both;
  RelativeErrors(both, rig.cameras, &rot_both, &pos_both);
  std::printf("[rolling] moved by the true velocities: %.3f° / %.2f mm\n", rot_both, pos_both);
  EXPECT_LT(rot_both, 0.05);
  // Bad options.
  ExtrinsicsOptions bad;
  bad.line_delays_s = {30e-6};
  EXPECT_THROW(CalibrateExtrinsics(board, Intrinsics(rig.cameras), rig.views, bad), Error);
}

}  // namespace
}  // namespace kt::calib
