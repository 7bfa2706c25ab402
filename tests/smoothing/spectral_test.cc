#include "kinetrace/smoothing/spectral.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "freq_pezzack.h"
#include "kinetrace/core/error.h"

namespace kt::smoothing {
namespace {

constexpr double kPi = std::numbers::pi;

// Σ a_j sin(2π f_j t + φ_j) and its n-th derivative, at t = i/fs.
struct Sinusoids {
  std::vector<double> amplitude, frequency, phase;
  double Value(double t, int order) const {
    double s = 0.0;
    for (size_t j = 0; j < amplitude.size(); ++j) {
      const double w = 2.0 * kPi * frequency[j];
      s += amplitude[j] * std::pow(w, order) * std::sin(w * t + phase[j] + order * kPi / 2);
    }
    return s;
  }
  Eigen::VectorXd Sample(int n, double fs, int order = 0) const {
    Eigen::VectorXd y(n);
    for (int i = 0; i < n; ++i) y[i] = Value(i / fs, order);
    return y;
  }
};

double MaxAbs(const Eigen::VectorXd& v) { return v.cwiseAbs().maxCoeff(); }

// The sinusoids at DFT frequencies k·fs/N are reproduced exactly, with exact derivatives, for an
// even length, odd lengths with a large prime factor (201 = 3·67) and prime (211) — both on the
// Bluestein path — and 106 = 2·53 (kissfft's generic radix).
TEST(IdealLowPass, BandLimitedPeriodicSignalExactWithDerivatives) {
  for (int n : {200, 201, 211, 106}) {
    const double fs = 100.0;
    const double df = fs / n;
    const Sinusoids s{{1.0, 0.5, 0.25}, {2 * df, 7 * df, 15 * df}, {0.3, -1.0, 2.0}};
    const Eigen::VectorXd y = s.Sample(n, fs);
    IdealLowPassOptions options;
    options.cutoff_hz = 15.5 * df;
    options.ends = EndHandling::kPeriodic;
    options.derivatives = 3;
    IdealLowPassReport report;
    const SmoothedSignal out = IdealLowPass(y, fs, options, &report);
    EXPECT_EQ(report.transform_length, n);
    EXPECT_LT(MaxAbs(out.value - y), 1e-12) << n;
    ASSERT_EQ(out.derivatives.size(), 3u);
    for (int order = 1; order <= 3; ++order) {
      const Eigen::VectorXd truth = s.Sample(n, fs, order);
      EXPECT_LT(MaxAbs(out.derivatives[order - 1] - truth), 1e-9 * MaxAbs(truth))
          << "n " << n << " order " << order;
    }
    // Bins passed: DC + 15 positive + 15 negative.
    EXPECT_DOUBLE_EQ(report.trace, 31.0);
  }
}

// A sinusoid at the Nyquist frequency (even N): kept for the value and even derivatives, zeroed
// for odd derivatives (whose samples of sin would be 0 anyway: cos(πi) samples → derivative of
// the band-limited interpolant is not representable; zero is the real-valued choice).
TEST(IdealLowPass, NyquistBinHandling) {
  const int n = 64;
  const double fs = 10.0;
  Eigen::VectorXd y(n);
  for (int i = 0; i < n; ++i) y[i] = (i % 2 == 0 ? 1.0 : -1.0);
  IdealLowPassOptions options;
  options.cutoff_hz = fs / 2;
  options.ends = EndHandling::kPeriodic;
  options.derivatives = 2;
  const SmoothedSignal out = IdealLowPass(y, fs, options);
  EXPECT_LT(MaxAbs(out.value - y), 1e-12);
  EXPECT_LT(MaxAbs(out.derivatives[0]), 1e-9);
  const double w = kPi * fs;  // cos(ω t) with ω = π fs: second derivative −ω² cos
  EXPECT_LT(MaxAbs(out.derivatives[1] + w * w * y), 1e-9 * w * w);
}

// Gain: 1 at and below the cutoff, 0 above; a sinusoid below the cutoff survives, one above is
// removed.
TEST(IdealLowPass, GainIsOneBelowAndZeroAboveTheCutoff) {
  const int n = 256;
  const double fs = 64.0;  // bin step 0.25 Hz
  IdealLowPassOptions options;
  options.cutoff_hz = 6.0;
  options.ends = EndHandling::kPeriodic;
  IdealLowPassReport report;
  const Sinusoids low{{1.0}, {5.0}, {0.2}};
  const Sinusoids high{{1.0}, {7.0}, {0.4}};
  const Eigen::VectorXd y = low.Sample(n, fs) + high.Sample(n, fs);
  const SmoothedSignal out = IdealLowPass(y, fs, options, &report);
  EXPECT_LT(MaxAbs(out.value - low.Sample(n, fs)), 1e-12);
  ASSERT_EQ(report.gain.x.size(), static_cast<size_t>(n / 2 + 1));
  for (size_t j = 0; j < report.gain.x.size(); ++j) {
    EXPECT_EQ(report.gain.y[j], report.gain.x[j] <= 6.0 ? 1.0 : 0.0) << report.gain.x[j];
  }
  EXPECT_DOUBLE_EQ(report.frequency_step_hz, 0.25);
}

// Mirror extension reproduces a cosine series on the DCT-I grid; point-symmetric extension a line
// plus a sine series — both exactly, with derivatives.
TEST(IdealLowPass, ExtensionsExactForTheirSymmetricBases) {
  const int n = 101;
  const double fs = 50.0;
  const double t_end = (n - 1) / fs;
  Eigen::VectorXd cosine(n), cosine_d1(n), cosine_d2(n);
  Eigen::VectorXd sine(n), sine_d1(n), sine_d2(n);
  for (int i = 0; i < n; ++i) {
    const double t = i / fs;
    const double w3 = 3 * kPi / t_end;
    const double w8 = 8 * kPi / t_end;
    cosine[i] = 1.5 + std::cos(w3 * t) + 0.3 * std::cos(w8 * t);
    cosine_d1[i] = -w3 * std::sin(w3 * t) - 0.3 * w8 * std::sin(w8 * t);
    cosine_d2[i] = -w3 * w3 * std::cos(w3 * t) - 0.3 * w8 * w8 * std::cos(w8 * t);
    sine[i] = 0.7 - 2.0 * t + std::sin(w3 * t) + 0.3 * std::sin(w8 * t);
    sine_d1[i] = -2.0 + w3 * std::cos(w3 * t) + 0.3 * w8 * std::cos(w8 * t);
    sine_d2[i] = -w3 * w3 * std::sin(w3 * t) - 0.3 * w8 * w8 * std::sin(w8 * t);
  }
  // DCT-I grid frequency of index k: k·fs/(2N − 2).
  IdealLowPassOptions options;
  options.cutoff_hz = 8.5 * fs / (2 * n - 2);
  options.derivatives = 2;
  options.ends = EndHandling::kMirror;
  IdealLowPassReport report;
  SmoothedSignal out = IdealLowPass(cosine, fs, options, &report);
  EXPECT_EQ(report.transform_length, 2 * n - 2);
  EXPECT_DOUBLE_EQ(report.trace, 9.0);  // cosines 0 … 8
  EXPECT_LT(MaxAbs(out.value - cosine), 1e-11);
  EXPECT_LT(MaxAbs(out.derivatives[0] - cosine_d1), 1e-9 * MaxAbs(cosine_d1));
  EXPECT_LT(MaxAbs(out.derivatives[1] - cosine_d2), 1e-9 * MaxAbs(cosine_d2));

  options.ends = EndHandling::kPointSymmetric;
  out = IdealLowPass(sine, fs, options, &report);
  EXPECT_DOUBLE_EQ(report.trace, 10.0);  // line (2) + sines 1 … 8
  EXPECT_LT(MaxAbs(out.value - sine), 1e-11);
  EXPECT_LT(MaxAbs(out.derivatives[0] - sine_d1), 1e-9 * MaxAbs(sine_d1));
  EXPECT_LT(MaxAbs(out.derivatives[1] - sine_d2), 1e-9 * MaxAbs(sine_d2));
}

// A non-periodic smooth signal (quadratic trend + sinusoid off the DFT grid): end handling
// reduces the end errors of the value and the acceleration versus the bare periodic transform.
TEST(IdealLowPass, EndHandlingReducesEndErrorsOfNonPeriodicSignals) {
  const int n = 300;
  const double fs = 100.0;
  Eigen::VectorXd y(n), acc(n);
  for (int i = 0; i < n; ++i) {
    const double t = i / fs;
    const double w = 2 * kPi * 1.3;
    y[i] = 0.2 + 0.5 * t - 0.4 * t * t + 0.1 * std::sin(w * t + 0.5);
    acc[i] = -0.8 - 0.1 * w * w * std::sin(w * t + 0.5);
  }
  auto end_errors = [&](EndHandling ends, Detrend detrend) {
    IdealLowPassOptions options;
    options.cutoff_hz = 8.0;
    options.ends = ends;
    options.detrend = detrend;
    options.derivatives = 2;
    const SmoothedSignal out = IdealLowPass(y, fs, options);
    // Errors over the first and last 10 % of the samples.
    double value = 0.0, acceleration = 0.0;
    const int edge = n / 10;
    for (int i = 0; i < n; ++i) {
      if (i >= edge && i < n - edge) continue;
      value = std::max(value, std::abs(out.value[i] - y[i]));
      acceleration = std::max(acceleration, std::abs(out.derivatives[1][i] - acc[i]));
    }
    return std::pair{value, acceleration};
  };
  const auto periodic = end_errors(EndHandling::kPeriodic, Detrend::kNone);
  const auto periodic_line = end_errors(EndHandling::kPeriodic, Detrend::kEndPoints);
  const auto mirror = end_errors(EndHandling::kMirror, Detrend::kNone);
  const auto mirror_ls = end_errors(EndHandling::kMirror, Detrend::kLeastSquares);
  const auto odd = end_errors(EndHandling::kPointSymmetric, Detrend::kNone);
  std::printf(
      "end errors (value, accel): periodic %.3g %.3g | periodic+endline %.3g %.3g | "
      "mirror %.3g %.3g | mirror+LS %.3g %.3g | point-symmetric %.3g %.3g\n",
      periodic.first, periodic.second, periodic_line.first, periodic_line.second, mirror.first,
      mirror.second, mirror_ls.first, mirror_ls.second, odd.first, odd.second);
  EXPECT_LT(periodic_line.first, 0.5 * periodic.first);
  EXPECT_LT(mirror.first, 0.2 * periodic.first);
  EXPECT_LT(mirror_ls.first, 0.2 * periodic.first);
  EXPECT_LT(odd.first, 0.01 * periodic.first);
  EXPECT_LT(odd.second, 0.01 * periodic.second);
  EXPECT_LT(odd.first, 1e-3);
}

// Brute force: the smoothing matrix A column by column (smoothing unit vectors), its trace and
// ‖(I − A)y‖² (end samples weighted ½ for the mirror extension) versus the GCV selector's
// frequency-domain values, for every end handling and detrend.
TEST(SelectCutoffGcv, TraceAndRssMatchTheMatrixForm) {
  const int n = 37;
  const double fs = 20.0;
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.1);
  Eigen::VectorXd y(n);
  for (int i = 0; i < n; ++i) y[i] = std::sin(0.3 * i) + 0.05 * i + noise(rng);
  const struct {
    EndHandling ends;
    Detrend detrend;
  } cases[] = {{EndHandling::kPeriodic, Detrend::kNone},
               {EndHandling::kPeriodic, Detrend::kEndPoints},
               {EndHandling::kPeriodic, Detrend::kLeastSquares},
               {EndHandling::kMirror, Detrend::kNone},
               {EndHandling::kMirror, Detrend::kLeastSquares},
               {EndHandling::kMirror, Detrend::kEndPoints},
               {EndHandling::kPointSymmetric, Detrend::kNone}};
  for (const auto& c : cases) {
    IdealLowPassGcvOptions gcv_options;
    gcv_options.ends = c.ends;
    gcv_options.detrend = c.detrend;
    const IdealLowPassGcvResult gcv = SelectCutoffGcv(y, fs, gcv_options);
    ASSERT_GE(gcv.gcv_curve.x.size(), 5u);
    for (size_t idx = 0; idx < gcv.gcv_curve.x.size(); idx += 3) {
      IdealLowPassOptions options;
      options.cutoff_hz = gcv.gcv_curve.x[idx];
      options.ends = c.ends;
      options.detrend = c.detrend;
      IdealLowPassReport report;
      const Eigen::VectorXd x = IdealLowPass(y, fs, options, &report).value;
      double trace = 0.0;
      for (int k = 0; k < n; ++k) {
        const Eigen::VectorXd e = Eigen::VectorXd::Unit(n, k);
        trace += IdealLowPass(e, fs, options).value[k];
      }
      EXPECT_NEAR(report.trace, trace, 1e-9) << static_cast<int>(c.ends) << " " << idx;
      double rss = (y - x).squaredNorm();
      if (c.ends == EndHandling::kMirror) {
        rss -= 0.5 * (std::pow(y[0] - x[0], 2) + std::pow(y[n - 1] - x[n - 1], 2));
      }
      const double dof = (n - trace) / n;
      EXPECT_NEAR(gcv.gcv_curve.y[idx], rss / n / (dof * dof), 1e-9 * (1 + gcv.gcv_curve.y[idx]))
          << static_cast<int>(c.ends) << " " << static_cast<int>(c.detrend) << " " << idx;
    }
  }
}

// A band-limited signal in white noise: the GCV cutoff passes the signal band and not much more,
// and smoothing with it reduces the error versus the truth.
TEST(SelectCutoffGcv, FindsTheSignalBandInWhiteNoise) {
  const int n = 1000;
  const double fs = 100.0;
  const double df = fs / n;
  const Sinusoids s{{1.0, 0.6, 0.3}, {10 * df, 23 * df, 41 * df}, {0.0, 1.0, 2.0}};
  const Eigen::VectorXd truth = s.Sample(n, fs);
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0.0, 0.2);
  Eigen::VectorXd y = truth;
  for (int i = 0; i < n; ++i) y[i] += noise(rng);
  IdealLowPassGcvOptions options;
  options.ends = EndHandling::kPeriodic;
  const IdealLowPassGcvResult gcv = SelectCutoffGcv(y, fs, options);
  EXPECT_GE(gcv.cutoff_hz, 41 * df - 1e-9);
  EXPECT_LT(gcv.cutoff_hz, 10.0);
  IdealLowPassOptions lp;
  lp.cutoff_hz = gcv.cutoff_hz;
  lp.ends = EndHandling::kPeriodic;
  const double rms_raw = std::sqrt((y - truth).squaredNorm() / n);
  const double rms_smooth = std::sqrt((IdealLowPass(y, fs, lp).value - truth).squaredNorm() / n);
  EXPECT_LT(rms_smooth, 0.5 * rms_raw);
}

