#include "kinetrace/synthetic/tag_texture.h"

#include "kinetrace/core/error.h"
#include "kinetrace/vision/apriltag_family.h"

#include <cmath>
#include <memory>

namespace kt::synthetic {

std::optional<std::array<int, 2>> TagPattern::CellAt(double x, double y, double size) const {
  const double c = CellSize(size);
  const double h = HalfExtent(size);
  const double fc = std::floor((x + h) / c);
  const double fr = std::floor((y + h) / c);
  if (!(fc >= 0.0 && fc < total_width && fr >= 0.0 && fr < total_width)) return std::nullopt;
  return std::array<int, 2>{static_cast<int>(fc), static_cast<int>(fr)};
}

const std::vector<std::string>& TagFamilyNames() { return vision::AprilTagFamilyNames(); }

int TagFamilySize(const std::string& family) { return vision::GetAprilTagFamily(family).codes; }

TagPattern MakeTagPattern(const std::string& family, int id) {
  const vision::AprilTagFamily& fam = vision::GetAprilTagFamily(family);
  if (id < 0 || id >= fam.codes) {
    throw Error::BadInput("", "tag id " + std::to_string(id) + " outside " + family + " (0–" +
                                  std::to_string(fam.codes - 1) + ")");
  }
  const int tw = fam.total_width;
  const int wb = fam.width_at_border;
  if (tw <= 0 || wb <= 0 || wb > tw || (tw - wb) % 2 != 0 || fam.bits() > 64) {
    throw Error::Internal("libapriltag family " + family + " has an unexpected layout");
  }
  TagPattern p;
  p.family = family;
  p.id = id;
  p.total_width = tw;
  p.width_at_border = wb;
  p.black.assign(static_cast<std::size_t>(tw) * tw, 1);

  // The white ring, one cell wide.
  const int ring = wb + (fam.reversed_border ? 0 : 2);
  const int r0 = (tw - ring) / 2;
  const int r1 = r0 + ring - 1;
  for (int k = r0; k <= r1; ++k) {
    p.black[r0 * tw + k] = 0;
    p.black[r1 * tw + k] = 0;
    p.black[k * tw + r0] = 0;
    p.black[k * tw + r1] = 0;
  }
  // The data bits (offsets from the quad's top-left cell).
  const int b = (tw - wb) / 2;
  for (int i = 0; i < fam.bits(); ++i) {
    const int col = fam.bit_cells[i][0] + b;
    const int row = fam.bit_cells[i][1] + b;
    if (col < 0 || col >= tw || row < 0 || row >= tw) {
      throw Error::Internal("libapriltag family " + family + " has a bit outside the pattern");
    }
    p.black[row * tw + col] = fam.Bit(id, i) ? 0 : 1;
  }
  return p;
}

std::array<Eigen::Vector2d, 4> TagCorners(double size) {
  const double h = 0.5 * size;
  return {Eigen::Vector2d(-h, -h), Eigen::Vector2d(h, -h), Eigen::Vector2d(h, h),
          Eigen::Vector2d(-h, h)};
}

PlanarObject MakeTagObject(const TagPattern& tag, double size, const Eigen::Matrix3d& rotation,
                           const Eigen::Vector3d& translation, float black_dn, float white_dn) {
  if (!std::isfinite(size) || !(size > 0.0)) {
    throw Error::BadInput("", "tag size must be positive and finite");
  }
  if (tag.total_width <= 0 ||
      tag.black.size() != static_cast<std::size_t>(tag.total_width) * tag.total_width) {
    throw Error::BadInput("", "tag pattern is empty or inconsistent");
  }
  GridTexture g;
  g.cols = tag.total_width;
  g.rows = tag.total_width;
  g.cell_size = tag.CellSize(size);
  g.x0 = -tag.HalfExtent(size);
  g.y0 = g.x0;
  g.values.resize(tag.black.size());
  for (std::size_t i = 0; i < tag.black.size(); ++i)
    g.values[i] = tag.black[i] ? black_dn : white_dn;
  PlanarObject o;
  o.rotation = rotation;
  o.translation = translation;
  o.texture = std::move(g);
  ValidateObject(o);
  return o;
}

std::array<Eigen::Vector3d, 4> TagCornersWorld(double size, const Eigen::Matrix3d& rotation,
                                               const Eigen::Vector3d& translation) {
  std::array<Eigen::Vector3d, 4> out;
  const auto c = TagCorners(size);
  for (int i = 0; i < 4; ++i)
    out[i] = rotation * Eigen::Vector3d(c[i].x(), c[i].y(), 0.0) + translation;
  return out;
}

}  // namespace kt::synthetic
