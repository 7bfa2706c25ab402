#include "kinetrace/calib/extrinsics.h"

#include "bundle_solver.h"
#include "calib_internal.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/rotation.h"

#include <ceres/ceres.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <numeric>
#include <optional>
#include <set>
#include <unordered_map>

namespace kt::calib {
namespace {

using internal::Pose;
constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

// One usable view: the corners with a valid undistortion and its PnP board pose.
struct Obs {
  int camera = 0;
  int frame = 0;
  std::vector<int> ids;
  std::vector<Eigen::Vector3d> object;
  std::vector<Eigen::Vector2d> pixels;
  std::vector<char> inlier;
  // Per corner: when it was seen after the frame's time (s; rolling shutter, not moved to the
  // frame's time), 0 for most; empty when every corner was seen at the frame's time.
  std::vector<double> row_time_s;
  Pose cam_from_board;
};

// When corner i of `ob` was seen after its frame's time (s).
double RowTime(const Obs& ob, std::size_t i) {
  return ob.row_time_s.empty() ? 0.0 : ob.row_time_s[i];
}

std::string Name(const std::vector<Camera>& cams, int c) {
  return cams[c].name().empty() ? "#" + std::to_string(c) : cams[c].name();
}

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d S;
  S << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return S;
}

// The board pose of `obs` (internal::SolveBoardPose). false when it fails.
bool SolveBoardPose(const Camera& cam, Obs* obs) {
  const std::optional<Pose> pose = internal::SolveBoardPose(cam, obs->object, obs->pixels);
  if (!pose) return false;
  obs->cam_from_board = *pose;
  return true;
}

// The per-frame relative pose closest to all others (see the header), and the spreads.
Pose Medoid(const std::vector<Pose>& poses, double* rot_spread_deg, double* trans_spread_mm) {
  std::size_t best = 0;
  double best_cost = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < poses.size(); ++i) {
    const double scale = std::max(poses[i].t.norm(), 1e-9);
    double cost = 0.0;
    for (std::size_t j = 0; j < poses.size(); ++j) {
      cost += internal::RotationAngleBetween(poses[i].R, poses[j].R) +
              (poses[i].t - poses[j].t).norm() / scale;
    }
    if (cost < best_cost) {
      best_cost = cost;
      best = i;
    }
  }
  std::vector<double> angles, dists;
  for (const Pose& p : poses) {
    angles.push_back(internal::RotationAngleBetween(poses[best].R, p.R));
    dists.push_back((poses[best].t - p.t).norm());
  }
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    const std::size_t m = v.size() / 2;
    return v.size() % 2 ? v[m] : 0.5 * (v[m - 1] + v[m]);
  };
  *rot_spread_deg = median(angles) * kRadToDeg;
  *trans_spread_mm = median(dists) * 1000.0;
  return poses[best];
}

void ValidateOptions(const ExtrinsicsOptions& o, const std::vector<Camera>& cams) {
  if (cams.empty()) throw Error::Usage("CalibrateExtrinsics: no cameras given");
  if (o.reference_camera < 0 || o.reference_camera >= static_cast<int>(cams.size())) {
    throw Error::Usage("CalibrateExtrinsics: reference camera " +
                       std::to_string(o.reference_camera) + " out of range (" +
                       std::to_string(cams.size()) + " cameras)");
  }
  if (o.loss != ExtrinsicsOptions::Loss::kNone && !(o.loss_scale_px > 0.0)) {
    throw Error::Usage("CalibrateExtrinsics: loss_scale_px must be positive");
  }
  for (double t : o.outlier_thresholds_px) {
    if (!(t > 0.0)) throw Error::Usage("CalibrateExtrinsics: outlier thresholds must be positive");
  }
  if (o.max_iterations < 1 || o.threads < 1 || o.min_corners_per_view < 4) {
    throw Error::Usage(
        "CalibrateExtrinsics: max_iterations, threads ≥ 1 and min_corners_per_view ≥ 4");
  }
  if (!o.line_delays_s.empty() && o.line_delays_s.size() != cams.size()) {
    throw Error::Usage("CalibrateExtrinsics: " + std::to_string(o.line_delays_s.size()) +
                       " line delays for " + std::to_string(cams.size()) + " cameras");
  }
  for (double d : o.line_delays_s) {
    if (!(d >= 0.0 && d <= 1e-3)) {
      throw Error::Usage("CalibrateExtrinsics: line delays must be 0–1 ms per row");
    }
  }
  if (!(o.board_turn_prior_rad_s > 0.0) || !(o.board_speed_prior_m_s > 0.0)) {
    throw Error::Usage("CalibrateExtrinsics: the board motion priors must be positive");
  }
  for (std::size_t c = 0; c < cams.size(); ++c) {
    if (cams[c].width() <= 0 || cams[c].height() <= 0) {
      throw Error::BadInput(
          {}, "camera " + Name(cams, static_cast<int>(c)) + ": the intrinsics have no image size");
    }
  }
}

