// AprilTag patterns as cell grids, taken from libapriltag's code books.
//
// Tag frame: origin at the tag centre, x right, y down as seen from the front, z into the surface.
// `size` is the edge of the detection quad (metres): width_at_border cells (8 for tag36h11, the
// black square; 5 for the reversed-border families, whose quad is the white-to-black boundary).
// Corners, h = size/2: 0 = (−h, −h) top-left, 1 = (h, −h), 2 = (h, h), 3 = (−h, h).
// The whole pattern is total_width cells wide (10 for tag36h11: the black square plus a one-cell
// white border); cell (col, row), 0-based from the top-left, covers
//   x ∈ [−W/2 + col·c, −W/2 + (col+1)·c),  y ∈ [−W/2 + row·c, −W/2 + (row+1)·c),
// with c = size / width_at_border and W = total_width·c.
//
// Colours follow libapriltag's apriltag_to_image(): every cell is black except a one-cell white
// ring at offset (total_width − white_ring_width)/2, where white_ring_width = width_at_border + 2
// (normal border) or width_at_border (reversed border), and the data bits that are 1. Data bit i
// (most significant first: bit nbits−1−i of the code) sits at cell (bit_x[i] + b, bit_y[i] + b),
// b = (total_width − width_at_border)/2.
#pragma once

#include "kinetrace/synthetic/planar_object.h"

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace kt::synthetic {

struct TagPattern {
  std::string family;               // e.g. "tag36h11"
  int id = 0;                       // index into the family's code book
  int total_width = 0;              // cells per side of the whole pattern
  int width_at_border = 0;          // cells per side of the detection quad
  std::vector<std::uint8_t> black;  // total_width², row-major; 1 = black, 0 = white

  bool IsBlack(int col, int row) const { return black[row * total_width + col] != 0; }
  // Edge of one cell (metres) for a tag of the given size.
  double CellSize(double size) const { return size / width_at_border; }
  // Half the edge of the whole pattern (metres), white border included.
  double HalfExtent(double size) const { return 0.5 * total_width * CellSize(size); }
  // The cell (col, row) containing the tag-plane point (x, y) of a tag of the given size;
  // std::nullopt outside the pattern.
  std::optional<std::array<int, 2>> CellAt(double x, double y, double size) const;
};

// The names accepted by MakeTagPattern: the families built into libapriltag 3.3.
const std::vector<std::string>& TagFamilyNames();

// The number of codes in a family. Throws kt::Error (kBadInput) for an unknown family.
int TagFamilySize(const std::string& family);

// The pattern of tag `id` of `family` (a name of TagFamilyNames()). Throws kt::Error (kBadInput)
// for an unknown family or an id outside [0, TagFamilySize(family)).
TagPattern MakeTagPattern(const std::string& family, int id);

// The corners 0–3 in tag-plane coordinates (metres) for a tag of the given size.
std::array<Eigen::Vector2d, 4> TagCorners(double size);

// A renderable tag: the whole pattern (white border included) as a GridTexture with black cells
// at `black_dn` and white cells at `white_dn`, placed by the tag→world pose. Throws kt::Error for
// a non-positive or non-finite size.
PlanarObject MakeTagObject(const TagPattern& tag, double size, const Eigen::Matrix3d& rotation,
                           const Eigen::Vector3d& translation, float black_dn = 30.0f,
                           float white_dn = 230.0f);

// The world coordinates of corners 0–3 of a tag placed with the tag→world pose.
std::array<Eigen::Vector3d, 4> TagCornersWorld(double size, const Eigen::Matrix3d& rotation,
                                               const Eigen::Vector3d& translation);

}  // namespace kt::synthetic
