#include "kinetrace/calib/rolling_shutter.h"

#include "calib_internal.h"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/QR>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <set>
#include <unordered_map>
#include <utility>

namespace kt::calib {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// A view whose corners move by more than this fraction of its extent to the neighbouring frame
// gets no velocities.
constexpr double kMaxStepFraction = 0.2;

double RowOffset(const ViewObservation& view, double v) {
  return v - 0.5 * (view.image_height - 1);
}

}  // namespace

void FillCornerVelocities(const std::vector<ViewObservation>& neighbours, double fps,
                          std::vector<ViewObservation>* views) {
  std::map<std::pair<int, int>, const ViewObservation*> at;  // (camera, frame) → detection
  for (const ViewObservation& v : neighbours) at.emplace(std::make_pair(v.camera, v.frame), &v);
  for (const ViewObservation& v : *views) at.emplace(std::make_pair(v.camera, v.frame), &v);
  for (ViewObservation& v : *views) {
    v.velocities_px_s.clear();
    const auto next = at.find({v.camera, v.frame + 1});
    const auto prev = at.find({v.camera, v.frame - 1});
    if (next == at.end() && prev == at.end()) continue;
    const auto after = next != at.end() ? internal::CornersById(*next->second)
                                        : std::unordered_map<int, Eigen::Vector2d>{};
    const auto before = prev != at.end() ? internal::CornersById(*prev->second)
                                         : std::unordered_map<int, Eigen::Vector2d>{};
    v.velocities_px_s.assign(v.pixels.size(), Eigen::Vector2d(kNaN, kNaN));
    // A step longer than this is no motion the first-order model holds for (or a mismatch).
    const double max_step = kMaxStepFraction * internal::CornerExtent(v);
    bool jumped = false;
    for (std::size_t i = 0; i < v.pixels.size(); ++i) {
      const int id = v.corner_ids[i];
      Eigen::Vector2d step(kNaN, kNaN);
      if (const auto a = after.find(id); a != after.end()) {
        step = a->second - v.pixels[i];
      } else if (const auto b = before.find(id); b != before.end()) {
        step = v.pixels[i] - b->second;
      }
      jumped = jumped || step.norm() > max_step;
      v.velocities_px_s[i] = step * fps;
    }
    if (jumped) v.velocities_px_s.clear();
  }
}

void MoveToFrameTime(double line_delay_s, ViewObservation* view) {
  if (line_delay_s == 0.0 || view->velocities_px_s.size() != view->pixels.size()) return;
  for (std::size_t i = 0; i < view->pixels.size(); ++i) {
    const Eigen::Vector2d& w = view->velocities_px_s[i];
    if (!w.allFinite()) continue;
    view->pixels[i] -= RowOffset(*view, view->pixels[i].y()) * line_delay_s * w;
  }
}

