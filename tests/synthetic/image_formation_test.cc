// Tests of the image formation after the renderer against closed forms: the sensor's noise
// variance (shot + read noise through gain and quantisation), the flicker's spread, the
// vignetting's corner illumination, the thin-lens defocus σ and the blur an edge gets from it,
// and the rolling-shutter exposure (every row at its own time; a static scene unchanged).
#include "kinetrace/synthetic/image_formation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/synthetic/render.h"

namespace kt::synthetic {
namespace {

using Vec3 = Eigen::Vector3d;

Camera Pinhole(int w = 640, int h = 480) {
  return Camera("pin", w, h, 1000.0, 1000.0, (w - 1) / 2.0, (h - 1) / 2.0, 0.0,
                DistortionModel::kRadialTangential, {0, 0, 0, 0});
}

FloatImage Uniform(int w, int h, float value) {
  FloatImage f;
  f.width = w;
  f.height = h;
  f.pixels.assign(static_cast<std::size_t>(w) * h, value);
  return f;
}

void MeanAndVariance(const GrayImage& img, double* mean, double* var) {
  double s = 0.0, s2 = 0.0;
  for (std::uint8_t p : img.pixels) {
    s += p;
    s2 += double(p) * p;
  }
  const double n = static_cast<double>(img.pixels.size());
  *mean = s / n;
  *var = s2 / n - *mean * *mean;
}

TEST(SensorTest, NoiseVarianceIsShotPlusReadNoiseThroughTheGain) {
  // 128 DN with a 6000 e⁻ full well: 3011.8 e⁻ at gain 1, a quarter of that at gain 4. Variance
  // in DN² = (e + read²)·(gain·255/6000)² plus the 8-bit output rounding (1/12 DN²).
  for (double gain : {1.0, 4.0}) {
    SensorOptions s;
    s.enabled = true;
    s.full_well_e = 6000.0;
    s.read_noise_e = 3.0;
    s.gain = gain;
    s.adc_bits = 12;
    const GrayImage img = SenseImage(Uniform(800, 600, 128.0f), s, 1.0, 7);
    double mean, var;
    MeanAndVariance(img, &mean, &var);
    const double e = 128.0 * 6000.0 / (255.0 * gain);
    const double dn_per_e = gain * 255.0 / 6000.0;
    const double expected = (e + 9.0) * dn_per_e * dn_per_e + 1.0 / 12.0;
    EXPECT_NEAR(mean, 128.0, 0.05) << gain;
    EXPECT_NEAR(var / expected, 1.0, 0.03) << gain << ": " << var << " vs " << expected;
  }
}

TEST(SensorTest, DeterministicPerSeedAndThreadCount) {
  SensorOptions s;
  s.enabled = true;
  const FloatImage f = Uniform(321, 123, 90.0f);
  const GrayImage a = SenseImage(f, s, 1.0, 11, 1);
  EXPECT_EQ(a.pixels, SenseImage(f, s, 1.0, 11, 2).pixels);
  EXPECT_NE(a.pixels, SenseImage(f, s, 1.0, 12, 1).pixels);
}

TEST(SensorTest, EightBitAdcQuantisesToWholeLevelsAndClampsAtFullScale) {
  SensorOptions s;
  s.enabled = true;
  s.adc_bits = 8;
  s.read_noise_e = 0.0;
  s.full_well_e = 1e6;  // shot noise 0.16 DN at 100 DN: within ±0.5 DN (3.1 σ) almost always
  const GrayImage img = SenseImage(Uniform(100, 100, 100.0f), s, 1.0, 3);
  int at_100 = 0;
  for (std::uint8_t p : img.pixels) at_100 += p == 100;
  EXPECT_GT(at_100, 9950);
  const GrayImage bright = SenseImage(Uniform(10, 10, 400.0f), s, 1.0, 3);
  for (std::uint8_t p : bright.pixels) EXPECT_EQ(p, 255);
}

TEST(SensorTest, FlickerIsLogNormalWithTheGivenSpread) {
  SensorOptions s;
  s.flicker_sigma = 0.05;
  double sum = 0.0, sum2 = 0.0;
  const int n = 4000;
  for (int k = 0; k < n; ++k) {
    const double l = std::log(FlickerFactor(s, static_cast<std::uint64_t>(k)));
    sum += l;
    sum2 += l * l;
  }
  const double mean = sum / n;
  EXPECT_NEAR(mean, 0.0, 0.004);
  EXPECT_NEAR(std::sqrt(sum2 / n - mean * mean), 0.05, 0.0025);
  EXPECT_EQ(FlickerFactor(s, 5), FlickerFactor(s, 5));
  s.flicker_sigma = 0.0;
  EXPECT_EQ(FlickerFactor(s, 5), 1.0);
  // The image's level follows the factor.
  SensorOptions on;
  on.enabled = true;
  double m1, m2, v;
  MeanAndVariance(SenseImage(Uniform(200, 200, 100.0f), on, 1.0, 1), &m1, &v);
  MeanAndVariance(SenseImage(Uniform(200, 200, 100.0f), on, 1.1, 1), &m2, &v);
  EXPECT_NEAR(m2 / m1, 1.1, 0.002);
}

TEST(LensTest, VignettingReachesTheCornerIlluminationAtTheCorners) {
  LensOptions l;
  l.corner_illumination = 0.6;
  const Camera cam = Pinhole(640, 480);
  EXPECT_NEAR(Vignetting(l, cam, cam.cx(), cam.cy()), 1.0, 1e-12);
  EXPECT_NEAR(Vignetting(l, cam, -0.5, -0.5), 0.6, 1e-12);
  EXPECT_NEAR(Vignetting(l, cam, 639.5, 479.5), 0.6, 1e-12);
  const FloatImage out = ApplyLens(Uniform(640, 480, 200.0f), FloatImage{}, cam, l, 0.0);
  EXPECT_NEAR(out.at(320, 240), 200.0 * Vignetting(l, cam, 320, 240), 1e-3);
  EXPECT_NEAR(out.at(0, 0), 200.0 * Vignetting(l, cam, 0, 0), 1e-3);
  EXPECT_LT(out.at(0, 0), 0.62 * 200.0);
  l.corner_illumination = 1.0;
  EXPECT_EQ(Vignetting(l, cam, 0, 0), 1.0);
}

TEST(LensTest, DefocusFollowsTheThinLens) {
  LensOptions l;
  l.f_number = 2.0;
  l.focus_distance_m = 2.0;
  l.pixel_pitch_um = 4.0;
  const double fx = 1000.0;  // f = 4 mm, aperture 2 mm
  const double f = 4e-3, A = 2e-3;
  EXPECT_EQ(DefocusSigmaPx(l, fx, 2.0), 0.0);
  for (double z : {0.5, 1.0, 4.0, 10.0}) {
    const double c = A * f * std::abs(z - 2.0) / (z * (2.0 - f));
    EXPECT_NEAR(DefocusSigmaPx(l, fx, z), 0.25 * c / 4e-6, 1e-9) << z;
  }
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_NEAR(DefocusSigmaPx(l, fx, inf), 0.25 * A * f / (2.0 - f) / 4e-6, 1e-9);
  l.f_number = 0.0;
  EXPECT_EQ(DefocusSigmaPx(l, fx, 0.5), 0.0);
}

// The blur σ of a vertical step edge on row `y`: the second moment of the derivative profile.
double EdgeSigma(const FloatImage& f, int y, int x0, int x1) {
  double m0 = 0.0, m1 = 0.0, m2 = 0.0;
  for (int x = x0; x < x1; ++x) {
    const double d = f.at(x + 1, y) - f.at(x, y);
    const double c = x + 0.5;
    m0 += d;
    m1 += d * c;
    m2 += d * c * c;
  }
  const double mean = m1 / m0;
  return std::sqrt(m2 / m0 - mean * mean);
}

TEST(LensTest, AnEdgeAtADepthIsBlurredByItsDefocusInQuadratureWithTheOptics) {
  // Left half 0, right half 200; the left part at 1 m, the right at 6 m, focus 2 m.
  const Camera cam = Pinhole(400, 100);
  FloatImage f = Uniform(400, 100, 0.0f), depth = Uniform(400, 100, 1.0f);
  for (int y = 0; y < 100; ++y) {
    for (int x = 200; x < 400; ++x) f.pixels[y * 400 + x] = 200.0f;
  }
  LensOptions l;
  l.f_number = 1.4;
  l.focus_distance_m = 2.0;
  l.pixel_pitch_um = 12.0;  // f = 12 mm: a 4.3 px disc at 1 m
  const double base = 0.7;
  const FloatImage near_edge = ApplyLens(f, depth, cam, l, base);
  const double s_near = std::hypot(base, DefocusSigmaPx(l, cam.fx(), 1.0));
  EXPECT_GT(DefocusSigmaPx(l, cam.fx(), 1.0), 1.0);
  // The pixel step's own variance (1/12 px²) adds to the blur's.
  EXPECT_NEAR(EdgeSigma(near_edge, 50, 170, 230), s_near, 0.05);
  const FloatImage sharp = ApplyLens(f, Uniform(400, 100, 2.0f), cam, l, base);
  EXPECT_NEAR(EdgeSigma(sharp, 50, 170, 230), base, 0.05);
  // Mismatched depth image.
  EXPECT_THROW(ApplyLens(f, Uniform(10, 10, 1.0f), cam, l, base), Error);
}

// A black vertical bar 0.08 m wide and 0.4 m tall, centred on the optical axis's row, on a plane
// at 1 m before `cam` (1000 px per metre), its left edge at image column `edge` at time 0, moving
// right at `speed` px/s.
SceneAtTime MovingBar(const Camera& cam, double edge, double speed) {
  const double cx = cam.cx();
  return [edge, speed, cx](double t) {
    GridTexture g;
    g.cols = g.rows = 1;
    g.cell_size = 0.08;
    g.cell_height = 0.4;
    g.x0 = (edge + speed * t - cx) / 1000.0;
    g.y0 = -0.2;
    g.values = {0.0f};
    PlanarObject o;
    o.translation = Vec3(0, 0, 1);
    o.texture = g;
    return std::vector<PlanarObject>{o};
  };
}

// The left edge of the bar on row y: the white (200 DN) mass left of it, from column x0.
double LeftEdge(const FloatImage& f, int y, int x0, int x1) {
  double white = 0.0;
  for (int x = x0; x < x1; ++x) white += f.at(x, y) / 200.0;
  return x0 - 0.5 + white;
}

TEST(RollingShutterTest, EveryRowIsExposedAtItsOwnTime) {
  const Camera cam = Pinhole(640, 480);
  const Renderer r(cam, 1);
  RenderOptions o;
  o.background_dn = 200.0f;
  o.noise_sigma_dn = 0.0;
  o.supersampling = 16;  // edges resolved to 1/512 px
  ExposureTiming timing;
  timing.time_s = 0.01;
  timing.line_delay_s = 40e-6;  // 19.2 ms readout
  const double speed = 1000.0;  // px/s: 0.04 px per row
  const FloatImage f = r.RenderExposure(MovingBar(cam, 250.0, speed), timing, o);
  double worst = 0.0;
  for (int y : {45, 100, 239, 300, 430}) {
    const double expected = 250.0 + speed * timing.RowTime(y, 480);
    worst = std::max(worst, std::abs(LeftEdge(f, y, 200, 270) - expected));
  }
  EXPECT_LT(worst, 0.01);
  // Top and bottom rows of the bar differ by the readout's travel.
  EXPECT_NEAR(LeftEdge(f, 430, 200, 280) - LeftEdge(f, 45, 200, 280), speed * 385 * 40e-6, 0.02);
  // With motion blur on top: each row the mean over its exposure (the same mean edge position).
  timing.exposure_s = 4e-3;
  timing.exposure_samples = 8;
  const FloatImage b = r.RenderExposure(MovingBar(cam, 250.0, speed), timing, o);
  EXPECT_NEAR(LeftEdge(b, 100, 200, 270), 250.0 + speed * timing.RowTime(100, 480), 0.02);
}

TEST(RollingShutterTest, AStaticSceneIsTheGlobalShutterImage) {
  const Camera cam = Pinhole(320, 240);
  const Renderer r(cam, 1);
  RenderOptions o;
  o.noise_sigma_dn = 0.0;
  const SceneAtTime still = MovingBar(cam, 100.3, 0.0);
  ExposureTiming timing;
  const FloatImage global = r.RenderExposure(still, timing, o);
  EXPECT_EQ(global.pixels, r.RenderRadiance(still(0.0), o).pixels);
  EXPECT_LT(global.at(120, 120), 1.0f);  // the bar is in the image
  timing.line_delay_s = 30e-6;
  EXPECT_EQ(r.RenderExposure(still, timing, o).pixels, global.pixels);
  // Thread count does not change a rolling-shutter image.
  timing.exposure_s = 2e-3;
  timing.exposure_samples = 3;
  const SceneAtTime moving = MovingBar(cam, 100.3, 2000.0);
  o.threads = 1;
  const FloatImage one = r.RenderExposure(moving, timing, o);
  o.threads = 2;
  EXPECT_EQ(r.RenderExposure(moving, timing, o).pixels, one.pixels);
  timing.line_delay_s = 2e-3;
  EXPECT_THROW(r.RenderExposure(moving, timing, o), Error);
}

// A static textured wall at 3 m behind a bar moving right at `speed` px/s, starting at `edge`.
SceneAtTime WallAndBar(const Camera& cam, double edge, double speed) {
  const PlanarObject wall = MakeRandomBlockWall(Eigen::Matrix3d::Identity(), Vec3(-3, -2, 3), 30,
                                                20, 0.2, 40.0f, 220.0f, 5);
  const SceneAtTime bar = MovingBar(cam, edge, speed);
  return [wall, bar](double t) {
    std::vector<PlanarObject> objects = {wall};
    for (PlanarObject& o : bar(t)) objects.push_back(std::move(o));
    return objects;
  };
}

TEST(RollingShutterTest, EveryRowEqualsTheWholeImageRenderedAtTheRowsTime) {
  // The still wall is rendered once and the bar per row: each row must be the row of a full render
  // of the scene at that row's time.
  const Camera cam = Pinhole(320, 240);
  const Renderer r(cam, 1);
  RenderOptions o;
  o.noise_sigma_dn = 0.0;
  const SceneAtTime scene = WallAndBar(cam, 120.0, 3000.0);
  ExposureTiming timing;
  timing.time_s = 0.02;
  timing.line_delay_s = 60e-6;
  const FloatImage rs = r.RenderExposure(scene, timing, o);
  for (int v : {0, 41, 119, 120, 200, 239}) {
    const FloatImage full = r.RenderRadiance(scene(timing.RowTime(v, 240)), o);
    for (int u = 0; u < 320; ++u) ASSERT_EQ(rs.at(u, v), full.at(u, v)) << u << "," << v;
  }
}

TEST(MotionBlurTest, StillObjectsRenderedOnceGiveTheMeanOfTheSubExposures) {
  const Camera cam = Pinhole(320, 240);
  const Renderer r(cam, 1);
  RenderOptions o;
  o.noise_sigma_dn = 0.0;
  const SceneAtTime scene = WallAndBar(cam, 120.0, 3000.0);
  ExposureTiming timing;
  timing.time_s = 0.01;
  timing.exposure_s = 4e-3;
  timing.exposure_samples = 5;
  const FloatImage blurred = r.RenderExposure(scene, timing, o);
  FloatImage mean = r.RenderRadiance(scene(timing.time_s - 1.6e-3), o);
  for (int k = 1; k < 5; ++k) {
    const FloatImage f = r.RenderRadiance(scene(timing.time_s + 4e-3 * ((k + 0.5) / 5 - 0.5)), o);
    for (std::size_t i = 0; i < f.pixels.size(); ++i) mean.pixels[i] += f.pixels[i];
  }
  for (float& v : mean.pixels) v *= 0.2f;
  EXPECT_EQ(blurred.pixels, mean.pixels);
  // The still wall kept for the next exposure: the same images with it, and it is reused only
  // for the same still objects.
  StillLayer still;
  EXPECT_EQ(r.RenderExposure(scene, timing, o, &still).pixels, blurred.pixels);
  ASSERT_EQ(still.objects.size(), 1u);
  timing.time_s = 0.03;
  const FloatImage later = r.RenderExposure(scene, timing, o);
  EXPECT_EQ(r.RenderExposure(scene, timing, o, &still).pixels, later.pixels);
  const SceneAtTime other_wall = [&](double t) {
    std::vector<PlanarObject> objects = scene(t);
    objects[0].translation.z() += 0.5;
    return objects;
  };
  EXPECT_EQ(r.RenderExposure(other_wall, timing, o, &still).pixels,
            r.RenderExposure(other_wall, timing, o).pixels);
  timing.line_delay_s = 30e-6;  // rolling shutter: the same layer
  EXPECT_EQ(r.RenderExposure(scene, timing, o, &still).pixels,
            r.RenderExposure(scene, timing, o).pixels);
}

TEST(RenderDepthTest, DepthOfTheNearestSurfaceOrInfinity) {
  const Camera cam = Pinhole(320, 240);
  const Renderer r(cam, 1);
  const std::vector<PlanarObject> bar = MovingBar(cam, 100.0, 0.0)(0.0);
  const FloatImage d = r.RenderDepth(bar);
  EXPECT_NEAR(d.at(120, 120), 1.0, 1e-6);
  EXPECT_TRUE(std::isinf(d.at(20, 120)));
}

}  // namespace
}  // namespace kt::synthetic