// SNR criterion: white noise of σ = 0.05 on a signal below 3 Hz: the noise level from the top band
// is σ² within 15 %, and the cutoff lies between the signal band and the noise.
TEST(SelectCutoffSnr, NoiseLevelAndCutoff) {
  const int n = 2000;
  const double fs = 200.0;
  const Sinusoids s{{1.0, 0.5}, {1.1, 2.7}, {0.0, 0.5}};
  const Eigen::VectorXd truth = s.Sample(n, fs);
  std::mt19937 rng(3);
  const double sigma = 0.05;
  std::normal_distribution<double> noise(0.0, sigma);
  Eigen::VectorXd y = truth;
  for (int i = 0; i < n; ++i) y[i] += noise(rng);
  const SnrCutoffResult result = SelectCutoffSnr(y, fs);
  EXPECT_NEAR(result.noise_power, sigma * sigma, 0.15 * sigma * sigma);
  EXPECT_GT(result.cutoff_hz, 2.7);
  EXPECT_LT(result.cutoff_hz, 10.0);
  EXPECT_EQ(result.spectrum.x.size(), result.snr.x.size());
  EXPECT_EQ(result.noise.y.front(), result.noise_power);
  // A given noise variance is used as is.
  SnrCutoffOptions options;
  options.noise_variance = 0.01;
  EXPECT_EQ(SelectCutoffSnr(y, fs, options).noise_power, 0.01);
}

