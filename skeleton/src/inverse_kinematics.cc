#include "kinetrace/skeleton/inverse_kinematics.h"

#include <ceres/ceres.h>

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <limits>
#include <memory>
#include <mutex>
#include <numbers>
#include <set>

#include "kinetrace/core/error.h"
#include "kinetrace/core/parallel.h"
#include "kinetrace/skeleton/kinematics.h"
#include "kinetrace/skeleton/rigid_fit.h"

namespace kt::skeleton {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kPi = std::numbers::pi;
// Starting angles per rotational coordinate of a joint in the robust initialisation: the
// default and the default + π (the other branch), in every combination.
constexpr int kStartsPerRotation = 2;

// Everything the chunk solvers share (read-only while solving).
struct Setup {
  const Model* model = nullptr;
  const MarkerTrajectories* data = nullptr;
  const IkOptions* options = nullptr;
  std::vector<int> markers;             // used model markers
  std::vector<std::size_t> data_index;  // their column in the data
  std::vector<double> weight;           // wᵢ > 0
  std::vector<int> free;                // model coordinate index of each parameter
  std::vector<int> param_of;            // parameter index of each coordinate, −1 if fixed
  Eigen::VectorXd q_fixed;              // defaults (locked and unobserved stay there)
  std::vector<int> unobserved;          // unlocked coordinates no used marker or task moves
  std::vector<double> lower, upper;     // per parameter (±inf when not clamped)
  struct Goal {
    int param;
    double weight;
    double value;
    const std::vector<double>* per_frame;  // null or one value per data frame
  };
  std::vector<Goal> goals;
  std::vector<std::size_t> frames;             // data frames to solve
  std::vector<std::vector<int>> seg_markers;   // per segment: indices into `markers`
  std::vector<std::vector<int>> joint_params;  // per segment: parameters of its own joint
};

// Per-frame inputs of the cost function.
struct FrameState {
  Eigen::Matrix3Xd target;    // 3 × markers (zero for missing)
  std::vector<double> scale;  // sqrt(wᵢ·ρ'ᵢ/Σw); 0 = missing
  std::vector<double> goal_target;
  std::vector<double> goal_scale;  // sqrt(ω), 0 = inactive
  Eigen::VectorXd prediction;      // constant-velocity prediction (free coordinates)
  double reg_scale = 0.0;          // sqrt(λ) or 0
};

// All residuals of one frame in one cost function: 3 per used marker, one per coordinate goal,
// and (with temporal regularisation) one per free coordinate.
class FrameCost final : public ceres::CostFunction {
 public:
  FrameCost(const Setup& setup, Kinematics* kin, const FrameState* state, bool with_reg)
      : setup_(setup), kin_(kin), state_(state), with_reg_(with_reg) {
    const int nf = static_cast<int>(setup.free.size());
    set_num_residuals(3 * static_cast<int>(setup.markers.size()) +
                      static_cast<int>(setup.goals.size()) + (with_reg ? nf : 0));
    mutable_parameter_block_sizes()->push_back(nf);
  }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const int nf = static_cast<int>(setup_.free.size());
    const int nm = static_cast<int>(setup_.markers.size());
    const double* p = parameters[0];
    q_ = setup_.q_fixed;
    for (int k = 0; k < nf; ++k) q_[setup_.free[k]] = p[k];
    double* jac = jacobians != nullptr ? jacobians[0] : nullptr;
    kin_->Evaluate(q_, setup_.markers, &pos_, jac != nullptr ? &jac_ : nullptr);
    if (!pos_.allFinite()) return false;
    const FrameState& st = *state_;
    for (int i = 0; i < nm; ++i) {
      const double s = st.scale[i];
      for (int r = 0; r < 3; ++r) {
        const int row = 3 * i + r;
        residuals[row] = s != 0.0 ? s * (pos_(r, i) - st.target(r, i)) : 0.0;
        if (jac == nullptr) continue;
        double* out = jac + static_cast<std::ptrdiff_t>(row) * nf;
        if (s == 0.0) {
          std::fill(out, out + nf, 0.0);
        } else {
          for (int k = 0; k < nf; ++k) out[k] = s * jac_(row, setup_.free[k]);
        }
      }
    }
    int row = 3 * nm;
    for (std::size_t g = 0; g < setup_.goals.size(); ++g, ++row) {
      const double s = st.goal_scale[g];
      const int k = setup_.goals[g].param;
      residuals[row] = s != 0.0 ? s * (p[k] - st.goal_target[g]) : 0.0;
      if (jac != nullptr) {
        double* out = jac + static_cast<std::ptrdiff_t>(row) * nf;
        std::fill(out, out + nf, 0.0);
        out[k] = s;
      }
    }
    if (with_reg_) {
      for (int k = 0; k < nf; ++k, ++row) {
        const double s = st.reg_scale;
        residuals[row] = s != 0.0 ? s * (p[k] - st.prediction[k]) : 0.0;
        if (jac != nullptr) {
          double* out = jac + static_cast<std::ptrdiff_t>(row) * nf;
          std::fill(out, out + nf, 0.0);
          out[k] = s;
        }
      }
    }
    return true;
  }

 private:
  const Setup& setup_;
  Kinematics* kin_;
  const FrameState* state_;
  bool with_reg_;
  mutable Eigen::VectorXd q_;
  mutable Eigen::Matrix3Xd pos_;
  mutable Eigen::MatrixXd jac_;
};

double RobustWeight(IkOptions::RobustLoss loss, double c, double d2) {
  switch (loss) {
    case IkOptions::RobustLoss::kNone:
      return 1.0;
    case IkOptions::RobustLoss::kHuber:
      return d2 <= c * c ? 1.0 : c / std::sqrt(d2);
    case IkOptions::RobustLoss::kCauchy:
      return 1.0 / (1.0 + d2 / (c * c));
  }
  return 1.0;
}

double RobustRho(IkOptions::RobustLoss loss, double c, double d2) {
  switch (loss) {
    case IkOptions::RobustLoss::kNone:
      return d2;
    case IkOptions::RobustLoss::kHuber:
      return d2 <= c * c ? d2 : 2.0 * c * std::sqrt(d2) - c * c;
    case IkOptions::RobustLoss::kCauchy:
      return c * c * std::log1p(d2 / (c * c));
  }
  return d2;
}

