// Real 2-D observations of a second tool through the observation import: caliscope's 4-camera
// ChArUco corners (../shared/data/camera/caliscope_4cam_charuco, README there), written as a
// landmark table the way a user's script would, triangulated with caliscope's calibration and
// compared with caliscope's own 3-D points and with the board's geometry.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include "kinetrace/core/io/caliscope.h"
#include "kinetrace/core/io/csv_table.h"
#include "kinetrace/reconstruct/observation_import.h"
#include "test_support.h"

namespace kt::reconstruct {
namespace {

double Median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

std::string Data(const std::string& name) {
  return testing::SharedData("camera/caliscope_4cam_charuco/" + name);
}

// Caliscope's corners triangulate onto its own 3-D points (its bundle adjustment, same
// calibration: median within 1.5 mm; measured 0.93 mm), and the distances between a frame's
// corners are the board's (its obj_loc columns) as closely as caliscope's own points are.
TEST(CaliscopeImport, CornersTriangulateOntoTheToolsPointsAndTheBoard) {
  const Rig rig = ReadCaliscopeCameras(Data("camera_array.toml"));
  const TextTable xy = ReadCsvTextTable(Data("xy_CHARUCO.csv"));
  std::ostringstream table;
  table << "frame,camera,landmark,u,v\n";
  std::map<int, Eigen::Vector3d> board;  // keypoint → board coordinates (m)
  for (std::size_t r = 0; r < xy.num_rows(); ++r) {
    const int id = std::stoi(xy.Text(r, xy.Column("keypoint_id")));
    table << xy.Text(r, xy.Column("sync_index")) << ",cam_" << xy.Text(r, xy.Column("cam_id"))
          << ",corner_" << id << ',' << xy.Text(r, xy.Column("img_loc_x")) << ','
          << xy.Text(r, xy.Column("img_loc_y")) << '\n';
    board[id] = {std::stod(xy.Text(r, xy.Column("obj_loc_x"))),
                 std::stod(xy.Text(r, xy.Column("obj_loc_y"))),
                 std::stod(xy.Text(r, xy.Column("obj_loc_z")))};
  }
  const ImportedObservations in =
      ParseObservationImport(table.str(), "caliscope.csv", rig, PixelConvention::kOpenCv);
  EXPECT_EQ(in.rows, 2175);
  const ReconstructionResult r = TriangulateImported(in, rig, MarkerMap(), 30.0);
  const MarkerTrajectories& lm = r.landmarks;
  std::map<std::string, std::size_t> index;
  for (std::size_t l = 0; l < lm.num_markers(); ++l) index[lm.marker_names()[l]] = l;

  const TextTable xyz = ReadCsvTextTable(Data("xyz_CHARUCO.csv"));
  std::vector<double> to_tool;
  for (std::size_t k = 0; k < xyz.num_rows(); ++k) {
    const int f = std::stoi(xyz.Text(k, xyz.Column("sync_index")));
    const auto it = index.find("corner_" + xyz.Text(k, xyz.Column("keypoint_id")));
    ASSERT_NE(it, index.end());
    ASSERT_LT(f, static_cast<int>(lm.num_frames()));
    if (!lm.valid(f, it->second)) continue;
    const Eigen::Vector3d tool(std::stod(xyz.Text(k, xyz.Column("x_coord"))),
                               std::stod(xyz.Text(k, xyz.Column("y_coord"))),
                               std::stod(xyz.Text(k, xyz.Column("z_coord"))));
    to_tool.push_back((lm.position(f, it->second) - tool).norm());
  }
  ASSERT_GE(to_tool.size(), 600u);
  EXPECT_LT(Median(to_tool), 0.0015);

  // |distance − board distance| / board distance over the corner pairs of each frame, for the
  // triangulated points and for caliscope's own.
  std::map<int, std::map<int, Eigen::Vector3d>> tool_points;  // frame → keypoint → point
  for (std::size_t k = 0; k < xyz.num_rows(); ++k) {
    tool_points[std::stoi(xyz.Text(k, xyz.Column("sync_index")))][std::stoi(
        xyz.Text(k, xyz.Column("keypoint_id")))] = {std::stod(xyz.Text(k, xyz.Column("x_coord"))),
                                                    std::stod(xyz.Text(k, xyz.Column("y_coord"))),
                                                    std::stod(xyz.Text(k, xyz.Column("z_coord")))};
  }
  std::vector<double> relative, tool_relative;
  for (const auto& [f, points] : tool_points) {
    for (const auto& [a, pa] : points) {
      for (const auto& [b, pb] : points) {
        if (b <= a) continue;
        const double truth = (board.at(a) - board.at(b)).norm();
        tool_relative.push_back(std::abs((pa - pb).norm() - truth) / truth);
        const std::size_t la = index["corner_" + std::to_string(a)];
        const std::size_t lb = index["corner_" + std::to_string(b)];
        if (!lm.valid(f, la) || !lm.valid(f, lb)) continue;
        relative.push_back(std::abs((lm.position(f, la) - lm.position(f, lb)).norm() - truth) /
                           truth);
      }
    }
  }
  ASSERT_GE(relative.size(), 1000u);
  // The board distances are off by ≈ 0.6 % in caliscope's own points too (its calibration's
  // scale, or the print): kinetrace's triangulation adds at most 0.1 % to that.
  EXPECT_LT(Median(relative), Median(tool_relative) + 0.001);
  EXPECT_LT(Median(relative), 0.01);
  std::cout << to_tool.size() << " points, median " << 1000.0 * Median(to_tool)
            << " mm from caliscope's; " << relative.size() << " board distances, median error "
            << 100.0 * Median(relative)
            << " % (caliscope's own points: " << 100.0 * Median(tool_relative) << " %)\n";
}

}  // namespace
}  // namespace kt::reconstruct
