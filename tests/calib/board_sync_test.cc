// Unit tests of calibration-footage timing: FootageTiming's frame maps, ResampleViews (board
// views moved to reference instants) and EstimateBoardOffsets (offsets from the board alone).
#include "kinetrace/calib/board_sync.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <iostream>
#include <map>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "calib_synthetic.h"
#include "kinetrace/calib/footage_timing.h"
#include "kinetrace/core/error.h"

namespace kt::calib {
namespace {

using testing::BoardPoseFn;
using testing::CameraClock;
using testing::FaceUp;
using testing::FilmBoard;
using testing::Observe;
using testing::OriginFor;
using testing::RigCameras;
using testing::SyntheticBoard;
using testing::Ypr;

constexpr double kPi = 3.14159265358979323846;
constexpr double kFps = 30.0;

// Board x → world −Z, board y → world −Y, board z → world −X: the printed side facing +X, i.e.
// camera A of RigCameras() (at (3, 2, 0)), the board's y down the image.
Eigen::Matrix3d FacePlusX() {
  Eigen::Matrix3d F;
  F.col(0) = Eigen::Vector3d(0, 0, -1);
  F.col(1) = Eigen::Vector3d(0, -1, 0);
  F.col(2) = Eigen::Vector3d(-1, 0, 0);
  return F;
}

// In front of camera A: the centre on a slow circle (radius 0.25 m, 0.8 rad/s) about the
// volume's centre, turning slowly (≤ 0.3 rad) about the facing pose.
void SlowCirclePose(const Board& board, double t, Eigen::Matrix3d* R, Eigen::Vector3d* origin) {
  const Eigen::Vector3d centre(0.0, 1.0 + 0.25 * std::sin(0.8 * t), 0.25 * std::cos(0.8 * t));
  *R = Ypr(0.2 * std::sin(0.6 * t), 0.15 * std::sin(0.9 * t + 1.0), 0.3 * std::sin(0.5 * t + 0.3)) *
       FacePlusX();
  *origin = OriginFor(board, *R, centre);
}

// Waved irregularly low in the middle of the volume, printed side up so that all four rig
// cameras (60–68° from the board's normal) see it most of the time: sums of sines of
// incommensurate frequencies for the centre (±0.45 m across, ±0.12 m up) and for yaw (free),
// pitch and roll (tilts ≤ 0.21 rad).
void WavedPose(const Board& board, double t, Eigen::Matrix3d* R, Eigen::Vector3d* origin) {
  const Eigen::Vector3d centre(0.30 * std::sin(0.71 * t + 0.3) + 0.15 * std::sin(1.93 * t),
                               0.45 + 0.12 * std::sin(1.37 * t + 1.0),
                               0.30 * std::sin(0.83 * t + 2.0) + 0.15 * std::sin(2.27 * t + 0.5));
  const double yaw = 1.4 * std::sin(0.37 * t) + 0.7 * std::sin(1.13 * t + 0.4);
  const double pitch = 0.14 * std::sin(1.51 * t + 0.2) + 0.07 * std::sin(2.93 * t);
  const double roll = 0.14 * std::sin(1.19 * t + 1.3) + 0.07 * std::sin(3.11 * t + 0.7);
  *R = Ypr(yaw, pitch, roll) * FaceUp();
  *origin = OriginFor(board, *R, centre);
}

// As WavedPose but exactly periodic: every frequency a multiple of π rad/s (period 2 s).
void PeriodicPose(const Board& board, double t, Eigen::Matrix3d* R, Eigen::Vector3d* origin) {
  const double w = kPi;
  const Eigen::Vector3d centre(0.30 * std::sin(w * t + 0.3) + 0.12 * std::sin(2 * w * t),
                               0.45 + 0.10 * std::sin(3 * w * t + 1.0),
                               0.30 * std::sin(w * t + 2.0) + 0.12 * std::sin(2 * w * t + 0.5));
  const double yaw = 1.0 * std::sin(w * t) + 0.4 * std::sin(2 * w * t + 0.4);
  const double pitch = 0.14 * std::sin(w * t + 0.2) + 0.05 * std::sin(3 * w * t);
  const double roll = 0.14 * std::sin(2 * w * t + 1.3);
  *R = Ypr(yaw, pitch, roll) * FaceUp();
  *origin = OriginFor(board, *R, centre);
}

// The exact (noise-free) image of every board corner at time t: id → pixel (corners behind the
// camera left out).
std::map<int, Eigen::Vector2d> ExactCorners(const Board& board, const Camera& cam,
                                            const BoardPoseFn& pose, double t) {
  Eigen::Matrix3d R;
  Eigen::Vector3d origin;
  pose(t, &R, &origin);
  std::map<int, Eigen::Vector2d> out;
  for (const Board::Corner& c : board.Corners()) {
    const auto px = cam.Project(R * c.position + origin);
    if (px) out.emplace(c.id, *px);
  }
  return out;
}

Error::Kind KindOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.kind();
  }
  return Error::Kind::kInternal;  // nothing thrown: never the expected kind below
}

