// The board-sync benchmark: calib::EstimateBoardOffsets on seeded synthetic calibration sessions
// without rendering (every board corner's exact projection plus Gaussian noise). Per seed: the
// four rig cameras with their true intrinsics at 30 fps, a ChArUco board waved printed side up on
// a smooth non-periodic path (sums of sines for its centre and its yaw, pitch and roll, with
// amplitudes, frequencies and phases drawn from the seed), cameras 1–3 started at uniform offsets
// within ±5 s of camera 0 and stopped with it (each overlapping camera 0 by ≥ 10 s), one of them
// drifting within ±300 ppm and the others within ±50 ppm. Camera c's frame k is exposed at
// start_c + k / (fps · rate_c) on camera 0's clock (start 0, rate 1).
//
// Per non-reference camera, against that truth: found?, the integer offset right (the estimated
// exposure time within half a frame of the truth at every frame of its recording), frame 0's
// time error and the worst over its frames (ms), the rate error (ppm, where a rate was fitted)
// and the seconds EstimateBoardOffsets took per session.
//
//   kt_board_sync_table [SEEDS=50] [SECONDS=20] [NOISE_PX=0.1] [FIRST_SEED=1]
// Prints progress per seed to stderr; the summary table and every camera not found or placed at
// a wrong integer offset to stdout.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "calib_synthetic.h"  // tests/calib: the board observed through the test rig
#include "kinetrace/calib/board.h"
#include "kinetrace/calib/board_sync.h"
#include "kinetrace/calib/observations.h"
#include "kinetrace/core/camera.h"

namespace {

using kt::Camera;
using kt::calib::Board;
using kt::calib::BoardOffset;
using kt::calib::BoardOffsetStatus;
using kt::calib::ViewObservation;
using kt::calib::testing::CameraClock;
using kt::calib::testing::FaceUp;
using kt::calib::testing::FilmBoard;
using kt::calib::testing::OriginFor;
using kt::calib::testing::RigCameras;
using kt::calib::testing::Ypr;

constexpr double kPi = 3.14159265358979323846;
constexpr double kFps = 30.0;
constexpr int kCameras = 4;
constexpr double kMaxStartS = 5.0;     // cameras 1–3 start within ±this of camera 0 (s)
constexpr double kMinOverlapS = 10.0;  // and overlap camera 0 by at least this (s)
constexpr double kFastPpm = 300.0;     // the drifting camera's rate within ±this
constexpr double kSlowPpm = 50.0;      // the others' within ±this
constexpr int kMinViewCorners = 8;     // views with fewer corners are left out

// amplitude · sin(frequency · t + phase).
struct Wave {
  double amplitude = 0.0, frequency = 0.0, phase = 0.0;
  double At(double t) const { return amplitude * std::sin(frequency * t + phase); }
};

// The board waved low in the middle of the volume, printed side up (all four cameras 60–68°
// from its normal): its centre and yaw, pitch and roll each a constant plus a sum of sines.
struct BoardPath {
  std::array<Wave, 2> x, z, yaw, pitch, roll;
  Wave y;
  double y0 = 0.45;

  void Pose(const Board& board, double t, Eigen::Matrix3d* R, Eigen::Vector3d* origin) const {
    const auto sum = [t](const std::array<Wave, 2>& w) { return w[0].At(t) + w[1].At(t); };
    const Eigen::Vector3d centre(sum(x), y0 + y.At(t), sum(z));
    *R = Ypr(sum(yaw), sum(pitch), sum(roll)) * FaceUp();
    *origin = OriginFor(board, *R, centre);
  }
};

// A path drawn about the unit test's waved path: each term's amplitude × U(0.75, 1.15) of its
// base (centre ±0.45 m across and ±0.12 m up, yaw ±2.1 rad, pitch and roll ±0.21 rad), its
// frequency × U(0.8, 1.25) (0.3–3.9 rad/s, incommensurate with probability 1), phase U(0, 2π).
BoardPath DrawPath(std::mt19937_64* rng) {
  std::uniform_real_distribution<double> amp(0.75, 1.15), freq(0.8, 1.25), phase(0.0, 2 * kPi);
  const auto draw = [&](double a, double w) {
    return Wave{a * amp(*rng), w * freq(*rng), phase(*rng)};
  };
  BoardPath p;
  p.x = {draw(0.30, 0.71), draw(0.15, 1.93)};
  p.y = draw(0.12, 1.37);
  p.z = {draw(0.30, 0.83), draw(0.15, 2.27)};
  p.yaw = {draw(1.4, 0.37), draw(0.7, 1.13)};
  p.pitch = {draw(0.14, 1.51), draw(0.07, 2.93)};
  p.roll = {draw(0.14, 1.19), draw(0.07, 3.11)};
  return p;
}

// The q-quantile (0 ≤ q ≤ 1) of v by rank ⌊q · n⌋ (q = 1: the maximum); NaN when v is empty.
double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(std::min<double>(v.size() - 1, std::floor(q * v.size())))];
}

