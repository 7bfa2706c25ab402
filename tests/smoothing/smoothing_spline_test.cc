#include "kinetrace/smoothing/smoothing_spline.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <fstream>
#include <numbers>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"
#include "test_support.h"

namespace kt::smoothing {
namespace {

using LMatrix = Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic>;
using LVector = Eigen::Matrix<long double, Eigen::Dynamic, 1>;

long double Factorial(int n) {
  long double f = 1;
  for (int i = 2; i <= n; ++i) f *= i;
  return f;
}

// An independent dense solution in long double: the natural spline of degree 2m−1 in the
// truncated-power basis {1, t, …, t^(m−1)} ∪ {(t − tᵢ)₊^(2m−1)} with the natural constraints
// Σᵢ bᵢ tᵢ^r = 0 (r < m), penalty ∫_{t₁}^{t_N} (s⁽ᵐ⁾)² integrated in closed form, solved as a
// KKT system by full-pivot LU. Also yields the hat matrix A.
struct DenseSpline {
  int m;
  std::vector<long double> t;
  LVector theta;  // m polynomial + N truncated-power coefficients
  LMatrix hat;    // N × N

  DenseSpline(const Eigen::VectorXd& td, const Eigen::VectorXd& y, const Eigen::VectorXd& w,
              double p, int m_in)
      : m(m_in) {
    const int n = static_cast<int>(td.size());
    for (int i = 0; i < n; ++i) t.push_back(td[i]);
    const int nv = m + n;
    LMatrix x(n, nv);
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < nv; ++j) x(i, j) = Basis(j, t[i], 0);
    }
    // Penalty: s⁽ᵐ⁾ = Σ bᵢ c (t − tᵢ)₊^(m−1), c = (2m−1)!/(m−1)!.
    const long double c = Factorial(2 * m - 1) / Factorial(m - 1);
    LMatrix q = LMatrix::Zero(nv, nv);
    const long double tn = t[n - 1];
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < n; ++j) {
        const long double a = std::max(t[i], t[j]);
        const long double di = a - t[i], dj = a - t[j];
        // ∫_a^{tN} ((s + di)(s + dj))^(m−1) ds with s = t − a, expanded binomially.
        long double integral = 0;
        for (int r = 0; r < m; ++r) {
          for (int s = 0; s < m; ++s) {
            const long double coef = Binom(m - 1, r) * Binom(m - 1, s) *
                                     std::pow(di, static_cast<long double>(m - 1 - r)) *
                                     std::pow(dj, static_cast<long double>(m - 1 - s));
            integral += coef * std::pow(tn - a, static_cast<long double>(r + s + 1)) / (r + s + 1);
          }
        }
        q(m + i, m + j) = c * c * integral;
      }
    }
    LMatrix kkt = LMatrix::Zero(nv + m, nv + m);
    LMatrix wx = x;
    for (int i = 0; i < n; ++i) wx.row(i) *= static_cast<long double>(w[i]);
    kkt.topLeftCorner(nv, nv) = x.transpose() * wx + static_cast<long double>(p) * q;
    for (int r = 0; r < m; ++r) {
      for (int i = 0; i < n; ++i) {
        kkt(nv + r, m + i) = std::pow(t[i], static_cast<long double>(r));
        kkt(m + i, nv + r) = kkt(nv + r, m + i);
      }
    }
    LMatrix rhs = LMatrix::Zero(nv + m, n);
    rhs.topRows(nv) = wx.transpose();
    Eigen::FullPivLU<LMatrix> lu(kkt);
    const LMatrix sol = lu.solve(rhs);
    hat = x * sol.topRows(nv);
    LVector yl(n);
    for (int i = 0; i < n; ++i) yl[i] = y[i];
    theta = sol.topRows(nv) * yl;
  }
  static long double Binom(int n, int k) {
    return Factorial(n) / (Factorial(k) * Factorial(n - k));
  }
  long double Basis(int j, long double tt, int d) const {
    if (j < m) {
      if (d > j) return 0;
      return Factorial(j) / Factorial(j - d) * std::pow(tt, static_cast<long double>(j - d));
    }
    const long double z = tt - t[j - m];
    const int deg = 2 * m - 1;
    if (z <= 0 || d > deg) return 0;
    return Factorial(deg) / Factorial(deg - d) * std::pow(z, static_cast<long double>(deg - d));
  }
  double Value(double tt, int d) const {
    long double s = 0;
    for (int j = 0; j < theta.size(); ++j) s += theta[j] * Basis(j, tt, d);
    return static_cast<double>(s);
  }
  double TraceHat() const { return static_cast<double>(hat.trace()); }
};

Eigen::VectorXd Range(int n, double dt, double t0 = 0.0) {
  Eigen::VectorXd t(n);
  for (int i = 0; i < n; ++i) t[i] = t0 + i * dt;
  return t;
}

SplineOptions Opt(int m, SplineMode mode, double value = 0.0) {
  SplineOptions o;
  o.m = m;
  o.mode = mode;
  o.value = value;
  return o;
}

double MaxAbs(const Eigen::MatrixXd& a) { return a.cwiseAbs().maxCoeff(); }