// The covariance (up to the residual variance) of the free camera parameters of a solved
// problem, in the tangent spaces: rows/columns are, per camera other than `ref`, its rotation
// tangent (3) and translation (3), then with `intrinsics_free` every camera's intrinsics (4)
// and distortion. From the problem's Jacobian (ceres::Problem::Evaluate, one thread), each
// frame's board pose (and motion, when it has one) eliminated by its 6×6 (12×12) Schur complement,
// the reduced matrix inverted by a Cholesky factorisation; nullopt when it is singular or
// ill-conditioned (reciprocal condition number < 1e-14). All on Eigen, in a fixed order:
// bit-identical on any thread and heap layout (ceres::Covariance's sparse QR runs on SuiteSparse
// and the system BLAS, here ATLAS, whose kernels round differently with the buffer alignment).
// `params` is the problem's parameter buffer: per camera (stride `cam_stride`) quaternion,
// translation, intrinsics, distortion at offsets 0, 4, 7, 11; board poses (with their motion:
// 12 values) at `board_slot`.
std::optional<Eigen::MatrixXd> CameraCovariance(ceres::Problem* problem, int ncam, int ref,
                                                bool intrinsics_free,
                                                const std::vector<Camera>& cams,
                                                const std::map<int, std::size_t>& board_slot,
                                                double* params, std::size_t cam_stride) {
  auto cam_q = [&](int c) { return params + c * cam_stride; };
  auto cam_t = [&](int c) { return params + c * cam_stride + 4; };
  auto intr = [&](int c) { return params + c * cam_stride + 7; };
  auto dist = [&](int c) { return params + c * cam_stride + 11; };
  ceres::Problem::EvaluateOptions eo;
  eo.num_threads = 1;
  int m = 0;
  for (int c = 0; c < ncam; ++c) {
    if (c == ref) continue;
    eo.parameter_blocks.push_back(cam_q(c));
    eo.parameter_blocks.push_back(cam_t(c));
    m += 6;
  }
  if (intrinsics_free) {
    for (int c = 0; c < ncam; ++c) {
      eo.parameter_blocks.push_back(intr(c));
      eo.parameter_blocks.push_back(dist(c));
      m += 4 + static_cast<int>(cams[c].distortion().size());
    }
  }
  // Per frame its first column after the camera columns; frame_of[k]: the frame of column m + k.
  std::vector<int> frame_begin, frame_of;
  for (const auto& entry : board_slot) {
    double* block = params + entry.second;
    if (!problem->HasParameterBlock(block)) continue;
    frame_begin.push_back(static_cast<int>(frame_of.size()));
    eo.parameter_blocks.push_back(block);
    frame_of.insert(frame_of.end(), problem->ParameterBlockSize(block),
                    static_cast<int>(frame_begin.size()) - 1);
  }
  const int frames = static_cast<int>(frame_begin.size());
  const int board_cols = static_cast<int>(frame_of.size());
  frame_begin.push_back(board_cols);
  ceres::CRSMatrix J;
  if (!problem->Evaluate(eo, nullptr, nullptr, nullptr, &J)) return std::nullopt;
  if (J.num_cols != m + board_cols) return std::nullopt;
  // Normal matrix blocks: A (cameras), B (cameras × boards), D (per frame diagonal blocks).
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(m, m);
  Eigen::MatrixXd B = Eigen::MatrixXd::Zero(m, board_cols);
  std::vector<Eigen::MatrixXd> D(frames);
  for (int f = 0; f < frames; ++f) {
    const int size = frame_begin[f + 1] - frame_begin[f];
    D[f] = Eigen::MatrixXd::Zero(size, size);
  }
  for (int r = 0; r < J.num_rows; ++r) {
    const int begin = J.rows[r], end = J.rows[r + 1];
    for (int x = begin; x < end; ++x) {
      const int i = J.cols[x];
      const double vi = J.values[x];
      for (int y = begin; y < end; ++y) {
        const int j = J.cols[y];
        const double v = vi * J.values[y];
        if (i < m && j < m) {
          A(i, j) += v;
        } else if (i < m) {
          B(i, j - m) += v;
        } else if (j >= m && frame_of[i - m] == frame_of[j - m]) {
          const int f = frame_of[i - m];
          D[f](i - m - frame_begin[f], j - m - frame_begin[f]) += v;
        }
      }
    }
  }
  for (int f = 0; f < frames; ++f) {
    const Eigen::LLT<Eigen::MatrixXd> llt(D[f]);
    if (llt.info() != Eigen::Success) return std::nullopt;
    const Eigen::MatrixXd Bf = B.middleCols(frame_begin[f], frame_begin[f + 1] - frame_begin[f]);
    A -= Bf * llt.solve(Bf.transpose());
  }
  const Eigen::LLT<Eigen::MatrixXd> llt(A);
  if (llt.info() != Eigen::Success || !(llt.rcond() >= 1e-14)) return std::nullopt;
  return llt.solve(Eigen::MatrixXd::Identity(m, m));
}

