#include "kinetrace/smoothing/parametric.h"

#include "golden_section.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

#include "kinetrace/core/error.h"

namespace kt::smoothing {
namespace {

double Binomial(int n, int k) {
  double b = 1.0;
  for (int i = 1; i <= k; ++i) b = b * (n - k + i) / i;
  return b;
}

bool AllFinite(const Eigen::MatrixXd& m) { return m.allFinite(); }

// Whitening W with N⁻¹ = WᵀW (W = L⁻¹ for N = LLᵀ); applied in place to the columns of x.
class Whitener {
 public:
  Whitener(const NoiseCovariance& noise, Eigen::Index n, const char* who) : noise_(noise) {
    switch (noise.kind) {
      case NoiseCovariance::Kind::kUnknownIsotropic:
        break;
      case NoiseCovariance::Kind::kIsotropic:
        if (!(std::isfinite(noise.variance) && noise.variance > 0.0)) {
          throw Error::Usage(std::string(who) + ": the noise variance must be finite and > 0");
        }
        break;
      case NoiseCovariance::Kind::kDiagonal:
        if (noise.variances.size() != n) {
          throw Error::Usage(std::string(who) + ": the noise variances have the wrong size");
        }
        for (Eigen::Index i = 0; i < n; ++i) {
          if (!(std::isfinite(noise.variances[i]) && noise.variances[i] > 0.0)) {
            throw Error::Usage(std::string(who) + ": noise variance " + std::to_string(i) +
                               " must be finite and > 0");
          }
        }
        break;
      case NoiseCovariance::Kind::kFull: {
        const Eigen::MatrixXd& c = noise.matrix;
        if (c.rows() != n || c.cols() != n) {
          throw Error::Usage(std::string(who) + ": the noise covariance must be N×N");
        }
        if (!AllFinite(c) || (c - c.transpose()).cwiseAbs().maxCoeff() >
                                 1e-12 * std::max(1.0, c.cwiseAbs().maxCoeff())) {
          throw Error::Usage(std::string(who) + ": the noise covariance must be finite, symmetric");
        }
        llt_.compute(c);
        if (llt_.info() != Eigen::Success) {
          throw Error::Usage(std::string(who) + ": the noise covariance is not positive definite");
        }
        break;
      }
    }
  }

  void Apply(Eigen::MatrixXd* x) const {
    switch (noise_.kind) {
      case NoiseCovariance::Kind::kUnknownIsotropic:
        break;
      case NoiseCovariance::Kind::kIsotropic:
        *x /= std::sqrt(noise_.variance);
        break;
      case NoiseCovariance::Kind::kDiagonal:
        *x = noise_.variances.cwiseSqrt().cwiseInverse().asDiagonal() * *x;
        break;
      case NoiseCovariance::Kind::kFull:
        llt_.matrixL().solveInPlace(*x);
        break;
    }
  }
  Eigen::VectorXd Apply(const Eigen::VectorXd& v) const {
    Eigen::MatrixXd x = v;
    Apply(&x);
    return x.col(0);
  }

