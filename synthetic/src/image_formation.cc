#include "kinetrace/synthetic/image_formation.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/core/parallel.h"
#include "random.h"

namespace kt::synthetic {
namespace {

using internal::Mix;
using internal::NormalTable;

// Blur σ is quantised to this step (pixels) so that kernels can be shared between pixels.
constexpr double kSigmaStep = 0.02;
// Largest defocus blur σ (pixels) applied; a larger disc is clamped to it.
constexpr double kMaxSigmaPx = 25.0;
constexpr long kRowsPerChunk = 16;

void Require(bool ok, const std::string& what) {
  if (!ok) throw Error::Usage("synth: " + what);
}

// A normalised Gaussian kernel of σ = level · kSigmaStep, taps −radius … radius.
struct Kernel {
  int radius = 0;
  std::vector<float> taps;
};

Kernel MakeKernel(int level) {
  Kernel k;
  const double sigma = level * kSigmaStep;
  if (level == 0) {
    k.taps = {1.0f};
    return k;
  }
  k.radius = static_cast<int>(std::ceil(4.0 * sigma));
  std::vector<double> w(2 * k.radius + 1);
  double sum = 0.0;
  for (int i = -k.radius; i <= k.radius; ++i) {
    w[i + k.radius] = std::exp(-0.5 * i * i / (sigma * sigma));
    sum += w[i + k.radius];
  }
  for (double x : w) k.taps.push_back(static_cast<float>(x / sum));
  return k;
}

// One pass of the separable blur with every output pixel's own kernel (`levels`), along x
// (horizontal) or y, borders replicated.
std::vector<float> BlurPass(const std::vector<float>& in, int W, int H,
                            const std::vector<int>& levels, const std::vector<Kernel>& kernels,
                            bool horizontal, int threads) {
  std::vector<float> out(in.size());
  ParallelFor(H, threads, kRowsPerChunk, [&](long r0, long r1) {
    for (int y = static_cast<int>(r0); y < r1; ++y) {
      for (int x = 0; x < W; ++x) {
        const std::size_t k = static_cast<std::size_t>(y) * W + x;
        const Kernel& kern = kernels[levels[k]];
        double sum = 0.0;
        for (int i = -kern.radius; i <= kern.radius; ++i) {
          const int xi = horizontal ? std::clamp(x + i, 0, W - 1) : x;
          const int yi = horizontal ? y : std::clamp(y + i, 0, H - 1);
          sum += kern.taps[i + kern.radius] * in[static_cast<std::size_t>(yi) * W + xi];
        }
        out[k] = static_cast<float>(sum);
      }
    }
  });
  return out;
}

}  // namespace

void ValidateLens(const LensOptions& l) {
  Require(
      std::isfinite(l.f_number) && l.f_number >= 0.0 && (l.f_number == 0.0 || l.f_number >= 0.5),
      "f-number must be 0 (no defocus) or ≥ 0.5");
  Require(std::isfinite(l.focus_distance_m) && l.focus_distance_m > 0.05,
          "focus distance must be more than 0.05 m");
  Require(std::isfinite(l.pixel_pitch_um) && l.pixel_pitch_um >= 0.5 && l.pixel_pitch_um <= 30.0,
          "pixel pitch must be 0.5–30 µm");
  Require(std::isfinite(l.corner_illumination) && l.corner_illumination >= 0.2 &&
              l.corner_illumination <= 1.0,
          "corner illumination (vignetting) must be 0.2–1");
}

void ValidateSensor(const SensorOptions& s) {
  Require(std::isfinite(s.full_well_e) && s.full_well_e >= 100.0 && s.full_well_e <= 1e6,
          "full well must be 100–1e6 electrons");
  Require(std::isfinite(s.read_noise_e) && s.read_noise_e >= 0.0 && s.read_noise_e <= 100.0,
          "read noise must be 0–100 electrons");
  Require(std::isfinite(s.gain) && s.gain >= 1.0 && s.gain <= 64.0, "gain must be 1–64");
  Require(s.adc_bits >= 8 && s.adc_bits <= 12, "ADC bits must be 8–12");
  Require(std::isfinite(s.flicker_sigma) && s.flicker_sigma >= 0.0 && s.flicker_sigma <= 0.5,
          "gain flicker must be 0–0.5");
}

double DefocusSigmaPx(const LensOptions& lens, double fx_px, double depth_m) {
  if (!lens.defocus() || !(depth_m > 0.0)) return 0.0;
  const double pitch = lens.pixel_pitch_um * 1e-6;
  const double f = fx_px * pitch;  // focal length (m)
  const double zf = lens.focus_distance_m;
  if (!(zf > f)) return kMaxSigmaPx;
  const double aperture = f / lens.f_number;
  // |Z − Z_f| / Z → 1 as Z → ∞.
  const double rel = std::isinf(depth_m) ? 1.0 : std::abs(depth_m - zf) / depth_m;
  const double c_m = aperture * f * rel / (zf - f);
  return std::min(kMaxSigmaPx, 0.25 * c_m / pitch);
}

namespace {

// V(r) = (1 + a r²)^−2 of a camera, r² from the principal point over the farthest corner's.
class VignettingModel {
 public:
  VignettingModel(const LensOptions& lens, const Camera& camera)
      : cx_(camera.cx()), cy_(camera.cy()) {
    double r2_max = 0.0;
    for (double cu : {-0.5, camera.width() - 0.5}) {
      for (double cv : {-0.5, camera.height() - 0.5}) {
        r2_max = std::max(r2_max, (cu - cx_) * (cu - cx_) + (cv - cy_) * (cv - cy_));
      }
    }
    a_over_r2_ = (1.0 / std::sqrt(lens.corner_illumination) - 1.0) / r2_max;
  }
  double operator()(double u, double v) const {
    const double q = 1.0 + a_over_r2_ * ((u - cx_) * (u - cx_) + (v - cy_) * (v - cy_));
    return 1.0 / (q * q);
  }