// The row time (s after the frame's time) of every corner of `v` that a rolling-shutter camera
// (o.line_delays_s) saw and that was not moved to the frame's time (no velocity), else 0; empty
// when all are 0.
std::vector<double> RowTimes(const ViewObservation& v, const Camera& cam,
                             const ExtrinsicsOptions& o) {
  const double delay =
      o.line_delays_s.empty() ? 0.0 : o.line_delays_s[static_cast<std::size_t>(v.camera)];
  if (delay == 0.0) return {};
  std::vector<double> times(v.pixels.size(), 0.0);
  bool any = false;
  for (std::size_t i = 0; i < v.pixels.size(); ++i) {
    const bool moved = i < v.velocities_px_s.size() && v.velocities_px_s[i].allFinite();
    if (moved) continue;
    times[i] = (v.pixels[i].y() - 0.5 * (cam.height() - 1)) * delay;
    any = true;
  }
  if (!any) times.clear();
  return times;
}

// The usable views of `views` in (frame, camera) order, each with its PnP board pose: views
// with fewer than o.min_corners_per_view corners or no PnP solution are dropped. Throws
// kt::Error (kBadInput) for an invalid or duplicate view and for a camera left without a view.
std::vector<Obs> CollectViews(const std::vector<ViewObservation>& views,
                              const std::vector<Camera>& intrinsics,
                              const std::unordered_map<int, Eigen::Vector3d>& map,
                              const ExtrinsicsOptions& o) {
  const int ncam = static_cast<int>(intrinsics.size());
  std::vector<std::size_t> order(views.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return std::pair(views[a].frame, views[a].camera) < std::pair(views[b].frame, views[b].camera);
  });
  std::vector<Obs> obs;
  std::vector<int> raw_views(ncam, 0);
  for (std::size_t k = 0; k < order.size(); ++k) {
    const ViewObservation& v = views[order[k]];
    if (v.camera < 0 || v.camera >= ncam) {
      throw Error::BadInput({}, "frame " + std::to_string(v.frame) + ": camera index " +
                                    std::to_string(v.camera) + " out of range (" +
                                    std::to_string(ncam) + " cameras)");
    }
    if (k > 0 && views[order[k - 1]].frame == v.frame && views[order[k - 1]].camera == v.camera) {
      throw Error::BadInput({}, "camera " + Name(intrinsics, v.camera) + ", frame " +
                                    std::to_string(v.frame) + ": two views of the same frame");
    }
    const Camera& cam = intrinsics[v.camera];
    internal::ValidateView(v, map, cam.width(), cam.height(), Name(intrinsics, v.camera));
    if (static_cast<int>(v.corner_ids.size()) < o.min_corners_per_view) continue;
    ++raw_views[v.camera];
    Obs ob;
    ob.camera = v.camera;
    ob.frame = v.frame;
    ob.ids = v.corner_ids;
    ob.pixels = v.pixels;
    for (int id : v.corner_ids) ob.object.push_back(map.at(id));
    ob.inlier.assign(ob.ids.size(), 1);
    ob.row_time_s = RowTimes(v, cam, o);
    if (SolveBoardPose(cam, &ob)) obs.push_back(std::move(ob));
  }
  std::vector<int> cam_views(ncam, 0);
  for (const Obs& ob : obs) ++cam_views[ob.camera];
  for (int c = 0; c < ncam; ++c) {
    if (cam_views[c] == 0) {
      throw Error::BadInput(
          {}, "camera " + Name(intrinsics, c) + " never sees the board" +
                  (raw_views[c] > 0 ? " with a solvable pose (PnP failed in all its " +
                                          std::to_string(raw_views[c]) + " views)"
                                    : " (no view with ≥ " + std::to_string(o.min_corners_per_view) +
                                          " corners)"));
    }
  }
  return obs;
}

// Frame → indices into obs of its views (camera order).
using FrameViews = std::map<int, std::vector<int>>;

// The camera graph's edges with their medoid relative poses.
struct CameraGraph {
  std::map<std::pair<int, int>, Pose> edge_pose;          // (a, b) → pose b → a
  std::map<std::pair<int, int>, std::size_t> edge_index;  // (a, b) → index in result.graph
};

// Appends to result->graph one edge per camera pair (a < b) seeing the board in the same
// frame: shared frames and the spreads (deg, mm) of the per-frame relative poses; returns the
// edges' medoid poses.
CameraGraph BuildCameraGraph(const std::vector<Obs>& obs, const FrameViews& frames,
                             ExtrinsicsResult* result) {
  std::map<std::pair<int, int>, std::vector<Pose>> rel;  // (a, b) → poses b → a
  for (const auto& [frame, list] : frames) {
    for (std::size_t x = 0; x < list.size(); ++x) {
      for (std::size_t y = x + 1; y < list.size(); ++y) {
        const Obs& a = obs[list[x]];
        const Obs& b = obs[list[y]];
        rel[{a.camera, b.camera}].push_back(a.cam_from_board * b.cam_from_board.Inverse());
      }
    }
  }
  CameraGraph g;
  for (const auto& [key, poses] : rel) {
    CameraGraphEdge e;
    e.camera_a = key.first;
    e.camera_b = key.second;
    e.shared_frames = static_cast<int>(poses.size());
    g.edge_pose[key] = Medoid(poses, &e.rotation_spread_deg, &e.translation_spread_mm);
    g.edge_index[key] = result->graph.size();
    result->graph.push_back(e);
  }
  return g;
}

