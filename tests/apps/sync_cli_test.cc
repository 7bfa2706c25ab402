// `kinetrace sync` and `[sync] auto` on rendered footage of cameras started apart (synth's
// start_offset_s and fps_actual faults), against the scene's true timing and against the same
// scene recorded synchronously.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "cli_support.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/marker_file.h"
#include "kinetrace/core/session.h"
#include "test_support.h"

namespace {

namespace fs = std::filesystem;
using kt::testing::Quote;
using kt::testing::RunKinetrace;
using kt::testing::TempDir;

// 4 cameras round a 2 m × 2 m volume, 640×480, 3 s of walking at 0.6 m/s, no calibration footage
// to speak of (the session's calibration is the true one).
const char* kSynthArgs =
    " --cameras 4 --resolution 640x480 --seconds 3 --volume 2x2 --walk-speed 0.6 "
    "--calibration-seconds 0.1 --seed 4 --threads 2 --quiet";
const char* kTimingFaults =
    " --fault camera=1,start_offset_s=0.4 --fault camera=2,start_offset_s=-0.2537 "
    "--fault camera=3,fps_actual=59.94 --fault camera=3,start_offset_s=0.118";

nlohmann::json ReadJson(const std::string& path) {
  return nlohmann::json::parse(kt::ReadFileToString(path));
}

// RMSE (m) of a run's raw landmarks against the session's truth, over the triangulated samples.
double LandmarkRmse(const std::string& session, const std::string& run, long* samples) {
  const kt::MarkerTrajectories truth = kt::ReadMarkerFile(session + "/truth/landmarks.c3d").data;
  const kt::MarkerTrajectories got = kt::ReadMarkerFile(run + "/landmarks_raw.c3d").data;
  double sum = 0.0;
  *samples = 0;
  for (std::size_t m = 0; m < got.num_markers(); ++m) {
    const auto t = truth.FindMarker(got.marker_names()[m]);
    if (!t) continue;
    for (std::size_t f = 0; f < got.num_frames() && f < truth.num_frames(); ++f) {
      if (!got.valid(f, m)) continue;
      sum += (got.position(f, m) - truth.position(f, *t)).squaredNorm();
      ++*samples;
    }
  }
  return *samples > 0 ? std::sqrt(sum / static_cast<double>(*samples)) : NAN;
}

TEST(SyncCli, CamerasStartedApartAreSynchronisedFromTheirFootage) {
  TempDir dir;
  const std::string apart = dir.file("apart"), together = dir.file("together");
  auto r = RunKinetrace("synth --out " + Quote(apart) + kSynthArgs + kTimingFaults);
  ASSERT_EQ(r.exit_code, 0) << r.all;
  r = RunKinetrace("synth --out " + Quote(together) + kSynthArgs);
  ASSERT_EQ(r.exit_code, 0) << r.all;

  // kinetrace sync: the session's timing keys against the truth.
  const std::string synced = apart + "/synced.toml";
  r = RunKinetrace("sync " + Quote(apart + "/session.toml") + " --out " + Quote(synced) +
                   " --report " + Quote(apart + "/sync.json") + " --threads 2");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  const kt::Session s = kt::ReadSessionToml(synced);
  const nlohmann::json truth = ReadJson(apart + "/truth/faults.json");
  ASSERT_EQ(s.cameras.size(), 4u);
  for (std::size_t c = 0; c < 4; ++c) {
    const kt::SessionCamera& sc = s.cameras[c];
    const double frame0_s = 1e-3 * truth["cameras"][c]["time_offset_ms"].get<double>();
    const double rate = truth["cameras"][c]["rate_ratio"].get<double>();
    SCOPED_TRACE(sc.name + ": " + r.all);
    EXPECT_EQ(sc.frame_offset, static_cast<int>(std::lround(-frame0_s * s.fps)));
    // Frame 0's time on the reference clock within 0.5 ms; the last frame's within 1 ms (the
    // 59.94 Hz camera drifts 3 ms over the clip, and 3 s of footage pin its rate to about
    // ±100 ppm: measured 1.2e3 ± 81 ppm slow, 0.95 ms off at the end).
    const double last = truth["cameras"][c]["frames"].get<double>() - 1.0;
    for (const double k : {0.0, last}) {
      const double got = (k / sc.rate_ratio - sc.frame_offset) / s.fps + sc.time_offset_s;
      EXPECT_NEAR(got, frame0_s + k / (s.fps * rate), k == 0.0 ? 0.5e-3 : 1e-3) << k;
    }
  }
  const nlohmann::json report = ReadJson(apart + "/sync.json");
  EXPECT_TRUE(report["ok"].get<bool>());
  EXPECT_EQ(report["cameras"][0]["status"], "reference");
  EXPECT_EQ(report["cameras"][1]["status"], "synced");
  EXPECT_FALSE(report["cameras"][1]["agreement"]["frame_offsets"].empty());

  // After sync the landmarks are as good as the synchronous recording's (within 5 %).
  r = RunKinetrace("run " + Quote(synced) + " --out " + Quote(dir.file("run_synced")) +
                   " --to diagnose --threads 2 --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  r = RunKinetrace("run " + Quote(together + "/session.toml") + " --out " +
                   Quote(dir.file("run_together")) + " --to diagnose --threads 2 --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  long n_synced = 0, n_together = 0;
  const double rmse_synced = LandmarkRmse(apart, dir.file("run_synced"), &n_synced);
  const double rmse_together = LandmarkRmse(together, dir.file("run_together"), &n_together);
  std::printf("sync: landmark RMSE %.4f mm over %ld samples, synchronous %.4f mm over %ld\n",
              1e3 * rmse_synced, n_synced, 1e3 * rmse_together, n_together);
  ASSERT_GT(n_synced, 1000);
  EXPECT_LE(rmse_synced, 1.05 * rmse_together);
  // The decision stage confirms it: random, and every camera's residual time offset well below
  // the time-offset test's floor (DiagnoseOptions::time_offset_floor_ms, 2 ms).
  const nlohmann::json diag = ReadJson(dir.file("run_synced") + "/diagnosis.json");
  EXPECT_EQ(diag["overall"], "random") << diag["findings"].dump();
  for (const auto& c : diag["cameras"]) {
    EXPECT_LT(std::abs(c["time_offset_ms"].get<double>()), 1.0) << c.dump();
  }

  // [sync] auto: the same from `run`, recorded in run.json and sync.json.
  kt::Session automatic = kt::ReadSessionToml(apart + "/session.toml");
  automatic.sync_auto = true;
  kt::WriteSessionToml(automatic, apart + "/session_auto.toml");
  const std::string run_auto = dir.file("run_auto");
  r = RunKinetrace("run " + Quote(apart + "/session_auto.toml") + " --out " + Quote(run_auto) +
                   " --threads 2 --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  EXPECT_TRUE(fs::exists(run_auto + "/sync.json"));
  // The report plots the agreement curves and names each camera's timing.
  const std::string html = kt::ReadFileToString(run_auto + "/report.html");
  EXPECT_NE(html.find("sync_agreement"), std::string::npos);
  EXPECT_NE(html.find("Synchronised from the footage: cam_1 synced, frame_offset -24"),
            std::string::npos);
  const nlohmann::json state = ReadJson(run_auto + "/run.json");
  ASSERT_TRUE(state.contains("sync")) << state.dump();
  for (std::size_t c = 0; c < 4; ++c) {
    EXPECT_EQ(state["sync"][c]["frame_offset"].get<int>(), s.cameras[c].frame_offset);
  }
  EXPECT_EQ(ReadJson(run_auto + "/diagnosis.json")["overall"], "random");
  long n_auto = 0;
  EXPECT_NEAR(LandmarkRmse(apart, run_auto, &n_auto), rmse_synced, 1e-9);
  // Without the sync the same footage is no good: the decision stage finds it systematic, and the
  // reconstruction warns that the cameras look unsynchronised, naming each late camera and the
  // fix; the synchronised session gets no such warning.
  r = RunKinetrace("run " + Quote(apart + "/session.toml") + " --out " +
                   Quote(dir.file("run_apart")) + " --to diagnose --threads 2");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  EXPECT_EQ(ReadJson(dir.file("run_apart") + "/diagnosis.json")["overall"], "systematic");
  const nlohmann::json warned = ReadJson(dir.file("run_apart") + "/reconstruct.json")["warnings"];
  for (const char* cam : {"cam_1", "cam_2", "cam_3"}) {
    bool named = false;
    for (const auto& w : warned) {
      const std::string text = w.get<std::string>();
      named |= text.find(std::string("camera '") + cam + "'") != std::string::npos &&
               text.find("look unsynchronised — run kinetrace sync") != std::string::npos;
    }
    EXPECT_TRUE(named) << cam << ": " << warned.dump();
  }
  EXPECT_NE(r.all.find("look unsynchronised"), std::string::npos) << r.all;
  for (const auto& w : ReadJson(dir.file("run_synced") + "/reconstruct.json")["warnings"]) {
    EXPECT_EQ(w.get<std::string>().find("unsynchronised"), std::string::npos) << w;
  }
}

TEST(SyncCli, ASessionWithoutCalibrationIsRefusedNamingTheOption) {
  TempDir dir;
  std::ofstream(dir.file("session.toml"))
      << "[session]\nname = \"x\"\nfps = 60.0\n\n[[camera]]\nname = \"cam_0\"\ntrial = \"a.mkv\"\n"
         "\n[markers]\ntag_size = 0.06\ntags = [ { id = 0, segment = \"pelvis\" } ]\n";
  const auto r = RunKinetrace("sync " + Quote(dir.file("session.toml")));
  EXPECT_EQ(r.exit_code, 2) << r.all;
  EXPECT_NE(r.all.find("--calibration"), std::string::npos) << r.all;
}

}  // namespace
