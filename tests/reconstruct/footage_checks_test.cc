// ReconstructSession checks every camera's footage on its decode pass: a short, truncated,
// black or repeated camera, or a frame_offset far outside the footage, is an error naming the
// camera; weaker footage gives warnings in the summary. Tiny footage (64×48) written in the test.
#include <gtest/gtest.h>

#include <filesystem>
#include <functional>

#include "kinetrace/core/error.h"
#include "kinetrace/core/rig.h"
#include "kinetrace/core/session.h"
#include "kinetrace/reconstruct/reconstruction.h"
#include "kinetrace/vision/footage.h"
#include "test_support.h"

namespace kt::reconstruct {
namespace {

namespace fs = std::filesystem;
constexpr int kW = 64, kH = 48;

// `frames` frames of pseudo-random grey levels (constant(k): frame k all black), raw MKV.
std::string WriteFootage(const std::string& stem, int frames,
                         const std::function<bool(int)>& constant = {}) {
  const std::string path = vision::FootagePath(stem, vision::FootageFormat::kRaw);
  vision::FrameWriter w(path, vision::FootageFormat::kRaw, kW, kH, 60.0);
  std::uint32_t s = 12345u + static_cast<std::uint32_t>(std::hash<std::string>{}(stem)&0xffff);
  std::vector<std::uint8_t> pixels(kW * kH);
  for (int k = 0; k < frames; ++k) {
    for (auto& p : pixels) {
      s = s * 1664525u + 1013904223u;
      p = constant && constant(k) ? 0 : static_cast<std::uint8_t>(s >> 24);
    }
    w.Write(pixels.data(), kW, kH);
  }
  w.Close();
  return path;
}

class ReconstructFootageChecks : public ::testing::Test {
 protected:
  void SetUp() override {
    session_.path = dir_.file("session.toml");
    session_.fps = 60.0;
    session_.tag_size_m = 0.08;
    session_.landmarks = "centre";
    session_.tags = {{0, "pelvis"}};
    std::vector<Camera> cameras;
    for (int c = 0; c < 3; ++c) {
      const std::string name = "cam_" + std::to_string(c);
      session_.cameras.push_back({name, WriteFootage(dir_.file(name), 60), "", 0, 0.0, ""});
      cameras.emplace_back(name, kW, kH, 60.0, 60.0, 31.5, 23.5, 0.0,
                           DistortionModel::kRadialTangential, std::vector<double>(5, 0.0),
                           Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.1 * c, 0, 0));
    }
    rig_ = Rig(cameras);
    options_.threads = 2;
  }

  // The kBadInput message of reconstructing the session.
  std::string Error() {
    try {
      ReconstructSession(session_, rig_, options_);
    } catch (const kt::Error& e) {
      EXPECT_EQ(e.kind(), kt::Error::Kind::kBadInput) << e.what();
      return e.what();
    }
    ADD_FAILURE() << "no error";
    return {};
  }

  kt::testing::TempDir dir_;
  Session session_;
  Rig rig_;
  ReconstructOptions options_;
};

TEST_F(ReconstructFootageChecks, GoodFootageIsReportedPerCamera) {
  session_.cameras[2].trial =
      WriteFootage(dir_.file("some_black"), 60, [](int k) { return k < 5; });
  const ReconstructionResult r = ReconstructSession(session_, rig_, options_);
  ASSERT_EQ(r.summary.footage.size(), 3u);
  EXPECT_EQ(r.summary.footage[0].camera, "cam_0");
  EXPECT_EQ(r.summary.footage[0].frames, 60);
  EXPECT_EQ(r.summary.footage[0].constant_frames, 0);
  EXPECT_EQ(r.summary.footage[2].constant_frames, 5);
  ASSERT_EQ(r.summary.warnings.size(), 1u);
  EXPECT_EQ(r.summary.warnings[0], "cam_2: 5 of 60 frames are black/constant");
  EXPECT_EQ(r.landmarks.num_frames(), 60u);
}

TEST_F(ReconstructFootageChecks, ShortCameraIsAnErrorNamingBothCounts) {
  for (int frames : {30, 1}) {
    session_.cameras[1].trial = WriteFootage(dir_.file("short" + std::to_string(frames)), frames);
    const std::string m = Error();
    EXPECT_NE(m.find("cam_1: " + std::to_string(frames) + " frames but cam_0 has 60"),
              std::string::npos)
        << m;
  }
}

TEST_F(ReconstructFootageChecks, TruncatedVideoIsAnError) {
  const std::string& path = session_.cameras[2].trial;
  fs::resize_file(path, fs::file_size(path) * 2 / 3);
  const std::string m = Error();
  EXPECT_NE(m.find("cam_2: decoding stopped at frame"), std::string::npos) << m;
  EXPECT_NE(m.find(path), std::string::npos) << m;
}

TEST_F(ReconstructFootageChecks, AllBlackCameraIsAnError) {
  session_.cameras[2].trial = WriteFootage(dir_.file("black"), 60, [](int) { return true; });
  const std::string m = Error();
  EXPECT_NE(m.find("cam_2: every frame is black/constant"), std::string::npos) << m;
}

TEST_F(ReconstructFootageChecks, SameVideoForTwoCamerasIsAnError) {
  session_.cameras[2].trial = session_.cameras[0].trial;
  std::string m = Error();
  EXPECT_NE(m.find("cam_0 and cam_2 are given the same footage"), std::string::npos) << m;
  fs::copy_file(session_.cameras[0].trial, dir_.file("copy.mkv"));
  session_.cameras[2].trial = dir_.file("copy.mkv");
  m = Error();
  EXPECT_NE(m.find("cam_0 and cam_2 show identical frames"), std::string::npos) << m;
}

TEST_F(ReconstructFootageChecks, FrameOffsetFarOutIsAnErrorNamingTheCamera) {
  session_.cameras[1].frame_offset = -1000;
  std::string m = Error();
  EXPECT_NE(m.find("camera 'cam_1': frame_offset -1000 is beyond its 60 trial frames"),
            std::string::npos)
      << m;
  // Within the footage, but fewer than half of the frames overlap the other cameras'.
  session_.cameras[1].frame_offset = 40;
  m = Error();
  EXPECT_NE(m.find("camera 'cam_1': frame_offset 40 leaves 20 of its 60 frames overlapping"),
            std::string::npos)
      << m;
  session_.cameras[1].frame_offset = -25;  // 35 of 60 overlap: accepted
  const ReconstructionResult r = ReconstructSession(session_, rig_, options_);
  EXPECT_EQ(r.landmarks.num_frames(), 85u);
}

}  // namespace
}  // namespace kt::reconstruct
