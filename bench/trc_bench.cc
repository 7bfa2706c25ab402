// Parsing and writing speed of the table formats on generated data (~10 MB TRC, ~10 MB MOT).
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include "kinetrace/core/io/mot.h"
#include "kinetrace/core/io/trc.h"
#include "kinetrace/core/marker_trajectories.h"

namespace {

// 40 markers × 8000 frames at 100 Hz in mm with 1 % missing samples: about 10 MB of TRC.
kt::MarkerTrajectories MakeTrajectories() {
  constexpr std::size_t kFrames = 8000;
  constexpr std::size_t kMarkers = 40;
  std::vector<std::string> names;
  for (std::size_t m = 0; m < kMarkers; ++m)
    names.push_back(std::string("Marker").append(std::to_string(m)));
  kt::MarkerTrajectories data(kFrames, names, kt::TimeBase::Constant(100.0));
  for (std::size_t f = 0; f < kFrames; ++f) {
    for (std::size_t m = 0; m < kMarkers; ++m) {
      if ((f * 7 + m * 13) % 100 == 0) continue;
      const double t = 0.01 * static_cast<double>(f);
      // Values printed with 5 decimals in mm, like motion-capture exports.
      auto round5 = [](double v) { return std::round(v * 1e5) / 1e5; };
      data.SetSample(
          f, m,
          Eigen::Vector3d(round5(1234.5 * std::sin(t + m)), round5(876.25 * std::cos(0.5 * t + m)),
                          round5(950.0 + 100.0 * std::sin(3.0 * t + m))) /
              1000.0);
    }
  }
  data.set_source_unit(kt::LengthUnit::kMillimetre);
  return data;
}

const std::string& TrcText() {
  static const std::string text = kt::SerializeTrc(MakeTrajectories());
  return text;
}

const std::string& MotText() {
  static const std::string text = [] {
    kt::Table table;
    table.name = "Coordinates";
    table.in_degrees = true;
    table.column_labels.push_back("time");
    for (int c = 1; c < 24; ++c)
      table.column_labels.push_back(std::string("q").append(std::to_string(c)));
    table.values.resize(40000, 24);
    for (Eigen::Index r = 0; r < table.values.rows(); ++r) {
      table.values(r, 0) = 0.01 * static_cast<double>(r);
      for (Eigen::Index c = 1; c < 24; ++c) {
        table.values(r, c) = std::round(1e8 * std::sin(0.001 * r + c)) / 1e6;
      }
    }
    return kt::SerializeMot(table);
  }();
  return text;
}

void BM_ParseTrc(benchmark::State& state) {
  const std::string& text = TrcText();
  for (auto _ : state) {
    kt::MarkerTrajectories data = kt::ParseTrc(text, "bench.trc");
    benchmark::DoNotOptimize(data.positions().data());
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) *
                          static_cast<int64_t>(text.size()));
  state.counters["MB"] = static_cast<double>(text.size()) / 1e6;
}
BENCHMARK(BM_ParseTrc)->Unit(benchmark::kMillisecond);

void BM_SerializeTrc(benchmark::State& state) {
  const kt::MarkerTrajectories data = kt::ParseTrc(TrcText(), "bench.trc");
  for (auto _ : state) {
    std::string text = kt::SerializeTrc(data);
    benchmark::DoNotOptimize(text.data());
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) *
                          static_cast<int64_t>(TrcText().size()));
}
BENCHMARK(BM_SerializeTrc)->Unit(benchmark::kMillisecond);

void BM_ParseMot(benchmark::State& state) {
  const std::string& text = MotText();
  for (auto _ : state) {
    kt::Table table = kt::ParseMot(text, "bench.mot");
    benchmark::DoNotOptimize(table.values.data());
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) *
                          static_cast<int64_t>(text.size()));
  state.counters["MB"] = static_cast<double>(text.size()) / 1e6;
}
BENCHMARK(BM_ParseMot)->Unit(benchmark::kMillisecond);

}  // namespace
