// Fault injection: a disk that fills up (a file size limit, and a small tmpfs where the test can
// mount one), interrupts at chosen points (the KINETRACE_TEST_INTERRUPT hook), a concurrent run
// on the same output folder, and truncated inputs. Each case checks the exit code and what is
// left on disk: complete outputs or none, never a partial set, never a destroyed earlier result.
#include <fcntl.h>
#include <sys/file.h>
#include <sys/mount.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include "cli_support.h"
#include "kinetrace/core/session.h"
#include "test_support.h"

namespace {

namespace fs = std::filesystem;
using kt::testing::Quote;
using kt::testing::RunKinetrace;
using kt::testing::RunKinetraceWith;
using kt::testing::TempDir;

// A small lab: 3 cameras at 640×480 over a 120° arc, 1 s walking in place at 60 fps.
const char* kSynthArgs =
    " --cameras 3 --resolution 640x480 --seconds 1 --volume 1.2x1.2 --walk-speed 0 "
    "--tag-size 0.08 --fov 50 --camera-distance 1.0 --camera-arc 120 --camera-arc-centre 60 "
    "--no-bodies --calibration-seconds 1 --format ffv1 --quiet";

// A tiny session (2 cameras, 320×240, 0.2 s) for the synth cases.
const char* kTinySynthArgs =
    " --cameras 2 --resolution 320x240 --seconds 0.2 --calibration-seconds 0.2 --supersampling 1 "
    "--format ffv1 --quiet";

// Limits every file the command writes to `kib` KiB (writes beyond fail as on a full disk).
std::string FileSizeLimit(int kib) {
  return "ulimit -f " + std::to_string(kib) + "; trap '' XFSZ; exec";
}

std::string InterruptAt(const std::string& point) { return "KINETRACE_TEST_INTERRUPT=" + point; }

std::string Contents(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// Every path below `dir`, relative to it.
std::set<std::string> Tree(const fs::path& dir) {
  std::set<std::string> names;
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(dir, ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    names.insert(fs::relative(it->path(), dir).string());
  }
  return names;
}

bool HasStageRecord(const fs::path& run_json, const std::string& stage) {
  const nlohmann::json j = nlohmann::json::parse(Contents(run_json));
  return j.contains("stages") && j["stages"].contains(stage);
}

// A run that got through (any verdict): clean, systematic or insufficient.
bool Completed(int exit_code) { return exit_code == 0 || exit_code == 4 || exit_code == 5; }

// The rendered session shared by the run cases (rendered once).
class FaultInjectionRun : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new fs::path(fs::temp_directory_path() /
                         ("kinetrace-fault-injection-" + std::to_string(::getpid())));
    fs::remove_all(*root_);
    fs::create_directories(*root_);
    const auto r = RunKinetrace("synth --out " + Quote(Session()) + kSynthArgs);
    ASSERT_EQ(r.exit_code, 0) << r.all;
  }
  static void TearDownTestSuite() {
    std::error_code ec;
    fs::remove_all(*root_, ec);
    delete root_;
  }
  static std::string Session() { return (*root_ / "session").string(); }
  static std::string SessionFile() { return Session() + "/session.toml"; }
  static std::string RunArgs(const std::string& out) {
    return "run " + Quote(SessionFile()) + " --out " + Quote(out) + " --quiet";
  }

  static fs::path* root_;
};
fs::path* FaultInjectionRun::root_ = nullptr;

const char* kReconstructFiles[] = {"landmarks_raw.c3d", "residuals.csv", "reconstruct.json"};

TEST(FaultInjection, SynthOnAFullDiskFailsAndLeavesNothing) {
  TempDir dir;
  const auto r =
      RunKinetraceWith(FileSizeLimit(256), "synth --out " + Quote(dir.file("s")) + kTinySynthArgs);
  EXPECT_EQ(r.exit_code, 1) << r.all;
  EXPECT_NE(r.all.find(dir.file("s")), std::string::npos) << r.all;  // names the session
  EXPECT_TRUE(Tree(dir.path()).empty()) << r.all;  // no session, no staging folder
}

