// Dual-pass Butterworth speed (order 2, scipy conventions: odd padding of 3·max(len a, len b)
// samples) on N samples of a noisy sine at 100 Hz: BM_Butterworth/N, in ms.
//
// Comparison mode for bench/compare_scipy_butterworth.py: when the environment variable
// KT_BUTTERWORTH_COMPARE names a folder holding `input.f64` (little-endian doubles) and
// `cases.txt` (one case a line: order cutoff_hz sample_rate_hz pad_convention, with
// pad_convention `scipy` or `matlab`), the filtered signal of case i is written to `out_<i>.f64`
// in that folder before the benchmarks run.
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <sstream>
#include <string>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/smoothing/butterworth.h"

namespace {

Eigen::VectorXd MakeSignal(Eigen::Index n) {
  Eigen::VectorXd y(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double t = 0.01 * static_cast<double>(i);
    y[i] = std::sin(2.0 * t) + 0.01 * std::sin(977.0 * t * t);
  }
  return y;
}

void BM_Butterworth(benchmark::State& state) {
  const Eigen::VectorXd y = MakeSignal(state.range(0));
  kt::smoothing::ButterworthOptions options;
  options.order = 2;
  options.cutoff_hz = 6.0;
  for (auto _ : state) {
    kt::smoothing::SmoothedSignal s = kt::smoothing::ButterworthFilter(y, 100.0, options);
    benchmark::DoNotOptimize(s.value.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_Butterworth)
    ->Arg(1000)
    ->Arg(10000)
    ->Arg(200000)
    ->Arg(1000000)
    ->Unit(benchmark::kMillisecond);

// The comparison mode described at the top; runs once at start-up when the variable is set.
int RunComparison() {
  const char* dir = std::getenv("KT_BUTTERWORTH_COMPARE");
  if (dir == nullptr || *dir == '\0') return 0;
  const std::string folder(dir);
  try {
    const std::string raw = kt::ReadFileToString(folder + "/input.f64");
    if (raw.size() % sizeof(double) != 0) {
      throw kt::Error::BadInput(folder + "/input.f64", "size is not a multiple of 8 bytes");
    }
    Eigen::VectorXd y(static_cast<Eigen::Index>(raw.size() / sizeof(double)));
    std::memcpy(y.data(), raw.data(), raw.size());
    std::istringstream cases(kt::ReadFileToString(folder + "/cases.txt"));
    int order = 0;
    double cutoff = 0.0, fs = 0.0;
    std::string pad;
    for (int i = 0; cases >> order >> cutoff >> fs >> pad; ++i) {
      kt::smoothing::ButterworthOptions options;
      options.order = order;
      options.cutoff_hz = cutoff;
      options.pad_length =
          pad == "matlab" ? kt::smoothing::PadLength::kMatlab : kt::smoothing::PadLength::kScipy;
      const Eigen::VectorXd out = kt::smoothing::ButterworthFilter(y, fs, options).value;
      kt::WriteFileAtomically(folder + "/out_" + std::to_string(i) + ".f64",
                              std::string_view(reinterpret_cast<const char*>(out.data()),
                                               static_cast<size_t>(out.size()) * sizeof(double)));
    }
  } catch (const kt::Error& e) {
    std::fprintf(stderr, "KT_BUTTERWORTH_COMPARE: %s\n", e.what());
    std::exit(1);
  }
  return 1;
}
const int kComparisonRan = RunComparison();

}  // namespace