// ---------------------------------------------------------------------------------------------
// FootageTiming

TEST(FootageTiming, FrameAtAndReferenceFrameOfAreInverse) {
  const std::vector<FootageTiming> timings = {
      {0, 0.0, 1.0}, {-37, -0.0033, 1.0003}, {21, 0.012, 0.999}, {-75, -0.016, 1.0}};
  for (const FootageTiming& tm : timings) {
    for (double k : {-40.0, 0.0, 0.37, 17.0, 599.5, 12345.0}) {
      // ReferenceFrameOf is fps · t(k), t(k) from the model written out here independently.
      const double t = (k / tm.rate_ratio - tm.frame_offset) / kFps + tm.time_offset_s;
      EXPECT_NEAR(tm.ReferenceFrameOf(k, kFps), kFps * t, 1e-9) << tm.frame_offset << " " << k;
      // FrameAt undoes it (round-off only: 1e-9 frame).
      EXPECT_NEAR(tm.FrameAt(tm.ReferenceFrameOf(k, kFps), kFps), k, 1e-9);
      EXPECT_NEAR(tm.ReferenceFrameOf(tm.FrameAt(k, kFps), kFps), k, 1e-9);
    }
  }
  // Hand-computed: frame 0 of (−37, −3.3 ms, 1.0003) at 30 fps is exposed at reference frame
  // 37 − 0.099; the identity maps every frame to itself.
  const FootageTiming late{-37, -0.0033, 1.0003};
  EXPECT_NEAR(late.ReferenceFrameOf(0, kFps), 36.901, 1e-12);
  EXPECT_NEAR(late.FrameAt(36.901, kFps), 0.0, 1e-12);
  EXPECT_NEAR(late.FrameAt(100.0, kFps), 1.0003 * (100.0 - 36.901), 1e-12);
  const FootageTiming identity;
  EXPECT_TRUE(identity.IsIdentity());
  EXPECT_EQ(identity.FrameAt(42.0, kFps), 42.0);
  EXPECT_EQ(identity.ReferenceFrameOf(42.0, kFps), 42.0);
  EXPECT_FALSE(late.IsIdentity());
}