// A spectrum with gaps: the mirror extension of a trend is a triangle wave (odd harmonics only),
// plus two separated lines, so single bins dip under the noise well inside the signal band. The
// persistence rule skips those dips; without it (fraction 0) the cutoff lands in the first one and
// the lines would be removed.
TEST(SelectCutoffSnr, PersistenceSkipsTheGapBetweenLines) {
  const int n = 3000;
  const double fs = 100.0;
  Eigen::VectorXd y(n);
  std::mt19937 rng(8);
  std::normal_distribution<double> noise(0.0, 0.05);
  for (int i = 0; i < n; ++i) {
    const double t = i / fs;
    y[i] = 0.3 * t + std::sin(2 * kPi * 0.9 * t) + 0.4 * std::cos(2 * kPi * 2.3 * t + 0.7) +
           noise(rng);
  }
  SnrCutoffOptions options;
  options.ends = EndHandling::kMirror;
  const double with_rule = SelectCutoffSnr(y, fs, options).cutoff_hz;
  options.persistence_fraction = 0.0;
  const double first_dip = SelectCutoffSnr(y, fs, options).cutoff_hz;
  std::printf("SNR cutoff with persistence %.3f Hz, first dip %.3f Hz\n", with_rule, first_dip);
  EXPECT_GT(with_rule, 2.3);
  EXPECT_LT(with_rule, 6.0);
  EXPECT_LT(first_dip, 2.3);
}

