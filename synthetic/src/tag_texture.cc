#include "kinetrace/synthetic/tag_texture.h"

#include "kinetrace/core/error.h"

#include <apriltag/apriltag.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag25h9.h>
#include <apriltag/tag36h10.h>
#include <apriltag/tag36h11.h>
#include <apriltag/tagCircle21h7.h>
#include <apriltag/tagCircle49h12.h>
#include <apriltag/tagCustom48h12.h>
#include <apriltag/tagStandard41h12.h>
#include <apriltag/tagStandard52h13.h>

#include <cmath>
#include <memory>

namespace kt::synthetic {
namespace {

struct FamilyEntry {
  const char* name;
  apriltag_family_t* (*create)();
  void (*destroy)(apriltag_family_t*);
};

constexpr FamilyEntry kFamilies[] = {
    {"tag36h11", tag36h11_create, tag36h11_destroy},
    {"tag36h10", tag36h10_create, tag36h10_destroy},
    {"tag25h9", tag25h9_create, tag25h9_destroy},
    {"tag16h5", tag16h5_create, tag16h5_destroy},
    {"tagCircle21h7", tagCircle21h7_create, tagCircle21h7_destroy},
    {"tagCircle49h12", tagCircle49h12_create, tagCircle49h12_destroy},
    {"tagCustom48h12", tagCustom48h12_create, tagCustom48h12_destroy},
    {"tagStandard41h12", tagStandard41h12_create, tagStandard41h12_destroy},
    {"tagStandard52h13", tagStandard52h13_create, tagStandard52h13_destroy},
};

// The family struct, owned (destroyed with the family's own destructor).
struct FamilyDeleter {
  void (*destroy)(apriltag_family_t*);
  void operator()(apriltag_family_t* f) const { destroy(f); }
};
using FamilyPtr = std::unique_ptr<apriltag_family_t, FamilyDeleter>;

FamilyPtr OpenFamily(const std::string& name) {
  for (const FamilyEntry& e : kFamilies) {
    if (name == e.name) return FamilyPtr(e.create(), FamilyDeleter{e.destroy});
  }
  std::string known;
  for (const FamilyEntry& e : kFamilies) known += std::string(known.empty() ? "" : ", ") + e.name;
  throw Error::BadInput("", "unknown AprilTag family '" + name + "' (known: " + known + ")");
}

}  // namespace

std::optional<std::array<int, 2>> TagPattern::CellAt(double x, double y, double size) const {
  const double c = CellSize(size);
  const double h = HalfExtent(size);
  const double fc = std::floor((x + h) / c);
  const double fr = std::floor((y + h) / c);
  if (!(fc >= 0.0 && fc < total_width && fr >= 0.0 && fr < total_width)) return std::nullopt;
  return std::array<int, 2>{static_cast<int>(fc), static_cast<int>(fr)};
}

const std::vector<std::string>& TagFamilyNames() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> v;
    for (const FamilyEntry& e : kFamilies) v.emplace_back(e.name);
    return v;
  }();
  return names;
}

int TagFamilySize(const std::string& family) {
  return static_cast<int>(OpenFamily(family)->ncodes);
}

TagPattern MakeTagPattern(const std::string& family, int id) {
  const FamilyPtr fam = OpenFamily(family);
  if (id < 0 || static_cast<std::uint32_t>(id) >= fam->ncodes) {
    throw Error::BadInput("", "tag id " + std::to_string(id) + " outside " + family + " (0–" +
                                  std::to_string(fam->ncodes - 1) + ")");
  }
  const int tw = fam->total_width;
  const int wb = fam->width_at_border;
  if (tw <= 0 || wb <= 0 || wb > tw || (tw - wb) % 2 != 0 || fam->nbits > 64) {
    throw Error::Internal("libapriltag family " + family + " has an unexpected layout");
  }
  TagPattern p;
  p.family = family;
  p.id = id;
  p.total_width = tw;
  p.width_at_border = wb;
  p.black.assign(static_cast<std::size_t>(tw) * tw, 1);

  // The white ring, one cell wide.
  const int ring = wb + (fam->reversed_border ? 0 : 2);
  const int r0 = (tw - ring) / 2;
  const int r1 = r0 + ring - 1;
  for (int k = r0; k <= r1; ++k) {
    p.black[r0 * tw + k] = 0;
    p.black[r1 * tw + k] = 0;
    p.black[k * tw + r0] = 0;
    p.black[k * tw + r1] = 0;
  }
  // The data bits (bit_x, bit_y are signed offsets from the quad's top-left cell, stored as
  // uint32_t by libapriltag).
  const int b = (tw - wb) / 2;
  const std::uint64_t code = fam->codes[id];
  for (std::uint32_t i = 0; i < fam->nbits; ++i) {
    const int col = static_cast<std::int32_t>(fam->bit_x[i]) + b;
    const int row = static_cast<std::int32_t>(fam->bit_y[i]) + b;
    if (col < 0 || col >= tw || row < 0 || row >= tw) {
      throw Error::Internal("libapriltag family " + family + " has a bit outside the pattern");
    }
    const bool one = (code >> (fam->nbits - 1 - i)) & 1u;
    p.black[row * tw + col] = one ? 0 : 1;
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
