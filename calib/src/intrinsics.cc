#include "kinetrace/calib/intrinsics.h"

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

}  // namespace

IntrinsicsResult CalibrateIntrinsics(const Board& board, int width, int height,
                                     const std::vector<ViewObservation>& views,
                                     const IntrinsicsOptions& o) {
  ValidateOptions(o, width, height);
  board.Validate();
  const auto map = internal::CornerMap(board);

  IntrinsicsResult result;
  result.views.resize(views.size());
  int camera_index = o.camera;
  std::vector<Candidate> candidates;
  for (std::size_t i = 0; i < views.size(); ++i) {
    const ViewObservation& v = views[i];
    IntrinsicsViewReport& rep = result.views[i];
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

  // Near-duplicates: keep the view with more corners (earlier on ties).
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
      result.views[candidates[i].input].reason =
          "near-duplicate of frame " + std::to_string(views[candidates[dup_of].input].frame);
    } else {
      distinct.push_back(i);
    }
  }
  std::sort(distinct.begin(), distinct.end());

  // Greedy selection for coverage and pose diversity.
  std::vector<int> selected;
  if (static_cast<int>(distinct.size()) <= o.max_views) {
    selected = distinct;
  } else {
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
          for (int s : selected)
            nearest = std::min(nearest, (c.shape - candidates[s].shape).norm());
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
      if (!taken[k]) result.views[candidates[distinct[k]].input].reason = "not selected";
    }
    std::sort(selected.begin(), selected.end());
  }
  if (selected.size() < 3) {
    std::string why;
    for (const auto& rep : result.views) {
      if (!rep.reason.empty()) {
        why += "; frame " + std::to_string(rep.frame) + ": " + rep.reason;
      }
    }
    throw Error::BadInput({}, "camera " + o.camera_name + ": too few usable views (" +
                                  std::to_string(selected.size()) + " of " +
                                  std::to_string(views.size()) + ", at least 3 needed)" + why);
  }

  std::vector<const Candidate*> sel;
  for (int s : selected) sel.push_back(&candidates[s]);
  // Every parameter of the problem lives in one buffer, allocated once, at fixed offsets: the
  // constant identity camera pose (quaternion x y z w, translation), the intrinsics, the
  // distortion coefficients, then one board pose per selected view. Ceres orders parameter
  // blocks by address in places (elimination groups, covariance); with one buffer the address
  // order is the offset order, so the result does not depend on where the heap puts things
  // (which differs between threads).
  constexpr std::size_t kQ = 0, kT = 4, kIntr = 7, kDist = 11, kPoses = 19;
  std::vector<double> params(kPoses + 6 * sel.size(), 0.0);
  params[kQ + 3] = 1.0;
  double* const identity_q = params.data() + kQ;
  double* const zero_t = params.data() + kT;
  double* const intr = params.data() + kIntr;
  double* const dist = params.data() + kDist;
  auto pose_of = [&](std::size_t v) { return params.data() + kPoses + 6 * v; };
  {
    std::vector<std::array<double, 6>> poses;
    if (o.model == DistortionModel::kFisheye) {
      FisheyeEstimate(sel, width, height, o, intr, dist, &poses);
    } else {
      ClosedFormEstimate(sel, width, height, o, intr, dist, &poses);
    }
    for (std::size_t v = 0; v < sel.size(); ++v)
      std::copy(poses[v].begin(), poses[v].end(), pose_of(v));
  }
  const double aspect = o.fix_aspect_ratio ? 1.0 : 0.0;

  // Inlier flags per selected view and corner; view flags.
  std::vector<std::vector<char>> inlier(sel.size());
  for (std::size_t v = 0; v < sel.size(); ++v) inlier[v].assign(sel[v]->object.size(), 1);
  std::vector<char> view_used(sel.size(), 1);
  std::vector<std::string> view_reason(sel.size());

  auto build_and_solve = [&](ceres::Problem* problem) {
    problem->AddParameterBlock(identity_q, 4);
    problem->AddParameterBlock(zero_t, 3);
    problem->SetParameterBlockConstant(identity_q);
    problem->SetParameterBlockConstant(zero_t);
    problem->AddParameterBlock(intr, 4);
    problem->AddParameterBlock(dist, o.distortion_count);
    for (std::size_t v = 0; v < sel.size(); ++v) {
      if (!view_used[v]) continue;
      for (std::size_t i = 0; i < sel[v]->object.size(); ++i) {
        if (!inlier[v][i]) continue;
        ceres::CostFunction* cost = internal::NewBoardCornerCost(
            sel[v]->pixels[i], sel[v]->object[i], o.model, o.distortion_count, aspect);
        problem->AddResidualBlock(cost, nullptr, identity_q, zero_t, pose_of(v), intr, dist);
      }
    }
    std::vector<int> fixed_intr;
    if (o.fix_aspect_ratio) fixed_intr.push_back(1);
    if (o.fix_principal_point) {
      fixed_intr.push_back(2);
      fixed_intr.push_back(3);
    }
    if (!fixed_intr.empty()) problem->SetManifold(intr, new ceres::SubsetManifold(4, fixed_intr));

    ceres::Solver::Options so;
    so.linear_solver_type = ceres::DENSE_SCHUR;
    so.max_num_iterations = o.max_iterations;
    so.num_threads = o.threads;
    so.function_tolerance = 1e-12;
    so.gradient_tolerance = 1e-14;
    so.parameter_tolerance = 1e-12;
    so.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(so, problem, &summary);
    if (!summary.IsSolutionUsable()) {
      throw Error::BadInput(
          {}, "camera " + o.camera_name + ": intrinsic refinement failed: " + summary.message);
    }
  };

  auto residual_of = [&](std::size_t v, std::size_t i) {
    const internal::BoardCornerCost cost(sel[v]->pixels[i], sel[v]->object[i], o.model,
                                         o.distortion_count, aspect);
    double r[2] = {std::numeric_limits<double>::infinity(),
                   std::numeric_limits<double>::infinity()};
    cost(identity_q, zero_t, pose_of(v), intr, dist, r);
    return Eigen::Vector2d(r[0], r[1]);
  };

  {
    double ss = 0.0;
    int n = 0;
    for (std::size_t v = 0; v < sel.size(); ++v) {
      for (std::size_t i = 0; i < sel[v]->object.size(); ++i) {
        ss += residual_of(v, i).squaredNorm();
        ++n;
      }
    }
    result.initial_rms_px = internal::Rms(ss, n);
  }

  std::unique_ptr<ceres::Problem> problem;
  for (int round = 0;; ++round) {
    problem = std::make_unique<ceres::Problem>();
    build_and_solve(problem.get());
    double ss = 0.0;
    int n = 0;
    for (std::size_t v = 0; v < sel.size(); ++v) {
      if (!view_used[v]) continue;
      for (std::size_t i = 0; i < sel[v]->object.size(); ++i) {
        if (!inlier[v][i]) continue;
        const double e = residual_of(v, i).squaredNorm();
        ss += e;
        ++n;
      }
    }
    const double rms = internal::Rms(ss, n);
    if (round >= o.max_rejection_rounds) break;
    bool changed = false;
    const double threshold = std::max(o.outlier_factor * rms, o.min_outlier_px);
    int views_left = static_cast<int>(std::count(view_used.begin(), view_used.end(), 1));
    for (std::size_t v = 0; v < sel.size(); ++v) {
      if (!view_used[v]) continue;
      // Corners first, then the view by the RMS of its remaining corners.
      int left = 0;
      double left_ss = 0.0;
      for (std::size_t i = 0; i < sel[v]->object.size(); ++i) {
        if (!inlier[v][i]) continue;
        const double e = residual_of(v, i).norm();
        if (e > threshold) {
          inlier[v][i] = 0;
          changed = true;
        } else {
          ++left;
          left_ss += e * e;
        }
      }
      const double vrms = internal::Rms(left_ss, left);
      if (views_left > 3 && vrms > o.view_outlier_factor * rms && vrms > o.min_outlier_px) {
        view_used[v] = 0;
        view_reason[v] = "outlier view: RMS " + internal::Fixed(vrms, 2) + " px > " +
                         internal::Fixed(o.view_outlier_factor, 1) + " × overall " +
                         internal::Fixed(rms, 2) + " px";
        --views_left;
        changed = true;
      } else if (left < std::max(o.min_corners_per_view, 4) && views_left > 3) {
        view_used[v] = 0;
        view_reason[v] = "too few inlier corners: " + std::to_string(left);
        --views_left;
        changed = true;
      }
    }
    if (!changed) break;
  }

  // Results: residuals, per-view RMS, coverage.
  std::vector<char> covered(static_cast<std::size_t>(o.coverage_cols * o.coverage_rows), 0);
  double ss = 0.0;
  for (std::size_t v = 0; v < sel.size(); ++v) {
    IntrinsicsViewReport& rep = result.views[sel[v]->input];
    rep.used = view_used[v] != 0;
    rep.reason = view_reason[v];
    double vss = 0.0;
    int vn = 0;
    for (std::size_t i = 0; i < sel[v]->object.size(); ++i) {
      CornerResidual cr;
      cr.view = sel[v]->input;
      cr.corner_id = sel[v]->ids[i];
      cr.residual = -residual_of(v, i);  // observed − projected
      cr.inlier = rep.used && inlier[v][i];
      result.residuals.push_back(cr);
      if (!rep.used) continue;
      if (!inlier[v][i]) {
        ++rep.corners_rejected;
        ++result.corners_rejected;
        continue;
      }
      vss += cr.residual.squaredNorm();
      ++vn;
      covered[CellOf(sel[v]->pixels[i], width, height, o.coverage_cols, o.coverage_rows)] = 1;
    }
    if (!rep.used) continue;
    rep.rms_px = internal::Rms(vss, vn);
    const Pose pose = internal::PoseFromArray(pose_of(v));
    rep.board_rotation = pose.R;
    rep.board_translation = pose.t;
    ss += vss;
    result.corners_used += vn;
    ++result.views_used;
  }
  result.rms_px = internal::Rms(ss, result.corners_used);
  result.coverage = static_cast<double>(std::count(covered.begin(), covered.end(), 1)) /
                    static_cast<double>(covered.size());

  std::vector<double> coeffs(dist, dist + o.distortion_count);
  result.camera =
      Camera(o.camera_name, width, height, intr[0], o.fix_aspect_ratio ? intr[0] : intr[1], intr[2],
             intr[3], 0.0, o.model, coeffs);

  // Covariance.
  const int free_intr = 4 - (o.fix_aspect_ratio ? 1 : 0) - (o.fix_principal_point ? 2 : 0);
  const int p = free_intr + o.distortion_count + 6 * result.views_used;
  const int n = 2 * result.corners_used;
  result.stddev.distortion.assign(o.distortion_count, std::numeric_limits<double>::quiet_NaN());
  result.stddev.fx = result.stddev.fy = result.stddev.cx = result.stddev.cy =
      std::numeric_limits<double>::quiet_NaN();
  if (n > p) {
    const double sigma2 = ss / (n - p);
    result.sigma_px = std::sqrt(sigma2);
    ceres::Covariance::Options co;
    co.algorithm_type = ceres::DENSE_SVD;
    co.num_threads = o.threads;
    ceres::Covariance cov(co);
    std::vector<std::pair<const double*, const double*>> blocks = {{intr, intr}, {dist, dist}};
    if (cov.Compute(blocks, problem.get())) {
      double ci[16], cd[64];
      cov.GetCovarianceBlock(intr, intr, ci);
      cov.GetCovarianceBlock(dist, dist, cd);
      result.stddev.fx = std::sqrt(sigma2 * ci[0]);
      result.stddev.fy = o.fix_aspect_ratio ? result.stddev.fx : std::sqrt(sigma2 * ci[5]);
      result.stddev.cx = std::sqrt(sigma2 * ci[10]);
      result.stddev.cy = std::sqrt(sigma2 * ci[15]);
      for (int k = 0; k < o.distortion_count; ++k) {
        result.stddev.distortion[k] = std::sqrt(sigma2 * cd[k * o.distortion_count + k]);
      }
    } else {
      result.verdict.Fail("parameter covariance is rank-deficient (degenerate views)");
    }
  } else {
    result.verdict.Fail("fewer residuals than parameters");
  }

  if (result.views_used < o.min_views) {
    result.verdict.Fail("too few views: " + std::to_string(result.views_used) + " < " +
                        std::to_string(o.min_views));
  }
  if (result.coverage < o.min_coverage) {
    result.verdict.Fail("poor coverage: " + internal::Fixed(100.0 * result.coverage, 0) +
                        "% of the sensor cells hold a corner (< " +
                        internal::Fixed(100.0 * o.min_coverage, 0) + "%)");
  }
  if (result.rms_px > o.max_rms_px) {
    result.verdict.Fail("high residual: RMS " + internal::Fixed(result.rms_px, 3) + " px > " +
                        internal::Fixed(o.max_rms_px, 3) + " px");
  }
  return result;
}

}  // namespace kt::calib
