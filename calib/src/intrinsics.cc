#include "kinetrace/calib/intrinsics.h"

#include "bundle_solver.h"
#include "calib_internal.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/rotation.h"

#include <ceres/ceres.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

namespace kt::calib {
namespace {

using internal::Pose;

// A view that passed validation, with what screening and selection need.
struct Candidate {
  int input = 0;  // index of the input view
  std::vector<Eigen::Vector3d> object;
  std::vector<Eigen::Vector2d> pixels;
  std::vector<int> ids;
  std::array<Eigen::Vector2d, 4> outline;  // board rectangle mapped through the homography
  Eigen::Matrix<double, 8, 1> shape;       // outline relative to its centroid, unit RMS radius
  std::vector<int> cells;                  // sorted coverage cells of its corners
};

int CellOf(const Eigen::Vector2d& p, int width, int height, int cols, int rows) {
  const int c = std::clamp(static_cast<int>(std::floor((p.x() + 0.5) / width * cols)), 0, cols - 1);
  const int r =
      std::clamp(static_cast<int>(std::floor((p.y() + 0.5) / height * rows)), 0, rows - 1);
  return r * cols + c;
}

// Screens one view; returns the reason it is unusable, or an empty string (and fills `cand`).
std::string Screen(const Board& board, const IntrinsicsOptions& o, int width, int height,
                   Candidate* cand) {
  const int n = static_cast<int>(cand->object.size());
  if (n < std::max(o.min_corners_per_view, 4)) {
    return "too few corners: " + std::to_string(n);
  }
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& p : cand->object) mean += p.head<2>();
  mean /= n;
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  for (const auto& p : cand->object) {
    const Eigen::Vector2d d = p.head<2>() - mean;
    cov += d * d.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(cov / n);
  const double small = std::sqrt(std::max(eig.eigenvalues()[0], 0.0));
  const double large = std::sqrt(std::max(eig.eigenvalues()[1], 0.0));
  if (!(large > 0.0) || small < o.min_spread_ratio * large) return "near-collinear corners";

  std::vector<Eigen::Vector2d> plane(n);
  for (int i = 0; i < n; ++i) plane[i] = cand->object[i].head<2>();
  const std::optional<Eigen::Matrix3d> homography = internal::PlaneHomography(plane, cand->pixels);
  if (!homography) return "homography failed";
  const Eigen::Matrix3d& h = *homography;
  if (!h.allFinite() || std::abs(h.determinant()) < 1e-12 * std::pow(h.norm(), 3)) {
    return "homography failed";
  }
  const double bw = board.Width(), bh = board.Height();
  const std::array<Eigen::Vector2d, 4> rect = {Eigen::Vector2d(0, 0), Eigen::Vector2d(bw, 0),
                                               Eigen::Vector2d(bw, bh), Eigen::Vector2d(0, bh)};
  Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector3d q = h * rect[k].homogeneous();
    if (!(std::abs(q.z()) > 1e-12)) return "homography failed";
    cand->outline[k] = q.hnormalized();
    centroid += cand->outline[k] / 4.0;
  }
  double radius2 = 0.0;
  for (int k = 0; k < 4; ++k) radius2 += (cand->outline[k] - centroid).squaredNorm() / 4.0;
  if (!(radius2 > 0.0) || !std::isfinite(radius2)) return "homography failed";
  for (int k = 0; k < 4; ++k) {
    cand->shape.segment<2>(2 * k) = (cand->outline[k] - centroid) / std::sqrt(radius2);
  }
  for (const auto& p : cand->pixels) {
    cand->cells.push_back(CellOf(p, width, height, o.coverage_cols, o.coverage_rows));
  }
  std::sort(cand->cells.begin(), cand->cells.end());
  cand->cells.erase(std::unique(cand->cells.begin(), cand->cells.end()), cand->cells.end());
  return {};
}

void ValidateOptions(const IntrinsicsOptions& o, int width, int height) {
  if (width <= 0 || height <= 0) {
    throw Error::Usage("CalibrateIntrinsics: image size must be positive, got " +
                       std::to_string(width) + "×" + std::to_string(height));
  }
  if (!IsValidDistortionCount(o.model, static_cast<std::size_t>(std::max(o.distortion_count, 0)))) {
    throw Error::Usage(std::string("CalibrateIntrinsics: ") + std::to_string(o.distortion_count) +
                       " distortion coefficients are not valid for the " + ToString(o.model) +
                       " model");
  }
  if (o.max_views < 3 || o.coverage_cols < 1 || o.coverage_rows < 1 || o.outlier_factor <= 0 ||
      o.view_outlier_factor <= 0 || o.max_iterations < 1 || o.threads < 1) {
    throw Error::Usage(
        "CalibrateIntrinsics: invalid options (max_views ≥ 3, coverage grid ≥ 1, "
        "positive outlier factors, iterations and threads ≥ 1)");
  }
}

// The closed-form initial estimate of a pinhole camera (Zhang's method with the principal point
// at the image centre and no skew, as cv::initCameraMatrix2D): from each view's board
// homography the two constraints of the image of the absolute conic ω = diag(1/fx², 1/fy², 1)
// (h1ᵀωh2 = 0, h1ᵀωh1 = h2ᵀωh2), solved in least squares; then each view's board pose from
// K⁻¹H; distortion zero. Every step is closed form on fixed-size matrices, so the estimate is a
// pure function of the views, bit for bit (OpenCV's cv::calibrateCamera is not: its iterative
// refinement gave results differing by ≈ 1e-11 relative between threads and allocation
// histories, which the refinement started from it carried into the calibration). Fills intr,
// dist, poses (6 per view); throws kt::Error (kBadInput) when the views do not determine it.
void ClosedFormEstimate(const std::vector<const Candidate*>& sel, int width, int height,
                        const IntrinsicsOptions& o, double* intr, double* dist,
                        std::vector<std::array<double, 6>>* poses) {
  const Eigen::Vector2d centre(0.5 * (width - 1), 0.5 * (height - 1));
  const double s0 = std::max(width, height);  // pixel scale: keeps the conic's terms near 1
  auto fail = [&](const std::string& why) {
    return Error::BadInput({}, "camera " + o.camera_name + ": initial calibration failed: " + why);
  };
  std::vector<Eigen::Matrix3d> hs;
  Eigen::Matrix3d N = Eigen::Matrix3d::Zero();
  for (const Candidate* c : sel) {
    std::vector<Eigen::Vector2d> plane, image;
    for (std::size_t i = 0; i < c->object.size(); ++i) {
      plane.push_back(c->object[i].head<2>());
      image.push_back((c->pixels[i] - centre) / s0);
    }
    const std::optional<Eigen::Matrix3d> H = internal::PlaneHomography(plane, image);
    if (!H) throw fail("a view's board homography is degenerate");
    hs.push_back(*H);
    const Eigen::Vector3d h1 = H->col(0), h2 = H->col(1);
    const Eigen::Vector3d a = h1.cwiseProduct(h2);
    const Eigen::Vector3d b = h1.cwiseProduct(h1) - h2.cwiseProduct(h2);
    N += a * a.transpose() + b * b.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(N);
  Eigen::Vector3d w = eig.eigenvectors().col(0);
  if (w.z() < 0.0) w = -w;
  if (!(w.x() > 0.0) || !(w.y() > 0.0) || !(w.z() > 0.0) || !w.allFinite()) {
    throw fail("the views do not determine the focal length (too little perspective)");
  }
  double fx = s0 * std::sqrt(w.z() / w.x());
  double fy = s0 * std::sqrt(w.z() / w.y());
  if (o.fix_aspect_ratio) fx = fy = std::sqrt(fx * fy);
  intr[0] = fx;
  intr[1] = fy;
  intr[2] = centre.x();
  intr[3] = centre.y();
  std::fill(dist, dist + 8, 0.0);
  poses->clear();
  const Eigen::Vector3d to_normalised(s0 / fx, s0 / fy, 1.0);
  for (const Eigen::Matrix3d& H : hs) {
    const std::optional<internal::Pose> pose =
        internal::PoseFromPlaneHomography(to_normalised.asDiagonal() * H);
    if (!pose) throw fail("a view's board pose is degenerate");
    std::array<double, 6> p{};
    internal::PoseToArray(*pose, p.data());
    poses->push_back(p);
  }
}

// The initial estimate from OpenCV (cv::fisheye::calibrate) for the fisheye model, which the
// closed form above does not cover (not bitwise reproducible: see ClosedFormEstimate).
void FisheyeEstimate(const std::vector<const Candidate*>& sel, int width, int height,
                     const IntrinsicsOptions& o, double* intr, double* dist,
                     std::vector<std::array<double, 6>>* poses) {
  std::vector<cv::Mat> rvecs, tvecs;
  cv::Mat K = cv::Mat::eye(3, 3, CV_64F), D;
  try {
    std::vector<cv::Mat> obj, img;
    for (const Candidate* c : sel) {
      cv::Mat ob(1, static_cast<int>(c->object.size()), CV_64FC3);
      cv::Mat im(1, static_cast<int>(c->pixels.size()), CV_64FC2);
      for (std::size_t i = 0; i < c->object.size(); ++i) {
        ob.at<cv::Vec3d>(0, static_cast<int>(i)) = {c->object[i].x(), c->object[i].y(), 0.0};
        im.at<cv::Vec2d>(0, static_cast<int>(i)) = {c->pixels[i].x(), c->pixels[i].y()};
      }
      obj.push_back(ob);
      img.push_back(im);
    }
    int flags = cv::fisheye::CALIB_RECOMPUTE_EXTRINSIC | cv::fisheye::CALIB_FIX_SKEW;
    if (o.fix_principal_point) {
      flags |= cv::fisheye::CALIB_FIX_PRINCIPAL_POINT | cv::fisheye::CALIB_USE_INTRINSIC_GUESS;
      K.at<double>(0, 0) = K.at<double>(1, 1) = 0.5 * std::max(width, height);
      K.at<double>(0, 2) = 0.5 * (width - 1);
      K.at<double>(1, 2) = 0.5 * (height - 1);
    }
    D = cv::Mat::zeros(4, 1, CV_64F);
    cv::fisheye::calibrate(
        obj, img, cv::Size(width, height), K, D, rvecs, tvecs, flags,
        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 100, 1e-12));
  } catch (const cv::Exception& e) {
    throw Error::BadInput(
        {}, "camera " + o.camera_name + ": initial calibration (OpenCV) failed: " + e.what());
  }
  intr[0] = K.at<double>(0, 0);
  intr[1] = K.at<double>(1, 1);
  intr[2] = o.fix_principal_point ? 0.5 * (width - 1) : K.at<double>(0, 2);
  intr[3] = o.fix_principal_point ? 0.5 * (height - 1) : K.at<double>(1, 2);
  if (o.fix_aspect_ratio) intr[1] = intr[0];
  std::fill(dist, dist + 8, 0.0);
  D = D.reshape(1, static_cast<int>(D.total()));
  for (int k = 0; k < o.distortion_count && k < static_cast<int>(D.total()); ++k) {
    dist[k] = D.at<double>(k);
  }
  poses->clear();
  for (std::size_t v = 0; v < sel.size(); ++v) {
    std::array<double, 6> p{};
    cv::Mat r, t;
    rvecs[v].convertTo(r, CV_64F);
    tvecs[v].convertTo(t, CV_64F);
    for (int k = 0; k < 3; ++k) {
      p[k] = r.at<double>(k);
      p[3 + k] = t.at<double>(k);
    }
    poses->push_back(p);
  }
}

// The views of the calibrated camera (o.camera, or the first view's camera) that pass
// validation and screening, in input order; fills every view's report (camera, frame, corners,
// reason when unusable). Throws kt::Error for views of two cameras or an invalid view.
std::vector<Candidate> ScreenViews(const Board& board, int width, int height,
                                   const std::vector<ViewObservation>& views,
                                   const std::unordered_map<int, Eigen::Vector3d>& map,
                                   const IntrinsicsOptions& o, IntrinsicsResult* result) {
  result->views.resize(views.size());
  int camera_index = o.camera;
  std::vector<Candidate> candidates;
  for (std::size_t i = 0; i < views.size(); ++i) {
    const ViewObservation& v = views[i];
    IntrinsicsViewReport& rep = result->views[i];
    rep.camera = v.camera;
    rep.frame = v.frame;
    rep.corners = static_cast<int>(v.corner_ids.size());
    if (o.camera >= 0 && v.camera != o.camera) {
      rep.reason = "other camera";
      continue;
    }
    if (camera_index < 0) camera_index = v.camera;
    if (v.camera != camera_index) {
      throw Error::Usage("CalibrateIntrinsics: views of cameras " + std::to_string(camera_index) +
                         " and " + std::to_string(v.camera) +
                         " given; set IntrinsicsOptions::camera to choose one");
    }
    internal::ValidateView(v, map, width, height, o.camera_name);
    Candidate c;
    c.input = static_cast<int>(i);
    c.ids = v.corner_ids;
    c.pixels = v.pixels;
    for (int id : v.corner_ids) c.object.push_back(map.at(id));
    rep.reason = Screen(board, o, width, height, &c);
    if (rep.reason.empty()) candidates.push_back(std::move(c));
  }
  return candidates;
}

// Indices (ascending) of the candidates that are not near-duplicates (outlines within
// o.duplicate_px) of one with more corners (earlier on ties); the others' reports say whose.
std::vector<int> DistinctViews(const std::vector<Candidate>& candidates,
                               const std::vector<ViewObservation>& views,
                               const IntrinsicsOptions& o, IntrinsicsResult* result) {
  std::vector<int> order(candidates.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return candidates[a].object.size() > candidates[b].object.size();
  });
  std::vector<int> distinct;
  for (int i : order) {
    int dup_of = -1;
    for (int j : distinct) {
      double d = 0.0;
      for (int k = 0; k < 4; ++k) {
        d = std::max(d, (candidates[i].outline[k] - candidates[j].outline[k]).norm());
      }
      if (d < o.duplicate_px) {
        dup_of = j;
        break;
      }
    }
    if (dup_of >= 0) {
      result->views[candidates[i].input].reason =
          "near-duplicate of frame " + std::to_string(views[candidates[dup_of].input].frame);
    } else {
      distinct.push_back(i);
    }
  }
  std::sort(distinct.begin(), distinct.end());
  return distinct;
}

