// Functions of one generalized coordinate that drive a joint axis (OpenSim's TransformAxis
// functions): constant, linear, polynomial, natural cubic spline, SimmSpline and multiplier.
//
// Evaluation is templated on the scalar type so that Ceres' automatic differentiation (ceres::Jet)
// can differentiate through it; the spline interval is chosen from the scalar part of the
// argument, so the derivative is the derivative of the piece that contains the point.
#pragma once

#include <cstddef>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

namespace kt::skeleton {

// The real value of a scalar: the number itself for arithmetic types, the `.a` part of a
// ceres::Jet (or any dual number type with a public member `a`).
template <typename T>
double ScalarPart(const T& x) {
  if constexpr (std::is_arithmetic_v<T>) {
    return static_cast<double>(x);
  } else {
    return ScalarPart(x.a);
  }
}

class CoordinateFunction {
 public:
  enum class Type {
    kConstant,            // f(q) = c
    kLinear,              // f(q) = slope·q + intercept
    kPolynomial,          // f(q) = Σ c_k q^(n−k), coefficients highest order first (OpenSim)
    kNaturalCubicSpline,  // interpolating cubic with zero second derivative at both ends
    kSimmSpline,          // interpolating cubic with Forsythe–Malcolm–Moler end conditions
    kMultiplier,          // f(q) = scale · inner(q)
  };

  // The identity f(q) = q.
  CoordinateFunction() = default;

  static CoordinateFunction Constant(double value);
  static CoordinateFunction Linear(double slope, double intercept);
  // Coefficients from the highest power down to the constant term; must not be empty.
  static CoordinateFunction Polynomial(std::vector<double> coefficients);
  // Interpolating splines through (x[i], y[i]); x strictly increasing, at least 2 knots, all
  // finite, x.size() == y.size(), else kt::Error (kUsage) naming the problem. Outside
  // [x.front(), x.back()] both splines continue linearly with the end slope. With 2 knots the
  // function is the straight line; a SimmSpline with 3 knots is the interpolating parabola
  // (the FMM end condition degenerates to a zero third derivative).
  static CoordinateFunction NaturalCubicSpline(std::vector<double> x, std::vector<double> y);
  static CoordinateFunction SimmSpline(std::vector<double> x, std::vector<double> y);
  static CoordinateFunction Multiplier(double scale, CoordinateFunction inner);

  Type type() const { return type_; }
  // A short lower-case name: "constant", "linear", "polynomial", "natural_cubic_spline",
  // "simm_spline", "multiplier".
  std::string TypeName() const;

  // Parameters (meaningful for the matching type only).
  double constant() const { return a_; }
  double slope() const { return a_; }
  double intercept() const { return b_; }
  double scale() const { return a_; }
  const std::vector<double>& coefficients() const { return poly_; }
  const std::vector<double>& knots_x() const { return x_; }
  const std::vector<double>& knots_y() const { return y_; }
  const CoordinateFunction& inner() const { return *inner_; }

  // True for a constant function (including a multiplier of a constant): the axis then does not
  // depend on its coordinate.
  bool IsConstant() const;

  // f(q).
  template <typename T>
  T operator()(const T& q) const;

  // f(q) and df/dq in one call.
  void Evaluate(double q, double* value, double* derivative) const;

 private:
  template <typename T>
  T EvaluateSpline(const T& q) const;

  Type type_ = Type::kLinear;
  double a_ = 1.0;  // constant / slope / scale
  double b_ = 0.0;  // intercept
  std::vector<double> poly_;
  // Spline knots and the piece coefficients on [x_i, x_{i+1}]:
  // s(q) = y_i + b_i·d + c_i·d² + e_i·d³ with d = q − x_i; beyond the last knot the line
  // y_n + b_n·(q − x_n) (b_n = end slope).
  std::vector<double> x_, y_, sb_, sc_, se_;
  std::shared_ptr<const CoordinateFunction> inner_;
};

// ---- implementation of the templates ----

template <typename T>
T CoordinateFunction::EvaluateSpline(const T& q) const {
  const double v = ScalarPart(q);
  const std::size_t n = x_.size();
  if (v <= x_.front()) return T(y_.front()) + T(sb_.front()) * (q - T(x_.front()));
  if (v >= x_.back()) return T(y_.back()) + T(sb_.back()) * (q - T(x_.back()));
  // Binary search for the piece i with x_i ≤ v < x_{i+1}.
  std::size_t lo = 0, hi = n - 1;
  while (hi - lo > 1) {
    const std::size_t mid = (lo + hi) / 2;
    if (x_[mid] <= v) {
      lo = mid;
    } else {
      hi = mid;
    }
  }
  const T d = q - T(x_[lo]);
  return T(y_[lo]) + d * (T(sb_[lo]) + d * (T(sc_[lo]) + d * T(se_[lo])));
}

template <typename T>
T CoordinateFunction::operator()(const T& q) const {
  switch (type_) {
    case Type::kConstant:
      return T(a_);
    case Type::kLinear:
      return T(a_) * q + T(b_);
    case Type::kPolynomial: {
      T acc(0.0);
      for (double c : poly_) acc = acc * q + T(c);
      return acc;
    }
    case Type::kNaturalCubicSpline:
    case Type::kSimmSpline:
      return EvaluateSpline(q);
    case Type::kMultiplier:
      return T(a_) * (*inner_)(q);
  }
  return T(0.0);
}

}  // namespace kt::skeleton
