// Planar textured objects: the things the renderer draws (tags, calibration boards, walls).
//
// Every object is a rectangle in its own plane. Plane frame: x right, y down as seen from the
// front, z into the surface (so a viewer in front of the object sits at negative z). The pose
// maps plane to world coordinates: X_world = rotation·(x, y, 0) + translation, in metres. Only the
// front face is drawn unless `two_sided` is set.
//
// A bent object (Bend::radius_m > 0) is the same rectangle wrapped, without stretching, round a
// cylinder behind it, like a printed label on a limb: the cylinder's axis runs along the plane
// direction `axis` through (0, 0, radius) and touches the plane along the line through the origin;
// the texture point (x, y) sits at arc length s = (x, y)·c across the axis and l = (x, y)·a along
// it (a = axis, c = (a_y, −a_x)), at SurfacePoint(object, x, y) (see there). Its corners and edges
// move away from a viewer in front; only the front of the surface is drawn.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <functional>
#include <variant>
#include <vector>

namespace kt::synthetic {

// A piecewise-constant texture: `rows` × `cols` cells of width `cell_size` and height
// CellHeight() (metres; square unless `cell_height` is set), cell (col, row) covering
// x ∈ [x0 + col·cell_size, x0 + (col+1)·cell_size), y ∈ [y0 + row·h, y0 + (row+1)·h) with
// h = CellHeight(). The grid is also the object's extent. `values` holds rows·cols grey levels
// (DN, 0–255), row-major. A 1×1 grid with cell_height set is a uniform rectangle.
struct GridTexture {
  int cols = 0;
  int rows = 0;
  double cell_size = 0.0;
  double x0 = 0.0;
  double y0 = 0.0;
  std::vector<float> values;
  double cell_height = 0.0;  // 0: square cells (height = cell_size)

  double CellHeight() const { return cell_height > 0.0 ? cell_height : cell_size; }
};

// A texture given as a function of the plane point (x, y) in metres, returning DN, on the
// rectangle [x_min, x_max] × [y_min, y_max] (the object's extent). The function is point-sampled
// at every sub-sample; it must be deterministic and safe to call from several threads at once.
struct FunctionTexture {
  std::function<float(double x, double y)> value;
  double x_min = 0.0;
  double x_max = 0.0;
  double y_min = 0.0;
  double y_max = 0.0;
};

// The wrap of a bent object (see the top of this file). radius_m = 0: flat.
struct Bend {
  double radius_m = 0.0;                         // cylinder radius (m), 0 or > 0
  Eigen::Vector2d axis = Eigen::Vector2d(0, 1);  // the cylinder's axis in the plane (unit vector)

  bool bent() const { return radius_m > 0.0; }
};

struct PlanarObject {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();  // plane → world
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();   // metres
  std::variant<GridTexture, FunctionTexture> texture;
  bool two_sided = false;  // flat objects only
  Bend bend;
};

// The extent of an object in plane coordinates (metres).
struct PlaneExtent {
  double x_min, x_max, y_min, y_max;
};
PlaneExtent ExtentOf(const PlanarObject& object);

// The point of the object's surface that carries texture point (x, y) (metres), in the plane
// frame: (x, y, 0) when flat; bent: l·(a, 0) + r·sin(s/r)·(c, 0) + (0, 0, r·(1 − cos(s/r))) with
// r = bend.radius_m and a, c, s, l as at the top of this file. World: rotation·p + translation.
Eigen::Vector3d SurfacePoint(const PlanarObject& object, double x, double y);
Eigen::Vector3d WorldSurfacePoint(const PlanarObject& object, double x, double y);

// The inverse of SurfacePoint on a bent object: the texture point (x, y) of the surface point
// `p` (plane frame) found by its angle round the axis, atan2(p·c, r − p_z), within ±π/2.
Eigen::Vector2d TexturePointOf(const PlanarObject& object, const Eigen::Vector3d& p);

// Checks an object: finite pose with an orthonormal rotation (det +1, tolerance 1e-6); a bend
// with a finite radius ≥ 0 and, when bent, a unit axis (tolerance 1e-9), not two-sided, and no
// texture point more than a quarter turn (π/2·radius of arc) from the axis; a grid
// with cols, rows ≥ 1, cell_size > 0 and finite, cell_height ≥ 0 and finite, finite origin and
// rows·cols finite values; or a function texture with a callable and a finite, non-empty extent.
// Throws kt::Error (kBadInput) naming the problem.
void ValidateObject(const PlanarObject& object);

// A deterministic textured wall: a `cols` × `rows` grid of square cells of edge `cell_size`
// (metres), centred on the plane origin, each cell a grey level drawn uniformly from
// [min_dn, max_dn] by a generator seeded with `seed` (std::mt19937_64, so the same seed gives
// the same wall on every platform). Throws kt::Error for non-positive sizes.
PlanarObject MakeRandomBlockWall(const Eigen::Matrix3d& rotation,
                                 const Eigen::Vector3d& translation, int cols, int rows,
                                 double cell_size, float min_dn, float max_dn, std::uint64_t seed);

}  // namespace kt::synthetic
