// Landmark verdicts: chi-square noise, whiteness, outliers (see diagnose_context.h).
#include <algorithm>
#include <cmath>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {
namespace {

// Noise above the detector's: χ² ratio, reason when significant and above 1.5.
void NoiseTest(const DiagnoseContext& ctx, double ss, double dof, LandmarkDiagnosis* ld) {
  if (!(dof > 0.0)) return;
  const double sigma = ctx.sigma;
  ld->noise_sigma_px = std::sqrt(ss / dof);
  ld->chi2_ratio = ss / dof / (sigma * sigma);
  const double z = (ss / (sigma * sigma) - dof) / std::sqrt(2.0 * dof);
  if (z > ctx.th.z_alpha && ld->chi2_ratio > 1.5) {
    ld->reasons.push_back(Fmt("noise %.2f× the detector noise (χ² ratio %.2f)",
                              std::sqrt(ld->chi2_ratio), ld->chi2_ratio));
  }
}

// Residuals not white: lag-1 autocorrelation above the tolerance, significant, and its
// correlated part of practical size — above landmark_floor_px and landmark_floor_sigmas times
// the footage's detector noise.
void WhitenessTest(const DiagnoseContext& ctx, double num, double den, double pairs_n,
                   double used_components, double dof, LandmarkDiagnosis* ld) {
  if (!(den > 0.0 && pairs_n > 0)) return;
  const DiagnoseOptions& opt = ctx.opt;
  ld->lag1_autocorr = num / den;
  const double z = ld->lag1_autocorr * std::sqrt(pairs_n);
  // The correlated part of the residuals, as the image error it shows: a point seen by n
  // cameras keeps (2n − 3) of its 2n image error components in the residuals.
  const double correlated_px =
      std::isfinite(ld->noise_sigma_px)
          ? std::sqrt(std::max(ld->lag1_autocorr, 0.0) * used_components / dof) * ld->noise_sigma_px
          : std::numeric_limits<double>::infinity();
  const double floor_px = std::max(opt.landmark_floor_px, opt.landmark_floor_sigmas * ctx.sigma);
  if (ld->lag1_autocorr > opt.autocorr_tolerance && z > ctx.th.z_alpha &&
      correlated_px > floor_px) {
    ld->systematic = true;
    ld->kind = ctx.camera_cause == ErrorKind::kNone ? ErrorKind::kUnexplained : ctx.camera_cause;
    ld->reasons.push_back(
        Fmt("residuals not white: lag-1 autocorrelation %.2f > %.2f, correlated part %.2f px",
            ld->lag1_autocorr, opt.autocorr_tolerance, correlated_px));
  }
}

}  // namespace

std::vector<LandmarkDiagnosis> DiagnoseLandmarks(const DiagnoseContext& ctx) {
  const LandmarkSums s = ChiSquareSums(ctx);
  const WhitenessSums w = Lag1Sums(ctx);
  const std::vector<std::string>& names = ctx.lm.marker_names();
  std::vector<LandmarkDiagnosis> out(ctx.nl);
  for (int l = 0; l < ctx.nl; ++l) {
    LandmarkDiagnosis& ld = out[l];
    ld.name = names[l];
    ld.samples = w.comps[l];
    NoiseTest(ctx, s.ss[l], s.dof[l], &ld);
    ld.outlier_fraction = s.total[l] > 0 ? s.outl[l] / s.total[l] : 0.0;
    WhitenessTest(ctx, w.num[l], w.den[l], w.pairs_n[l], s.used_components[l], s.dof[l], &ld);
    // Outliers of one landmark: also in at least min_outlier_points frames, so that a single
    // awkward moment (a pose where two cameras' small calibration errors add up) is not a
    // pattern.
    if (ctx.th.OutliersSignificant(s.outl[l], s.total[l]) &&
        s.outl_points[l] >= ctx.opt.min_outlier_points) {
      if (!ld.systematic) ld.kind = ErrorKind::kOutliers;
      ld.systematic = true;
      ld.reasons.push_back(
          Fmt("outliers: %.1f %% of the observations", 100.0 * ld.outlier_fraction));
    }
  }
  return out;
}

}  // namespace kt::reconstruct::internal