TEST(SmoothingSpline, ReproducesPolynomialsOfDegreeBelowM) {
  for (int m = 1; m <= 5; ++m) {
    const int n = 30;
    Eigen::VectorXd t(n);
    for (int i = 0; i < n; ++i) t[i] = 0.5 + 0.02 * i + 0.004 * std::sin(1.7 * i);  // uneven
    Eigen::VectorXd y(n);
    auto poly = [&](double x, int d) {
      // Σ_{j<m} (j+1)(x−0.7)^j and its derivatives.
      double s = 0.0;
      for (int j = d; j < m; ++j) {
        double f = 1.0;
        for (int r = 0; r < d; ++r) f *= (j - r);
        s += (j + 1) * f * std::pow(x - 0.7, j - d);
      }
      return s;
    };
    for (int i = 0; i < n; ++i) y[i] = poly(t[i], 0);
    for (double pnorm : {1e-4, 1.0, 1e6, 1e30}) {
      const double p = pnorm * std::pow(0.02, 2 * m - 1);
      const SmoothingSpline s =
          SmoothingSpline::Fit(t, y, Eigen::VectorXd(), Opt(m, SplineMode::kGivenP, p));
      for (int i = 0; i < n; ++i) {
        const double tt = t[i] + 0.3 * (i + 1 < n ? t[i + 1] - t[i] : 0.0);
        for (int d = 0; d < m; ++d) {
          const double ref = poly(tt, d);
          EXPECT_NEAR(s.Evaluate(tt, 0, d), ref, 1e-9 * (1.0 + std::abs(ref)) * std::pow(50.0, d))
              << "m=" << m << " p=" << p << " d=" << d;
        }
      }
      EXPECT_LT(s.report().msr, 1e-20 * y.squaredNorm());
    }
    // GCV mode on exact polynomial data: no hang, polynomial returned.
    const SmoothingSpline g =
        SmoothingSpline::Fit(t, y, Eigen::VectorXd(), Opt(m, SplineMode::kGcv));
    EXPECT_NEAR(g.Evaluate(0.8), poly(0.8, 0), 1e-9 * (1 + std::abs(poly(0.8, 0))));
    EXPECT_LE(g.report().evaluations, 60);
  }
}

TEST(SmoothingSpline, HugePGivesLeastSquaresPolynomial) {
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 1.0);
  for (int m = 1; m <= 5; ++m) {
    const int n = 25;
    Eigen::VectorXd t(n), y(n), w(n);
    for (int i = 0; i < n; ++i) {
      t[i] = 0.1 * i + 0.02 * std::cos(i);
      y[i] = std::sin(2.0 * t[i]) + 0.3 * noise(rng);
      w[i] = 0.5 + (i % 3);
    }
    // Direct weighted least-squares polynomial of degree m−1 (centred abscissae).
    Eigen::MatrixXd v(n, m);
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < m; ++j) v(i, j) = std::pow(t[i] - 1.2, j);
    }
    const Eigen::VectorXd sw = w.cwiseSqrt();
    const Eigen::VectorXd c =
        (sw.asDiagonal() * v).colPivHouseholderQr().solve(sw.asDiagonal() * y);
    const Eigen::VectorXd ls = v * c;
    const SmoothingSpline s = SmoothingSpline::Fit(t, y, w, Opt(m, SplineMode::kGivenP, 1e40));
    const Eigen::VectorXd fit = s.EvaluateAt(t, 0).col(0);
    EXPECT_LT((fit - ls).cwiseAbs().maxCoeff(), 1e-9 * ls.cwiseAbs().maxCoeff()) << "m=" << m;
    EXPECT_NEAR(s.report().dof_residual, n - m, 1e-6);
  }
}

TEST(SmoothingSpline, InterpolatesAsPGoesToZero) {
  for (int m = 1; m <= 5; ++m) {
    const int n = 40;
    Eigen::VectorXd t = Range(n, 0.01);
    Eigen::VectorXd y(n);
    for (int i = 0; i < n; ++i) y[i] = std::sin(7.0 * t[i]) + 0.2 * std::cos(31.0 * i);
    const double p = 1e-9 * std::pow(0.01, 2 * m - 1);
    const SmoothingSpline s = SmoothingSpline::Fit(t, y, {}, Opt(m, SplineMode::kGivenP, p));
    EXPECT_LT(MaxAbs(s.EvaluateAt(t, 0).col(0) - y), 1e-6) << "m=" << m;
    EXPECT_LT(s.report().dof_residual, 1e-3);
  }
}

// The spline and its first derivatives up to min(2, 2m − 2) equal the dense reference at the
// knots and at two points inside every interval.
void ExpectMatchesDense(const SmoothingSpline& s, const DenseSpline& ref, const Eigen::VectorXd& t,
                        const Eigen::VectorXd& y, int m, const std::string& what) {
  const double scale = y.cwiseAbs().maxCoeff();
  for (int i = 0; i + 1 < t.size(); ++i) {
    for (double frac : {0.0, 0.37, 0.81}) {
      const double tt = t[i] + frac * (t[i + 1] - t[i]);
      for (int d = 0; d <= std::min(2, 2 * m - 2); ++d) {
        EXPECT_NEAR(s.Evaluate(tt, 0, d), ref.Value(tt, d),
                    1e-8 * scale * std::pow(10.0, d) * (1 + 1e-8 * std::abs(ref.Value(tt, d))))
            << "m=" << m << " " << what << " d=" << d << " t=" << tt;
      }
    }
  }
}

