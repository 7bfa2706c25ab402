// A ray-casting renderer of planar textured objects through the exact camera model.
//
// For every sub-sample position (u, v) of a pixel the renderer finds the undistorted normalized
// coordinates through the camera's distortion model (kt::Camera: radial–tangential or fisheye),
// intersects the ray with every candidate object's plane, keeps the nearest front-facing hit
// inside the object's extent and point-samples its texture; the pixel value is the mean over the
// sub-samples (anti-aliased coverage). Rays that hit nothing take the background grey level.
// A bent object (PlanarObject::bend) is intersected exactly: the ray's near intersection with its
// cylinder, if on the front half within a quarter turn of the tangent line, gives the texture point
// by TexturePointOf and competes in depth with the other objects' hits.
//
// Pixel convention (OpenCV's): pixel centres at integer coordinates, (0, 0) is the centre of the
// top-left pixel, pixel (i, j) covers [i − 0.5, i + 0.5] × [j − 0.5, j + 0.5].
//
// Undistortion: the normalized coordinates of every pixel corner (i − 0.5, j − 0.5) are computed
// once per camera with Camera::Undistort; a sub-sample starts from the bilinear interpolation of
// its pixel's four corners and takes one Newton step on the camera's forward distortion
// (kt::DistortNormalized; analytic Jacobian taken at the pixel centre). Measured reprojection
// error ≤ 2e-6 px on 720p radial–tangential (k1 up to −0.45) and fisheye lenses; Undistort()
// below runs the same computation, for tests.
//
// Work is limited to the projected bounding box of each object (its boundary projected with
// Camera::Project, plus a margin; the whole image when part of the boundary has no image). A
// pixel whose four corners all fall, with a margin of 1 % of the pixel's footprint, inside one
// cell of a grid texture that is in front of every other candidate at all four corners, or outside
// every object, is filled without sub-sampling: the result is the same as sub-sampling it. A bent
// object's box also covers its silhouette and interior lines (one more pixel of margin); there the
// same holds with bounds taken from the pixel's corner rays on all its rays' hits (their angle
// round the axis, position along it and depth), and a pixel with a bent candidate that has no
// such bounds (part of it misses or grazes the surface) is sub-sampled.
//
// Output is deterministic: the same inputs and seed give the same bytes for any thread count.
#pragma once

#include "kinetrace/core/camera.h"
#include "kinetrace/synthetic/planar_object.h"

#include <Eigen/Core>

#include <cstdint>
#include <functional>
#include <optional>
#include <vector>

namespace kt::synthetic {

// An 8-bit grey image, row-major, tightly packed (stride = width).
struct GrayImage {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> pixels;

  std::uint8_t at(int x, int y) const { return pixels[static_cast<std::size_t>(y) * width + x]; }
};

// A float image (DN, not clamped), row-major, tightly packed.
struct FloatImage {
  int width = 0;
  int height = 0;
  std::vector<float> pixels;

  float at(int x, int y) const { return pixels[static_cast<std::size_t>(y) * width + x]; }
};

struct RenderOptions {
  // n: every pixel that needs sub-sampling gets n×n samples in the "multi-jittered" canonical
  // arrangement without jitter: sample (i, j), i, j ∈ [0, n), sits at
  //   (i + (j + 0.5)/n)/n − 0.5,  (j + (i + 0.5)/n)/n − 0.5   (pixel-local, centre 0),
  // which is stratified on the n×n grid and whose n² x (and y) offsets are all distinct and evenly
  // spaced, so an axis-aligned edge is resolved to 1/(2n²) of a pixel. 1 ≤ n ≤ 64.
  int supersampling = 4;
  // Grey level of rays that hit nothing (DN).
  float background_dn = 180.0f;
  // Gaussian defocus blur applied to the rendered radiance, standard deviation in pixels (0 =
  // none). Kernel radius ceil(4σ), borders replicated.
  double blur_sigma_px = 0.0;
  // Gaussian photometric noise added after the blur, standard deviation in DN (0 = none).
  double noise_sigma_dn = 2.0;
  // Seed of the noise; the noise of pixel k is a function of (seed, k) only.
  std::uint64_t seed = 0;
  // Worker threads across image rows (kt::ParallelFor); 0 = all cores. The image does not
  // depend on it.
  int threads = 0;
};

// The scene at time t (s). For a rolling-shutter exposure it is called from several threads at
// once and should return the same objects in the same order at nearby times (objects that appear
// or vanish within a frame are handled, at a cost in speed).
using SceneAtTime = std::function<std::vector<PlanarObject>(double t)>;

// When each image row collects light.
struct ExposureTiming {
  // The frame's time (s): the centre of the exposure of the middle row, (height − 1)/2.
  double time_s = 0.0;
  // Exposure time (s, ≥ 0; 0 = an instant) and the sub-exposures averaged over it (1–64),
  // centred on each row's time: sub-exposure k of n at exposure·((k + 0.5)/n − 0.5).
  double exposure_s = 0.0;
  int exposure_samples = 1;
  // Rolling shutter: row r is exposed (r − (height − 1)/2)·line_delay_s after the frame's time
  // (s per row, 0–1 ms; 0 = global shutter).
  double line_delay_s = 0.0;

