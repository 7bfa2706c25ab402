// BM_Triangulate4: the linear triangulation step for 4 cameras (undistorted normalized
// coordinates in, point out), and the full Triangulate (undistortion + linear + Gauss–Newton +
// residuals) for comparison.
#include <benchmark/benchmark.h>

#include <random>

#include "kinetrace/reconstruct/triangulation.h"
#include "kinetrace/synthetic/rig_generator.h"

namespace {

struct Fixture {
  kt::Rig rig = kt::synthetic::GenerateRig({});
  std::vector<Eigen::Vector2d> normalized;  // 4 per point
  std::vector<std::vector<kt::reconstruct::Observation2D>> observations;
  Fixture() {
    std::mt19937_64 rng(1);
    std::uniform_real_distribution<double> ux(-1.5, 1.5), uy(0.1, 1.7), uz(-1.0, 1.0);
    std::normal_distribution<double> noise(0.0, 0.3);
    while (observations.size() < 4096) {
      const Eigen::Vector3d x(ux(rng), uy(rng), uz(rng));
      std::vector<kt::reconstruct::Observation2D> obs;
      std::vector<Eigen::Vector2d> nrm;
      for (int c = 0; c < 4; ++c) {
        const auto px = rig.camera(c).Project(x);
        if (!px) break;
        const Eigen::Vector2d p = *px + Eigen::Vector2d(noise(rng), noise(rng));
        obs.push_back({c, p});
        nrm.push_back(*rig.camera(c).Undistort(p));
      }
      if (obs.size() != 4) continue;
      observations.push_back(obs);
      normalized.insert(normalized.end(), nrm.begin(), nrm.end());
    }
  }
};

const Fixture& Data() {
  static const Fixture f;
  return f;
}

void BM_Triangulate4(benchmark::State& state) {
  const Fixture& f = Data();
  const kt::reconstruct::Triangulator tri(f.rig);
  const int cams[4] = {0, 1, 2, 3};
  std::size_t i = 0;
  Eigen::Vector3d x;
  for (auto _ : state) {
    tri.Linear(cams, f.normalized.data() + 4 * i, 4, &x);
    benchmark::DoNotOptimize(x);
    i = (i + 1) % f.observations.size();
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_Triangulate4);

void BM_TriangulateRefined4(benchmark::State& state) {
  const Fixture& f = Data();
  const kt::reconstruct::Triangulator tri(f.rig);
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(tri.Triangulate(f.observations[i]));
    i = (i + 1) % f.observations.size();
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_TriangulateRefined4);

}  // namespace
