#include "kinetrace/calib/board.h"

#include <toml++/toml.h>
#include <cmath>
#include <sstream>
#include <string>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/toml_text.h"
#include "kinetrace/core/units.h"
#include "kinetrace/vision/apriltag_family.h"

namespace kt::calib {
namespace {

// Number of codes of the OpenCV predefined dictionaries DICT_<n>X<n>_<count> and the AprilTag
// ones; returns 0 for an unknown name.
int DictionarySize(const std::string& name) {
  static const char* kNames[] = {
      "DICT_4X4_50",   "DICT_4X4_100",       "DICT_4X4_250",  "DICT_4X4_1000", "DICT_5X5_50",
      "DICT_5X5_100",  "DICT_5X5_250",       "DICT_5X5_1000", "DICT_6X6_50",   "DICT_6X6_100",
      "DICT_6X6_250",  "DICT_6X6_1000",      "DICT_7X7_50",   "DICT_7X7_100",  "DICT_7X7_250",
      "DICT_7X7_1000", "DICT_ARUCO_ORIGINAL"};
  static const int kSizes[] = {50,  100, 250,  1000, 50,  100, 250,  1000, 50,
                               100, 250, 1000, 50,   100, 250, 1000, 1024};
  for (std::size_t i = 0; i < std::size(kNames); ++i) {
    if (name == kNames[i]) return kSizes[i];
  }
  return 0;
}

// Number of codes of an AprilTag family (vision's family table); 0 for an unknown name.
int FamilySize(const std::string& family) { return vision::AprilTagFamilyCodes(family); }

}  // namespace

Board CharucoBoard(int rows, int cols, double square_m, double marker_m, std::string dictionary) {
  Board b;
  b.type = Board::Type::kCharuco;
  b.rows = rows;
  b.cols = cols;
  b.square_size_m = square_m;
  b.marker_size_m = marker_m;
  b.dictionary = std::move(dictionary);
  return b;
}

const char* ToString(Board::Type type) {
  switch (type) {
    case Board::Type::kAprilGrid:
      return "aprilgrid";
    case Board::Type::kCharuco:
      return "charuco";
    case Board::Type::kChessboard:
      return "chessboard";
  }
  return "unknown";
}

void Board::Validate(const std::string& source) const {
  auto fail = [&](const std::string& m) { throw Error::BadInput(source, "board: " + m); };
  if (rows < 2 || cols < 2 || rows > 100 || cols > 100) fail("rows and cols must be 2…100");
  switch (type) {
    case Type::kAprilGrid: {
      if (!(tag_size_m > 0.0) || !std::isfinite(tag_size_m)) fail("tag_size must be > 0");
      if (!(tag_spacing > 0.0) || !(tag_spacing < 2.0)) fail("tag_spacing must be in (0, 2)");
      const int n = FamilySize(family);
      if (n == 0) fail("unknown tag family '" + family + "'");
      if (first_id < 0 || first_id + rows * cols > n) {
        fail("tag ids " + std::to_string(first_id) + "…" +
             std::to_string(first_id + rows * cols - 1) + " exceed the " + family + " family (" +
             std::to_string(n) + " codes)");
      }
      break;
    }
    case Type::kCharuco: {
      if (!(square_size_m > 0.0) || !std::isfinite(square_size_m)) fail("square_size must be > 0");
      if (!(marker_size_m > 0.0) || !(marker_size_m < square_size_m)) {
        fail("marker_size must be > 0 and smaller than square_size");
      }
      if (rows % 2 == 0) {
        fail(
            "ChArUco boards need an odd number of rows (OpenCV 4.6 changed the layout of boards "
            "with even rows)");
      }
      const int n = DictionarySize(dictionary);
      if (n == 0) fail("unknown dictionary '" + dictionary + "'");
      if (rows * cols / 2 > n) fail("the board needs more markers than " + dictionary + " has");
      break;
    }
    case Type::kChessboard:
      if (!(square_size_m > 0.0) || !std::isfinite(square_size_m)) fail("square_size must be > 0");
      if (rows < 3 || cols < 3) fail("a chessboard needs at least 3×3 squares");
      break;
  }
}

double Board::Width() const {
  if (type == Type::kAprilGrid) return tag_size_m * (cols + (cols - 1) * tag_spacing);
  return cols * square_size_m;
}

double Board::Height() const {
  if (type == Type::kAprilGrid) return tag_size_m * (rows + (rows - 1) * tag_spacing);
  return rows * square_size_m;
}

std::vector<Board::Marker> Board::Markers() const {
  std::vector<Marker> out;
  if (type == Type::kAprilGrid) {
    const double pitch = tag_size_m * (1.0 + tag_spacing);
    for (int r = 0; r < rows; ++r) {
      for (int c = 0; c < cols; ++c) {
        const int row = ids_from_bottom ? rows - 1 - r : r;
        out.push_back({first_id + row * cols + c, {c * pitch, r * pitch}, tag_size_m});
      }
    }
  } else if (type == Type::kCharuco) {
    const double inset = 0.5 * (square_size_m - marker_size_m);
    int id = 0;
    for (int r = 0; r < rows; ++r) {
      for (int c = 0; c < cols; ++c) {
        if ((r + c) % 2 == 0) continue;  // black square
        out.push_back(
            {id++, {c * square_size_m + inset, r * square_size_m + inset}, marker_size_m});
      }
    }
  }
  return out;
}

std::vector<Eigen::Vector2d> Board::GapSquares() const {
  std::vector<Eigen::Vector2d> out;
  if (type != Type::kAprilGrid) return out;
  const double g = tag_spacing * tag_size_m;
  const double pitch = tag_size_m + g;
  for (int r = 0; r <= rows; ++r) {
    for (int c = 0; c <= cols; ++c) out.push_back({c * pitch - g, r * pitch - g});
  }
  return out;
}

std::vector<Board::Corner> Board::Corners() const {
  std::vector<Corner> out;
  if (type == Type::kAprilGrid) {
    for (const Marker& m : Markers()) {
      const double s = m.size_m;
      const Eigen::Vector2d o = m.top_left;
      const Eigen::Vector2d k[4] = {{0, 0}, {s, 0}, {s, s}, {0, s}};
      for (int i = 0; i < 4; ++i) {
        out.push_back(
            {4 * (m.id - first_id) + i, Eigen::Vector3d(o.x() + k[i].x(), o.y() + k[i].y(), 0)});
      }
    }
  } else {
    for (int r = 0; r + 1 < rows; ++r) {
      for (int c = 0; c + 1 < cols; ++c) {
        out.push_back({r * (cols - 1) + c,
                       Eigen::Vector3d((c + 1) * square_size_m, (r + 1) * square_size_m, 0)});
      }
    }
  }
  return out;
}

Board ParseBoardToml(std::string_view text, const std::string& source) {
  toml::table root;
  try {
    root = toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    throw Error::BadInputAtLine(source, e.source().begin.line, std::string(e.description()));
  }
  const toml::table* t = root["board"].as_table();
  if (t == nullptr) throw Error::BadInput(source, "no [board] table");
  auto line = [&](const toml::node& n) { return static_cast<std::int64_t>(n.source().begin.line); };
  Board b;
  double unit = 1.0;
  if (const auto* u = t->get("length_unit")) {
    const auto s = u->value<std::string>();
    if (!s) throw Error::BadInputAtLine(source, line(*u), "length_unit must be a string");
    LengthUnit lu;
    if (!ParseLengthUnit(*s, &lu)) {
      throw Error::BadInputAtLine(source, line(*u), "unknown length_unit '" + *s + "'");
    }
    unit = MetresPer(lu);
  }
  bool have_type = false;
  for (const auto& entry : *t) {
    const std::string k(entry.first.str());
    const toml::node& node = entry.second;  // a plain reference: lambdas may capture it
    auto number = [&]() {
      const auto v = node.value<double>();
      if (!v) throw Error::BadInputAtLine(source, line(node), "'" + k + "' must be a number");
      return *v;
    };
    auto integer = [&]() {
      const auto v = node.value<std::int64_t>();
      if (!v || !node.is_integer()) {
        throw Error::BadInputAtLine(source, line(node), "'" + k + "' must be an integer");
      }
      return static_cast<int>(*v);
    };
    auto string = [&]() {
      const auto v = node.value<std::string>();
      if (!v) throw Error::BadInputAtLine(source, line(node), "'" + k + "' must be a string");
      return *v;
    };
    if (k == "type") {
      const std::string s = string();
      if (s == "aprilgrid") {
        b.type = Board::Type::kAprilGrid;
      } else if (s == "charuco") {
        b.type = Board::Type::kCharuco;
      } else if (s == "chessboard" || s == "checkerboard") {
        b.type = Board::Type::kChessboard;
      } else {
        throw Error::BadInputAtLine(
            source, line(node), "unknown board type '" + s + "' (aprilgrid, charuco, chessboard)");
      }
      have_type = true;
    } else if (k == "rows") {
      b.rows = integer();
    } else if (k == "cols") {
      b.cols = integer();
    } else if (k == "tag_size") {
      b.tag_size_m = number() * unit;
    } else if (k == "tag_spacing") {
      b.tag_spacing = number();
    } else if (k == "family") {
      b.family = string();
    } else if (k == "first_id") {
      b.first_id = integer();
    } else if (k == "square_size") {
      b.square_size_m = number() * unit;
    } else if (k == "marker_size") {
      b.marker_size_m = number() * unit;
    } else if (k == "dictionary") {
      b.dictionary = string();
    } else if (k == "id_origin") {
      const std::string s = string();
      if (s != "top-left" && s != "bottom-left") {
        throw Error::BadInputAtLine(source, line(node),
                                    "'id_origin' must be \"top-left\" or \"bottom-left\"");
      }
      b.ids_from_bottom = s == "bottom-left";
    } else if (k == "inverted") {
      const auto* v = node.as_boolean();  // (value<bool>() would take 1 as true)
      if (!v) throw Error::BadInputAtLine(source, line(node), "'inverted' must be true or false");
      b.inverted = v->get();
    } else if (k == "length_unit") {
      continue;
    } else {
      throw Error::BadInputAtLine(source, line(node), "unknown key '" + k + "' in [board]");
    }
  }
  if (!have_type) throw Error::BadInput(source, "[board] needs a type");
  b.Validate(source);
  return b;
}

Board ReadBoardToml(const std::string& path) {
  return ParseBoardToml(ReadFileToString(path), path);
}

std::string SerializeBoardToml(const Board& b) {
  std::ostringstream os;
  os << "[board]\ntype = \"" << ToString(b.type) << "\"\nrows = " << b.rows << "\ncols = " << b.cols
     << "\n";
  if (b.type == Board::Type::kAprilGrid) {
    os << "tag_size = " << TomlFloat(b.tag_size_m) << "\ntag_spacing = " << TomlFloat(b.tag_spacing)
       << "\nfamily = \"" << b.family << "\"\nfirst_id = " << b.first_id << "\n";
    if (b.ids_from_bottom) os << "id_origin = \"bottom-left\"\n";
  } else {
    os << "square_size = " << TomlFloat(b.square_size_m) << "\n";
    if (b.type == Board::Type::kCharuco) {
      os << "marker_size = " << TomlFloat(b.marker_size_m) << "\ndictionary = \"" << b.dictionary
         << "\"\n";
    }
  }
  if (b.inverted) os << "inverted = true\n";
  os << "length_unit = \"m\"\n";
  return os.str();
}

void WriteBoardToml(const Board& board, const std::string& path) {
  board.Validate(path);
  WriteFileAtomically(path, SerializeBoardToml(board));
}

}  // namespace kt::calib
