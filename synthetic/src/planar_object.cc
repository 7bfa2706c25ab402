#include "kinetrace/synthetic/planar_object.h"

#include "kinetrace/core/error.h"
#include "kinetrace/core/rotation.h"

#include <algorithm>
#include <cmath>
#include <random>

namespace kt::synthetic {

PlaneExtent ExtentOf(const PlanarObject& object) {
  if (const auto* g = std::get_if<GridTexture>(&object.texture)) {
    return {g->x0, g->x0 + g->cols * g->cell_size, g->y0, g->y0 + g->rows * g->CellHeight()};
  }
  const auto& f = std::get<FunctionTexture>(object.texture);
  return {f.x_min, f.x_max, f.y_min, f.y_max};
}

Eigen::Vector3d SurfacePoint(const PlanarObject& object, double x, double y) {
  if (!object.bend.bent()) return Eigen::Vector3d(x, y, 0.0);
  const double r = object.bend.radius_m;
  const Eigen::Vector2d a = object.bend.axis;
  const Eigen::Vector2d c(a.y(), -a.x());
  const double s = x * c.x() + y * c.y(), l = x * a.x() + y * a.y();
  const double across = r * std::sin(s / r);
  return Eigen::Vector3d(l * a.x() + across * c.x(), l * a.y() + across * c.y(),
                         r * (1.0 - std::cos(s / r)));
}

Eigen::Vector3d WorldSurfacePoint(const PlanarObject& object, double x, double y) {
  return object.rotation * SurfacePoint(object, x, y) + object.translation;
}

Eigen::Vector2d TexturePointOf(const PlanarObject& object, const Eigen::Vector3d& p) {
  if (!object.bend.bent()) return p.head<2>();
  const double r = object.bend.radius_m;
  const Eigen::Vector2d a = object.bend.axis;
  const Eigen::Vector2d c(a.y(), -a.x());
  const double l = p.x() * a.x() + p.y() * a.y();
  const double s = r * std::atan2(p.x() * c.x() + p.y() * c.y(), r - p.z());
  return l * a + s * c;
}

void ValidateObject(const PlanarObject& object) {
  if (!object.rotation.allFinite() || !object.translation.allFinite() ||
      !IsRotationMatrix(object.rotation, 1e-6)) {
    throw Error::BadInput("", "planar object: pose must be finite with an orthonormal rotation");
  }
  const Bend& b = object.bend;
  if (!std::isfinite(b.radius_m) || !(b.radius_m >= 0.0)) {
    throw Error::BadInput("", "planar object: bend radius must be finite and ≥ 0");
  }
  if (b.bent()) {
    if (!b.axis.allFinite() || std::abs(b.axis.norm() - 1.0) > 1e-9) {
      throw Error::BadInput("", "planar object: bend axis must be a unit vector");
    }
    if (object.two_sided) {
      throw Error::BadInput("", "planar object: a bent object cannot be two-sided");
    }
    const PlaneExtent e = ExtentOf(object);
    const Eigen::Vector2d c(b.axis.y(), -b.axis.x());
    double reach = 0.0;
    for (double x : {e.x_min, e.x_max}) {
      for (double y : {e.y_min, e.y_max}) reach = std::max(reach, std::abs(x * c.x() + y * c.y()));
    }
    if (reach > 0.5 * M_PI * b.radius_m) {
      throw Error::BadInput("",
                            "planar object: bent more than a quarter turn either side of its "
                            "axis (radius too small for its extent)");
    }
  }
  if (const auto* g = std::get_if<GridTexture>(&object.texture)) {
    if (g->cols < 1 || g->rows < 1) {
      throw Error::BadInput("", "grid texture: needs at least one row and one column");
    }
    if (!std::isfinite(g->cell_size) || !(g->cell_size > 0.0) || !std::isfinite(g->cell_height) ||
        !(g->cell_height >= 0.0) || !std::isfinite(g->x0) || !std::isfinite(g->y0)) {
      throw Error::BadInput("",
                            "grid texture: cell size must be positive, cell height ≥ 0, "
                            "origin finite");
    }
    if (g->values.size() != static_cast<std::size_t>(g->cols) * static_cast<std::size_t>(g->rows)) {
      throw Error::BadInput("", "grid texture: " + std::to_string(g->values.size()) +
                                    " values for " + std::to_string(g->cols) + "×" +
                                    std::to_string(g->rows) + " cells");
    }
    for (float v : g->values) {
      if (!std::isfinite(v)) throw Error::BadInput("", "grid texture: non-finite grey level");
    }
    return;
  }
  const auto& f = std::get<FunctionTexture>(object.texture);
  if (!f.value) throw Error::BadInput("", "function texture: no function");
  if (!std::isfinite(f.x_min) || !std::isfinite(f.x_max) || !std::isfinite(f.y_min) ||
      !std::isfinite(f.y_max) || !(f.x_max > f.x_min) || !(f.y_max > f.y_min)) {
    throw Error::BadInput("", "function texture: extent must be finite and non-empty");
  }
}

PlanarObject MakeRandomBlockWall(const Eigen::Matrix3d& rotation,
                                 const Eigen::Vector3d& translation, int cols, int rows,
                                 double cell_size, float min_dn, float max_dn, std::uint64_t seed) {
  if (cols < 1 || rows < 1 || !std::isfinite(cell_size) || !(cell_size > 0.0) ||
      static_cast<double>(cols) * rows > 1e8) {
    throw Error::BadInput("", "wall: cols, rows ≥ 1 (at most 1e8 cells) and cell size > 0");
  }
  if (!std::isfinite(min_dn) || !std::isfinite(max_dn) || max_dn < min_dn) {
    throw Error::BadInput("", "wall: grey range must be finite with min ≤ max");
  }
  GridTexture g;
  g.cols = cols;
  g.rows = rows;
  g.cell_size = cell_size;
  g.x0 = -0.5 * cols * cell_size;
  g.y0 = -0.5 * rows * cell_size;
  g.values.resize(static_cast<std::size_t>(cols) * rows);
  std::mt19937_64 rng(seed);
  // Uniform from the raw 64-bit output (std::uniform_real_distribution is not specified
  // bit-exactly across standard libraries).
  for (float& v : g.values) {
    const double u = static_cast<double>(rng() >> 11) * 0x1.0p-53;
    v = static_cast<float>(min_dn + u * (max_dn - min_dn));
  }
  PlanarObject o;
  o.rotation = rotation;
  o.translation = translation;
  o.texture = std::move(g);
  ValidateObject(o);
  return o;
}

}  // namespace kt::synthetic
