// End-to-end tests of `kinetrace synth`: the session folder, its truth, determinism.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cli_support.h"
#include "kinetrace/calib/footage.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/session.h"
#include "test_support.h"

namespace {

namespace fs = std::filesystem;
using kt::testing::Quote;
using kt::testing::RunKinetrace;
using kt::testing::TempDir;

TEST(SynthCli, WritesACompleteSession) {
  TempDir dir;
  const std::string out = dir.file("s");
  const auto r = RunKinetrace("synth --out " + Quote(out) +
                              " --cameras 3 --resolution 320x240 --seconds 0.25 "
                              "--calibration-seconds 1 --fault camera=1,rotate_deg=0.3 --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  for (const char* f :
       {"session.toml", "board.toml", "calibration_true.toml", "calibration_claimed.toml",
        "trial/cam_0.mkv", "trial/cam_2.mkv", "calibration/cam_1.mkv", "truth/landmarks.c3d",
        "truth/derivatives.csv", "truth/coordinates.mot", "truth/projections.csv",
        "truth/faults.json", "truth/board_poses.csv"}) {
    EXPECT_TRUE(fs::exists(fs::path(out) / f)) << f;
  }
  const kt::Session s = kt::ReadSessionToml(out + "/session.toml");
  ASSERT_EQ(s.cameras.size(), 3u);
  EXPECT_DOUBLE_EQ(s.fps, 60.0);
  EXPECT_EQ(s.tags.size(), 24u);
  EXPECT_TRUE(fs::exists(s.cameras[2].trial));
  kt::calib::FrameReader video(s.cameras[0].trial);
  EXPECT_EQ(video.width(), 320);
  EXPECT_EQ(video.height(), 240);
  int frames = 0;
  kt::calib::Frame f;
  while (video.Next(&f)) ++frames;
  EXPECT_EQ(frames, 15);
  // The claimed calibration differs from the truth for camera 1 only.
  const kt::Rig truth = kt::ReadCalibrationToml(out + "/calibration_true.toml");
  const kt::Rig claimed = kt::ReadCalibrationToml(out + "/calibration_claimed.toml");
  EXPECT_EQ(truth.camera(0).rotation(), claimed.camera(0).rotation());
  EXPECT_NE(truth.camera(1).rotation(), claimed.camera(1).rotation());
  std::ifstream in(out + "/truth/faults.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  ASSERT_EQ(j["faults"].size(), 1u);
  EXPECT_EQ(j["faults"][0]["category"], "camera_pose");
  EXPECT_EQ(j["faults"][0]["camera"], "cam_1");
}

TEST(SynthCli, DeterministicForASeedWhateverTheThreads) {
  TempDir dir;
  const std::string args =
      " --cameras 2 --resolution 160x120 --seconds 0.1 --calibration-seconds 0.4 "
      "--fault camera=0,noise_px=0.5 --seed 7 --quiet --format png";
  ASSERT_EQ(RunKinetrace("synth --out " + Quote(dir.file("a")) + args + " --threads 1").exit_code,
            0);
  ASSERT_EQ(RunKinetrace("synth --out " + Quote(dir.file("b")) + args + " --threads 2").exit_code,
            0);
  for (const char* f :
       {"trial/cam_0/000003.png", "trial/cam_1/000005.png", "calibration/cam_1/000001.png",
        "truth/projections.csv", "truth/faults.json", "calibration_true.toml"}) {
    EXPECT_EQ(kt::ReadFileToString(dir.file("a") + "/" + f),
              kt::ReadFileToString(dir.file("b") + "/" + f))
        << f;
  }
  ASSERT_EQ(RunKinetrace("synth --out " + Quote(dir.file("c")) +
                         " --cameras 2 --resolution 160x120 "
                         "--seconds 0.1 --calibration-seconds 0.4 --fault camera=0,noise_px=0.5 "
                         "--seed 8 --quiet --format png")
                .exit_code,
            0);
  EXPECT_NE(kt::ReadFileToString(dir.file("a") + "/truth/faults.json"),
            kt::ReadFileToString(dir.file("c") + "/truth/faults.json"));
}

TEST(SynthCli, BadOptionsAreUsageErrors) {
  TempDir dir;
  EXPECT_EQ(RunKinetrace("synth --out " + Quote(dir.file("x")) + " --fault camera=9,noise_px=1")
                .exit_code,
            2);
  EXPECT_EQ(RunKinetrace("synth --out " + Quote(dir.file("x")) + " --fault wobble=1").exit_code, 2);
  EXPECT_EQ(RunKinetrace("synth --out " + Quote(dir.file("x")) + " --resolution 12").exit_code, 2);
}

}  // namespace
