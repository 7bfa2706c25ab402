// A camera's time offset from its held-out residuals regressed on the image velocity (see
// diagnose_context.h).
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {
namespace {

// The design row of coordinate k: intercepts (u, v) and the velocity component.
Eigen::Vector3d Row(const Obs& o, int k) {
  return Eigen::Vector3d(k == 0 ? 1.0 : 0.0, k == 1 ? 1.0 : 0.0, o.velocity[k]);
}

bool InFit(const Obs& o, int c) {
  return o.camera == c && o.inlier && o.held_out.allFinite() && o.velocity.allFinite();
}

}  // namespace

TimeOffsetFit HeldOutTimeOffset(const std::vector<Obs>& obs, int c) {
  TimeOffsetFit fit;
  Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
  Eigen::Vector3d atb = Eigen::Vector3d::Zero();
  for (const Obs& o : obs) {
    if (!InFit(o, c)) continue;
    for (int k = 0; k < 2; ++k) {
      const Eigen::Vector3d row = Row(o, k);
      ata += row * row.transpose();
      atb += row * o.held_out[k];
    }
  }
  if (!(std::abs(ata.determinant()) > 1e-12 * std::max(1.0, ata.norm()))) return fit;
  const Eigen::Matrix3d inv = ata.inverse();
  const Eigen::Vector3d beta = inv * atb;
  fit.ok = true;
  fit.a = beta.head<2>();
  fit.delta_s = beta[2];
  // Sandwich with frame clusters.
  Eigen::Matrix3d meat = Eigen::Matrix3d::Zero();
  Eigen::Vector3d score = Eigen::Vector3d::Zero();
  int last = -1;
  for (const Obs& o : obs) {
    if (!InFit(o, c)) continue;
    if (o.frame != last) {
      meat += score * score.transpose();
      score.setZero();
      last = o.frame;
    }
    for (int k = 0; k < 2; ++k) {
      const Eigen::Vector3d row = Row(o, k);
      score += row * (o.held_out[k] - row.dot(beta));
    }
  }
  meat += score * score.transpose();
  const Eigen::Matrix3d v = inv * meat * inv;
  fit.delta_se_s = std::sqrt(std::max(0.0, v(2, 2)));
  return fit;
}

std::vector<RollingShutterFit> HeldOutRollingShutter(const DiagnoseContext& ctx) {
  const int nc = ctx.nc;
  std::vector<RollingShutterFit> fits(nc);
  // Columns: intercepts (2 per camera), an affine field (4: each coordinate linear in u and v),
  // time offsets (1), line delays (1).
  const int n = 8 * nc;
  auto intercept = [](int c, int k) { return 2 * c + k; };
  auto field = [nc](int c, int k, int axis) { return 2 * nc + 4 * c + 2 * k + axis; };
  auto time = [nc](int c) { return 6 * nc + c; };
  auto delay = [nc](int c) { return 7 * nc + c; };
  std::vector<double> centre(nc);
  for (int c = 0; c < nc; ++c) centre[c] = 0.5 * (ctx.rig.camera(c).height() - 1);
  // Calls f(o, k, x, y) with the design row x and value y of coordinate k of every fitted
  // observation o, frame by frame (for the clusters).
  auto for_each_row = [&](auto&& f) {
    Eigen::VectorXd x(n);
    for (const Point& p : ctx.points) {
      for (int i = p.begin; i < p.end; ++i) {
        const Obs& o = ctx.obs[i];
        if (!(o.inlier && o.held_out.allFinite() && o.velocity.allFinite())) continue;
        std::vector<int> others;
        for (int j = p.begin; j < p.end; ++j) {
          if (j != i && ctx.obs[j].used) others.push_back(j);
        }
        if (others.empty()) continue;
        const double share = 1.0 / static_cast<double>(others.size());
        const Camera& cam = ctx.rig.camera(o.camera);
        const double du = (o.pixel.x() - 0.5 * (cam.width() - 1)) / std::max(1, cam.width());
        const double dv = (o.pixel.y() - centre[o.camera]) / std::max(1, cam.height());
        for (int k = 0; k < 2; ++k) {
          x.setZero();
          const double w = o.velocity[k];
          x[intercept(o.camera, k)] = 1.0;
          x[field(o.camera, k, 0)] = du;
          x[field(o.camera, k, 1)] = dv;
          x[time(o.camera)] += w;
          x[delay(o.camera)] += w * (o.pixel.y() - centre[o.camera]);
          for (int j : others) {
            const Obs& q = ctx.obs[j];
            x[time(q.camera)] -= share * w;
            x[delay(q.camera)] -= share * w * (q.pixel.y() - centre[q.camera]);
          }
          f(o, k, x, o.held_out[k]);
        }
      }
    }
  };
  Eigen::MatrixXd ata = Eigen::MatrixXd::Zero(n, n);
  Eigen::VectorXd atb = Eigen::VectorXd::Zero(n);
  for_each_row([&](const Obs&, int, const Eigen::VectorXd& x, double y) {
    ata.selfadjointView<Eigen::Lower>().rankUpdate(x);
    atb += x * y;
  });
  ata = ata.selfadjointView<Eigen::Lower>();
  // Unit-scaled pseudo-inverse: the time offsets' common shift, and cameras without rows, are
  // not determined.
  Eigen::VectorXd scale = ata.diagonal().cwiseSqrt();
  for (int j = 0; j < n; ++j) scale[j] = scale[j] > 0.0 ? 1.0 / scale[j] : 0.0;
  const Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod(scale.asDiagonal() * ata *
                                                                    scale.asDiagonal());
  const Eigen::MatrixXd inv = scale.asDiagonal() * cod.pseudoInverse() * scale.asDiagonal();
  const Eigen::VectorXd beta = inv * atb;
  Eigen::MatrixXd meat = Eigen::MatrixXd::Zero(n, n);
  Eigen::VectorXd score = Eigen::VectorXd::Zero(n);
  int last = -1;
  std::vector<double> effect_ss(nc, 0.0);
  std::vector<long> count(nc, 0);
  for_each_row([&](const Obs& o, int k, const Eigen::VectorXd& x, double y) {
    if (o.frame != last) {
      meat += score * score.transpose();
      score.setZero();
      last = o.frame;
    }
    score += x * (y - x.dot(beta));
    // This coordinate's own shutter term (v − c)·w_k·Δd_c.
    effect_ss[o.camera] +=
        std::pow((o.pixel.y() - centre[o.camera]) * o.velocity[k] * beta[delay(o.camera)], 2);
    ++count[o.camera];
  });
  meat += score * score.transpose();
  const Eigen::MatrixXd cov = inv * meat * inv;
  // A line delay is determined when its column is, i.e. the pseudo-inverse maps it back.
  const Eigen::MatrixXd determined = inv * ata;
  for (int c = 0; c < nc; ++c) {
    const int j = delay(c);
    if (count[c] < 20 || std::abs(determined(j, j) - 1.0) > 1e-6) continue;
    fits[c].ok = true;
    fits[c].delta_s = beta[j];
    fits[c].delta_se_s = std::sqrt(std::max(0.0, cov(j, j)));
    fits[c].effect_px = std::sqrt(2.0 * effect_ss[c] / static_cast<double>(count[c]));
    // What the delay explains beyond the other columns: β² over its inverse normal-matrix
    // diagonal is the rise of the residual sum of squares without it.
    const double unique_ss = inv(j, j) > 0.0 ? beta[j] * beta[j] / inv(j, j) : 0.0;
    fits[c].unique_px = std::sqrt(2.0 * unique_ss / static_cast<double>(count[c]));
  }
  return fits;
}

}  // namespace kt::reconstruct::internal