struct Totals {
  int cameras = 0, found = 0, integer_right = 0;
  int fitted = 0, fast = 0, fast_fitted = 0;
  std::vector<double> time0_ms, worst_ms, rate_ppm;  // absolute; rate_ppm over fitted cameras
  std::vector<double> seconds;
  double min_view_fraction = 1.0;
};

// A camera not found or placed at a wrong integer offset.
struct Problem {
  int seed = 0, camera = 0;
  std::string status;
  int frame_offset = 0;
  double true_frame0 = 0.0;  // reference frame (fractional) at which its frame 0 is exposed
  double worst_ms = NAN;
  std::string message;
};

}  // namespace

int main(int argc, char** argv) {
  const int seeds = argc > 1 ? std::atoi(argv[1]) : 50;
  const double seconds = argc > 2 ? std::atof(argv[2]) : 20.0;
  const double noise = argc > 3 ? std::atof(argv[3]) : 0.1;
  const int first = argc > 4 ? std::atoi(argv[4]) : 1;
  // Camera 0 records frames 0 … frames0 − 1; every camera stops at its last frame's instant.
  const int frames0 = static_cast<int>(std::lround(seconds * kFps));
  const double end_s = (frames0 - 1) / kFps;
  if (seeds < 1 || end_s < kMinOverlapS || !(noise >= 0.0)) {
    std::fprintf(
        stderr, "usage: kt_board_sync_table [SEEDS>=1] [SECONDS>%.0f] [NOISE_PX>=0] [FIRST_SEED]\n",
        kMinOverlapS);
    return 2;
  }
  const Board board = kt::calib::CharucoBoard(7, 9, 0.1, 0.07);
  const std::vector<Camera> cams = RigCameras();
  Totals tot;
  std::vector<Problem> problems;
  for (int seed = first; seed < first + seeds; ++seed) {
    std::mt19937_64 rng(1000 + seed);
    const BoardPath path = DrawPath(&rng);
    std::uniform_real_distribution<double> start(-kMaxStartS, kMaxStartS);
    std::uniform_real_distribution<double> fast_ppm(-kFastPpm, kFastPpm),
        slow_ppm(-kSlowPpm, kSlowPpm);
    std::uniform_int_distribution<int> pick(1, kCameras - 1);
    const int fast = pick(rng);
    std::vector<CameraClock> clocks(kCameras);
    for (int c = 1; c < kCameras; ++c) {
      const double s = std::min(start(rng), end_s - kMinOverlapS);
      const double ppm = c == fast ? fast_ppm(rng) : slow_ppm(rng);
      clocks[c] = {s, 1.0 + 1e-6 * ppm, kFps};
    }
    const auto views = FilmBoard(
        board, cams, clocks, end_s,
        [&](double t, Eigen::Matrix3d* R, Eigen::Vector3d* origin) {
          path.Pose(board, t, R, origin);
        },
        noise, 77u + seed, kMinViewCorners);

    std::fprintf(stderr, "seed %d: views", seed);
    for (int c = 0; c < kCameras; ++c) {
      const int own = clocks[c].Frames(end_s);
      const double fraction = static_cast<double>(views[c].size()) / own;
      tot.min_view_fraction = std::min(tot.min_view_fraction, fraction);
      std::fprintf(stderr, " %s %zu/%d", cams[c].name().c_str(), views[c].size(), own);
    }

    kt::calib::BoardOffsetOptions o;
    o.fps = kFps;
    std::vector<BoardOffset> r;
    std::string thrown;
    const auto t0 = std::chrono::steady_clock::now();
    try {
      r = kt::calib::EstimateBoardOffsets(board, cams, views, o);
    } catch (const std::exception& e) {
      thrown = e.what();
    }
    const double secs =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    tot.seconds.push_back(secs);
    std::fprintf(stderr, "; %.2f s\n", secs);
    if (thrown.empty() && static_cast<int>(r.size()) != kCameras) {
      thrown = "returned " + std::to_string(r.size()) + " results for " + std::to_string(kCameras) +
               " cameras";
    }
    if (thrown.empty() && r[0].status != BoardOffsetStatus::kReference) {
      std::fprintf(stderr, "  camera 0 is not the reference: %s\n", r[0].message.c_str());
    }

    for (int c = 1; c < kCameras; ++c) {
      ++tot.cameras;
      const CameraClock& truth = clocks[c];
      const double true_frame0 = kFps * truth.At(0);
      if (!thrown.empty()) {
        problems.push_back({seed, c, "threw", 0, true_frame0, NAN, thrown});
        std::fprintf(stderr, "  camera %d: threw: %s\n", c, thrown.c_str());
        continue;
      }
      const BoardOffset& b = r[c];
      const bool found = b.status == BoardOffsetStatus::kFound;
      // The estimated exposure time of frame k (s on camera 0's clock) minus the truth.
      const auto error_s = [&](double k) {
        return (k / b.rate_ratio - b.frame_offset) / kFps + b.time_offset_s - truth.At(k);
      };
      const int own = truth.Frames(end_s);
      double worst_ms = 0.0;
      for (int k = 0; k < own; ++k) worst_ms = std::max(worst_ms, 1e3 * std::abs(error_s(k)));
      const double e0_ms = 1e3 * error_s(0);
      const double rate_err_ppm = 1e6 * (b.rate_ratio - truth.rate);
      const bool right = found && worst_ms < 1e3 * 0.5 / kFps;
      tot.found += found;
      tot.integer_right += right;
      if (found) {
        tot.fast += c == fast;
        tot.time0_ms.push_back(std::abs(e0_ms));
        tot.worst_ms.push_back(worst_ms);
        if (b.rate_fitted) {
          ++tot.fitted;
          tot.fast_fitted += c == fast;
          tot.rate_ppm.push_back(std::abs(rate_err_ppm));
        }
      }
      if (!right) {
        problems.push_back({seed, c, std::string(kt::calib::ToString(b.status)), b.frame_offset,
                            true_frame0, found ? worst_ms : NAN, b.message});
      }
      std::fprintf(stderr,
                   "  camera %d: start %+.4f s, rate %+.1f ppm%s: %s, offset %d (true frame 0 at "
                   "reference frame %.3f), frame 0 error %+.3f ms, worst %.3f ms, rate error "
                   "%+.1f ppm%s, against %d%s\n    %s\n",
                   c, truth.start_s, 1e6 * (truth.rate - 1.0), c == fast ? " (drifting)" : "",
                   std::string(kt::calib::ToString(b.status)).c_str(), b.frame_offset, true_frame0,
                   e0_ms, worst_ms, rate_err_ppm, b.rate_fitted ? " (fitted)" : " (not fitted)",
                   b.placed_against, found && !right ? " WRONG INTEGER OFFSET" : "",
                   b.message.c_str());
    }
  }

  std::printf(
      "Board sync: %d seeds (first %d) × %d cameras against camera 0, %.0f s takes at %.0f fps, "
      "corner noise %.2f px, starts within ±%.0f s, one camera per seed within ±%.0f ppm, the "
      "others within ±%.0f ppm; every camera saw the board in ≥ %.0f %% of its frames.\n\n",
      seeds, first, kCameras - 1, seconds, kFps, noise, kMaxStartS, kFastPpm, kSlowPpm,
      100.0 * tot.min_view_fraction);
  std::printf(
      "| cameras | found | integer right | frame 0 abs. error (ms) median / 95th / max | worst "
      "abs. error over frames (ms) median / 95th / max | abs. rate error (ppm) median / 95th / "
      "max | rates fitted | s per session median / max |\n"
      "|---|---|---|---|---|---|---|---|\n");
  std::printf(
      "| %d | %d | %d | %.3f / %.3f / %.3f | %.3f / %.3f / %.3f | %.1f / %.1f / %.1f | %d of %d "
      "(±%.0f ppm cameras: %d of %d) | %.2f / %.2f |\n",
      tot.cameras, tot.found, tot.integer_right, Percentile(tot.time0_ms, 0.5),
      Percentile(tot.time0_ms, 0.95), Percentile(tot.time0_ms, 1.0), Percentile(tot.worst_ms, 0.5),
      Percentile(tot.worst_ms, 0.95), Percentile(tot.worst_ms, 1.0), Percentile(tot.rate_ppm, 0.5),
      Percentile(tot.rate_ppm, 0.95), Percentile(tot.rate_ppm, 1.0), tot.fitted, tot.found,
      kFastPpm, tot.fast_fitted, tot.fast, Percentile(tot.seconds, 0.5),
      Percentile(tot.seconds, 1.0));
  if (problems.empty()) {
    std::printf("\nEvery camera found at the right integer offset.\n");
  } else {
    std::printf(
        "\nCameras not found or at a wrong integer offset:\n\n"
        "| seed | camera | status | frame offset | true frame 0 (reference frame) | worst error "
        "(ms) | message |\n|---|---|---|---|---|---|---|\n");
    for (const Problem& p : problems) {
      std::printf("| %d | %d | %s | %d | %.3f | %.3f | %s |\n", p.seed, p.camera, p.status.c_str(),
                  p.frame_offset, p.true_frame0, p.worst_ms, p.message.c_str());
    }
  }
  return 0;
}
