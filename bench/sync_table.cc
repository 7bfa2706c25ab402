// The sync benchmark: reconstruct::EstimateSync on seeded synthetic sessions without rendering
// (synthetic::ProjectedSyncPoints: every visible tag landmark's projection plus Gaussian noise),
// 4 cameras, cameras 1–3 started at random offsets within ±10 s of camera 0, one camera per seed
// at 59.94 Hz in a 60 Hz session, the others drifting by up to ±100 ppm, one repeating frames
// (drop=0.01). Per seed and camera, against the scene's own timing: the integer frame offset
// exact?, frame 0's time error and the worst over the camera's frames (ms), the rate error
// (ppm), the repeated frames found (of those a camera shares points in whose points move ≥ 1 px
// per frame) and the seconds taken.
//
//   kt_sync_table [SEEDS=50] [SECONDS=20] [NOISE_PX=0.3] [FIRST_SEED=1]
// Prints a markdown table per seed and the summary.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "kinetrace/reconstruct/sync.h"
#include "kinetrace/skeleton/builtin_model.h"
#include "kinetrace/synthetic/faults.h"
#include "kinetrace/synthetic/scene.h"
#include "kinetrace/synthetic/sync_truth.h"

namespace {

using kt::reconstruct::CameraSync;
using kt::reconstruct::SyncStatus;

struct Totals {
  int cameras = 0, synced = 0, exact = 0;
  std::vector<double> time0_ms, worst_ms, rate_ppm;
  long repeated_true = 0, repeated_found = 0, repeated_false = 0;
  std::vector<double> seconds;
};

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(std::min<double>(v.size() - 1, std::floor(q * v.size())))];
}

}  // namespace