// Dense, independent natural-spline solution with weights and uneven knots.
TEST(SmoothingSpline, MatchesDenseTruncatedPowerSolution) {
  const int n = 12;
  Eigen::VectorXd t(n), y(n), w(n);
  for (int i = 0; i < n; ++i) {
    t[i] = 0.1 * i + 0.035 * std::sin(2.3 * i);
    y[i] = std::cos(3.0 * t[i]) + 0.1 * std::sin(13.0 * i);
    w[i] = 0.3 + 0.25 * (i % 4);
  }
  for (int m = 1; m <= 5; ++m) {
    if (n < 2 * m) continue;
    for (double pn : {0.01, 1.0, 100.0}) {
      const double p = pn * std::pow(0.1, 2 * m - 1);
      const DenseSpline ref(t, y, w, p, m);
      const SmoothingSpline s = SmoothingSpline::Fit(t, y, w, Opt(m, SplineMode::kGivenP, p));
      ExpectMatchesDense(s, ref, t, y, m, "p=" + std::to_string(p));
      // Band-of-inverse trace versus the trace of the dense hat matrix.
      EXPECT_NEAR(s.report().dof_residual, n - ref.TraceHat(), 1e-9 * n) << "m=" << m;
      // Residual statistics against the dense fit (weights normalised to mean 1).
      double rss = 0.0;
      for (int i = 0; i < n; ++i) rss += w[i] / w.mean() * std::pow(y[i] - ref.Value(t[i], 0), 2);
      EXPECT_NEAR(s.report().msr, rss / n, 1e-10 * (1 + rss / n));
    }
  }
}

// Equidistant times take the fast path (knots uᵢ = i, per-interval constants): against the
// same dense reference, with unit weights (Toeplitz QᵀW⁻¹Q) and with uneven weights, and
// continuous with the general path: times jittered by 1e-9 of the step (beyond the
// snapping tolerance, so the general path) change the fit by no more than that order.
TEST(SmoothingSpline, EquidistantFastPathMatchesDenseSolution) {
  const int n = 15;
  Eigen::VectorXd t(n), y(n), w(n), tj(n);
  for (int i = 0; i < n; ++i) {
    t[i] = 2.5 + 0.1 * i;
    tj[i] = t[i] + 1e-10 * std::sin(1.7 * i);
    y[i] = std::cos(3.0 * t[i]) + 0.1 * std::sin(13.0 * i);
    w[i] = 0.3 + 0.25 * (i % 4);
  }
  for (int m = 1; m <= 5; ++m) {
    for (bool weighted : {false, true}) {
      const Eigen::VectorXd wv = weighted ? w : Eigen::VectorXd::Ones(n);
      const double p = std::pow(0.1, 2 * m - 1);
      const DenseSpline ref(t, y, wv, p, m);
      const SmoothingSpline s = SmoothingSpline::Fit(t, y, wv, Opt(m, SplineMode::kGivenP, p));
      const SmoothingSpline sj = SmoothingSpline::Fit(tj, y, wv, Opt(m, SplineMode::kGivenP, p));
      ExpectMatchesDense(s, ref, t, y, m, weighted ? "weighted" : "unit weights");
      const double scale = y.cwiseAbs().maxCoeff();
      for (int i = 0; i + 1 < n; ++i) {
        for (double frac : {0.0, 0.37, 0.81}) {
          const double tt = t[i] + frac * (t[i + 1] - t[i]);
          EXPECT_NEAR(s.Evaluate(tt), sj.Evaluate(tt), 1e-7 * scale) << "m=" << m;
        }
      }
      EXPECT_NEAR(s.report().dof_residual, n - ref.TraceHat(), 1e-9 * n) << "m=" << m;
    }
  }
}

TEST(SmoothingSpline, NaturalExtensionOutsideIsPolynomialOfDegreeMMinus1) {
  const int n = 20;
  Eigen::VectorXd t = Range(n, 0.05);
  Eigen::VectorXd y(n);
  for (int i = 0; i < n; ++i) y[i] = std::exp(t[i]) + 0.05 * std::sin(11.0 * i);
  for (int m = 1; m <= 4; ++m) {
    const double p = std::pow(0.05, 2 * m - 1);
    const SmoothingSpline s = SmoothingSpline::Fit(t, y, {}, Opt(m, SplineMode::kGivenP, p));
    const DenseSpline ref(t, y, Eigen::VectorXd::Ones(n), p, m);
    // The truncated-power natural spline is exactly the natural extension outside [t1, tN].
    for (double tt : {-0.3, -0.01, 0.96, 1.2}) {
      for (int d = 0; d < m; ++d) {
        EXPECT_NEAR(s.Evaluate(tt, 0, d), ref.Value(tt, d), 1e-7 * std::pow(10.0, d))
            << "m=" << m << " t=" << tt << " d=" << d;
      }
      EXPECT_EQ(s.Evaluate(tt, 0, m), 0.0);
    }
  }
}