namespace {

// Columns of the reduced system: per camera its intrinsics (fx, fy, cx, cy, the distortion
// coefficients) and, but for camera 0 (the gauge), its pose (rotation, translation
// perturbations in its own frame); then the estimated cameras' line delays.
struct Columns {
  std::vector<int> intrinsics, pose, delay;  // first column per camera (−1: none)
  int count = 0;
};

Columns LayOutColumns(const Rig& rig, const std::vector<bool>& estimate) {
  const int nc = static_cast<int>(rig.size());
  Columns k;
  k.intrinsics.assign(nc, -1);
  k.pose.assign(nc, -1);
  k.delay.assign(nc, -1);
  for (int c = 0; c < nc; ++c) {
    k.intrinsics[c] = k.count;
    k.count += 4 + static_cast<int>(rig.camera(c).distortion().size());
    if (c > 0) {
      k.pose[c] = k.count;
      k.count += 6;
    }
  }
  for (int c = 0; c < nc; ++c) {
    if (c < static_cast<int>(estimate.size()) && estimate[c]) k.delay[c] = k.count++;
  }
  return k;
}

// d pixel / d (fx, fy, cx, cy, distortion…) of camera-frame point Xc, by central differences.
Eigen::MatrixXd IntrinsicsJacobian(const Camera& cam, const Eigen::Vector3d& Xc) {
  std::vector<double> p = {cam.fx(), cam.fy(), cam.cx(), cam.cy()};
  p.insert(p.end(), cam.distortion().begin(), cam.distortion().end());
  const int n = static_cast<int>(p.size());
  const int count = static_cast<int>(cam.distortion().size());
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(2, n);
  auto project = [&](const std::vector<double>& q, Eigen::Vector2d* px) {
    const double k5[5] = {q[0], q[1], q[2], q[3], cam.skew()};
    return ProjectCameraPoint(k5, cam.model(), q.data() + 4, count, Xc.data(), px->data());
  };
  for (int j = 0; j < n; ++j) {
    const double h = j < 4 ? 1e-3 : 1e-6;
    const double value = p[j];
    Eigen::Vector2d a, b;
    p[j] = value + h;
    const bool ok_plus = project(p, &a);
    p[j] = value - h;
    const bool ok_minus = project(p, &b);
    p[j] = value;
    if (ok_plus && ok_minus) J.col(j) = (a - b) / (2.0 * h);
  }
  return J;
}

// −[a]×: the matrix of x ↦ x × a (d (ω × a) / d ω).
Eigen::Matrix3d MinusCross(const Eigen::Vector3d& a) {
  Eigen::Matrix3d m;
  m << 0.0, a.z(), -a.y(), -a.z(), 0.0, a.x(), a.y(), -a.x(), 0.0;
  return m;
}

// One corner's linearisation: residual r, Jacobian P on its frame's board pose (rotation about
// the board origin, translation; world frame), its columns (column, d pixel / d column), and its
// delay regressor s = (v − c)·w (column −1 when its velocity or delay is unknown).
struct CornerRow {
  int frame = 0, camera = 0;
  Eigen::Vector2d r;
  Eigen::Matrix<double, 2, 6> P;
  std::vector<std::pair<int, Eigen::Vector2d>> G;
  int delay_column = -1;
  Eigen::Vector2d s = Eigen::Vector2d::Zero();
};

std::vector<CornerRow> LineariseCorners(const Board& board, const ExtrinsicsResult& ext,
                                        const std::vector<ViewObservation>& views,
                                        const Columns& cols) {
  const int nc = static_cast<int>(ext.rig.size());
  std::unordered_map<int, Eigen::Vector3d> corner;
  for (const Board::Corner& c : board.Corners()) corner.emplace(c.id, c.position);
  std::unordered_map<int, const BoardPose*> pose;
  for (const BoardPose& p : ext.board_poses) pose.emplace(p.frame, &p);
  std::vector<CornerRow> rows;
  for (const ViewObservation& v : views) {
    if (v.camera < 0 || v.camera >= nc) continue;
    const auto p = pose.find(v.frame);
    if (p == pose.end()) continue;
    const Camera& cam = ext.rig.camera(v.camera);
    const bool moving = v.velocities_px_s.size() == v.pixels.size();
    for (std::size_t i = 0; i < v.pixels.size(); ++i) {
      const auto X = corner.find(v.corner_ids[i]);
      if (X == corner.end()) continue;
      const Eigen::Vector3d arm = p->second->rotation * X->second;
      const Eigen::Vector3d Xc = cam.WorldToCamera(arm + p->second->translation);
      Eigen::Matrix<double, 2, 3> Jc;
      const auto px = cam.ProjectCamera(Xc, &Jc);
      if (!px) continue;
      CornerRow row;
      row.frame = v.frame;
      row.camera = v.camera;
      row.r = v.pixels[i] - *px;
      const Eigen::Matrix<double, 2, 3> Jw = Jc * cam.rotation();
      row.P << Jw * MinusCross(arm), Jw;
      const Eigen::MatrixXd Ji = IntrinsicsJacobian(cam, Xc);
      for (int j = 0; j < Ji.cols(); ++j) {
        row.G.emplace_back(cols.intrinsics[v.camera] + j, Ji.col(j));
      }
      if (cols.pose[v.camera] >= 0) {
        Eigen::Matrix<double, 2, 6> Jp;
        Jp << Jc * MinusCross(Xc), Jc;
        for (int j = 0; j < 6; ++j) row.G.emplace_back(cols.pose[v.camera] + j, Jp.col(j));
      }
      if (cols.delay[v.camera] >= 0 && moving && v.velocities_px_s[i].allFinite()) {
        row.delay_column = cols.delay[v.camera];
        row.s = RowOffset(v, v.pixels[i].y()) * v.velocities_px_s[i];
        row.G.emplace_back(row.delay_column, row.s);
      }
      rows.push_back(std::move(row));
    }
  }
  return rows;
}

struct DelaySolution {
  Eigen::VectorXd delta;  // per column
  Eigen::MatrixXd cov;    // cluster-robust, frames as clusters
  Eigen::VectorXd scale;  // 0 for columns no kept corner touches
  int frames = 0;
};

// The reduced normal equations of the kept rows, every frame's board pose eliminated (Schur
// complement: A += Gᵀ M G, b += Gᵀ M r with M = I − P (PᵀP)⁻¹ Pᵀ), solved on unit-scaled
// columns by a pseudo-inverse; the covariance A⁻¹ (Σ q qᵀ) A⁻¹ · F / (F − 1) with
// q = (MG)ᵀ (Mr − MG Δ) per frame. Rows come frame by frame within each view; they are grouped
// by frame here.
DelaySolution SolveDelays(const std::vector<CornerRow>& rows, const std::vector<bool>& keep,
                          int g) {
  std::map<int, std::vector<int>> by_frame;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    if (keep[i]) by_frame[rows[i].frame].push_back(static_cast<int>(i));
  }
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(g, g);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(g);
  std::vector<std::pair<Eigen::MatrixXd, Eigen::VectorXd>> projected;  // (MG, Mr)
  for (const auto& [frame, list] : by_frame) {
    const int n = static_cast<int>(list.size());
    if (n < 4) continue;  // too few corners to pin the board pose
    Eigen::MatrixXd P(2 * n, 6), G = Eigen::MatrixXd::Zero(2 * n, g);
    Eigen::VectorXd r(2 * n);
    for (int i = 0; i < n; ++i) {
      const CornerRow& row = rows[list[i]];
      P.middleRows<2>(2 * i) = row.P;
      r.segment<2>(2 * i) = row.r;
      for (const auto& [col, d] : row.G) G.block(2 * i, col, 2, 1) = d;
    }
    const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(P.transpose() * P);
    if (ldlt.info() != Eigen::Success) continue;
    Eigen::MatrixXd MG = G - P * ldlt.solve(P.transpose() * G);
    Eigen::VectorXd Mr = r - P * ldlt.solve(P.transpose() * r);
    A += G.transpose() * MG;
    b += G.transpose() * Mr;
    projected.emplace_back(std::move(MG), std::move(Mr));
  }
  DelaySolution sol;
  sol.frames = static_cast<int>(projected.size());
  sol.scale = A.diagonal().cwiseSqrt();
  for (int j = 0; j < g; ++j) sol.scale(j) = sol.scale(j) > 0.0 ? 1.0 / sol.scale(j) : 0.0;
  const Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod(sol.scale.asDiagonal() * A *
                                                                    sol.scale.asDiagonal());
  const Eigen::MatrixXd Ainv =
      sol.scale.asDiagonal() * cod.pseudoInverse() * sol.scale.asDiagonal();
  sol.delta = Ainv * b;
  Eigen::MatrixXd meat = Eigen::MatrixXd::Zero(g, g);
  for (const auto& [MG, Mr] : projected) {
    const Eigen::VectorXd q = MG.transpose() * (Mr - MG * sol.delta);
    meat += q * q.transpose();
  }
  const double f = sol.frames;
  sol.cov = Ainv * meat * Ainv * (f > 1.0 ? f / (f - 1.0) : 0.0);
  return sol;
}

}  // namespace

