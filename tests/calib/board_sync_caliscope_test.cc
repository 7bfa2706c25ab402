// EstimateBoardOffsets on a real rig's board views before any extrinsic calibration: caliscope's
// 4 webcams (../shared/data/camera/caliscope_4cam_charuco, README there), their ChArUco corners
// with the sync_index as frame index and only caliscope's intrinsics. Shifting one camera's index
// by a few frames must be found from the board poses alone, to the frame, against its offset
// unshifted; the others must stay where they were. The footage is 6 Hz stills (57 board views in
// all), so only the integer offsets are asked for. Unshifted, cameras 2 and 3 come out at 0 and
// camera 1 one frame off: its rest lies near half a frame (the trial sync with caliscope's
// calibration puts it at −75 ± 18 ms, 0.45 of a frame), where two neighbouring offsets agree
// about equally well.
#include <gtest/gtest.h>

#include <cstdlib>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "kinetrace/calib/board.h"
#include "kinetrace/calib/board_sync.h"
#include "kinetrace/core/io/caliscope.h"
#include "kinetrace/core/io/csv_table.h"
#include "test_support.h"

namespace kt::calib {
namespace {

std::string Data(const std::string& name) {
  return testing::SharedData("camera/caliscope_4cam_charuco/" + name);
}

// Per camera its views by sync_index, camera `shifted` moved `shift` frames later (its frame
// k + shift shows the instant of index k).
std::vector<std::vector<ViewObservation>> Views(int cameras, int shifted, int shift) {
  const TextTable xy = ReadCsvTextTable(Data("xy_CHARUCO.csv"));
  std::vector<std::map<int, ViewObservation>> by_frame(cameras);
  for (std::size_t r = 0; r < xy.num_rows(); ++r) {
    const int c = std::stoi(xy.Text(r, xy.Column("cam_id")));
    int f = std::stoi(xy.Text(r, xy.Column("sync_index")));
    if (c == shifted) f += shift;
    if (f < 0) continue;
    ViewObservation& v = by_frame.at(c)[f];
    v.camera = c;
    v.frame = f;
    v.corner_ids.push_back(std::stoi(xy.Text(r, xy.Column("keypoint_id"))));
    v.pixels.emplace_back(std::stod(xy.Text(r, xy.Column("img_loc_x"))),
                          std::stod(xy.Text(r, xy.Column("img_loc_y"))));
  }
  std::vector<std::vector<ViewObservation>> views(cameras);
  for (int c = 0; c < cameras; ++c) {
    for (auto& [f, v] : by_frame[c]) views[c].push_back(std::move(v));
  }
  return views;
}

TEST(BoardOffsetsCaliscope, AShiftedCameraIsFoundFromTheBoardPosesAlone) {
  Rig rig = ReadCaliscopeCameras(Data("camera_array.toml"));
  ASSERT_EQ(rig.size(), 4u);
  std::vector<Camera> intrinsics;  // the poses are not used: set them all to the identity
  for (Camera cam : rig.cameras()) {
    cam.set_pose(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
    intrinsics.push_back(cam);
  }
  // charuco.toml: 4 columns × 5 rows, square_size_override_cm = 5.4, aruco_scale = 0.75.
  const Board board = CharucoBoard(5, 4, 0.054, 0.75 * 0.054, "DICT_4X4_1000");
  BoardOffsetOptions o;
  o.fps = 6.0;  // timestamps.csv: frames 0.1668 s apart
  o.max_offset_s = 12.0 / o.fps;
  o.min_pairs = 6;  // 57 board views in all: a small recording
  o.integer_only = true;
  const std::vector<BoardOffset> base = EstimateBoardOffsets(board, intrinsics, Views(4, -1, 0), o);
  ASSERT_EQ(base.size(), 4u);
  EXPECT_EQ(base[0].status, BoardOffsetStatus::kReference);
  for (int c = 1; c < 4; ++c) {
    EXPECT_EQ(base[c].status, BoardOffsetStatus::kFound) << base[c].message;
    EXPECT_LE(std::abs(base[c].frame_offset), c == 1 ? 1 : 0) << base[c].message;
  }
  for (const int shifted : {1, 3}) {
    for (const int shift : {-4, 3, 7}) {
      SCOPED_TRACE("camera " + std::to_string(shifted) + " shifted " + std::to_string(shift));
      const std::vector<BoardOffset> r =
          EstimateBoardOffsets(board, intrinsics, Views(4, shifted, shift), o);
      ASSERT_EQ(r.size(), 4u);
      EXPECT_EQ(r[0].status, BoardOffsetStatus::kReference);
      for (int c = 1; c < 4; ++c) {
        EXPECT_EQ(r[c].status, BoardOffsetStatus::kFound) << r[c].message;
        EXPECT_EQ(r[c].frame_offset, base[c].frame_offset + (c == shifted ? shift : 0))
            << r[c].message;
      }
    }
  }
}

}  // namespace
}  // namespace kt::calib
