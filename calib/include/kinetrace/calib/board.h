// Calibration boards: AprilGrid (Kalibr style, tag36h11), ChArUco (OpenCV 4.6 layout) and plain
// chessboards — their geometry (corner ids and board coordinates, marker placement) and the
// board TOML description. (The rendered texture lives in kinetrace::synthetic.)
//
// Board frame (all types): origin at the top-left corner of the printed pattern as seen from the
// front, x to the right, y down, z into the board (OpenCV's object-point convention); metres.
//
// Board TOML (lengths in `length_unit`, default "m"):
//   [board]
//   type = "aprilgrid"        # aprilgrid | charuco | chessboard
//   rows = 6                  # aprilgrid: tag rows; charuco/chessboard: square rows
//   cols = 6                  # aprilgrid: tag columns; charuco/chessboard: square columns
//   tag_size = 0.088          # aprilgrid: edge of a tag's black square
//   tag_spacing = 0.3         # aprilgrid: gap between tags / tag_size (Kalibr's tagSpacing)
//   family = "tag36h11"       # aprilgrid; "tag36h11b2": Kalibr's tags (2-cell black border)
//   first_id = 0              # aprilgrid: id of the first tag (row-major)
//   id_origin = "top-left"    # aprilgrid: where the first tag is; "bottom-left": rows upwards
//                             # (Kalibr's order)
//   square_size = 0.04        # charuco / chessboard
//   marker_size = 0.02        # charuco: edge of an ArUco marker (with its 1-cell black border)
//   dictionary = "DICT_6X6_250"  # charuco: any OpenCV predefined dictionary name
//   inverted = false          # printed with black and white swapped (white on black)
//   length_unit = "m"
#pragma once

#include <Eigen/Core>
#include <string>
#include <string_view>
#include <vector>

namespace kt::calib {

struct Board {
  enum class Type { kAprilGrid, kCharuco, kChessboard };
  Type type = Type::kAprilGrid;
  int rows = 6;
  int cols = 6;
  double tag_size_m = 0.088;
  double tag_spacing = 0.3;
  std::string family = "tag36h11";
  int first_id = 0;
  // AprilGrid: tag ids start at the bottom-left tag, row by row upwards (Kalibr's order), instead
  // of the top-left tag, row by row downwards.
  bool ids_from_bottom = false;
  double square_size_m = 0.04;
  double marker_size_m = 0.02;
  std::string dictionary = "DICT_6X6_250";
  // Printed with black and white swapped (caliscope's ChArUco boards, white on black): detection
  // runs on the negative of the image. Detection geometry (corner ids, positions) is unchanged.
  bool inverted = false;

  // Throws kt::Error (kBadInput, naming `source`) on impossible values: sizes ≤ 0, a ChArUco
  // marker not smaller than its square, an even number of ChArUco rows (OpenCV 4.6 changed the
  // layout of those), fewer than 2×2 tags/squares, ids beyond the family / dictionary.
  void Validate(const std::string& source = {}) const;

  // Width and height of the printed pattern (m).
  double Width() const;
  double Height() const;

  // Every detectable corner: AprilGrid — 4 per tag, id = 4·(tag id − first_id) + k with k the
  // tag corner 0 = top-left, 1 = top-right, 2 = bottom-right, 3 = bottom-left; ChArUco — the
  // inner chessboard corners, id = r·(cols − 1) + c (OpenCV's charuco ids); chessboard — the
  // inner corners row-major (OpenCV's findChessboardCorners order for an unrotated board).
  struct Corner {
    int id;
    Eigen::Vector3d position;  // board frame, z = 0
  };
  std::vector<Corner> Corners() const;

  // AprilGrid: the tags (id and the board position of its top-left black-square corner; Kalibr
  // puts a black square of edge tag_spacing·tag_size in every gap crossing between tags, see
  // GapSquares); ChArUco: the ArUco markers (id and top-left corner of the marker incl. its
  // border), centred in the white squares (a square (r, c) is black when r + c is even, as
  // OpenCV 4.6 draws boards with an odd number of rows), ids row-major from the top left.
  struct Marker {
    int id;
    Eigen::Vector2d top_left;
    double size_m;
  };
  std::vector<Marker> Markers() const;

  // AprilGrid: top-left corners of the black gap squares (edge tag_spacing·tag_size) at every
  // crossing of the gaps between tags, including the outer ring (Kalibr's printed grid).
  std::vector<Eigen::Vector2d> GapSquares() const;
};

const char* ToString(Board::Type type);

// A ChArUco board of rows × cols squares of `square_m` with ArUco markers of `marker_m` (m) from
// `dictionary` (OpenCV's name). Not validated (Board::Validate).
Board CharucoBoard(int rows, int cols, double square_m, double marker_m,
                   std::string dictionary = "DICT_6X6_250");

// Parses / reads a board TOML (see the file comment); kt::Error with file and line.
Board ParseBoardToml(std::string_view text, const std::string& source);
Board ReadBoardToml(const std::string& path);
std::string SerializeBoardToml(const Board& board);
void WriteBoardToml(const Board& board, const std::string& path);

}  // namespace kt::calib