// scipy 1.10.1, unit weights, lam = p:
//   import numpy as np; from scipy.interpolate import make_smoothing_spline
//   i = np.arange(20.0); x = i*0.1 + 0.03*np.sin(i); y = np.sin(3*x) + 0.1*np.cos(17*x)
//   s = make_smoothing_spline(x, y, lam=lam); print(s(x)); print(s(x, 1)[:3])
TEST(SmoothingSpline, CubicMatchesScipyMakeSmoothingSpline) {
  const int n = 20;
  Eigen::VectorXd x(n), y(n);
  for (int i = 0; i < n; ++i) {
    x[i] = i * 0.1 + 0.03 * std::sin(static_cast<double>(i));
    y[i] = std::sin(3 * x[i]) + 0.1 * std::cos(17 * x[i]);
  }
  struct Case {
    double lam;
    std::vector<double> value, d1;
  };
  const std::vector<Case> cases = {
      {1e-3,
       {0.08167820896513572, 0.3672621054043277,  0.6154530552143802,  0.7913068426272797,
        0.9146757088518735,  0.986183242749571,   0.9658926120218709,  0.8302945268683273,
        0.5916632707543333,  0.3675207750962267,  0.17172227214221256, -0.06475058034417,
        -0.3890828079169505, -0.7108296005873211, -0.8904907664123092, -0.9694504512792751,
        -0.9942090003460551, -0.9589005685517111, -0.8008273273880081, -0.5267805385180684},
       {2.2323182732919715, 2.3760169230460764, 2.428141350573736}},
      {0.05,
       {0.44287842217803036,  0.5626631790610849,  0.6500260982611085,  0.7022232064332234,
        0.7349387118211272,   0.7463102681947354,  0.7039660395875889,  0.5869704659528706,
        0.43214127678412073,  0.28984429543432166, 0.1551832872393423,  -0.015443334470235232,
        -0.23996344948862752, -0.470964917356713,  -0.6428233951004131, -0.7447733394904904,
        -0.807429607026923,   -0.8589787088632768, -0.905150739961629,  -0.9432867798378162},
       {0.974338226169964, 0.9205540014693918, 0.7713307582740097}},
  };
  for (const Case& c : cases) {
    const SmoothingSpline s = SmoothingSpline::Fit(x, y, {}, Opt(2, SplineMode::kGivenP, c.lam));
    for (int i = 0; i < n; ++i) EXPECT_NEAR(s.Evaluate(x[i]), c.value[i], 1e-9) << i;
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(s.Evaluate(x[i], 0, 1), c.d1[i], 1e-8) << i;
  }
}

TEST(SmoothingSpline, SinusoidGainMatchesButterworthEquivalent) {
  const double fs = 100.0, fc = 2.0;
  const int n = 4000;
  const Eigen::VectorXd t = Range(n, 1.0 / fs);
  for (int m : {2, 3}) {
    for (double ratio : {0.5, 1.0, 2.0}) {
      const double f = ratio * fc;
      Eigen::VectorXd y(n);
      for (int i = 0; i < n; ++i) y[i] = std::sin(2 * std::numbers::pi * f * t[i] + 0.3);
      const SmoothingSpline s =
          SmoothingSpline::Fit(t, y, {}, Opt(m, SplineMode::kGivenCutoff, fc));
      EXPECT_NEAR(s.report().cutoff_hz, fc, 1e-9 * fc);
      // Least-squares amplitude of the output in the middle half (away from the ends).
      const Eigen::VectorXd out = s.EvaluateAt(t, 0).col(0);
      Eigen::MatrixXd basis(n / 2, 2);
      Eigen::VectorXd seg(n / 2);
      for (int i = 0; i < n / 2; ++i) {
        const double tt = t[n / 4 + i];
        basis(i, 0) = std::sin(2 * std::numbers::pi * f * tt + 0.3);
        basis(i, 1) = std::cos(2 * std::numbers::pi * f * tt + 0.3);
        seg[i] = out[n / 4 + i];
      }
      const Eigen::Vector2d ab = basis.colPivHouseholderQr().solve(seg);
      const double gain = ab.norm();
      const double expected = 1.0 / (1.0 + std::pow(ratio, 2 * m));
      EXPECT_NEAR(gain, expected, 0.01 * expected) << "m=" << m << " f/fc=" << ratio;
    }
  }
}

Eigen::VectorXd NoisySine(const Eigen::VectorXd& t, double sigma, unsigned seed,
                          double amplitude = 1.0) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, sigma);
  Eigen::VectorXd y(t.size());
  for (int i = 0; i < t.size(); ++i) {
    y[i] = amplitude * (std::sin(2 * std::numbers::pi * 1.3 * t[i]) +
                        0.5 * std::cos(2 * std::numbers::pi * 0.4 * t[i])) +
           noise(rng);
  }
  return y;
}

