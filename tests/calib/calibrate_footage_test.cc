// Unit tests of the footage-calibration entry point's small pieces: world-frame specs, option
// and session validation, the JSON report text. (The rendered end-to-end runs are in
// tests/apps/calibrate_cli_test.cc.)
#include "kinetrace/calib/calibrate_footage.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/vision/footage.h"
#include "test_support.h"

namespace kt::calib {
namespace {

TEST(FootageNamedAfterPaths, StemsOrFolderNamesElseNumbered) {
  kt::testing::TempDir dir;
  std::filesystem::create_directories(dir.file("left"));
  const auto named = kt::calib::FootageNamedAfterPaths({dir.file("left") + "/", "x/right.mkv"});
  ASSERT_EQ(named.size(), 2u);
  EXPECT_EQ(named[0].name, "left");
  EXPECT_EQ(named[0].path, dir.file("left") + "/");
  EXPECT_EQ(named[1].name, "right");
  // Two files with one stem: numbered in order.
  const auto numbered = kt::calib::FootageNamedAfterPaths({"a/cam.mkv", "b/cam.mkv", "c.mkv"});
  ASSERT_EQ(numbered.size(), 3u);
  EXPECT_EQ(numbered[0].name, "cam_0");
  EXPECT_EQ(numbered[2].name, "cam_2");
  EXPECT_EQ(numbered[1].path, "b/cam.mkv");
}

TEST(ParseWorldFrame, AcceptsBoardAndCameraSpecs) {
  const WorldFrameSpec b = ParseWorldFrame("board:51");
  EXPECT_EQ(b.kind, WorldFrameSpec::Kind::kBoard);
  EXPECT_EQ(b.index, 51);
  const WorldFrameSpec c = ParseWorldFrame("camera:0");
  EXPECT_EQ(c.kind, WorldFrameSpec::Kind::kCamera);
  EXPECT_EQ(c.index, 0);
  EXPECT_EQ(ToString(b), "board:51");
  EXPECT_EQ(ToString(ParseWorldFrame("camera:3")), "camera:3");
}

TEST(ParseWorldFrame, RejectsMalformedSpecs) {
  for (const char* bad : {"", "board", "board:", "board:-1", "board:1x", "camera:+1", "floor:0",
                          "Board:0", "camera: 1", "board:99999999999999999999"}) {
    try {
      ParseWorldFrame(bad);
      ADD_FAILURE() << "accepted '" << bad << "'";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), Error::Kind::kUsage) << bad;
      EXPECT_NE(std::string(e.what()).find("world frame"), std::string::npos) << e.what();
    }
  }
}

Error::Kind KindOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.kind();
  }
  return Error::Kind::kInternal;  // nothing thrown: never the expected kind below
}

TEST(CalibrateFootage, RejectsInvalidOptionsBeforeReading) {
  const Board board;
  // Paths that do not exist: the option checks come first.
  const std::vector<CameraFootage> two = {{"a", "/nonexistent/a.mkv"}, {"b", "/nonexistent/b"}};
  EXPECT_EQ(KindOf([&] { CalibrateFootage(board, {}); }), Error::Kind::kUsage);
  EXPECT_EQ(KindOf([&] {
              CalibrateFootage(board, {{"a", "x"}, {"a", "y"}});
            }),
            Error::Kind::kUsage);
  EXPECT_EQ(KindOf([&] { CalibrateFootage(board, {{"", "x"}}); }), Error::Kind::kUsage);
  CalibrateFootageOptions o;
  o.world_frame = WorldFrameSpec{WorldFrameSpec::Kind::kCamera, 2};
  EXPECT_EQ(KindOf([&] { CalibrateFootage(board, two, o); }), Error::Kind::kUsage);
  o = {};
  o.threads = -1;
  EXPECT_EQ(KindOf([&] { CalibrateFootage(board, two, o); }), Error::Kind::kUsage);
  // Valid options: now the missing footage is reported, naming the camera.
  try {
    CalibrateFootage(board, two);
    ADD_FAILURE() << "missing footage accepted";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.message()).rfind("camera a: ", 0), 0u) << e.what();
  }
}

TEST(CalibrateSession, NeedsABoardAndFootagePerCamera) {
  Session s;
  s.path = "/tmp/x/session.toml";
  s.cameras.push_back({"cam_0", "", "/tmp/x/cal0.mkv", 0, 0.0, ""});
  try {
    CalibrateSession(s);
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), Error::Kind::kBadInput);
    EXPECT_EQ(e.file(), s.path);
    EXPECT_NE(e.message().find("board"), std::string::npos) << e.what();
  }
  s.board_file = "/tmp/x/board.toml";
  s.cameras.push_back({"cam_1", "", "", 0, 0.0, ""});
  try {
    CalibrateSession(s);
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), Error::Kind::kBadInput);
    EXPECT_NE(e.message().find("camera cam_1 has no calibration footage"), std::string::npos)
        << e.what();
  }
  s.cameras.pop_back();
  s.world_frame = "floor";
  try {
    CalibrateSession(s);
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), Error::Kind::kBadInput);
    EXPECT_EQ(e.file(), s.path);
  }
}

