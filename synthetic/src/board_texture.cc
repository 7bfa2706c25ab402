#include "kinetrace/synthetic/board_texture.h"

#include <cmath>
#include <memory>
#include <opencv2/aruco.hpp>
#include <string>
#include <utility>
#include <vector>

#include "kinetrace/calib/aruco_dictionary.h"
#include "kinetrace/core/error.h"
#include "kinetrace/synthetic/tag_texture.h"

namespace kt::synthetic {
namespace {

// Row-major cell grids, 1 = black.
struct CellGrid {
  int n = 0;
  std::vector<std::uint8_t> black;
  bool IsBlack(int c, int r) const { return black[r * n + c] != 0; }
};

// An ArUco marker with its 1-cell black border: (markerSize + 2)² cells.
CellGrid ArucoCells(const cv::Ptr<cv::aruco::Dictionary>& dict, int id) {
  const int bits = dict->markerSize;
  const cv::Mat b =
      cv::aruco::Dictionary::getBitsFromByteList(dict->bytesList.rowRange(id, id + 1), bits);
  CellGrid g;
  g.n = bits + 2;
  g.black.assign(g.n * g.n, 1);
  for (int r = 0; r < bits; ++r) {
    for (int c = 0; c < bits; ++c)
      g.black[(r + 1) * g.n + (c + 1)] = b.at<std::uint8_t>(r, c) ? 0 : 1;
  }
  return g;
}

}  // namespace

PlanarObject MakeBoardObject(const calib::Board& board, const Eigen::Matrix3d& rotation,
                             const Eigen::Vector3d& translation, double margin_m, float black_dn,
                             float white_dn) {
  board.Validate("board");
  if (!(margin_m >= 0.0) || !std::isfinite(margin_m)) {
    throw Error::BadInput("board", "margin must be ≥ 0");
  }
  if (board.inverted) std::swap(black_dn, white_dn);
  FunctionTexture tex;
  const double w = board.Width(), h = board.Height();
  if (board.type == calib::Board::Type::kAprilGrid) {
    const double s = board.tag_size_m, g = board.tag_spacing * s, pitch = s + g;
    auto patterns = std::make_shared<std::vector<TagPattern>>();
    for (const auto& m : board.Markers()) patterns->push_back(MakeTagPattern(board.family, m.id));
    const int rows = board.rows, cols = board.cols;
    tex.x_min = -g - margin_m;
    tex.y_min = -g - margin_m;
    tex.x_max = w + g + margin_m;
    tex.y_max = h + g + margin_m;
    tex.value = [=](double x, double y) -> float {
      // Band of a coordinate: gap band k (the gap before tag k, k = 0…n) or tag band k.
      auto band = [&](double v, int n, int* k, double* local) {
        const double u = v + g;
        *k = static_cast<int>(std::floor(u / pitch));
        *local = u - *k * pitch;                            // [0, pitch)
        if (*local < g) return *k >= 0 && *k <= n ? 1 : 0;  // gap
        *local -= g;
        return *k >= 0 && *k < n ? 2 : 0;  // tag
      };
      int kx, ky;
      double lx, ly;
      const int bx = band(x, cols, &kx, &lx), by = band(y, rows, &ky, &ly);
      if (bx == 1 && by == 1) return black_dn;
      if (bx == 2 && by == 2) {
        const TagPattern& p = (*patterns)[ky * cols + kx];
        const double cell = s / p.width_at_border;
        const int off = (p.total_width - p.width_at_border) / 2;
        const int c = std::min(p.width_at_border - 1, static_cast<int>(lx / cell)) + off;
        const int r = std::min(p.width_at_border - 1, static_cast<int>(ly / cell)) + off;
        return p.IsBlack(c, r) ? black_dn : white_dn;
      }
      return white_dn;
    };
  } else {
    const double sq = board.square_size_m;
    const int rows = board.rows, cols = board.cols;
    auto markers = std::make_shared<std::vector<CellGrid>>();
    auto square_marker = std::make_shared<std::vector<int>>(rows * cols, -1);
    double inset = 0.0, msize = 0.0;
    if (board.type == calib::Board::Type::kCharuco) {
      const auto dict =
          cv::aruco::getPredefinedDictionary(static_cast<cv::aruco::PREDEFINED_DICTIONARY_NAME>(
              calib::ArucoDictionaryId(board.dictionary)));
      int id = 0;
      for (int r = 0; r < rows; ++r) {
        for (int c = 0; c < cols; ++c) {
          if ((r + c) % 2 == 0) continue;
          (*square_marker)[r * cols + c] = id;
          markers->push_back(ArucoCells(dict, id));
          ++id;
        }
      }
      msize = board.marker_size_m;
      inset = 0.5 * (sq - msize);
    }
    tex.x_min = -margin_m;
    tex.y_min = -margin_m;
    tex.x_max = w + margin_m;
    tex.y_max = h + margin_m;
    tex.value = [=](double x, double y) -> float {
      if (x < 0.0 || y < 0.0 || x >= w || y >= h) return white_dn;
      const int c = std::min(cols - 1, static_cast<int>(x / sq));
      const int r = std::min(rows - 1, static_cast<int>(y / sq));
      if ((r + c) % 2 == 0) return black_dn;
      const int m = (*square_marker)[r * cols + c];
      if (m < 0) return white_dn;
      const double lx = x - c * sq - inset, ly = y - r * sq - inset;
      if (lx < 0.0 || ly < 0.0 || lx >= msize || ly >= msize) return white_dn;
      const CellGrid& grid = (*markers)[m];
      const double cell = msize / grid.n;
      const int mc = std::min(grid.n - 1, static_cast<int>(lx / cell));
      const int mr = std::min(grid.n - 1, static_cast<int>(ly / cell));
      return grid.IsBlack(mc, mr) ? black_dn : white_dn;
    };
  }
  PlanarObject obj;
  obj.rotation = rotation;
  obj.translation = translation;
  obj.texture = tex;
  return obj;
}

}  // namespace kt::synthetic