TEST(FootageTiming, ResampleViewsReproducesSmoothMotion) {
  const Board board = SyntheticBoard();
  const Camera cam = RigCameras()[0];
  const BoardPoseFn pose = [&](double t, Eigen::Matrix3d* R, Eigen::Vector3d* o) {
    SlowCirclePose(board, t, R, o);
  };
  const FootageTiming timing{-37, -0.0033, 1.0003};
  // The camera's frames 0 … 299, noise-free, each at its own instant t_k = ReferenceFrameOf(k)/fps.
  const int last = 299;
  std::mt19937 rng(1);
  std::vector<ViewObservation> views;
  for (int k = 0; k <= last; ++k) {
    const double t = (k / timing.rate_ratio - timing.frame_offset) / kFps + timing.time_offset_s;
    Eigen::Matrix3d R;
    Eigen::Vector3d o;
    pose(t, &R, &o);
    views.push_back(Observe(board, cam, 3, k, R, o, 0.0, &rng));
    ASSERT_EQ(views.back().corner_ids.size(), board.Corners().size()) << "frame " << k;
  }
  std::vector<int> reference;
  for (int f = 0; f <= 330; f += 6) reference.push_back(f);
  const std::vector<ViewObservation> out = ResampleViews(views, timing, kFps, reference);

  // Expected: a view at every reference frame whose camera position p has the four frames
  // ⌊p⌋ − 1 … ⌊p⌋ + 2 (the cubic); the setup places every other one before frame 0.
  std::vector<int> expected;
  for (int f : reference) {
    const int k0 = static_cast<int>(
        std::floor(timing.rate_ratio * (f - kFps * timing.time_offset_s + timing.frame_offset)));
    if (k0 >= 1 && k0 + 2 <= last) {
      expected.push_back(f);
    } else {
      ASSERT_LT(k0, 0) << "setup: reference frame " << f << " must be cubic or before frame 0";
    }
  }
  ASSERT_EQ(expected.size(), 49u);  // 42, 48, …, 330
  std::vector<int> got;
  for (const ViewObservation& v : out) got.push_back(v.frame);
  ASSERT_EQ(got, expected);

  double max_err = 0.0, max_vel_excess = 0.0;
  for (const ViewObservation& v : out) {
    EXPECT_EQ(v.camera, 3);
    EXPECT_EQ(v.image_width, cam.width());
    EXPECT_EQ(v.image_height, cam.height());
    const double t = v.frame / kFps;
    const auto exact = ExactCorners(board, cam, pose, t);
    // Velocity truth: central difference of exact projections over ±0.1 ms (its own error
    // ≪ 0.01 px/s at these speeds).
    const double h = 1e-4;
    const auto before = ExactCorners(board, cam, pose, t - h);
    const auto after = ExactCorners(board, cam, pose, t + h);
    // Every corner, ids ascending (the whole board is in view at every instant).
    ASSERT_EQ(v.corner_ids.size(), exact.size()) << "frame " << v.frame;
    ASSERT_EQ(v.pixels.size(), v.corner_ids.size());
    ASSERT_EQ(v.velocities_px_s.size(), v.corner_ids.size());
    EXPECT_TRUE(std::is_sorted(v.corner_ids.begin(), v.corner_ids.end()));
    EXPECT_EQ(std::set<int>(v.corner_ids.begin(), v.corner_ids.end()).size(), v.corner_ids.size());
    for (std::size_t i = 0; i < v.corner_ids.size(); ++i) {
      const int id = v.corner_ids[i];
      ASSERT_TRUE(exact.count(id)) << id;
      max_err = std::max(max_err, (v.pixels[i] - exact.at(id)).norm());
      const Eigen::Vector2d vel = (after.at(id) - before.at(id)) / (2 * h);
      const double tol = std::max(0.01 * vel.norm(), 0.5);
      max_vel_excess = std::max(max_vel_excess, (v.velocities_px_s[i] - vel).norm() / tol);
    }
  }
  std::cout << "resample: max corner error " << max_err << " px, max velocity error "
            << max_vel_excess << " of tolerance\n";
  // A cubic through four frames of motion this smooth (≤ ~70 px/s, 30 fps) is exact to ≪ 0.01 px.
  EXPECT_LT(max_err, 0.01);
  // Velocities within 1 % of the speed or 0.5 px/s, whichever is larger.
  EXPECT_LE(max_vel_excess, 1.0);
}