// Solves the frames of one chunk at a time; one instance per thread.
class ChunkSolver {
 public:
  explicit ChunkSolver(const Setup& setup)
      : s_(setup),
        opt_(*setup.options),
        kin_(*setup.model),
        x_(Eigen::VectorXd::Zero(static_cast<Eigen::Index>(setup.free.size()))) {
    const std::size_t nm = s_.markers.size();
    state_.target.setZero(3, static_cast<Eigen::Index>(nm));
    state_.scale.assign(nm, 0.0);
    state_.goal_target.assign(s_.goals.size(), 0.0);
    state_.goal_scale.assign(s_.goals.size(), 0.0);
    state_.prediction.setZero(x_.size());
    robust_.assign(nm, 1.0);
    valid_.assign(nm, 0);
    ceres::Problem::Options po;
    po.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    problem_ = std::make_unique<ceres::Problem>(po);
    cost_ = std::make_unique<FrameCost>(s_, &kin_, &state_, opt_.temporal_weight > 0.0);
    if (x_.size() > 0) {
      problem_->AddResidualBlock(cost_.get(), nullptr, x_.data());
      for (Eigen::Index k = 0; k < x_.size(); ++k) {
        if (std::isfinite(s_.lower[k])) problem_->SetParameterLowerBound(x_.data(), k, s_.lower[k]);
        if (std::isfinite(s_.upper[k])) problem_->SetParameterUpperBound(x_.data(), k, s_.upper[k]);
      }
    }
    so_.linear_solver_type = ceres::DENSE_QR;
    so_.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
    so_.max_num_iterations = opt_.max_iterations;
    so_.parameter_tolerance = 1e-2 * opt_.accuracy;
    so_.function_tolerance = 1e-2 * opt_.accuracy * opt_.accuracy;
    so_.gradient_tolerance = 1e-4 * opt_.accuracy * opt_.accuracy;
    so_.num_threads = 1;
    so_.logging_type = ceres::SILENT;
    so_.minimizer_progress_to_stdout = false;
  }

  // Solves setup.frames[begin, end) into out[begin, end).
  void SolveChunk(std::size_t begin, std::size_t end, std::vector<IkFrameResult>* out) {
    bool have_last = false;
    int failed_since = 0;
    for (std::size_t k = begin; k < end; ++k) {
      IkFrameResult& r = (*out)[k];
      const bool prev1 = k >= begin + 1 && (*out)[k - 1].valid;
      const bool prev2 = k >= begin + 2 && (*out)[k - 2].valid;
      const bool init = !have_last || failed_since > opt_.max_gap_frames;
      SolveFrame(s_.frames[k], init, prev1 && prev2 ? &(*out)[k - 1] : nullptr,
                 prev1 && prev2 ? &(*out)[k - 2] : nullptr, &r);
      if (r.valid) {
        have_last = true;
        failed_since = 0;
      } else {
        ++failed_since;
      }
    }
  }

 private:
  void Fail(IkFrameStatus status, std::string reason, IkFrameResult* r) {
    r->valid = false;
    r->status = status;
    r->reason = std::move(reason);
    r->coordinates.setConstant(s_.model->coordinates.size(), kNaN);
    r->marker_residuals.setConstant(3, static_cast<Eigen::Index>(s_.markers.size()), kNaN);
    r->total_squared_error = r->marker_error_rms = r->marker_error_max = r->cost = kNaN;
    r->worst_marker.clear();
  }

  Eigen::VectorXd FullQ(const Eigen::VectorXd& x) const {
    Eigen::VectorXd q = s_.q_fixed;
    for (std::size_t k = 0; k < s_.free.size(); ++k) q[s_.free[k]] = x[k];
    return q;
  }

  // Weight sum and counts of a frame's valid markers and active coordinate tasks.
  struct FrameCounts {
    double wsum = 0.0;
    int nvalid = 0;
    int ngoals = 0;
  };

  // Marker errors, cost and the weighted Jacobian of a solution.
  struct SolutionErrors {
    double sse = 0.0, dmax = -1.0, cost = 0.0;
    Eigen::MatrixXd jw;
  };

  // Solves data frame f into *r: targets, start, solve, evaluate, rank test, result.
  void SolveFrame(std::size_t f, bool init, const IkFrameResult* p1, const IkFrameResult* p2,
                  IkFrameResult* r) {
    const int nf = static_cast<int>(s_.free.size());
    r->data_frame = f;
    r->time_s = s_.data->time_base().time_s(f);
    r->iterations = 0;
    const FrameCounts n = LoadFrameTargets(f, r);
    if (nf == 0 && !s_.unobserved.empty()) {
      Fail(IkFrameStatus::kTooFewMarkers,
           "no used marker and no coordinate task moves any of the " +
               std::to_string(s_.unobserved.size()) + " unlocked coordinates",
           r);
      return;
    }
    if (3 * n.nvalid + n.ngoals < nf) {
      Fail(IkFrameStatus::kTooFewMarkers,
           std::to_string(n.nvalid) + " valid markers and " + std::to_string(n.ngoals) +
               " coordinate tasks cannot determine " + std::to_string(nf) + " free coordinates",
           r);
      return;
    }
    SetStartingPoint(f, init, p1, p2, r);
    ceres::Solver::Summary summary;
    if (!SolvePasses(n.wsum, &summary, r)) return;
    SolutionErrors e = EvaluateSolution(n, r);
    if (!DetermineCoordinates(&e.jw, r)) return;
    FinishResult(n.nvalid, e, summary, r);
  }

  // Fills state_ targets/scales and valid_ for frame f; sets r->valid_markers; returns counts.
  FrameCounts LoadFrameTargets(std::size_t f, IkFrameResult* r) {
    const MarkerTrajectories& data = *s_.data;
    const std::size_t nm = s_.markers.size();
    FrameCounts n;
    double& wsum = n.wsum;
    int& nvalid = n.nvalid;
    int& ngoals = n.ngoals;
    // Marker targets and the frame's weight sum.
    for (std::size_t i = 0; i < nm; ++i) {
      const std::size_t d = s_.data_index[i];
      const Eigen::Vector3d& x = data.position(f, d);
      if (data.valid(f, d) && x.allFinite()) {
        state_.target.col(static_cast<Eigen::Index>(i)) = x;
        wsum += s_.weight[i];
        ++nvalid;
        valid_[i] = 1;
      } else {
        state_.target.col(static_cast<Eigen::Index>(i)).setZero();
        valid_[i] = 0;
      }
      state_.scale[i] = 0.0;
    }
    r->valid_markers = nvalid;
    for (std::size_t g = 0; g < s_.goals.size(); ++g) {
      const Setup::Goal& goal = s_.goals[g];
      const double v = goal.per_frame != nullptr ? (*goal.per_frame)[f] : goal.value;
      const bool on = std::isfinite(v);
      state_.goal_target[g] = on ? v : 0.0;
      state_.goal_scale[g] = on ? std::sqrt(goal.weight) : 0.0;
      ngoals += on ? 1 : 0;
    }
    return n;
  }

