// `kinetrace sync --calibration-footage` and `[sync] auto` before the calibration: rendered
// calibration videos of cameras started apart (synth's calibration_start_offset_s and drift_ppm
// faults), timed from the board alone, against the scene's true timing; the calibration from the
// timed footage against the true rig, and the calibration without timing against it.
#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "cli_support.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/session.h"
#include "test_support.h"

namespace {

namespace fs = std::filesystem;
using kt::testing::Quote;
using kt::testing::RunKinetrace;
using kt::testing::TempDir;

constexpr double kPi = 3.14159265358979323846;
constexpr double kFps = 30.0;

// 4 cameras on a 120° arc, 960×540, 30 s of calibration video at 30 fps (the board waved through
// the volume, then up to each camera in turn, then laid on the floor), half a second of trial.
// Cameras see the board together only now and then (13–70 frames per pair).
constexpr int kCameras = 4;
const char* kSynthArgs =
    " --cameras 4 --resolution 960x540 --seconds 0.5 --calibration-fps 30 "
    "--calibration-seconds 30 --camera-arc 120 --format raw --seed 5 --threads 2 --quiet"
    " --fault camera=1,calibration_start_offset_s=0.77"
    " --fault camera=2,calibration_start_offset_s=-0.4137"
    " --fault camera=3,calibration_start_offset_s=1.9 --fault camera=3,drift_ppm=250";

double AngleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const double c = std::clamp(((a * b.transpose()).trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) * 180.0 / kPi;
}

// The largest rotation (°) and centre (mm) error of `rig`'s cameras against `truth`, both taken
// relative to camera 0.
void PoseErrors(const kt::Rig& rig, const kt::Rig& truth, double* rot_deg, double* pos_mm) {
  *rot_deg = *pos_mm = 0.0;
  const kt::Camera& e0 = rig.camera(0);
  const kt::Camera& t0 = truth.camera(0);
  for (std::size_t c = 1; c < truth.size(); ++c) {
    const kt::Camera& t = truth.camera(c);
    const kt::Camera& e = rig.camera(t.name());
    const Eigen::Matrix3d e_rel = e.rotation() * e0.rotation().transpose();
    const Eigen::Matrix3d t_rel = t.rotation() * t0.rotation().transpose();
    const Eigen::Vector3d e_centre = e0.rotation() * (e.Centre() - e0.Centre());
    const Eigen::Vector3d t_centre = t0.rotation() * (t.Centre() - t0.Centre());
    *rot_deg = std::max(*rot_deg, AngleDeg(e_rel, t_rel));
    *pos_mm = std::max(*pos_mm, 1000.0 * (e_centre - t_centre).norm());
  }
}

class CalibrationSyncCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = std::make_unique<TempDir>();
    session_ = dir_->file("apart");
    synth_ = RunKinetrace("synth --out " + Quote(session_) + kSynthArgs);
  }
  static void TearDownTestSuite() { dir_.reset(); }
  static std::unique_ptr<TempDir> dir_;
  static std::string session_;
  static kt::testing::RunResult synth_;
};
std::unique_ptr<TempDir> CalibrationSyncCli::dir_;
std::string CalibrationSyncCli::session_;
kt::testing::RunResult CalibrationSyncCli::synth_;

TEST_F(CalibrationSyncCli, TimedFromTheBoardThenCalibratedLikeSynchronousFootage) {
  ASSERT_EQ(synth_.exit_code, 0) << synth_.all;
  const std::string synced = session_ + "/synced.toml";
  auto r = RunKinetrace("sync " + Quote(session_ + "/session.toml") +
                        " --calibration-footage --out " + Quote(synced) + " --report " +
                        Quote(session_ + "/calibration_sync.json") + " --threads 2");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  std::printf("%s", r.all.c_str());

  // The calibration timing against the truth: camera c's calibration frame k is exposed at
  // start_c + k / (fps · rate_c) (on camera 0's calibration clock).
  const kt::Session s = kt::ReadSessionToml(synced);
  const nlohmann::json truth =
      nlohmann::json::parse(kt::ReadFileToString(session_ + "/truth/faults.json"));
  ASSERT_EQ(s.cameras.size(), static_cast<std::size_t>(kCameras));
  for (int c = 0; c < kCameras; ++c) {
    const kt::SessionCamera& sc = s.cameras[c];
    const double start_s = 1e-3 * truth["cameras"][c]["calibration_time_offset_ms"].get<double>();
    const double rate = truth["cameras"][c]["rate_ratio"].get<double>();
    SCOPED_TRACE(sc.name);
    EXPECT_EQ(s.cameras[c].frame_offset, 0);  // the trial keys are left alone
    double worst_ms = 0.0;
    for (const int k : {0, 300, 600, 840}) {
      const double got =
          (k / sc.rate_ratio - sc.calibration_frame_offset) / kFps + sc.calibration_time_offset_s;
      const double want = start_s + k / (kFps * rate);
      worst_ms = std::max(worst_ms, 1e3 * std::abs(got - want));
    }
    std::printf(
        "[calibration sync] %s: frame offset %d, time offset %.3f ms, rate %.6f (true "
        "start %.4f s, rate %.6f): worst exposure-time error %.3f ms\n",
        sc.name.c_str(), sc.calibration_frame_offset, 1e3 * sc.calibration_time_offset_s,
        sc.rate_ratio, start_s, rate, worst_ms);
    // The integer offset exact, the exposure times within 1 ms (a 30th of a frame; measured
    // ≤ 0.3 ms): pairing views 1 ms apart moves a board waved at 1 m/s by 1 mm.
    EXPECT_EQ(
        sc.calibration_frame_offset,
        static_cast<int>(std::lround(-start_s * kFps + kFps * (sc.calibration_time_offset_s))));
    EXPECT_LT(worst_ms, 1.0);
  }

  // Calibrated from the timed footage: the true rig within the synchronous footage's accuracy;
  // without the timing the views are paired at the wrong instants.
  const kt::Rig true_rig = kt::ReadCalibrationToml(session_ + "/calibration_true.toml");
  r = RunKinetrace("calibrate --session " + Quote(synced) + " --world-frame camera:0 --out " +
                   Quote(dir_->file("timed.toml")) + " --threads 2 -q");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  double rot = 0.0, pos = 0.0;
  PoseErrors(kt::ReadCalibrationToml(dir_->file("timed.toml")), true_rig, &rot, &pos);
  std::printf("[calibration sync] timed: worst rotation error %.4f°, centre error %.2f mm\n", rot,
              pos);
  EXPECT_LT(rot, 0.1);
  EXPECT_LT(pos, 5.0);
  r = RunKinetrace("calibrate --session " + Quote(session_ + "/session.toml") +
                   " --world-frame camera:0 --out " + Quote(dir_->file("untimed.toml")) +
                   " --threads 2 -q");
  if (r.exit_code == 0) {
    double rot_u = 0.0, pos_u = 0.0;
    PoseErrors(kt::ReadCalibrationToml(dir_->file("untimed.toml")), true_rig, &rot_u, &pos_u);
    std::printf("[calibration sync] untimed: worst rotation error %.4f°, centre error %.2f mm\n",
                rot_u, pos_u);
    EXPECT_GT(pos_u, 5.0 * std::max(pos, 1.0));
  } else {
    // Or the bundle adjustment gives up on views paired at the wrong instants, saying so.
    std::printf("[calibration sync] untimed: %s", r.all.c_str());
    EXPECT_NE(r.all.find("sync --calibration-footage"), std::string::npos) << r.all;
    EXPECT_EQ(r.exit_code, 3) << r.all;
  }
}