TEST(FootageTiming, ResampleViewsDropsJumpsAndMissingNeighbours) {
  const Board board = SyntheticBoard();
  const Camera cam = RigCameras()[0];
  const BoardPoseFn pose = [&](double t, Eigen::Matrix3d* R, Eigen::Vector3d* o) {
    SlowCirclePose(board, t, R, o);
  };
  // Rate 1, no whole-frame offset, −0.4 frame: reference frame f is at camera position f + 0.4.
  const FootageTiming timing{0, -0.4 / kFps, 1.0};
  ASSERT_EQ(std::floor(timing.FrameAt(99, kFps)), 99.0);
  const int last = 239;
  const int missing = 100;  // no view at all
  const int sparse = 200;   // three corners only
  const int jump_frame = 150;
  const int jumper = 20;  // this corner is 150 px off in frame 150 (extent ≈ 300 px, step 20 %)
  std::mt19937 rng(2);
  std::vector<ViewObservation> views;
  for (int k = 0; k <= last; ++k) {
    if (k == missing) continue;
    Eigen::Matrix3d R;
    Eigen::Vector3d o;
    pose(timing.ReferenceFrameOf(k, kFps) / kFps, &R, &o);
    ViewObservation v = Observe(board, cam, 0, k, R, o, 0.0, &rng);
    ASSERT_EQ(v.corner_ids.size(), board.Corners().size());
    if (k == sparse) {
      v.corner_ids.resize(3);
      v.pixels.resize(3);
    }
    if (k == jump_frame) {
      const auto it = std::find(v.corner_ids.begin(), v.corner_ids.end(), jumper);
      ASSERT_NE(it, v.corner_ids.end());
      v.pixels[it - v.corner_ids.begin()] += Eigen::Vector2d(150, 0);
    }
    views.push_back(std::move(v));
  }
  std::vector<int> reference = {-5};
  for (int f = 1; f <= last + 1; ++f) reference.push_back(f);
  const std::vector<ViewObservation> out = ResampleViews(views, timing, kFps, reference);
  std::map<int, const ViewObservation*> by_frame;
  for (const ViewObservation& v : out) by_frame[v.frame] = &v;

  // Before the first frame, at the last (no frame after it), after the last, with frame 100
  // missing at ⌊p⌋ (f = 100) or ⌊p⌋ + 1 (f = 99), and where only 3 < min_corners corners are
  // shared (f = 199, 200): no view.
  const std::set<int> absent = {-5, last, last + 1, missing - 1, missing, sparse - 1, sparse};
  for (int f : absent) EXPECT_EQ(by_frame.count(f), 0u) << "reference frame " << f;
  // Frames whose cubic would reach into a gap (the linear fallback applies, which keeps only
  // corners that hardly move: no presence asserted).
  const std::set<int> near_gap = {missing - 2, missing + 1, sparse - 2, sparse + 1, last - 1};
  const std::set<int> jump_steps = {jump_frame - 1, jump_frame};  // ⌊p⌋ → ⌊p⌋ + 1 crosses it
  // The jumping corner's cubic would reach the jump: linear fallback for it.
  const std::set<int> jump_sides = {jump_frame - 2, jump_frame + 1};
  double max_err = 0.0;
  for (int f = 1; f <= last + 1; ++f) {
    if (absent.count(f)) continue;
    const auto it = by_frame.find(f);
    const std::size_t all = board.Corners().size();
    if (!near_gap.count(f)) {
      // All four neighbours present: the view is there, with every corner except the jumping
      // one where its step crosses the jump (and, beside the jump, possibly where it falls back
      // to the linear rule).
      ASSERT_NE(it, by_frame.end()) << "reference frame " << f;
      const std::size_t n = it->second->corner_ids.size();
      if (jump_steps.count(f)) {
        EXPECT_EQ(n, all - 1) << "reference frame " << f;
      } else if (jump_sides.count(f)) {
        EXPECT_GE(n, all - 1) << "reference frame " << f;
      } else {
        EXPECT_EQ(n, all) << "reference frame " << f;
      }
    }
    if (it == by_frame.end()) continue;
    const ViewObservation& v = *it->second;
    const bool has_jumper =
        std::find(v.corner_ids.begin(), v.corner_ids.end(), jumper) != v.corner_ids.end();
    if (jump_steps.count(f)) {
      EXPECT_FALSE(has_jumper) << "reference frame " << f;
    }
    // Whatever is kept is the true motion, not pulled by the jump or a gap: by the cubic
    // ≪ 0.01 px; by the linear fallback (taken only where the step is ≤ 0.2 px / min(u, 1 − u),
    // here ≤ 0.5 px) ≪ 0.25 px; a pixel pulled by the 150 px jump would be off by tens of px.
    const auto exact = ExactCorners(board, cam, pose, f / kFps);
    for (std::size_t i = 0; i < v.corner_ids.size(); ++i) {
      const int id = v.corner_ids[i];
      const bool linear = near_gap.count(f) || (jump_sides.count(f) && id == jumper);
      const double err = (v.pixels[i] - exact.at(id)).norm();
      EXPECT_LT(err, linear ? 0.25 : 0.01) << "reference frame " << f << " corner " << id;
      max_err = std::max(max_err, err);
    }
  }
  std::cout << "resample with gaps: " << out.size() << " views, max corner error " << max_err
            << " px\n";
}