 private:
  double cx_, cy_, a_over_r2_;
};

}  // namespace

double Vignetting(const LensOptions& lens, const Camera& camera, double u, double v) {
  if (lens.corner_illumination >= 1.0) return 1.0;
  return VignettingModel(lens, camera)(u, v);
}

FloatImage ApplyLens(const FloatImage& radiance, const FloatImage& depth, const Camera& camera,
                     const LensOptions& lens, double base_blur_sigma_px, int threads) {
  ValidateLens(lens);
  const int W = radiance.width, H = radiance.height;
  const std::size_t n = static_cast<std::size_t>(W) * H;
  if (W <= 0 || H <= 0 || radiance.pixels.size() != n) {
    throw Error::BadInput("", "lens: radiance image is empty or inconsistent");
  }
  if (lens.defocus() && (depth.width != W || depth.height != H || depth.pixels.size() != n)) {
    throw Error::BadInput("", "lens: the depth image differs in size from the radiance");
  }
  if (!(base_blur_sigma_px >= 0.0) || base_blur_sigma_px > 100.0) {
    throw Error::BadInput("", "lens: base blur σ must be 0–100 px");
  }
  FloatImage out = radiance;
  // Every pixel's blur level, and one kernel per level present.
  std::vector<int> levels(n);
  std::vector<Kernel> kernels;  // by level; empty taps: level not present
  const double base2 = base_blur_sigma_px * base_blur_sigma_px;
  for (std::size_t k = 0; k < n; ++k) {
    const double d = lens.defocus() ? DefocusSigmaPx(lens, camera.fx(), depth.pixels[k]) : 0.0;
    levels[k] = static_cast<int>(std::lround(std::sqrt(base2 + d * d) / kSigmaStep));
  }
  bool blur = false;
  for (int l : levels) {
    if (l >= static_cast<int>(kernels.size())) kernels.resize(l + 1);
    if (kernels[l].taps.empty()) kernels[l] = MakeKernel(l);
    blur |= l != 0;
  }
  if (blur) {
    out.pixels = BlurPass(out.pixels, W, H, levels, kernels, true, threads);
    out.pixels = BlurPass(out.pixels, W, H, levels, kernels, false, threads);
  }
  if (lens.corner_illumination < 1.0) {
    const VignettingModel model(lens, camera);
    ParallelFor(H, threads, kRowsPerChunk, [&](long r0, long r1) {
      for (int y = static_cast<int>(r0); y < r1; ++y) {
        for (int x = 0; x < W; ++x) {
          out.pixels[static_cast<std::size_t>(y) * W + x] *= static_cast<float>(model(x, y));
        }
      }
    });
  }
  return out;
}

double FlickerFactor(const SensorOptions& sensor, std::uint64_t seed) {
  if (sensor.flicker_sigma == 0.0) return 1.0;
  const double n = NormalTable()[Mix(seed ^ 0xF11C4E5ull) & 0xffff];
  return std::exp(sensor.flicker_sigma * n);
}

GrayImage SenseImage(const FloatImage& radiance, const SensorOptions& sensor, double flicker,
                     std::uint64_t seed, int threads) {
  ValidateSensor(sensor);
  const int W = radiance.width, H = radiance.height;
  const std::size_t total = static_cast<std::size_t>(W) * H;
  if (W <= 0 || H <= 0 || radiance.pixels.size() != total) {
    throw Error::BadInput("", "sensor: radiance image is empty or inconsistent");
  }
  if (!(flicker > 0.0) || !std::isfinite(flicker)) {
    throw Error::BadInput("", "sensor: flicker factor must be positive");
  }
  const double e_per_dn = sensor.full_well_e / (255.0 * sensor.gain);  // electrons per DN
  const double levels = std::ldexp(1.0, sensor.adc_bits) - 1.0;
  const double code_per_dn = levels / 255.0;
  const std::vector<float>& normal = NormalTable();
  GrayImage out;
  out.width = W;
  out.height = H;
  out.pixels.resize(total);
  // Two normal deviates per pixel (shot, read): one 64-bit hash for every two pixels.
  const std::size_t groups = (total + 1) / 2;
  ParallelFor(static_cast<long>(groups), threads, 64 * kRowsPerChunk, [&](long g0, long g1) {
    for (std::size_t g = g0; g < static_cast<std::size_t>(g1); ++g) {
      const std::uint64_t h = Mix(seed ^ Mix(g));
      for (std::size_t k = 2 * g, e = std::min(total, 2 * g + 2); k < e; ++k) {
        const int shift = static_cast<int>(32 * (k - 2 * g));
        const double n_shot = normal[(h >> shift) & 0xffff];
        const double n_read = normal[(h >> (shift + 16)) & 0xffff];
        const double electrons = std::max(0.0, radiance.pixels[k] * flicker * e_per_dn);
        const double noisy =
            electrons + std::sqrt(electrons) * n_shot + sensor.read_noise_e * n_read;
        const double code =
            std::clamp(std::floor(noisy / e_per_dn * code_per_dn + 0.5), 0.0, levels);
        out.pixels[k] = static_cast<std::uint8_t>(code / code_per_dn + 0.5);
      }
    }
  });
  return out;
}

}  // namespace kt::synthetic
