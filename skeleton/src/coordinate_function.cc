#include "kinetrace/skeleton/coordinate_function.h"

#include <cmath>
#include <string>
#include <utility>

#include "kinetrace/core/error.h"

namespace kt::skeleton {
namespace {

void CheckKnots(const std::vector<double>& x, const std::vector<double>& y, const char* what) {
  if (x.size() != y.size()) {
    throw Error::Usage(std::string(what) + ": " + std::to_string(x.size()) + " x values but " +
                       std::to_string(y.size()) + " y values");
  }
  if (x.size() < 2) throw Error::Usage(std::string(what) + ": needs at least 2 knots");
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (!std::isfinite(x[i]) || !std::isfinite(y[i])) {
      throw Error::Usage(std::string(what) + ": knot " + std::to_string(i) + " is not finite");
    }
    if (i > 0 && !(x[i] > x[i - 1])) {
      throw Error::Usage(std::string(what) + ": x values must increase strictly (knot " +
                         std::to_string(i) + ")");
    }
  }
}

// Solves the tridiagonal system sub[i]·s[i−1] + diag[i]·s[i] + sup[i]·s[i+1] = rhs[i] (Thomas
// algorithm; the systems here are diagonally dominant or small).
std::vector<double> SolveTridiagonal(std::vector<double> sub, std::vector<double> diag,
                                     std::vector<double> sup, std::vector<double> rhs) {
  const std::size_t n = diag.size();
  for (std::size_t i = 1; i < n; ++i) {
    const double f = sub[i] / diag[i - 1];
    diag[i] -= f * sup[i - 1];
    rhs[i] -= f * rhs[i - 1];
  }
  std::vector<double> s(n);
  s[n - 1] = rhs[n - 1] / diag[n - 1];
  for (std::size_t i = n - 1; i-- > 0;) s[i] = (rhs[i] - sup[i] * s[i + 1]) / diag[i];
  return s;
}

}  // namespace

CoordinateFunction CoordinateFunction::Constant(double value) {
  CoordinateFunction f;
  f.type_ = Type::kConstant;
  f.a_ = value;
  f.b_ = 0.0;
  return f;
}

CoordinateFunction CoordinateFunction::Linear(double slope, double intercept) {
  CoordinateFunction f;
  f.type_ = Type::kLinear;
  f.a_ = slope;
  f.b_ = intercept;
  return f;
}

CoordinateFunction CoordinateFunction::Polynomial(std::vector<double> coefficients) {
  if (coefficients.empty()) throw Error::Usage("PolynomialFunction: no coefficients");
  CoordinateFunction f;
  f.type_ = Type::kPolynomial;
  f.poly_ = std::move(coefficients);
  return f;
}

CoordinateFunction CoordinateFunction::Multiplier(double scale, CoordinateFunction inner) {
  CoordinateFunction f;
  f.type_ = Type::kMultiplier;
  f.a_ = scale;
  f.inner_ = std::make_shared<const CoordinateFunction>(std::move(inner));
  return f;
}

// Cubic pieces s_i(q) = y_i + b_i d + c_i d² + e_i d³ from σ_i = s''(x_i)/6:
// b_i = δ_i − h_i(σ_{i+1} + 2σ_i), c_i = 3σ_i, e_i = (σ_{i+1} − σ_i)/h_i, δ_i = (y_{i+1}−y_i)/h_i.
// The end slope b_n = s'(x_n) continues the spline linearly beyond the last knot.
static void PiecesFromSigma(const std::vector<double>& x, const std::vector<double>& y,
                            const std::vector<double>& sigma, std::vector<double>* b,
                            std::vector<double>* c, std::vector<double>* e) {
  const std::size_t n = x.size();
  b->assign(n, 0.0);
  c->assign(n, 0.0);
  e->assign(n, 0.0);
  for (std::size_t i = 0; i + 1 < n; ++i) {
    const double h = x[i + 1] - x[i];
    const double delta = (y[i + 1] - y[i]) / h;
    (*b)[i] = delta - h * (sigma[i + 1] + 2.0 * sigma[i]);
    (*c)[i] = 3.0 * sigma[i];
    (*e)[i] = (sigma[i + 1] - sigma[i]) / h;
  }
  const double h = x[n - 1] - x[n - 2];
  (*b)[n - 1] = (*b)[n - 2] + h * (2.0 * (*c)[n - 2] + 3.0 * h * (*e)[n - 2]);
}

CoordinateFunction CoordinateFunction::NaturalCubicSpline(std::vector<double> x,
                                                          std::vector<double> y) {
  CheckKnots(x, y, "NaturalCubicSpline");
  const std::size_t n = x.size();
  std::vector<double> sigma(n, 0.0);
  if (n > 2) {
    // Interior equations h_{i−1}σ_{i−1} + 2(h_{i−1}+h_i)σ_i + h_iσ_{i+1} = δ_i − δ_{i−1},
    // σ_0 = σ_{n−1} = 0.
    const std::size_t m = n - 2;
    std::vector<double> sub(m), diag(m), sup(m), rhs(m);
    for (std::size_t k = 0; k < m; ++k) {
      const std::size_t i = k + 1;
      const double h0 = x[i] - x[i - 1], h1 = x[i + 1] - x[i];
      sub[k] = h0;
      diag[k] = 2.0 * (h0 + h1);
      sup[k] = h1;
      rhs[k] = (y[i + 1] - y[i]) / h1 - (y[i] - y[i - 1]) / h0;
    }
    const std::vector<double> s = SolveTridiagonal(sub, diag, sup, rhs);
    for (std::size_t k = 0; k < m; ++k) sigma[k + 1] = s[k];
  }
  CoordinateFunction f;
  f.type_ = Type::kNaturalCubicSpline;
  PiecesFromSigma(x, y, sigma, &f.sb_, &f.sc_, &f.se_);
  f.x_ = std::move(x);
  f.y_ = std::move(y);
  return f;
}