// At most o.max_views of the distinct candidates (ascending), chosen greedily for fresh
// coverage cells plus o.diversity_weight × the outline-shape distance to those already chosen;
// the others' reports say "not selected".
std::vector<int> SelectViews(const std::vector<Candidate>& candidates,
                             const std::vector<int>& distinct, const IntrinsicsOptions& o,
                             IntrinsicsResult* result) {
  if (static_cast<int>(distinct.size()) <= o.max_views) return distinct;
  std::vector<int> selected;
  std::vector<char> covered(static_cast<std::size_t>(o.coverage_cols * o.coverage_rows), 0);
  std::vector<char> taken(distinct.size(), 0);
  while (static_cast<int>(selected.size()) < o.max_views) {
    double best_score = -1.0;
    int best = -1;
    for (std::size_t k = 0; k < distinct.size(); ++k) {
      if (taken[k]) continue;
      const Candidate& c = candidates[distinct[k]];
      int fresh = 0;
      for (int cell : c.cells) fresh += covered[cell] ? 0 : 1;
      double nearest = 0.0;
      if (!selected.empty()) {
        nearest = std::numeric_limits<double>::infinity();
        for (int s : selected) nearest = std::min(nearest, (c.shape - candidates[s].shape).norm());
      }
      const double score = fresh + o.diversity_weight * nearest;
      if (score > best_score) {
        best_score = score;
        best = static_cast<int>(k);
      }
    }
    taken[best] = 1;
    selected.push_back(distinct[best]);
    for (int cell : candidates[distinct[best]].cells) covered[cell] = 1;
  }
  for (std::size_t k = 0; k < distinct.size(); ++k) {
    if (!taken[k]) result->views[candidates[distinct[k]].input].reason = "not selected";
  }
  std::sort(selected.begin(), selected.end());
  return selected;
}