// The pose (reference → camera) of every camera along the maximum spanning tree (Prim, by
// shared frames) from camera `ref`; marks the tree's edges in result->graph. Throws
// kt::Error (kBadInput) for a camera not connected to the reference.
std::vector<Pose> SpanningTreePoses(CameraGraph& g, int ref, const std::vector<Camera>& intrinsics,
                                    ExtrinsicsResult* result) {
  const int ncam = static_cast<int>(intrinsics.size());
  std::vector<Pose> cam_from_ref(ncam);
  std::vector<char> in_tree(ncam, 0);
  in_tree[ref] = 1;
  for (int added = 1; added < ncam; ++added) {
    int best_w = 0;
    std::pair<int, int> best_key{-1, -1};
    for (const auto& e : result->graph) {
      if (in_tree[e.camera_a] == in_tree[e.camera_b]) continue;
      if (e.shared_frames > best_w) {
        best_w = e.shared_frames;
        best_key = {e.camera_a, e.camera_b};
      }
    }
    if (best_w == 0) break;
    const Pose& ab = g.edge_pose[best_key];  // X_a = ab · X_b
    if (in_tree[best_key.first]) {
      cam_from_ref[best_key.second] = ab.Inverse() * cam_from_ref[best_key.first];
      in_tree[best_key.second] = 1;
    } else {
      cam_from_ref[best_key.first] = ab * cam_from_ref[best_key.second];
      in_tree[best_key.first] = 1;
    }
    result->graph[g.edge_index[best_key]].in_spanning_tree = true;
  }
  for (int c = 0; c < ncam; ++c) {
    if (!in_tree[c]) {
      throw Error::BadInput({}, "camera " + Name(intrinsics, c) +
                                    " is not connected to reference camera " +
                                    Name(intrinsics, ref) +
                                    ": it never sees the board in the same frame as a connected "
                                    "camera");
    }
  }
  return cam_from_ref;
}

// Parameter blocks, all in one buffer allocated once at fixed offsets: per camera its
// quaternion (x y z w), translation, intrinsics and 8 distortion slots, then one board pose
// per frame in ascending frame order (6 values: angle-axis, translation; a moving frame's 12:
// then its motion ω, v — one block, so that the frames stay an independent set to eliminate). Ceres
// orders the blocks of an elimination group (and the covariance's blocks) by address; in one buffer
// that is the offset order, so the result does not depend on heap addresses (which differ with the
// thread count).
class BundleParams {
 public:
  static constexpr std::size_t kCamStride = 4 + 3 + 4 + 8;

  // Zeroed blocks for ncam cameras, the frames of `frames` and the moving ones among them.
  BundleParams(int ncam, const FrameViews& frames, const std::set<int>& moving) {
    std::size_t end = ncam * kCamStride;
    for (const auto& entry : frames) {
      board_slot_.emplace(entry.first, end);
      end += moving.count(entry.first) ? 12 : 6;
    }
    moving_ = moving;
    params_.assign(end, 0.0);
  }
  double* cam_q(int c) { return params_.data() + c * kCamStride; }
  double* cam_t(int c) { return params_.data() + c * kCamStride + 4; }
  double* intr(int c) { return params_.data() + c * kCamStride + 7; }
  double* dist(int c) { return params_.data() + c * kCamStride + 11; }
  double* board(int frame) { return params_.data() + board_slot_.at(frame); }
  // Whether the board block of `frame` holds its motion too (12 values).
  bool moving(int frame) const { return moving_.count(frame) > 0; }
  double* data() { return params_.data(); }
  // Frame → offset of its board pose in data().
  const std::map<int, std::size_t>& board_slot() const { return board_slot_; }

 private:
  std::map<int, std::size_t> board_slot_;
  std::set<int> moving_;
  std::vector<double> params_;
};

// Initial parameters: board poses (board → reference) from the camera seeing most corners in
// each frame, camera poses cam_from_ref, the given intrinsics and distortion. Throws
// kt::Error (kBadInput) for intrinsics with skew.
void InitialiseParams(const std::vector<Obs>& obs, const FrameViews& frames,
                      const std::vector<Pose>& cam_from_ref, const std::vector<Camera>& intrinsics,
                      BundleParams& bp) {
  for (const auto& [frame, list] : frames) {
    int best = list.front();
    for (int i : list) {
      if (obs[i].ids.size() > obs[best].ids.size()) best = i;
    }
    const Pose ref_from_board = cam_from_ref[obs[best].camera].Inverse() * obs[best].cam_from_board;
    internal::PoseToArray(ref_from_board, bp.board(frame));
  }
  for (int c = 0; c < static_cast<int>(intrinsics.size()); ++c) {
    const Eigen::Quaterniond q(cam_from_ref[c].R);
    const double qv[4] = {q.x(), q.y(), q.z(), q.w()};
    std::copy(qv, qv + 4, bp.cam_q(c));
    for (int k = 0; k < 3; ++k) bp.cam_t(c)[k] = cam_from_ref[c].t[k];
    const Camera& cam = intrinsics[c];
    if (std::abs(cam.skew()) > 0.0) {
      throw Error::BadInput(
          {}, "camera " + Name(intrinsics, c) + ": intrinsics with skew are not supported");
    }
    const double k4[4] = {cam.fx(), cam.fy(), cam.cx(), cam.cy()};
    std::copy(k4, k4 + 4, bp.intr(c));
    std::copy(cam.distortion().begin(), cam.distortion().end(), bp.dist(c));
  }
}

