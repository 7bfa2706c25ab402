#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <string>

#include "test_support.h"

namespace {

struct RunResult {
  int exit_code;
  std::string output;
};

RunResult RunKinetrace(const std::string& args) {
  const std::string cmd = std::string(KT_KINETRACE_BINARY) + " " + args + " 2>&1";
  FILE* pipe = popen(cmd.c_str(), "r");
  std::string out;
  std::array<char, 4096> buf;
  while (pipe && fgets(buf.data(), buf.size(), pipe)) out += buf.data();
  const int status = pipe ? pclose(pipe) : -1;
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

TEST(Cli, VersionPrintsVersion) {
  const RunResult r = RunKinetrace("--version");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.output.find("kinetrace"), std::string::npos);
}

}  // namespace
