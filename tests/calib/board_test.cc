#include "kinetrace/calib/board.h"

#include <gtest/gtest.h>

#include <opencv2/aruco/charuco.hpp>

#include "kinetrace/core/error.h"
#include "test_support.h"

namespace kt::calib {
namespace {

TEST(Board, CharucoGeometryMatchesOpenCv) {
  Board b = CharucoBoard(7, 5, 0.04, 0.02);
  b.Validate();
  const auto cv_board = cv::aruco::CharucoBoard::create(
      5, 7, 0.04f, 0.02f, cv::aruco::getPredefinedDictionary(cv::aruco::DICT_6X6_250));
  const auto corners = b.Corners();
  ASSERT_EQ(corners.size(), cv_board->chessboardCorners.size());
  for (const auto& c : corners) {
    const cv::Point3f& p = cv_board->chessboardCorners[c.id];
    EXPECT_NEAR(c.position.x(), p.x, 1e-7);
    EXPECT_NEAR(c.position.y(), p.y, 1e-7);
  }
  const auto markers = b.Markers();
  ASSERT_EQ(markers.size(), cv_board->ids.size());
  for (std::size_t i = 0; i < markers.size(); ++i) {
    EXPECT_EQ(markers[i].id, cv_board->ids[i]);
    EXPECT_NEAR(markers[i].top_left.x(), cv_board->objPoints[i][0].x, 1e-7);
    EXPECT_NEAR(markers[i].top_left.y(), cv_board->objPoints[i][0].y, 1e-7);
    EXPECT_NEAR(markers[i].top_left.x() + 0.02, cv_board->objPoints[i][2].x, 1e-7);
  }
  EXPECT_DOUBLE_EQ(b.Width(), 0.2);
  EXPECT_DOUBLE_EQ(b.Height(), 0.28);
}

TEST(Board, AprilGridGeometry) {
  Board b;  // 6×6 tags of 88 mm, spacing 0.3
  const auto corners = b.Corners();
  ASSERT_EQ(corners.size(), 144u);
  // Tag 7 (row 1, column 1): top-left at pitch·(1, 1), pitch = 0.088·1.3.
  const double pitch = 0.088 * 1.3;
  EXPECT_EQ(corners[28].id, 28);
  EXPECT_NEAR((corners[28].position - Eigen::Vector3d(pitch, pitch, 0)).norm(), 0, 1e-15);
  EXPECT_NEAR((corners[30].position - Eigen::Vector3d(pitch + 0.088, pitch + 0.088, 0)).norm(), 0,
              1e-15);
  EXPECT_NEAR(b.Width(), 0.088 * (6 + 5 * 0.3), 1e-15);
  EXPECT_EQ(b.GapSquares().size(), 49u);
}

TEST(Board, TomlRoundTripAndErrors) {
  const Board b = ParseBoardToml(
      "[board]\ntype = \"charuco\"\nrows = 7\ncols = 5\nsquare_size = 40\nmarker_size = 20\n"
      "dictionary = \"DICT_6X6_250\"\nlength_unit = \"mm\"\n",
      "b.toml");
  EXPECT_EQ(b.type, Board::Type::kCharuco);
  EXPECT_DOUBLE_EQ(b.square_size_m, 0.04);
  const Board c = ParseBoardToml(SerializeBoardToml(b), "c.toml");
  EXPECT_EQ(c.rows, 7);
  EXPECT_DOUBLE_EQ(c.marker_size_m, 0.02);
  EXPECT_FALSE(c.inverted);
  Board inv = b;
  inv.inverted = true;
  EXPECT_TRUE(ParseBoardToml(SerializeBoardToml(inv), "i.toml").inverted);
  // Kalibr's id order: the first tag at the bottom-left, ids rising row by row upwards.
  const Board k = ParseBoardToml(
      "[board]\ntype = \"aprilgrid\"\nrows = 3\ncols = 2\nfamily = \"tag36h11b2\"\n"
      "first_id = 10\nid_origin = \"bottom-left\"\n",
      "k.toml");
  EXPECT_TRUE(k.ids_from_bottom);
  const std::vector<Board::Marker> m = k.Markers();
  ASSERT_EQ(m.size(), 6u);
  EXPECT_EQ(m[0].id, 14);  // top-left
  EXPECT_EQ(m[0].top_left.y(), 0.0);
  EXPECT_EQ(m[4].id, 10);  // bottom-left
  EXPECT_EQ(m[5].id, 11);
  EXPECT_TRUE(ParseBoardToml(SerializeBoardToml(k), "k2.toml").ids_from_bottom);
  auto fails = [](const std::string& text, const std::string& what) {
    try {
      ParseBoardToml(text, "bad.toml");
      ADD_FAILURE() << "no error for " << text;
    } catch (const kt::Error& e) {
      EXPECT_NE(std::string(e.what()).find("bad.toml"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  fails("[board]\ntype = \"charuco\"\nrows = 6\ncols = 5\n", "odd number of rows");
  fails("[board]\ntype = \"aprilgrid\"\nrows = 30\ncols = 30\n", "exceed");
  fails("[board]\ntype = \"aprilgrid\"\ntag_sise = 0.1\n", "unknown key 'tag_sise'");
  fails("[board]\ntype = \"hexgrid\"\n", "unknown board type");
  fails("[board]\nrows = 3\n", "needs a type");
  fails("[board]\ntype = \"charuco\"\nsquare_size = 0.02\nmarker_size = 0.03\nrows = 5\n",
        "smaller than square_size");
  fails("[board\n", "bad.toml");
  fails("[board]\ntype = \"charuco\"\nrows = 5\ninverted = 1\n",
        "'inverted' must be true or false");
  fails("[board]\ntype = \"aprilgrid\"\nid_origin = \"top\"\n", "'id_origin' must be");
}

}  // namespace
}  // namespace kt::calib
