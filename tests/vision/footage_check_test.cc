// The footage checks: truncated files, black/constant frames, duplicate footage, frame counts
// that disagree. Tiny footage (64×48, ≤ 60 frames) written in the test.
#include "kinetrace/vision/footage_check.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <thread>

#include "kinetrace/core/error.h"
#include "test_support.h"

namespace kt::vision {
namespace {

namespace fs = std::filesystem;

constexpr int kW = 64, kH = 48;

// Frame k of footage `seed`: pseudo-random grey levels (content), or all `level` when
// constant(k).
Frame MakeFrame(int k, const std::function<bool(int)>& constant, int level = 0,
                std::uint32_t seed = 0) {
  Frame f;
  f.width = kW;
  f.height = kH;
  f.pixels.resize(kW * kH);
  std::uint32_t s = 2654435761u * static_cast<std::uint32_t>(k + 1) + 40503u * seed;
  for (auto& p : f.pixels) {
    s = s * 1664525u + 1013904223u;
    p = constant && constant(k) ? static_cast<std::uint8_t>(level)
                                : static_cast<std::uint8_t>(s >> 24);
  }
  return f;
}

std::string Write(const std::string& stem, FootageFormat format, int frames,
                  const std::function<bool(int)>& constant = {}) {
  const std::string path = FootagePath(stem, format);
  FrameWriter w(path, format, kW, kH, 60.0);
  const auto seed = static_cast<std::uint32_t>(std::hash<std::string>{}(stem));
  for (int k = 0; k < frames; ++k) w.Write(MakeFrame(k, constant, 0, seed));
  w.Close();
  return path;
}

// Reads `path` to the end through an inspector, as the detection passes do.
FootageCheck Inspect(const std::string& camera, const std::string& path) {
  FrameReader reader(path);
  FootageInspector inspector(camera, reader);
  Frame f;
  while (reader.Next(&f)) inspector.Add(f);
  return inspector.Finish();
}

std::string BadInputMessage(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), Error::Kind::kBadInput) << e.what();
    return e.what();
  }
  ADD_FAILURE() << "no error";
  return {};
}

TEST(FootageCheck, CompleteFootagePasses) {
  kt::testing::TempDir dir;
  for (FootageFormat format : {FootageFormat::kRaw, FootageFormat::kMp4, FootageFormat::kPng}) {
    const std::string path = Write(dir.file(std::string("c_") + ToString(format)), format, 20);
    const FootageCheck c = Inspect("cam_0", path);
    EXPECT_EQ(c.frames, 20) << ToString(format);
    EXPECT_EQ(c.constant_frames, 0) << ToString(format);
    EXPECT_EQ(c.first_content_frame, 0);
    EXPECT_TRUE(c.warnings.empty()) << ToString(format) << ": " << c.warnings.front();
  }
}

// `path` with bytes overwritten at a few places in its middle half (the headers intact).
void Garble(const std::string& path) {
  std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
  const auto size = static_cast<std::streamoff>(fs::file_size(path));
  for (int i = 0; i < 24; ++i) {
    f.seekp(size / 4 + (size / 2) * i / 24);
    const char junk[3] = {'\x5a', '\xa5', '\x00'};
    f.write(junk, 3);
  }
}

// Reads `path` to the end; returns the decoding errors counted for it.
int DecodeErrorsOf(const std::string& path) {
  FrameReader reader(path);
  Frame f;
  while (reader.Next(&f)) {
  }
  return reader.decode_errors();
}

TEST(FootageCheck, DamagedVideoIsNamedByItsDecodingErrors) {
  kt::testing::TempDir dir;
  const std::string clean = Write(dir.file("clean"), FootageFormat::kMp4, 60);
  const std::string damaged = Write(dir.file("damaged"), FootageFormat::kMp4, 60);
  Garble(damaged);
  EXPECT_EQ(DecodeErrorsOf(clean), 0);
  // Both decoded at once, in two threads: the errors are the damaged video's only.
  int errors[2] = {-1, -1};
  std::thread a([&] { errors[0] = DecodeErrorsOf(clean); });
  std::thread b([&] { errors[1] = DecodeErrorsOf(damaged); });
  a.join();
  b.join();
  EXPECT_EQ(errors[0], 0);
  EXPECT_GT(errors[1], 0);
  // The footage check warns by camera (or, when frames were lost too, it is an error).
  try {
    const FootageCheck c = Inspect("cam_2", damaged);
    EXPECT_GT(c.decode_errors, 0);
    ASSERT_FALSE(c.warnings.empty());
    EXPECT_NE(c.warnings.back().find("cam_2: FFmpeg reported "), std::string::npos)
        << c.warnings.back();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("cam_2: decoding stopped"), std::string::npos) << e.what();
  }
}

