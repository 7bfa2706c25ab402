// A landmark's random noise in metres (see diagnose_context.h).
#include <cmath>
#include <cstdint>

#include "diagnose_context.h"
#include "kinetrace/core/parallel.h"

namespace kt::reconstruct::internal {
namespace {

// RMS over valid frames seen by ≥ 2 cameras of the per-coordinate Cramér–Rao σ at s_px; NaN
// when there is none.
double NoiseMetres(const DiagnoseContext& ctx, int l, double s_px) {
  const MarkerTrajectories& lm = ctx.lm;
  double var = 0.0;
  long n = 0;
  std::vector<int> cams;
  for (int f = 0; f < ctx.nf; ++f) {
    if (!lm.valid(f, l)) continue;
    const std::uint64_t mask = lm.camera_mask(f, l);
    cams.clear();
    for (int c = 0; c < ctx.nc && c < 64; ++c) {
      if (mask & (std::uint64_t{1} << c)) cams.push_back(c);
    }
    if (cams.size() < 2) continue;
    const Eigen::Matrix3d cov = TriangulationCramerRao(ctx.rig, cams, lm.position(f, l), s_px);
    if (!cov.allFinite()) continue;
    var += cov.trace() / 3.0;
    ++n;
  }
  return n > 0 ? std::sqrt(var / n) : kNaN;
}

}  // namespace

void LandmarkNoiseMetres(const DiagnoseContext& ctx, std::vector<LandmarkDiagnosis>* landmarks) {
  std::vector<LandmarkDiagnosis>& out = *landmarks;
  ParallelFor(ctx.nl, ctx.threads, kChunk, [&](long begin, long end) {
    for (long l = begin; l < end; ++l) {
      const double s_px = std::isfinite(out[l].noise_sigma_px) && out[l].samples >= 20
                              ? out[l].noise_sigma_px
                              : ctx.sigma;
      const double m = NoiseMetres(ctx, static_cast<int>(l), s_px);
      if (std::isfinite(m)) out[l].noise_sigma_m = m;
    }
  });
}

}  // namespace kt::reconstruct::internal