// The reprojection residual (px; ∞ where the projection fails) of corner i of ob.
Eigen::Vector2d CornerResidual(const Obs& ob, std::size_t i, const std::vector<Camera>& intrinsics,
                               BundleParams& bp) {
  const Camera& cam = intrinsics[ob.camera];
  const int count = static_cast<int>(cam.distortion().size());
  double r[2] = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()};
  if (bp.moving(ob.frame)) {
    const internal::MovingBoardCornerCost cost(ob.pixels[i], ob.object[i], cam.model(), count,
                                               RowTime(ob, i));
    cost(bp.cam_q(ob.camera), bp.cam_t(ob.camera), bp.board(ob.frame), bp.intr(ob.camera),
         bp.dist(ob.camera), r);
  } else {
    const internal::BoardCornerCost cost(ob.pixels[i], ob.object[i], cam.model(), count, 0.0);
    cost(bp.cam_q(ob.camera), bp.cam_t(ob.camera), bp.board(ob.frame), bp.intr(ob.camera),
         bp.dist(ob.camera), r);
  }
  return Eigen::Vector2d(r[0], r[1]);
}

// Sum of the squared inlier residuals (px²); *count receives their number.
double InlierSquaredSum(const std::vector<Obs>& obs, const std::vector<Camera>& intrinsics,
                        BundleParams& bp, int* count) {
  double ss = 0.0;
  *count = 0;
  for (const Obs& ob : obs) {
    for (std::size_t i = 0; i < ob.ids.size(); ++i) {
      if (!ob.inlier[i]) continue;
      ss += CornerResidual(ob, i, intrinsics, bp).squaredNorm();
      ++*count;
    }
  }
  return ss;
}

// One bundle adjustment of the inlier corners into `problem` (empty on entry), with the
// options' robust loss when `robust`; the reference camera's pose and, unless refined, the
// intrinsics are held constant. Throws kt::Error (kBadInput) when the solution is unusable.
void SolveBundle(const std::vector<Obs>& obs, const std::vector<Camera>& intrinsics,
                 const ExtrinsicsOptions& o, bool robust, BundleParams& bp,
                 ceres::Problem* problem) {
  const int ref = o.reference_camera;
  std::set<int> used_cams, used_frames;
  for (const Obs& ob : obs) {
    const Camera& cam = intrinsics[ob.camera];
    const int count = static_cast<int>(cam.distortion().size());
    for (std::size_t i = 0; i < ob.ids.size(); ++i) {
      if (!ob.inlier[i]) continue;
      ceres::LossFunction* loss = nullptr;
      if (robust && o.loss == ExtrinsicsOptions::Loss::kHuber) {
        loss = new ceres::HuberLoss(o.loss_scale_px);
      } else if (robust && o.loss == ExtrinsicsOptions::Loss::kCauchy) {
        loss = new ceres::CauchyLoss(o.loss_scale_px);
      }
      if (bp.moving(ob.frame)) {
        problem->AddResidualBlock(
            internal::NewMovingBoardCornerCost(ob.pixels[i], ob.object[i], cam.model(), count,
                                               RowTime(ob, i)),
            loss, bp.cam_q(ob.camera), bp.cam_t(ob.camera), bp.board(ob.frame), bp.intr(ob.camera),
            bp.dist(ob.camera));
      } else {
        problem->AddResidualBlock(
            internal::NewBoardCornerCost(ob.pixels[i], ob.object[i], cam.model(), count, 0.0), loss,
            bp.cam_q(ob.camera), bp.cam_t(ob.camera), bp.board(ob.frame), bp.intr(ob.camera),
            bp.dist(ob.camera));
      }
      used_cams.insert(ob.camera);
      used_frames.insert(ob.frame);
    }
  }
  auto* ordering = new ceres::ParameterBlockOrdering;
  for (int f : used_frames) {
    ordering->AddElementToGroup(bp.board(f), 0);
    if (bp.moving(f)) {
      problem->AddResidualBlock(
          internal::NewBoardMotionPrior(o.board_turn_prior_rad_s, o.board_speed_prior_m_s), nullptr,
          bp.board(f));
    }
  }
  for (int c : used_cams) {
    problem->SetManifold(bp.cam_q(c), new ceres::EigenQuaternionManifold);
    if (c == ref) {
      problem->SetParameterBlockConstant(bp.cam_q(c));
      problem->SetParameterBlockConstant(bp.cam_t(c));
    }
    if (!o.refine_intrinsics) {
      problem->SetParameterBlockConstant(bp.intr(c));
      problem->SetParameterBlockConstant(bp.dist(c));
    }
    for (double* p : {bp.cam_q(c), bp.cam_t(c), bp.intr(c), bp.dist(c)}) {
      ordering->AddElementToGroup(p, 1);
    }
  }
  ceres::Solver::Options so = internal::BundleSolverOptions(o.max_iterations, o.threads);
  so.linear_solver_ordering.reset(ordering);
  ceres::Solver::Summary summary;
  ceres::Solve(so, problem, &summary);
  if (!summary.IsSolutionUsable()) {
    throw Error::BadInput({}, "extrinsic bundle adjustment failed: " + summary.message);
  }
}