  // Sets x_ (robust initialisation when init, clamped) and the temporal prediction from p1, p2.
  void SetStartingPoint(std::size_t f, bool init, const IkFrameResult* p1, const IkFrameResult* p2,
                        IkFrameResult* r) {
    const int nf = static_cast<int>(s_.free.size());
    // Starting point.
    r->initialised = init;
    if (init) {
      // Copy into the buffer Ceres holds (a move assignment would swap the buffer away).
      const Eigen::VectorXd start = RobustInitialisation(f);
      std::copy(start.data(), start.data() + nf, x_.data());
    }
    for (int k = 0; k < nf; ++k) x_[k] = std::clamp(x_[k], s_.lower[k], s_.upper[k]);
    // Temporal regularisation from the two previous solutions.
    state_.reg_scale = 0.0;
    if (opt_.temporal_weight > 0.0 && p1 != nullptr && p2 != nullptr) {
      for (int k = 0; k < nf; ++k) {
        const double v = 2.0 * p1->coordinates[s_.free[k]] - p2->coordinates[s_.free[k]];
        // A coordinate left undetermined in a previous frame (partial solution): no pull.
        state_.prediction[k] = std::isfinite(v) ? v : x_[k];
      }
      state_.reg_scale = std::sqrt(opt_.temporal_weight);
    }
  }

  // Runs Ceres (reweighted passes with a robust loss); false after Fail() on a solver failure.
  bool SolvePasses(double wsum, ceres::Solver::Summary* summary_out, IkFrameResult* r) {
    const std::size_t nm = s_.markers.size();
    const int nf = static_cast<int>(s_.free.size());
    ceres::Solver::Summary& summary = *summary_out;
    // Solve; with a robust loss, iteratively reweighted.
    std::fill(robust_.begin(), robust_.end(), 1.0);
    const bool robust = opt_.robust_loss != IkOptions::RobustLoss::kNone;
    const int passes = robust ? std::max(1, opt_.robust_max_passes) : 1;
    for (int pass = 0; pass < passes; ++pass) {
      for (std::size_t i = 0; i < nm; ++i) {
        state_.scale[i] =
            valid_[i] != 0 && wsum > 0.0 ? std::sqrt(s_.weight[i] * robust_[i] / wsum) : 0.0;
      }
      if (nf > 0) {
        ceres::Solve(so_, problem_.get(), &summary);
        r->iterations += static_cast<int>(summary.iterations.size()) - 1;
        if (summary.termination_type == ceres::FAILURE ||
            summary.termination_type == ceres::USER_FAILURE) {
          Fail(IkFrameStatus::kSolverFailed, "Ceres: " + summary.message, r);
          return false;
        }
      }
      if (!robust) break;
      // New weights from the current distances.
      kin_.Evaluate(FullQ(x_), s_.markers, &pos_, nullptr);
      double change = 0.0;
      for (std::size_t i = 0; i < nm; ++i) {
        if (valid_[i] == 0) continue;
        const Eigen::Index c = static_cast<Eigen::Index>(i);
        const double d2 = (pos_.col(c) - state_.target.col(c)).squaredNorm();
        const double w = RobustWeight(opt_.robust_loss, opt_.robust_scale_m, d2);
        change = std::max(change, std::abs(w - robust_[i]));
        robust_[i] = w;
      }
      if (change <= 1e-6) break;
    }
    return true;
  }

  // Sets r's coordinates, marker residuals and worst marker; returns errors, cost and Jacobian.
  SolutionErrors EvaluateSolution(const FrameCounts& n, IkFrameResult* r) {
    const std::size_t nm = s_.markers.size();
    const int nf = static_cast<int>(s_.free.size());
    const double wsum = n.wsum;
    SolutionErrors out;
    double& sse = out.sse;
    double& dmax = out.dmax;
    double& cost = out.cost;
    // Evaluate the solution: marker errors, cost, rank.
    const Eigen::VectorXd q = FullQ(x_);
    kin_.Evaluate(q, s_.markers, &pos_, &jac_);
    r->coordinates = q;
    r->marker_residuals.setConstant(3, static_cast<Eigen::Index>(nm), kNaN);
    double marker_cost = 0.0;
    r->worst_marker.clear();
    out.jw = Eigen::MatrixXd::Zero(3 * n.nvalid + n.ngoals, nf);
    Eigen::MatrixXd& jw = out.jw;
    int row = 0;
    for (std::size_t i = 0; i < nm; ++i) {
      if (valid_[i] == 0) continue;
      const Eigen::Index c = static_cast<Eigen::Index>(i);
      const Eigen::Vector3d e = pos_.col(c) - state_.target.col(c);
      r->marker_residuals.col(c) = e;
      const double d2 = e.squaredNorm();
      sse += d2;
      if (d2 > dmax) {
        dmax = d2;
        r->worst_marker = s_.model->markers[s_.markers[i]].name;
      }
      marker_cost += s_.weight[i] * RobustRho(opt_.robust_loss, opt_.robust_scale_m, d2);
      const double sc = std::sqrt(s_.weight[i] / wsum);
      for (int a = 0; a < 3; ++a, ++row) {
        for (int k = 0; k < nf; ++k) jw(row, k) = sc * jac_(3 * c + a, s_.free[k]);
      }
    }
    cost = wsum > 0.0 ? 0.5 * marker_cost / wsum : 0.0;
    for (std::size_t g = 0; g < s_.goals.size(); ++g) {
      if (state_.goal_scale[g] == 0.0) continue;
      const int k = s_.goals[g].param;
      jw(row++, k) = state_.goal_scale[g];
      const double dq = x_[k] - state_.goal_target[g];
      cost += 0.5 * s_.goals[g].weight * dq * dq;
    }
    if (state_.reg_scale > 0.0) {
      cost += 0.5 * opt_.temporal_weight * (x_ - state_.prediction).squaredNorm();
    }
    return out;
  }