// ---------------------------------------------------------------------------------------------
// EstimateBoardOffsets

TEST(BoardOffsets, RecoverFrameOffsetsSubFrameAndRate) {
  const auto t0 = std::chrono::steady_clock::now();
  const Board board = SyntheticBoard();
  const std::vector<Camera> cams = RigCameras();
  const std::vector<CameraClock> clocks = {{0.0, 1.0}, {1.23, 1.0}, {-0.71, 1.0}, {2.5, 1.0003}};
  const int frames0 = 600;  // 20 s at 30 fps
  const double end_s = clocks[0].At(frames0 - 1);
  const BoardPoseFn pose = [&](double t, Eigen::Matrix3d* R, Eigen::Vector3d* o) {
    WavedPose(board, t, R, o);
  };
  const auto views = FilmBoard(board, cams, clocks, end_s, pose, 0.1, 7);
  for (std::size_t c = 0; c < cams.size(); ++c) {
    int own = 0;  // the camera's frames
    while (clocks[c].At(own) <= end_s + 1e-9) ++own;
    std::cout << "camera " << cams[c].name() << ": " << views[c].size() << " of " << own
              << " frames with a view\n";
    // Setup check: each camera sees the board in most of its frames.
    ASSERT_GE(views[c].size(), 0.6 * own) << cams[c].name();
  }
  BoardOffsetOptions o;
  o.fps = kFps;
  const std::vector<BoardOffset> r = EstimateBoardOffsets(board, cams, views, o);
  const double runtime_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(r.size(), cams.size());
  EXPECT_EQ(r[0].status, BoardOffsetStatus::kReference);
  EXPECT_EQ(r[0].frame_offset, 0);
  EXPECT_EQ(r[0].time_offset_s, 0.0);
  EXPECT_EQ(r[0].rate_ratio, 1.0);
  for (std::size_t c = 0; c < cams.size(); ++c) {
    EXPECT_EQ(r[c].name, cams[c].name());
    std::cout << r[c].message << "\n";
  }
  for (std::size_t c = 1; c < cams.size(); ++c) {
    EXPECT_EQ(r[c].status, BoardOffsetStatus::kFound) << r[c].message;
    // The reported time offset is the sub-frame rest: within half a frame.
    EXPECT_LE(std::abs(r[c].time_offset_s), 0.5 / kFps + 1e-9) << r[c].message;
    // Exposure times of the camera's frames under the estimate against the truth
    // start_c + k / (fps · r_c), over the frames it has: within 0.5 ms (1.5 % of a frame; the
    // noise-free estimate is within 0.12 ms, and the fits' own standard errors at 0.1 px noise
    // are ≈ 0.1–0.45 ms).
    const FootageTiming est{r[c].frame_offset, r[c].time_offset_s, r[c].rate_ratio};
    double max_ms = 0.0;
    for (const ViewObservation& v : views[c]) {
      const double err = est.ReferenceFrameOf(v.frame, kFps) / kFps - clocks[c].At(v.frame);
      max_ms = std::max(max_ms, 1e3 * std::abs(err));
    }
    const double frame0_ms = 1e3 * (est.ReferenceFrameOf(0, kFps) / kFps - clocks[c].At(0));
    const double rate_ppm = 1e6 * (r[c].rate_ratio - clocks[c].rate);
    std::cout << "camera " << cams[c].name() << ": frame_offset " << r[c].frame_offset
              << ", time_offset " << 1e3 * r[c].time_offset_s << " ms, rate " << r[c].rate_ratio
              << (r[c].rate_fitted ? " (fitted)" : "") << ", frame-0 time error " << frame0_ms
              << " ms, max time error " << max_ms << " ms, rate error " << rate_ppm << " ppm ("
              << r[c].windows << " windows, se " << 1e3 * r[c].time_offset_se_s << " ms, "
              << r[c].rate_se_ppm << " ppm, placed against " << r[c].placed_against << ")\n";
    RecordProperty("frame0_error_ms_" + cams[c].name(), std::to_string(frame0_ms));
    RecordProperty("max_time_error_ms_" + cams[c].name(), std::to_string(max_ms));
    RecordProperty("rate_error_ppm_" + cams[c].name(), std::to_string(rate_ppm));
    EXPECT_LT(max_ms, 0.5) << cams[c].name();
    if (clocks[c].rate == 1.0) {
      // With rate 1, t(k) = k/fps + start: off = round(−start·fps), τ = start + off/fps.
      EXPECT_EQ(r[c].frame_offset, static_cast<int>(std::lround(-clocks[c].start_s * kFps)))
          << cams[c].name();
    }
  }
  // Camera D's clock runs 300 ppm fast: the rate is fitted, within 50 ppm.
  EXPECT_TRUE(r[3].rate_fitted);
  EXPECT_NEAR(r[3].rate_ratio, 1.0003, 50e-6);
  std::cout << "runtime " << runtime_s << " s\n";
}