TEST(SmoothingSpline, TimeUnitAndDataScaleInvariance) {
  const int n = 500;
  const Eigen::VectorXd ts = Range(n, 0.01, 3.0);
  const Eigen::VectorXd tms = ts * 1000.0;
  const Eigen::VectorXd y = NoisySine(ts, 0.05, 3);
  for (int m : {1, 2, 3, 4, 5}) {
    const SplineOptions o = Opt(m, SplineMode::kGcv);
    const SplineOptions oms = o;
    const SmoothingSpline a = SmoothingSpline::Fit(ts, y, {}, o);
    const SmoothingSpline b = SmoothingSpline::Fit(tms, y, {}, oms);
    const SmoothingSpline c = SmoothingSpline::Fit(ts, y * 1000.0, {}, o);
    const Eigen::VectorXd fa = a.EvaluateAt(ts, 0).col(0);
    const double tol = 1e-8;
    EXPECT_LT(MaxAbs(fa - b.EvaluateAt(tms, 0).col(0)), tol * MaxAbs(fa)) << m;
    EXPECT_LT(MaxAbs(fa * 1000.0 - c.EvaluateAt(ts, 0).col(0)), tol * 1000.0 * MaxAbs(fa)) << m;
    // Derivatives scale with the unit; p with T^(2m−1); gcv with the data scale².
    EXPECT_NEAR(a.Evaluate(4.0, 0, 1), 1000.0 * b.Evaluate(4000.0, 0, 1),
                1e-8 * std::abs(a.Evaluate(4.0, 0, 1)));
    EXPECT_NEAR(b.report().p, a.report().p * std::pow(1000.0, 2 * m - 1), 1e-6 * b.report().p);
    EXPECT_NEAR(b.report().cutoff_hz * 1000.0, a.report().cutoff_hz, 1e-6 * a.report().cutoff_hz);
    EXPECT_NEAR(c.report().gcv, a.report().gcv * 1e6, 1e-8 * c.report().gcv);
    EXPECT_NEAR(c.report().p, a.report().p, 1e-6 * a.report().p);
  }
}

// At one given p the fit does not depend on the time unit or data scale beyond rounding, for
// every order (the Reinsch system is formed without squaring a collocation matrix).
TEST(SmoothingSpline, FixedPTimeUnitAndScaleInvarianceToRounding) {
  const int n = 500;
  const Eigen::VectorXd ts = Range(n, 0.01, 3.0);
  const Eigen::VectorXd tms = ts * 1000.0;
  const Eigen::VectorXd y = NoisySine(ts, 0.05, 3);
  for (int m : {1, 2, 3, 4, 5}) {
    // p of a ≈ 2.4 Hz equivalent cutoff at 100 Hz (GCV's choice for m = 5 here).
    const double p = std::pow(2 * std::numbers::pi * 2.4 * 0.01, -2.0 * m) * 0.01;
    const SplineOptions o = Opt(m, SplineMode::kGivenP, std::pow(0.01, 2 * m - 1) * p / 0.01);
    SplineOptions oms = o;
    oms.value *= std::pow(1000.0, 2 * m - 1);
    const SmoothingSpline a = SmoothingSpline::Fit(ts, y, {}, o);
    const SmoothingSpline b = SmoothingSpline::Fit(tms, y, {}, oms);
    const SmoothingSpline c = SmoothingSpline::Fit(ts, y * 1000.0, {}, o);
    const Eigen::VectorXd fa = a.EvaluateAt(ts, 0).col(0);
    EXPECT_LT(MaxAbs(fa - b.EvaluateAt(tms, 0).col(0)), 1e-10 * MaxAbs(fa)) << m;
    EXPECT_LT(MaxAbs(fa * 1000.0 - c.EvaluateAt(ts, 0).col(0)), 1e-10 * 1000.0 * MaxAbs(fa)) << m;
    EXPECT_NEAR(a.report().cutoff_hz, 2.4, 1e-9);
    EXPECT_NEAR(c.report().gcv, a.report().gcv * 1e6, 1e-10 * c.report().gcv);
    EXPECT_NEAR(b.report().dof_residual, a.report().dof_residual, 1e-9 * n) << m;
  }
}

TEST(SmoothingSpline, GcvVarianceEstimateMatchesNoise) {
  const int n = 2000;
  const double sigma = 0.05;
  const Eigen::VectorXd t = Range(n, 0.01);
  for (int m : {2, 3, 5}) {
    const Eigen::VectorXd y = NoisySine(t, sigma, 11 + m);
    const SmoothingSpline s = SmoothingSpline::Fit(t, y, {}, Opt(m, SplineMode::kGcv));
    const SplineReport& r = s.report();
    EXPECT_NEAR(r.variance_gm, sigma * sigma, 0.2 * sigma * sigma) << m;
    EXPECT_LE(r.evaluations, 60);
    EXPECT_GE(r.gcv_curve.x.size(), 5u);
    // The report is self-consistent.
    EXPECT_NEAR(r.gcv, r.msr / std::pow(r.dof_residual / n, 2), 1e-12 * r.gcv);
    EXPECT_NEAR(r.variance_gm, r.msr * n / r.dof_residual, 1e-12 * r.variance_gm);
    EXPECT_NEAR(r.cutoff_hz, std::pow(r.p * 0.01, -1.0 / (2 * m)) / (2 * std::numbers::pi),
                1e-9 * r.cutoff_hz);
    // The chosen p is a minimum of the reported curve, to the rounding level of the GCV values
    // themselves: for m = 5 the optimum lies at p̃ ≈ 1e11, where tr(A) from the rotated factor
    // jitters by ≈ 1e-9 relative between p values 1e-4 apart in log10 p (measured), so curve
    // points closer than the search tolerance differ by up to ≈ 5e-10 in either direction.
    double best = r.gcv_curve.y[0];
    for (double g : r.gcv_curve.y) best = std::min(best, g);
    EXPECT_LE(r.gcv, best * (1 + 1e-9));
  }
}

