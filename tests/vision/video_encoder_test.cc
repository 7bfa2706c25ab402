// FrameWriter's H.264 / H.265 footage at a chosen bitrate (libx264 / libx265 through libavcodec).
#include <gtest/gtest.h>
#ifdef __GLIBC__
#include <malloc.h>
#endif

#include <chrono>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/vision/footage.h"
#include "test_support.h"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
}

namespace kt::vision {
namespace {

namespace fs = std::filesystem;

constexpr int kWidth = 640, kHeight = 480, kFrames = 60;
constexpr double kFps = 30.0;

// A moving texture: random 8×8 blocks shifted right by 2 px per frame, plus a little noise.
std::vector<Frame> MovingTexture(int width, int height, int frames) {
  std::mt19937 rng(7);
  const int block = 8, cols = (width + 2 * frames) / block + 2, rows = height / block + 1;
  std::vector<std::uint8_t> blocks(static_cast<std::size_t>(cols) * rows);
  std::uniform_int_distribution<int> grey(30, 225);
  for (auto& b : blocks) b = static_cast<std::uint8_t>(grey(rng));
  std::uniform_int_distribution<int> noise(-3, 3);
  std::vector<Frame> out(frames);
  for (int k = 0; k < frames; ++k) {
    Frame& f = out[k];
    f.width = width;
    f.height = height;
    f.pixels.resize(static_cast<std::size_t>(width) * height);
    for (int y = 0; y < height; ++y) {
      for (int x = 0; x < width; ++x) {
        const int sx = x - 2 * k + 2 * frames;  // ≥ 0
        const int v = blocks[static_cast<std::size_t>(y / block) * cols + sx / block] + noise(rng);
        f.pixels[static_cast<std::size_t>(y) * width + x] =
            static_cast<std::uint8_t>(std::clamp(v, 0, 255));
      }
    }
  }
  return out;
}

const std::vector<Frame>& Source() {
  static const std::vector<Frame> frames = MovingTexture(kWidth, kHeight, kFrames);
  return frames;
}

void Encode(const std::string& path, const std::vector<Frame>& frames, double fps,
            const VideoEncoding& encoding) {
  FrameWriter w(path, FootageFormat::kMp4, frames[0].width, frames[0].height, fps, encoding);
  for (const Frame& f : frames) w.Write(f);
  w.Close();
}

std::vector<Frame> Decode(const std::string& path) {
  FrameReader r(path);
  std::vector<Frame> out;
  Frame f;
  while (r.Next(&f)) out.push_back(f);
  return out;
}

// Mean absolute error and PSNR (dB) of `decoded` against `source`, over all frames.
struct Fidelity {
  double mae = 0.0, psnr = 0.0;
};
Fidelity Compare(const std::vector<Frame>& source, const std::vector<Frame>& decoded) {
  double abs_sum = 0.0, sq_sum = 0.0;
  std::size_t n = 0;
  for (std::size_t k = 0; k < source.size() && k < decoded.size(); ++k) {
    for (std::size_t i = 0; i < source[k].pixels.size(); ++i) {
      const double d = double(decoded[k].pixels[i]) - double(source[k].pixels[i]);
      abs_sum += std::abs(d);
      sq_sum += d * d;
      ++n;
    }
  }
  return {abs_sum / n, 10.0 * std::log10(255.0 * 255.0 / (sq_sum / n))};
}

std::vector<char> Bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// The codec of the file's first video stream, as libavformat reads it.
AVCodecID StreamCodec(const std::string& path) {
  AVFormatContext* format = nullptr;
  if (avformat_open_input(&format, path.c_str(), nullptr, nullptr) < 0) return AV_CODEC_ID_NONE;
  AVCodecID id = AV_CODEC_ID_NONE;
  if (avformat_find_stream_info(format, nullptr) >= 0) {
    for (unsigned i = 0; i < format->nb_streams; ++i) {
      if (format->streams[i]->codecpar->codec_type == AVMEDIA_TYPE_VIDEO) {
        id = format->streams[i]->codecpar->codec_id;
        break;
      }
    }
  }
  avformat_close_input(&format);
  return id;
}

VideoEncoding At(VideoCodec codec, double bps) {
  VideoEncoding e;
  e.codec = codec;
  e.bitrate_bps = bps;
  return e;
}

TEST(VideoCodec, Names) {
  EXPECT_STREQ(ToString(VideoCodec::kH264), "h264");
  EXPECT_STREQ(ToString(VideoCodec::kH265), "h265");
  EXPECT_EQ(ParseVideoCodec("h264"), VideoCodec::kH264);
  EXPECT_EQ(ParseVideoCodec("h265"), VideoCodec::kH265);
  const std::string message =
      kt::testing::ErrorMessage([] { ParseVideoCodec("vp9"); }, Error::Kind::kUsage);
  EXPECT_NE(message.find("h264"), std::string::npos) << message;
  EXPECT_NE(message.find("h265"), std::string::npos) << message;
}

class VideoEncoderTest : public ::testing::TestWithParam<VideoCodec> {};

TEST_P(VideoEncoderTest, HitsTheBitrateAndDecodesBack) {
  kt::testing::TempDir dir;
  const std::vector<Frame>& source = Source();
  const double duration = kFrames / kFps;
  double size_at[3] = {}, mae_at[3] = {}, psnr_at[3] = {};
  const double rates[3] = {0.5e6, 2e6, 4e6};
  for (int i = 0; i < 3; ++i) {
    const std::string path = dir.file("clip_" + std::to_string(i) + ".mp4");
    Encode(path, source, kFps, At(GetParam(), rates[i]));
    EXPECT_FALSE(fs::exists(dir.file("clip_" + std::to_string(i) + ".partial.mp4")));
    EXPECT_EQ(StreamCodec(path),
              GetParam() == VideoCodec::kH264 ? AV_CODEC_ID_H264 : AV_CODEC_ID_HEVC);
    const std::vector<Frame> decoded = Decode(path);
    ASSERT_EQ(decoded.size(), static_cast<std::size_t>(kFrames));
    for (const Frame& f : decoded) {
      ASSERT_EQ(f.width, kWidth);
      ASSERT_EQ(f.height, kHeight);
    }
    size_at[i] = static_cast<double>(fs::file_size(path));
    const Fidelity fidelity = Compare(source, decoded);
    mae_at[i] = fidelity.mae;
    psnr_at[i] = fidelity.psnr;
    const double bps = size_at[i] * 8.0 / duration;
    std::printf("%s at %.1f Mbit/s: %.3f Mbit/s, MAE %.2f, PSNR %.1f dB\n", ToString(GetParam()),
                rates[i] / 1e6, bps / 1e6, fidelity.mae, fidelity.psnr);
    if (i == 1) {
      EXPECT_NEAR(bps, rates[i], 0.35 * rates[i]);
    }
  }
  EXPECT_LT(size_at[0], size_at[2]);
  EXPECT_GT(mae_at[0], mae_at[2]);
  EXPECT_GT(psnr_at[2], 25.0);
}

TEST_P(VideoEncoderTest, SameFramesGiveTheSameBytes) {
  kt::testing::TempDir dir;
  const std::vector<Frame> source(Source().begin(), Source().begin() + 12);
  Encode(dir.file("a.mp4"), source, kFps, At(GetParam(), 1e6));
  Encode(dir.file("b.mp4"), source, kFps, At(GetParam(), 1e6));
  const std::vector<char> a = Bytes(dir.file("a.mp4")), b = Bytes(dir.file("b.mp4"));
  ASSERT_GT(a.size(), 1000u);
  EXPECT_TRUE(a == b) << a.size() << " vs " << b.size() << " bytes";
}

#ifdef __GLIBC__
// Encoded twice, with the bytes that malloc hands out before they are written set to two
// different patterns (glibc's M_PERTURB): an encoder that reads memory it has not written gives
// different files (as libx264's macroblock-tree rate control did, so that one synth session
// differed from the next).
TEST_P(VideoEncoderTest, SameBytesWhateverTheHeapHeld) {
  kt::testing::TempDir dir;
  const std::vector<Frame> source = MovingTexture(960, 540, 8);
  std::vector<char> bytes[2];
  for (int run = 0; run < 2; ++run) {
    ASSERT_EQ(mallopt(M_PERTURB, run == 0 ? 0x11 : 0xEE), 1);
    const std::string file = dir.file("run" + std::to_string(run) + ".mp4");
    Encode(file, source, kFps, At(GetParam(), 2e6));
    mallopt(M_PERTURB, 0);
    bytes[run] = Bytes(file);
  }
  ASSERT_GT(bytes[0].size(), 1000u);
  EXPECT_TRUE(bytes[0] == bytes[1]) << bytes[0].size() << " vs " << bytes[1].size() << " bytes";
}
#endif

// A clip of fewer frames than the encoder's B-frame look-ahead, at 5 fps, after a longer clip in
// the same process (synth's calibration stills after its trial footage): libx265's B-frame
// timing then gave a decode time after the presentation time, and the mp4 muxer refused the
// packet.
TEST_P(VideoEncoderTest, AShortClipAfterALongOne) {
  kt::testing::TempDir dir;
  // A still, smooth room with a dark square crossing it, and sensor noise (the encoder then
  // places B-frames).
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 2.0);
  std::vector<Frame> source(60);
  for (int k = 0; k < 60; ++k) {
    Frame& f = source[k];
    f.width = 960;
    f.height = 540;
    f.pixels.resize(960 * 540);
    for (int y = 0; y < 540; ++y) {
      for (int x = 0; x < 960; ++x) {
        double v = 100.0 + 60.0 * std::sin(0.01 * x) * std::cos(0.013 * y);
        if (std::abs(x - 300 - 3 * k) < 40 && std::abs(y - 270) < 40) v = 20.0;
        f.pixels[static_cast<std::size_t>(y) * 960 + x] =
            static_cast<std::uint8_t>(std::clamp(v + noise(rng), 0.0, 255.0));
      }
    }
  }
  Encode(dir.file("long.mp4"), source, kFps, At(GetParam(), 15e6));
  const std::vector<Frame> two(source.begin() + 20, source.begin() + 22);
  Encode(dir.file("short.mp4"), two, 5.0, At(GetParam(), 15e6));
  EXPECT_EQ(Decode(dir.file("short.mp4")).size(), 2u);
}

TEST_P(VideoEncoderTest, NonIntegerFrameRate) {
  kt::testing::TempDir dir;
  const std::vector<Frame> source = MovingTexture(320, 240, 31);
  const std::string path = dir.file("ntsc.mp4");
  VideoEncoding encoding = At(GetParam(), 1e6);
  encoding.keyframe_interval = 10;
  Encode(path, source, 29.97, encoding);
  FrameReader r(path);
  EXPECT_NEAR(r.fps(), 29.97, 0.01);
  EXPECT_EQ(Decode(path).size(), source.size());
}

// Neither the encoder's banner and statistics nor the muxer's notes reach stderr, and a reader
// decoding meanwhile in the same thread counts none of them as its decoding errors.
TEST_P(VideoEncoderTest, EncodesQuietly) {
  kt::testing::TempDir dir;
  const std::vector<Frame> source(Source().begin(), Source().begin() + 8);
  Encode(dir.file("first.mp4"), source, kFps, At(GetParam(), 1e6));
  FrameReader reader(dir.file("first.mp4"));
  Frame f;
  ::testing::internal::CaptureStderr();
  {
    FrameWriter w(dir.file("second.mp4"), FootageFormat::kMp4, kWidth, kHeight, kFps,
                  At(GetParam(), 1e6));
    for (const Frame& s : source) {
      w.Write(s);
      ASSERT_TRUE(reader.Next(&f));
    }
    w.Close();
  }
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "");
  EXPECT_EQ(reader.decode_errors(), 0);
}