TEST(FootageCheck, TruncatedVideoIsAnErrorNamingTheFrame) {
  kt::testing::TempDir dir;
  for (FootageFormat format : {FootageFormat::kRaw, FootageFormat::kFfv1}) {
    const std::string path = Write(dir.file(std::string("t_") + ToString(format)), format, 60);
    fs::resize_file(path, fs::file_size(path) / 2);
    const std::string m = BadInputMessage([&] { Inspect("cam_1", path); });
    EXPECT_NE(m.find("cam_1: decoding stopped at frame "), std::string::npos) << m;
    EXPECT_NE(m.find("reports 60 frames"), std::string::npos) << m;
    EXPECT_NE(m.find(path), std::string::npos) << m;
  }
}

TEST(FootageCheck, AllBlackCameraIsAnErrorSomeBlackFramesAWarning) {
  kt::testing::TempDir dir;
  const std::string black =
      Write(dir.file("black"), FootageFormat::kMp4, 12, [](int) { return true; });
  const std::string m = BadInputMessage([&] { Inspect("cam_2", black); });
  EXPECT_NE(m.find("cam_2: every frame is black/constant"), std::string::npos) << m;

  const std::string some =
      Write(dir.file("some"), FootageFormat::kRaw, 12, [](int k) { return k < 3 || k == 7; });
  const FootageCheck c = Inspect("cam_2", some);
  EXPECT_EQ(c.constant_frames, 4);
  EXPECT_EQ(c.first_content_frame, 3);
  ASSERT_EQ(c.warnings.size(), 1u);
  EXPECT_EQ(c.warnings[0], "cam_2: 4 of 12 frames are black/constant");
}

TEST(FootageCheck, ConstantFrameTestToleratesCompressionNoiseOnly) {
  Frame grey = MakeFrame(
      0, [](int) { return true; }, 128);
  for (std::size_t i = 0; i < grey.pixels.size(); i += 3) grey.pixels[i] += 2;  // codec noise
  EXPECT_TRUE(IsConstantFrame(grey));
  Frame dark = grey;  // a dim frame with content: a few brighter objects
  for (int r = 10; r < 30; ++r) {
    for (int c = 10; c < 30; ++c) dark.pixels[r * kW + c] = 160;
  }
  EXPECT_FALSE(IsConstantFrame(dark));
}

TEST(FootageCheck, SameFootageForTwoCamerasIsAnError) {
  kt::testing::TempDir dir;
  const std::string a = Write(dir.file("a"), FootageFormat::kRaw, 5);
  const std::string b = Write(dir.file("b"), FootageFormat::kRaw, 5);
  fs::copy_file(a, dir.file("a_copy.mkv"));
  // Identical leading black frames do not make two cameras the same.
  const std::string c = Write(dir.file("c"), FootageFormat::kRaw, 5, [](int k) { return k < 2; });
  const FootageCheck ca = Inspect("cam_0", a), cb = Inspect("cam_1", b), cc = Inspect("cam_2", c);
  EXPECT_NO_THROW(CheckDistinctFootage({ca, cb, cc}));
  FootageCheck same_path = Inspect("cam_1", dir.path().string() + "/./a.mkv");
  std::string m = BadInputMessage([&] { CheckDistinctFootage({ca, same_path}); });
  EXPECT_NE(m.find("cam_0 and cam_1 are given the same footage"), std::string::npos) << m;
  m = BadInputMessage([&] {
    CheckDistinctFootage({cb, ca, Inspect("cam_2", dir.file("a_copy.mkv"))});
  });
  EXPECT_NE(m.find("cam_0 and cam_2 show identical frames"), std::string::npos) << m;
}

TEST(FootageCheck, FrameCountsThatDisagreeAreAnErrorOrAWarning) {
  std::vector<FootageCheck> checks(3);
  for (int c = 0; c < 3; ++c) checks[c].camera = "cam_" + std::to_string(c);
  std::string m = BadInputMessage([&] { CheckFrameSpans({60, 30, 60}, &checks); });
  EXPECT_NE(m.find("cam_1: 30 frames but cam_0 has 60"), std::string::npos) << m;
  m = BadInputMessage([&] { CheckFrameSpans({60, 60, 1}, &checks); });
  EXPECT_NE(m.find("cam_2: 1 frames but cam_0 has 60"), std::string::npos) << m;
  CheckFrameSpans({60, 59, 50}, &checks);  // one frame short: rounding; 50: a warning
  EXPECT_TRUE(checks[0].warnings.empty());
  EXPECT_TRUE(checks[1].warnings.empty());
  ASSERT_EQ(checks[2].warnings.size(), 1u);
  EXPECT_EQ(checks[2].warnings[0], "cam_2: 50 frames, cam_0 60");
}

}  // namespace
}  // namespace kt::vision