  // Lists undetermined coordinates, rank-tests *jw_io (clobbered); false after Fail() if deficient.
  bool DetermineCoordinates(Eigen::MatrixXd* jw_io, IkFrameResult* r) {
    const int nf = static_cast<int>(s_.free.size());
    Eigen::MatrixXd& jw = *jw_io;
    // Columns of coordinates no valid marker or task depends on (partial solutions leave them
    // out of the rank test and report them undetermined).
    std::vector<int> coord_of_col;
    std::vector<Eigen::Index> keep;
    r->undetermined.clear();
    const std::vector<char> ambiguous =
        opt_.partial_solutions ? AmbiguousParameters() : std::vector<char>(nf, 0);
    for (int k = 0; k < nf; ++k) {
      if (opt_.partial_solutions && (ambiguous[k] || !(jw.col(k).norm() > 1e-12))) {
        r->undetermined.push_back(s_.model->coordinates[s_.free[k]].name);
      } else {
        keep.push_back(k);
        coord_of_col.push_back(s_.free[k]);
      }
    }
    std::string deficient;
    if (!r->undetermined.empty() && keep.empty()) {
      deficient = "every coordinate";
    } else if (!r->undetermined.empty()) {
      Eigen::MatrixXd jr(jw.rows(), static_cast<Eigen::Index>(keep.size()));
      for (std::size_t k = 0; k < keep.size(); ++k) {
        jr.col(static_cast<Eigen::Index>(k)) = jw.col(keep[k]);
      }
      deficient = RankDeficiency(&jr, coord_of_col);
    } else {
      deficient = RankDeficiency(&jw, coord_of_col);
    }
    if (!deficient.empty()) {
      r->undetermined.clear();
      Fail(IkFrameStatus::kRankDeficient,
           "Jacobian rank-deficient at the solution; undetermined: " + deficient, r);
      return false;
    }
    return true;
  }

  // Marks r valid with its status, reason (partial coordinates set NaN) and error summary.
  void FinishResult(int nvalid, const SolutionErrors& e, const ceres::Solver::Summary& summary,
                    IkFrameResult* r) {
    const int nf = static_cast<int>(s_.free.size());
    const double sse = e.sse, dmax = e.dmax, cost = e.cost;
    r->valid = true;
    r->status = nf == 0 || summary.termination_type == ceres::CONVERGENCE
                    ? IkFrameStatus::kSolved
                    : IkFrameStatus::kMaxIterations;
    r->reason = r->status == IkFrameStatus::kSolved ? "" : "iteration limit reached";
    if (!r->undetermined.empty()) {
      std::string names;
      for (const std::string& n : r->undetermined) {
        names += (names.empty() ? "" : ", ") + n;
        r->coordinates[s_.model->FindCoordinate(n)] = kNaN;
      }
      r->reason += (r->reason.empty() ? "" : "; ") + ("partial: undetermined " + names);
    }
    for (int c : s_.unobserved) r->coordinates[c] = kNaN;
    r->total_squared_error = sse;
    r->marker_error_rms = nvalid > 0 ? std::sqrt(sse / nvalid) : kNaN;
    r->marker_error_max = nvalid > 0 ? std::sqrt(dmax) : kNaN;
    r->cost = cost;
  }

  // Parameters a frame's data cannot tell apart from a mirrored solution (partial solutions):
  // a chain of two or more segments without a valid marker above a segment with one (e.g. thigh
  // and shank unseen, foot seen) reaches the same distal pose with the knee bent either way, so
  // the joints of those segments and of the seen one are ambiguous. 1 per free parameter.
  std::vector<char> AmbiguousParameters() const {
    const Model& model = *s_.model;
    const std::size_t ns = model.segments.size();
    std::vector<char> seen(ns, 0), out(s_.free.size(), 0);
    for (std::size_t g = 0; g < ns; ++g) {
      for (int i : s_.seg_markers[g]) seen[g] = seen[g] || valid_[i];
    }
    for (std::size_t g = 0; g < ns; ++g) {
      if (!seen[g]) continue;
      std::vector<int> chain;  // unseen ancestors directly above g
      for (int a = model.segments[g].parent; a >= 0 && !seen[a]; a = model.segments[a].parent) {
        chain.push_back(a);
      }
      if (chain.size() < 2) continue;
      chain.push_back(static_cast<int>(g));
      for (int c : chain) {
        for (int k : s_.joint_params[c]) out[k] = 1;
      }
    }
    return out;
  }

  // Names of free coordinates the weighted Jacobian does not determine ("" = full rank).
  // `coord_of_col`: the model coordinate of each column.
  std::string RankDeficiency(Eigen::MatrixXd* jw, const std::vector<int>& coord_of_col) const {
    const Eigen::Index nf = jw->cols();
    if (nf == 0) return {};
    std::string names;
    auto add = [&](Eigen::Index k) {
      if (!names.empty()) names += ", ";
      names += s_.model->coordinates[coord_of_col[static_cast<std::size_t>(k)]].name;
    };
    for (Eigen::Index k = 0; k < nf; ++k) {
      const double n = jw->col(k).norm();
      if (!(n > 1e-12)) {
        add(k);
        jw->col(k).setZero();
      } else {
        jw->col(k) /= n;
      }
    }
    if (!names.empty()) return names;
    if (jw->rows() < nf) {
      for (Eigen::Index k = 0; k < nf; ++k) add(k);
      return names;
    }
    Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(*jw);
    qr.setThreshold(opt_.rank_tolerance);
    const Eigen::Index rank = qr.rank();
    if (rank == nf) return {};
    for (Eigen::Index k = rank; k < nf; ++k) add(qr.colsPermutation().indices()[k]);
    return names;
  }

