// Speed of the frequency-domain smoothers and the parametric fits on generated signals.
// Lengths: a power of two, and N = 10008 whose point-symmetric extension has length
// 2N − 2 = 20014 = 2 · 10007 (a large prime factor: the Bluestein path), and a prime periodic
// length 10007.
#include <benchmark/benchmark.h>

#include <Eigen/Core>
#include <cmath>
#include <random>

#include "kinetrace/smoothing/parametric.h"
#include "kinetrace/smoothing/spectral.h"
#include "kinetrace/smoothing/wiener.h"

namespace {

Eigen::VectorXd Signal(int n) {
  std::mt19937 rng(1);
  std::normal_distribution<double> noise(0.0, 0.01);
  Eigen::VectorXd y(n);
  for (int i = 0; i < n; ++i) {
    const double t = i / 100.0;
    y[i] = std::sin(2.0 * t) + 0.3 * std::cos(7.0 * t) + 0.1 * t + noise(rng);
  }
  return y;
}

void BM_IdealLowPassPointSymmetric(benchmark::State& state) {
  const Eigen::VectorXd y = Signal(static_cast<int>(state.range(0)));
  kt::smoothing::IdealLowPassOptions options;
  options.cutoff_hz = 5.0;
  options.derivatives = 2;
  for (auto _ : state) benchmark::DoNotOptimize(kt::smoothing::IdealLowPass(y, 100.0, options));
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_IdealLowPassPointSymmetric)->Arg(8193)->Arg(10008);

void BM_IdealLowPassPeriodicPrime(benchmark::State& state) {
  const Eigen::VectorXd y = Signal(static_cast<int>(state.range(0)));
  kt::smoothing::IdealLowPassOptions options;
  options.cutoff_hz = 5.0;
  options.ends = kt::smoothing::EndHandling::kPeriodic;
  for (auto _ : state) benchmark::DoNotOptimize(kt::smoothing::IdealLowPass(y, 100.0, options));
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_IdealLowPassPeriodicPrime)->Arg(8192)->Arg(10007);

void BM_SelectCutoffGcv(benchmark::State& state) {
  const Eigen::VectorXd y = Signal(static_cast<int>(state.range(0)));
  kt::smoothing::IdealLowPassGcvOptions options;
  options.detrend = kt::smoothing::Detrend::kLeastSquares;
  options.ends = kt::smoothing::EndHandling::kMirror;
  for (auto _ : state) benchmark::DoNotOptimize(kt::smoothing::SelectCutoffGcv(y, 100.0, options));
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_SelectCutoffGcv)->Arg(10000);

void BM_Wiener(benchmark::State& state) {
  const Eigen::VectorXd y = Signal(static_cast<int>(state.range(0)));
  kt::smoothing::WienerOptions options;
  options.derivatives = 2;
  for (auto _ : state) benchmark::DoNotOptimize(kt::smoothing::WienerFilter(y, 100.0, options));
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_Wiener)->Arg(10000);

// GCV-regularised cubic B-spline fit: n samples, 60 basis functions, second differences.
void BM_FitRegularizedBSpline(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const Eigen::VectorXd y = Signal(n);
  Eigen::VectorXd t(n);
  for (int i = 0; i < n; ++i) t[i] = i / 100.0;
  const Eigen::MatrixXd design =
      kt::smoothing::UniformBSplineDesign(t, 0.0, (n - 1) / 100.0, 60, 3);
  const Eigen::MatrixXd c = kt::smoothing::DifferenceConstraints(60, 2);
  for (auto _ : state) benchmark::DoNotOptimize(kt::smoothing::FitRegularized(design, y, c));
  state.SetItemsProcessed(state.iterations() * n);
}
BENCHMARK(BM_FitRegularizedBSpline)->Arg(2000);

}  // namespace