TEST_P(VideoEncoderTest, BadBitrateIsAUsageError) {
  kt::testing::TempDir dir;
  const std::string path = dir.file("clip.mp4");
  for (double bps : {1.0, -1e6, 1e10, std::nan("")}) {
    kt::testing::ErrorMessage(
        [&] { FrameWriter w(path, FootageFormat::kMp4, 64, 48, 30.0, At(GetParam(), bps)); },
        Error::Kind::kUsage);
  }
  EXPECT_FALSE(fs::exists(path));
  kt::testing::ErrorMessage(
      [&] { FrameWriter w(path, FootageFormat::kMp4, 65, 48, 30.0, At(GetParam(), 1e6)); },
      Error::Kind::kUsage);  // 4:2:0 needs an even size
}

TEST_P(VideoEncoderTest, UncreatableFileIsAnIoErrorNamingIt) {
  kt::testing::TempDir dir;
  std::ofstream(dir.file("plain")) << "a regular file";
  const std::string path = dir.file("plain/clip.mp4");
  const std::string message = kt::testing::ErrorMessage(
      [&] { FrameWriter w(path, FootageFormat::kMp4, 64, 48, 30.0, At(GetParam(), 1e6)); },
      Error::Kind::kIo);
  EXPECT_NE(message.find(path), std::string::npos) << message;
  EXPECT_FALSE(fs::exists(path));
  EXPECT_FALSE(fs::exists(dir.file("plain/clip.partial.mp4")));
}