  // The robust start of a frame: segment by segment, a rigid fit of the segment's valid markers
  // and a multi-start least-squares solve of its joint's coordinates towards that pose.
  Eigen::VectorXd RobustInitialisation(std::size_t f) {
    const Model& model = *s_.model;
    const MarkerTrajectories& data = *s_.data;
    Eigen::VectorXd q = s_.q_fixed;
    for (std::size_t s = 0; s < model.segments.size(); ++s) {
      const std::vector<int>& params = s_.joint_params[s];
      if (params.empty()) continue;
      std::vector<int> idx;
      for (int i : s_.seg_markers[s]) {
        const std::size_t d = s_.data_index[i];
        if (data.valid(f, d) && data.position(f, d).allFinite()) idx.push_back(i);
      }
      if (idx.size() < 3) continue;
      Eigen::Matrix3Xd local(3, idx.size()), world(3, idx.size());
      Eigen::VectorXd w(idx.size());
      std::vector<int> model_idx(idx.size());
      for (std::size_t k = 0; k < idx.size(); ++k) {
        const Eigen::Index c = static_cast<Eigen::Index>(k);
        model_idx[k] = s_.markers[idx[k]];
        local.col(c) = model.markers[model_idx[k]].location;
        world.col(c) = data.position(f, s_.data_index[idx[k]]);
        w[c] = s_.weight[idx[k]];
      }
      const std::optional<RigidTransform> pose = FitRigidTransform(local, world, &w);
      if (!pose) continue;
      const Eigen::Matrix3Xd target = ((pose->rotation * local).colwise() + pose->translation);
      SolveJoint(params, model_idx, target, &q);
    }
    Eigen::VectorXd x(static_cast<Eigen::Index>(s_.free.size()));
    for (std::size_t k = 0; k < s_.free.size(); ++k) x[k] = q[s_.free[k]];
    return x;
  }

  // Multi-start Levenberg–Marquardt over the parameters `params` of one joint, minimising the
  // distance of the markers `model_idx` to `target`; keeps the best start in *q.
  void SolveJoint(const std::vector<int>& params, const std::vector<int>& model_idx,
                  const Eigen::Matrix3Xd& target, Eigen::VectorXd* q) {
    const Model& model = *s_.model;
    const int np = static_cast<int>(params.size());
    std::vector<int> rot;  // positions in params of rotational coordinates
    for (int k = 0; k < np; ++k) {
      if (model.coordinates[s_.free[params[k]]].type == Coordinate::Type::kRotational) {
        rot.push_back(k);
      }
    }
    const int nr = std::min<int>(static_cast<int>(rot.size()), 3);
    int starts = 1;
    for (int k = 0; k < nr; ++k) starts *= kStartsPerRotation;
    const Eigen::VectorXd base = *q;
    Eigen::VectorXd best = base;
    double best_cost = std::numeric_limits<double>::infinity();
    double best_dist = std::numeric_limits<double>::infinity();
    const double tie = 1e-10 * static_cast<double>(model_idx.size());  // m² summed
    for (int st = 0; st < starts; ++st) {
      Eigen::VectorXd qs = base;
      int code = st;
      for (int k = 0; k < nr; ++k) {
        const int c = s_.free[params[rot[k]]];
        qs[c] += 2.0 * kPi / kStartsPerRotation * (code % kStartsPerRotation);
        code /= kStartsPerRotation;
      }
      for (int k = 0; k < np; ++k) {
        const int c = s_.free[params[k]];
        qs[c] = std::clamp(qs[c], s_.lower[params[k]], s_.upper[params[k]]);
      }
      const double cost = JointLm(params, model_idx, target, &qs);
      if (!std::isfinite(cost)) continue;
      // Rotations: the 2π multiple nearest the default, when the bounds allow it.
      for (int k : rot) {
        const int p = params[k];
        const int c = s_.free[p];
        const double d = s_.q_fixed[c];
        const double shifted = qs[c] + 2.0 * kPi * std::round((d - qs[c]) / (2.0 * kPi));
        if (shifted >= s_.lower[p] && shifted <= s_.upper[p]) qs[c] = shifted;
      }
      // Equivalent solutions (e.g. the two Euler-angle branches of a 3-rotation joint fit
      // equally well): prefer the one nearest the default rotation angles.
      double dist = 0.0;
      for (int k : rot) {
        const int c = s_.free[params[k]];
        dist += (qs[c] - s_.q_fixed[c]) * (qs[c] - s_.q_fixed[c]);
      }
      if (cost < best_cost - tie || (cost <= best_cost + tie && dist < best_dist)) {
        best_cost = std::min(cost, best_cost);
        best_dist = dist;
        best = qs;
      }
    }
    *q = best;
  }

  double JointLm(const std::vector<int>& params, const std::vector<int>& model_idx,
                 const Eigen::Matrix3Xd& target, Eigen::VectorXd* q) {
    const int np = static_cast<int>(params.size());
    const Eigen::Index nr = 3 * static_cast<Eigen::Index>(model_idx.size());
    auto residual = [&](const Eigen::VectorXd& qq, Eigen::VectorXd* res, Eigen::MatrixXd* jac) {
      kin_.Evaluate(qq, model_idx, &jpos_, jac != nullptr ? &jjac_ : nullptr);
      *res = Eigen::Map<const Eigen::VectorXd>((jpos_ - target).eval().data(), nr);
      if (jac != nullptr) {
        jac->resize(nr, np);
        for (int k = 0; k < np; ++k) jac->col(k) = jjac_.col(s_.free[params[k]]);
      }
    };
    Eigen::VectorXd res, trial_res;
    Eigen::MatrixXd jac;
    residual(*q, &res, &jac);
    double cost = res.squaredNorm();
    if (!std::isfinite(cost)) return std::numeric_limits<double>::infinity();
    double lambda = 1e-3;
    for (int it = 0; it < 50; ++it) {
      const Eigen::MatrixXd h = jac.transpose() * jac;
      const Eigen::VectorXd g = jac.transpose() * res;
      if (g.norm() < 1e-14) break;
      bool accepted = false;
      for (int tries = 0; tries < 20 && !accepted; ++tries) {
        Eigen::MatrixXd a = h;
        a.diagonal() += lambda * (h.diagonal().array() + 1e-12).matrix();
        const Eigen::VectorXd step = a.ldlt().solve(-g);
        Eigen::VectorXd trial = *q;
        for (int k = 0; k < np; ++k) {
          const int c = s_.free[params[k]];
          trial[c] = std::clamp(trial[c] + step[k], s_.lower[params[k]], s_.upper[params[k]]);
        }
        residual(trial, &trial_res, nullptr);
        const double tc = trial_res.squaredNorm();
        if (std::isfinite(tc) && tc < cost) {
          const double dq = step.norm();
          *q = trial;
          cost = tc;
          lambda = std::max(lambda / 3.0, 1e-9);
          accepted = true;
          if (dq < 1e-9) return cost;
          residual(*q, &res, &jac);
        } else {
          lambda *= 4.0;
        }
      }
      if (!accepted) break;
    }
    return cost;
  }