// A low cutoff relative to the sampling rate (≈ 1 % of fs) is reachable for the highest order:
// 1 Hz sinusoid at 200 Hz, m = 5, GCV. The optimum lies strictly inside the scanned range and
// the fit is much closer to the truth than the noise.
TEST(SmoothingSpline, NonicGcvReachesLowRelativeCutoff) {
  const int n = 2000;
  const double fs = 200.0, sigma = 0.05;
  const Eigen::VectorXd t = Range(n, 1.0 / fs);
  std::mt19937 rng(17);
  std::normal_distribution<double> noise(0.0, sigma);
  Eigen::VectorXd truth(n), y(n);
  for (int i = 0; i < n; ++i) {
    truth[i] = std::sin(2 * std::numbers::pi * 1.0 * t[i] + 0.4);
    y[i] = truth[i] + noise(rng);
  }
  const SmoothingSpline s = SmoothingSpline::Fit(t, y, {}, Opt(5, SplineMode::kGcv));
  const SplineReport& r = s.report();
  EXPECT_GT(r.cutoff_hz, 1.0);
  EXPECT_LT(r.cutoff_hz, 6.0);
  ASSERT_GE(r.gcv_curve.x.size(), 3u);
  EXPECT_GT(r.p, r.gcv_curve.x.front());
  EXPECT_LT(r.p, r.gcv_curve.x.back());
  const double rms = std::sqrt((s.EvaluateAt(t, 0).col(0) - truth).squaredNorm() / n);
  EXPECT_LT(rms, 0.25 * sigma);
  EXPECT_NEAR(r.variance_gm, sigma * sigma, 0.1 * sigma * sigma);
  // First derivative against the closed form in the middle of the record.
  for (int i = n / 4; i < 3 * n / 4; i += 97) {
    const double d1 = 2 * std::numbers::pi * std::cos(2 * std::numbers::pi * t[i] + 0.4);
    EXPECT_NEAR(s.Evaluate(t[i], 0, 1), d1, 0.05 * 2 * std::numbers::pi) << i;
  }
}

// The GCV search (coarse scan, Brent, Newton polish) stops early enough to be cheap but close
// enough that the fit equals the fit at a tightly converged GCV minimum (golden section on
// given-p fits to 1e-7 in log10 p) to 1e-6 relative. For m = 5 the reference itself is limited
// by the GCV's rounding noise (~1e-10 relative at p̃ ~ 1e10, where the flat minimum moves the
// golden-section end point by ~1e-4 in log10 p), hence 5e-6 there.
TEST(SmoothingSpline, GcvFitMatchesTightlyConvergedOptimum) {
  const int n = 1000;
  const Eigen::VectorXd t = Range(n, 0.01);
  for (int m : {2, 3, 5}) {
    const Eigen::VectorXd y = NoisySine(t, 0.05, 40 + m);
    const SmoothingSpline s = SmoothingSpline::Fit(t, y, {}, Opt(m, SplineMode::kGcv));
    auto gcv = [&](double lp) {
      return SmoothingSpline::Fit(t, y, {}, Opt(m, SplineMode::kGivenP, std::pow(10.0, lp)))
          .report()
          .gcv;
    };
    const double g = 0.6180339887498949;
    double a = std::log10(s.report().p) - 0.5 * m, b = std::log10(s.report().p) + 0.5 * m;
    double c = b - g * (b - a), d = a + g * (b - a);
    double fc = gcv(c), fd = gcv(d);
    while (b - a > 1e-7) {
      if (fc < fd) {
        b = d;
        d = c;
        fd = fc;
        c = b - g * (b - a);
        fc = gcv(c);
      } else {
        a = c;
        c = d;
        fc = fd;
        d = a + g * (b - a);
        fd = gcv(d);
      }
    }
    const SmoothingSpline tight =
        SmoothingSpline::Fit(t, y, {}, Opt(m, SplineMode::kGivenP, std::pow(10.0, 0.5 * (a + b))));
    const Eigen::VectorXd f1 = s.EvaluateAt(t, 0).col(0), f2 = tight.EvaluateAt(t, 0).col(0);
    EXPECT_LT(MaxAbs(f1 - f2), (m < 5 ? 1e-6 : 5e-6) * MaxAbs(f2)) << "m=" << m;
    EXPECT_LT(s.report().evaluations, 30) << "m=" << m;
  }
}

