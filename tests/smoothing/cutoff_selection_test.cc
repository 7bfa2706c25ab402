#include "kinetrace/smoothing/cutoff_selection.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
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

constexpr double kPi = std::numbers::pi;

// A smooth test signal (content ≤ 3 Hz) plus white Gaussian noise of standard deviation sigma.
struct Synthetic {
  Eigen::VectorXd truth;
  Eigen::VectorXd noisy;
};

Synthetic MakeSynthetic(int n, double fs, double sigma, unsigned seed) {
  Synthetic s;
  s.truth.resize(n);
  s.noisy.resize(n);
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, sigma);
  for (int i = 0; i < n; ++i) {
    const double t = i / fs;
    s.truth[i] = std::sin(2 * kPi * 0.7 * t) + 0.4 * std::sin(2 * kPi * 1.9 * t + 1.0) +
                 0.15 * std::cos(2 * kPi * 3.0 * t);
    s.noisy[i] = s.truth[i] + noise(rng);
  }
  return s;
}

double Rmse(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  return std::sqrt((a - b).squaredNorm() / a.size());
}

// RMSE vs truth of the filtered signal for each cutoff on the grid; returns the best.
double OracleRmse(const Synthetic& s, double fs, ButterworthOptions o, double lo, double hi) {
  double best = std::numeric_limits<double>::infinity();
  for (double fc = lo; fc <= hi + 1e-9; fc += 0.1) {
    o.cutoff_hz = fc;
    best = std::min(best, Rmse(ButterworthFilter(s.noisy, fs, o).value, s.truth));
  }
  return best;
}

double RmseAt(const Synthetic& s, double fs, ButterworthOptions o, double fc) {
  o.cutoff_hz = fc;
  return Rmse(ButterworthFilter(s.noisy, fs, o).value, s.truth);
}

TEST(CutoffSelection, NormalizedAutocorrelationMatchesDirectSum) {
  Eigen::VectorXd x(3);
  x << 1, 2, 3;  // MATLAB xcorr([1 2 3], 'coeff') = [3 8 14 8 3] / 14
  const Eigen::VectorXd r = NormalizedAutocorrelation(x);
  ASSERT_EQ(r.size(), 5);
  const double want[] = {3 / 14.0, 8 / 14.0, 1.0, 8 / 14.0, 3 / 14.0};
  for (int i = 0; i < 5; ++i) EXPECT_NEAR(r[i], want[i], 1e-15) << i;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 2.0);
  for (int n : {1, 2, 17, 64, 100}) {
    Eigen::VectorXd v(n);
    for (int i = 0; i < n; ++i) v[i] = u(rng);
    const Eigen::VectorXd rr = NormalizedAutocorrelation(v);
    const double e = v.squaredNorm();
    for (int k = -(n - 1); k < n; ++k) {
      double s = 0.0;
      for (int i = 0; i + std::abs(k) < n; ++i) s += v[i] * v[i + std::abs(k)];
      EXPECT_NEAR(rr[k + n - 1], s / e, 1e-12) << n << " " << k;
    }
  }
  EXPECT_EQ(NormalizedAutocorrelation(Eigen::VectorXd::Zero(4)).cwiseAbs().sum(), 0.0);
}

TEST(CutoffSelection, GridValues) {
  const std::vector<double> g = CutoffGridValues({0.5, 1.0, 0.1}, 0.0);
  ASSERT_EQ(g.size(), 6u);
  EXPECT_DOUBLE_EQ(g.back(), 1.0);
  EXPECT_EQ(CutoffGridValues({0.5, 0.0, 0.1}, 12.5).size(), 121u);
  EXPECT_THROW(CutoffGridValues({0.0, 1.0, 0.1}, 0.0), Error);
  EXPECT_THROW(CutoffGridValues({0.5, 1.0, 0.0}, 0.0), Error);
  EXPECT_THROW(CutoffGridValues({2.0, 1.0, 0.1}, 0.0), Error);
  EXPECT_THROW(CutoffGridValues({1e-9, 1.0, 1e-9}, 0.0), Error);
}