// Throws kt::Error (kBadInput), listing every view's reason, when fewer than 3 views of the
// `total` given are selected.
void RequireThreeViews(std::size_t selected, std::size_t total, const IntrinsicsOptions& o,
                       const IntrinsicsResult& result) {
  if (selected >= 3) return;
  std::string why;
  for (const auto& rep : result.views) {
    if (!rep.reason.empty()) {
      why += "; frame " + std::to_string(rep.frame) + ": " + rep.reason;
    }
  }
  throw Error::BadInput({}, "camera " + o.camera_name + ": too few usable views (" +
                                std::to_string(selected) + " of " + std::to_string(total) +
                                ", at least 3 needed)" + why);
}

// Every parameter of the problem lives in one buffer, allocated once, at fixed offsets: the
// constant identity camera pose (quaternion x y z w, translation), the intrinsics, the
// distortion coefficients, then one board pose per selected view. Ceres orders parameter
// blocks by address in places (elimination groups, covariance); with one buffer the address
// order is the offset order, so the result does not depend on where the heap puts things
// (which differs between threads).
class IntrinsicParams {
 public:
  // Zeroed blocks (identity quaternion) for `views` board poses.
  explicit IntrinsicParams(std::size_t views) : params_(kPoses + 6 * views, 0.0) {
    params_[kQ + 3] = 1.0;
  }
  double* identity_q() { return params_.data() + kQ; }
  double* zero_t() { return params_.data() + kT; }
  double* intr() { return params_.data() + kIntr; }                        // fx, fy, cx, cy (px)
  double* dist() { return params_.data() + kDist; }                        // 8 distortion slots
  double* pose(std::size_t v) { return params_.data() + kPoses + 6 * v; }  // board → camera

