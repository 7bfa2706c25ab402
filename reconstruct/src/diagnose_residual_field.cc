// The residual field of a camera over a grid of image cells after the joint corrections (see
// diagnose_context.h).
#include <algorithm>
#include <cmath>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {

void ResidualField(const DiagnoseContext& ctx, int c, CameraDiagnosis* cd) {
  const Camera& cam = ctx.rig.camera(c);
  const JointEstimate& joint = ctx.joint;
  const std::vector<JointObservation>& jobs = ctx.joint_in.observations;
  const int g = ctx.opt.grid_cells;
  const double sigma = ctx.sigma;
  // The image size, or the extent of the observations where the camera has none.
  const double width = cam.width() > 0 ? cam.width() : 0.0;
  const double height = cam.height() > 0 ? cam.height() : 0.0;
  double umax = width, vmax = height;
  if (width <= 0.0 || height <= 0.0) {
    for (const auto& jo : jobs) {
      if (jo.camera != c) continue;
      umax = std::max(umax, jo.pixel.x() + 1.0);
      vmax = std::max(vmax, jo.pixel.y() + 1.0);
    }
  }
  // Cells of the observations whose point projects in the claimed, corrected and roll-only
  // cameras (those the effects count).
  const Eigen::Vector3d omega = joint.correction[c].head<3>();
  const Camera rotated = RotatedCamera(cam, omega);
  const Camera roll_only = RotatedCamera(cam, Eigen::Vector3d(0.0, 0.0, omega.z()));
  std::vector<Eigen::Vector2d> cell_sum(g * g, Eigen::Vector2d::Zero());
  std::vector<long> cell_n(g * g, 0);
  for (std::size_t k = 0; k < jobs.size(); ++k) {
    const auto& jo = jobs[k];
    if (jo.camera != c || !joint.ok) continue;
    const Eigen::Vector3d& X = joint.points[jo.point];
    if (!cam.Project(X) || !rotated.Project(X) || !roll_only.Project(X)) continue;
    const Eigen::Vector2d& r = joint.residual_px[k];
    if (!r.allFinite() || umax <= 0.0 || vmax <= 0.0) continue;
    const int cu = std::clamp(static_cast<int>(jo.pixel.x() / umax * g), 0, g - 1);
    const int cv = std::clamp(static_cast<int>(jo.pixel.y() / vmax * g), 0, g - 1);
    cell_sum[cv * g + cu] += r;
    ++cell_n[cv * g + cu];
  }
  for (int k = 0; k < g * g; ++k) {
    if (cell_n[k] < 20) continue;
    const Eigen::Vector2d m = cell_sum[k] / static_cast<double>(cell_n[k]);
    cd->grid_chi2 += cell_n[k] * m.squaredNorm() / (sigma * sigma);
    cd->grid_dof += 2;
    cd->grid_max_px = std::max(cd->grid_max_px, m.norm());
  }
  cd->grid_dof = std::max(0, cd->grid_dof - 5);
}

}  // namespace kt::reconstruct::internal