// The seed's rule: the returned cutoff is the FIRST grid cutoff with |r1| < 0.1 r0, checked
// by recomputing eq. 23 directly at it and at every earlier grid cutoff.
TEST(CutoffSelection, SeedAutocorrelationStopsAtFirstWhiteResidual) {
  const double fs = 100.0;
  const Synthetic s = MakeSynthetic(300, fs, 0.02, 11);
  SeedAutocorrelationOptions o;
  const SeedAutocorrelationResult r = SelectCutoffSeedAutocorrelation(s.noisy, fs, o);
  ASSERT_TRUE(r.threshold_reached);
  auto ratio = [&](double fc) {
    ButterworthOptions f;
    f.cutoff_hz = fc;
    const Eigen::VectorXd e = s.noisy - ButterworthFilter(s.noisy, fs, f).value;
    const double m = e.mean();
    double r0 = 0, r1 = 0;
    for (int i = 0; i < e.size(); ++i) r0 += (e[i] - m) * (e[i] - m);
    for (int i = 0; i + 1 < e.size(); ++i) r1 += (e[i] - m) * (e[i + 1] - m);
    return r1 / r0;
  };
  EXPECT_LT(std::abs(ratio(r.cutoff_hz)), 0.1);
  for (double fc = 0.5; fc < r.cutoff_hz - 1e-9; fc += 0.1) EXPECT_GE(std::abs(ratio(fc)), 0.1);
  ASSERT_FALSE(r.curve.x.empty());
  EXPECT_DOUBLE_EQ(r.curve.x.back(), r.cutoff_hz);
  EXPECT_NEAR(r.curve.y.back(), ratio(r.cutoff_hz), 1e-12);
  std::printf("seed autocorrelation: %.1f Hz\n", r.cutoff_hz);
  // A threshold above any |r1|/r0 stops at the first grid cutoff.
  o.threshold = 1.01;
  EXPECT_DOUBLE_EQ(SelectCutoffSeedAutocorrelation(s.noisy, fs, o).cutoff_hz, 0.5);
  // Oracle comparison.
  const double oracle = OracleRmse(s, fs, ButterworthOptions{}, 0.5, 25.0);
  EXPECT_LT(RmseAt(s, fs, ButterworthOptions{}, r.cutoff_hz), 2.0 * oracle);
  // Unreachable threshold: the whole grid is scanned and the smallest |r1|/r0 is returned.
  o.threshold = 1e-12;
  const SeedAutocorrelationResult none = SelectCutoffSeedAutocorrelation(s.noisy, fs, o);
  EXPECT_FALSE(none.threshold_reached);
  ASSERT_EQ(none.curve.x.size(), 246u);
  size_t arg = 0;
  for (size_t i = 0; i < none.curve.y.size(); ++i) {
    if (std::abs(none.curve.y[i]) < std::abs(none.curve.y[arg])) arg = i;
  }
  EXPECT_DOUBLE_EQ(none.cutoff_hz, none.curve.x[arg]);
  o.threshold = 0.0;
  EXPECT_THROW(SelectCutoffSeedAutocorrelation(s.noisy, fs, o), Error);
}

// Constructed cases for the rule: white noise alone is white at once (0.5 Hz); a 10 Hz sine
// under noise (σ = 0.2) leaves a strongly correlated residual (r1/r0 ≈ 0.75) until the cutoff
// passes 10 Hz.
TEST(CutoffSelection, SeedAutocorrelationConstructedCases) {
  const double fs = 100.0;
  std::mt19937 rng(17);
  std::normal_distribution<double> noise(0.0, 1.0);
  Eigen::VectorXd white(500), sine(500);
  for (int i = 0; i < 500; ++i) {
    white[i] = noise(rng);
    sine[i] = std::sin(2 * kPi * 10.0 * i / fs) + 0.2 * noise(rng);
  }
  const SeedAutocorrelationResult w = SelectCutoffSeedAutocorrelation(white, fs, {});
  EXPECT_TRUE(w.threshold_reached);
  EXPECT_DOUBLE_EQ(w.cutoff_hz, 0.5);
  const SeedAutocorrelationResult r = SelectCutoffSeedAutocorrelation(sine, fs, {});
  EXPECT_TRUE(r.threshold_reached);
  EXPECT_GT(r.cutoff_hz, 10.0);
  // At 0.5 Hz the residual is ≈ sine (power 1/2) + white noise (power σ² = 0.04):
  // r1/r0 ≈ cos(2π·10/100)·0.5 / (0.5 + 0.04).
  EXPECT_NEAR(r.curve.y.front(), std::cos(2 * kPi * 0.1) * 0.5 / 0.54, 0.02);
  std::printf("10 Hz sine: seed rule stops at %.1f Hz\n", r.cutoff_hz);
}