 private:
  static constexpr std::size_t kQ = 0, kT = 4, kIntr = 7, kDist = 11, kPoses = 19;
  std::vector<double> params_;
};

// The initial intrinsics, distortion and board poses of the selected views: OpenCV's for the
// fisheye model, else the closed form.
void InitialEstimate(const std::vector<const Candidate*>& sel, int width, int height,
                     const IntrinsicsOptions& o, IntrinsicParams& params) {
  std::vector<std::array<double, 6>> poses;
  if (o.model == DistortionModel::kFisheye) {
    FisheyeEstimate(sel, width, height, o, params.intr(), params.dist(), &poses);
  } else {
    ClosedFormEstimate(sel, width, height, o, params.intr(), params.dist(), &poses);
  }
  for (std::size_t v = 0; v < sel.size(); ++v)
    std::copy(poses[v].begin(), poses[v].end(), params.pose(v));
}

// Inlier flags per selected view and corner; view flags and the reasons for dropped views.
struct Inliers {
  explicit Inliers(const std::vector<const Candidate*>& sel)
      : corner(sel.size()), view_used(sel.size(), 1), view_reason(sel.size()) {
    for (std::size_t v = 0; v < sel.size(); ++v) corner[v].assign(sel[v]->object.size(), 1);
  }
  std::vector<std::vector<char>> corner;
  std::vector<char> view_used;
  std::vector<std::string> view_reason;
};

