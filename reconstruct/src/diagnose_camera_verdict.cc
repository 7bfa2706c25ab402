// A camera's verdict from its statistics, and the camera that explains the other symptoms (see
// diagnose_context.h).
#include <algorithm>
#include <cmath>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {
namespace {

struct Candidate {
  ErrorKind kind;
  double effect_px;
  double magnitude;
  std::string reason;
};

// The shift candidate: camera_pose where the second-order field demands a rotation, else
// camera_bias (ambiguous unless the field demands an offset).
Candidate ShiftCandidate(const Thresholds& th, CameraDiagnosis* cd) {
  const bool rotation_needed = cd->pan_tilt_chi2 > th.q2 && cd->offset_chi2 <= th.q2;
  const bool offset_needed = cd->offset_chi2 > th.q2 && cd->pan_tilt_chi2 <= th.q2;
  std::string what = Fmt("image shifted by (%.2f, %.2f) px", cd->shift_px.x(), cd->shift_px.y()) +
                     Fmt(" (χ²₂ = %.0f), equivalent to a %.3f° pan/tilt", cd->shift_chi2,
                         cd->equivalent_rotation_deg);
  if (rotation_needed) {
    return {ErrorKind::kCameraPose, cd->shift_px.norm(), cd->equivalent_rotation_deg,
            what + "; the second-order field says rotation"};
  }
  cd->kind_ambiguous = !offset_needed;
  return {ErrorKind::kCameraBias, cd->shift_px.norm(), cd->shift_px.norm(),
          what + (offset_needed ? "; the second-order field says a 2-D offset"
                                : "; a pan/tilt error of the calibration fits "
                                  "as well (indistinguishable here)")};
}

// The camera's noise in words: σ, the ratio to the other cameras and what it compares.
std::string NoiseNote(const CameraNoise& n) {
  if (!std::isfinite(n.sigma_px)) return "";
  std::string s = Fmt("detection noise σ %.3f px per coordinate", n.sigma_px);
  if (std::isfinite(n.ratio)) {
    s += Fmt(", %.2f× (± %.2f) the other cameras' ", n.ratio, n.ratio_se) +
         (n.matched ? "at the same tag size and image speed" : "overall (too few alike cells)");
  }
  if (std::isfinite(n.lag1)) s += Fmt("; lag-1 autocorrelation %.2f", n.lag1);
  return s;
}

// A camera noisier than the others: ratio above camera_noise_ratio_floor and the log of its
// variance ratio above 0 by more than the Student-t quantile at α on clusters − 1 dof (the log:
// the ratio's standard error grows with the ratio, its relative error does not).
bool NoiseFound(const DiagnoseContext& ctx, const CameraNoise& n) {
  if (!(n.ratio > ctx.opt.camera_noise_ratio_floor) || !(n.ratio_se > 0.0) || n.clusters < 3)
    return false;
  const double log_r2 = 2.0 * std::log(n.ratio), se_log_r2 = 2.0 * n.ratio_se / n.ratio;
  return log_r2 / se_log_r2 > StudentTUpperQuantile(ctx.th.alpha, n.clusters - 1.0);
}

}  // namespace

