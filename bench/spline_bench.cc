// Smoothing-spline benchmarks: GCV search and one fixed-p fit, N samples at 100 Hz of a noisy
// two-tone signal, half-order m. Names: BM_SplineGcv/N/m, BM_SplineFixedP/N/m.
#include <benchmark/benchmark.h>

#include <cmath>
#include <random>

#include "kinetrace/smoothing/smoothing_spline.h"

namespace {

void MakeData(int n, Eigen::VectorXd* t, Eigen::VectorXd* y) {
  std::mt19937 rng(42);
  std::normal_distribution<double> noise(0.0, 0.01);
  t->resize(n);
  y->resize(n);
  for (int i = 0; i < n; ++i) {
    (*t)[i] = 0.01 * i;
    (*y)[i] = std::sin(2.0 * M_PI * 1.3 * (*t)[i]) + 0.5 * std::cos(2.0 * M_PI * 0.4 * (*t)[i]) +
              noise(rng);
  }
}

void Run(benchmark::State& state, kt::smoothing::SplineMode mode) {
  const int n = static_cast<int>(state.range(0));
  const int m = static_cast<int>(state.range(1));
  Eigen::VectorXd t, y;
  MakeData(n, &t, &y);
  kt::smoothing::SplineOptions o;
  o.m = m;
  o.mode = mode;
  o.value = 8.0;  // Hz, for the fixed-p case (p from the equivalent cutoff)
  int evaluations = 0;
  for (auto _ : state) {
    const auto s = kt::smoothing::SmoothingSpline::Fit(t, y, Eigen::VectorXd(), o);
    evaluations = s.report().evaluations;
    benchmark::DoNotOptimize(s.report().gcv);
  }
  state.counters["evaluations"] = evaluations;
  state.SetItemsProcessed(state.iterations() * n);
}

void BM_SplineGcv(benchmark::State& state) { Run(state, kt::smoothing::SplineMode::kGcv); }
void BM_SplineFixedP(benchmark::State& state) {
  Run(state, kt::smoothing::SplineMode::kGivenCutoff);
}

void SplineArgs(benchmark::internal::Benchmark* b) {
  for (int n : {1000, 2000, 10000, 20000, 200000, 1000000}) {
    for (int m : {2, 3, 5}) b->Args({n, m});
  }
  b->Unit(benchmark::kMillisecond);
}

BENCHMARK(BM_SplineGcv)->Apply(SplineArgs);
BENCHMARK(BM_SplineFixedP)->Apply(SplineArgs);

}  // namespace