// The projection of corner i of selected view v minus its observed pixel (px; ∞ where the
// projection fails), with aspect 1 when the aspect ratio is fixed.
Eigen::Vector2d ProjectionError(const std::vector<const Candidate*>& sel, std::size_t v,
                                std::size_t i, const IntrinsicsOptions& o,
                                IntrinsicParams& params) {
  const double aspect = o.fix_aspect_ratio ? 1.0 : 0.0;
  const internal::BoardCornerCost cost(sel[v]->pixels[i], sel[v]->object[i], o.model,
                                       o.distortion_count, aspect);
  double r[2] = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()};
  cost(params.identity_q(), params.zero_t(), params.pose(v), params.intr(), params.dist(), r);
  return Eigen::Vector2d(r[0], r[1]);
}

// Builds into `problem` (empty on entry) the least squares of the inlier corners of the used
// views (fixed aspect ratio and principal point held by a subset manifold) and solves it.
// Throws kt::Error (kBadInput) when the solution is unusable.
void BuildAndSolve(const std::vector<const Candidate*>& sel, const IntrinsicsOptions& o,
                   const Inliers& inl, IntrinsicParams& params, ceres::Problem* problem) {
  const double aspect = o.fix_aspect_ratio ? 1.0 : 0.0;
  double* const identity_q = params.identity_q();
  double* const zero_t = params.zero_t();
  double* const intr = params.intr();
  double* const dist = params.dist();
  problem->AddParameterBlock(identity_q, 4);
  problem->AddParameterBlock(zero_t, 3);
  problem->SetParameterBlockConstant(identity_q);
  problem->SetParameterBlockConstant(zero_t);
  problem->AddParameterBlock(intr, 4);
  problem->AddParameterBlock(dist, o.distortion_count);
  for (std::size_t v = 0; v < sel.size(); ++v) {
    if (!inl.view_used[v]) continue;
    for (std::size_t i = 0; i < sel[v]->object.size(); ++i) {
      if (!inl.corner[v][i]) continue;
      ceres::CostFunction* cost = internal::NewBoardCornerCost(sel[v]->pixels[i], sel[v]->object[i],
                                                               o.model, o.distortion_count, aspect);
      problem->AddResidualBlock(cost, nullptr, identity_q, zero_t, params.pose(v), intr, dist);
    }
  }
  std::vector<int> fixed_intr;
  if (o.fix_aspect_ratio) fixed_intr.push_back(1);
  if (o.fix_principal_point) {
    fixed_intr.push_back(2);
    fixed_intr.push_back(3);
  }
  if (!fixed_intr.empty()) problem->SetManifold(intr, new ceres::SubsetManifold(4, fixed_intr));

  const ceres::Solver::Options so = internal::BundleSolverOptions(o.max_iterations, o.threads);
  ceres::Solver::Summary summary;
  ceres::Solve(so, problem, &summary);
  if (!summary.IsSolutionUsable()) {
    throw Error::BadInput(
        {}, "camera " + o.camera_name + ": intrinsic refinement failed: " + summary.message);
  }
}

