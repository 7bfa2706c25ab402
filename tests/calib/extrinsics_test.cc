#include "kinetrace/calib/extrinsics.h"

#include "calib_synthetic.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/caliscope.h"
#include "kinetrace/core/io/file_util.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <sstream>

namespace kt::calib {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

double AngleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const double c = std::clamp(((a * b.transpose()).trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) / kDeg;
}

// Observations of the board moving through the 4 m × 3 m volume (world Y up), plus — at frame
// 999 — the board lying face up on the floor with its origin at the world origin, x along world
// X and y along world Z.
std::vector<ViewObservation> RigViews(const Board& board, const std::vector<Camera>& cams,
                                      int frames, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<ViewObservation> views;
  for (int f = 0; f < frames; ++f) {
    const Eigen::Vector3d centre(2.0 * u(rng), 1.15 + 0.65 * u(rng), 1.5 * u(rng));
    // Front (−z_board) toward a random azimuth, tilted ±20°, rolled ±30°.
    const double yaw = 180.0 * kDeg * u(rng);
    const Eigen::Matrix3d R = testing::Ypr(yaw, 20 * kDeg * u(rng), 30 * kDeg * u(rng));
    const Eigen::Vector3d t =
        centre - R * Eigen::Vector3d(board.Width() / 2, board.Height() / 2, 0);
    for (std::size_t c = 0; c < cams.size(); ++c) {
      ViewObservation v = testing::Observe(board, cams[c], static_cast<int>(c), f, R, t, 0.2, &rng);
      if (v.corner_ids.size() >= 8) views.push_back(std::move(v));
    }
  }
  Eigen::Matrix3d floor;
  floor << 1, 0, 0, 0, 0, -1, 0, 1, 0;  // board x → X, board y → Z, board z → −Y
  for (std::size_t c = 0; c < cams.size(); ++c) {
    ViewObservation v = testing::Observe(board, cams[c], static_cast<int>(c), 999, floor,
                                         Eigen::Vector3d::Zero(), 0.2, &rng);
    EXPECT_GE(v.corner_ids.size(), 30u) << "camera " << c << " must see the floor board";
    views.push_back(std::move(v));
  }
  return views;
}

std::vector<Camera> WithoutPoses(std::vector<Camera> cams) {
  for (Camera& c : cams) {
    c.set_pose(testing::Ypr(0.3, 0.2, 0.1), Eigen::Vector3d(1, 2, 3));  // must be ignored
  }
  return cams;
}

// Camera c relative to camera 0 (X_c = R·X_0 + t).
void Relative(const Camera& c, const Camera& c0, Eigen::Matrix3d* R, Eigen::Vector3d* centre) {
  *R = c.rotation() * c0.rotation().transpose();
  *centre = c0.rotation() * (c.Centre() - c0.Centre());
}

void ExpectRelativeAccuracy(const ExtrinsicsResult& r, const std::vector<Camera>& truth,
                            const char* label) {
  for (std::size_t c = 1; c < truth.size(); ++c) {
    Eigen::Matrix3d R, R_true;
    Eigen::Vector3d C, C_true;
    Relative(r.rig.camera(c), r.rig.camera(0), &R, &C);
    Relative(truth[c], truth[0], &R_true, &C_true);
    const Eigen::Vector3d err_mm = 1000.0 * (C - C_true);
    const double rot = AngleDeg(R, R_true);
    std::printf(
        "[%s] camera %s: rotation error %.4f° (σ %.4f°), position error %.3f mm "
        "(σ %.3f %.3f %.3f mm), rms %.3f px, %d views\n",
        label, truth[c].name().c_str(), rot, r.cameras[c].rotation_stddev_deg, err_mm.norm(),
        r.cameras[c].position_stddev_mm.x(), r.cameras[c].position_stddev_mm.y(),
        r.cameras[c].position_stddev_mm.z(), r.cameras[c].rms_px, r.cameras[c].views);
    EXPECT_LT(rot, 0.05) << truth[c].name();
    EXPECT_LT(err_mm.norm(), 1.0) << truth[c].name();
    EXPECT_LT(rot, 4.0 * r.cameras[c].rotation_stddev_deg + 1e-3) << truth[c].name();
    EXPECT_GT(r.cameras[c].rotation_stddev_deg, 1e-4);
    EXPECT_LT(r.cameras[c].rotation_stddev_deg, 0.05);
  }
}

TEST(CalibrateExtrinsics, SyntheticRingOfFourCameras) {
  const Board board = testing::SyntheticBoard();
  const std::vector<Camera> truth = testing::RigCameras();
  const auto views = RigViews(board, truth, 150, 11);
  ExtrinsicsOptions o;
  const auto t0 = std::chrono::steady_clock::now();
  const ExtrinsicsResult r = CalibrateExtrinsics(board, WithoutPoses(truth), views, o);
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  std::printf(
      "[ring] %zu views, %d observations, rms %.4f px (initial %.4f), %d rejected, "
      "%.0f ms\n",
      views.size(), r.observations, r.rms_px, r.initial_rms_px, r.rejected, ms);
  EXPECT_TRUE(r.verdict.ok) << (r.verdict.reasons.empty() ? "" : r.verdict.reasons[0]);
  EXPECT_NEAR(r.rms_px / std::sqrt(2.0), 0.2, 0.02);
  EXPECT_EQ(r.rejected, 0);
  // The world is camera 0's frame.
  EXPECT_LT((r.rig.camera(0).rotation() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  EXPECT_LT(r.rig.camera(0).translation().norm(), 1e-12);
  ExpectRelativeAccuracy(r, truth, "ring");
  // Ring graph: opposite cameras never see the printed side together.
  std::map<std::pair<int, int>, int> edges;
  for (const auto& e : r.graph) edges[{e.camera_a, e.camera_b}] = e.shared_frames;
  EXPECT_GT(edges[std::make_pair(0, 1)], 10);
  EXPECT_GT(edges[std::make_pair(1, 2)], 10);
  EXPECT_GT(edges[std::make_pair(2, 3)], 10);
  EXPECT_GT(edges[std::make_pair(0, 3)], 10);

  // Threads change nothing (beyond rounding).
  ExtrinsicsOptions o2 = o;
  o2.threads = 2;
  const ExtrinsicsResult r2 = CalibrateExtrinsics(board, WithoutPoses(truth), views, o2);
  double max_diff = 0.0;
  for (std::size_t c = 0; c < truth.size(); ++c) {
    max_diff = std::max(
        max_diff, (r.rig.camera(c).rotation() - r2.rig.camera(c).rotation()).cwiseAbs().maxCoeff());
    max_diff = std::max(
        max_diff,
        (r.rig.camera(c).translation() - r2.rig.camera(c).translation()).cwiseAbs().maxCoeff());
  }
  std::printf("[ring] 1 vs 2 threads: max difference %.3g\n", max_diff);
  EXPECT_LE(max_diff, 1e-9);
}

TEST(CalibrateExtrinsics, BitwiseReproducibleOnAnyThreadAndHeapLayout) {
  // One Ceres thread: the same views give the same bits on the calling thread and on other
  // threads with fragmented heaps, in a world frame from a board pose, with intrinsics refined
  // (every parameter block free) and a gross outlier (rejection rounds).
  const Board board = testing::SyntheticBoard();
  const std::vector<Camera> truth = testing::RigCameras();
  auto views = RigViews(board, truth, 60, 5);
  views[7].pixels[3] += Eigen::Vector2d(12.0, 5.0);
  ExtrinsicsOptions o;
  o.world = ExtrinsicsOptions::WorldFrame::kBoardFloorYUp;
  o.world_frame = 999;
  o.refine_intrinsics = true;
  auto run = [&] {
    const ExtrinsicsResult r = CalibrateExtrinsics(board, WithoutPoses(truth), views, o);
    std::vector<std::uint64_t> bits;
    for (const Camera& c : r.rig.cameras()) testing::AppendCameraBits(&bits, c);
    for (const ExtrinsicsCameraReport& c : r.cameras) {
      testing::AppendBits(&bits, {c.rms_px, c.rotation_stddev_deg, c.position_stddev_mm.x(),
                                  c.position_stddev_mm.y(), c.position_stddev_mm.z(),
                                  static_cast<double>(c.observations)});
    }
    for (const BoardPose& p : r.board_poses) {
      for (int k = 0; k < 9; ++k) testing::AppendBits(&bits, {p.rotation(k)});
      for (int k = 0; k < 3; ++k) testing::AppendBits(&bits, {p.translation(k)});
    }
    testing::AppendBits(&bits, {r.rms_px, r.initial_rms_px, static_cast<double>(r.rejected)});
    return bits;
  };
  const std::vector<std::uint64_t> reference = run();
  ASSERT_GT(reference.size(), 500u);
  EXPECT_EQ(run(), reference);
  EXPECT_EQ(testing::OnOtherThreadWithFragmentedHeap(run), reference);
  EXPECT_EQ(testing::OnOtherThreadWithFragmentedHeap(run), reference);
}

TEST(CalibrateExtrinsics, ChainAndFloorWorldFrame) {
  const Board board = testing::SyntheticBoard();
  const std::vector<Camera> truth = testing::RigCameras();
  auto all = RigViews(board, truth, 150, 23);
  // Camera D (3) keeps only the frames it shares with C (2), none with A (0) or B (1): a chain
  // A–B–C–D (D is three edges from the reference camera A).
  std::map<int, std::vector<int>> seen;
  for (const auto& v : all) seen[v.frame].push_back(v.camera);
  std::vector<ViewObservation> views;
  for (auto& v : all) {
    const auto& cams = seen[v.frame];
    const bool has_ab = std::find(cams.begin(), cams.end(), 0) != cams.end() ||
                        std::find(cams.begin(), cams.end(), 1) != cams.end();
    if (v.camera == 3 && has_ab && v.frame != 999) continue;
    views.push_back(v);
  }
  // Without the floor frame D is linked to C only.
  std::vector<ViewObservation> no_floor;
  for (const auto& v : views) {
    if (v.frame != 999) no_floor.push_back(v);
  }
  const ExtrinsicsResult chain = CalibrateExtrinsics(board, WithoutPoses(truth), no_floor, {});
  for (const auto& e : chain.graph) {
    EXPECT_FALSE(e.camera_b == 3 && e.camera_a != 2) << e.camera_a << "–" << e.camera_b;
    if (e.camera_a == 2 && e.camera_b == 3) {
      EXPECT_TRUE(e.in_spanning_tree);
      EXPECT_GT(e.shared_frames, 10);
    }
  }
  ExpectRelativeAccuracy(chain, truth, "chain");

  // World frame from the floor board: the true world.
  ExtrinsicsOptions o;
  o.world = ExtrinsicsOptions::WorldFrame::kBoardFloorYUp;
  o.world_frame = 999;
  const ExtrinsicsResult r = CalibrateExtrinsics(board, WithoutPoses(truth), views, o);
  for (std::size_t c = 0; c < truth.size(); ++c) {
    const double rot = AngleDeg(r.rig.camera(c).rotation(), truth[c].rotation());
    const double pos = 1000.0 * (r.rig.camera(c).Centre() - truth[c].Centre()).norm();
    std::printf("[floor world] camera %s: rotation error %.4f°, centre error %.3f mm\n",
                truth[c].name().c_str(), rot, pos);
    EXPECT_LT(rot, 0.05);
    EXPECT_LT(pos, 3.0);
  }
  ASSERT_FALSE(r.board_poses.empty());
  EXPECT_EQ(r.board_poses.back().frame, 999);
  Eigen::Matrix3d floor_in_world;  // board 999 in the Y-up floor world: X = x, Y = −z, Z = y
  floor_in_world << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  EXPECT_LT((r.board_poses.back().rotation - floor_in_world).norm(), 1e-9);
  EXPECT_LT(r.board_poses.back().translation.norm(), 1e-9);
}

TEST(CalibrateExtrinsics, Errors) {
  const Board board = testing::SyntheticBoard();
  const std::vector<Camera> truth = testing::RigCameras();
  const auto views = RigViews(board, truth, 40, 5);
  auto expect_error = [&](const std::vector<ViewObservation>& v, const std::string& text) {
    try {
      CalibrateExtrinsics(board, truth, v, {});
      ADD_FAILURE() << "no error, expected: " << text;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
    }
  };
  std::vector<ViewObservation> no_d, lonely_d, small;
  for (auto v : views) {
    if (v.camera != 3) no_d.push_back(v);
    if (v.camera == 3) v.frame += 100000;
    lonely_d.push_back(v);
  }
  expect_error(no_d, "camera D never sees the board");
  expect_error(lonely_d, "camera D is not connected to reference camera A");
  small = views;
  for (auto& v : small) {
    if (v.camera == 1) {
      v.image_width = 640;
      v.image_height = 480;
    }
  }
  expect_error(small, "camera B, frame");
  expect_error(small, "640×480 image but the camera is 1280×720");
}

// caliscope's real 4-camera rig: extrinsics from its 2-D ChArUco observations with its
// intrinsics fixed, then triangulated board corners against the true board distances.
TEST(CalibrateExtrinsics, CaliscopeRig) {
  const std::string dir = kt::testing::SharedData("camera/caliscope_4cam_charuco/");
  const Rig caliscope = ReadCaliscopeCameras(dir + "camera_array.toml");
  ASSERT_EQ(caliscope.size(), 4u);
  // charuco.toml: 4 columns × 5 rows, square_size_override_cm = 5.4, aruco_scale = 0.75.
  Board board = CharucoBoard(5, 4, 0.054, 0.75 * 0.054, "DICT_4X4_1000");
  std::map<int, Eigen::Vector3d> corner_pos;
  for (const auto& c : board.Corners()) corner_pos[c.id] = c.position;

  const std::string csv = ReadFileToString(dir + "xy_CHARUCO.csv");
  std::istringstream in(csv);
  std::string line;
  std::getline(in, line);
  ASSERT_EQ(line.rfind("sync_index,cam_id,object_id,keypoint_id,img_loc_x,img_loc_y,obj_loc_x,"
                       "obj_loc_y",
                       0),
            0u);
  std::map<std::pair<int, int>, ViewObservation> by_key;  // (frame, camera)
  int rows = 0;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    std::vector<std::string> f;
    std::stringstream ls(line);
    for (std::string cell; std::getline(ls, cell, ',');) f.push_back(cell);
    ASSERT_GE(f.size(), 8u) << line;
    const int frame = std::stoi(f[0]);
    const auto cam = caliscope.IndexOf("cam_" + f[1]);
    ASSERT_TRUE(cam.has_value()) << line;
    const int id = std::stoi(f[3]);
    ASSERT_TRUE(corner_pos.count(id)) << line;
    // The board geometry agrees with the file's object coordinates.
    EXPECT_NEAR(corner_pos[id].x(), std::stod(f[6]), 1e-9) << line;
    EXPECT_NEAR(corner_pos[id].y(), std::stod(f[7]), 1e-9) << line;
    ViewObservation& v = by_key[{frame, static_cast<int>(*cam)}];
    v.frame = frame;
    v.camera = static_cast<int>(*cam);
    v.corner_ids.push_back(id);
    v.pixels.emplace_back(std::stod(f[4]), std::stod(f[5]));
    ++rows;
  }
  EXPECT_EQ(rows, 2175);
  std::vector<ViewObservation> views;
  for (auto& [key, v] : by_key) views.push_back(std::move(v));

  ExtrinsicsOptions o;
  o.min_corners_per_view = 4;
  o.max_rms_px = 1.5;
  const auto t0 = std::chrono::steady_clock::now();
  const ExtrinsicsResult r = CalibrateExtrinsics(board, caliscope.cameras(), views, o);
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  std::printf(
      "[caliscope] %zu views, %d observations, %d rejected, rms %.3f px (initial %.3f), "
      "%.0f ms\n",
      views.size(), r.observations, r.rejected, r.rms_px, r.initial_rms_px, ms);
  for (std::size_t c = 0; c < 4; ++c) {
    Eigen::Matrix3d R, R_ref;
    Eigen::Vector3d C, C_ref;
    Relative(r.rig.camera(c), r.rig.camera(0), &R, &C);
    Relative(caliscope.camera(c), caliscope.camera(0), &R_ref, &C_ref);
    std::printf(
        "[caliscope] %s: rms %.3f px, %d views; vs caliscope: rotation %.3f°, position "
        "%.2f mm (σ rot %.3f°, pos %.2f %.2f %.2f mm)\n",
        r.cameras[c].name.c_str(), r.cameras[c].rms_px, r.cameras[c].views, AngleDeg(R, R_ref),
        1000.0 * (C - C_ref).norm(), r.cameras[c].rotation_stddev_deg,
        r.cameras[c].position_stddev_mm.x(), r.cameras[c].position_stddev_mm.y(),
        r.cameras[c].position_stddev_mm.z());
  }
  EXPECT_LT(r.rms_px, 1.5);
  EXPECT_TRUE(r.verdict.ok) << (r.verdict.reasons.empty() ? "" : r.verdict.reasons[0]);

  // Triangulate every corner seen by ≥ 2 cameras in a frame; compare intra-frame distances.
  auto distance_rms = [&](const Rig& rig) {
    std::map<int,
             std::map<int, std::pair<std::vector<const Camera*>, std::vector<Eigen::Vector2d>>>>
        obs;  // frame → id → cameras, pixels
    for (const auto& v : views) {
      for (std::size_t i = 0; i < v.corner_ids.size(); ++i) {
        auto& entry = obs[v.frame][v.corner_ids[i]];
        entry.first.push_back(&rig.camera(v.camera));
        entry.second.push_back(v.pixels[i]);
      }
    }
    double ss = 0.0;
    long n = 0;
    for (const auto& [frame, ids] : obs) {
      std::vector<std::pair<int, Eigen::Vector3d>> pts;
      for (const auto& [id, entry] : ids) {
        if (entry.first.size() < 2) continue;
        const auto X = TriangulateDlt(entry.first, entry.second);
        if (X) pts.emplace_back(id, *X);
      }
      for (std::size_t a = 0; a < pts.size(); ++a) {
        for (std::size_t b = a + 1; b < pts.size(); ++b) {
          const double d = (pts[a].second - pts[b].second).norm();
          const double d_true = (corner_pos[pts[a].first] - corner_pos[pts[b].first]).norm();
          ss += (d - d_true) * (d - d_true);
          ++n;
        }
      }
    }
    std::printf("[caliscope] %ld corner pairs\n", n);
    return 1000.0 * std::sqrt(ss / static_cast<double>(n));
  };
  const double ours = distance_rms(r.rig);
  const double theirs = distance_rms(caliscope);
  std::printf("[caliscope] inter-corner distance RMS error: ours %.3f mm, caliscope's %.3f mm\n",
              ours, theirs);
  EXPECT_LE(ours, 1.2);

  // Pixel convention probe (printed only): the same observations shifted by +0.5 px. With the
  // intrinsics fixed, such a shift is mostly absorbed by the camera rotations, so the residuals
  // cannot tell the conventions apart here (measured: 1.160 vs 1.165 px).
  std::vector<ViewObservation> shifted = views;
  for (auto& v : shifted) {
    for (auto& p : v.pixels) p += Eigen::Vector2d(0.5, 0.5);
  }
  const ExtrinsicsResult rs = CalibrateExtrinsics(board, caliscope.cameras(), shifted, o);
  std::printf("[caliscope] pixels +0.5 px: rms %.4f px (%d inliers) vs %.4f px (%d inliers)\n",
              rs.rms_px, rs.observations, r.rms_px, r.observations);
}

}  // namespace
}  // namespace kt::calib