  const Setup& s_;
  const IkOptions& opt_;
  Kinematics kin_;
  Eigen::VectorXd x_;
  FrameState state_;
  std::vector<double> robust_;
  std::vector<unsigned char> valid_;
  std::unique_ptr<ceres::Problem> problem_;
  std::unique_ptr<FrameCost> cost_;
  ceres::Solver::Options so_;
  Eigen::Matrix3Xd pos_, jpos_;
  Eigen::MatrixXd jac_, jjac_;
};

void CheckOptions(const IkOptions& o) {
  if (!(o.accuracy > 0.0) || !std::isfinite(o.accuracy)) {
    throw Error::Usage("inverse kinematics: accuracy must be positive");
  }
  if (o.max_iterations < 1) throw Error::Usage("inverse kinematics: max_iterations must be ≥ 1");
  if (o.chunk_frames < 1) throw Error::Usage("inverse kinematics: chunk_frames must be ≥ 1");
  if (o.threads < 0) throw Error::Usage("inverse kinematics: threads must be ≥ 0");
  if (o.max_gap_frames < 0) throw Error::Usage("inverse kinematics: max_gap_frames must be ≥ 0");
  if (o.robust_loss != IkOptions::RobustLoss::kNone &&
      (!(o.robust_scale_m > 0.0) || !std::isfinite(o.robust_scale_m))) {
    throw Error::Usage("inverse kinematics: robust_scale_m must be positive");
  }
  if (!(o.temporal_weight >= 0.0) || !std::isfinite(o.temporal_weight)) {
    throw Error::Usage("inverse kinematics: temporal_weight must be finite and ≥ 0");
  }
  if (!(o.rank_tolerance > 0.0 && o.rank_tolerance < 1.0)) {
    throw Error::Usage("inverse kinematics: rank_tolerance must be in (0, 1)");
  }
  if (std::isnan(o.time_range_begin_s) || std::isnan(o.time_range_end_s) ||
      o.time_range_begin_s > o.time_range_end_s) {
    throw Error::Usage("inverse kinematics: invalid time range");
  }
}

// Whether the axis moves anything (a coordinate and a non-constant function).
bool MovingAxis(const JointAxis& a) { return a.coordinate >= 0 && !a.function.IsConstant(); }

// Sets s->markers, data_index and weight from the model's and the tasks' marker weights (marker
// task errors thrown); lists markers without data / not in the model in *summary.
void SelectMarkers(const Model& model, const MarkerTrajectories& data, const IkTasks& tasks,
                   IkSummary* summary, Setup* out) {
  Setup& s = *out;
  // Marker weights.
  std::vector<double> w(model.markers.size());
  std::vector<bool> tasked(model.markers.size(), false);
  for (std::size_t i = 0; i < model.markers.size(); ++i) w[i] = model.markers[i].weight;
  for (const IkMarkerTask& t : tasks.marker_tasks) {
    const int m = model.FindMarker(t.name);
    if (m < 0)
      throw Error::Usage("inverse kinematics: marker task '" + t.name + "': no such marker");
    if (!(t.weight >= 0.0) || !std::isfinite(t.weight)) {
      throw Error::Usage("inverse kinematics: marker task '" + t.name + "': invalid weight");
    }
    w[m] = t.apply ? t.weight : 0.0;
    tasked[m] = true;
  }
  for (std::size_t i = 0; i < model.markers.size(); ++i) {
    if (tasks.only_tasked_markers && !tasked[i]) w[i] = 0.0;
    const std::optional<std::size_t> d = data.FindMarker(model.markers[i].name);
    if (!d) {
      summary->model_markers_without_data.push_back(model.markers[i].name);
      continue;
    }
    if (!(w[i] > 0.0)) continue;
    s.markers.push_back(static_cast<int>(i));
    s.data_index.push_back(*d);
    s.weight.push_back(w[i]);
  }
  for (const std::string& name : data.marker_names()) {
    if (model.FindMarker(name) < 0) summary->data_markers_not_in_model.push_back(name);
  }
}

// Per coordinate: whether a used marker's segment chain (s.markers) depends on it.
std::vector<bool> ObservedCoordinates(const Model& model, const Setup& s) {
  const std::size_t nc = model.coordinates.size();
  // Coordinates moving each segment.
  std::vector<std::set<int>> chain(model.segments.size());
  for (std::size_t g = 0; g < model.segments.size(); ++g) {
    const Segment& seg = model.segments[g];
    if (seg.parent >= 0) chain[g] = chain[seg.parent];
    for (const JointAxis& a : seg.joint.axes) {
      if (MovingAxis(a)) chain[g].insert(a.coordinate);
    }
  }
  std::vector<bool> observed(nc, false);
  for (int m : s.markers) {
    const int seg = model.markers[m].segment;
    if (seg >= 0) {
      for (int c : chain[seg]) observed[c] = true;
    }
  }
  return observed;
}

// Per coordinate its weighted coordinate task or null (task errors thrown); marks them observed.
std::vector<const IkCoordinateGoal*> CoordinateGoals(const Model& model,
                                                     const MarkerTrajectories& data,
                                                     const IkTasks& tasks,
                                                     std::vector<bool>* observed_io) {
  const std::size_t nc = model.coordinates.size();
  std::vector<bool>& observed = *observed_io;
  std::vector<const IkCoordinateGoal*> goal_of(nc, nullptr);
  for (const IkCoordinateGoal& g : tasks.coordinate_goals) {
    const int c = model.FindCoordinate(g.name);
    if (c < 0) {
      throw Error::Usage("inverse kinematics: coordinate task '" + g.name +
                         "': no such coordinate");
    }
    if (!(g.weight >= 0.0) || !std::isfinite(g.weight)) {
      throw Error::Usage("inverse kinematics: coordinate task '" + g.name + "': invalid weight");
    }
    if (!g.per_frame.empty() && g.per_frame.size() != data.num_frames()) {
      throw Error::Usage("inverse kinematics: coordinate task '" + g.name +
                         "': per_frame must hold one value per data frame");
    }
    if (g.weight > 0.0) {
      goal_of[c] = &g;
      observed[c] = true;
    }
  }
  return goal_of;
}