TEST(Spectrum, AmplitudeOfSinusoidsAndParseval) {
  const int n = 128;
  const double fs = 32.0;  // step 0.25 Hz
  const Sinusoids s{{2.0, 0.5}, {1.0, 4.0}, {0.3, 0.1}};
  Eigen::VectorXd y = s.Sample(n, fs);
  y.array() += 0.75;
  const Curve amplitude = Spectrum(y, fs, SpectrumScale::kAmplitude);
  EXPECT_NEAR(amplitude.y[0], 0.75, 1e-12);
  EXPECT_NEAR(amplitude.y[4], 2.0, 1e-12);
  EXPECT_NEAR(amplitude.y[16], 0.5, 1e-12);
  EXPECT_NEAR(amplitude.x[16], 4.0, 1e-12);
  const Curve power = Spectrum(y, fs);
  double total = power.y[0] + power.y[n / 2];
  for (int j = 1; j < n / 2; ++j) total += 2 * power.y[j];
  EXPECT_NEAR(total / n, y.squaredNorm() / n, 1e-12);
}

TEST(IdealLowPass, RejectsImpossibleRequests) {
  const Eigen::VectorXd y = Eigen::VectorXd::Ones(10);
  IdealLowPassOptions options;
  EXPECT_THROW(IdealLowPass(Eigen::VectorXd::Ones(3), 10.0, options), kt::Error);
  EXPECT_THROW(IdealLowPass(y, 0.0, options), kt::Error);
  EXPECT_THROW(IdealLowPass(y, std::nan(""), options), kt::Error);
  options.cutoff_hz = -1.0;
  EXPECT_THROW(IdealLowPass(y, 10.0, options), kt::Error);
  options.cutoff_hz = 1.0;
  options.derivatives = 7;
  EXPECT_THROW(IdealLowPass(y, 10.0, options), kt::Error);
  options.derivatives = 0;
  Eigen::VectorXd bad = y;
  bad[3] = std::numeric_limits<double>::infinity();
  EXPECT_THROW(IdealLowPass(bad, 10.0, options), kt::Error);
  IdealLowPassGcvOptions gcv;
  gcv.min_cutoff_hz = 3.0;
  gcv.max_cutoff_hz = 2.0;
  EXPECT_THROW(SelectCutoffGcv(y, 10.0, gcv), kt::Error);
  SnrCutoffOptions snr;
  snr.noise_band_fraction = 0.0;
  EXPECT_THROW(SelectCutoffSnr(y, 10.0, snr), kt::Error);
}

