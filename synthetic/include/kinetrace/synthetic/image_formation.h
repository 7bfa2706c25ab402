// What a real camera does to the radiance its optics collect, after the renderer: lens
// falloff (vignetting), defocus that depends on each pixel's depth (thin lens), and the sensor —
// photon shot noise and read noise in electrons, analogue gain, ADC quantisation, and per-frame
// gain flicker (auto exposure). Deterministic: the same inputs and seed give the same image for
// any thread count.
//
// Radiance is in DN of the ideal 8-bit image (what the renderer returns): the level a pixel reads
// at unit vignetting and gain when the exposure is set so that 255 DN is the sensor's full well.
#pragma once

#include <cstdint>

#include "kinetrace/core/camera.h"
#include "kinetrace/synthetic/render.h"

namespace kt::synthetic {

struct LensOptions {
  // Thin-lens defocus. f_number N (0 = no defocus: every depth sharp), focus distance (m, > focal
  // length) and pixel pitch (µm; the focal length in metres is fx · pitch). A point at depth Z
  // spreads to a disc of diameter c = (f/N) · f · |Z − Z_f| / (Z · (Z_f − f)); it is blurred by
  // a Gaussian of the disc's second moment, σ = c/4 (pixels), added in quadrature to the optics'
  // blur (RenderOptions::blur_sigma_px). Depth +inf (nothing hit): the limit Z → ∞.
  double f_number = 0.0;
  double focus_distance_m = 3.0;
  double pixel_pitch_um = 3.0;
  // Relative illumination at the image corners (0.2–1; 1 = none): the natural cos⁴-type falloff
  // V(r) = (1 + a r²)^−2 with r the distance from the principal point over its distance to the
  // farthest image corner and a chosen so that V(1) = corner_illumination.
  double corner_illumination = 1.0;

  bool defocus() const { return f_number > 0.0; }
};

struct SensorOptions {
  // false: no sensor model — RenderOptions' Gaussian noise in DN (the ideal images).
  bool enabled = false;
  double full_well_e = 6000.0;  // electrons at 255 DN and gain 1 (> 0)
  double read_noise_e = 2.0;    // read noise, electrons RMS (≥ 0)
  // Analogue gain (ISO, ≥ 1): the exposure collects 1/gain of the light and the signal is
  // amplified by `gain` — same mean level, more shot and read noise in DN.
  double gain = 1.0;
  int adc_bits = 10;  // 8–12; the stored image is 8-bit (codes rescaled and rounded)
  // Per-frame relative brightness change of auto exposure: the frame's light is multiplied by
  // exp(flicker_sigma · n), n a standard normal deviate per (seed) (0–0.5).
  double flicker_sigma = 0.0;
};

// Throws kt::Error (kUsage) naming the parameter outside its range.
void ValidateLens(const LensOptions& lens);
void ValidateSensor(const SensorOptions& sensor);

// The defocus blur σ (pixels) of a point at depth `depth_m` (> 0; +inf allowed) for a camera of
// focal length `fx_px`; 0 without defocus.
double DefocusSigmaPx(const LensOptions& lens, double fx_px, double depth_m);

// The relative illumination V at pixel (u, v) of `camera` (principal point, image size).
double Vignetting(const LensOptions& lens, const Camera& camera, double u, double v);

// Lens effects on `radiance`: defocus by each pixel's depth (`depth`, same size; see
// Renderer::RenderDepth) combined with `base_blur_sigma_px` — a separable Gaussian whose σ is
// the pixel's own, borders replicated — then vignetting. Without defocus the blur is the
// uniform base blur. Throws kt::Error (kBadInput) for images of different sizes.
FloatImage ApplyLens(const FloatImage& radiance, const FloatImage& depth, const Camera& camera,
                     const LensOptions& lens, double base_blur_sigma_px, int threads = 0);

// The frame's flicker factor exp(flicker_sigma · n(seed)).
double FlickerFactor(const SensorOptions& sensor, std::uint64_t seed);

// The sensor's 8-bit image of `radiance` (after ApplyLens): electrons e = radiance · flicker ·
// full_well / (255 · gain); shot noise of variance e and read noise (Gaussian, truncated at
// ±4.3 σ); DN = e · gain · 255 / full_well, quantised to adc_bits, clamped, rescaled to 8 bits.
// The noise of pixel k depends on (seed, k) only.
GrayImage SenseImage(const FloatImage& radiance, const SensorOptions& sensor, double flicker,
                     std::uint64_t seed, int threads = 0);

}  // namespace kt::synthetic
