// What the joint corrections of a camera mean in the image (see diagnose_context.h).
//
// A pan/tilt rotation and a 2-D offset move the image almost alike (they differ by the
// rotation's second-order field only), so the split between them is weakly determined: the
// verdict uses the well-determined total field (its mean: the equivalent image shift), the roll
// (rotation about the optical axis, distinct from any shift) and the split only where it is
// significant.
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {
namespace {

// Wald χ² of the rotation, offset and relative time offset.
void JointWald(const JointEstimate& joint, int c, std::pair<double, double> dt,
               CameraDiagnosis* cd) {
  if (!joint.ok) return;
  const Eigen::Vector3d omega = joint.correction[c].head<3>();
  const Eigen::Matrix3d cw = joint.covariance.block<3, 3>(6 * c, 6 * c);
  const Eigen::Matrix2d co = joint.covariance.block<2, 2>(6 * c + 3, 6 * c + 3);
  cd->pose_chi2 = omega.dot(cw.ldlt().solve(omega));
  cd->offset_chi2 = cd->offset_px.dot(co.ldlt().solve(cd->offset_px));
  cd->time_chi2 = dt.second > 0.0 ? dt.first * dt.first / dt.second : 0.0;
}

// Sums over the camera's joint observations.
struct EffectSums {
  Eigen::Matrix<double, 2, 6> lshift = Eigen::Matrix<double, 2, 6>::Zero();  // d shift / d x
  Eigen::Vector2d shift_sum = Eigen::Vector2d::Zero();
  double pose_ss = 0.0, vel_ss = 0.0, roll_ss = 0.0;
  long nj = 0;
  ClusterMean fitted;  // fitted residuals, frame clusters
  double fitted_ss = 0.0, claimed_ss = 0.0, corrected_ss = 0.0;
  long explained_n = 0;
};

EffectSums SumEffects(const DiagnoseContext& ctx, int c, const CameraDiagnosis& cd) {
  const Camera& cam = ctx.rig.camera(c);
  const JointEstimate& joint = ctx.joint;
  const Eigen::Vector3d omega = joint.correction[c].head<3>();
  const Camera rotated = RotatedCamera(cam, omega);
  const Camera roll_only = RotatedCamera(cam, Eigen::Vector3d(0.0, 0.0, omega.z()));
  std::array<Camera, 3> perturbed = {cam, cam, cam};
  constexpr double kStep = 1e-6;
  for (int k = 0; k < 3; ++k) {
    Eigen::Vector3d o = omega;
    o[k] += kStep;
    perturbed[k] = RotatedCamera(cam, o);
  }
  EffectSums s;
  s.lshift.block<2, 2>(0, 3).setIdentity();
  for (std::size_t k = 0; k < ctx.joint_in.observations.size(); ++k) {
    const auto& jo = ctx.joint_in.observations[k];
    if (jo.camera != c || !joint.ok) continue;
    if (joint.residual_px[k].allFinite()) {
      const Obs& o = ctx.obs[ctx.joint_obs[k]];
      s.fitted.Add(o.frame, joint.residual_px[k]);
      s.fitted_ss += joint.residual_px[k].squaredNorm();
      // Only observations the claimed triangulation used: a left-out one's table residual is
      // not a fitted residual and would count as explained.
      if (o.used && o.residual.allFinite()) {
        s.claimed_ss += o.residual.squaredNorm();
        s.corrected_ss += joint.residual_px[k].squaredNorm();
        ++s.explained_n;
      }
    }
    const Eigen::Vector3d& X = joint.points[jo.point];
    const auto p0 = cam.Project(X);
    const auto p1 = rotated.Project(X);
    const auto pr = roll_only.Project(X);
    if (!p0 || !p1 || !pr) continue;
    const Eigen::Vector2d field = *p1 - *p0 + cd.offset_px;
    s.shift_sum += field;
    s.pose_ss += field.squaredNorm();
    s.roll_ss += (*pr - *p0).squaredNorm();
    for (int a = 0; a < 3; ++a) {
      const auto pp = perturbed[a].Project(X);
      if (pp) s.lshift.col(a) += (*pp - *p1) / kStep;
    }
    s.vel_ss += jo.velocity.squaredNorm();
    ++s.nj;
  }
  return s;
}

}  // namespace

double DesignEffect(const ClusterMean& fitted, double fitted_ss) {
  double design_effect = 1.0;
  if (fitted.n > 2 && fitted.clusters.size() > 10) {
    const double naive = (fitted_ss - static_cast<double>(fitted.n) * fitted.Mean().squaredNorm()) /
                         (static_cast<double>(fitted.n) - 1.0) /
                         static_cast<double>(fitted.n);  // both axes
    const Eigen::Matrix2d clustered = fitted.Covariance();
    if (naive > 0.0 && clustered.allFinite()) {
      design_effect = std::max(1.0, clustered.trace() / naive);
    }
  }
  return design_effect;
}

double CameraJointEffects(const DiagnoseContext& ctx, int c, std::pair<double, double> dt,
                          CameraDiagnosis* cd) {
  const Camera& cam = ctx.rig.camera(c);
  const JointEstimate& joint = ctx.joint;
  const Eigen::Matrix<double, 6, 1>& x = joint.correction[c];
  const Eigen::Vector3d omega = x.head<3>();
  cd->rotation_deg = omega * kRadToDeg;
  cd->offset_px = x.segment<2>(3);
  cd->time_offset_ms = 1e3 * dt.first;
  cd->time_offset_se_ms = 1e3 * std::sqrt(std::max(0.0, dt.second));
  JointWald(joint, c, dt, cd);
  EffectSums s = SumEffects(ctx, c, *cd);
  // Design effect of the camera's fitted residuals: a tag's 5 landmarks (the centre from the
  // corners) and a detector's errors on a slowly moving tag are correlated within and across
  // frames; the joint estimate's covariance assumes independent noise, so its χ² tests are
  // divided by this factor (≥ 1; ≈ 1 for independent noise).
  const double design_effect = DesignEffect(s.fitted, s.fitted_ss);
  cd->design_effect = design_effect;
  const long nj = s.nj;
  if (nj > 0) {
    cd->shift_px = s.shift_sum / static_cast<double>(nj);
    s.lshift.leftCols<3>() /= static_cast<double>(nj);
    const Eigen::Matrix<double, 6, 6> cc = joint.covariance.block<6, 6>(6 * c, 6 * c);
    const Eigen::Matrix2d vs = s.lshift * cc * s.lshift.transpose();
    cd->shift_chi2 = vs.determinant() > 0.0
                         ? cd->shift_px.dot(vs.ldlt().solve(cd->shift_px)) / design_effect
                         : 0.0;
    cd->roll_deg = omega.z() * kRadToDeg;
    cd->roll_chi2 = cc(2, 2) > 0.0 ? omega.z() * omega.z() / cc(2, 2) / design_effect : 0.0;
    cd->roll_effect_px = std::sqrt(s.roll_ss / nj);
    cd->equivalent_rotation_deg =
        std::atan(cd->shift_px.norm() / std::max(cam.fx(), cam.fy())) * kRadToDeg;
    const Eigen::Vector2d pan_tilt = omega.head<2>();
    cd->pan_tilt_chi2 = pan_tilt.dot(cc.block<2, 2>(0, 0).ldlt().solve(pan_tilt));
  }
  cd->pose_effect_px = nj > 0 ? std::sqrt(s.pose_ss / nj) : 0.0;
  cd->explained_px = s.explained_n > 0
                         ? std::sqrt(std::max(0.0, s.claimed_ss - s.corrected_ss) / s.explained_n)
                         : 0.0;
  return nj > 0 ? std::sqrt(s.vel_ss / nj) * std::abs(dt.first) : 0.0;
}

}  // namespace kt::reconstruct::internal