void CameraVerdict(const DiagnoseContext& ctx, int c, double time_effect_px, CameraDiagnosis* cd) {
  const DiagnoseOptions& opt = ctx.opt;
  const Thresholds& th = ctx.th;
  const bool ok = ctx.joint.ok;
  std::vector<Candidate> found;
  // A correction that explains next to nothing of the camera's residuals is a direction the
  // data barely sees, not a fault, however significant (see DiagnoseOptions).
  const bool explains = cd->explained_px > opt.explained_floor_px;
  const bool shift_found =
      ok && explains && cd->shift_chi2 > th.q2 && cd->shift_px.norm() > opt.bias_floor_px;
  const bool roll_found =
      ok && explains && cd->roll_chi2 > th.q1 && cd->roll_effect_px > opt.pose_floor_px;
  if (roll_found) {
    found.push_back({ErrorKind::kCameraPose, cd->roll_effect_px, std::abs(cd->roll_deg),
                     Fmt("rolled by %.3f° about the optical axis (%.2f px RMS, χ²₁ = %.0f)",
                         cd->roll_deg, cd->roll_effect_px, cd->roll_chi2)});
  }
  if (shift_found) found.push_back(ShiftCandidate(th, cd));
  if (ok && explains && cd->time_chi2 > th.q1 &&
      std::abs(cd->time_offset_ms) > opt.time_offset_floor_ms) {
    found.push_back({ErrorKind::kTimeOffset, time_effect_px, cd->time_offset_ms,
                     Fmt("exposes %.2f ms after the median camera (± %.2f ms; image effect "
                         "%.2f px RMS)",
                         cd->time_offset_ms, cd->time_offset_se_ms, time_effect_px)});
  }
  // Only a shutter the calibration does not model is a finding (a modelled one's misfit stays in
  // line_delay_us), and rows read top to bottom only: a negative delay is what another camera's
  // error leaves in this one's held-out residuals far more often than a camera mounted upside
  // down.
  // A sensor reads its rows out within one frame interval, and this estimate is good to a
  // factor 2 (it weighs the other cameras equally): a readout beyond two frame intervals is what
  // other errors leave in the delay's column, not a shutter.
  std::string unreadable_note;
  const double readout_s = 1e-6 * cd->line_delay_us * ctx.rig.camera(c).height();
  const bool readable = !(ctx.fps > 0.0) || readout_s <= 2.0 / ctx.fps;
  const bool shutter = ctx.rig.camera(c).line_delay_s() == 0.0 && cd->line_delay_chi2 > th.q1 &&
                       cd->line_delay_effect_px > opt.rolling_shutter_floor_px &&
                       cd->line_delay_unique_px > opt.rolling_shutter_unique_floor_px &&
                       cd->line_delay_us > 0.0;
  if (shutter && !readable) {
    unreadable_note =
        Fmt("line delay %.1f µs would read the frame out in %.1f ms, more than twice the frame "
            "interval (%.1f ms): not taken for a rolling shutter",
            cd->line_delay_us, 1e3 * readout_s, 1e3 / ctx.fps);
  }
  if (shutter && readable) {
    found.push_back({ErrorKind::kRollingShutter, cd->line_delay_effect_px, cd->line_delay_us,
                     Fmt("rows exposed %.1f µs apart (± %.1f µs, image effect %.2f px RMS): ",
                         cd->line_delay_us, cd->line_delay_se_us, cd->line_delay_effect_px) +
                         "a rolling shutter the calibration does not model (give the camera "
                         "line_delay_us in the calibration file)"});
  }
  if (cd->grid_dof > 0 && cd->grid_chi2 > ChiSquareUpperQuantile(th.alpha, cd->grid_dof) &&
      cd->grid_max_px > opt.distortion_floor_px) {
    found.push_back({ErrorKind::kDistortion, cd->grid_max_px, cd->grid_max_px,
                     Fmt("residual field varies over the image after corrections (largest "
                         "cell mean %.2f px, χ² = %.0f)",
                         cd->grid_max_px, cd->grid_chi2)});
  }
  // A noisier camera: only where no other finding explains its larger residuals.
  const CameraNoise unknown;
  const CameraNoise& n =
      c < static_cast<int>(ctx.camera_noise.size()) ? ctx.camera_noise[c] : unknown;
  std::string noise_note = NoiseNote(n);
  if (found.empty() && NoiseFound(ctx, n)) {
    found.push_back({ErrorKind::kCameraNoise, n.sigma_px, n.sigma_px,
                     noise_note + ": check its focus, exposure, compression and mount"});
    noise_note.clear();
  }
  if (!found.empty()) {
    // A rolling shutter also shifts the image (the mean row's time) and moves it with the
    // velocity: found, it explains those and comes first; else the largest effect first.
    std::stable_sort(found.begin(), found.end(), [](const Candidate& a, const Candidate& b) {
      const bool ra = a.kind == ErrorKind::kRollingShutter;
      const bool rb = b.kind == ErrorKind::kRollingShutter;
      return ra != rb ? ra : a.effect_px > b.effect_px;
    });
    cd->systematic = true;
    cd->kind = found.front().kind;
    cd->magnitude = found.front().magnitude;
    cd->effect_px = found.front().effect_px;
    for (const Candidate& f : found)
      cd->reasons.push_back(std::string(ToString(f.kind)) + ": " + f.reason);
  }
  if (!unreadable_note.empty()) cd->reasons.push_back(unreadable_note);
  if (!noise_note.empty()) cd->reasons.push_back(noise_note);
  if (cd->observations > 0) {
    cd->reasons.push_back(Fmt("held-out mean residual (%.3f, %.3f) px, χ²₂ = %.1f", cd->bias_px.x(),
                              cd->bias_px.y(), cd->bias_chi2));
  }
}

ErrorKind ResolveCameraCause(std::vector<CameraDiagnosis>* cameras) {
  auto demote = [](CameraDiagnosis& cd) {
    cd.systematic = false;
    cd.kind = ErrorKind::kNone;
    cd.magnitude = 0.0;
    cd.effect_px = 0.0;
    cd.reasons.front() += " (may be the effect of the systematic camera)";
  };
  auto noise_or_outliers = [](const CameraDiagnosis& cd) {
    return cd.kind == ErrorKind::kOutliers || cd.kind == ErrorKind::kCameraNoise;
  };
  bool any = false;
  for (const CameraDiagnosis& cd : *cameras) any |= cd.systematic && !noise_or_outliers(cd);
  // With a camera systematic for another reason, the other cameras' held-out residuals carry
  // its error too, so their outlier counts are not evidence of their own. (A camera's noise is
  // read from its own pixel tracks: no other camera's error is in it.)
  for (CameraDiagnosis& cd : *cameras) {
    if (any && cd.systematic && cd.kind == ErrorKind::kOutliers) demote(cd);
  }
  // Likewise a rolling shutter read from held-out residuals: another camera's pose or time error
  // moves them with the velocity too. A shutter found in one camera alone stands only when no
  // camera has a finding of another kind that moves its image more than twice as much (cameras
  // of one make share their shutter; several found together are not one camera's echo).
  double other_effect = 0.0;
  int shutters = 0;
  for (const CameraDiagnosis& cd : *cameras) {
    shutters += cd.systematic && cd.kind == ErrorKind::kRollingShutter;
    if (cd.systematic && cd.kind != ErrorKind::kRollingShutter && !noise_or_outliers(cd))
      other_effect = std::max(other_effect, cd.effect_px);
  }
  for (CameraDiagnosis& cd : *cameras) {
    if (shutters == 1 && cd.systematic && cd.kind == ErrorKind::kRollingShutter &&
        other_effect > 2.0 * cd.line_delay_effect_px)
      demote(cd);
  }
  ErrorKind camera_cause = ErrorKind::kNone;
  double best = -1.0;
  for (const CameraDiagnosis& cd : *cameras) {
    if (cd.systematic && !noise_or_outliers(cd) && cd.magnitude > best) {
      best = cd.magnitude;
      camera_cause = cd.kind;
    }
  }
  return camera_cause;
}

}  // namespace kt::reconstruct::internal