// RMS reprojection error (px) of every corner of the selected views (inl null) or of the inlier
// corners of the used views.
double ReprojectionRms(const std::vector<const Candidate*>& sel, const IntrinsicsOptions& o,
                       const Inliers* inl, IntrinsicParams& params) {
  double ss = 0.0;
  int n = 0;
  for (std::size_t v = 0; v < sel.size(); ++v) {
    if (inl && !inl->view_used[v]) continue;
    for (std::size_t i = 0; i < sel[v]->object.size(); ++i) {
      if (inl && !inl->corner[v][i]) continue;
      const double e = ProjectionError(sel, v, i, o, params).squaredNorm();
      ss += e;
      ++n;
    }
  }
  return internal::Rms(ss, n);
}

// One rejection round after a solve with overall RMS `rms` (px): per used view, the corners
// beyond max(o.outlier_factor·rms, o.min_outlier_px), then the view itself if its remaining RMS
// is an outlier or too few corners remain (while more than 3 views are left). Returns whether
// anything was rejected.
bool RejectOutliers(const std::vector<const Candidate*>& sel, const IntrinsicsOptions& o,
                    double rms, IntrinsicParams& params, Inliers& inl) {
  bool changed = false;
  const double threshold = std::max(o.outlier_factor * rms, o.min_outlier_px);
  int views_left = static_cast<int>(std::count(inl.view_used.begin(), inl.view_used.end(), 1));
  for (std::size_t v = 0; v < sel.size(); ++v) {
    if (!inl.view_used[v]) continue;
    // Corners first, then the view by the RMS of its remaining corners.
    int left = 0;
    double left_ss = 0.0;
    for (std::size_t i = 0; i < sel[v]->object.size(); ++i) {
      if (!inl.corner[v][i]) continue;
      const double e = ProjectionError(sel, v, i, o, params).norm();
      if (e > threshold) {
        inl.corner[v][i] = 0;
        changed = true;
      } else {
        ++left;
        left_ss += e * e;
      }
    }
    const double vrms = internal::Rms(left_ss, left);
    if (views_left > 3 && vrms > o.view_outlier_factor * rms && vrms > o.min_outlier_px) {
      inl.view_used[v] = 0;
      inl.view_reason[v] = "outlier view: RMS " + internal::Fixed(vrms, 2) + " px > " +
                           internal::Fixed(o.view_outlier_factor, 1) + " × overall " +
                           internal::Fixed(rms, 2) + " px";
      --views_left;
      changed = true;
    } else if (left < std::max(o.min_corners_per_view, 4) && views_left > 3) {
      inl.view_used[v] = 0;
      inl.view_reason[v] = "too few inlier corners: " + std::to_string(left);
      --views_left;
      changed = true;
    }
  }
  return changed;
}