TEST_P(VideoEncoderTest, AbandonedWriterLeavesNothing) {
  kt::testing::TempDir dir;
  {
    FrameWriter w(dir.file("clip.mp4"), FootageFormat::kMp4, kWidth, kHeight, kFps,
                  At(GetParam(), 1e6));
    for (int k = 0; k < 5; ++k) w.Write(Source()[k]);
  }
  EXPECT_TRUE(fs::is_empty(dir.path()));
}

INSTANTIATE_TEST_SUITE_P(Codecs, VideoEncoderTest,
                         ::testing::Values(VideoCodec::kH264, VideoCodec::kH265),
                         [](const ::testing::TestParamInfo<VideoCodec>& info) {
                           return std::string(ToString(info.param));
                         });

// 60 frames of 1280×720 H.265 (the slower codec; x265 preset "fast"), the realism presets' size:
// every frame decodes back at full size near the requested bitrate. (Its speed is measured in
// bench/footage_bench.cc, not asserted here: a loaded machine would fail a timed test.)
TEST(VideoEncoder, Encodes720pH265AtItsBitrate) {
  kt::testing::TempDir dir;
  const std::vector<Frame> source = MovingTexture(1280, 720, 60);
  const auto start = std::chrono::steady_clock::now();
  Encode(dir.file("hd.mp4"), source, 60.0, At(VideoCodec::kH265, 4e6));
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const std::vector<Frame> decoded = Decode(dir.file("hd.mp4"));
  ASSERT_EQ(decoded.size(), 60u);
  EXPECT_EQ(decoded[59].width, 1280);
  EXPECT_EQ(decoded[59].height, 720);
  const double bps = static_cast<double>(fs::file_size(dir.file("hd.mp4"))) * 8.0;  // over 1 s
  std::printf("h265: 60 frames of 1280×720 in %.2f s, %.2f Mbit/s\n", seconds, bps / 1e6);
  EXPECT_NEAR(bps, 4e6, 0.5 * 4e6);
  EXPECT_GT(Compare(source, decoded).psnr, 25.0);
}

}  // namespace
}  // namespace kt::vision
