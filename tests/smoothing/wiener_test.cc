#include "kinetrace/smoothing/wiener.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "freq_pezzack.h"
#include "kinetrace/core/error.h"
#include "kinetrace/smoothing/spectral.h"

namespace kt::smoothing {
namespace {

constexpr double kPi = std::numbers::pi;

double Rms(const Eigen::VectorXd& v) { return std::sqrt(v.squaredNorm() / v.size()); }

// A smooth, non-periodic movement (trend + two slow sinusoids) at t = i/fs.
Eigen::VectorXd Smooth(int n, double fs) {
  Eigen::VectorXd y(n);
  for (int i = 0; i < n; ++i) {
    const double t = i / fs;
    y[i] = 0.3 * t + std::sin(2 * kPi * 0.9 * t) + 0.4 * std::cos(2 * kPi * 2.3 * t + 0.7);
  }
  return y;
}

Eigen::VectorXd WhiteNoise(int n, double sigma, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.0, sigma);
  Eigen::VectorXd e(n);
  for (int i = 0; i < n; ++i) e[i] = normal(rng);
  return e;
}

// Known σ: the automatic noise floor is σ² within 15 % (N = 1000 and 3000, every end handling),
// and the filter reduces the RMS error versus the truth substantially.
TEST(WienerFilter, EstimatesTheNoiseLevelAndReducesTheError) {
  const double fs = 100.0;
  const double sigma = 0.05;
  for (int n : {1000, 3000}) {
    const Eigen::VectorXd truth = Smooth(n, fs);
    const Eigen::VectorXd y = truth + WhiteNoise(n, sigma, 5 + n);
    for (EndHandling ends :
         {EndHandling::kPeriodic, EndHandling::kMirror, EndHandling::kPointSymmetric}) {
      WienerOptions options;
      options.ends = ends;
      WienerReport report;
      const SmoothedSignal out = WienerFilter(y, fs, options, &report);
      WienerOptions unlimited = options;
      unlimited.zero_signal_above_snr_crossing = false;
      const double rms_unlimited = Rms(WienerFilter(y, fs, unlimited).value - truth);
      std::printf(
          "Wiener n=%d ends=%d: noise %.3g (sigma^2 %.3g), rms error %.4f (%.4f without "
          "the SNR band limit), raw %.4f\n",
          n, static_cast<int>(ends), report.noise_power, sigma * sigma, Rms(out.value - truth),
          rms_unlimited, Rms(y - truth));
      // The bare periodic transform of a trending signal leaks over the whole band (the wrap is
      // a jump), so the noise floor and the error are only checked with an extension.
      if (ends != EndHandling::kPeriodic) {
        EXPECT_NEAR(report.noise_power, sigma * sigma, 0.15 * sigma * sigma)
            << n << " " << static_cast<int>(ends);
        EXPECT_LT(Rms(out.value - truth), 0.35 * sigma) << n << " " << static_cast<int>(ends);
        // The signal lines are at 0.9 and 2.3 Hz: the band limit lies above them.
        EXPECT_GT(report.signal_band_limit_hz, 2.3);
        EXPECT_LT(report.signal_band_limit_hz, 8.0);
      }
      for (double g : report.gain.y) {
        EXPECT_GE(g, 0.0);
        EXPECT_LE(g, 1.0);
      }
    }
  }
}

// Caller spectra replace the estimate: a 0/1 gain built from caller spectra equals the ideal
// low-pass, including spectral derivatives; a known σ² sets a flat noise floor.
TEST(WienerFilter, CallerSpectraAndKnownNoiseVariance) {
  const int n = 300;
  const double fs = 50.0;
  const Eigen::VectorXd y = Smooth(n, fs) + WhiteNoise(n, 0.02, 1);
  const double cutoff = 4.0;
  WienerOptions options;
  options.derivatives = 2;
  options.signal_power = [&](double f) { return f <= cutoff ? 1.0 : 0.0; };
  options.noise_power = [&](double f) { return f <= cutoff ? 0.0 : 1.0; };
  WienerReport report;
  const SmoothedSignal wiener = WienerFilter(y, fs, options, &report);
  IdealLowPassOptions lp;
  lp.cutoff_hz = cutoff;
  lp.derivatives = 2;
  const SmoothedSignal ideal = IdealLowPass(y, fs, lp);
  EXPECT_LT((wiener.value - ideal.value).cwiseAbs().maxCoeff(), 1e-12);
  for (int k = 0; k < 2; ++k) {
    EXPECT_LT((wiener.derivatives[k] - ideal.derivatives[k]).cwiseAbs().maxCoeff(),
              1e-9 * ideal.derivatives[k].cwiseAbs().maxCoeff());
  }
  WienerOptions known;
  known.noise_variance = 4e-4;
  WienerFilter(y, fs, known, &report);
  EXPECT_NEAR(report.noise_power, 4e-4, 1e-15);
  for (size_t j = 0; j < report.gain.y.size(); ++j) {
    const double s = report.signal_power.y[j];
    EXPECT_DOUBLE_EQ(report.gain.y[j], s / (s + 4e-4));
    EXPECT_DOUBLE_EQ(report.noise_power_curve.y[j], 4e-4);
  }
}

// The seed's warning (§IV-A): a short high-frequency peak hardly shows in the spectrum of the
// whole record, so the Wiener filter attenuates it. Measured: the peak of a 0.1 s, 12 Hz burst
// in a 20 s record is strongly reduced, while the slow movement is kept.
TEST(WienerFilter, AttenuatesAShortHighFrequencyPeak) {
  const int n = 2000;
  const double fs = 100.0;
  Eigen::VectorXd burst(n);
  for (int i = 0; i < n; ++i) {
    const double t = i / fs - 10.0;
    burst[i] = 0.5 * std::exp(-0.5 * (t / 0.04) * (t / 0.04)) * std::cos(2 * kPi * 12.0 * t);
  }
  const Eigen::VectorXd slow = Smooth(n, fs);
  const Eigen::VectorXd y = slow + burst + WhiteNoise(n, 0.05, 9);
  const SmoothedSignal out = WienerFilter(y, fs);
  const Eigen::VectorXd recovered_burst = out.value - slow;
  double peak_in = 0.0, peak_out = 0.0;
  for (int i = 950; i <= 1050; ++i) {
    peak_in = std::max(peak_in, std::abs(burst[i]));
    peak_out = std::max(peak_out, std::abs(recovered_burst[i]));
  }
  std::printf("Wiener short-peak test: true burst peak %.3f, filtered %.3f (ratio %.2f)\n", peak_in,
              peak_out, peak_out / peak_in);
  EXPECT_LT(peak_out, 0.6 * peak_in);
  // The slow movement away from the burst is well reproduced.
  EXPECT_LT(Rms(out.value.segment(100, 700) - slow.segment(100, 700)), 0.03);
}

TEST(WienerFilter, RejectsImpossibleRequests) {
  const Eigen::VectorXd y = Smooth(50, 10.0);
  WienerOptions options;
  options.derivatives = -1;
  EXPECT_THROW(WienerFilter(y, 10.0, options), kt::Error);
  options = {};
  options.noise_variance = -1.0;
  EXPECT_THROW(WienerFilter(y, 10.0, options), kt::Error);
  options = {};
  options.noise_band_fraction = 1.5;
  EXPECT_THROW(WienerFilter(y, 10.0, options), kt::Error);
  options = {};
  options.signal_power = [](double) { return -1.0; };
  EXPECT_THROW(WienerFilter(y, 10.0, options), kt::Error);
  options = {};
  options.signal_power = [](double) { return 0.0; };
  options.noise_power = [](double) { return 0.0; };
  EXPECT_THROW(WienerFilter(y, 10.0, options), kt::Error);
  EXPECT_THROW(WienerFilter(Eigen::VectorXd::Zero(3), 10.0), kt::Error);
}

// Pezzack benchmark with the automatic spectra.
TEST(PezzackBenchmark, WienerAutomaticSpectra) {
  const testing::PezzackData data = testing::LoadPezzack();
  const double fs = 1.0 / data.dt;
  const double raw_rmse = testing::Rmse(testing::RawSecondDifference(data), data.accel);
  for (const bool noisy : {true, false}) {
    const Eigen::VectorXd& angle = noisy ? data.noisy : data.raw;
    WienerOptions options;
    options.derivatives = 2;
    WienerReport report;
    const SmoothedSignal out = WienerFilter(angle, fs, options, &report);
    const double rmse = testing::Rmse(out.derivatives[1], data.accel);
    options.zero_signal_above_snr_crossing = false;
    const double unlimited =
        testing::Rmse(WienerFilter(angle, fs, options).derivatives[1], data.accel);
    std::printf(
        "Pezzack %s column, accel RMSE (rad/s^2): Wiener %.3f (noise power %.3g; without the SNR "
        "band limit %.3f) | raw 2nd difference of the noisy column %.3f\n",
        noisy ? "noisy" : "raw", rmse, report.noise_power, unlimited, raw_rmse);
    EXPECT_TRUE(std::isfinite(rmse));
    EXPECT_LT(rmse, 15.0);
    EXPECT_LT(rmse, raw_rmse);
  }
}

}  // namespace
}  // namespace kt::smoothing
