// The interrupt cleanup in a forked child: registered files and folder trees are removed, the
// exit code is 128 + the signal, and a deferral holds the interrupt until it ends.
#include "kinetrace/core/interrupt_cleanup.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <filesystem>
#include <fstream>

#include "test_support.h"

namespace {

namespace fs = std::filesystem;

// Runs `body` in a child process with the handler installed; returns its exit status code (−1
// when it did not exit normally).
template <typename Body>
int InChild(Body body) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    kt::InstallInterruptCleanup();
    body();
    ::_exit(0);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

void Touch(const fs::path& p) { std::ofstream(p) << "x"; }

TEST(InterruptCleanup, RemovesRegisteredFilesAndFolderTreesAndExits130) {
  kt::testing::TempDir dir;
  const fs::path tree = dir.path() / "staging";
  const fs::path keep = dir.path() / "complete.txt";
  const int code = InChild([&] {
    fs::create_directories(tree / "a" / "b");
    for (int i = 0; i < 300; ++i) Touch(tree / "a" / ("f" + std::to_string(i)));  // > 1 read
    Touch(tree / "a" / "b" / "deep");
    Touch(tree / "top");
    Touch(dir.path() / "temp.tmp");
    Touch(keep);
    kt::RegisterTemporaryFile(tree.string(), kt::TemporaryKind::kFolder);
    kt::RegisterTemporaryFile((dir.path() / "temp.tmp").string());
    std::raise(SIGINT);
    ::_exit(1);  // not reached
  });
  EXPECT_EQ(code, 130);
  EXPECT_FALSE(fs::exists(tree));
  EXPECT_FALSE(fs::exists(dir.path() / "temp.tmp"));
  EXPECT_TRUE(fs::exists(keep));
}

TEST(InterruptCleanup, SigtermExits143) {
  EXPECT_EQ(InChild([] { std::raise(SIGTERM); }), 143);
}

TEST(InterruptCleanup, ADeferralActsOnTheInterruptWhenItEnds) {
  kt::testing::TempDir dir;
  const fs::path done = dir.path() / "committed";
  const int code = InChild([&] {
    {
      const kt::InterruptDeferral outer;
      {
        const kt::InterruptDeferral inner;
        std::raise(SIGINT);
      }
      Touch(done);  // still inside the outer deferral: runs
    }
    Touch(dir.path() / "after");  // not reached: the interrupt took effect
  });
  EXPECT_EQ(code, 130);
  EXPECT_TRUE(fs::exists(done));
  EXPECT_FALSE(fs::exists(dir.path() / "after"));
}

TEST(InterruptCleanup, UnregisteredPathsStay) {
  kt::testing::TempDir dir;
  const fs::path file = dir.path() / "renamed-into-place";
  const int code = InChild([&] {
    Touch(file);
    const int slot = kt::RegisterTemporaryFile(file.string());
    kt::UnregisterTemporaryFile(slot);
    std::raise(SIGINT);
  });
  EXPECT_EQ(code, 130);
  EXPECT_TRUE(fs::exists(file));
}

}  // namespace