TEST(SmoothingSpline, SharedPForSeveralSets) {
  const int n = 300;
  const Eigen::VectorXd t = Range(n, 0.01);
  Eigen::MatrixXd y(n, 3);
  y.col(0) = NoisySine(t, 0.05, 1);
  y.col(1) = NoisySine(t, 0.05, 2, 2.0);
  y.col(2) = NoisySine(t, 0.05, 3, -1.0);
  const SmoothingSpline s = SmoothingSpline::Fit(t, y, {}, Opt(3, SplineMode::kGcv));
  EXPECT_EQ(s.num_sets(), 3);
  // Each set equals a single-set fit with the same p.
  for (int c = 0; c < 3; ++c) {
    const SmoothingSpline one =
        SmoothingSpline::Fit(t, y.col(c), {}, Opt(3, SplineMode::kGivenP, s.report().p));
    EXPECT_LT(MaxAbs(s.EvaluateAt(t, 2).col(c) - one.EvaluateAt(t, 2).col(0)),
              1e-8 * MaxAbs(one.EvaluateAt(t, 2)));
  }
  // GCV summed over sets: (RSS/(nK)) / (dof/n)².
  const SmoothingSpline one0 =
      SmoothingSpline::Fit(t, y.col(0), {}, Opt(3, SplineMode::kGivenP, s.report().p));
  EXPECT_NEAR(s.report().dof_residual, one0.report().dof_residual, 1e-9 * n);
}

TEST(SmoothingSpline, GivenDofReachesRequestedDof) {
  const int n = 200;
  const Eigen::VectorXd t = Range(n, 0.01);
  const Eigen::VectorXd y = NoisySine(t, 0.1, 5);
  for (int m : {1, 3, 5}) {
    for (double dof : {5.0, 50.0, 150.0}) {
      const SmoothingSpline s = SmoothingSpline::Fit(t, y, {}, Opt(m, SplineMode::kGivenDof, dof));
      EXPECT_NEAR(s.report().dof_residual, dof, 1e-6 * dof) << "m=" << m;
      EXPECT_LE(s.report().evaluations, 60);
    }
  }
}

TEST(SmoothingSpline, GivenVarianceIsNearOptimalInTrueError) {
  const int n = 1000;
  const double sigma = 0.1;
  const Eigen::VectorXd t = Range(n, 0.01);
  Eigen::VectorXd truth(n);
  for (int i = 0; i < n; ++i) {
    truth[i] = std::sin(2 * std::numbers::pi * 1.3 * t[i]) +
               0.5 * std::cos(2 * std::numbers::pi * 0.4 * t[i]);
  }
  const Eigen::VectorXd y = NoisySine(t, sigma, 21);
  const int m = 3;
  const SmoothingSpline s =
      SmoothingSpline::Fit(t, y, {}, Opt(m, SplineMode::kGivenVariance, sigma * sigma));
  const double mse = (s.EvaluateAt(t, 0).col(0) - truth).squaredNorm() / n;
  // Best true MSE over a fine grid of p.
  double best = 1e300;
  for (double lp = -12; lp <= 0; lp += 0.1) {  // p_u = p·1e10 up to 1e10
    const SmoothingSpline g =
        SmoothingSpline::Fit(t, y, {}, Opt(m, SplineMode::kGivenP, std::pow(10.0, lp)));
    best = std::min(best, (g.EvaluateAt(t, 0).col(0) - truth).squaredNorm() / n);
  }
  EXPECT_LT(mse, 1.25 * best);
  EXPECT_NEAR(s.report().mse_estimate, mse, 0.5 * mse);
}

struct Pezzack {
  Eigen::VectorXd time, raw, noisy, accel;
};

Pezzack ReadPezzack() {
  std::ifstream in(kt::testing::SharedData("smoothing/pezzack.txt"));
  EXPECT_TRUE(in.good());
  std::string line;
  std::vector<double> v[4];
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    double a, b, c, d;
    if (ls >> a >> b >> c >> d) {
      v[0].push_back(a);
      v[1].push_back(b);
      v[2].push_back(c);
      v[3].push_back(d);
    }
  }
  auto vec = [](const std::vector<double>& x) {
    return Eigen::Map<const Eigen::VectorXd>(x.data(), static_cast<Eigen::Index>(x.size()));
  };
  return {vec(v[0]), vec(v[1]), vec(v[2]), vec(v[3])};
}

TEST(SmoothingSpline, PezzackAccelerationRmse) {
  const Pezzack d = ReadPezzack();
  ASSERT_EQ(d.time.size(), 142);
  double rmse_quintic_noisy = 0.0;
  for (int m = 2; m <= 5; ++m) {
    for (int col = 0; col < 2; ++col) {
      const Eigen::VectorXd& y = col == 0 ? d.raw : d.noisy;
      SplineReport rep;
      const SmoothedSignal s = SmoothSpline(d.time, y, Opt(m, SplineMode::kGcv), 2, &rep);
      const double rmse = std::sqrt((s.derivatives[1] - d.accel).squaredNorm() / y.size());
      std::printf("Pezzack %s m=%d: accel RMSE %.3f rad/s², fc %.2f Hz, dof %.1f\n",
                  col == 0 ? "Raw  " : "Noisy", m, rmse, rep.cutoff_hz, rep.dof_residual);
      if (m == 3 && col == 1) rmse_quintic_noisy = rmse;
    }
  }
  EXPECT_LE(rmse_quintic_noisy, 4.5);
}