TEST(CalibrationReport, WritesNullForNonFiniteAndEscapesStrings) {
  FootageCalibrationResult r;
  r.world_frame = ParseWorldFrame("board:7");
  r.rms_px = 0.125;
  CameraCalibrationReport cam;
  cam.name = "cam \"0\"\\";
  cam.intrinsics_rms_px = std::numeric_limits<double>::quiet_NaN();
  cam.focal_px = {1000.5, 1001.25};
  cam.verdict.Fail("too few views: 3 < 6");
  r.cameras.push_back(cam);
  r.verdict.Fail("cam: too few views: 3 < 6");
  const std::string json = SerializeCalibrationReport(r);
  const nlohmann::json j = nlohmann::json::parse(json);
  EXPECT_EQ(j["world_frame"], "board:7") << json;
  EXPECT_EQ(j["intrinsics_only"], true) << json;
  EXPECT_EQ(j["rms_px"], 0.125) << json;
  ASSERT_EQ(j["cameras"].size(), 1u) << json;
  const nlohmann::json& c = j["cameras"][0];
  EXPECT_EQ(c["name"], "cam \"0\"\\") << json;
  EXPECT_NE(json.find("\"cam \\\"0\\\"\\\\\""), std::string::npos) << json;  // escaped
  EXPECT_TRUE(c["intrinsics_rms_px"].is_null()) << json;
  EXPECT_EQ(c["focal_px"], nlohmann::json::array({1000.5, 1001.25})) << json;
  EXPECT_EQ(c["verdict"]["ok"], false) << json;
  EXPECT_EQ(c["verdict"]["reasons"], nlohmann::json::array({"too few views: 3 < 6"})) << json;
  EXPECT_EQ(json.find("nan"), std::string::npos) << json;
}

// `frames` frames of pseudo-random grey levels (no board), 64×48 raw MKV.
std::string NoiseFootage(const std::string& stem, int frames, std::uint32_t seed) {
  const std::string path = vision::FootagePath(stem, vision::FootageFormat::kRaw);
  vision::FrameWriter w(path, vision::FootageFormat::kRaw, 64, 48, 60.0);
  std::vector<std::uint8_t> pixels(64 * 48);
  for (int k = 0; k < frames; ++k) {
    for (auto& p : pixels) {
      seed = seed * 1664525u + 1013904223u;
      p = static_cast<std::uint8_t>(seed >> 24);
    }
    w.Write(pixels.data(), 64, 48);
  }
  w.Close();
  return path;
}

// The footage is checked before the board: the same video for two cameras, or a camera with
// half the frames of the others, is an error naming the cameras.
TEST(CalibrateFootage, RejectsDuplicateAndShortFootage) {
  kt::testing::TempDir dir;
  const Board board;
  const std::string a = NoiseFootage(dir.file("a"), 6, 1), b = NoiseFootage(dir.file("b"), 6, 2);
  std::filesystem::copy_file(a, dir.file("a_copy.mkv"));
  CalibrateFootageOptions o;
  o.threads = 2;
  auto message = [&](const std::vector<CameraFootage>& footage) {
    try {
      CalibrateFootage(board, footage, o);
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), Error::Kind::kBadInput) << e.what();
      return std::string(e.what());
    }
    ADD_FAILURE() << "no error";
    return std::string();
  };
  std::string m = message({{"cam_0", a}, {"cam_1", b}, {"cam_2", a}});
  EXPECT_NE(m.find("cam_0 and cam_2 are given the same footage"), std::string::npos) << m;
  m = message({{"cam_0", a}, {"cam_1", dir.file("a_copy.mkv")}, {"cam_2", b}});
  EXPECT_NE(m.find("cam_0 and cam_1 show identical frames"), std::string::npos) << m;
  m = message({{"cam_0", a}, {"cam_1", NoiseFootage(dir.file("short"), 3, 3)}});
  EXPECT_NE(m.find("cam_1: 3 frames but cam_0 has 6"), std::string::npos) << m;
  // Distinct footage of one length gets past the footage checks (to the board search).
  m = message({{"cam_0", a}, {"cam_1", b}});
  EXPECT_NE(m.find("no board found"), std::string::npos) << m;
}

}  // namespace
}  // namespace kt::calib
