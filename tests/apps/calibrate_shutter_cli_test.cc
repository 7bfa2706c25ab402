// `kinetrace calibrate` on rendered webcam calibration stills (synth --realism webcam: 30 µs per
// row, 8 ms exposure, sensor noise, H.264 at 2 Mbit/s; the board waved through the volume and
// filmed at 5 fps): with the session's line delays the rig's bundle adjustment places each corner
// at its row's time with every frame's board motion and refines the intrinsics; the same footage
// calibrated as if its cameras had global shutters is checked to be worse, so the test sees what
// the shutter model brings.
#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "cli_support.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/session.h"
#include "test_support.h"

namespace {

using kt::testing::Quote;
using kt::testing::RunKinetrace;
using kt::testing::TempDir;

constexpr double kPi = 3.14159265358979323846;

// Worst error of a calibrated rig against the truth: principal point (px), and rotation (deg)
// of each camera relative to camera 0.
struct RigError {
  double principal_px = 0.0;
  double relative_rotation_deg = 0.0;
};

RigError Compare(const kt::Rig& rig, const kt::Rig& truth) {
  RigError e;
  const kt::Camera& c0 = rig.camera(0);
  const kt::Camera& t0 = truth.camera(c0.name());
  for (const kt::Camera& c : rig.cameras()) {
    const kt::Camera& t = truth.camera(c.name());
    e.principal_px = std::max(e.principal_px, std::hypot(c.cx() - t.cx(), c.cy() - t.cy()));
    const Eigen::Matrix3d r = c.rotation() * c0.rotation().transpose();
    const Eigen::Matrix3d rt = t.rotation() * t0.rotation().transpose();
    const double angle = Eigen::AngleAxisd(r * rt.transpose()).angle() * 180.0 / kPi;
    e.relative_rotation_deg = std::max(e.relative_rotation_deg, angle);
  }
  return e;
}

nlohmann::json ReadJson(const std::string& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

TEST(CalibrateShutterCli, WebcamStillsAreCalibratedWithTheirLineDelays) {
  TempDir tmp;
  const std::string s = tmp.file("s");
  const auto synth = RunKinetrace("synth --out " + Quote(s) +
                                  " --realism webcam --cameras 4 --resolution 960x540 "
                                  "--volume 1.5x1.5 --seconds 0.1 --calibration-seconds 24 "
                                  "--no-bodies --seed 3 --threads 2 --quiet");
  ASSERT_EQ(synth.exit_code, 0) << synth.all;
  const kt::Rig truth = kt::ReadCalibrationToml(s + "/calibration_true.toml");

  // The session's calibration file (the lab's) carries the cameras' line delays.
  const auto given = RunKinetrace("calibrate --session " + Quote(s + "/session.toml") + " --out " +
                                  Quote(tmp.file("given.toml")) + " --report " +
                                  Quote(tmp.file("given.json")) + " --threads 2 --quiet");
  ASSERT_EQ(given.exit_code, 0) << given.all;
  const nlohmann::json report = ReadJson(tmp.file("given.json"));
  EXPECT_TRUE(report["intrinsics_refined"].get<bool>());
  for (const auto& cam : report["cameras"]) {
    EXPECT_EQ(cam["line_delay_source"], "given") << cam["name"];
    EXPECT_NEAR(cam["line_delay_us"].get<double>(), 30.0, 1e-6);
    EXPECT_NE(cam["line_delay_note"].get<std::string>().find("board's motion"), std::string::npos)
        << cam["line_delay_note"];
  }
  // Intrinsics only: nothing to fit the board's motion with, but the given delay is kept.
  const auto intrinsics =
      RunKinetrace("calibrate --session " + Quote(s + "/session.toml") +
                   " --intrinsics-only --out " + Quote(tmp.file("intrinsics.toml")) + " --report " +
                   Quote(tmp.file("intrinsics.json")) + " --threads 2 --quiet");
  ASSERT_EQ(intrinsics.exit_code, 0) << intrinsics.all;
  const nlohmann::json intrinsics_report = ReadJson(tmp.file("intrinsics.json"));
  for (const auto& cam : intrinsics_report["cameras"]) {
    EXPECT_EQ(cam["line_delay_source"], "given") << cam["name"];
    EXPECT_NEAR(cam["line_delay_us"].get<double>(), 30.0, 1e-6);
    EXPECT_NE(cam["line_delay_note"].get<std::string>().find("not moved"), std::string::npos)
        << cam["line_delay_note"];
  }
  const kt::Rig intrinsics_rig = kt::ReadCalibrationToml(tmp.file("intrinsics.toml"));
  for (const kt::Camera& c : intrinsics_rig.cameras()) EXPECT_NEAR(c.line_delay_s(), 30e-6, 1e-12);

  const kt::Rig rig = kt::ReadCalibrationToml(tmp.file("given.toml"));
  for (const kt::Camera& c : rig.cameras()) EXPECT_NEAR(c.line_delay_s(), 30e-6, 1e-12);
  const RigError with = Compare(rig, truth);

  // The same footage with a calibration file that gives no line delays: global shutters.
  kt::Session session = kt::ReadSessionToml(s + "/session.toml");
  std::vector<kt::Camera> global = truth.cameras();
  for (kt::Camera& c : global) c.set_line_delay(0.0);
  kt::WriteCalibrationToml(tmp.file("global_claimed.toml"), kt::Rig(global));
  session.calibration_file = tmp.file("global_claimed.toml");
  kt::WriteSessionToml(session, s + "/session_global.toml");
  const auto ignored = RunKinetrace("calibrate --session " + Quote(s + "/session_global.toml") +
                                    " --out " + Quote(tmp.file("global.toml")) + " --report " +
                                    Quote(tmp.file("global.json")) + " --threads 2 --quiet");
  ASSERT_EQ(ignored.exit_code, 0) << ignored.all;
  EXPECT_FALSE(ReadJson(tmp.file("global.json"))["intrinsics_refined"].get<bool>());
  const RigError without = Compare(kt::ReadCalibrationToml(tmp.file("global.toml")), truth);

  std::printf(
      "[shutter stills] principal point %.2f px, relative rotation %.3f° with the line delays; "
      "%.2f px, %.3f° as global shutters\n",
      with.principal_px, with.relative_rotation_deg, without.principal_px,
      without.relative_rotation_deg);
  EXPECT_LT(with.principal_px, 5.0);
  EXPECT_LT(with.relative_rotation_deg, 0.3);
  EXPECT_LT(with.relative_rotation_deg, 0.5 * without.relative_rotation_deg);
  EXPECT_LT(with.principal_px, 0.5 * without.principal_px);
}

}  // namespace