// Solve, reject, repeat (at most o.max_rejection_rounds rejection rounds, until nothing
// changes); returns the last solved problem.
std::unique_ptr<ceres::Problem> RefineWithRejection(const std::vector<const Candidate*>& sel,
                                                    const IntrinsicsOptions& o,
                                                    IntrinsicParams& params, Inliers& inl) {
  std::unique_ptr<ceres::Problem> problem;
  for (int round = 0;; ++round) {
    problem = std::make_unique<ceres::Problem>();
    BuildAndSolve(sel, o, inl, params, problem.get());
    const double rms = ReprojectionRms(sel, o, &inl, params);
    if (round >= o.max_rejection_rounds) break;
    if (!RejectOutliers(sel, o, rms, params, inl)) break;
  }
  return problem;
}

// Fills the selected views' reports (use, RMS px, board pose), every corner's residual
// (observed − projected, px), the counts, the overall RMS and the sensor coverage (fraction of
// cells holding an inlier corner); returns the total squared inlier residual (px²).
double ReportViews(const std::vector<const Candidate*>& sel, int width, int height,
                   const IntrinsicsOptions& o, const Inliers& inl, IntrinsicParams& params,
                   IntrinsicsResult* result) {
  std::vector<char> covered(static_cast<std::size_t>(o.coverage_cols * o.coverage_rows), 0);
  double ss = 0.0;
  for (std::size_t v = 0; v < sel.size(); ++v) {
    IntrinsicsViewReport& rep = result->views[sel[v]->input];
    rep.used = inl.view_used[v] != 0;
    rep.reason = inl.view_reason[v];
    double vss = 0.0;
    int vn = 0;
    for (std::size_t i = 0; i < sel[v]->object.size(); ++i) {
      CornerResidual cr;
      cr.view = sel[v]->input;
      cr.corner_id = sel[v]->ids[i];
      cr.residual = -ProjectionError(sel, v, i, o, params);  // observed − projected
      cr.inlier = rep.used && inl.corner[v][i];
      result->residuals.push_back(cr);
      if (!rep.used) continue;
      if (!inl.corner[v][i]) {
        ++rep.corners_rejected;
        ++result->corners_rejected;
        continue;
      }
      vss += cr.residual.squaredNorm();
      ++vn;
      covered[CellOf(sel[v]->pixels[i], width, height, o.coverage_cols, o.coverage_rows)] = 1;
    }
    if (!rep.used) continue;
    rep.rms_px = internal::Rms(vss, vn);
    const Pose pose = internal::PoseFromArray(params.pose(v));
    rep.board_rotation = pose.R;
    rep.board_translation = pose.t;
    ss += vss;
    result->corners_used += vn;
    ++result->views_used;
  }
  result->rms_px = internal::Rms(ss, result->corners_used);
  result->coverage = static_cast<double>(std::count(covered.begin(), covered.end(), 1)) /
                     static_cast<double>(covered.size());
  return ss;
}