TEST(SmoothingSpline, RejectsBadInput) {
  const Eigen::VectorXd t = Range(10, 0.1);
  const Eigen::VectorXd y = Eigen::VectorXd::Ones(10);
  auto expect_usage = [](auto&& f) {
    try {
      f();
      ADD_FAILURE() << "no error";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), Error::Kind::kUsage) << e.what();
    }
  };
  // N < 2m.
  expect_usage([&] { SmoothingSpline::Fit(t.head(9), y.head(9), {}, Opt(5, SplineMode::kGcv)); });
  try {
    SmoothingSpline::Fit(t.head(5), y.head(5), {}, Opt(3, SplineMode::kGcv));
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("at least 2m = 6"), std::string::npos) << e.what();
  }
  EXPECT_NO_THROW(SmoothingSpline::Fit(t, y, {}, Opt(5, SplineMode::kGcv)));
  Eigen::VectorXd bad_t = t;
  bad_t[4] = bad_t[3];
  expect_usage([&] { SmoothingSpline::Fit(bad_t, y, {}, Opt(2, SplineMode::kGcv)); });
  bad_t[4] = bad_t[3] - 0.01;
  expect_usage([&] { SmoothingSpline::Fit(bad_t, y, {}, Opt(2, SplineMode::kGcv)); });
  Eigen::VectorXd bad_y = y;
  bad_y[2] = std::nan("");
  expect_usage([&] { SmoothingSpline::Fit(t, bad_y, {}, Opt(2, SplineMode::kGcv)); });
  bad_t = t;
  bad_t[0] = std::nan("");
  expect_usage([&] { SmoothingSpline::Fit(bad_t, y, {}, Opt(2, SplineMode::kGcv)); });
  expect_usage(
      [&] { SmoothingSpline::Fit(t, Eigen::MatrixXd(10, 0), {}, Opt(2, SplineMode::kGcv)); });
  expect_usage(
      [&] { SmoothingSpline::Fit(t, y, Eigen::VectorXd::Zero(10), Opt(2, SplineMode::kGcv)); });
  expect_usage([&] { SmoothingSpline::Fit(t, y, {}, Opt(0, SplineMode::kGcv)); });
  expect_usage([&] { SmoothingSpline::Fit(t, y, {}, Opt(6, SplineMode::kGcv)); });
  expect_usage([&] { SmoothingSpline::Fit(t, y, {}, Opt(2, SplineMode::kGivenP, -1.0)); });
  expect_usage([&] { SmoothingSpline::Fit(t, y, {}, Opt(2, SplineMode::kGivenDof, 9.0)); });
  expect_usage([&] { SmoothingSpline::Fit(t, y, {}, Opt(2, SplineMode::kGivenCutoff, 0.0)); });
  const SmoothingSpline s = SmoothingSpline::Fit(t, y, {}, Opt(2, SplineMode::kGcv));
  expect_usage([&] { s.Evaluate(0.5, 1, 0); });
  expect_usage([&] { s.Evaluate(0.5, 0, 4); });
  expect_usage([&] { SmoothSpline(t, y, Opt(2, SplineMode::kGcv), 4); });
}

// Nearly coincident sample times (one interval 1e-9 of the others): every order either fits
// with finite values that follow the data or refuses with a usage error; never NaN or a crash.
TEST(SmoothingSpline, NearlyCoincidentTimes) {
  const int n = 60;
  Eigen::VectorXd t = Range(n, 0.01);
  for (int i = 31; i < n; ++i) t[i] = t[i] - 0.01 + 1e-11;
  Eigen::VectorXd y(n);
  for (int i = 0; i < n; ++i) y[i] = std::sin(3.0 * t[i]);
  for (int m = 1; m <= 5; ++m) {
    try {
      const SmoothingSpline s = SmoothingSpline::Fit(t, y, {}, Opt(m, SplineMode::kGcv));
      const Eigen::VectorXd f = s.EvaluateAt(t, 0).col(0);
      EXPECT_TRUE(f.allFinite()) << m;
      EXPECT_LT(MaxAbs(f - y), 0.05) << m;
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), Error::Kind::kUsage) << e.what();
    }
  }
}

TEST(SmoothingSpline, ConstantDataDoesNotHang) {
  const Eigen::VectorXd t = Range(300, 0.01);
  for (int m = 1; m <= 5; ++m) {
    for (SplineMode mode : {SplineMode::kGcv, SplineMode::kGivenVariance}) {
      const SmoothingSpline s =
          SmoothingSpline::Fit(t, Eigen::VectorXd::Constant(300, 2.5), {}, Opt(m, mode, 0.01));
      EXPECT_NEAR(s.Evaluate(1.234), 2.5, 1e-12);
      EXPECT_LE(s.report().evaluations, 60);
      const SmoothingSpline z =
          SmoothingSpline::Fit(t, Eigen::VectorXd::Zero(300), {}, Opt(m, mode, 0.01));
      EXPECT_EQ(z.Evaluate(1.234), 0.0);
    }
  }
}

}  // namespace
}  // namespace kt::smoothing
