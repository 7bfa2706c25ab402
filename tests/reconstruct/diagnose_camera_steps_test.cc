// Unit tests of the per-camera steps: the joint estimate of a biased camera, its image effects,
// the residual field, robust outliers and the verdict, on constructed inputs.
#include <gtest/gtest.h>

#include "diagnose_steps_fixture.h"

namespace kt::reconstruct {
namespace {

using internal::Obs;
using steptest::CircleRig;
using steptest::StepInputs;

TEST(DiagnoseJoint, ShiftOfABiasedCamera) {
  const int frames = 150;
  StepInputs in(CircleRig(4), frames, {"a", "b"});
  std::vector<ObservationRecord> rec;
  for (int f = 0; f < frames; ++f) {
    for (int l = 0; l < 2; ++l) {
      in.lm.SetSample(f, l,
                      Eigen::Vector3d(0.4 * std::sin(0.05 * f + l), 0.3 * std::cos(0.03 * f),
                                      0.5 * std::sin(0.02 * f + 2 * l)));
      for (int c = 0; c < 4; ++c) {
        const double e = 0.05 * (((f * 7 + l * 3 + c * 5) % 5) - 2.0);
        rec.push_back(in.Observe(f, l, c,
                                 Eigen::Vector2d(e, -e) + (c == 3 ? Eigen::Vector2d(1.5, 0.0)
                                                                  : Eigen::Vector2d::Zero())));
      }
    }
  }
  auto& ctx = in.Context();
  internal::CollectObservations(rec, &ctx);
  internal::ComputeImageVelocities(&ctx);
  for (Obs& o : ctx.obs) o.inlier = true;
  ctx.sigma_tri = ctx.sigma = 0.07;
  internal::EstimateJoint(&ctx);
  ASSERT_TRUE(ctx.joint.ok);
  EXPECT_EQ(ctx.joint_in.observations.size(), ctx.obs.size());
  const auto dt = internal::RelativeTimeOffsets(ctx.joint, 4);
  CameraDiagnosis biased, clean;
  internal::CameraJointEffects(ctx, 3, dt[3], &biased);
  internal::CameraJointEffects(ctx, 0, dt[0], &clean);
  EXPECT_NEAR(biased.shift_px.x(), 1.5, 0.3);
  EXPECT_NEAR(biased.shift_px.y(), 0.0, 0.3);
  EXPECT_LT(clean.shift_px.norm(), 0.5 * biased.shift_px.norm());
  EXPECT_GT(biased.shift_chi2, clean.shift_chi2);
  EXPECT_GE(biased.design_effect, 1.0);
  EXPECT_NEAR(biased.equivalent_rotation_deg,
              std::atan(biased.shift_px.norm() / 1000.0) * 180.0 / std::numbers::pi, 1e-12);
}

TEST(DiagnoseResidualField, HalvesOfOppositeSign) {
  StepInputs in(CircleRig(2), 1, {"a"});
  auto& ctx = in.Context();
  ctx.sigma = 0.5;
  ctx.joint.ok = true;
  ctx.joint.correction.assign(2, Eigen::Matrix<double, 6, 1>::Zero());
  ctx.joint.points = {Eigen::Vector3d::Zero()};
  for (int cv = 0; cv < 4; ++cv) {
    for (int cu = 0; cu < 4; ++cu) {
      for (int k = 0; k < 25; ++k) {
        internal::JointObservation jo;
        jo.camera = 1;
        jo.pixel = Eigen::Vector2d(320.0 * cu + 10.0 + k, 200.0 * cv + 5.0 + k);
        ctx.joint_in.observations.push_back(jo);
        ctx.joint.residual_px.push_back(Eigen::Vector2d(cu < 2 ? 0.5 : -0.5, 0.0));
      }
    }
  }
  CameraDiagnosis cd, other;
  internal::ResidualField(ctx, 1, &cd);
  EXPECT_DOUBLE_EQ(cd.grid_max_px, 0.5);
  EXPECT_NEAR(cd.grid_chi2, 16 * 25 * 0.25 / 0.25, 1e-9);
  EXPECT_EQ(cd.grid_dof, 32 - 5);
  internal::ResidualField(ctx, 0, &other);  // no observations of camera 0
  EXPECT_EQ(other.grid_dof, 0);
  EXPECT_EQ(other.grid_max_px, 0.0);
}

TEST(DiagnoseCameraOutliers, GrossHeldOutResidualsOnly) {
  StepInputs in(CircleRig(2), 1, {"a"});
  auto& ctx = in.Context();
  ctx.sigma = 0.1;
  ctx.camera_fit_a.assign(2, Eigen::Vector2d(0.2, 0.0));  // the camera's fitted bias
  ctx.camera_fit_delta.assign(2, 0.0);
  for (int i = 0; i < 100; ++i) {
    Obs o;
    o.frame = i;
    o.camera = 1;
    const double e = 0.02 * ((i % 9) - 4.0);
    o.held_out = Eigen::Vector2d(0.2 + e, -e);
    if (i % 40 == 7) o.held_out = Eigen::Vector2d(3.0, 0.0);
    o.held_out_white = o.held_out;
    ctx.obs.push_back(o);
  }
  const auto [tested, outliers] = internal::CameraOutliers(&ctx, 1);
  EXPECT_EQ(tested, 100);
  EXPECT_EQ(outliers, 3);
  for (const Obs& o : ctx.obs) EXPECT_EQ(o.outlier, o.frame % 40 == 7);
  EXPECT_EQ(internal::CameraOutliers(&ctx, 0), (std::pair<long, long>{0, 0}));
}

TEST(DiagnoseCameraVerdict, LargestSignificantEffectFirst) {
  StepInputs in(CircleRig(2), 1, {"a"}, 30.0);
  auto& ctx = in.Context();
  ctx.joint.ok = true;
  ctx.th = internal::MakeThresholds(20, in.opt);
  CameraDiagnosis cd;
  cd.explained_px = 1.0;
  cd.shift_px = Eigen::Vector2d(2.0, 0.0);
  cd.shift_chi2 = 1e4;
  cd.offset_chi2 = 1e4;  // the second-order field says a 2-D offset
  cd.time_chi2 = 1e4;
  cd.time_offset_ms = 8.0;
  cd.observations = 10;
  CameraDiagnosis bias = cd;
  internal::CameraVerdict(ctx, 1, 1.0, &bias);
  EXPECT_TRUE(bias.systematic);
  EXPECT_EQ(bias.kind, ErrorKind::kCameraBias);
  EXPECT_FALSE(bias.kind_ambiguous);
  EXPECT_DOUBLE_EQ(bias.magnitude, 2.0);
  ASSERT_EQ(bias.reasons.size(), 3u);  // shift, time offset, held-out mean
  EXPECT_EQ(bias.reasons[1].rfind("time_offset: ", 0), 0u);
  CameraDiagnosis late = cd;
  internal::CameraVerdict(ctx, 1, 3.0, &late);  // the time offset moves the image more
  EXPECT_EQ(late.kind, ErrorKind::kTimeOffset);
  EXPECT_DOUBLE_EQ(late.magnitude, 8.0);
  CameraDiagnosis unexplained = cd;
  unexplained.explained_px = 0.05;  // below explained_floor_px
  internal::CameraVerdict(ctx, 1, 3.0, &unexplained);
  EXPECT_FALSE(unexplained.systematic);
  ASSERT_EQ(unexplained.reasons.size(), 1u);
  // A rolling shutter the calibration does not model moves the image most: first, with the
  // estimated line delay; below its floor it is no finding.
  CameraDiagnosis rolling = cd;
  rolling.line_delay_us = 31.0;
  rolling.line_delay_se_us = 1.0;
  rolling.line_delay_chi2 = 961.0;
  rolling.line_delay_effect_px = 4.0;
  rolling.line_delay_unique_px = 1.0;
  internal::CameraVerdict(ctx, 1, 3.0, &rolling);
  EXPECT_EQ(rolling.kind, ErrorKind::kRollingShutter);
  EXPECT_DOUBLE_EQ(rolling.magnitude, 31.0);
  EXPECT_NE(rolling.reasons[0].find("does not model"), std::string::npos) << rolling.reasons[0];
  CameraDiagnosis faint = rolling;
  faint.line_delay_effect_px = 0.1;  // below rolling_shutter_floor_px
  faint.reasons.clear();
  internal::CameraVerdict(ctx, 1, 3.0, &faint);
  EXPECT_EQ(faint.kind, ErrorKind::kTimeOffset);
  // A large delay whose effect the fit's other terms explain as well (its column nearly their
  // combination: few points seen by three cameras) is no shutter either.
  CameraDiagnosis echo = rolling;
  echo.line_delay_unique_px = 0.03;  // below rolling_shutter_unique_floor_px
  echo.reasons.clear();
  internal::CameraVerdict(ctx, 1, 3.0, &echo);
  EXPECT_EQ(echo.kind, ErrorKind::kTimeOffset);
  // A delay that would read the rows out in more than two frame intervals is no shutter: said
  // so.
  const double rows = ctx.rig.camera(1).height();
  CameraDiagnosis slow = rolling;
  slow.reasons.clear();
  slow.line_delay_us = 2.2e6 / (ctx.fps * rows);  // 2.2 frame intervals
  internal::CameraVerdict(ctx, 1, 3.0, &slow);
  EXPECT_EQ(slow.kind, ErrorKind::kTimeOffset);
  bool said = false;
  for (const std::string& r : slow.reasons)
    said |= r.find("more than twice the frame interval") != std::string::npos;
  EXPECT_TRUE(said);
  CameraDiagnosis fits = rolling;
  fits.reasons.clear();
  fits.line_delay_us = 1.6e6 / (ctx.fps * rows);
  internal::CameraVerdict(ctx, 1, 3.0, &fits);
  EXPECT_EQ(fits.kind, ErrorKind::kRollingShutter);
}

}  // namespace
}  // namespace kt::reconstruct