// Marks the corners whose residual exceeds `threshold` (px) as outliers; a view left with
// fewer than min_corners inliers loses all of them.
void RejectOutliers(double threshold, int min_corners, const std::vector<Camera>& intrinsics,
                    BundleParams& bp, std::vector<Obs>& obs) {
  for (Obs& ob : obs) {
    int left = 0;
    for (std::size_t i = 0; i < ob.ids.size(); ++i) {
      if (ob.inlier[i] && CornerResidual(ob, i, intrinsics, bp).norm() > threshold) {
        ob.inlier[i] = 0;
      }
      left += ob.inlier[i];
    }
    if (left < min_corners) std::fill(ob.inlier.begin(), ob.inlier.end(), 0);
  }
}

// Fills result's per-camera and overall observation counts and RMS residuals (px) of the
// solved parameters; returns the total squared inlier residual (px²). Throws kt::Error
// (kBadInput) for a camera whose observations were all rejected.
double ReportResiduals(const std::vector<Obs>& obs, const std::vector<Camera>& intrinsics,
                       BundleParams& bp, ExtrinsicsResult* result) {
  const int ncam = static_cast<int>(intrinsics.size());
  result->cameras.resize(ncam);
  std::vector<double> cam_ss(ncam, 0.0);
  double ss = 0.0;
  for (const Obs& ob : obs) {
    ExtrinsicsCameraReport& rep = result->cameras[ob.camera];
    int used = 0;
    for (std::size_t i = 0; i < ob.ids.size(); ++i) {
      if (!ob.inlier[i]) {
        ++rep.rejected;
        continue;
      }
      const double e = CornerResidual(ob, i, intrinsics, bp).squaredNorm();
      cam_ss[ob.camera] += e;
      ++used;
    }
    rep.observations += used;
    rep.views += used > 0 ? 1 : 0;
  }
  for (int c = 0; c < ncam; ++c) {
    ExtrinsicsCameraReport& rep = result->cameras[c];
    rep.name = intrinsics[c].name();
    rep.rms_px = internal::Rms(cam_ss[c], rep.observations);
    result->observations += rep.observations;
    result->rejected += rep.rejected;
    ss += cam_ss[c];
    if (rep.views == 0) {
      throw Error::BadInput(
          {}, "camera " + Name(intrinsics, c) + ": every observation was rejected as an outlier");
    }
  }
  result->rms_px = internal::Rms(ss, result->observations);
  return ss;
}

// The world frame (world ← reference) chosen by the options: the reference camera, or the
// solved board pose of o.world_frame (turned floor-y-up when asked). Throws kt::Error (kUsage)
// when that frame has no solved board pose.
Pose WorldFromReference(const ExtrinsicsOptions& o, const ceres::Problem& problem,
                        BundleParams& bp) {
  Pose world_from_ref;
  if (o.world != ExtrinsicsOptions::WorldFrame::kCamera) {
    const auto it = bp.board_slot().find(o.world_frame);
    bool solved = it != bp.board_slot().end() && problem.HasParameterBlock(bp.data() + it->second);
    if (!solved) {
      throw Error::Usage("CalibrateExtrinsics: world frame " + std::to_string(o.world_frame) +
                         " has no solved board pose");
    }
    world_from_ref = internal::PoseFromArray(bp.data() + it->second).Inverse();
    if (o.world == ExtrinsicsOptions::WorldFrame::kBoardFloorYUp) {
      Pose floor;
      floor.R << 1, 0, 0, 0, 0, -1, 0, 1, 0;
      world_from_ref = floor * world_from_ref;
    }
  }
  return world_from_ref;
}

