// Inverse-kinematics benchmarks on OpenSim's gait2354 synthetic trial (subject01_simbody.osim,
// 31 markers, 23 coordinates of which 21 free). The 73-frame trial is played forwards and
// backwards 10 times (730 continuous frames).
//   BM_IkGait2354:           one thread, one chunk: 1 robust initialisation, 729 warm starts.
//   BM_IkGait2354Threads/T:  T threads, chunks of 128 frames (6 initialisations).
//   BM_IkGait2354ColdFrames: one thread, every frame initialised robustly (chunks of 1).
// Counter frames_per_s = frames solved per wall-clock second.
#include <benchmark/benchmark.h>

#include <string>

#include "kinetrace/core/io/trc.h"
#include "kinetrace/skeleton/inverse_kinematics.h"
#include "kinetrace/skeleton/osim_import.h"

namespace {

struct GaitData {
  kt::skeleton::Model model;
  kt::MarkerTrajectories markers;
};

const GaitData& Gait() {
  static const GaitData data = [] {
    const std::string dir = std::string(KT_SHARED_DATA_DIR) + "/opensim/gait2354_synthetic/";
    GaitData g;
    g.model = kt::skeleton::ReadOsimModel(dir + "subject01_simbody.osim").model;
    const kt::MarkerTrajectories trc = kt::ReadTrc(dir + "subject01_synthetic_marker_data.trc");
    const std::size_t n = trc.num_frames(), reps = 10;
    g.markers = kt::MarkerTrajectories(n * reps, trc.marker_names(),
                                       kt::TimeBase::Constant(trc.time_base().rate_hz()));
    for (std::size_t r = 0; r < reps; ++r) {
      for (std::size_t f = 0; f < n; ++f) {
        const std::size_t src = r % 2 == 0 ? f : n - 1 - f;
        for (std::size_t m = 0; m < trc.num_markers(); ++m) {
          if (trc.valid(src, m)) g.markers.SetSample(r * n + f, m, trc.position(src, m));
        }
      }
    }
    return g;
  }();
  return data;
}

void Run(benchmark::State& state, int threads, int chunk) {
  const GaitData& g = Gait();
  kt::skeleton::IkOptions opt;
  opt.threads = threads;
  opt.chunk_frames = chunk;
  std::size_t frames = 0, failed = 0;
  double iterations = 0.0;
  for (auto _ : state) {
    const kt::skeleton::IkResult r =
        kt::skeleton::SolveInverseKinematics(g.model, g.markers, {}, opt);
    frames += r.summary.frames;
    failed += r.summary.frames_failed;
    for (const auto& f : r.frames) iterations += f.iterations;
    benchmark::DoNotOptimize(r.frames.back().coordinates.data());
  }
  state.counters["frames_per_s"] =
      benchmark::Counter(static_cast<double>(frames), benchmark::Counter::kIsRate);
  state.counters["lm_iterations_per_frame"] = iterations / static_cast<double>(frames);
  state.counters["failed"] = static_cast<double>(failed);
}

void BM_IkGait2354(benchmark::State& state) { Run(state, 1, 1 << 30); }
BENCHMARK(BM_IkGait2354)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_IkGait2354Threads(benchmark::State& state) {
  Run(state, static_cast<int>(state.range(0)), 128);
}
// Every frame its own chunk: each one robustly initialised from the default pose.
void BM_IkGait2354ColdFrames(benchmark::State& state) { Run(state, 1, 1); }
BENCHMARK(BM_IkGait2354ColdFrames)->Unit(benchmark::kMillisecond)->UseRealTime();

BENCHMARK(BM_IkGait2354Threads)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