// The standard deviations of the intrinsics (px) and distortion from the solved problem's
// covariance scaled by the residual variance ss / (residuals − free parameters) and sigma_px;
// NaN and a verdict failure when there are too few residuals or the covariance is singular.
void ReportParameterCovariance(ceres::Problem* problem, const IntrinsicsOptions& o, double ss,
                               IntrinsicParams& params, IntrinsicsResult* result) {
  double* const intr = params.intr();
  double* const dist = params.dist();
  const int free_intr = 4 - (o.fix_aspect_ratio ? 1 : 0) - (o.fix_principal_point ? 2 : 0);
  const int p = free_intr + o.distortion_count + 6 * result->views_used;
  const int n = 2 * result->corners_used;
  result->stddev.distortion.assign(o.distortion_count, std::numeric_limits<double>::quiet_NaN());
  result->stddev.fx = result->stddev.fy = result->stddev.cx = result->stddev.cy =
      std::numeric_limits<double>::quiet_NaN();
  if (!(n > p)) {
    result->verdict.Fail("fewer residuals than parameters");
    return;
  }
  const double sigma2 = ss / (n - p);
  result->sigma_px = std::sqrt(sigma2);
  ceres::Covariance::Options co;
  co.algorithm_type = ceres::DENSE_SVD;
  co.num_threads = o.threads;
  ceres::Covariance cov(co);
  std::vector<std::pair<const double*, const double*>> blocks = {{intr, intr}, {dist, dist}};
  if (!cov.Compute(blocks, problem)) {
    result->verdict.Fail("parameter covariance is rank-deficient (degenerate views)");
    return;
  }
  double ci[16], cd[64];
  cov.GetCovarianceBlock(intr, intr, ci);
  cov.GetCovarianceBlock(dist, dist, cd);
  result->stddev.fx = std::sqrt(sigma2 * ci[0]);
  result->stddev.fy = o.fix_aspect_ratio ? result->stddev.fx : std::sqrt(sigma2 * ci[5]);
  result->stddev.cx = std::sqrt(sigma2 * ci[10]);
  result->stddev.cy = std::sqrt(sigma2 * ci[15]);
  for (int k = 0; k < o.distortion_count; ++k) {
    result->stddev.distortion[k] = std::sqrt(sigma2 * cd[k * o.distortion_count + k]);
  }
}

// Verdict failures for too few used views, poor coverage or a high RMS residual.
void JudgeIntrinsics(const IntrinsicsOptions& o, IntrinsicsResult* result) {
  if (result->views_used < o.min_views) {
    result->verdict.Fail("too few views: " + std::to_string(result->views_used) + " < " +
                         std::to_string(o.min_views));
  }
  if (result->coverage < o.min_coverage) {
    result->verdict.Fail("poor coverage: " + internal::Fixed(100.0 * result->coverage, 0) +
                         "% of the sensor cells hold a corner (< " +
                         internal::Fixed(100.0 * o.min_coverage, 0) + "%)");
  }
  if (result->rms_px > o.max_rms_px) {
    result->verdict.Fail("high residual: RMS " + internal::Fixed(result->rms_px, 3) + " px > " +
                         internal::Fixed(o.max_rms_px, 3) + " px");
  }
}

}  // namespace

IntrinsicsResult CalibrateIntrinsics(const Board& board, int width, int height,
                                     const std::vector<ViewObservation>& views,
                                     const IntrinsicsOptions& o) {
  ValidateOptions(o, width, height);
  board.Validate();
  const auto map = internal::CornerMap(board);

  IntrinsicsResult result;
  std::vector<Candidate> candidates = ScreenViews(board, width, height, views, map, o, &result);
  const std::vector<int> distinct = DistinctViews(candidates, views, o, &result);
  const std::vector<int> selected = SelectViews(candidates, distinct, o, &result);
  RequireThreeViews(selected.size(), views.size(), o, result);
  std::vector<const Candidate*> sel;
  for (int s : selected) sel.push_back(&candidates[s]);

  IntrinsicParams params(sel.size());
  InitialEstimate(sel, width, height, o, params);
  Inliers inl(sel);
  result.initial_rms_px = ReprojectionRms(sel, o, nullptr, params);
  const std::unique_ptr<ceres::Problem> problem = RefineWithRejection(sel, o, params, inl);

  const double ss = ReportViews(sel, width, height, o, inl, params, &result);
  const double* const intr = params.intr();
  std::vector<double> coeffs(params.dist(), params.dist() + o.distortion_count);
  result.camera =
      Camera(o.camera_name, width, height, intr[0], o.fix_aspect_ratio ? intr[0] : intr[1], intr[2],
             intr[3], 0.0, o.model, coeffs);
  ReportParameterCovariance(problem.get(), o, ss, params, &result);
  JudgeIntrinsics(o, &result);
  return result;
}

}  // namespace kt::calib
