// End-to-end tests of `kinetrace synth`: the session folder, its truth, determinism.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "cli_support.h"
#include "kinetrace/calib/board.h"
#include "kinetrace/calib/detection.h"
#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/session.h"
#include "kinetrace/vision/footage.h"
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
  kt::vision::FrameReader video(s.cameras[0].trial);
  EXPECT_EQ(video.width(), 320);
  EXPECT_EQ(video.height(), 240);
  int frames = 0;
  kt::vision::Frame f;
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

// The session's world frame is one its own footage detects: the cameras that find the board in
// it, searched as calibrate searches a world frame (as is, else enlarged), are as many as synth
// says — all of them, or the k of its warning "detected by k of n cameras".
TEST(SynthCli, WorldFrameIsDetectedInItsOwnFootage) {
  TempDir dir;
  const std::string out = dir.file("s");
  const auto r = RunKinetrace("synth --out " + Quote(out) +
                              " --cameras 4 --seconds 0.05 --calibration-seconds 6 --no-bodies "
                              "--threads 2");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  const kt::Session s = kt::ReadSessionToml(out + "/session.toml");
  ASSERT_EQ(s.world_frame.rfind("board:", 0), 0u) << s.world_frame;
  EXPECT_NE(r.all.find("(world frame " + s.world_frame + ")"), std::string::npos) << r.all;
  const int frame = std::stoi(s.world_frame.substr(6));
  const kt::calib::Board board = kt::calib::ReadBoardToml(out + "/board.toml");
  int seen = 0;
  for (const kt::SessionCamera& cam : s.cameras) {
    kt::vision::FrameReader reader(cam.calibration);
    reader.SeekTo(frame);
    kt::vision::Frame f;
    ASSERT_TRUE(reader.Next(&f)) << cam.name;
    if (kt::calib::DetectBoard(board, f) ||
        kt::calib::DetectBoardEnlarged(board, f.pixels.data(), f.width, f.height, f.width)) {
      ++seen;
    }
  }
  const std::string said = "detected by ";
  const std::size_t at = r.all.find(said);
  const int expected = at == std::string::npos ? 4 : std::stoi(r.all.substr(at + said.size()));
  EXPECT_GE(seen, 1) << r.all;
  EXPECT_EQ(seen, expected) << r.all;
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

// The frames of one footage file or image folder.
std::vector<kt::vision::Frame> ReadFrames(const std::string& path) {
  kt::vision::FrameReader reader(path);
  std::vector<kt::vision::Frame> frames;
  kt::vision::Frame f;
  while (reader.Next(&f)) frames.push_back(f);
  return frames;
}

const char* const kSmall =
    " --resolution 160x120 --seconds 0.1 --calibration-seconds 0.4 --noise 0 --blur 0 --quiet";

TEST(SynthCli, PerCameraFrameRates) {
  TempDir dir;
  const std::string out = dir.file("s");
  const auto r =
      RunKinetrace("synth --out " + Quote(out) + " --cameras 3 --camera-fps 60,50,60" + kSmall);
  ASSERT_EQ(r.exit_code, 0) << r.all;
  // 0.1 s: 6 frames at 60 Hz, 5 at 50 Hz, each video at its camera's rate.
  EXPECT_EQ(ReadFrames(out + "/trial/cam_0.mkv").size(), 6u);
  EXPECT_EQ(ReadFrames(out + "/trial/cam_1.mkv").size(), 5u);
  EXPECT_EQ(ReadFrames(out + "/trial/cam_2.mkv").size(), 6u);
  EXPECT_NEAR(kt::vision::FrameReader(out + "/trial/cam_1.mkv").fps(), 50.0, 1e-6);
  EXPECT_NEAR(kt::vision::FrameReader(out + "/trial/cam_0.mkv").fps(), 60.0, 1e-6);
  std::ifstream in(out + "/truth/faults.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_DOUBLE_EQ(j["fps"].get<double>(), 60.0);
  EXPECT_DOUBLE_EQ(j["cameras"][1]["fps"].get<double>(), 50.0);
  EXPECT_EQ(j["cameras"][1]["frames"].get<int>(), 5);
  EXPECT_DOUBLE_EQ(j["cameras"][2]["fps"].get<double>(), 60.0);
  // projections.csv: camera 1 rows only for its frames 0…4.
  std::ifstream csv(out + "/truth/projections.csv");
  std::string line;
  std::getline(csv, line);
  int max_frame[3] = {-1, -1, -1};
  while (std::getline(csv, line)) {
    const int frame = std::stoi(line.substr(0, line.find(',')));
    const std::string cam = line.substr(line.find(',') + 1, 5);
    const int c = cam[4] - '0';
    max_frame[c] = std::max(max_frame[c], frame);
  }
  EXPECT_EQ(max_frame[0], 5);
  EXPECT_EQ(max_frame[1], 4);
  EXPECT_EQ(max_frame[2], 5);
  // One positive rate per camera.
  EXPECT_EQ(RunKinetrace("synth --out " + Quote(dir.file("x")) +
                         " --cameras 3 --camera-fps 60,50 --no-footage --quiet")
                .exit_code,
            2);
  EXPECT_EQ(RunKinetrace("synth --out " + Quote(dir.file("x")) +
                         " --cameras 2 --camera-fps 60,fast --no-footage --quiet")
                .exit_code,
            2);
}

// The fraction of the pixels of `f` equal to `value`.
double FractionEqual(const kt::vision::Frame& f, int value) {
  return static_cast<double>(std::count(f.pixels.begin(), f.pixels.end(), value)) /
         static_cast<double>(f.pixels.size());
}

TEST(SynthCli, TexturedBackgroundBehindTheSubject) {
  TempDir dir;
  const std::string args = std::string(" --cameras 2 --format png") + kSmall;
  ASSERT_EQ(RunKinetrace("synth --out " + Quote(dir.file("plain")) + args).exit_code, 0);
  ASSERT_EQ(RunKinetrace("synth --out " + Quote(dir.file("tex")) + args + " --background textured")
                .exit_code,
            0);
  for (const char* stem : {"trial/cam_0", "trial/cam_1", "calibration/cam_0"}) {
    const auto plain = ReadFrames(dir.file("plain") + "/" + stem);
    const auto tex = ReadFrames(dir.file("tex") + "/" + stem);
    ASSERT_FALSE(plain.empty());
    ASSERT_EQ(plain.size(), tex.size());
    // Plain: most of the image is the background grey (180 DN, no noise); textured: walls of
    // random blocks fill the upper part of the view.
    EXPECT_GT(FractionEqual(plain[0], 180), 0.5) << stem;
    EXPECT_LT(FractionEqual(tex[0], 180), 0.2) << stem;
    std::set<int> values(tex[0].pixels.begin(), tex[0].pixels.begin() + 160 * 40);
    EXPECT_GT(values.size(), 30u) << stem;
  }
  // The backdrop changes the pictures only, not the truth: every landmark stays above the floor.
  const kt::MarkerTrajectories& traj = kt::ReadC3d(dir.file("tex") + "/truth/landmarks.c3d").data;
  for (std::size_t f = 0; f < traj.num_frames(); ++f) {
    for (std::size_t m = 0; m < traj.num_markers(); ++m) {
      EXPECT_GT(traj.position(f, m).y(), 0.0);
    }
  }
  EXPECT_EQ(kt::ReadFileToString(dir.file("plain") + "/truth/projections.csv"),
            kt::ReadFileToString(dir.file("tex") + "/truth/projections.csv"));
}

TEST(SynthCli, SupersamplingAndExposure) {
  TempDir dir;
  const std::string args = std::string(" --cameras 1 --format png") + kSmall;
  ASSERT_EQ(
      RunKinetrace("synth --out " + Quote(dir.file("ss1")) + args + " --supersampling 1").exit_code,
      0);
  ASSERT_EQ(RunKinetrace("synth --out " + Quote(dir.file("ss4")) + args).exit_code, 0);
  ASSERT_EQ(
      RunKinetrace("synth --out " + Quote(dir.file("blur")) + args + " --exposure-ms 12").exit_code,
      0);
  // One sample per pixel: every pixel is a pure texture value (tag black 30 / white 230,
  // background 180, segment bodies 78/86/94/102); 4×4 samples mix them along edges.
  const std::set<int> pure = {30, 230, 180, 78, 86, 94, 102};
  auto mixed = [&](const kt::vision::Frame& f) {
    int n = 0;
    for (const std::uint8_t p : f.pixels) n += pure.count(p) == 0;
    return n;
  };
  const auto ss1 = ReadFrames(dir.file("ss1") + "/trial/cam_0");
  const auto ss4 = ReadFrames(dir.file("ss4") + "/trial/cam_0");
  const auto blur = ReadFrames(dir.file("blur") + "/trial/cam_0");
  ASSERT_EQ(ss1.size(), 6u);
  ASSERT_EQ(blur.size(), 6u);
  EXPECT_EQ(mixed(ss1[3]), 0);
  EXPECT_GT(mixed(ss4[3]), 20);
  // Motion blur: moving edges are smeared (more mixed pixels), the static background is not.
  EXPECT_GT(mixed(blur[3]), mixed(ss4[3]));
  int changed = 0;
  for (std::size_t k = 0; k < blur[3].pixels.size(); ++k) {
    changed += blur[3].pixels[k] != ss4[3].pixels[k];
    if (ss4[3].pixels[k] == 180 && blur[3].pixels[k] != 180) {
      EXPECT_NE(blur[3].pixels[k], 0);  // (a pixel the subject moved into)
    }
  }
  EXPECT_GT(changed, 20);
  // An exposure longer than the frame interval (16.7 ms at 60 Hz) is refused.
  EXPECT_EQ(
      RunKinetrace("synth --out " + Quote(dir.file("x")) + args + " --exposure-ms 20").exit_code,
      2);
  EXPECT_EQ(
      RunKinetrace("synth --out " + Quote(dir.file("x")) + args + " --supersampling 0").exit_code,
      2);
}

// Files under `dir` whose name contains `part`.
std::vector<std::string> FilesContaining(const std::string& dir, const std::string& part) {
  std::vector<std::string> found;
  std::error_code ec;
  for (auto it = std::filesystem::recursive_directory_iterator(dir, ec);
       !ec && it != std::filesystem::recursive_directory_iterator(); it.increment(ec)) {
    if (it->path().filename().string().find(part) != std::string::npos) {
      found.push_back(it->path().string());
    }
  }
  return found;
}

TEST(SynthCli, AnInterruptRemovesThePartialVideosAndExits130) {
  // synth is interrupted (SIGINT) while a camera's video is being encoded: the partial video
  // and any temporary of an atomic write are removed, and the exit code is 130.
  TempDir dir;
  const std::string out = dir.file("s");
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const std::string bin = KT_KINETRACE_BINARY;
    execl(bin.c_str(), bin.c_str(), "synth", "--out", out.c_str(), "--cameras", "2", "--seconds",
          "20", "--resolution", "320x240", "--supersampling", "1", "--threads", "1", "-q",
          static_cast<char*>(nullptr));
    _exit(127);
  }
  bool partial = false;
  for (int i = 0; i < 600 && !partial; ++i) {  // up to 60 s for the first video to start
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    partial = !FilesContaining(dir.path().string(), ".partial").empty();
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) == pid) FAIL() << "synth ended before it was interrupted";
  }
  ASSERT_TRUE(partial) << "no video was being written";
  ASSERT_EQ(kill(pid, SIGINT), 0);
  int status = 0;
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 130);
  // The session is atomic as a whole: nothing of it is left, not even its staging folder.
  EXPECT_TRUE(fs::is_empty(dir.path())) << FilesContaining(dir.path().string(), "").size();
}