TEST(BoardOffsets, PeriodicMotionIsAmbiguous) {
  const Board board = SyntheticBoard();
  const std::vector<Camera> all = RigCameras();
  const std::vector<Camera> cams = {all[0], all[1]};
  // Camera B starts 0.4 s late: true offset −12 frames; the motion repeats every 60 frames.
  const std::vector<CameraClock> clocks = {{0.0, 1.0}, {0.4, 1.0}};
  const int truth = -12, period = 60;
  const BoardPoseFn pose = [&](double t, Eigen::Matrix3d* R, Eigen::Vector3d* o) {
    PeriodicPose(board, t, R, o);
  };
  const auto views = FilmBoard(board, cams, clocks, 12.0, pose, 0.1, 11);
  for (const auto& v : views) ASSERT_GE(v.size(), 200u);
  BoardOffsetOptions o;
  o.fps = kFps;
  o.max_offset_s = 5.0;
  const std::vector<BoardOffset> r = EstimateBoardOffsets(board, cams, views, o);
  ASSERT_EQ(r.size(), 2u);
  std::cout << r[1].message << "\n";
  // Never a confident wrong answer.
  if (r[1].status == BoardOffsetStatus::kFound) {
    EXPECT_EQ(r[1].frame_offset, truth) << r[1].message;
  }
  EXPECT_EQ(r[1].status, BoardOffsetStatus::kAmbiguous) << r[1].message;
  // The rivals are the true offset and offsets whole periods from it (the poses repeat exactly
  // there, and one frame beside them the board has moved by a frame's motion).
  ASSERT_GE(r[1].rivals.size(), 2u) << r[1].message;
  EXPECT_EQ(r[1].rivals[0], r[1].frame_offset);
  bool has_truth = false, has_neighbour = false;
  for (int d : r[1].rivals) {
    EXPECT_EQ(((d - truth) % period + period) % period, 0) << "rival " << d;
    has_truth |= d == truth;
    has_neighbour |= d == truth + period || d == truth - period;
  }
  EXPECT_TRUE(has_truth) << r[1].message;
  EXPECT_TRUE(has_neighbour) << r[1].message;
}