TEST_F(CalibrationSyncCli, RunWithSyncAutoTimesTheCalibrationFootageFirst) {
  ASSERT_EQ(synth_.exit_code, 0) << synth_.all;
  // The session with [sync] auto and no calibration file: its world frame is the first frame in
  // which camera 0 shows the board on the floor, where the others' frames before the instant
  // still show it in the air.
  kt::Session s = kt::ReadSessionToml(session_ + "/session.toml");
  s.sync_auto = true;
  s.calibration_file.clear();
  const std::string path = session_ + "/auto.toml";
  kt::WriteSessionToml(s, path);
  const std::string out = dir_->file("run");
  auto r = RunKinetrace("run " + Quote(path) + " --out " + Quote(out) + " --threads 2 -q");
  // The half-second trial may be too short to time; the calibration stage ran in any case.
  ASSERT_TRUE(fs::exists(out + "/calibration_sync.json")) << r.all;
  const nlohmann::json j = nlohmann::json::parse(kt::ReadFileToString(out + "/run.json"));
  ASSERT_TRUE(j.contains("calibration_sync")) << j.dump(1);
  ASSERT_EQ(j["calibration_sync"].size(), static_cast<std::size_t>(kCameras));
  EXPECT_EQ(j["calibration_sync"][0]["status"], "reference");
  for (int c = 1; c < kCameras; ++c)
    EXPECT_EQ(j["calibration_sync"][c]["status"], "synced") << j.dump(1);
  const nlohmann::json rep =
      nlohmann::json::parse(kt::ReadFileToString(out + "/calibration_sync.json"));
  EXPECT_EQ(rep["cameras"][1]["frame_offset"], j["calibration_sync"][1]["frame_offset"]);
  // The calibration in the board's world frame: the rig against the truth.
  ASSERT_TRUE(fs::exists(out + "/calibration.toml"));
  double rot = 0.0, pos = 0.0;
  PoseErrors(kt::ReadCalibrationToml(out + "/calibration.toml"),
             kt::ReadCalibrationToml(session_ + "/calibration_true.toml"), &rot, &pos);
  std::printf(
      "[calibration sync] run, world frame %s: worst rotation error %.4f°, centre error "
      "%.2f mm\n",
      s.world_frame.c_str(), rot, pos);
  EXPECT_LT(rot, 0.1);
  EXPECT_LT(pos, 5.0);
}

TEST(CalibrationSyncCliInput, StillsAreRefusedNamingTheCamera) {
  TempDir dir;
  const std::string session = dir.file("stills");
  // The default calibration footage: stills at 5 fps.
  auto r = RunKinetrace("synth --out " + Quote(session) +
                        " --cameras 2 --resolution 320x240 --seconds 0.2 --calibration-seconds 1 "
                        "--format raw --no-bodies --threads 2 --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  const std::string out = dir.file("synced.toml");
  r = RunKinetrace("sync " + Quote(session + "/session.toml") + " --calibration-footage --out " +
                   Quote(out) + " -q");
  EXPECT_EQ(r.exit_code, 3) << r.all;
  EXPECT_NE(r.all.find("cam_0"), std::string::npos) << r.all;
  EXPECT_NE(r.all.find("15 fps"), std::string::npos) << r.all;
  EXPECT_FALSE(fs::exists(out));
  // --calibration-footage times the board footage before any calibration: no --calibration.
  r = RunKinetrace("sync " + Quote(session + "/session.toml") +
                   " --calibration-footage --calibration " +
                   Quote(session + "/calibration_true.toml") + " -q");
  EXPECT_EQ(r.exit_code, 2) << r.all;
}

}  // namespace
