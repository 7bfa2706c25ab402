// EstimateSync on a real rig's observations: caliscope's 4-camera ChArUco corners
// (../shared/data/camera/caliscope_4cam_charuco, README there) with their sync_index as frame
// index and caliscope's calibration. Shifting one camera's index by a few frames must be found
// from the observations alone, and the unshifted cameras must come out synchronous to the frame.
// (The sub-frame rest is not checked: the table's frame_time is when the program read a frame,
// not when the webcam exposed it.)
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "kinetrace/core/io/caliscope.h"
#include "kinetrace/core/io/csv_table.h"
#include "kinetrace/reconstruct/sync.h"
#include "test_support.h"

namespace kt::reconstruct {
namespace {

std::string Data(const std::string& name) {
  return testing::SharedData("camera/caliscope_4cam_charuco/" + name);
}

// The corners as sync points by camera and sync_index, camera `shifted` moved `shift` frames
// later (its frame k + shift shows the instant of index k).
std::vector<SyncFrames> CornerTracks(int cameras, int shifted, int shift) {
  const TextTable xy = ReadCsvTextTable(Data("xy_CHARUCO.csv"));
  std::vector<SyncFrames> tracks(cameras);
  for (std::size_t r = 0; r < xy.num_rows(); ++r) {
    const int c = std::stoi(xy.Text(r, xy.Column("cam_id")));
    int f = std::stoi(xy.Text(r, xy.Column("sync_index")));
    if (c == shifted) f += shift;
    if (f < 0) continue;
    SyncFrames& t = tracks.at(c);
    if (static_cast<int>(t.size()) <= f) t.resize(f + 1);
    t[f].push_back({std::stol(xy.Text(r, xy.Column("keypoint_id"))),
                    {std::stod(xy.Text(r, xy.Column("img_loc_x"))),
                     std::stod(xy.Text(r, xy.Column("img_loc_y")))}});
  }
  for (SyncFrames& t : tracks) {
    for (auto& f : t) {
      std::sort(f.begin(), f.end(),
                [](const SyncPoint& a, const SyncPoint& b) { return a.key < b.key; });
    }
  }
  return tracks;
}

TEST(SyncCaliscope, AShiftedCameraIsFoundFromTheBoardAlone) {
  const Rig rig = ReadCaliscopeCameras(Data("camera_array.toml"));
  ASSERT_EQ(rig.size(), 4u);
  SyncOptions o;
  o.fps = 6.0;  // timestamps.csv: frames 0.1668 s apart
  o.max_offset_s = 12.0 / o.fps;
  o.min_points = 100;  // 57 board views in all: a small recording
  o.estimate_rate = false;
  for (const int shifted : {1, 3}) {
    for (const int shift : {-4, 3, 7}) {
      SCOPED_TRACE("camera " + std::to_string(shifted) + " shifted by " + std::to_string(shift));
      const SyncResult r = EstimateSync(CornerTracks(4, shifted, shift), rig, o);
      for (int c = 0; c < 4; ++c) {
        const CameraSync& cs = r.cameras[c];
        SCOPED_TRACE(cs.name + ": " + cs.message);
        if (c == 0) continue;
        ASSERT_EQ(cs.status, SyncStatus::kSynced);
        EXPECT_EQ(cs.frame_offset, c == shifted ? shift : 0);
      }
    }
  }
}

}  // namespace
}  // namespace kt::reconstruct