CoordinateFunction CoordinateFunction::SimmSpline(std::vector<double> x, std::vector<double> y) {
  CheckKnots(x, y, "SimmSpline");
  const std::size_t n = x.size();
  std::vector<double> sigma(n, 0.0);
  if (n == 3) {
    // Interpolating parabola: constant second derivative 2·f[x0,x1,x2].
    const double d01 = (y[1] - y[0]) / (x[1] - x[0]);
    const double d12 = (y[2] - y[1]) / (x[2] - x[1]);
    const double s = (d12 - d01) / (x[2] - x[0]) / 3.0;  // σ = s''/6 = f[x0,x1,x2]/3
    sigma.assign(3, s);
  } else if (n >= 4) {
    // Forsythe–Malcolm–Moler end conditions: the third derivative at each end equals that of
    // the cubic through the 4 end points, (σ_1 − σ_0)/h_0 = f[x0..x3] and
    // (σ_{n−1} − σ_{n−2})/h_{n−2} = f[x_{n−4}..x_{n−1}].
    auto dd3 = [&](std::size_t i) {
      const double d0 = (y[i + 1] - y[i]) / (x[i + 1] - x[i]);
      const double d1 = (y[i + 2] - y[i + 1]) / (x[i + 2] - x[i + 1]);
      const double d2 = (y[i + 3] - y[i + 2]) / (x[i + 3] - x[i + 2]);
      const double e0 = (d1 - d0) / (x[i + 2] - x[i]);
      const double e1 = (d2 - d1) / (x[i + 3] - x[i + 1]);
      return (e1 - e0) / (x[i + 3] - x[i]);
    };
    std::vector<double> sub(n, 0.0), diag(n, 0.0), sup(n, 0.0), rhs(n, 0.0);
    const double h0 = x[1] - x[0], hn = x[n - 1] - x[n - 2];
    diag[0] = -h0;
    sup[0] = h0;
    rhs[0] = h0 * h0 * dd3(0);
    for (std::size_t i = 1; i + 1 < n; ++i) {
      const double a = x[i] - x[i - 1], b = x[i + 1] - x[i];
      sub[i] = a;
      diag[i] = 2.0 * (a + b);
      sup[i] = b;
      rhs[i] = (y[i + 1] - y[i]) / b - (y[i] - y[i - 1]) / a;
    }
    sub[n - 1] = hn;
    diag[n - 1] = -hn;
    rhs[n - 1] = -hn * hn * dd3(n - 4);
    sigma = SolveTridiagonal(sub, diag, sup, rhs);
  }
  CoordinateFunction f;
  f.type_ = Type::kSimmSpline;
  PiecesFromSigma(x, y, sigma, &f.sb_, &f.sc_, &f.se_);
  f.x_ = std::move(x);
  f.y_ = std::move(y);
  return f;
}

std::string CoordinateFunction::TypeName() const {
  switch (type_) {
    case Type::kConstant:
      return "constant";
    case Type::kLinear:
      return "linear";
    case Type::kPolynomial:
      return "polynomial";
    case Type::kNaturalCubicSpline:
      return "natural_cubic_spline";
    case Type::kSimmSpline:
      return "simm_spline";
    case Type::kMultiplier:
      return "multiplier";
  }
  return "unknown";
}

bool CoordinateFunction::IsConstant() const {
  switch (type_) {
    case Type::kConstant:
      return true;
    case Type::kLinear:
      return a_ == 0.0;
    case Type::kMultiplier:
      return a_ == 0.0 || inner_->IsConstant();
    case Type::kPolynomial:
      return poly_.size() == 1;
    default:
      return false;
  }
}

void CoordinateFunction::Evaluate(double q, double* value, double* derivative) const {
  switch (type_) {
    case Type::kConstant:
      *value = a_;
      *derivative = 0.0;
      return;
    case Type::kLinear:
      *value = a_ * q + b_;
      *derivative = a_;
      return;
    case Type::kPolynomial: {
      double v = 0.0, d = 0.0;
      for (double c : poly_) {
        d = d * q + v;
        v = v * q + c;
      }
      *value = v;
      *derivative = d;
      return;
    }
    case Type::kNaturalCubicSpline:
    case Type::kSimmSpline: {
      const std::size_t n = x_.size();
      if (q <= x_.front() || q >= x_.back()) {
        const std::size_t i = q <= x_.front() ? 0 : n - 1;
        *value = y_[i] + sb_[i] * (q - x_[i]);
        *derivative = sb_[i];
        return;
      }
      std::size_t lo = 0, hi = n - 1;
      while (hi - lo > 1) {
        const std::size_t mid = (lo + hi) / 2;
        if (x_[mid] <= q) {
          lo = mid;
        } else {
          hi = mid;
        }
      }
      const double d = q - x_[lo];
      *value = y_[lo] + d * (sb_[lo] + d * (sc_[lo] + d * se_[lo]));
      *derivative = sb_[lo] + d * (2.0 * sc_[lo] + 3.0 * d * se_[lo]);
      return;
    }
    case Type::kMultiplier: {
      inner_->Evaluate(q, value, derivative);
      *value *= a_;
      *derivative *= a_;
      return;
    }
  }
}

}  // namespace kt::skeleton