std::vector<LineDelayEstimate> EstimateLineDelays(const Board& board, const ExtrinsicsResult& ext,
                                                  const std::vector<ViewObservation>& views,
                                                  const std::vector<bool>& estimate,
                                                  double max_residual_px) {
  const int nc = static_cast<int>(ext.rig.size());
  std::vector<LineDelayEstimate> out(nc);
  const Columns cols = LayOutColumns(ext.rig, estimate);
  if (std::none_of(cols.delay.begin(), cols.delay.end(), [](int k) { return k >= 0; })) return out;
  const std::vector<CornerRow> rows = LineariseCorners(board, ext, views, cols);
  // Two passes: gross errors out (10 px), then the corners whose residual the delays do not
  // explain to within max_residual_px (a rolling shutter itself moves corners by pixels, so the
  // cut must not judge the residual before the shutter is accounted for).
  std::vector<bool> keep(rows.size());
  for (std::size_t i = 0; i < rows.size(); ++i) keep[i] = rows[i].r.norm() <= 10.0;
  DelaySolution sol = SolveDelays(rows, keep, cols.count);
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const CornerRow& row = rows[i];
    const double d = row.delay_column >= 0 ? sol.delta(row.delay_column) : 0.0;
    keep[i] = (row.r - d * row.s).norm() <= max_residual_px;
  }
  sol = SolveDelays(rows, keep, cols.count);
  std::vector<std::set<int>> frames(nc);
  for (std::size_t i = 0; i < rows.size(); ++i) {
    if (!keep[i] || rows[i].delay_column < 0) continue;
    ++out[rows[i].camera].corners;
    frames[rows[i].camera].insert(rows[i].frame);
  }
  const double inf = std::numeric_limits<double>::infinity();
  for (int c = 0; c < nc; ++c) {
    const int k = cols.delay[c];
    if (k < 0) continue;
    out[c].views = static_cast<int>(frames[c].size());
    if (out[c].views < 2 || !(sol.scale(k) > 0.0) || sol.frames < 2) {
      out[c].sd_s = inf;
      continue;
    }
    out[c].delta_s = sol.delta(k);
    out[c].sd_s = std::sqrt(std::max(0.0, sol.cov(k, k)));
  }
  return out;
}

}  // namespace kt::calib