// Pezzack benchmark (noisy angle, Δt = 0.0201 s): acceleration RMSE versus the accelerometer for
// the ideal low-pass with the GCV cutoff and with the SNR cutoff, against raw double
// differentiation of the noisy column.
TEST(PezzackBenchmark, IdealLowPassWithGcvAndSnrCutoffs) {
  const testing::PezzackData data = testing::LoadPezzack();
  const double fs = 1.0 / data.dt;
  const double raw_rmse = testing::Rmse(testing::RawSecondDifference(data), data.accel);
  for (const bool noisy : {true, false}) {
    const Eigen::VectorXd& angle = noisy ? data.noisy : data.raw;
    const IdealLowPassGcvResult gcv = SelectCutoffGcv(angle, fs);
    const SnrCutoffResult snr = SelectCutoffSnr(angle, fs);
    IdealLowPassOptions options;
    options.derivatives = 2;
    options.cutoff_hz = gcv.cutoff_hz;
    const double gcv_rmse =
        testing::Rmse(IdealLowPass(angle, fs, options).derivatives[1], data.accel);
    options.cutoff_hz = snr.cutoff_hz;
    const double snr_rmse =
        testing::Rmse(IdealLowPass(angle, fs, options).derivatives[1], data.accel);
    std::printf(
        "Pezzack %s column, accel RMSE (rad/s^2): ideal LP GCV fc=%.3f Hz %.3f | ideal LP SNR "
        "fc=%.3f Hz (noise %.3g) %.3f | raw 2nd difference of the noisy column %.3f\n",
        noisy ? "noisy" : "raw", gcv.cutoff_hz, gcv_rmse, snr.cutoff_hz, snr.noise_power, snr_rmse,
        raw_rmse);
    for (double rmse : {gcv_rmse, snr_rmse}) {
      EXPECT_TRUE(std::isfinite(rmse));
      EXPECT_LT(rmse, 15.0);
      EXPECT_LT(rmse, raw_rmse);
    }
  }
}

}  // namespace
}  // namespace kt::smoothing