TEST(SynthCli, BadOptionsAreUsageErrors) {
  TempDir dir;
  EXPECT_EQ(RunKinetrace("synth --out " + Quote(dir.file("x")) + " --fault camera=9,noise_px=1")
                .exit_code,
            2);
  EXPECT_EQ(RunKinetrace("synth --out " + Quote(dir.file("x")) + " --fault wobble=1").exit_code, 2);
  EXPECT_EQ(RunKinetrace("synth --out " + Quote(dir.file("x")) + " --resolution 12").exit_code, 2);
  // A duration whose frame count would overflow is refused by name, not as "fewer than 2 frames".
  const auto r = RunKinetrace("synth --out " + Quote(dir.file("x")) + " --seconds 3.6e7");
  EXPECT_EQ(r.exit_code, 2) << r.all;
  EXPECT_NE(r.all.find("--seconds"), std::string::npos) << r.all;
  EXPECT_EQ(r.all.find("fewer than 2 frames"), std::string::npos) << r.all;
}

}  // namespace

namespace {

nlohmann::json FaultsJson(const std::string& session) {
  std::ifstream in(session + "/truth/faults.json");
  return nlohmann::json::parse(in);
}

}  // namespace

// A realism preset sets its parameters (fps, rolling shutter, the description printed) and an
// option given alone overrides it.
TEST(SynthCli, RealismPresetAndOverrides) {
  TempDir dir;
  const std::string web = dir.file("web");
  auto r = RunKinetrace("synth --out " + Quote(web) +
                        " --cameras 2 --seconds 0.2 --realism webcam --no-footage");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  EXPECT_NE(r.all.find("realism webcam: rolling shutter 30 µs/row, 8 ms exposure"),
            std::string::npos)
      << r.all;
  EXPECT_NE(r.all.find("mp4 h264 2 Mbit/s"), std::string::npos) << r.all;
  nlohmann::json j = FaultsJson(web);
  EXPECT_NEAR(j["cameras"][0]["line_delay_us"].get<double>(), 30.0, 1e-9);
  EXPECT_NEAR(j["cameras"][1]["fps"].get<double>(), 30.0, 1e-9);
  EXPECT_EQ(
      kt::ReadSessionToml(web + "/session.toml")
          .cameras[0]
          .trial.substr(kt::ReadSessionToml(web + "/session.toml").cameras[0].trial.size() - 4),
      ".mp4");

  // A lossless format with a preset: the preset's images without its compression.
  r = RunKinetrace("synth --out " + Quote(dir.file("web_ffv1")) +
                   " --cameras 2 --seconds 0.2 --realism webcam --format ffv1 --no-footage");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  EXPECT_NE(r.all.find("realism webcam: rolling shutter 30 µs/row"), std::string::npos) << r.all;
  EXPECT_EQ(r.all.find("Mbit/s"), std::string::npos) << r.all;

  const std::string lab = dir.file("lab");
  r = RunKinetrace("synth --out " + Quote(lab) +
                   " --cameras 2 --seconds 0.2 --realism lab --exposure-ms 1 "
                   "--line-delay-us 10,0 --codec h265 --no-footage");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  EXPECT_NE(r.all.find("realism lab: rolling shutter 10 µs/row, 1 ms exposure"), std::string::npos)
      << r.all;
  EXPECT_NE(r.all.find("mp4 h265 8 Mbit/s"), std::string::npos) << r.all;
  j = FaultsJson(lab);
  EXPECT_NEAR(j["cameras"][0]["line_delay_us"].get<double>(), 10.0, 1e-9);
  EXPECT_NEAR(j["cameras"][1]["line_delay_us"].get<double>(), 0.0, 1e-9);
  EXPECT_NEAR(j["cameras"][1]["fps"].get<double>(), 60.0, 1e-9);
}

