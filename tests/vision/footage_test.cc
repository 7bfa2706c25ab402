#include "kinetrace/vision/footage.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "kinetrace/core/error.h"
#include "test_support.h"

namespace kt::vision {
namespace {

Frame Pattern(int w, int h, int k) {
  Frame f;
  f.width = w;
  f.height = h;
  f.pixels.resize(w * h);
  for (int i = 0; i < w * h; ++i) f.pixels[i] = static_cast<std::uint8_t>((i * 7 + k * 13) % 251);
  return f;
}

class FootageRoundTrip : public ::testing::TestWithParam<FootageFormat> {};

TEST_P(FootageRoundTrip, WriteThenRead) {
  kt::testing::TempDir dir;
  const std::string path = FootagePath((dir.path() / "cam_0").string(), GetParam());
  {
    FrameWriter w(path, GetParam(), 64, 48, 60.0);
    for (int k = 0; k < 5; ++k) w.Write(Pattern(64, 48, k));
    EXPECT_FALSE(std::filesystem::exists(path));  // not under the final name before Close
    w.Close();
  }
  ASSERT_TRUE(std::filesystem::exists(path));
  FrameReader r(path);
  EXPECT_EQ(r.reads_packets(), GetParam() == FootageFormat::kRaw);
  EXPECT_EQ(r.width(), 64);
  EXPECT_EQ(r.height(), 48);
  Frame f;
  int n = 0;
  while (r.Next(&f)) {
    const Frame expect = Pattern(64, 48, n);
    if (GetParam() != FootageFormat::kMp4) {
      EXPECT_EQ(f.pixels, expect.pixels) << "frame " << n;  // lossless
    }
    ++n;
  }
  EXPECT_EQ(n, 5);
  r.SeekTo(3);
  ASSERT_TRUE(r.Next(&f));
  if (GetParam() != FootageFormat::kMp4) {
    EXPECT_EQ(f.pixels, Pattern(64, 48, 3).pixels);
  }
}

INSTANTIATE_TEST_SUITE_P(Formats, FootageRoundTrip,
                         ::testing::Values(FootageFormat::kRaw, FootageFormat::kFfv1,
                                           FootageFormat::kMp4, FootageFormat::kPng));

TEST(Footage, AbandonedWriterLeavesNothing) {
  kt::testing::TempDir dir;
  const std::string path = (dir.path() / "x.mkv").string();
  {
    FrameWriter w(path, FootageFormat::kFfv1, 32, 32, 30.0);
    w.Write(Pattern(32, 32, 0));
    EXPECT_THROW(w.Write(Pattern(16, 32, 0)), kt::Error);
  }
  EXPECT_TRUE(std::filesystem::is_empty(dir.path()));
}

TEST(Footage, BadInputs) {
  kt::testing::TempDir dir;
  EXPECT_THROW(FrameReader((dir.path() / "none.mkv").string()), kt::Error);
  EXPECT_THROW(FrameReader(dir.path().string()), kt::Error);  // empty folder
  const std::string junk = (dir.path() / "junk.mkv").string();
  FILE* f = std::fopen(junk.c_str(), "wb");
  std::fputs("not a video", f);
  std::fclose(f);
  EXPECT_THROW(FrameReader{junk}, kt::Error);
  EXPECT_THROW(ParseFootageFormat("gif"), kt::Error);
}

}  // namespace
}  // namespace kt::vision