TEST(BoardOffsets, NoSharedViewsIsNoOverlap) {
  const Board board = SyntheticBoard();
  const std::vector<Camera> all = RigCameras();
  const std::vector<Camera> cams = {all[0], all[1]};
  const BoardPoseFn pose = [&](double t, Eigen::Matrix3d* R, Eigen::Vector3d* o) {
    WavedPose(board, t, R, o);
  };
  BoardOffsetOptions o;
  o.fps = kFps;
  o.max_offset_s = 10.0;
  auto views = FilmBoard(board, cams, {{0.0, 1.0}, {0.0, 1.0}}, 20.0, pose, 0.1, 3);
  // A sees the board only in its first 3 s, B only after its 15 s: at every candidate offset
  // (±10 s) their views are more than 2 s apart.
  std::erase_if(views[0], [](const ViewObservation& v) { return v.frame > 90; });
  std::erase_if(views[1], [](const ViewObservation& v) { return v.frame < 450; });
  ASSERT_GE(views[0].size(), 40u);
  ASSERT_GE(views[1].size(), 80u);
  for (const auto& v : {views, std::vector<std::vector<ViewObservation>>{views[0], {}}}) {
    const std::vector<BoardOffset> r = EstimateBoardOffsets(board, cams, v, o);
    ASSERT_EQ(r.size(), 2u);
    EXPECT_EQ(r[0].status, BoardOffsetStatus::kReference);
    EXPECT_EQ(r[1].status, BoardOffsetStatus::kNoOverlap) << r[1].message;
    // The message starts with the camera's name.
    EXPECT_TRUE(r[1].message.starts_with(cams[1].name() + " ")) << r[1].message;
  }

  // Usage errors.
  EXPECT_EQ(KindOf([&] { EstimateBoardOffsets(board, cams, {views[0]}, o); }), Error::Kind::kUsage);
  for (double fps : {0.0, -30.0}) {
    BoardOffsetOptions bad = o;
    bad.fps = fps;
    EXPECT_EQ(KindOf([&] { EstimateBoardOffsets(board, cams, views, bad); }), Error::Kind::kUsage)
        << fps;
  }
  {
    BoardOffsetOptions bad = o;
    bad.max_offset_s = 0.0;
    EXPECT_EQ(KindOf([&] { EstimateBoardOffsets(board, cams, views, bad); }), Error::Kind::kUsage);
  }
  for (int ref : {-1, 2}) {
    BoardOffsetOptions bad = o;
    bad.reference = ref;
    EXPECT_EQ(KindOf([&] { EstimateBoardOffsets(board, cams, views, bad); }), Error::Kind::kUsage)
        << ref;
  }
}

TEST(BoardOffsets, StaticBoardIsInsufficient) {
  const Board board = SyntheticBoard();
  const std::vector<Camera> all = RigCameras();
  const std::vector<Camera> cams = {all[0], all[1]};
  // The board lies still (tilted towards both cameras): every offset agrees equally.
  const BoardPoseFn pose = [&](double, Eigen::Matrix3d* R, Eigen::Vector3d* o) {
    *R = Ypr(0.4, 0.1, -0.1) * FaceUp();
    *o = OriginFor(board, *R, Eigen::Vector3d(0.1, 0.45, 0.1));
  };
  const auto views = FilmBoard(board, cams, {{0.0, 1.0}, {0.7, 1.0}}, 10.0, pose, 0.1, 5);
  for (const auto& v : views) ASSERT_GE(v.size(), 200u);
  BoardOffsetOptions o;
  o.fps = kFps;
  o.max_offset_s = 5.0;
  const std::vector<BoardOffset> r = EstimateBoardOffsets(board, cams, views, o);
  ASSERT_EQ(r.size(), 2u);
  std::cout << r[1].message << "\n";
  EXPECT_NE(r[1].status, BoardOffsetStatus::kFound) << r[1].message;
  EXPECT_EQ(r[1].status, BoardOffsetStatus::kInsufficient) << r[1].message;
}

}  // namespace
}  // namespace kt::calib
