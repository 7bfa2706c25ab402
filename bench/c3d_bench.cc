// C3D read and write throughput on a real Vicon Nexus file (Intel float, 55 points × 306
// frames, 13 analog channels at 4 kHz).
#include <benchmark/benchmark.h>

#include <filesystem>
#include <string>

#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/file_util.h"

namespace {

std::string ViconFile() {
  return (std::filesystem::path(KT_SHARED_DATA_DIR) / "c3d/c3d_org_sample32/vicon_zerowire.c3d")
      .string();
}

// Whole-file read from disk and decode.
void BM_ReadC3d(benchmark::State& state) {
  const std::string path = ViconFile();
  const auto bytes = static_cast<std::int64_t>(std::filesystem::file_size(path));
  for (auto _ : state) {
    kt::C3dFile f = kt::ReadC3d(path);
    benchmark::DoNotOptimize(f.data.positions().data());
  }
  state.SetBytesProcessed(state.iterations() * bytes);
}
BENCHMARK(BM_ReadC3d)->Unit(benchmark::kMillisecond);

// Encode (storage from the argument: 0 float, 1 int16) and write atomically.
void BM_WriteC3d(benchmark::State& state) {
  const kt::C3dFile f = kt::ReadC3d(ViconFile());
  kt::C3dWriteOptions options;
  options.storage = state.range(0) ? kt::C3dStorage::kInt16 : kt::C3dStorage::kFloat;
  const std::string out = (std::filesystem::temp_directory_path() / "kt_bench_write.c3d").string();
  std::int64_t bytes = 0;
  for (auto _ : state) {
    kt::WriteC3d(out, f.data, options, &f.parameters);
    bytes = static_cast<std::int64_t>(std::filesystem::file_size(out));
  }
  state.SetBytesProcessed(state.iterations() * bytes);
  std::filesystem::remove(out);
}
BENCHMARK(BM_WriteC3d)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace
