#include "kinetrace/core/session.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "kinetrace/core/error.h"
#include "test_support.h"

namespace kt {
namespace {

constexpr const char* kExample = R"(
[session]
name = "walk01"
fps = 60.0
length_unit = "mm"

[calibration]
file = "calibration_claimed.toml"
board = "board.toml"
world_frame = "board:0"
frame_step = 12

[[camera]]
name = "cam_0"
trial = "trial/cam_0.avi"
calibration = "calibration/cam_0.avi"

[[camera]]
name = "cam_1"
trial = "/data/lab/cam_1"
frame_offset = -2
time_offset_ms = 1.5

[markers]
family = "tag36h11"
tag_size = 60
tags = [ { id = 0, segment = "pelvis" }, { id = 7, segment = "femur_r" } ]

[model]
builtin = "lower_body"
height = 1.8

[smoothing]
mode = "variance"
m = 2
min_bridge_run = 5

[reconstruct]
track_tags = true

[diagnose]
fix = true
)";

TEST(Session, ParsesTheDocumentedExample) {
  const Session s = ParseSessionToml(kExample, "/lab/s1/session.toml");
  EXPECT_EQ(s.name, "walk01");
  EXPECT_DOUBLE_EQ(s.fps, 60.0);
  EXPECT_EQ(s.calibration_file, "/lab/s1/calibration_claimed.toml");
  EXPECT_EQ(s.world_frame, "board:0");
  EXPECT_EQ(s.calibration_frame_step, 12);
  EXPECT_EQ(ParseSessionToml("[session]\nfps = 60\n[[camera]]\nname = \"a\"\n", "s.toml")
                .calibration_frame_step,
            1);  // the default
  ASSERT_EQ(s.cameras.size(), 2u);
  EXPECT_EQ(s.cameras[0].trial, "/lab/s1/trial/cam_0.avi");
  EXPECT_EQ(s.cameras[0].calibration, "/lab/s1/calibration/cam_0.avi");
  EXPECT_EQ(s.cameras[1].trial, "/data/lab/cam_1");
  EXPECT_EQ(s.cameras[1].frame_offset, -2);
  EXPECT_DOUBLE_EQ(s.cameras[1].time_offset_s, 0.0015);
  EXPECT_DOUBLE_EQ(s.tag_size_m, 0.06);  // 60 mm
  EXPECT_EQ(s.SegmentOfTag(7), "femur_r");
  EXPECT_EQ(s.SegmentOfTag(3), "");
  EXPECT_EQ(s.model_builtin, "lower_body");
  EXPECT_DOUBLE_EQ(s.model_height_m, 1.8);
  EXPECT_EQ(s.smoothing_mode, "variance");
  EXPECT_EQ(s.smoothing_m, 2);
  EXPECT_EQ(s.smoothing_min_bridge_run, 5);
  EXPECT_EQ(ParseSessionToml("[session]\nfps = 60\n[[camera]]\nname = \"a\"\n", "s.toml")
                .smoothing_min_bridge_run,
            3);  // the default
  EXPECT_TRUE(s.diagnose_fix);
  EXPECT_FALSE(s.continue_on_systematic);
  EXPECT_TRUE(s.reconstruct_track_tags);
  EXPECT_TRUE(ParseSessionToml("[session]\nfps = 60\n[[camera]]\nname = \"a\"\n", "s.toml")
                  .reconstruct_track_tags);  // the default
  EXPECT_FALSE(
      ParseSessionToml(
          "[session]\nfps = 60\n[[camera]]\nname = \"a\"\n[reconstruct]\ntrack_tags = false\n",
          "s.toml")
          .reconstruct_track_tags);
}

TEST(Session, BentTags) {
  const std::string head = "[session]\nfps = 60\n[[camera]]\nname = \"a\"\n";
  EXPECT_FALSE(ParseSessionToml(kExample, "s.toml").reconstruct_bent_tags);  // the default
  EXPECT_FALSE(ParseSessionToml(head, "s.toml").reconstruct_bent_tags);
  EXPECT_FALSE(ParseSessionToml(head + "[reconstruct]\ntrack_tags = false\n", "s.toml")
                   .reconstruct_bent_tags);
  const Session bent = ParseSessionToml(head + "[reconstruct]\nbent_tags = true\n", "s.toml");
  EXPECT_TRUE(bent.reconstruct_bent_tags);
  EXPECT_TRUE(bent.reconstruct_track_tags);  // untouched
  EXPECT_FALSE(ParseSessionToml(head + "[reconstruct]\nbent_tags = false\n", "s.toml")
                   .reconstruct_bent_tags);
  try {
    ParseSessionToml(head + "[reconstruct]\nbent_tags = \"yes\"\n", "s.toml");
    ADD_FAILURE() << "accepted a string for bent_tags";
  } catch (const kt::Error& e) {
    const std::string m = e.what();
    EXPECT_EQ(e.kind(), kt::Error::Kind::kBadInput) << m;
    EXPECT_NE(m.find("s.toml"), std::string::npos) << m;
    EXPECT_NE(m.find("reconstruct.bent_tags must be true or false"), std::string::npos) << m;
  }
}

// The message of the kt::Error (kBadInput) that parsing `text` throws, "" when it does not.
std::string BadInputMessage(const std::string& text) {
  try {
    ParseSessionToml(text, "s.toml");
  } catch (const kt::Error& e) {
    EXPECT_EQ(e.kind(), kt::Error::Kind::kBadInput) << e.what();
    return e.what();
  }
  ADD_FAILURE() << "accepted:\n" << text;
  return "";
}

TEST(Session, RateRatioAndSync) {
  const std::string head = "[session]\nfps = 60\n[[camera]]\nname = \"a\"\n";
  const Session plain = ParseSessionToml(head, "s.toml");
  EXPECT_EQ(plain.cameras[0].rate_ratio, 1.0);
  EXPECT_FALSE(plain.sync_auto);
  EXPECT_EQ(plain.sync_max_offset_s, 10.0);
  const Session s = ParseSessionToml(
      head + "frame_offset = -3\nrate_ratio = 0.999\n[sync]\nauto = true\nmax_offset_s = 4\n",
      "s.toml");
  EXPECT_EQ(s.cameras[0].frame_offset, -3);
  EXPECT_EQ(s.cameras[0].rate_ratio, 0.999);
  EXPECT_TRUE(s.sync_auto);
  EXPECT_EQ(s.sync_max_offset_s, 4.0);
  std::string m = BadInputMessage(head + "rate_ratio = 1.2\n");
  EXPECT_NE(m.find("rate_ratio"), std::string::npos) << m;
  EXPECT_NE(m.find("0.95…1.05"), std::string::npos) << m;
  m = BadInputMessage(head + "rate_ratio = 0.999\ntimestamps = \"t.csv\"\n");
  EXPECT_NE(m.find("timestamps and rate_ratio exclude each other"), std::string::npos) << m;
  m = BadInputMessage(head + "[sync]\nmax_offset_s = -1\n");
  EXPECT_NE(m.find("sync.max_offset_s"), std::string::npos) << m;
  m = BadInputMessage(head + "[sync]\nauto = true\nwindow = 2\n");
  EXPECT_NE(m.find("window"), std::string::npos) << m;
  // Round trip through a file.
  kt::testing::TempDir dir;
  const std::string path = (dir.path() / "session.toml").string();
  WriteSessionToml(s, path);
  const Session t = ReadSessionToml(path);
  EXPECT_EQ(t.cameras[0].rate_ratio, 0.999);
  EXPECT_EQ(t.cameras[0].frame_offset, -3);
  EXPECT_TRUE(t.sync_auto);
  EXPECT_EQ(t.sync_max_offset_s, 4.0);
}

TEST(Session, BentTagsRoundTripThroughAFile) {
  kt::testing::TempDir dir;
  const std::string path = (dir.path() / "session.toml").string();
  Session s = ParseSessionToml(kExample, path);
  for (const bool bent : {true, false}) {
    s.reconstruct_bent_tags = bent;
    WriteSessionToml(s, path);
    const Session t = ReadSessionToml(path);
    EXPECT_EQ(t.reconstruct_bent_tags, bent);
    EXPECT_TRUE(t.reconstruct_track_tags);
  }
}

TEST(Session, RoundTripThroughAFile) {
  kt::testing::TempDir dir;
  const std::string path = (dir.path() / "session.toml").string();
  Session s = ParseSessionToml(kExample, path);
  WriteSessionToml(s, path);
  const Session t = ReadSessionToml(path);
  EXPECT_EQ(t.cameras[0].trial, s.cameras[0].trial);
  EXPECT_EQ(t.cameras[1].trial, "/data/lab/cam_1");
  EXPECT_EQ(t.cameras[1].frame_offset, -2);
  EXPECT_DOUBLE_EQ(t.cameras[1].time_offset_s, 0.0015);
  EXPECT_DOUBLE_EQ(t.tag_size_m, 0.06);
  EXPECT_EQ(t.tags.size(), 2u);
  EXPECT_EQ(t.smoothing_mode, "variance");
  EXPECT_EQ(t.smoothing_min_bridge_run, 5);
  EXPECT_TRUE(t.diagnose_fix);
  EXPECT_TRUE(t.reconstruct_track_tags);
  EXPECT_EQ(t.calibration_file, s.calibration_file);
  EXPECT_EQ(t.calibration_frame_step, 12);
}

TEST(Session, ErrorsNameFileAndLine) {
  auto fails = [](const std::string& text, const std::string& what) {
    try {
      ParseSessionToml(text, "s.toml");
      ADD_FAILURE() << "accepted: " << text;
    } catch (const kt::Error& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find("s.toml"), std::string::npos) << m;
      EXPECT_NE(m.find(what), std::string::npos) << m;
    }
  };
  fails("[session]\nfps = 60\n", "no [[camera]]");
  fails("[session]\n", "needs fps");
  fails("[session]\nfps = 60\n[[camera]]\nname = \"a\"\n[[camera]]\nname = \"a\"\n", "unique");
  fails("[session]\nfps = 60\nfsp = 3\n[[camera]]\nname = \"a\"\n", "unknown key 'fsp'");
  fails(
      "[session]\nfps = 60\n[[camera]]\nname = \"a\"\n[markers]\ntags = [{id = 1, segment = "
      "\"x\"}]\n",
      "tag_size is required");
  fails("[session]\nfps = 60\n[[camera]]\nname = \"a\"\n[smoothing]\nmode = \"magic\"\n",
        "unknown smoothing.mode");
  fails("[session]\nfps = 60\n[[camera]]\nname = \"a\"\n[smoothing]\nmin_bridge_run = 0\n",
        "smoothing.min_bridge_run must be");
  fails("[session]\nfps = 60\n[calibration]\nframe_step = 0\n[[camera]]\nname = \"a\"\n",
        "calibration.frame_step must be ≥ 1");
  fails("[session]\nfps = 60\n[[camera]]\nname = \"a\"\nframe_offset = 2\ntimestamps = \"t.csv\"\n",
        "timestamps and frame_offset exclude each other");
  fails("[session]\nfps = \"sixty\"\n[[camera]]\nname = \"a\"\n", "number");
  fails("[session]\nfps = 60\n[[camera]]\nname = \"a\"\n[reconstruct]\ntrack = true\n",
        "unknown key 'track'");
}

}  // namespace
}  // namespace kt