 private:
  const NoiseCovariance& noise_;
  Eigen::LLT<Eigen::MatrixXd> llt_;
};

void ValidateModel(const Eigen::MatrixXd& design, const Eigen::VectorXd& y,
                   const std::vector<Eigen::MatrixXd>& derivative_designs, const char* who) {
  if (design.rows() != y.size()) {
    throw Error::Usage(std::string(who) + ": the design has " + std::to_string(design.rows()) +
                       " rows for " + std::to_string(y.size()) + " samples");
  }
  if (design.cols() < 1 || design.rows() <= design.cols()) {
    throw Error::Usage(std::string(who) + ": needs more samples than parameters (n > m ≥ 1)");
  }
  if (!AllFinite(design) || !y.allFinite()) {
    throw Error::Usage(std::string(who) + ": the design and the samples must be finite");
  }
  for (const Eigen::MatrixXd& d : derivative_designs) {
    if (d.cols() != design.cols() || !AllFinite(d)) {
      throw Error::Usage(std::string(who) +
                         ": each derivative design needs m columns and finite values");
    }
  }
}

SmoothedSignal Evaluate(const Eigen::MatrixXd& design,
                        const std::vector<Eigen::MatrixXd>& derivative_designs,
                        const Eigen::VectorXd& coefficients) {
  SmoothedSignal s;
  s.value = design * coefficients;
  for (const Eigen::MatrixXd& d : derivative_designs) s.derivatives.push_back(d * coefficients);
  return s;
}

// Rank check on the diagonal of a QR factor.
void CheckRank(const Eigen::MatrixXd& r, const char* who) {
  const double largest = r.diagonal().cwiseAbs().maxCoeff();
  for (Eigen::Index i = 0; i < r.rows(); ++i) {
    if (!(std::abs(r(i, i)) > 1e-13 * largest)) {
      throw Error::Usage(std::string(who) + ": the design matrix is rank deficient");
    }
  }
}

}  // namespace

NoiseCovariance NoiseCovariance::Isotropic(double sigma2) {
  NoiseCovariance n;
  n.kind = Kind::kIsotropic;
  n.variance = sigma2;
  return n;
}

NoiseCovariance NoiseCovariance::Diagonal(Eigen::VectorXd variances) {
  NoiseCovariance n;
  n.kind = Kind::kDiagonal;
  n.variances = std::move(variances);
  return n;
}

NoiseCovariance NoiseCovariance::Full(Eigen::MatrixXd covariance) {
  NoiseCovariance n;
  n.kind = Kind::kFull;
  n.matrix = std::move(covariance);
  return n;
}

LinearFit FitLinearModel(const Eigen::MatrixXd& design, const Eigen::VectorXd& y,
                         const NoiseCovariance& noise,
                         const std::vector<Eigen::MatrixXd>& derivative_designs) {
  const char* who = "FitLinearModel";
  ValidateModel(design, y, derivative_designs, who);
  const Eigen::Index n = design.rows();
  const Eigen::Index m = design.cols();
  const Whitener whitener(noise, n, who);
  Eigen::MatrixXd a = design;
  whitener.Apply(&a);
  const Eigen::VectorXd yw = whitener.Apply(y);
  const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(a);
  const Eigen::MatrixXd r = qr.matrixR().topLeftCorner(m, m).triangularView<Eigen::Upper>();
  CheckRank(r, who);
  LinearFit fit;
  fit.coefficients = qr.solve(yw);
  // (ÃᵀÃ)⁻¹ = P R⁻¹R⁻ᵀ Pᵀ.
  const Eigen::MatrixXd r_inv =
      r.triangularView<Eigen::Upper>().solve(Eigen::MatrixXd::Identity(m, m));
  const Eigen::MatrixXd inner = r_inv * r_inv.transpose();
  const auto& perm = qr.colsPermutation();
  fit.covariance = perm * inner * perm.transpose();
  fit.fitted = design * fit.coefficients;
  fit.residual = y - fit.fitted;
  fit.degrees_of_freedom = static_cast<int>(n - m);
  fit.residual_variance = fit.residual.squaredNorm() / fit.degrees_of_freedom;
  fit.whitened_residual_variance =
      (yw - a * fit.coefficients).squaredNorm() / fit.degrees_of_freedom;
  if (noise.kind == NoiseCovariance::Kind::kUnknownIsotropic) {
    fit.covariance *= fit.residual_variance;
  }
  fit.signal = Evaluate(design, derivative_designs, fit.coefficients);
  return fit;
}

PolynomialFit FitPolynomial(const Eigen::VectorXd& t, const Eigen::VectorXd& y,
                            const PolynomialFitOptions& options) {
  const int degree = options.degree;
  if (degree < 0 || degree > 20) throw Error::Usage("FitPolynomial: degree must be in 0 … 20");
  if (options.derivatives < 0) throw Error::Usage("FitPolynomial: derivatives must be ≥ 0");
  if (t.size() != y.size()) throw Error::Usage("FitPolynomial: t and y differ in length");
  if (t.size() <= degree + 1) {
    throw Error::Usage("FitPolynomial: needs more than degree + 1 samples");
  }
  if (!t.allFinite()) throw Error::Usage("FitPolynomial: t must be finite");
  std::vector<double> sorted(t.data(), t.data() + t.size());
  std::sort(sorted.begin(), sorted.end());
  const auto distinct = std::unique(sorted.begin(), sorted.end()) - sorted.begin();
  if (distinct < degree + 1) {
    throw Error::Usage("FitPolynomial: t has fewer than degree + 1 distinct values");
  }
  PolynomialFit out;
  const double lo = sorted.front();
  const double hi = sorted[distinct - 1];
  out.centre = 0.5 * (lo + hi);
  out.scale = hi > lo ? 0.5 * (hi - lo) : 1.0;
  const Eigen::Index n = t.size();
  const int m = degree + 1;
  const Eigen::VectorXd tau = (t.array() - out.centre) / out.scale;
  Eigen::MatrixXd design(n, m);
  for (Eigen::Index i = 0; i < n; ++i) {
    double p = 1.0;
    for (int j = 0; j < m; ++j) {
      design(i, j) = p;
      p *= tau[i];
    }
  }
  // d^k/dt^k τ^j = j!/(j−k)! τ^(j−k) / scale^k.
  std::vector<Eigen::MatrixXd> derivative_designs;
  for (int k = 1; k <= options.derivatives; ++k) {
    Eigen::MatrixXd d = Eigen::MatrixXd::Zero(n, m);
    const double factor = std::pow(out.scale, -k);
    for (int j = k; j < m; ++j) {
      double falling = 1.0;
      for (int r = 0; r < k; ++r) falling *= j - r;
      d.col(j) = falling * factor * design.col(j - k);
    }
    derivative_designs.push_back(std::move(d));
  }
  out.fit = FitLinearModel(design, y, options.noise, derivative_designs);
  // τ^j = Σ_l C(j, l) t^l (−centre)^(j−l) / scale^j.
  Eigen::MatrixXd to_t = Eigen::MatrixXd::Zero(m, m);
  for (int j = 0; j < m; ++j) {
    for (int l = 0; l <= j; ++l) {
      to_t(l, j) = Binomial(j, l) * std::pow(-out.centre, j - l) / std::pow(out.scale, j);
    }
  }
  out.coefficients = to_t * out.fit.coefficients;
  out.covariance = to_t * out.fit.covariance * to_t.transpose();
  return out;
}

Eigen::MatrixXd DifferenceConstraints(int m, int order) {
  if (order < 0 || m <= order) {
    throw Error::Usage("DifferenceConstraints: need 0 ≤ order < m");
  }
  Eigen::MatrixXd c = Eigen::MatrixXd::Zero(m - order, m);
  for (int r = 0; r < m - order; ++r) {
    for (int i = 0; i <= order; ++i) {
      c(r, r + i) = ((order - i) % 2 == 0 ? 1.0 : -1.0) * Binomial(order, i);
    }
  }
  return c;
}

Eigen::MatrixXd UniformBSplineDesign(const Eigen::VectorXd& t, double t_min, double t_max, int m,
                                     int degree, int derivative) {
  if (degree < 0 || degree > 10) throw Error::Usage("UniformBSplineDesign: degree ∉ [0, 10]");
  if (m <= degree) throw Error::Usage("UniformBSplineDesign: needs m > degree");
  if (derivative < 0) throw Error::Usage("UniformBSplineDesign: derivative must be ≥ 0");
  if (!(std::isfinite(t_min) && std::isfinite(t_max) && t_max > t_min)) {
    throw Error::Usage("UniformBSplineDesign: needs finite t_min < t_max");
  }
  const int p = degree;
  const int spans = m - p;
  const double h = (t_max - t_min) / spans;
  const Eigen::Index n = t.size();
  Eigen::MatrixXd design = Eigen::MatrixXd::Zero(n, m);
  if (derivative > p) return design;
  const int q = p - derivative;
  // Knots u_i = t_min + (i − p) h; x in span s lies in [u_{p+s}, u_{p+s+1}).
  auto knot = [&](int i) { return t_min + (i - p) * h; };
  std::vector<double> b(q + 1);
  std::vector<double> next(q + 1);
  for (Eigen::Index row = 0; row < n; ++row) {
    const double x = t[row];
    if (!(std::isfinite(x) && x >= t_min && x <= t_max)) {
      throw Error::Usage("UniformBSplineDesign: t[" + std::to_string(row) +
                         "] is outside [t_min, t_max] or not finite");
    }
    const int s = std::min(spans - 1, static_cast<int>(std::floor((x - t_min) / h)));
    const int j = p + s;  // the degree-0 basis equal to 1
    // b[r] = B_{j−d+r, d}(x), d = 0 … q (Cox–de Boor).
    std::fill(b.begin(), b.end(), 0.0);
    b[0] = 1.0;
    for (int d = 1; d <= q; ++d) {
      for (int r = 0; r <= d; ++r) {
        const int i = j - d + r;
        const double left = r >= 1 ? b[r - 1] : 0.0;
        const double right = r <= d - 1 ? b[r] : 0.0;
        next[r] = ((x - knot(i)) * left + (knot(i + d + 1) - x) * right) / (d * h);
      }
      std::copy(next.begin(), next.begin() + d + 1, b.begin());
    }
    // d^k B_{i,p} = h^(−k) Σ_r (−1)^r C(k, r) B_{i+r, p−k}.
    const double factor = std::pow(h, -derivative);
    for (int r = 0; r <= q; ++r) {
      const int i = j - q + r;  // index of this degree-q basis
      for (int rr = 0; rr <= derivative; ++rr) {
        const int column = i - rr;
        if (column < 0 || column >= m) continue;
        design(row, column) +=
            factor * (rr % 2 == 0 ? 1.0 : -1.0) * Binomial(derivative, rr) * b[r];
      }
    }
  }
  return design;
}

namespace {

// Throws unless the constraint matrix has m finite columns and the α options are valid.
void ValidateRegularizedOptions(const Eigen::MatrixXd& constraints, Eigen::Index m,
                                const RegularizedFitOptions& options) {
  if (constraints.cols() != m || !AllFinite(constraints)) {
    throw Error::Usage("FitRegularized: the constraint matrix needs m columns and finite values");
  }
  if (options.alpha && !(std::isfinite(*options.alpha) && *options.alpha >= 0.0)) {
    throw Error::Usage("FitRegularized: alpha must be finite and ≥ 0");
  }
  if (!(std::isfinite(options.log10_alpha_min) && std::isfinite(options.log10_alpha_max) &&
        options.log10_alpha_min < options.log10_alpha_max)) {
    throw Error::Usage("FitRegularized: the α search bounds must be finite and ordered");
  }
  if (options.max_evaluations < 5) {
    throw Error::Usage("FitRegularized: max_evaluations must be ≥ 5");
  }
}

// Chooses fit->alpha by GCV over score(α, trace) (grid, golden section); records the curve.
template <class Score>
void SearchAlphaByGcv(const Score& score, double alpha_scale, const RegularizedFitOptions& options,
                      RegularizedFit* fit_out) {
  RegularizedFit& fit = *fit_out;
  fit.gcv_curve.name = "gcv";
  fit.gcv_curve.x_label = "log10_alpha";
  fit.gcv_curve.y_label = "gcv";
  std::vector<std::pair<double, double>> points;  // (log10 α_rel, gcv)
  auto evaluate = [&](double log_rel) {
    const double g = score(alpha_scale * std::pow(10.0, log_rel), nullptr);
    points.emplace_back(log_rel, g);
    return g;
  };
  const int grid = std::min(41, options.max_evaluations / 2);
  const double lo = options.log10_alpha_min;
  const double hi = options.log10_alpha_max;
  const double step = (hi - lo) / (grid - 1);
  int best = 0;
  double best_gcv = std::numeric_limits<double>::infinity();
  for (int i = 0; i < grid; ++i) {
    const double g = evaluate(lo + i * step);
    if (g < best_gcv) {
      best_gcv = g;
      best = i;
    }
  }
  // Golden-section search on [best − 1, best + 1] grid steps.
  double left = lo + std::max(0, best - 1) * step;
  double right = lo + std::min(grid - 1, best + 1) * step;
  internal::GoldenSectionMinimize(evaluate, left, right, 0.0,
                                  options.max_evaluations - static_cast<int>(points.size()));
  std::sort(points.begin(), points.end());
  double best_log = lo + best * step;
  for (const auto& [log_rel, g] : points) {
    if (g < best_gcv) {
      best_gcv = g;
      best_log = log_rel;
    }
    fit.gcv_curve.x.push_back(std::log10(alpha_scale) + log_rel);
    fit.gcv_curve.y.push_back(g);
  }
  fit.alpha = alpha_scale * std::pow(10.0, best_log);
}

}  // namespace

RegularizedFit FitRegularized(const Eigen::MatrixXd& design, const Eigen::VectorXd& y,
                              const Eigen::MatrixXd& constraints,
                              const RegularizedFitOptions& options,
                              const std::vector<Eigen::MatrixXd>& derivative_designs) {
  const char* who = "FitRegularized";
  ValidateModel(design, y, derivative_designs, who);
  const Eigen::Index n = design.rows();
  const Eigen::Index m = design.cols();
  ValidateRegularizedOptions(constraints, m, options);
  const Whitener whitener(options.noise, n, who);
  Eigen::MatrixXd a = design;
  whitener.Apply(&a);
  const Eigen::VectorXd yw = whitener.Apply(y);
  // Ã = Q R (thin); AᵀN⁻¹A + αCᵀC = Rᵀ(I + α R⁻ᵀCᵀCR⁻¹)R = RᵀU(I + αΛ)UᵀR.
  const Eigen::HouseholderQR<Eigen::MatrixXd> qr(a);
  const Eigen::MatrixXd r = qr.matrixQR().topLeftCorner(m, m).triangularView<Eigen::Upper>();
  CheckRank(r, who);
  const Eigen::MatrixXd q = qr.householderQ() * Eigen::MatrixXd::Identity(n, m);
  const Eigen::MatrixXd x =
      r.transpose().triangularView<Eigen::Lower>().solve(constraints.transpose());  // R⁻ᵀCᵀ (m×k)
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(x * x.transpose());
  const Eigen::VectorXd lambda = eig.eigenvalues().cwiseMax(0.0);
  const Eigen::MatrixXd& u = eig.eigenvectors();
  const Eigen::VectorXd z = u.transpose() * (q.transpose() * yw);
  const double outside = std::max(0.0, yw.squaredNorm() - z.squaredNorm());

  auto score = [&](double alpha, double* trace) {
    double rss = outside;
    double tr = 0.0;
    for (Eigen::Index i = 0; i < m; ++i) {
      const double shrink = 1.0 / (1.0 + alpha * lambda[i]);
      tr += shrink;
      const double removed = (1.0 - shrink) * z[i];
      rss += removed * removed;
    }
    if (trace != nullptr) *trace = tr;
    const double dof = static_cast<double>(n) - tr;
    return rss / (dof * dof);
  };

  RegularizedFit fit;
  const double c_norm = constraints.squaredNorm();
  const double alpha_scale = c_norm > 0.0 ? a.squaredNorm() / c_norm : 1.0;
  if (options.alpha) {
    fit.alpha = *options.alpha;
  } else {
    SearchAlphaByGcv(score, alpha_scale, options, &fit);
  }
  fit.gcv = score(fit.alpha, &fit.trace);
  Eigen::VectorXd shrunk(m);
  for (Eigen::Index i = 0; i < m; ++i) shrunk[i] = z[i] / (1.0 + fit.alpha * lambda[i]);
  fit.coefficients = r.triangularView<Eigen::Upper>().solve(u * shrunk);
  fit.fitted = design * fit.coefficients;
  fit.signal = Evaluate(design, derivative_designs, fit.coefficients);
  return fit;
}

}  // namespace kt::smoothing