TEST(FaultInjection, SynthOnAFullTmpfsFailsAndLeavesNothing) {
  TempDir dir;
  const fs::path mnt = dir.path() / "small";
  fs::create_directories(mnt);
  if (::geteuid() != 0 || ::mount("kinetrace-test", mnt.c_str(), "tmpfs", 0, "size=1m") != 0) {
    GTEST_SKIP() << "cannot mount a tmpfs here (needs root and CAP_SYS_ADMIN)";
  }
  const auto r = RunKinetrace("synth --out " + Quote((mnt / "s").string()) + kTinySynthArgs);
  const std::set<std::string> left = Tree(mnt);
  ::umount(mnt.c_str());
  EXPECT_EQ(r.exit_code, 1) << r.all;
  EXPECT_TRUE(left.empty()) << *left.begin();
}

TEST(FaultInjection, SynthFailingOverAnExistingSessionKeepsIt) {
  TempDir dir;
  const std::string s = dir.file("s");
  ASSERT_EQ(RunKinetrace("synth --out " + Quote(s) + kTinySynthArgs).exit_code, 0);
  const std::set<std::string> before = Tree(s);
  const std::string session = Contents(s + "/session.toml");
  const std::string video = Contents(s + "/trial/cam_0.mkv");
  const auto r = RunKinetraceWith(FileSizeLimit(256),
                                  "synth --out " + Quote(s) + " --seed 7" + kTinySynthArgs);
  EXPECT_EQ(r.exit_code, 1) << r.all;
  EXPECT_EQ(Tree(s), before);
  EXPECT_EQ(Contents(s + "/session.toml"), session);
  EXPECT_EQ(Contents(s + "/trial/cam_0.mkv"), video);
}

TEST(FaultInjection, SynthInterruptedBeforeItsCommitLeavesNothing) {
  TempDir dir;
  const auto r = RunKinetraceWith(InterruptAt("synth:written"),
                                  "synth --out " + Quote(dir.file("s")) + kTinySynthArgs);
  EXPECT_EQ(r.exit_code, 130) << r.all;
  EXPECT_TRUE(Tree(dir.path()).empty());
}

TEST(FaultInjection, SynthInterruptedDuringItsCommitCompletesIt) {
  TempDir dir;
  const std::string s = dir.file("s");
  const auto r =
      RunKinetraceWith(InterruptAt("synth:commit"), "synth --out " + Quote(s) + kTinySynthArgs);
  EXPECT_EQ(r.exit_code, 130) << r.all;  // the interrupt is acted on after the commit
  const kt::Session session = kt::ReadSessionToml(s + "/session.toml");
  ASSERT_EQ(session.cameras.size(), 2u);
  for (const kt::SessionCamera& c : session.cameras) {
    EXPECT_TRUE(fs::exists(c.trial)) << c.trial;
    EXPECT_TRUE(fs::exists(c.calibration)) << c.calibration;
  }
  EXPECT_EQ(Tree(dir.path()).count("s"), 1u);
  for (const std::string& p : Tree(dir.path())) EXPECT_EQ(p.find(".synth-"), std::string::npos);
}

TEST_F(FaultInjectionRun, AnInterruptAfterAStageWroteLeavesNoPartOfIt) {
  TempDir dir;
  const std::string out = dir.file("out");
  ASSERT_TRUE(Completed(RunKinetrace(RunArgs(out)).exit_code));
  const auto r = RunKinetraceWith(InterruptAt("run:reconstruct:written"), RunArgs(out));
  EXPECT_EQ(r.exit_code, 130) << r.all;
  // The earlier run's reconstruct artefacts and everything after them are gone, the new ones
  // never arrived: no mix of two runs.
  for (const char* f : kReconstructFiles) EXPECT_FALSE(fs::exists(out + "/" + f)) << f;
  for (const char* f : {"diagnosis.json", "landmarks_smoothed.c3d", "coordinates.mot"}) {
    EXPECT_FALSE(fs::exists(out + "/" + f)) << f;
  }
  EXPECT_FALSE(fs::exists(out + "/.staging"));
  EXPECT_TRUE(HasStageRecord(out + "/run.json", "calibrate"));
  EXPECT_FALSE(HasStageRecord(out + "/run.json", "reconstruct"));
  // The run resumes from the stage that was cut.
  const auto again = RunKinetrace(RunArgs(out) + " --from reconstruct");
  EXPECT_TRUE(Completed(again.exit_code)) << again.all;
  for (const char* f : kReconstructFiles) EXPECT_TRUE(fs::exists(out + "/" + f)) << f;
}