// Sets s->q_fixed, free parameters with bounds and goals; lists unobserved ones in *summary.
void FreeParameters(const Model& model, const std::vector<bool>& observed,
                    const std::vector<const IkCoordinateGoal*>& goal_of, IkSummary* summary,
                    Setup* out) {
  Setup& s = *out;
  const std::size_t nc = model.coordinates.size();
  s.q_fixed = model.DefaultCoordinates();
  s.param_of.assign(nc, -1);
  for (std::size_t c = 0; c < nc; ++c) {
    const Coordinate& co = model.coordinates[c];
    if (co.locked) continue;
    if (!observed[c]) {
      summary->unobserved_coordinates.push_back(co.name);
      s.unobserved.push_back(static_cast<int>(c));
      continue;
    }
    s.param_of[c] = static_cast<int>(s.free.size());
    s.free.push_back(static_cast<int>(c));
    s.lower.push_back(co.clamped ? co.range_min : -std::numeric_limits<double>::infinity());
    s.upper.push_back(co.clamped ? co.range_max : std::numeric_limits<double>::infinity());
  }
  for (std::size_t c = 0; c < nc; ++c) {
    if (goal_of[c] == nullptr || s.param_of[c] < 0) continue;
    const IkCoordinateGoal& g = *goal_of[c];
    s.goals.push_back(
        {s.param_of[c], g.weight, g.value, g.per_frame.empty() ? nullptr : &g.per_frame});
  }
}

// Sets s->seg_markers and s->joint_params per segment.
void SegmentTables(const Model& model, Setup* out) {
  Setup& s = *out;
  s.seg_markers.resize(model.segments.size());
  for (std::size_t i = 0; i < s.markers.size(); ++i) {
    const int seg = model.markers[s.markers[i]].segment;
    if (seg >= 0) s.seg_markers[seg].push_back(static_cast<int>(i));
  }
  s.joint_params.resize(model.segments.size());
  for (std::size_t g = 0; g < model.segments.size(); ++g) {
    for (const JointAxis& a : model.segments[g].joint.axes) {
      if (!MovingAxis(a) || s.param_of[a.coordinate] < 0) continue;
      std::vector<int>& p = s.joint_params[g];
      if (std::find(p.begin(), p.end(), s.param_of[a.coordinate]) == p.end()) {
        p.push_back(s.param_of[a.coordinate]);
      }
    }
  }
}

// Sets s->frames: the data frames inside options' time range.
void FramesInRange(const MarkerTrajectories& data, const IkOptions& options, Setup* out) {
  Setup& s = *out;
  for (std::size_t f = 0; f < data.num_frames(); ++f) {
    const double t = data.time_base().time_s(f);
    if (t >= options.time_range_begin_s - 1e-6 && t <= options.time_range_end_s + 1e-6) {
      s.frames.push_back(f);
    }
  }
}

// Solver setup from model, data, tasks and options; ignored elements listed in *summary.
Setup BuildSetup(const Model& model, const MarkerTrajectories& data, const IkTasks& tasks,
                 const IkOptions& options, IkSummary* summary) {
  Setup s;
  s.model = &model;
  s.data = &data;
  s.options = &options;
  SelectMarkers(model, data, tasks, summary, &s);
  std::vector<bool> observed = ObservedCoordinates(model, s);
  const std::vector<const IkCoordinateGoal*> goal_of =
      CoordinateGoals(model, data, tasks, &observed);
  FreeParameters(model, observed, goal_of, summary, &s);
  SegmentTables(model, &s);
  FramesInRange(data, options, &s);
  return s;
}

void UnwrapAngles(const Model& model, std::vector<IkFrameResult>* frames) {
  const std::size_t nc = model.coordinates.size();
  for (std::size_t c = 0; c < nc; ++c) {
    const Coordinate& co = model.coordinates[c];
    if (co.type != Coordinate::Type::kRotational || co.locked) continue;
    double prev = kNaN;
    for (IkFrameResult& r : *frames) {
      if (!r.valid) continue;
      double& v = r.coordinates[static_cast<Eigen::Index>(c)];
      if (std::isfinite(prev) && std::abs(v - prev) > kPi) {
        const double shifted = v + 2.0 * kPi * std::round((prev - v) / (2.0 * kPi));
        if (!co.clamped || (shifted >= co.range_min && shifted <= co.range_max)) v = shifted;
      }
      prev = v;
    }
  }
}

}  // namespace

const char* IkFrameStatusName(IkFrameStatus status) {
  switch (status) {
    case IkFrameStatus::kSolved:
      return "solved";
    case IkFrameStatus::kMaxIterations:
      return "max_iterations";
    case IkFrameStatus::kTooFewMarkers:
      return "too_few_markers";
    case IkFrameStatus::kRankDeficient:
      return "rank_deficient";
    case IkFrameStatus::kSolverFailed:
      return "solver_failed";
  }
  return "unknown";
}