TEST(SynthCli, RealismOptionsThatCannotWorkAreUsageErrors) {
  TempDir dir;
  const std::string base = "synth --out " + Quote(dir.file("s")) + " --cameras 2 --no-footage ";
  struct Case {
    std::string args, message;
  };
  for (const Case& c : std::vector<Case>{
           {"--realism lab --noise 3", "--read-noise-e"},
           {"--full-well-e 5000 --noise 3", "--noise is the ideal images' Gaussian noise"},
           {"--bitrate-mbps 4", "--bitrate-mbps needs --format mp4"},
           {"--format mp4 --codec h265", "--codec needs --bitrate-mbps"},
           {"--line-delay-us 30,0,30", "--line-delay-us gives 3 delays for 2 cameras"},
           {"--line-delay-us 40 --fps 60", "longer than the frame interval"},
           {"--line-delay-us x", "--line-delay-us: 'x' is not a line delay"},
           {"--realism studio", "--realism"},
       }) {
    const auto r = RunKinetrace(base + c.args);
    EXPECT_EQ(r.exit_code, 2) << c.args << "\n" << r.all;
    EXPECT_NE(r.all.find(c.message), std::string::npos) << c.args << "\n" << r.all;
    EXPECT_FALSE(fs::exists(dir.file("s"))) << c.args;
  }
}
