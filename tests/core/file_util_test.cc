// CheckOutputsDistinct: an output never replaces an input or another output.
#include "kinetrace/core/io/file_util.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "kinetrace/core/error.h"
#include "test_support.h"

namespace {

namespace fs = std::filesystem;

// The message of the kUsage error `f` throws.
template <typename F>
std::string UsageMessage(F f) {
  return kt::testing::ErrorMessage(f, kt::Error::Kind::kUsage);
}

TEST(CheckOutputsDistinct, RefusesAnOutputThatIsAnInputByAnySpelling) {
  kt::testing::TempDir dir;
  const std::string video = dir.file("c0.mkv");
  std::ofstream(video) << "not really a video";
  fs::create_directories(dir.file("sub"));
  fs::create_symlink(video, dir.file("link.mkv"));
  fs::create_hard_link(video, dir.file("hard.mkv"));
  for (const std::string& out :
       {video, dir.file("sub/../c0.mkv"), dir.file("link.mkv"), dir.file("hard.mkv")}) {
    const std::string m = UsageMessage([&] {
      kt::CheckOutputsDistinct({{"--footage", video}}, {{"--out", out}});
    });
    EXPECT_NE(m.find("--out '" + out + "' would overwrite --footage"), std::string::npos) << m;
  }
  // Relative against absolute, the file not existing yet.
  const fs::path cwd = fs::current_path();
  fs::current_path(dir.path());
  const std::string m = UsageMessage([&] {
    kt::CheckOutputsDistinct({{"input", dir.file("new.csv")}}, {{"--report", "new.csv"}});
  });
  fs::current_path(cwd);
  EXPECT_NE(m.find("(an input)"), std::string::npos) << m;
}

TEST(CheckOutputsDistinct, RefusesTwoOutputsOnOneFileAndAcceptsDistinctOnes) {
  kt::testing::TempDir dir;
  const std::string m = UsageMessage([&] {
    kt::CheckOutputsDistinct({}, {{"--out", dir.file("x.mot")}, {"--errors", dir.file("x.mot")}});
  });
  EXPECT_NE(m.find("--errors and --out are the same file"), std::string::npos) << m;
  EXPECT_NO_THROW(kt::CheckOutputsDistinct(
      {{"input", dir.file("a.c3d")}, {"unused", ""}},
      {{"--out", dir.file("b.c3d")}, {"--report", ""}, {"--errors", dir.file("b.sto")}}));
}

}  // namespace