// Sets result->rig (the solved cameras, posed in the world frame) and result->board_poses
// (world ← board, per solved frame in ascending order).
void StoreRigAndBoards(const std::vector<Camera>& intrinsics, const ceres::Problem& problem,
                       const Pose& world_from_ref, BundleParams& bp, ExtrinsicsResult* result) {
  const Pose ref_from_world = world_from_ref.Inverse();
  std::vector<Camera> out = intrinsics;
  for (int c = 0; c < static_cast<int>(intrinsics.size()); ++c) {
    const double* q = bp.cam_q(c);
    const double* t = bp.cam_t(c);
    const double* k = bp.intr(c);
    Pose cr;
    cr.R = Eigen::Quaterniond(q[3], q[0], q[1], q[2]).normalized().toRotationMatrix();
    cr.t = Eigen::Vector3d(t[0], t[1], t[2]);
    const Pose cw = cr * ref_from_world;
    out[c].set_intrinsics(k[0], k[1], k[2], k[3], 0.0);
    out[c].set_distortion(
        intrinsics[c].model(),
        std::vector<double>(bp.dist(c), bp.dist(c) + intrinsics[c].distortion().size()));
    out[c].set_pose(cw.R, cw.t);
  }
  result->rig = Rig(std::move(out));
  for (const auto& [frame, slot] : bp.board_slot()) {
    if (!problem.HasParameterBlock(bp.data() + slot)) continue;
    const Pose wb = world_from_ref * internal::PoseFromArray(bp.data() + slot);
    result->board_poses.push_back({frame, wb.R, wb.t});
  }
}

// The standard deviations of every non-reference camera's rotation (deg) and position (mm,
// world frame) from the solved problem's covariance scaled by the residual variance ss /
// (2·observations − free parameters); NaN and a verdict failure when it cannot be computed.
void ReportPoseCovariance(ceres::Problem* problem, const std::vector<Camera>& intrinsics,
                          const ExtrinsicsOptions& o, double ss, const Pose& world_from_ref,
                          BundleParams& bp, ExtrinsicsResult* result) {
  const int ncam = static_cast<int>(intrinsics.size());
  const int ref = o.reference_camera;
  int free_params = 6 * (ncam - 1) + 6 * static_cast<int>(result->board_poses.size());
  for (const auto& [frame, slot] : bp.board_slot()) {
    if (bp.moving(frame) && problem->HasParameterBlock(bp.data() + slot)) free_params += 6;
  }
  if (o.refine_intrinsics) {
    for (int c = 0; c < ncam; ++c) {
      free_params += 4 + static_cast<int>(intrinsics[c].distortion().size());
    }
  }
  const int n = 2 * result->observations;
  bool cov_ok = n > free_params;
  if (cov_ok && ncam > 1) {
    const double sigma2 = ss / (n - free_params);
    const std::optional<Eigen::MatrixXd> cam_cov =
        CameraCovariance(problem, ncam, ref, o.refine_intrinsics, intrinsics, bp.board_slot(),
                         bp.data(), BundleParams::kCamStride);
    cov_ok = cam_cov.has_value();
    // Offsets of each camera's pose (rotation tangent, translation) in cam_cov.
    std::vector<int> pose_offset(ncam, -1);
    for (int c = 0, k = 0; c < ncam; ++c) {
      if (c == ref) continue;
      pose_offset[c] = k;
      k += 6;
    }
    for (int c = 0; cov_ok && c < ncam; ++c) {
      if (c == ref) continue;
      const Eigen::Matrix<double, 6, 6> block =
          cam_cov->block<6, 6>(pose_offset[c], pose_offset[c]);
      const Eigen::Matrix3d qq = block.topLeftCorner<3, 3>(), qt = block.topRightCorner<3, 3>(),
                            tt = block.bottomRightCorner<3, 3>();
      Eigen::Matrix<double, 6, 6> S;
      S << qq, qt, qt.transpose(), tt;
      S *= sigma2;
      // Tangent δ of the quaternion: rotation vector ω = 2δ (left perturbation).
      const Eigen::Matrix3d R = result->rig.camera(c).rotation() * world_from_ref.R;  // cam←ref
      const Eigen::Vector3d t(bp.cam_t(c)[0], bp.cam_t(c)[1], bp.cam_t(c)[2]);
      ExtrinsicsCameraReport& rep = result->cameras[c];
      rep.rotation_stddev_deg = std::sqrt(4.0 * S.topLeftCorner<3, 3>().trace()) * kRadToDeg;
      Eigen::Matrix<double, 3, 6> J;
      J << -2.0 * R.transpose() * Skew(t), -R.transpose();
      const Eigen::Matrix3d Sc =
          world_from_ref.R * (J * S * J.transpose()) * world_from_ref.R.transpose();
      rep.position_stddev_mm = Sc.diagonal().cwiseMax(0.0).cwiseSqrt() * 1000.0;
    }
  }
  if (!cov_ok) {
    for (int c = 0; c < ncam; ++c) {
      if (c == ref) continue;
      result->cameras[c].rotation_stddev_deg = std::numeric_limits<double>::quiet_NaN();
      result->cameras[c].position_stddev_mm.setConstant(std::numeric_limits<double>::quiet_NaN());
    }
    result->verdict.Fail("pose covariance could not be computed (degenerate configuration)");
  }
}