  // The exposure centre of `row` in an image `height` rows tall.
  double RowTime(int row, int height) const;
};

// The image of the objects that stood still in an exposure (the same pose and grid texture at
// every instant), kept by RenderExposure for the next exposure of the same camera: a later
// exposure whose still objects are the same (and rendered with the same supersampling and
// background) reuses it. Not shared between threads.
struct StillLayer {
  std::vector<PlanarObject> objects;
  FloatImage image;
  int supersampling = 0;
  float background_dn = 0.0f;
};

class Renderer {
 public:
  // Precomputes the undistortion map of `camera`, whose image size must be known (> 0). The
  // camera's pose is the world→camera pose used for rendering. Throws kt::Error (kBadInput) for
  // an unknown image size or threads < 0. `threads` (0 = all cores) computes the undistortion map.
  explicit Renderer(const Camera& camera, int threads = 0);

  const Camera& camera() const { return camera_; }
  int width() const { return camera_.width(); }
  int height() const { return camera_.height(); }

  // Moves the camera (world→camera, see kt::Camera::set_pose); the undistortion map stays valid.
  void set_pose(const Eigen::Matrix3d& rotation, const Eigen::Vector3d& translation);

  // The anti-aliased radiance (DN) of the scene before blur, noise and quantisation. Throws
  // kt::Error (kBadInput) for an invalid object (see ValidateObject) or invalid options.
  FloatImage RenderRadiance(const std::vector<PlanarObject>& scene,
                            const RenderOptions& options) const;

  // RenderRadiance, then blur, noise and rounding to 8 bits (clamped to [0, 255]).
  GrayImage Render(const std::vector<PlanarObject>& scene, const RenderOptions& options) const;

  // The radiance of an exposure (before blur, noise and quantisation): every row the mean of its
  // sub-exposures (equal weights), each rendered from scene_at(row time + shift). With a global
  // shutter the result equals the mean of RenderRadiance over the sub-exposure scenes. Throws
  // kt::Error (kBadInput) for invalid options or timing.
  // `still` (optional) keeps the still objects' image between exposures of this renderer's camera
  // (see StillLayer); the result is the same with or without it.
  FloatImage RenderExposure(const SceneAtTime& scene_at, const ExposureTiming& timing,
                            const RenderOptions& options, StillLayer* still = nullptr) const;

  // The depth (camera z, metres) of the nearest front-facing surface through pixel centres; +inf
  // where the ray hits nothing. `step` > 1 (≤ 64): one ray per step × step block (its middle
  // pixel), the block filled with it. Throws kt::Error (kBadInput) for a step outside 1–64.
  FloatImage RenderDepth(const std::vector<PlanarObject>& scene, int step = 1) const;

  // Motion blur: the mean of the radiance of every sub-exposure scene (equal weights), then blur,
  // noise and quantisation as Render. Throws kt::Error for an empty list.
  GrayImage RenderMotionBlurred(const std::vector<std::vector<PlanarObject>>& sub_exposures,
                                const RenderOptions& options) const;

  // The undistorted normalized coordinates (x/z, y/z) of the pixel position (u, v) as the
  // renderer computes them (map interpolation + one Newton step); std::nullopt where the camera
  // has no preimage (see Camera::Undistort) or outside [−0.5, width − 0.5] × [−0.5, height − 0.5].
  std::optional<Eigen::Vector2d> Undistort(double u, double v) const;

 private:
  struct Work;
  void InitWork(const RenderOptions& options, Work* work) const;
  // Renders rows [row_begin, row_end) into `out` (row row_begin first, stride = width), leaving
  // pixels that no object covers as they are.
  void RenderRows(const Work& work, int row_begin, int row_end, float* out) const;

  Camera camera_;
  int threads_;
  bool pinhole_;             // no distortion: the map is exact and linear
  double dist_[8] = {};      // coefficients padded with zeros
  std::vector<double> map_;  // (width+1)·(height+1) pixel corners, (x, y) pairs; NaN = none
};

// Applies blur, noise and quantisation of `options` to a radiance image (as Render does).
GrayImage FinishImage(const FloatImage& radiance, const RenderOptions& options);

}  // namespace kt::synthetic