TEST(CutoffSelection, ChallisNearOracle) {
  const double fs = 100.0;
  const Synthetic s = MakeSynthetic(300, fs, 0.02, 5);
  const ChallisResult r = SelectCutoffChallis(s.noisy, fs);
  const ButterworthOptions f = ChallisFilterOptions(2);
  const double oracle = OracleRmse(s, fs, f, 0.5, 25.0);
  const double got = RmseAt(s, fs, f, r.cutoff_hz);
  std::printf("Challis: %.1f Hz, rmse %.5f, oracle %.5f\n", r.cutoff_hz, got, oracle);
  EXPECT_LT(got, 2.0 * oracle);
  ASSERT_EQ(r.curve.x.size(), 246u);  // 0.5 … 25 Hz
  EXPECT_DOUBLE_EQ(r.curve.x.back(), 25.0);
  // The reported minimum is the curve's minimum.
  double mn = 1e300;
  for (double v : r.curve.y) mn = std::min(mn, v);
  EXPECT_DOUBLE_EQ(r.sum_abs_autocorrelation, mn);
  EXPECT_NEAR(r.design_cutoff_hz * DoublePassCorrection(2), r.cutoff_hz, 1e-12);
}

TEST(CutoffSelection, WinterInterceptIsNoiseRms) {
  const double fs = 100.0;
  for (double sigma : {0.01, 0.03}) {
    const Synthetic s = MakeSynthetic(400, fs, sigma, 21);
    ResidualAnalysisOptions o;
    const ResidualAnalysisResult r = SelectCutoffResidualAnalysis(s.noisy, fs, o);
    const double actual_rms = Rmse(s.noisy, s.truth);
    const double oracle = OracleRmse(s, fs, o.filter, 0.5, 40.0);
    const double got = RmseAt(s, fs, o.filter, r.cutoff_hz);
    std::printf(
        "Winter sigma %.3f: intercept %.5f (noise rms %.5f), fc %.2f Hz, rmse %.5f, "
        "oracle %.5f\n",
        sigma, r.intercept, actual_rms, r.cutoff_hz, got, oracle);
    EXPECT_NEAR(r.intercept, sigma, 0.2 * sigma);
    EXPECT_LT(got, 1.6 * oracle);  // Winter's method is known to oversmooth a little
    EXPECT_DOUBLE_EQ(r.tail_min_hz, 15.0);
    EXPECT_DOUBLE_EQ(r.tail_max_hz, 25.0);
  }
}

TEST(CutoffSelection, GcvNearOracleAndTracesAgree) {
  const double fs = 100.0;
  const Synthetic s = MakeSynthetic(300, fs, 0.02, 8);
  ButterworthGcvOptions o;
  const ButterworthGcvResult r = SelectCutoffGcv(s.noisy, fs, o);
  const double oracle = OracleRmse(s, fs, o.filter, 0.5, 45.0);
  const double got = RmseAt(s, fs, o.filter, r.cutoff_hz);
  std::printf("GCV: %.3f Hz, trace %.3f, rmse %.5f, oracle %.5f\n", r.cutoff_hz, r.trace, got,
              oracle);
  EXPECT_LT(got, 1.5 * oracle);
  // The refined minimum is no worse than the grid's.
  for (double g : r.curve.y) EXPECT_LE(r.gcv, g);
  o.trace = TraceMethod::kExact;
  const ButterworthGcvResult re = SelectCutoffGcv(s.noisy, fs, o);
  EXPECT_NEAR(re.cutoff_hz, r.cutoff_hz, 1.0);
}

TEST(CutoffSelection, FrequencyDomainTraceMatchesExactForLongSignals) {
  const double fs = 100.0;
  for (double fc : {2.0, 10.0, 30.0}) {
    ButterworthOptions o;
    o.cutoff_hz = fc;
    const double approx = ButterworthSmootherTrace(2000, fs, o, TraceMethod::kFrequencyDomain);
    const double exact = ButterworthSmootherTrace(2000, fs, o, TraceMethod::kExact);
    std::printf("trace fc %.0f: frequency %.4f exact %.4f\n", fc, approx, exact);
    EXPECT_NEAR(approx, exact, 0.01 * exact + 0.5) << fc;
    // Closed form check: Σ_k G(f_k) ≈ N · (2/fs) ∫_0^{fs/2} G df.
  }
  ButterworthOptions o;
  o.cutoff_hz = 10.0;
  EXPECT_THROW(ButterworthSmootherTrace(30000, fs, o, TraceMethod::kExact), Error);
}

// ---- Pezzack benchmark -------------------------------------------------------------------

struct Pezzack {
  Eigen::VectorXd raw, noisy, accel;
};