// Verdict failures for an overall or per-camera RMS above o.max_rms_px and for spanning-tree
// edges sharing fewer than o.min_shared_frames frames.
void JudgeExtrinsics(const std::vector<Camera>& intrinsics, const ExtrinsicsOptions& o,
                     ExtrinsicsResult* result) {
  if (result->rms_px > o.max_rms_px) {
    result->verdict.Fail("high residual: RMS " + internal::Fixed(result->rms_px, 3) + " px > " +
                         internal::Fixed(o.max_rms_px, 3) + " px");
  }
  for (int c = 0; c < static_cast<int>(intrinsics.size()); ++c) {
    if (result->cameras[c].rms_px > o.max_rms_px) {
      result->verdict.Fail("camera " + Name(intrinsics, c) + ": high residual: RMS " +
                           internal::Fixed(result->cameras[c].rms_px, 3) + " px");
    }
  }
  for (const CameraGraphEdge& e : result->graph) {
    if (e.in_spanning_tree && e.shared_frames < o.min_shared_frames) {
      result->verdict.Fail("weak link: cameras " + Name(intrinsics, e.camera_a) + " and " +
                           Name(intrinsics, e.camera_b) + " share only " +
                           std::to_string(e.shared_frames) + " frames");
    }
  }
}

}  // namespace

ExtrinsicsResult CalibrateExtrinsics(const Board& board, const std::vector<Camera>& intrinsics,
                                     const std::vector<ViewObservation>& views,
                                     const ExtrinsicsOptions& o) {
  ValidateOptions(o, intrinsics);
  board.Validate();
  const auto map = internal::CornerMap(board);
  const int ncam = static_cast<int>(intrinsics.size());

  std::vector<Obs> obs = CollectViews(views, intrinsics, map, o);
  FrameViews frames;
  for (std::size_t i = 0; i < obs.size(); ++i) frames[obs[i].frame].push_back(static_cast<int>(i));
  ExtrinsicsResult result;
  CameraGraph graph = BuildCameraGraph(obs, frames, &result);
  const std::vector<Pose> cam_from_ref =
      SpanningTreePoses(graph, o.reference_camera, intrinsics, &result);

  std::set<int> moving;
  for (const Obs& ob : obs) {
    if (!ob.row_time_s.empty()) moving.insert(ob.frame);
  }
  BundleParams bp(ncam, frames, moving);
  InitialiseParams(obs, frames, cam_from_ref, intrinsics, bp);
  {
    int n = 0;
    const double ss = InlierSquaredSum(obs, intrinsics, bp, &n);
    result.initial_rms_px = internal::Rms(ss, n);
  }
  // Bundle adjustment rounds, each followed by outlier rejection, then the final solve.
  for (double threshold : o.outlier_thresholds_px) {
    ceres::Problem problem;
    SolveBundle(obs, intrinsics, o, o.loss != ExtrinsicsOptions::Loss::kNone, bp, &problem);
    RejectOutliers(threshold, o.min_corners_per_view, intrinsics, bp, obs);
  }
  ceres::Problem problem;
  SolveBundle(obs, intrinsics, o, false, bp, &problem);

  const double ss = ReportResiduals(obs, intrinsics, bp, &result);
  const Pose world_from_ref = WorldFromReference(o, problem, bp);
  StoreRigAndBoards(intrinsics, problem, world_from_ref, bp, &result);
  ReportPoseCovariance(&problem, intrinsics, o, ss, world_from_ref, bp, &result);
  JudgeExtrinsics(intrinsics, o, &result);
  return result;
}

std::optional<Eigen::Vector3d> TriangulateDlt(const std::vector<const Camera*>& cameras,
                                              const std::vector<Eigen::Vector2d>& pixels) {
  if (cameras.size() != pixels.size()) {
    throw Error::Usage("TriangulateDlt: " + std::to_string(cameras.size()) + " cameras but " +
                       std::to_string(pixels.size()) + " pixels");
  }
  // Normal matrix of the stacked rows; fixed-size (no heap, and no dynamic-size Eigen SVD
  // template shared with the prebuilt Ceres, which clashes under AddressSanitizer).
  Eigen::Matrix4d M = Eigen::Matrix4d::Zero();
  int rows = 0;
  for (std::size_t i = 0; i < cameras.size(); ++i) {
    const auto n = cameras[i]->Undistort(pixels[i]);
    if (!n) continue;
    Eigen::Matrix<double, 3, 4> P;
    P << cameras[i]->rotation(), cameras[i]->translation();
    const Eigen::Matrix<double, 1, 4> rx = n->x() * P.row(2) - P.row(0);
    const Eigen::Matrix<double, 1, 4> ry = n->y() * P.row(2) - P.row(1);
    M += rx.transpose() * rx + ry.transpose() * ry;
    rows += 2;
  }
  if (rows < 4) return std::nullopt;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(M);
  const Eigen::Vector4d X = eig.eigenvectors().col(0);  // smallest eigenvalue
  if (!(std::abs(X[3]) > 1e-12 * X.head<3>().norm()) || !X.allFinite()) return std::nullopt;
  return X.head<3>() / X[3];
}

}  // namespace kt::calib
