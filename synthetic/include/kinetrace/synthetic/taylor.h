// Second-order Taylor (jet) numbers in one variable: value, first and second derivative.
#pragma once

#include <Eigen/Core>
#include <cmath>

namespace kt::synthetic {

// x(t) with x' and x'' carried along: arithmetic follows the product and chain rules exactly.
// The value member is called `a` so that kt::skeleton::ScalarPart works on it.
struct Taylor2 {
  double a = 0.0;   // value
  double d1 = 0.0;  // first derivative
  double d2 = 0.0;  // second derivative

  Taylor2() = default;
  Taylor2(double value) : a(value) {}  // NOLINT: implicit like a scalar
  Taylor2(double value, double first, double second) : a(value), d1(first), d2(second) {}

  Taylor2& operator+=(const Taylor2& o) {
    a += o.a;
    d1 += o.d1;
    d2 += o.d2;
    return *this;
  }
  Taylor2& operator-=(const Taylor2& o) {
    a -= o.a;
    d1 -= o.d1;
    d2 -= o.d2;
    return *this;
  }
  Taylor2& operator*=(const Taylor2& o) { return *this = *this * o; }
  Taylor2& operator/=(const Taylor2& o) { return *this = *this / o; }

  friend Taylor2 operator+(Taylor2 x, const Taylor2& y) { return x += y; }
  friend Taylor2 operator-(Taylor2 x, const Taylor2& y) { return x -= y; }
  friend Taylor2 operator-(const Taylor2& x) { return {-x.a, -x.d1, -x.d2}; }
  friend Taylor2 operator*(const Taylor2& x, const Taylor2& y) {
    return {x.a * y.a, x.d1 * y.a + x.a * y.d1, x.d2 * y.a + 2.0 * x.d1 * y.d1 + x.a * y.d2};
  }
  friend Taylor2 operator/(const Taylor2& x, const Taylor2& y) {
    // q = x/y: q' = (x' − q y')/y, q'' = (x'' − 2 q' y' − q y'')/y.
    const double q = x.a / y.a;
    const double q1 = (x.d1 - q * y.d1) / y.a;
    const double q2 = (x.d2 - 2.0 * q1 * y.d1 - q * y.d2) / y.a;
    return {q, q1, q2};
  }
  friend bool operator<(const Taylor2& x, const Taylor2& y) { return x.a < y.a; }
  friend bool operator>(const Taylor2& x, const Taylor2& y) { return x.a > y.a; }
  friend bool operator==(const Taylor2& x, const Taylor2& y) {
    return x.a == y.a && x.d1 == y.d1 && x.d2 == y.d2;
  }
};

inline Taylor2 sin(const Taylor2& x) {
  const double s = std::sin(x.a), c = std::cos(x.a);
  return {s, c * x.d1, c * x.d2 - s * x.d1 * x.d1};
}
inline Taylor2 cos(const Taylor2& x) {
  const double s = std::sin(x.a), c = std::cos(x.a);
  return {c, -s * x.d1, -s * x.d2 - c * x.d1 * x.d1};
}
inline Taylor2 exp(const Taylor2& x) {
  const double e = std::exp(x.a);
  return {e, e * x.d1, e * (x.d2 + x.d1 * x.d1)};
}
inline Taylor2 sqrt(const Taylor2& x) {
  const double r = std::sqrt(x.a);
  const double r1 = 0.5 * x.d1 / r;
  return {r, r1, (0.5 * x.d2 - r1 * r1) / r};
}

}  // namespace kt::synthetic

namespace Eigen {
template <>
struct NumTraits<kt::synthetic::Taylor2> : NumTraits<double> {
  using Real = kt::synthetic::Taylor2;
  using NonInteger = kt::synthetic::Taylor2;
  using Nested = kt::synthetic::Taylor2;
  using Literal = kt::synthetic::Taylor2;
  enum {
    IsComplex = 0,
    IsInteger = 0,
    IsSigned = 1,
    RequireInitialization = 1,
    ReadCost = 3,
    AddCost = 3,
    MulCost = 9
  };
};
}  // namespace Eigen