int main(int argc, char** argv) {
  const int seeds = argc > 1 ? std::atoi(argv[1]) : 50;
  const double seconds = argc > 2 ? std::atof(argv[2]) : 20.0;
  const double noise = argc > 3 ? std::atof(argv[3]) : 0.3;
  const int first = argc > 4 ? std::atoi(argv[4]) : 1;
  const kt::skeleton::Model model = kt::skeleton::BuiltinLowerBodyModel();
  Totals tot;
  std::printf(
      "| seed | camera | start offset (s) | rate (ppm) | status | offset exact | frame 0 (ms) | "
      "worst (ms) | rate error (ppm) | repeated found / true (false) | s |\n"
      "|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (int seed = first; seed < first + seeds; ++seed) {
    std::mt19937_64 rng(1000 + seed);
    std::uniform_real_distribution<double> offset(-10.0, 10.0), drift(-100.0, 100.0);
    std::uniform_int_distribution<int> pick(1, 3);
    kt::synthetic::SceneOptions o;
    // Walking 3.6 m across the 4 m × 3 m volume within the take; the take is long enough that
    // a camera started 10 s late still sees 8 s of it.
    o.seconds = seconds;
    o.seed = static_cast<std::uint64_t>(seed);
    o.walk.speed_m_s = 3.6 / seconds;
    o.walk.start_x_m = -1.8;
    const int slow = pick(rng), dropping = pick(rng);
    std::vector<std::string> faults;
    for (int c = 1; c < 4; ++c) {
      double s = offset(rng);
      s = std::clamp(s, -10.0, seconds - 8.0);
      faults.push_back("camera=" + std::to_string(c) + ",start_offset_s=" + std::to_string(s));
      if (c == slow) {
        faults.push_back("camera=" + std::to_string(c) + ",fps_actual=59.94");
      } else {
        faults.push_back("camera=" + std::to_string(c) +
                         ",drift_ppm=" + std::to_string(drift(rng)));
      }
      if (c == dropping && !std::getenv("NODROP"))
        faults.push_back("camera=" + std::to_string(c) + ",drop=0.01");
    }
    for (const std::string& f : faults) o.faults.push_back(kt::synthetic::ParseFault(f));
    const kt::synthetic::Scene scene = kt::synthetic::GenerateScene(model, o);
    const auto points = kt::synthetic::ProjectedSyncPoints(scene, noise, 77 + seed);
    const auto clean = kt::synthetic::ProjectedSyncPoints(scene, 0.0, 1);
    kt::reconstruct::SyncOptions so;
    so.fps = scene.fps;
    so.max_offset_s = 10.0;
    so.tag_size_m = model.tags.front().size_m;
    const auto t0 = std::chrono::steady_clock::now();
    const kt::reconstruct::SyncResult r = kt::reconstruct::EstimateSync(points, scene.true_rig, so);
    const double secs =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    tot.seconds.push_back(secs);
    for (int c = 1; c < 4; ++c) {
      const CameraSync& cs = r.cameras[c];
      const kt::synthetic::TrueTiming t = kt::synthetic::TrueCameraTiming(scene, c);
      ++tot.cameras;
      const bool synced = cs.status == SyncStatus::kSynced;
      tot.synced += synced;
      // The true frame offset; a true rest within 1 ms of half a frame makes either neighbour
      // right (the same timing with the rest on the other side).
      const double true_frames = -t.frame0_s * scene.fps;
      const int true_offset = static_cast<int>(std::lround(true_frames));
      const bool tie = std::abs(std::abs(true_frames - true_offset) - 0.5) < 1e-3 * scene.fps;
      const bool exact =
          synced && (cs.frame_offset == true_offset ||
                     (tie && std::abs(cs.frame_offset - true_frames) < 0.5 + 1e-3 * scene.fps));
      tot.exact += exact;
      double e0 = NAN, worst = 0.0, rate_err = NAN;
      if (synced) {
        auto err = [&](double k) {
          return cs.FrameTime(k, scene.fps) - (t.frame0_s + k / (scene.fps * t.rate_ratio));
        };
        e0 = 1e3 * err(0.0);
        for (int k = 0; k < scene.CameraFrames(c); ++k)
          worst = std::max(worst, 1e3 * std::abs(err(k)));
        rate_err = 1e6 * (cs.rate_ratio - t.rate_ratio);
        tot.time0_ms.push_back(std::abs(e0));
        tot.worst_ms.push_back(worst);
        tot.rate_ppm.push_back(std::abs(rate_err));
      }
      // Repeated frames that can be told: the camera shares ≥ 6 points with another at their
      // instant, and its points move ≥ 1 px per frame there (half their motion from frame f − 1
      // to f + 1, exact positions) — a repeat of a frame that hardly moved is within the noise,
      // and so is its error.
      long truth = 0, found = 0, wrong = 0;
      for (int f = 1; f < scene.CameraFrames(c); ++f) {
        if (scene.source_frame[c][f] == f) continue;
        const double tf = scene.CaptureTime(c, f);
        int shared = 0;
        for (int o2 = 0; o2 < 4 && shared < 6; ++o2) {
          if (o2 == c) continue;
          const long k =
              std::lround((tf - scene.time_offset_s[o2]) * scene.fps * scene.clock_rate[o2]);
          if (k < 0 || k >= scene.CameraFrames(o2)) continue;
          for (const auto& p : points[c][f]) {
            for (const auto& q : points[o2][k]) shared += p.key == q.key;
          }
        }
        if (shared < 6 || f + 1 >= scene.CameraFrames(c) || scene.source_frame[c][f + 1] != f + 1) {
          continue;
        }
        double motion = 0.0;
        int moved = 0;
        for (const auto& p : clean[c][f - 1]) {
          for (const auto& q : clean[c][f + 1]) {
            if (p.key == q.key) {
              motion += 0.5 * (p.pixel - q.pixel).norm();
              ++moved;
            }
          }
        }
        if (moved == 0 || motion / moved < 1.0) continue;
        ++truth;
        found += std::find(cs.repeated_frames.begin(), cs.repeated_frames.end(), f) !=
                 cs.repeated_frames.end();
      }
      for (const int f : cs.repeated_frames) wrong += scene.source_frame[c][f] == f;
      tot.repeated_true += truth;
      tot.repeated_found += found;
      tot.repeated_false += wrong;
      std::printf(
          "| %d | %d | %.3f | %.1f | %s | %s | %.3f | %.3f | %.1f | %ld / %ld (%ld) | %.1f |\n",
          seed, c, t.frame0_s, 1e6 * (t.rate_ratio - 1.0), std::string(ToString(cs.status)).c_str(),
          exact ? "yes" : "NO", e0, worst, rate_err, found, truth, wrong, secs);
      if (!synced || std::getenv("MSG"))
        std::printf("|  |  |  |  | %s |  |  |  |  |  |  |\n", cs.message.c_str());
    }
    std::fflush(stdout);
  }
  std::printf(
      "\nSummary: %d seeds × 3 cameras, %.0f s takes, noise %.2f px: synced %d/%d, integer offset "
      "exact %d/%d; |frame 0 error| median %.3f ms, 95th %.3f ms, max %.3f ms; worst error over "
      "a camera's frames median %.3f ms, 95th %.3f, max %.3f ms; |rate error| median %.2f ppm, "
      "95th %.2f, max %.2f ppm; repeated frames found %ld/%ld, %ld named wrongly; sync "
      "median %.1f s per session (max %.1f s)\n",
      seeds, seconds, noise, tot.synced, tot.cameras, tot.exact, tot.cameras,
      Percentile(tot.time0_ms, 0.5), Percentile(tot.time0_ms, 0.95), Percentile(tot.time0_ms, 1.0),
      Percentile(tot.worst_ms, 0.5), Percentile(tot.worst_ms, 0.95), Percentile(tot.worst_ms, 1.0),
      Percentile(tot.rate_ppm, 0.5), Percentile(tot.rate_ppm, 0.95), Percentile(tot.rate_ppm, 1.0),
      tot.repeated_found, tot.repeated_true, tot.repeated_false, Percentile(tot.seconds, 0.5),
      Percentile(tot.seconds, 1.0));
  return 0;
}