IkResult SolveInverseKinematics(const Model& model, const MarkerTrajectories& markers,
                                const IkTasks& tasks, const IkOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  model.Validate(model.name);
  CheckOptions(options);
  IkResult result;
  for (const Coordinate& c : model.coordinates) result.coordinate_names.push_back(c.name);
  const Setup setup = BuildSetup(model, markers, tasks, options, &result.summary);
  for (int m : setup.markers) result.marker_names.push_back(model.markers[m].name);
  const std::size_t n = setup.frames.size();
  result.frames.resize(n);
  const std::size_t chunk = static_cast<std::size_t>(options.chunk_frames);
  const std::size_t chunks = (n + chunk - 1) / chunk;
  const int threads = static_cast<int>(
      std::min<std::size_t>(ResolveThreads(options.threads), std::max<std::size_t>(chunks, 1)));
  // One solver per worker at a time: a chunk takes a free solver (or builds one) and returns
  // it. Every chunk starts with the robust initialisation, so reuse does not change results.
  std::mutex pool_mutex;
  std::vector<std::unique_ptr<ChunkSolver>> free_solvers;
  ParallelFor(static_cast<long>(chunks), threads, 1, [&](long begin, long end) {
    std::unique_ptr<ChunkSolver> solver;
    {
      std::lock_guard<std::mutex> lock(pool_mutex);
      if (!free_solvers.empty()) {
        solver = std::move(free_solvers.back());
        free_solvers.pop_back();
      }
    }
    if (!solver) solver = std::make_unique<ChunkSolver>(setup);
    for (long c = begin; c < end; ++c) {
      const std::size_t first = static_cast<std::size_t>(c) * chunk;
      solver->SolveChunk(first, std::min(n, first + chunk), &result.frames);
    }
    std::lock_guard<std::mutex> lock(pool_mutex);
    free_solvers.push_back(std::move(solver));
  });
  if (options.unwrap_angles) UnwrapAngles(model, &result.frames);
  IkSummary& sum = result.summary;
  sum.frames = n;
  sum.threads = threads;
  sum.chunks = chunks;
  double rms_sum = 0.0;
  std::size_t valid = 0;
  sum.marker_max_m = kNaN;
  for (const IkFrameResult& r : result.frames) {
    if (!r.valid) {
      ++sum.frames_failed;
      continue;
    }
    if (!std::isfinite(r.marker_error_rms)) continue;
    rms_sum += r.marker_error_rms;
    ++valid;
    if (!(r.marker_error_max <= sum.marker_max_m)) sum.marker_max_m = r.marker_error_max;
  }
  sum.marker_rms_mean_m = valid > 0 ? rms_sum / static_cast<double>(valid) : kNaN;
  sum.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return result;
}

IkTasks IkTasksFromSetup(const IkSetup& setup, const Model& model, const kt::Table* coordinate_file,
                         const std::vector<double>& frame_times_s) {
  IkTasks tasks;
  tasks.marker_tasks = setup.marker_tasks;
  for (const IkCoordinateTask& t : setup.coordinate_tasks) {
    if (!t.apply) continue;
    const int c = model.FindCoordinate(t.name);
    if (c < 0) throw Error::Usage("IK setup: coordinate task '" + t.name + "': no such coordinate");
    IkCoordinateGoal g;
    g.name = t.name;
    g.weight = t.weight;
    switch (t.value_type) {
      case IkCoordinateTask::ValueType::kDefaultValue:
        g.value = model.coordinates[c].default_value;
        break;
      case IkCoordinateTask::ValueType::kManualValue:
        g.value = t.value;
        break;
      case IkCoordinateTask::ValueType::kFromFile: {
        if (coordinate_file == nullptr) {
          throw Error::Usage("IK setup: coordinate task '" + t.name +
                             "' takes its value from a file, but no coordinate table was given");
        }
        const std::size_t tc = coordinate_file->column("time");
        const std::size_t vc = coordinate_file->column(t.name);
        const bool deg = coordinate_file->in_degrees.value_or(false) &&
                         model.coordinates[c].type == Coordinate::Type::kRotational;
        const Eigen::MatrixXd& v = coordinate_file->values;
        g.per_frame.assign(frame_times_s.size(), kNaN);
        for (std::size_t f = 0; f < frame_times_s.size(); ++f) {
          // Nearest row in time (rows sorted by time), accepted within half a frame.
          double best = std::numeric_limits<double>::infinity();
          Eigen::Index row = -1;
          for (Eigen::Index i = 0; i < v.rows(); ++i) {
            const double d = std::abs(v(i, static_cast<Eigen::Index>(tc)) - frame_times_s[f]);
            if (d < best) {
              best = d;
              row = i;
            }
          }
          double half = 0.5;
          if (frame_times_s.size() > 1) {
            const std::size_t o = f + 1 < frame_times_s.size() ? f + 1 : f - 1;
            half = 0.5 * std::abs(frame_times_s[o] - frame_times_s[f]);
          }
          if (row >= 0 && best <= half + 1e-9) {
            const double x = v(row, static_cast<Eigen::Index>(vc));
            g.per_frame[f] = deg ? x * kPi / 180.0 : x;
          }
        }
        break;
      }
    }
    tasks.coordinate_goals.push_back(std::move(g));
  }
  return tasks;
}

kt::Table IkCoordinatesTable(const Model& model, const IkResult& result) {
  kt::Table t;
  t.name = "Coordinates";
  t.in_degrees = true;
  t.column_labels.push_back("time");
  for (const Coordinate& c : model.coordinates) t.column_labels.push_back(c.name);
  const Eigen::Index nc = static_cast<Eigen::Index>(model.coordinates.size());
  t.values.resize(static_cast<Eigen::Index>(result.frames.size()), nc + 1);
  for (std::size_t f = 0; f < result.frames.size(); ++f) {
    const IkFrameResult& r = result.frames[f];
    const Eigen::Index row = static_cast<Eigen::Index>(f);
    t.values(row, 0) = r.time_s;
    for (Eigen::Index c = 0; c < nc; ++c) {
      double v = r.coordinates.size() == nc ? r.coordinates[c] : kNaN;
      if (model.coordinates[c].type == Coordinate::Type::kRotational) v *= 180.0 / kPi;
      t.values(row, c + 1) = v;
    }
  }
  return t;
}

kt::Table IkMarkerErrorsTable(const IkResult& result) {
  kt::Table t;
  t.name = "Model Marker Errors from IK";
  t.in_degrees = false;
  t.column_labels = {"time", "total_squared_error", "marker_error_RMS", "marker_error_max"};
  t.values.resize(static_cast<Eigen::Index>(result.frames.size()), 4);
  for (std::size_t f = 0; f < result.frames.size(); ++f) {
    const IkFrameResult& r = result.frames[f];
    t.values.row(static_cast<Eigen::Index>(f)) << r.time_s, r.total_squared_error,
        r.marker_error_rms, r.marker_error_max;
  }
  return t;
}

void WriteIkCoordinates(const std::string& path, const Model& model, const IkResult& result) {
  kt::WriteMot(path, IkCoordinatesTable(model, result));
}

void WriteIkMarkerErrors(const std::string& path, const IkResult& result) {
  kt::WriteMot(path, IkMarkerErrorsTable(result));
}

}  // namespace kt::skeleton