TEST_F(FaultInjectionRun, AnInterruptDuringACommitKeepsTheWholeStage) {
  TempDir dir;
  const std::string out = dir.file("out");
  const auto r = RunKinetraceWith(InterruptAt("run:reconstruct:commit"), RunArgs(out));
  EXPECT_EQ(r.exit_code, 130) << r.all;
  for (const char* f : kReconstructFiles) EXPECT_TRUE(fs::exists(out + "/" + f)) << f;
  EXPECT_TRUE(HasStageRecord(out + "/run.json", "reconstruct"));
  EXPECT_FALSE(fs::exists(out + "/.staging"));
  // Its manifest matches its files: the next stage can reuse them.
  const auto next = RunKinetrace(RunArgs(out) + " --from diagnose");
  EXPECT_TRUE(Completed(next.exit_code)) << next.all;
}

TEST_F(FaultInjectionRun, AFullDiskFailsTheStageWithoutAPartialSet) {
  TempDir dir;
  const std::string out = dir.file("out");
  // calibration.toml and run.json fit in 8 KiB; the observation table does not.
  const auto r = RunKinetraceWith(FileSizeLimit(8), RunArgs(out));
  EXPECT_EQ(r.exit_code, 1) << r.all;
  EXPECT_NE(r.all.find(out), std::string::npos) << r.all;
  for (const char* f : kReconstructFiles) EXPECT_FALSE(fs::exists(out + "/" + f)) << f;
  EXPECT_FALSE(fs::exists(out + "/.staging"));
  ASSERT_TRUE(fs::exists(out + "/run.json"));
  EXPECT_FALSE(HasStageRecord(out + "/run.json", "reconstruct"));
}

TEST_F(FaultInjectionRun, AConcurrentRunOnTheSameFolderIsRefusedAndChangesNothing) {
  TempDir dir;
  const std::string out = dir.file("out");
  ASSERT_TRUE(Completed(RunKinetrace(RunArgs(out)).exit_code));
  const std::set<std::string> before = Tree(out);
  const std::string state = Contents(out + "/run.json");
  // This process plays the other run: it holds the folder's lock.
  const int fd = ::open((out + "/.kinetrace.lock").c_str(), O_RDWR | O_CREAT, 0644);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::flock(fd, LOCK_EX | LOCK_NB), 0);
  const auto r = RunKinetrace(RunArgs(out));
  ::close(fd);
  EXPECT_EQ(r.exit_code, 2) << r.all;
  EXPECT_NE(r.all.find("another kinetrace run"), std::string::npos) << r.all;
  EXPECT_EQ(Tree(out), before);
  EXPECT_EQ(Contents(out + "/run.json"), state);
}

TEST_F(FaultInjectionRun, TruncatedInputsAreRefusedWithoutOutput) {
  TempDir dir;
  // A truncated trial video.
  const std::string copy = dir.file("session");
  fs::copy(Session(), copy, fs::copy_options::recursive);
  const std::string video = copy + "/trial/cam_1.mkv";
  fs::resize_file(video, fs::file_size(video) / 2);
  const std::string out = dir.file("out");
  const auto r =
      RunKinetrace("run " + Quote(copy + "/session.toml") + " --out " + Quote(out) + " --quiet");
  EXPECT_EQ(r.exit_code, 3) << r.all;
  EXPECT_NE(r.all.find("cam_1.mkv"), std::string::npos) << r.all;
  for (const char* f : kReconstructFiles) EXPECT_FALSE(fs::exists(out + "/" + f)) << f;
  // A truncated marker file given to smooth.
  const std::string c3d = dir.file("cut.c3d");
  fs::copy_file(Session() + "/truth/landmarks.c3d", c3d);
  fs::resize_file(c3d, fs::file_size(c3d) - 700);
  const auto f = RunKinetrace("smooth " + Quote(c3d) + " " + Quote(dir.file("x.c3d")));
  EXPECT_EQ(f.exit_code, 3) << f.all;
  EXPECT_NE(f.all.find("cut.c3d"), std::string::npos) << f.all;
  EXPECT_FALSE(fs::exists(dir.file("x.c3d")));
  // A truncated run.json given to --from.
  ASSERT_TRUE(Completed(RunKinetrace(RunArgs(out)).exit_code));
  const std::string state = Contents(out + "/run.json");
  std::ofstream(out + "/run.json", std::ios::trunc) << state.substr(0, state.size() / 2);
  const auto g = RunKinetrace(RunArgs(out) + " --from diagnose");
  EXPECT_EQ(g.exit_code, 3) << g.all;
  EXPECT_NE(g.all.find("run.json"), std::string::npos) << g.all;
}

}  // namespace