Pezzack LoadPezzack() {
  std::ifstream in(kt::testing::SharedData("smoothing/pezzack.txt"));
  EXPECT_TRUE(in.good());
  std::string line;
  std::vector<double> raw, noisy, accel;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    double t, r, n, a;
    if (ls >> t >> r >> n >> a) {
      raw.push_back(r);
      noisy.push_back(n);
      accel.push_back(a);
    }
  }
  Pezzack p;
  p.raw = Eigen::Map<Eigen::VectorXd>(raw.data(), raw.size());
  p.noisy = Eigen::Map<Eigen::VectorXd>(noisy.data(), noisy.size());
  p.accel = Eigen::Map<Eigen::VectorXd>(accel.data(), accel.size());
  return p;
}

double AccelRmse(const Eigen::VectorXd& y, const Eigen::VectorXd& accel, double fs,
                 ButterworthOptions o, double fc) {
  o.cutoff_hz = fc;
  o.derivatives = 2;
  return Rmse(ButterworthFilter(y, fs, o).derivatives[1], accel);
}

TEST(CutoffSelection, Pezzack) {
  const Pezzack p = LoadPezzack();
  ASSERT_EQ(p.noisy.size(), 142);
  const double fs = 1.0 / 0.0201;
  const ButterworthOptions challis_filter = ChallisFilterOptions(2);
  for (int column = 0; column < 2; ++column) {
    const Eigen::VectorXd& y = column == 0 ? p.noisy : p.raw;
    const char* name = column == 0 ? "Noisy" : "Raw";
    const ChallisResult c = SelectCutoffChallis(y, fs);
    const double c_rmse = AccelRmse(y, p.accel, fs, challis_filter, c.cutoff_hz);
    ResidualAnalysisOptions wo;
    wo.filter = challis_filter;
    const ResidualAnalysisResult w = SelectCutoffResidualAnalysis(y, fs, wo);
    const double w_rmse = AccelRmse(y, p.accel, fs, challis_filter, w.cutoff_hz);
    SeedAutocorrelationOptions so;
    so.filter = challis_filter;
    const SeedAutocorrelationResult s = SelectCutoffSeedAutocorrelation(y, fs, so);
    const double s_rmse = AccelRmse(y, p.accel, fs, challis_filter, s.cutoff_hz);
    ButterworthGcvOptions go;
    go.filter = challis_filter;
    const ButterworthGcvResult g = SelectCutoffGcv(y, fs, go);
    const double g_rmse = AccelRmse(y, p.accel, fs, challis_filter, g.cutoff_hz);
    go.trace = TraceMethod::kExact;
    const ButterworthGcvResult ge = SelectCutoffGcv(y, fs, go);
    const double ge_rmse = AccelRmse(y, p.accel, fs, challis_filter, ge.cutoff_hz);
    double best = 1e300, best_fc = 0;
    for (double fc = 0.5; fc <= 12.4; fc += 0.1) {
      const double e = AccelRmse(y, p.accel, fs, challis_filter, fc);
      if (e < best) best = e, best_fc = fc;
    }
    std::printf(
        "Pezzack %s: Challis %.1f Hz -> %.3f rad/s^2; Winter %.2f Hz (a=%.5f) -> %.3f; seed "
        "%.1f Hz -> %.3f; GCV(freq) %.2f Hz -> %.3f; GCV(exact) %.2f Hz -> %.3f; oracle %.1f Hz "
        "-> %.3f\n",
        name, c.cutoff_hz, c_rmse, w.cutoff_hz, w.intercept, w_rmse, s.cutoff_hz, s_rmse,
        g.cutoff_hz, g_rmse, ge.cutoff_hz, ge_rmse, best_fc, best);
    for (double e : {c_rmse, w_rmse, s_rmse, g_rmse, ge_rmse}) EXPECT_LT(e, 1.25 * best) << name;
    if (column == 0) {
      // Published (Vint & Hinrichs 1996 / methods.md): Challis ≈ 4.83 rad/s², Winter ≈ 4.98.
      // Challis's procedure is fully specified and reproduces it. Winter's value depends on the
      // tail the line is fitted to (drawn by eye in the book; Vint & Hinrichs do not give it):
      // with our default tail [0.15, 0.25]·fs we get fc ≈ 4.3 Hz → ≈ 4.69; a tail reaching
      // 0.4·fs (19.9 Hz) gives fc ≈ 3.9 Hz → ≈ 5.0. Hence the looser tolerance.
      EXPECT_NEAR(c.cutoff_hz, 4.1, 1e-9);
      EXPECT_NEAR(c_rmse, 4.83, 0.02);
      EXPECT_NEAR(w_rmse, 4.98, 0.4);
    }
  }
}

}  // namespace
}  // namespace kt::smoothing
