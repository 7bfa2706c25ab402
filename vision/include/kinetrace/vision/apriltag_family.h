// The AprilTag families kinetrace knows: the nine built into libapriltag 3.3 and "tag36h11b2",
// Kalibr's AprilGrid tags (tag36h11's code words behind a black border two cells wide: 10 cells
// across the black square, 12 with the white ring); one table for the detector, the template fit,
// board validation and the synthetic tag textures.
//
// Cell layout (libapriltag's): the whole pattern is total_width cells across (10 for tag36h11);
// the detection quad, the black square of a normal-border family (the white-to-black boundary of
// a reversed-border one), is width_at_border cells across, starting at cell
// b = (total_width − width_at_border) / 2 in both axes. Data bit i (most significant first: bit
// bits − 1 − i of the code word) lies at cell (bit_cells[i][0] + b, bit_cells[i][1] + b),
// column then row, counted from the top-left of the upright tag; a 1 bit is white.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace kt::vision {

struct AprilTagFamily {
  std::string name;         // e.g. "tag36h11"
  int codes = 0;            // code words (ids 0 … codes − 1)
  int total_width = 0;      // cells across the whole pattern
  int width_at_border = 0;  // cells across the detection quad
  // Black border inside a white one (tagStandard*, tagCircle*, tagCustom*): RefineTagCorners
  // and TagTemplateRefiner do not apply.
  bool reversed_border = false;
  bool template_fit = false;  // TagTemplateRefiner models it (tag36h11, tag25h9, tag16h5, tag36h10)
  // Per data bit, most significant first: (column, row) offset from the quad's top-left cell
  // (may be negative for reversed-border families, whose bits extend outside the quad).
  std::vector<std::array<int, 2>> bit_cells;
  std::vector<std::uint64_t> code_words;  // `codes` entries, bit_cells.size() bits each

  int bits() const { return static_cast<int>(bit_cells.size()); }
  // Data bit i (0 = most significant) of tag `id`; the caller keeps id and i in range.
  bool Bit(int id, int i) const { return (code_words[id] >> (bits() - 1 - i)) & 1u; }
};

// The family names, tag36h11 first.
const std::vector<std::string>& AprilTagFamilyNames();

// The family called `name` (its code book is read from libapriltag on first use, once per
// process; thread-safe), or nullptr when there is none.
const AprilTagFamily* FindAprilTagFamily(std::string_view name);

// The same, throwing kt::Error (kBadInput, listing the known names) for an unknown family.
const AprilTagFamily& GetAprilTagFamily(std::string_view name);

// Code words of a family; 0 for an unknown name.
int AprilTagFamilyCodes(std::string_view name);

}  // namespace kt::vision
